"""Controls: the measurement's settings with their estimate, the run buttons, and the status.

The settings are typed values with units (`QuantityField`): a value is taken exactly as
typed, or shown invalid with its allowed range and the reason, never clamped; settings
that contradict each other (settle minimum above its maximum, stop below start) are
listed in one line each, then what the command line refuses, with its line: the sweep
checks of `labrig sweep` (`labrig.measure.sweep_checks.check_sweep`: the sweep's own
sense, the sample rate and the amplifier's bandwidth, the safety guard, the AC floor the
lock-in resolves) and its run-time limit (longer than a day needs the box that stands for
`--yes`). Start stays disabled while any stands.

Modes are tabs: *Sweep* and *Track* (`track_controls.TrackForm`); the run buttons and the
status are shared, and while a run goes the other mode's tab is closed. The emergency stop
is not here: it is in the window's top bar, always visible.
"""

from __future__ import annotations

from collections.abc import Callable

from PySide6.QtCore import QSettings, Qt, Signal
from PySide6.QtWidgets import (
    QCheckBox,
    QComboBox,
    QFormLayout,
    QGridLayout,
    QGroupBox,
    QLabel,
    QProgressBar,
    QPushButton,
    QTabWidget,
    QVBoxLayout,
    QWidget,
)

from labrig.measure.sweep import IntegrateRules, SettleRules, SweepSettings
from labrig.measure.sweep_checks import MAX_RUN_S, SweepCheck, duration_text, too_long
from labrig.measure.track_run import estimated_s as track_estimated_s
from labrig.measure.tracking import TrackSettings

from .fields import QuantityField, restore_values, save_values
from .quantity import Bound, Spec, format_value
from .style import PROBLEM_TEXT_STYLE
from .track_controls import TrackForm

#: The Sweep tab's settings before the user changes them: the paper's measured DC (2150 V)
#: with 100 V AC and the adaptive plan. Measured on the shipped virtual bench, in the window
#: (the idle monitor before the sweep gives each run its own noise) and with `labrig sweep`
#: (seeds 0-3): a single uniform pass right after the DC step leaves the film's creep in the
#: residuals (the fit ends "creep-unresolved" or "model-mismatch", or warns that the
#: crossing's drift is not in the uncertainty); the adaptive plan measures the resonance
#: twice and fits the drift, but what is left of the creep's curvature grows with the
#: response, and the points' errors do not: at 200 V AC model-mismatch on 2 seeds of 3,
#: at 150 V AC on 2 window runs of 6, at 100 V AC on none.
DEFAULTS = SweepSettings(
    dc_V=2150.0, ac_V=100.0, start_hz=200.0, stop_hz=290.0, points=25, mode="adaptive"
)
#: What the adaptive mode does with `points`, shown under the estimate.
ADAPTIVE_NOTE = (
    "adaptive mode: it chooses its own points (a coarse pass, then where the fit needs "
    "them, at most {max_points}); “points” applies to the uniform mode"
)
#: The longest a single settle or integrate rule may ask for (a sweep of many points
#: would otherwise run for days on one typo).
MAX_RULE_S = 600.0
#: Keyboard shortcuts of the run buttons (the emergency stop is Esc and F12).
START_KEY, PAUSE_KEY, ABORT_KEY = "F5", "F6", "F8"
#: The measurement modes, in the order of their tabs.
MODES = ("sweep", "track")
#: Sweep-table keys (as `sweep_checks` names a refused setting) and the field holding each.
SWEEP_KEYS = {
    "dc_V": "dc",
    "ac_V": "ac",
    "start_hz": "start",
    "stop_hz": "stop",
    "points": "points",
    "settle.min_s": "settle_min",
    "settle.min_cycles": "settle_cycles",
    "settle.ring_constants": "settle_ring",
    "settle.converge_tol": "settle_tol",
    "settle.max_s": "settle_max",
    "integrate.min_s": "int_min",
    "integrate.min_cycles": "int_cycles",
    "integrate.target_rel_stderr": "int_target",
    "integrate.max_s": "int_max",
}
#: The run-time limit's box: the window's `--yes`.
LONG_RUN_TEXT = f"run it although it takes longer than {duration_text(MAX_RUN_S)} (--yes)"


