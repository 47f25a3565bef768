"""The model the window shows: which model, the film's creep history, and its one value.

The window shows one model value at a time (the spectrum's header, the sweep readout, the
★ of Fig. 3). `ModelProvider` holds what that value depends on and outlives every run: the
chosen model (the bench's full model or the paper's published cubic), the film's creep
history (`FilmHistory`, fed with the measured HV block by block) and the Fig. 3 curve at
the film's present state (recomputed at most every `CURVE_EVERY_S`: 31 equilibria, tens of
milliseconds of the Qt thread). Plain Python (no Qt), so it is tested without a window.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence

import numpy as np

from labrig.bench.instruments import Bench
from labrig.measure.measurement import DEFAULT_Q, predict
from labrig.measure.sweep import Resonator
from labrig.models import ActuatorModel, FullModel, published_cubic
from labrig.session.records import Point

from .film import FilmHistory
from .overlay import DriftCurves, ModelValue, drift_curves, model_value, response_complex

#: Seconds between recomputing the Fig. 3 curve at the film's present creep state.
CURVE_EVERY_S = 10.0
#: Points of the Fig. 3 curve at the present creep state (the relaxed one has 81).
PRESENT_CURVE_POINTS = 31


class ModelProvider:
    """The chosen model, its film history and the value shown for a drive."""

    def __init__(
        self, bench: Callable[[], Bench], band_Hz: Callable[[], tuple[float, float]]
    ) -> None:
        self._bench = bench
        self._band_Hz = band_Hz  # the sweep's (start, stop): a resonator when the model has none
        self.model: ActuatorModel = bench().model
        self.name = "full"
        self.film = FilmHistory(self.model)
        self.value: ModelValue | None = None  # the value shown now
        self._curve_at = 0.0
        self._curve_zeta: float | None = None

    # -- the model's answers -----------------------------------------------------------------
    def resonator(self, dc_V: float) -> Resonator:
        """The bench's predicted resonance at `dc_V` (the sweep band's middle without one)."""
        pred = predict(self._bench(), dc_V)
        if pred is None:
            lo, hi = self._band_Hz()
            return Resonator(0.5 * (lo + hi), DEFAULT_Q)
        return Resonator(pred.resonance_Hz, pred.q)

    def damping(self, dc_V: float) -> float:
        """The damping ratio ζ_d = 1/(2Q) of the predicted resonance at `dc_V`."""
        return 1.0 / (2.0 * self.resonator(dc_V).q)

    def value_at(self, dc_V: float) -> ModelValue:
        """The live-overlay value at `dc_V` with the film at its present creep state."""
        state = self.film.state()
        return model_value(self.model, dc_V, state.zeta, state.text)

    def at_drive_um(self, dc_V: float, ac_V: float, freq_Hz: float, zeta: float) -> float | None:
        """The model's displacement amplitude (µm) at the drive frequency, or None."""
        h = response_complex(self.model, dc_V, np.array([freq_Hz]), self.damping(dc_V), zeta)
        amp = float(np.abs(h[0]) * ac_V * 1e6)
        return amp if math.isfinite(amp) else None

    def present_curves(self, value: ModelValue) -> DriftCurves | None:
        """Fig. 3's curve at the film's present creep state, when it is due again (else
        None: keep the one drawn)."""
        now = time.monotonic()
        if self._curve_zeta is not None and (
            now - self._curve_at <= CURVE_EVERY_S or abs(value.zeta - self._curve_zeta) <= 1e-4
        ):
            return None
        self._curve_at, self._curve_zeta = now, value.zeta
        limit = self._bench().config.limits.max_hv_V
        return drift_curves(self.model, limit, PRESENT_CURVE_POINTS, value.zeta)

    def relaxed_curves(self) -> DriftCurves:
        """Fig. 3's curves with the film relaxed (ζ = λ1p), over the bench's whole range."""
        return drift_curves(self.model, self._bench().config.limits.max_hv_V)

    def value_for_run(
        self, dc_V: float, points: Sequence[Point], point_zeta: Sequence[float], fr_Hz: float
    ) -> ModelValue:
        """The value a finished sweep is compared with: the film's state when the sweep
        measured the point nearest its fitted resonance `fr_Hz`."""
        shown = points[: len(point_zeta)]
        nearest = min(range(len(shown)), key=lambda i: abs(shown[i].frequency_Hz - fr_Hz))
        zeta = point_zeta[nearest]
        creep = f"dashpot ξ = {zeta:.4f} when the sweep passed f_r"
        return model_value(self.model, dc_V, zeta, creep)

    # -- choices ------------------------------------------------------------------------------
    def relax(self) -> None:
        """The film is relaxed now: its creep history starts again."""
        self.film.reset("'film relaxed' was chosen")
        self._curve_zeta = None

    def choose(self, name: str) -> bool:
        """The full model or the paper's published cubic; False when it is already chosen.
        Raises ModelError or ConfigError when the actuator cannot have it."""
        if name == self.name:
            return False
        actuator = self._bench().config.actuator
        model: ActuatorModel = FullModel(actuator) if name == "full" else published_cubic(actuator)
        self._use(model, name, f"the {name} model was chosen (relaxed then)")
        return True

    def mount(self, bench: Bench, why: str) -> None:
        """A new actuator: its bench's full model, with a relaxed film."""
        self._use(bench.model, "full", why)

    def _use(self, model: ActuatorModel, name: str, why: str) -> None:
        self.model, self.name = model, name
        self.film = FilmHistory(model, why)
        self._curve_zeta = None
