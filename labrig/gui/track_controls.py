"""The Track mode's settings: the AC drive, the DC voltage programme, and the loop.

The programme is one of the three `labrig track` knows (labrig.measure.programme): a ramp
in V/s (up, down, or up and down for hysteresis), DC steps each held for a time (creep),
or a list of voltages with their dwell times (V@s). Every value is typed with its unit and
checked as it is typed (`fields`), never rewritten; then the programme itself, the
`TrackSettings` and the bench's verdict (the same `plan_start` and `check_track` as the
command line and a campaign's dry run) each add one line when they refuse.

The loop bandwidth is the one setting that can change while a run goes: Enter in its field
(or *Apply now*) hands it to the running plan (`TrackPlan.set_bandwidth`, thread-safe and
recorded). Plain widgets and signals: the window does the running.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import fields

from PySide6.QtCore import QSettings, Signal
from PySide6.QtWidgets import (
    QComboBox,
    QFormLayout,
    QHBoxLayout,
    QPushButton,
    QStackedWidget,
    QVBoxLayout,
    QWidget,
)

from labrig.measure.programme import Programme, dwell_list, ramp, steps
from labrig.measure.tracking import LOCK_LOSS_ANSWERS, TrackSettings
from labrig.models import ConfigError

from .fields import CheckedField, ListField, QuantityField, restore_values, save_values
from .quantity import Bound, Spec, format_value, read_list, read_pairs

#: The programmes, as the combo box names them.
PROGRAMMES = {"ramp": "ramp (V/s)", "steps": "steps with holds", "list": "list of V@s"}
#: Ramp shapes, as the combo box names them (labelled by `labrig track --shape`).
SHAPES = {"up": "up", "down": "down", "updown": "up and down (hysteresis)"}
#: A single hold or dwell longer than this is more likely a slip than a plan.
MAX_HOLD_S = 86_400.0

DEFAULTS = {
    "ac": 150.0,
    "ramp_low": 1000.0,
    "ramp_high": 4000.0,
    "ramp_rate": 20.0,
    "hold": 60.0,
    "bandwidth": 1.0,
    "search_span": 100.0,  # as `labrig track --search-span-Hz`
}
#: What an empty start frequency means.
START_EMPTY = "the model's prediction"
DEFAULT_STEPS = "1000, 2000, 3000"
DEFAULT_LIST = "1000@30, 2500@60, 1500@30"


def loop_update_s(block_size: int, sample_rate_Hz: float) -> float:
    """Seconds between loop updates (windows) at `TrackSettings`' default windows per block."""
    windows = next(f.default for f in fields(TrackSettings) if f.name == "windows_per_block")
    return block_size / int(windows) / sample_rate_Hz  # type: ignore[call-overload]


def track_specs(
    max_hv_V: float,
    why_max: str,
    dc_ramp_V_per_s: float,
    update_s: float,
    max_freq: Bound | None = None,
) -> dict[str, Spec]:
    """What each Track field takes on this bench, each bound with its reason (`max_freq`:
    the highest drive frequency the bench samples, as the Sweep tab's)."""
    hv_lo = Bound(0.0, "the amplifier is unipolar")
    hv_hi = Bound(max_hv_V, why_max)
    time_hi = Bound(MAX_HOLD_S, "a day at most")
    return {
        "ac": Spec(
            "AC amplitude Φ_AC",
            "V",
            Bound(0.0, "the loop needs a drive to follow", inclusive=False),
            hv_hi,
        ),
        "ramp_low": Spec("lowest DC voltage", "V", hv_lo, hv_hi),
        "ramp_high": Spec("highest DC voltage", "V", hv_lo, hv_hi),
        "ramp_rate": Spec(
            "ramp rate",
            "V/s",
            Bound(0.0, "a ramp moves", inclusive=False),
            Bound(dc_ramp_V_per_s, "the bench's DC ramp rate: the DC cannot follow faster"),
        ),
        "hold": Spec("hold each step", "s", Bound(0.0, "a hold takes time", False), time_hi),
        "bandwidth": Spec(
            "loop bandwidth",
            "Hz",
            Bound(0.0, "a loop that does not move does not track", inclusive=False),
            Bound(
                0.25 / update_s,
                f"B·T ≤ 0.25 with a loop update every {update_s * 1e3:g} ms",
            ),
        ),
        "start_freq": Spec(
            "start frequency", "Hz", Bound(0.0, "a frequency is above 0 Hz", False), max_freq
        ),
        "search_span": Spec(
            "search span ±", "Hz", Bound(0.0, "0: no search, fail at once"), max_freq
        ),
        "level": Spec("voltage", "V", hv_lo, hv_hi),
        "dwell": Spec("dwell", "s", Bound(0.0, "a dwell takes time", False), time_hi),
    }


