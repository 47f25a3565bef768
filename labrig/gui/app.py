"""The application: bench or replay, the window, 0 V on every way out, screenshot runs.

Exit paths: closing the window (a running sweep is aborted, ramped to 0 V and its file
closed as aborted), Ctrl-C or SIGTERM in the terminal (the same close, ramped; a second
signal is the emergency stop, 0 V at once), an exception (shown in the window in plain
words; the traceback goes to the log at debug level, not to the console), and interpreter
exit (`atexit`: 0 V). The bench is closed in `finally`, which writes 0 V once more.
"""

from __future__ import annotations

import argparse
import atexit
import gc
import logging
import signal
import sys
import tempfile
import traceback
from pathlib import Path
from types import TracebackType

from pyqtgraph.util.garbage_collector import GarbageCollector
from PySide6.QtCore import QSettings, QTimer, QtMsgType, qInstallMessageHandler
from PySide6.QtWidgets import QApplication

from labrig.bench.safety import CATCHABLE_SIGNALS
from labrig.cli_support import (
    EXIT_BAD_INPUT,
    EXIT_FAILED,
    EXIT_OK,
    bench_choice,
    load_chosen_bench,
)
from labrig.drivers.daq import DaqFault
from labrig.models import ConfigError, ModelError
from labrig.session.store import SessionFileError

from .main_window import MainWindow
from .script import load_script
from .script_runner import ScriptRunner, check_script, write_report
from .style import configure_pyqtgraph
from .worker import LiveRunner, ReplayRunner, open_gui_bench, plain_error

log = logging.getLogger(__name__)

ORGANISATION = "labrig"
APPLICATION = "labrig-gui"
SCREENSHOT_SIZE = (1680, 1050)
#: Virtual-bench clock speed of a screenshot run: the default sweep (≈ 17 s on the
#: virtual bench) is then about three quarters done after `--run-for-s 5`.
SCREENSHOT_SPEED = 2.5


def _qt_messages(kind: QtMsgType, context: object, message: str) -> None:
    """Qt's own warnings go to the log, not the console."""
    level = (
        logging.WARNING
        if kind in (QtMsgType.QtCriticalMsg, QtMsgType.QtFatalMsg)
        else logging.DEBUG
    )
    log.log(level, "Qt: %s", message)


#: How long one thread may hold the interpreter before another waiting for it gets it (s).
#: Python's default, 5 ms, lets a drawing Qt thread delay the acquisition thread by 5 ms at
#: each of its many numpy calls (docs/decisions/0014-write-ahead.md).
SWITCH_INTERVAL_S = 0.0005

#: Python's cyclic garbage collection, moved to the Qt thread (`main_thread_gc`).
_collector: GarbageCollector | None = None


def main_thread_gc() -> GarbageCollector:
    """Collect cyclic garbage only in the Qt thread, on a 1 s timer (once per process).

    Left automatic, a collection starts in whichever thread happens to allocate, often
    the acquisition thread. Qt objects in the garbage (a closed window, a dropped plot
    item) are then destroyed there: the destructor takes Qt's object lock and waits for
    the interpreter lock, which the Qt thread holds while it waits for that same object
    lock. Both stop, and the acquisition thread with them, so the drive could not ramp
    (seen in the GUI tests: docs/decisions/0016-gc-in-the-qt-thread.md).
    """
    global _collector
    if _collector is None:
        _collector = GarbageCollector(interval=1.0)
    elif not _collector.timer.isActive():  # stopped (a test suite's teardown): on again
        gc.disable()
        _collector.timer.start()
    return _collector


def application(colours: str = "auto") -> QApplication:
    """The QApplication (one per process), with labrig's names and plot style
    (`colours`: "auto" follows the desktop, or "light" / "dark")."""
    app = QApplication.instance()
    sys.setswitchinterval(SWITCH_INTERVAL_S)
    if app is None:
        qInstallMessageHandler(_qt_messages)
        app = QApplication([sys.argv[0] if sys.argv else "labrig"])
    app.setOrganizationName(ORGANISATION)
    app.setApplicationName(APPLICATION)
    main_thread_gc()
    configure_pyqtgraph(None if colours not in ("light", "dark") else colours == "dark")
    return app  # type: ignore[return-value]


