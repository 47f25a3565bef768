"""Windows console control events as terminating signals: Ctrl-Break and closing the console.

On Windows, Python gets Ctrl-C as SIGINT through the C runtime's own console handler. Closing
the console window, logging off and shutting down arrive only as console control events,
in a thread the system starts for the purpose, and Windows ends the process as soon as the
handler returns, or about 5 s after the event when it does not (the system's grace for
CTRL_CLOSE_EVENT; the logoff and shutdown events get the same order of time). So labrig's
handler (`console_handler`) passes the event to the main thread as a signal (the same ramped
shutdown as SIGINT, `labrig.bench.safety`), then *waits* in that thread for the program to
finish (the ramp, the file's ending and stop records) up to `GRACE_S`; when the ramp cannot
end in time it writes 0 V at once before it returns. Ctrl-Break is passed on the same way
and the handler returns at once (the process goes on and ends itself after the ramp).

The handler is plain Python, built by a factory, so a test on any platform calls it with a
control code as Windows would; `register` hands it to kernel32's `SetConsoleCtrlHandler`
through ctypes on Windows.
"""

from __future__ import annotations

import ctypes
import logging
import threading
from collections.abc import Callable
from typing import Any

log = logging.getLogger(__name__)

#: The control codes of wincon.h.
CTRL_C_EVENT = 0
CTRL_BREAK_EVENT = 1
CTRL_CLOSE_EVENT = 2
CTRL_LOGOFF_EVENT = 5
CTRL_SHUTDOWN_EVENT = 6

#: The name each event is recorded under (Ctrl-Break as the signal the C runtime makes of it).
EVENT_NAMES = {
    CTRL_BREAK_EVENT: "SIGBREAK",
    CTRL_CLOSE_EVENT: "CTRL_CLOSE_EVENT",
    CTRL_LOGOFF_EVENT: "CTRL_LOGOFF_EVENT",
    CTRL_SHUTDOWN_EVENT: "CTRL_SHUTDOWN_EVENT",
}

#: How long the handler waits for the program to finish after a close, logoff or shutdown
#: event: inside Windows' 5 s, with time left for the 0 V write when the ramp is not done.
GRACE_S = 4.5


def console_handler(
    deliver: Callable[[str], None],
    finished: threading.Event,
    drop_now: Callable[[str], None],
    grace_s: float = GRACE_S,
) -> Callable[[int], bool]:
    """The handler routine: True when it handled the event, False to pass it on.

    `deliver(name)` hands the event to the main thread as a terminating signal (it returns
    at once); `finished` is set when the program is about to exit; `drop_now(why)` writes
    0 V at once. Ctrl-C is left to Python's own SIGINT (False), an unknown code too.
    """

    def handle(ctrl_type: int) -> bool:
        name = EVENT_NAMES.get(ctrl_type)
        if name is None:
            return False
        deliver(name)
        if ctrl_type == CTRL_BREAK_EVENT:
            return True  # the process goes on: it ramps and ends by itself
        # Windows ends the process when this returns: wait for the ramp and the file
        if not finished.wait(grace_s):
            log.warning("%s: the ramp did not end within %.1f s; 0 V at once", name, grace_s)
            drop_now(f"0 V at once: {name} leaves no time to finish the ramp")
        return True

    return handle


def register(
    handler: Callable[[int], bool],
    kernel32: Any = None,
    prototype: Callable[..., Any] | None = None,
) -> Callable[[], None]:
    """Install `handler` with SetConsoleCtrlHandler; returns what removes it again.

    `kernel32` and `prototype` default to Windows' (`ctypes.WinDLL("kernel32")`,
    `ctypes.WINFUNCTYPE`); a test passes stand-ins. When the call fails (no console, say),
    the failure is logged and nothing is installed: the C runtime's Ctrl-C and Ctrl-Break
    still reach Python as signals.
    """
    if kernel32 is None:
        kernel32 = ctypes.WinDLL("kernel32", use_last_error=True)  # type: ignore[attr-defined]
    if prototype is None:
        prototype = ctypes.WINFUNCTYPE  # type: ignore[attr-defined]
    routine = prototype(ctypes.c_int, ctypes.c_ulong)(lambda code: 1 if handler(code) else 0)
    if not kernel32.SetConsoleCtrlHandler(routine, 1):
        log.warning("SetConsoleCtrlHandler failed: closing the console will not ramp down")
        return lambda: None

    def remove() -> None:  # `routine` stays referenced until it is removed
        kernel32.SetConsoleCtrlHandler(routine, 0)

    return remove
