"""The model's resonance along a measured voltage history, with the dashpot integrated.

The film's viscous branch ζ creeps under the voltage with τ ≈ 50 s (models.creep), so the
resonance at time t depends on the whole history Φ_DC(0…t), not on Φ_DC(t) alone. A
tracking run gives that history as it goes (the measured DC of each window); this module
integrates the quasi-static dashpot equation ζ̇ = dashpot_rate(λ_eq(Φ_DC(t), ζ), ζ) along
it with Heun's method (Φ_DC linear between the given times; the creep is five orders of
magnitude slower than a window, so one step per window is far inside the method's
accuracy) and returns the resonance for the present state.

The method is the "live-overlay" scene's (labrig.measure.method_choice, as for the GUI's
sweep overlay): for the paper's actuator the small-signal frequency, evaluated at the
integrated ζ. Should a scene choose a slower method, it is evaluated at the fresh film
(cached per 10 V) and shifted by the small-signal creep, as the sweeps' comparison does.
Cost: two equilibria per step (≈ 0.3 ms).
"""

from __future__ import annotations

import math
from functools import lru_cache

from labrig.measure.method_choice import scene_method
from labrig.models import ActuatorModel, equilibrium
from labrig.models.methods import OperatingPoint, resonance

SCENE = "live-overlay"
#: Longest Heun step; a longer interval is split (a gap while paused, say).
MAX_STEP_S = 0.5


def history_method(
    model: ActuatorModel, dc_V: float, ac_V: float, damping: float, scene: str = SCENE
) -> tuple[str, str]:
    """(method, why) the scene chooses for the overlay at this drive."""
    return scene_method(scene, model, OperatingPoint(dc_V=dc_V, ac_V=ac_V, damping=damping))


class ModelAlongHistory:
    """Feed (t, Φ_DC) in time order; get the model's resonance at each."""

    def __init__(
        self,
        model: ActuatorModel,
        method: str,
        ac_V: float,
        damping: float,
        zeta0: float | None = None,
    ) -> None:
        """`method`: from `history_method` (recorded with the session, so a replay uses
        the same one whatever method table it finds)."""
        self.model = model
        self.method = method
        self.zeta0 = model.zeta_default if zeta0 is None else float(zeta0)
        self.zeta = self.zeta0
        self.time_s = 0.0
        self.dc_V = 0.0
        self._op = OperatingPoint(dc_V=0.0, ac_V=ac_V, damping=damping)
        self._cache = lru_cache(maxsize=512)(self._fresh)

    def advance(self, t_s: float, dc_V: float) -> float:
        """Integrate ζ from the last time to `t_s` (Φ_DC linear in between) and return the
        model's resonance (Hz) at `dc_V` there."""
        dt_total = t_s - self.time_s
        if dt_total < 0:
            raise ValueError(f"model history: time {t_s!r} s is before {self.time_s!r} s")
        steps = max(1, math.ceil(dt_total / MAX_STEP_S)) if dt_total > 0 else 0
        t0, v0 = self.time_s, self.dc_V
        for i in range(steps):
            a = t0 + dt_total * i / steps
            b = t0 + dt_total * (i + 1) / steps
            va = v0 + (dc_V - v0) * i / steps
            vb = v0 + (dc_V - v0) * (i + 1) / steps
            self.zeta = self._heun(a, b, va, vb, self.zeta)
        self.time_s, self.dc_V = float(t_s), float(dc_V)
        return self.resonance_Hz()

    def resonance_Hz(self) -> float:
        """The model's resonance at the present voltage and dashpot state."""
        eq = equilibrium(self.model, self.dc_V, self.zeta)
        small = math.sqrt(eq.stiffness_per_s2) / (2.0 * math.pi)
        if self.method == "small-signal":
            return small
        fresh_small, fresh_method = self._cache(round(self.dc_V, -1))
        return fresh_method + (small - fresh_small)

    def _rate(self, dc_V: float, zeta: float) -> float:
        lam = equilibrium(self.model, dc_V, zeta).stretch
        return float(self.model.dashpot_rate(lam, zeta))

    def _heun(self, a: float, b: float, va: float, vb: float, zeta: float) -> float:
        h = b - a
        k1 = self._rate(va, zeta)
        k2 = self._rate(vb, zeta + h * k1)
        return zeta + 0.5 * h * (k1 + k2)

    def _fresh(self, dc_V: float) -> tuple[float, float]:
        """(small-signal, scene method) at the fresh film, for a slower scene method."""
        eq = equilibrium(self.model, dc_V, self.zeta0)
        op = OperatingPoint(dc_V=dc_V, ac_V=self._op.ac_V, damping=self._op.damping)
        return math.sqrt(eq.stiffness_per_s2) / (2.0 * math.pi), resonance(
            self.method, self.model, op
        ).frequency_hz
