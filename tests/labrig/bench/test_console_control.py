"""The Windows console handler (labrig/bench/console_control.py), called as Windows calls it.

Windows runs the handler routine in a thread of its own with a control code and ends the
process when it returns (for a close, logoff or shutdown event); these tests call the
routine the same way on any platform: from a fresh thread, with the codes of wincon.h.
"""

from __future__ import annotations

import ctypes
import threading
import time

from labrig.bench import console_control as cc


def _in_thread(handler, code: int) -> tuple[list[bool], threading.Thread]:
    result: list[bool] = []
    thread = threading.Thread(target=lambda: result.append(handler(code)))
    thread.start()
    return result, thread


def test_ctrl_c_is_left_to_pythons_sigint_and_unknown_codes_passed_on() -> None:
    delivered: list[str] = []
    handler = cc.console_handler(delivered.append, threading.Event(), delivered.append)
    assert handler(cc.CTRL_C_EVENT) is False
    assert handler(99) is False
    assert delivered == []


def test_ctrl_break_is_delivered_and_returns_at_once() -> None:
    """Ctrl-Break does not end the process by itself: the handler must not wait."""
    delivered: list[str] = []
    handler = cc.console_handler(delivered.append, threading.Event(), delivered.append, 30.0)
    t0 = time.monotonic()
    assert handler(cc.CTRL_BREAK_EVENT) is True
    assert time.monotonic() - t0 < 1.0
    assert delivered == ["SIGBREAK"]


def test_a_close_waits_for_the_program_to_finish_before_returning() -> None:
    """Windows ends the process when the handler returns: it must hold on until the
    program has finished (the ramp, the file), and it must not drop 0 V meanwhile."""
    delivered: list[str] = []
    dropped: list[str] = []
    finished = threading.Event()
    handler = cc.console_handler(delivered.append, finished, dropped.append, 30.0)
    result, thread = _in_thread(handler, cc.CTRL_CLOSE_EVENT)
    time.sleep(0.2)
    assert thread.is_alive() and delivered == ["CTRL_CLOSE_EVENT"]
    finished.set()
    thread.join(5)
    assert result == [True] and dropped == []


def test_a_close_that_outlasts_the_grace_drops_0_V_before_returning() -> None:
    dropped: list[str] = []
    handler = cc.console_handler(lambda name: None, threading.Event(), dropped.append, 0.05)
    for code in (cc.CTRL_CLOSE_EVENT, cc.CTRL_LOGOFF_EVENT, cc.CTRL_SHUTDOWN_EVENT):
        assert handler(code) is True
    assert len(dropped) == 3 and "CTRL_SHUTDOWN_EVENT" in dropped[-1]
    assert cc.GRACE_S < 5.0  # inside the time Windows gives a close event


def test_register_hands_a_c_routine_to_SetConsoleCtrlHandler_and_removes_it() -> None:
    """The ctypes wrapping, with a stand-in kernel32 and the platform's C calling
    convention (WINFUNCTYPE on Windows): the routine Windows would call reaches the handler
    and returns its answer as a BOOL."""
    calls: list[tuple[object, int]] = []

    class Kernel32:
        def SetConsoleCtrlHandler(self, routine, add: int) -> int:
            calls.append((routine, add))
            return 1

    seen: list[int] = []
    remove = cc.register(lambda code: seen.append(code) or code == 2, Kernel32(), ctypes.CFUNCTYPE)
    routine, add = calls[0]
    assert add == 1
    assert routine(cc.CTRL_CLOSE_EVENT) == 1 and routine(cc.CTRL_C_EVENT) == 0
    assert seen == [2, 0]
    remove()
    assert calls[1] == (routine, 0)


def test_a_failed_registration_is_said_and_removing_it_is_harmless(caplog) -> None:
    calls: list[int] = []

    class Kernel32:
        def SetConsoleCtrlHandler(self, routine, add: int) -> int:
            calls.append(add)
            return 0

    remove = cc.register(lambda code: True, Kernel32(), ctypes.CFUNCTYPE)
    remove()
    assert calls == [1]  # nothing was installed, so nothing is removed
    assert "closing the console will not ramp down" in caplog.text