class TrackForm(QWidget):
    """The Track tab: AC, programme (ramp / steps / list), loop bandwidth, loss of lock."""

    changed = Signal()
    #: the user asked to apply this loop bandwidth now (Hz), to the running plan
    bandwidth_requested = Signal(float)

    def __init__(
        self,
        specs: dict[str, Spec],
        check: Callable[[TrackSettings], str | None],
        dc_ramp_V_per_s: float,
        parent=None,
    ) -> None:
        super().__init__(parent)
        self._check = check
        self._ramp = dc_ramp_V_per_s
        self.specs = specs
        self._running = False
        self._cache: tuple[TrackSettings, str | None] | None = None
        self.fields: dict[str, QuantityField] = {
            key: QuantityField(specs[key], DEFAULTS[key]) for key in DEFAULTS
        }
        #: where the acquisition starts (empty: the model's prediction), as `--start-Hz`
        self.start_freq = QuantityField(specs["start_freq"], None, empty=START_EMPTY)
        self.start_freq.edit.setToolTip(
            "where the loop starts acquiring, e.g. a sweep's measured f_r (labrig track "
            "--start-Hz); empty: the model's prediction at the first voltage. The band then "
            "follows the model's course shifted to it. " + self.start_freq.edit.toolTip()
        )
        self.fields["search_span"].edit.setToolTip(
            "an acquisition that finds nothing within the band searches this far either side "
            "of where it started (labrig track --search-span-Hz; 0: fail at once). "
            + self.fields["search_span"].edit.toolTip()
        )
        f = self.fields
        self.steps = ListField(
            "step voltages",
            lambda text: read_list(text, "step voltages", specs["level"]),
            DEFAULT_STEPS,
            "voltages, comma-separated (1000, 2 kV, …)",
        )
        self.dwells = ListField(
            "voltages and dwells",
            lambda text: read_pairs(text, "voltages and dwells", specs["level"], specs["dwell"]),
            DEFAULT_LIST,
            "V@s, comma-separated (1000@30, 2 kV @ 1 min, …)",
        )
        self.programme = QComboBox()
        for key, text in PROGRAMMES.items():
            self.programme.addItem(text, key)
        self.shape = QComboBox()
        for key, text in SHAPES.items():
            self.shape.addItem(text, key)
        self.lock_loss = QComboBox()
        self.lock_loss.addItems(list(LOCK_LOSS_ANSWERS))
        self.lock_loss.setCurrentText("reacquire")
        self.lock_loss.setToolTip(
            "what a loss of lock does: hold (freeze frequency and programme until it is "
            "back), reacquire (search again), stop (end the run, ramped to 0 V)"
        )
        self.apply_button = QPushButton("Apply now")
        self.apply_button.setToolTip("hand the loop bandwidth to the running loop (or Enter)")
        self.apply_button.setEnabled(False)

        self._labels: dict[str, QWidget] = {}
        outer = QVBoxLayout(self)
        form = QFormLayout()
        outer.addLayout(form)
        outer.addStretch(1)
        self._row(form, f["ac"].label, f["ac"])
        self._row(form, "programme", self.programme)
        self.pages = QStackedWidget()
        ramp_page, steps_page, list_page = QWidget(), QWidget(), QWidget()
        ramp_form = QFormLayout(ramp_page)
        for key in ("ramp_low", "ramp_high", "ramp_rate"):
            self._row(ramp_form, f[key].label, f[key])
        self._row(ramp_form, "ramp shape", self.shape)
        steps_form = QFormLayout(steps_page)
        self._row(steps_form, self.steps.label, self.steps)
        self._row(steps_form, f["hold"].label, f["hold"])
        list_form = QFormLayout(list_page)
        self._row(list_form, self.dwells.label, self.dwells)
        for page, layout in ((ramp_page, ramp_form), (steps_page, steps_form),
                             (list_page, list_form)):
            layout.setContentsMargins(0, 0, 0, 0)
            self.pages.addWidget(page)
        form.addRow(self.pages)
        bandwidth = QWidget()
        row = QHBoxLayout(bandwidth)
        row.setContentsMargins(0, 0, 0, 0)
        row.addWidget(f["bandwidth"], 1)
        row.addWidget(self.apply_button)
        form.addRow(f["bandwidth"].label, bandwidth)
        self._labels[f["bandwidth"].label] = f["bandwidth"]
        self._row(form, "on loss of lock", self.lock_loss)
        self._row(form, self.start_freq.label, self.start_freq)
        self._row(form, f["search_span"].label, f["search_span"])

        for field in self._checked_fields():
            field.changed.connect(self._changed)
        for combo in (self.programme, self.shape, self.lock_loss):
            combo.currentIndexChanged.connect(self._changed)
        self.programme.currentIndexChanged.connect(self.pages.setCurrentIndex)
        f["bandwidth"].submitted.connect(self._apply)
        self.apply_button.clicked.connect(self._apply)

    def _row(self, form: QFormLayout, label: str, widget: QWidget) -> None:
        form.addRow(label, widget)
        self._labels[label] = widget

    def controls_by_label(self) -> dict[str, QWidget]:
        """Every Track control under the label a person reads beside it."""
        return dict(self._labels)

    def _checked_fields(self) -> list[CheckedField]:
        return [*self.fields.values(), self.start_freq, self.steps, self.dwells]

    # -- the settings ---------------------------------------------------------------------
    @property
    def kind(self) -> str:
        """The chosen programme: "ramp", "steps" or "list"."""
        return str(self.programme.currentData())

    def _shown_fields(self) -> list[CheckedField]:
        f = self.fields
        chosen: list[CheckedField] = {
            "ramp": [f["ramp_low"], f["ramp_high"], f["ramp_rate"]],
            "steps": [self.steps, f["hold"]],
            "list": [self.dwells],
        }[self.kind]
        return [f["ac"], *chosen, f["bandwidth"], self.start_freq, f["search_span"]]

    def _programme(self) -> Programme:
        """The programme the fields describe (their values are valid); ConfigError if the
        programme itself makes no sense (a ramp whose ends agree, …)."""
        f = self.fields
        if self.kind == "ramp":
            low, high = f["ramp_low"].value(), f["ramp_high"].value()
            if not low < high:  # type: ignore[operator]
                raise ConfigError(
                    f"lowest DC voltage {format_value(low, 'V')} must be below the highest "  # type: ignore[arg-type]
                    f"{format_value(high, 'V')} (the ramp shape sets the direction)"  # type: ignore[arg-type]
                )
            return ramp(
                low,  # type: ignore[arg-type]
                high,  # type: ignore[arg-type]
                f["ramp_rate"].value(),  # type: ignore[arg-type]
                str(self.shape.currentData()),
            )
        if self.kind == "steps":
            return steps(list(self.steps.value()), f["hold"].value(), self._ramp)  # type: ignore[arg-type]
        return dwell_list(list(self.dwells.value()), self._ramp)

    def _settings(self, film_zeta: float | None = None) -> tuple[TrackSettings | None, list[str]]:
        problems = [p for p in (field.problem() for field in self._shown_fields()) if p]
        if problems:
            return None, problems
        try:
            settings = TrackSettings(
                ac_V=self.fields["ac"].value(),  # type: ignore[arg-type]
                programme=self._programme(),
                bandwidth_Hz=self.fields["bandwidth"].value(),  # type: ignore[arg-type]
                on_lock_loss=self.lock_loss.currentText(),
                start_hz=self.start_freq.value(),
                search_span_Hz=self.fields["search_span"].value(),  # type: ignore[arg-type]
                film_zeta=film_zeta,
            )
        except ConfigError as exc:
            return None, [str(exc)]
        cached = self._cache
        if cached is None or cached[0] != settings:
            self._cache = cached = (settings, self._check(settings))
        return settings, [cached[1]] if cached[1] else []

    def problems(self) -> list[str]:
        """Every reason the settings cannot run, one line each (empty: they can)."""
        return self._settings()[1]

    def settings(self, film_zeta: float | None = None) -> TrackSettings | None:
        """The tracking run the fields describe (the film's state at its start given), or
        None while any problem stands."""
        settings, problems = self._settings(film_zeta)
        return None if problems else settings

    def describe(self, s: TrackSettings) -> str:
        """The run in a few words (the message log)."""
        p = s.programme
        start = f"{s.start_hz:g} Hz" if s.start_hz is not None else START_EMPTY
        return (
            f"{p.kind} {p.text}, {s.ac_V:g} V AC, loop bandwidth {s.bandwidth_Hz:g} Hz, "
            f"on loss of lock: {s.on_lock_loss}, starting at {start} "
            f"(search ±{s.search_span_Hz:g} Hz)"
        )

    # -- the bandwidth while running -------------------------------------------------------
    def _apply(self) -> None:
        if not self._running:
            return
        value = self.fields["bandwidth"].value()
        if value is not None and math.isfinite(value):
            self.bandwidth_requested.emit(float(value))

    def set_running(self, running: bool, enabled: bool = True) -> None:
        """While a tracking run goes only the loop bandwidth can change."""
        self._running = running and enabled
        for field in self._checked_fields():
            field.setEnabled(enabled and (not running or field is self.fields["bandwidth"]))
        for combo in (self.programme, self.shape, self.lock_loss):
            combo.setEnabled(enabled and not running)
        self.apply_button.setEnabled(self._running)

    def _changed(self, *_: object) -> None:
        self.changed.emit()

    # -- persistence ----------------------------------------------------------------------
    def save(self, store: QSettings) -> None:
        save_values(store, "track", self.fields, self._combos())
        store.setValue("track/steps", self.steps.text())
        store.setValue("track/list", self.dwells.text())
        if self.start_freq.problem() is None:  # empty is kept too: the model's prediction
            store.setValue("track/start_freq", self.start_freq.text())

    def restore(self, store: QSettings) -> None:
        """The saved values, each shown as saved (invalid on this bench: shown so)."""
        restore_values(store, "track", self.fields, self._combos())
        for key, field in (("steps", self.steps), ("list", self.dwells),
                           ("start_freq", self.start_freq)):
            text = store.value(f"track/{key}")
            if isinstance(text, str):
                field.set_text(text)

    def _combos(self) -> dict[str, QComboBox]:
        return {"programme": self.programme, "shape": self.shape, "lock_loss": self.lock_loss}