def format_duration(seconds: float) -> str:
    if seconds < 90:
        return f"{seconds:.0f} s"
    minutes, sec = divmod(round(seconds), 60)
    if minutes < 90:
        return f"{minutes} min {sec:02d} s"
    hours, minutes = divmod(minutes, 60)
    return f"{hours} h {minutes:02d} min"


def sampled_frequency(sample_rate_Hz: float, max_freq_Hz: float | None = None) -> Bound:
    """The highest drive frequency the bench samples well: 8 samples per cycle."""
    top = sample_rate_Hz / 8 if max_freq_Hz is None else max_freq_Hz
    return Bound(top, f"at least 8 samples per cycle at {sample_rate_Hz / 1e3:g} kS/s")


def sweep_specs(
    max_hv_V: float, why_max: str, max_freq_Hz: float, sample_rate_Hz: float
) -> dict[str, Spec]:
    """What each sweep field takes on this bench, each bound with its reason."""
    hv_hi = Bound(max_hv_V, why_max)
    f_lo = Bound(0.0, "a frequency is above 0 Hz", inclusive=False)
    f_hi = sampled_frequency(sample_rate_Hz, max_freq_Hz)
    rule_hi = Bound(MAX_RULE_S, "10 min per point at most")
    t_pos = Bound(0.0, "a time above 0 s", inclusive=False)
    t_any = Bound(0.0, "a time is not negative")
    fraction = Bound(1.0, "a fraction below 1", inclusive=False)
    return {
        "dc": Spec("DC voltage Φ_DC", "V", Bound(0.0, "the amplifier is unipolar"), hv_hi),
        "ac": Spec(
            "AC amplitude Φ_AC",
            "V",
            Bound(0.0, "without an AC drive there is nothing to measure", inclusive=False),
            hv_hi,
        ),
        "start": Spec("start frequency", "Hz", f_lo, f_hi),
        "stop": Spec("stop frequency", "Hz", f_lo, f_hi),
        "points": Spec(
            "points",
            "",
            Bound(2, "a sweep has at least 2 points"),
            Bound(100_000, "at most 100000 points"),
            integer=True,
        ),
        "settle_min": Spec("settle at least", "s", t_any, rule_hi),
        "settle_cycles": Spec(
            "settle cycles at least", "", Bound(0.0, "a count is not negative"), Bound(1e4, "")
        ),
        "settle_ring": Spec(
            "ring-down constants ×Q/πf",
            "",
            Bound(0.0, "a count is not negative"),
            Bound(20.0, "e^-20 is far below any noise"),
        ),
        "settle_tol": Spec(
            "settled when within", "", Bound(0.0, "a tolerance above 0", False), fraction
        ),
        "settle_max": Spec("settle at most", "s", t_pos, rule_hi),
        "int_min": Spec("integrate at least", "s", t_pos, rule_hi),
        "int_cycles": Spec(
            "integrate cycles at least",
            "",
            Bound(1.0, "the lock-in needs a whole cycle"),
            Bound(1e5, ""),
        ),
        "int_target": Spec(
            "until relative error", "", Bound(0.0, "a target above 0", False), fraction
        ),
        "int_max": Spec("integrate at most", "s", t_pos, rule_hi),
    }


class BreakableLabel(QLabel):
    """A wrapping label whose text may break after a path's separators (a long file name
    wraps instead of widening the dock); `text()` is the text as set."""

    def __init__(self, text: str = "") -> None:
        super().__init__()
        self.setWordWrap(True)
        self.setText(text)

    def setText(self, text: str) -> None:
        self._plain = text
        super().setText(text.replace("/", "/\u200b").replace("-", "-\u200b"))

    def text(self) -> str:
        return self._plain