def run_gui(args: argparse.Namespace) -> int:
    shot: Path | None = args.screenshot
    script_path: Path | None = getattr(args, "script", None)
    report: Path | None = getattr(args, "report", None)
    shots_dir: Path | None = getattr(args, "screenshot_dir", None)
    script = None
    if script_path is not None:
        try:
            script = load_script(script_path)
        except ConfigError as exc:
            print(f"labrig gui: error: {exc}", file=sys.stderr)
            return EXIT_BAD_INPUT
    fresh = shot is not None or script is not None  # start from the defaults, keep nothing
    temp = tempfile.TemporaryDirectory(prefix="labrig-gui-") if fresh else None
    if temp is not None:
        store = QSettings(str(Path(temp.name) / "gui.ini"), QSettings.Format.IniFormat)
    else:
        store = QSettings(ORGANISATION, APPLICATION)
    app = application(str(store.value("view/colours", "auto")))
    live: LiveRunner | None = None
    replay: ReplayRunner | None = None
    try:
        if args.replay is not None:
            replay = ReplayRunner(args.replay, speed=args.speed or 1.0)
        else:
            config = load_chosen_bench(args)
            speed = args.speed or (SCREENSHOT_SPEED if shot is not None else 1.0)
            bench = open_gui_bench(config, speed=speed, faults=args.fault)
            folder = args.recordings or (
                Path(temp.name) if temp else bench_choice(args).recordings
            )
            folder = Path(folder).resolve()
            live = LiveRunner(bench, folder, speed=speed if config.backend == "sim" else 1.0)
    except (ConfigError, ModelError, SessionFileError, DaqFault, OSError) as exc:
        print(f"labrig gui: error: {plain_error(exc)}", file=sys.stderr)
        return EXIT_BAD_INPUT if isinstance(exc, ConfigError) else EXIT_FAILED

    window = MainWindow(live, store, replay, recordings_from_command_line=bool(args.recordings))
    for path in args.load or ():
        window.load_session_point(Path(path))
    runner: ScriptRunner | None = None
    if script is not None:
        try:
            check_script(window, script, shots_dir)
        except ConfigError as exc:
            print(f"labrig gui: error: {exc}", file=sys.stderr)
            window.close()
            if live is not None:
                live.close()
            if temp is not None:
                temp.cleanup()
            return EXIT_BAD_INPUT
        assert report is not None
        runner = ScriptRunner(window, script, report, shots_dir)
    root = logging.getLogger()
    root.addHandler(window.log_lines)  # warnings go to the window, not the console
    safe = live.bench.safe_state if live is not None else None
    if safe is not None:
        atexit.register(safe)
    previous_hook = sys.excepthook

    def excepthook(kind: type[BaseException], exc: BaseException, tb: TracebackType | None) -> None:
        log.debug("unhandled: %s", "".join(traceback.format_exception(kind, exc, tb)))
        if isinstance(exc, KeyboardInterrupt):
            window.emergency_stop()
            window.close()
            return
        window.show_error(plain_error(exc))

    sys.excepthook = excepthook
    previous_signals = {}
    signals_seen = 0

    def on_signal(signum: int, frame: object) -> None:
        # the Qt thread runs this between events; the DAQ belongs to the worker thread, so
        # the emergency stop's write from here is serialised by the DAQ's lock
        nonlocal signals_seen
        signals_seen += 1
        if signals_seen > 1:
            window.emergency_stop()
        window.close()

    for sig in CATCHABLE_SIGNALS:  # SIGINT, SIGTERM, SIGHUP, SIGQUIT; SIGBREAK on Windows
        previous_signals[sig] = signal.signal(sig, on_signal)

    ok = True
    try:
        if shot is not None or runner is not None:
            window.resize(*SCREENSHOT_SIZE)
        window.show()
        if runner is not None:
            QTimer.singleShot(0, runner.start)
        if shot is not None:
            if replay is None:
                window.start_sweep()

            def take() -> None:
                nonlocal ok
                window.screenshot(shot)
                ok = shot.is_file()
                window.close()

            QTimer.singleShot(round(args.run_for * 1000), take)
        app.exec()
    finally:
        sys.excepthook = previous_hook
        root.removeHandler(window.log_lines)
        for sig, handler in previous_signals.items():
            signal.signal(sig, handler)
        if window.replay is not None:
            window.replay.close()
        if live is not None:
            live.close()
        if safe is not None:
            atexit.unregister(safe)
        if temp is not None:
            temp.cleanup()
    if runner is not None:
        print(window.log_view.toPlainText())  # the window's messages: the run's transcript
        if not runner.finished:  # closed before the script ended: report what was done
            write_report(runner.report_path, {"actions": runner.entries})
        for line in runner.failures:
            print(f"labrig gui: script: {line}", file=sys.stderr)
        print(f"wrote {runner.report_path}")
        return EXIT_FAILED if runner.failures or not runner.finished else EXIT_OK
    if shot is not None:
        if not ok:
            print(f"labrig gui: error: the screenshot {shot} was not written", file=sys.stderr)
            return EXIT_FAILED
        print(f"wrote {shot}")
    return EXIT_OK
