"""Plays a GUI script on the window as a person would, and writes the report.

Every action goes through the widgets a person uses: `mode` clicks the mode's tab; `set`
types the value into the field beside its label (select all, type, Enter) or picks the item
of a list, or ticks a box ("yes"/"no"); `start`, `pause`,
`resume`, `abort` and `acknowledge` click their buttons (a disabled button does nothing,
and the report says why it was disabled); `estop` presses the EMERGENCY STOP button. The
window answers exactly as it answers a person. After each action one report entry is
taken (keys in `ENTRY_KEYS`); an `estop` entry waits until the HV monitor has been measured
below 20 V (at most `ESTOP_TIMEOUT_S`) and adds `hv_below_20V_after_s`. Every entry has
`track_locked` (is the tracking loop locked now; null without a tracking run) and
`lock_fraction` (of the running or the last tracking run; null before the first).
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

from PySide6.QtCore import QObject, Qt, QTimer
from PySide6.QtTest import QTest
from PySide6.QtWidgets import QCheckBox, QComboBox, QPushButton, QWidget

from labrig.models import ConfigError

from .fields import QuantityField
from .script import ESTOP_TIMEOUT_S, Action, Script
from .worker import HV_MEASURED_OFF_V

ENTRY_KEYS = (
    "action",
    "t_s",
    "hv_measured_V",
    "hv_indicator",
    "run_state",
    "status",
    "message",
    "start_enabled",
    "last_exit_status",
    "track_locked",
    "lock_fraction",
)
#: How long a `start` waits for the run to begin before it counts as refused.
START_TIMEOUT_S = 10.0
POLL_MS = 20


def controls_of(window: Any, measurement: str | None = None) -> dict[str, QWidget]:
    """Every control a script may `set` in a mode (None: the one shown), under the label a
    person reads beside it."""
    out = dict(window.controls.controls_by_label(measurement))
    out.update(window.bench_panel.controls_by_label())
    return out


def find_control(controls: dict[str, QWidget], name: str) -> QWidget:
    """By label: exact (ignoring case), else the one label that starts with `name`."""
    wanted = name.strip().casefold()
    exact = [k for k in controls if k.casefold() == wanted]
    if exact:
        return controls[exact[0]]
    starts = [k for k in controls if k.casefold().startswith(wanted)]
    if len(starts) == 1:
        return controls[starts[0]]
    known = "; ".join(controls)
    raise ConfigError(f"no control labelled {name!r} (the labels are: {known})")


def check_script(window: Any, script: Script, screenshot_dir: Path | None) -> None:
    """Refuse, before anything runs, a control that does not exist or a screenshot
    without a folder (one line, naming the action)."""
    mode = window.controls.measurement
    for a in script.actions:
        if a.do == "mode":
            mode = a.value
        if a.do == "set":
            try:
                find_control(controls_of(window, mode), a.control)
            except ConfigError as exc:
                raise ConfigError(f"{script.source}: {a.where}: {exc}") from None
        if a.do == "screenshot" and screenshot_dir is None:
            raise ConfigError(f"{script.source}: {a.where}: screenshots need --screenshot-dir")


class ScriptRunner(QObject):
    """Runs the actions one after another on the Qt thread (a timer, never a wait)."""

    def __init__(
        self, window: Any, script: Script, report: Path, screenshot_dir: Path | None = None
    ) -> None:
        super().__init__(window)
        self.window = window
        self.script = script
        self.report_path = report
        self.screenshot_dir = screenshot_dir
        self.entries: list[dict[str, Any]] = []
        self.failures: list[str] = []
        self.finished = False
        self._index = -1
        self._t0 = 0.0
        self._deadline = 0.0
        self._pending: Action | None = None
        self._note = ""
        self._started_runs = 0
        self.timer = QTimer(self)
        self.timer.setInterval(POLL_MS)
        self.timer.timeout.connect(self._poll)

    def start(self) -> None:
        self._t0 = time.monotonic()
        self.timer.start()
        self._next()

    # -- the sequence -------------------------------------------------------------------
    def _next(self) -> None:
        self._index += 1
        if self._index >= len(self.script.actions):
            self._finish(close=True)
            return
        action = self.script.actions[self._index]
        self._note = ""
        self.window.note(f"script: {_describe(action)}")
        try:
            waiting = self._begin(action)
        except Exception as exc:  # an action that cannot be done is reported, not raised
            self._fail(action, f"{type(exc).__name__}: {exc}")
            waiting = False
        if waiting:
            self._pending = action
        else:
            self._complete(action)

    def _poll(self) -> None:
        action = self._pending
        if action is None:
            return
        if self._done(action):
            self._pending = None
            self._complete(action)
        elif time.monotonic() > self._deadline:
            self._pending = None
            if action.do == "wait" and not action.until:
                self._complete(action)
            else:
                self._fail(action, f"timed out after {self._deadline_s:g} s")
                self._complete(action)

    def _complete(self, action: Action) -> None:
        entry = self.entry(action.do)
        if action.do == "estop":
            timing = self.window.live.estop if self.window.live is not None else None
            below = timing.below_after_s if timing is not None else None
            entry["hv_below_20V_after_s"] = below
        self.entries.append(entry)
        if action.do == "quit":
            self._finish(close=True)
            return
        self._next()

    def _fail(self, action: Action, why: str) -> None:
        line = f"{action.where}: {why}"
        self.failures.append(line)
        self._note = line
        self.window.note(f"script: {line}")

    def _wait_for(self, seconds: float) -> bool:
        self._deadline_s = seconds
        self._deadline = time.monotonic() + seconds
        return True

    # -- actions ------------------------------------------------------------------------
    def _begin(self, a: Action) -> bool:
        """Do the action; True when it completes later (`_done` is polled)."""
        w = self.window
        if a.do == "mode":
            self._mode(a)
            return False
        if a.do == "set":
            self._set(a)
            return False
        if a.do == "start":
            self._started_runs = w.runs_started
            if not self._click(w.controls.start_button, a):
                why = w.start_refusal() or "the Start button is disabled"
                self._fail(a, f"start refused: {why}")
                return False
            return self._wait_for(START_TIMEOUT_S)
        if a.do in ("pause", "resume", "abort"):
            button = getattr(w.controls, f"{a.do}_button")
            if not self._click(button, a):
                self._fail(a, f"the {a.do} button is disabled now")
            return False
        if a.do == "estop":
            QTest.mousePress(w.estop_button, Qt.MouseButton.LeftButton)
            QTest.mouseRelease(w.estop_button, Qt.MouseButton.LeftButton)
            return w.live is not None and self._wait_for(ESTOP_TIMEOUT_S)
        if a.do == "acknowledge":
            if not w.latch.isVisible():
                self._fail(a, "nothing to acknowledge")
                return False
            self._click(w.latch.button, a)
            return False
        if a.do == "wait":
            return self._wait_for(a.seconds)
        if a.do == "wait_idle":
            return self._wait_for(a.seconds)
        if a.do == "screenshot":
            assert self.screenshot_dir is not None
            path = self.screenshot_dir / a.name
            if not w.screenshot(path):
                self._fail(a, f"could not write {path}")
            return False
        if a.do == "replay":
            assert a.file is not None
            w.open_replay(a.file)
            return False
        if a.do == "quit":
            return False
        raise ValueError(f"unknown action {a.do!r}")

    def _done(self, a: Action) -> bool:
        w = self.window
        live = w.live
        if a.do == "start":
            return live is not None and live.busy and live.engine is not None
        if a.do == "estop":
            timing = live.estop if live is not None else None
            return timing is not None and timing.below_after_s is not None
        if a.do == "wait_idle":
            return live is None or (not live.busy and w.runs_finished >= w.runs_started)
        if a.do == "wait":
            hv = w.measured_hv_V()
            if a.until == "hv_on":
                return hv is not None and hv >= HV_MEASURED_OFF_V
            if a.until == "hv_off":
                return hv is not None and hv < HV_MEASURED_OFF_V
            if a.until == "idle":
                return live is None or not live.busy
            if a.until == "locked":
                return w.track_locked is True
        return False

    def _click(self, button: QPushButton, a: Action) -> bool:
        if not button.isEnabled() or not button.isVisible():
            return False
        QTest.mouseClick(button, Qt.MouseButton.LeftButton)
        return True

    def _mode(self, a: Action) -> None:
        """Click the mode's tab, as a person does."""
        from .controls import MODES

        bar = self.window.controls.modes.tabBar()
        index = MODES.index(a.value)
        if not bar.isTabEnabled(index):
            self._fail(a, f"the {a.value} tab is closed now (a run of the other mode goes)")
            return
        QTest.mouseClick(bar, Qt.MouseButton.LeftButton, pos=bar.tabRect(index).center())
        if self.window.controls.measurement != a.value:
            self._fail(a, f"the {a.value} tab did not open")

    def _set(self, a: Action) -> None:
        widget = find_control(controls_of(self.window), a.control)
        if not widget.isEnabled():
            self._fail(a, f"{a.control!r} cannot be changed now (it is disabled)")
            return
        if isinstance(widget, QuantityField):
            edit = widget.edit
            edit.setFocus()
            QTest.keyClick(edit, Qt.Key.Key_A, Qt.KeyboardModifier.ControlModifier)
            QTest.keyClicks(edit, a.value)
            QTest.keyClick(edit, Qt.Key.Key_Return)
            if widget.problem():
                self._note = widget.problem() or ""
        elif isinstance(widget, QComboBox):
            index = next(
                (
                    i
                    for i in range(widget.count())
                    if widget.itemText(i).casefold().startswith(a.value.casefold())
                ),
                -1,
            )
            if index < 0:
                items = ", ".join(widget.itemText(i) for i in range(widget.count()))
                self._fail(a, f"{a.control!r} has no item {a.value!r} (it has: {items})")
                return
            widget.setCurrentIndex(index)
        elif isinstance(widget, QCheckBox):
            wanted = a.value.casefold() in ("1", "yes", "true", "on")
            if widget.isChecked() != wanted:
                QTest.mouseClick(widget, Qt.MouseButton.LeftButton)
        else:
            self._fail(a, f"{a.control!r} is not a control a script can set")

    # -- the report ---------------------------------------------------------------------
    def entry(self, action: str) -> dict[str, Any]:
        w = self.window
        live = w.live
        w.refresh_status()  # the indicator and the status line as of now
        hv = w.measured_hv_V()
        fraction = w.lock_fraction
        return {
            "action": action,
            "t_s": round(time.monotonic() - self._t0, 4),
            "hv_measured_V": None if hv is None else round(hv, 2),
            "hv_indicator": w.hv_label.text(),
            "run_state": w.run_state,
            "status": w.status_line.text(),
            "message": w.last_message,
            "start_enabled": w.controls.start_button.isEnabled(),
            "last_exit_status": None if live is None else live.last_exit_status,
            "track_locked": w.track_locked,
            "lock_fraction": None if fraction is None else round(fraction, 4),
        }

    def _finish(self, close: bool) -> None:
        if self.finished:
            return
        self.finished = True
        self.timer.stop()
        write_report(self.report_path, {"actions": self.entries})
        if close:
            QTimer.singleShot(0, self.window.close)


def write_report(path: Path, report: dict[str, Any]) -> None:
    """The JSON report, written whole (a temporary file renamed into place)."""
    from labrig.output_file import make_folder, write_atomic

    path = Path(path)
    make_folder(path.parent)
    write_atomic(path, lambda fh: fh.write(json.dumps(report, indent=2, allow_nan=False) + "\n"))


def _describe(a: Action) -> str:
    if a.do == "set":
        return f"set {a.control!r} to {a.value!r}"
    if a.do == "mode":
        return f"mode {a.value}"
    if a.do == "wait":
        return f"wait {a.seconds:g} s" + (f" or until {a.until}" if a.until else "")
    if a.do == "wait_idle":
        return f"wait until idle (at most {a.seconds:g} s)"
    if a.do == "screenshot":
        return f"screenshot {a.name}"
    if a.do == "replay":
        return f"replay {a.file}"
    return a.do