class ControlPanel(QWidget):
    """Measurement settings (a tab per mode), Start/Pause/Resume/Abort, the run's status."""

    start_requested = Signal()
    pause_requested = Signal()
    resume_requested = Signal()
    abort_requested = Signal()
    settings_changed = Signal()
    measurement_changed = Signal(str)  # "sweep" or "track": the tab the user chose

    def __init__(
        self,
        specs: dict[str, Spec],
        dc_ramp_V_per_s: float,
        check_sweep: Callable[[SweepSettings], SweepCheck],
        track: TrackForm,
        parent=None,
    ) -> None:
        super().__init__(parent)
        self._ramp = dc_ramp_V_per_s
        self._check_sweep = check_sweep
        self._checked: SweepCheck | None = None  # the last check (settings, estimate, verdict)
        self.track = track
        self._running = False
        self._running_mode: str | None = None
        self._refusal: str | None = None  # why Start is refused besides the settings
        d, s, i = DEFAULTS, DEFAULTS.settle, DEFAULTS.integrate
        values = {
            "dc": d.dc_V,
            "ac": d.ac_V,
            "start": d.start_hz,
            "stop": d.stop_hz,
            "points": d.points,
            "settle_min": s.min_s,
            "settle_cycles": s.min_cycles,
            "settle_ring": s.ring_constants,
            "settle_tol": s.converge_tol,
            "settle_max": s.max_s,
            "int_min": i.min_s,
            "int_cycles": i.min_cycles,
            "int_target": i.target_rel_stderr,
            "int_max": i.max_s,
        }
        self.fields = {key: QuantityField(specs[key], values[key]) for key in specs}
        f = self.fields
        self.dc, self.ac, self.start, self.stop = f["dc"], f["ac"], f["start"], f["stop"]
        self.points = f["points"]
        self.spacing = QComboBox()
        self.spacing.addItems(["linear", "log"])
        self.mode = QComboBox()
        self.mode.addItems(["uniform", "adaptive"])
        self.mode.setCurrentText(DEFAULTS.mode)
        self.estimate = QLabel()
        self.estimate.setWordWrap(True)
        self.problem_label = QLabel()
        self.problem_label.setWordWrap(True)
        self.problem_label.setStyleSheet(PROBLEM_TEXT_STYLE)
        self.problem_label.setVisible(False)

        sweep_tab = QWidget()
        form = QFormLayout(sweep_tab)
        self._labels: dict[str, QWidget] = {}
        for key in ("dc", "ac", "start", "stop", "points"):
            self._row(form, f[key].spec.label, f[key])
        self._row(form, "spacing", self.spacing)
        self._row(form, "mode", self.mode)  # the CLI's --mode (decision 0043)
        rules = QGroupBox("Settle and integrate (per point)")
        grid = QFormLayout(rules)
        for key in (
            "settle_min",
            "settle_cycles",
            "settle_ring",
            "settle_tol",
            "settle_max",
            "int_min",
            "int_cycles",
            "int_target",
            "int_max",
        ):
            self._row(grid, f[key].spec.label, f[key])
        form.addRow(rules)
        self.modes = QTabWidget()
        self.modes.addTab(sweep_tab, "Sweep")
        self.modes.addTab(track, "Track")
        self.allow_long = QCheckBox(LONG_RUN_TEXT)
        self.allow_long.setVisible(False)

        # -- run buttons
        self.start_button = QPushButton(f"▶ Start  ({START_KEY})")
        self.pause_button = QPushButton(f"❚❚ Pause  ({PAUSE_KEY})")
        self.resume_button = QPushButton(f"▶ Resume  ({PAUSE_KEY})")
        self.abort_button = QPushButton(f"■ Abort: ramp to 0 V  ({ABORT_KEY})")
        self.start_button.setStyleSheet("font-weight:bold; font-size:12pt; padding:6px;")
        self.start_button.clicked.connect(self.start_requested)
        self.pause_button.clicked.connect(self.pause_requested)
        self.resume_button.clicked.connect(self.resume_requested)
        self.abort_button.clicked.connect(self.abort_requested)
        buttons = QGridLayout()
        buttons.addWidget(self.start_button, 0, 0, 1, 2)
        buttons.addWidget(self.pause_button, 1, 0)
        buttons.addWidget(self.resume_button, 1, 1)
        buttons.addWidget(self.abort_button, 2, 0, 1, 2)

        # -- status
        self.progress = QProgressBar()
        self.progress.setFormat("%v of %m points")
        self.progress.setRange(0, 1)
        self.progress.setValue(0)
        self.state_label = QLabel("idle")
        self.state_label.setWordWrap(True)
        self.margin_label = QLabel("–")
        self.margin_label.setWordWrap(True)
        self.time_left_label = QLabel("–")
        self.file_label = BreakableLabel("–")  # a long path wraps at its separators
        self.file_label.setTextInteractionFlags(Qt.TextInteractionFlag.TextSelectableByMouse)
        status = QGroupBox("Status")
        sform = QFormLayout(status)
        sform.addRow("run", self.state_label)
        sform.addRow("progress", self.progress)
        sform.addRow("time left", self.time_left_label)
        sform.addRow("output write-ahead", self.margin_label)
        sform.addRow("recording", self.file_label)

        # two parts: the settings (they may scroll) and the run's buttons and status (the
        # window keeps these in view under the settings)
        self.settings_part = QWidget()
        top = QVBoxLayout(self.settings_part)
        top.setContentsMargins(0, 0, 0, 0)
        top.addWidget(self.modes)
        top.addWidget(self.estimate)
        top.addWidget(self.allow_long)
        top.addWidget(self.problem_label)
        self.run_part = QWidget()
        bottom = QVBoxLayout(self.run_part)
        bottom.setContentsMargins(0, 0, 0, 0)
        bottom.addLayout(buttons)
        bottom.addWidget(status)
        layout = QVBoxLayout(self)
        layout.addWidget(self.settings_part)
        layout.addWidget(self.run_part)
        layout.addStretch(1)

        for field in self.fields.values():
            field.changed.connect(self._changed)
        for combo in (self.spacing, self.mode):
            combo.currentIndexChanged.connect(self._changed)
        track.changed.connect(self._changed)
        self.allow_long.toggled.connect(self._changed)
        self.modes.currentChanged.connect(self._mode_changed)
        self.set_running(False, False)
        self._changed()

    def _row(self, form: QFormLayout, label: str, widget: QWidget) -> None:
        form.addRow(label, widget)
        self._labels[label] = widget

    def controls_by_label(self, measurement: str | None = None) -> dict[str, QWidget]:
        """Every settings control of a mode's tab (None: the one shown) under the label a
        person reads beside it, and the run-time box."""
        mode = measurement or self.measurement
        out = dict(self._labels) if mode == "sweep" else self.track.controls_by_label()
        out[LONG_RUN_TEXT] = self.allow_long
        return out

    # -- the mode ---------------------------------------------------------------------------
    @property
    def measurement(self) -> str:
        """The mode of the tab shown: "sweep" or "track"."""
        return MODES[max(0, self.modes.currentIndex())]

    def set_measurement(self, mode: str) -> None:
        if mode not in MODES:
            raise ValueError(f"mode {mode!r}: choose one of {', '.join(MODES)}")
        self.modes.setCurrentIndex(MODES.index(mode))

    def _mode_changed(self, _index: int) -> None:
        self._changed()
        self.measurement_changed.emit(self.measurement)

    # -- settings ---------------------------------------------------------------------------
    def problems(self) -> list[str]:
        """Every reason the shown mode's settings cannot run, one line each (empty: they
        can), the run-time limit included."""
        out = self.track.problems() if self.measurement == "track" else self._sweep_problems()
        if not out:
            long = self._too_long()
            if long:
                out.append(long)
        return out

    def _too_long(self) -> str | None:
        estimate = self.estimated_s()
        long = too_long(estimate) if estimate is not None else None
        self.allow_long.setVisible(long is not None or self.allow_long.isChecked())
        if long is None or self.allow_long.isChecked():
            return None
        return f"{long} (here: tick “{LONG_RUN_TEXT}”)"

    def _sweep_problems(self) -> list[str]:
        out = [p for p in (field.problem() for field in self.fields.values()) if p]
        if out:
            return out
        v = {key: field.value() for key, field in self.fields.items()}
        if not v["stop"] > v["start"]:  # type: ignore[operator]
            out.append(
                f"stop frequency {format_value(v['stop'], 'Hz')} must be above the start "  # type: ignore[arg-type]
                f"frequency {format_value(v['start'], 'Hz')}"  # type: ignore[arg-type]
            )
        for lo, hi in (("settle_min", "settle_max"), ("int_min", "int_max")):
            if v[lo] > v[hi]:  # type: ignore[operator]
                out.append(
                    f"{self.fields[lo].spec.label} {format_value(v[lo], 's')} is more than "  # type: ignore[arg-type]
                    f"{self.fields[hi].spec.label} {format_value(v[hi], 's')}"  # type: ignore[arg-type]
                )
        cycle = 1.0 / v["start"]  # type: ignore[operator]
        if cycle > v["int_max"]:  # type: ignore[operator]
            out.append(
                f"one cycle at the start frequency {format_value(v['start'], 'Hz')} takes "  # type: ignore[arg-type]
                f"{cycle:.3g} s, longer than integrate at most {format_value(v['int_max'], 's')}"  # type: ignore[arg-type]
            )
        if out:
            return out
        refusal = self._check().refusal
        if refusal is not None:
            key = SWEEP_KEYS.get(refusal.key or "")
            name = self.fields[key].spec.label if key else refusal.key
            out.append(refusal.text(name))
        return out

    def _check(self) -> SweepCheck:
        """`check_sweep` of the fields' sweep, once per distinct sweep."""
        s = self._sweep()
        if self._checked is None or self._checked.settings != s:
            self._checked = self._check_sweep(s)
        return self._checked

    def settings(self) -> SweepSettings | None:
        """The sweep the fields describe, or None while any problem stands."""
        if self._sweep_problems() or self._too_long():
            return None
        return self._sweep()

    def track_settings(self, film_zeta: float | None = None) -> TrackSettings | None:
        """The tracking run the Track tab describes, or None while any problem stands."""
        if self.track.problems() or self._too_long():
            return None
        return self.track.settings(film_zeta)

    def _sweep(self) -> SweepSettings:
        """The sweep of the fields' values (each valid on its own)."""
        v = {key: field.value() for key, field in self.fields.items()}
        return SweepSettings(
            dc_V=v["dc"],  # type: ignore[arg-type]
            ac_V=v["ac"],  # type: ignore[arg-type]
            start_hz=v["start"],  # type: ignore[arg-type]
            stop_hz=v["stop"],  # type: ignore[arg-type]
            points=int(v["points"]),  # type: ignore[arg-type]
            spacing=self.spacing.currentText(),
            mode=self.mode.currentText(),
            settle=SettleRules(
                min_s=v["settle_min"],  # type: ignore[arg-type]
                min_cycles=v["settle_cycles"],  # type: ignore[arg-type]
                ring_constants=v["settle_ring"],  # type: ignore[arg-type]
                converge_tol=v["settle_tol"],  # type: ignore[arg-type]
                max_s=v["settle_max"],  # type: ignore[arg-type]
            ),
            integrate=IntegrateRules(
                min_s=v["int_min"],  # type: ignore[arg-type]
                min_cycles=v["int_cycles"],  # type: ignore[arg-type]
                target_rel_stderr=v["int_target"],  # type: ignore[arg-type]
                max_s=v["int_max"],  # type: ignore[arg-type]
            ),
        )

    def set_settings(self, s: SweepSettings) -> None:
        f = self.fields
        for key, value in (
            ("dc", s.dc_V),
            ("ac", s.ac_V),
            ("start", s.start_hz),
            ("stop", s.stop_hz),
            ("points", s.points),
            ("settle_min", s.settle.min_s),
            ("settle_cycles", s.settle.min_cycles),
            ("settle_ring", s.settle.ring_constants),
            ("settle_tol", s.settle.converge_tol),
            ("settle_max", s.settle.max_s),
            ("int_min", s.integrate.min_s),
            ("int_cycles", s.integrate.min_cycles),
            ("int_target", s.integrate.target_rel_stderr),
            ("int_max", s.integrate.max_s),
        ):
            f[key].set_value(value)
        self.spacing.setCurrentText(s.spacing)
        self.mode.setCurrentText(s.mode)

    def value_of(self, key: str) -> float | None:
        return self.fields[key].value()

    def estimated_s(self) -> float | None:
        """The shown mode's estimate, DC ramp up and down included (None while invalid):
        a sweep's as `labrig sweep` estimates it, a tracking run's as `run_track` does."""
        if self.measurement == "track":
            s = self.track.settings()
            return None if s is None else track_estimated_s(s, self._ramp)
        if self._sweep_problems():
            return None
        return self._check().estimated_s

    def set_refusal(self, reason: str | None) -> None:
        """A reason outside the settings that Start is refused (an unacknowledged E-stop,
        HV measured on the output …), shown with the settings' problems."""
        if reason != self._refusal:
            self._refusal = reason
            self._changed()

    def _changed(self, *_: object) -> None:
        problems = self.problems()
        total = self.estimated_s()
        if total is None:
            self.estimate.setText("")
        elif self.measurement == "track":
            s = self.track.settings()
            assert s is not None
            self.estimate.setText(
                f"estimated duration <b>≈ {format_duration(total)}</b> (the programme "
                f"{format_duration(s.programme.duration_s)}, the DC ramp at {self._ramp:g} V/s "
                f"in and out, ≈ 3 s to acquire the lock; the programme waits while the loop "
                f"is not locked)"
            )
        else:
            ramp = self._sweep().dc_V / self._ramp
            self.estimate.setText(
                f"estimated duration <b>≥ {format_duration(total)}</b> "
                f"(the rules' minimum settle and integrate times, the drive's latency per "
                f"point, and the DC ramp at {self._ramp:g} V/s: {ramp:.1f} s up and down; "
                f"slow settling adds more)"
            )
        if self.measurement == "sweep" and self.mode.currentText() == "adaptive":
            note = ADAPTIVE_NOTE.format(max_points=DEFAULTS.max_points)
            self.estimate.setText(f"{self.estimate.text()}<br>{note}")
        lines = list(problems)
        if self._refusal:
            lines.append(self._refusal)
        if not lines:
            text = ""
        elif len(lines) == 1:
            text = "Cannot start: " + lines[0]
        else:
            text = "Cannot start:\n• " + "\n• ".join(lines)
        self.problem_label.setText(text)
        self.problem_label.setVisible(bool(lines))
        self._update_buttons()
        self.settings_changed.emit()

    def start_refusal(self) -> str | None:
        """Why Start is refused now (one line), or None."""
        problems = self.problems()
        if problems:
            return problems[0]
        return self._refusal

    def save(self, store: QSettings) -> None:
        save_values(store, "sweep", self.fields, {"spacing": self.spacing, "mode": self.mode})
        store.setValue("controls/measurement", self.measurement)
        self.track.save(store)

    def restore(self, store: QSettings) -> None:
        """The saved values, each shown as saved (invalid on this bench: shown so)."""
        restore_values(store, "sweep", self.fields, {"spacing": self.spacing, "mode": self.mode})
        self.track.restore(store)
        mode = str(store.value("controls/measurement", self.measurement))
        if mode in MODES:
            self.set_measurement(mode)

    # -- state ------------------------------------------------------------------------------
    def set_running(
        self, running: bool, paused: bool, enabled: bool = True, mode: str | None = None
    ) -> None:
        """Enable what makes sense now (and nothing while the bench is a replay); while a
        run of `mode` goes, the other mode's tab is closed."""
        state = (running, paused, enabled, mode)
        if state == getattr(self, "_state", None):
            return  # called every frame: only a change does anything
        self._state = state
        self._running = running
        self._enabled = enabled
        self._running_mode = mode if running else None
        self.pause_button.setEnabled(enabled and running and not paused)
        self.resume_button.setEnabled(enabled and running and paused)
        self.abort_button.setEnabled(enabled and running)
        for field in self.fields.values():
            field.setEnabled(enabled and not running)
        for combo in (self.spacing, self.mode):
            combo.setEnabled(enabled and not running)
        self.allow_long.setEnabled(enabled and not running)
        sweeping = running and mode != "track"
        self.track.set_running(running and mode == "track", enabled and not sweeping)
        for i, name in enumerate(MODES):
            self.modes.setTabEnabled(i, not running or mode is None or name == mode)
        self._update_buttons()

    def _update_buttons(self) -> None:
        enabled = getattr(self, "_enabled", True)
        ok = self.start_refusal() is None
        self.start_button.setEnabled(enabled and not self._running and ok)
