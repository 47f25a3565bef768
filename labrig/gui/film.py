"""The film's creep state along the bench's whole voltage history in this program.

The dashpot stretch ξ (`zeta` in models.creep; docs/glossary.md) relaxes over about a
minute, so a sweep does not start from a relaxed film when another ran just before: over
back-to-back sweeps the measured f_r crept by 2 Hz while a per-sweep "relaxed film" model
stood still. `FilmHistory` follows the measured HV block by block (the mean HV monitor
over each block) from the moment the program opened the bench, and integrates ξ̇ =
dashpot_rate(λ_eq(ξ, Φ), ξ) through it.

The integration is incremental (a block at a time, as the Qt thread receives them): a
midpoint step per block, at most `MAX_STEP_S` per step (the dashpot's time scale is
≈ 50 s, so the step error is ~(dt/τ)³), with the equilibrium found by Newton's method from
the previous one (the model's own accel and daccel). `models.creep.zeta_after` solves the
same equation with an adaptive integrator and a global root search at every evaluation,
about a millisecond each: too slow for ten blocks a second, and it is the oracle the tests
compare this with.

The assumption about the history before the program started is stated, and can be reset:
the film was relaxed at its pre-stretch, ξ = λ1p (the paper: "static treated for 3–5 h …
completely relaxed"), when the bench was opened — or when the user says "film relaxed".
Plain Python (no Qt).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from labrig.models import ActuatorModel, ModelError, equilibrium

#: The longest single integration step (s); a longer interval is split.
MAX_STEP_S = 1.0


@dataclass(frozen=True)
class FilmState:
    """ζ now, and the history it came from, in words."""

    zeta: float
    relaxed_zeta: float
    history_s: float  # seconds of history integrated since the assumption
    since: str  # what the history starts from
    error: str | None = None  # the model could not integrate (e.g. no equilibrium)

    @property
    def text(self) -> str:
        if self.error:
            return f"creep unknown ({self.error})"
        minutes = self.history_s / 60.0
        span = f"{self.history_s:.0f} s" if minutes < 2 else f"{minutes:.0f} min"
        return f"dashpot ξ = {self.zeta:.4f}, film history {span} since {self.since}"


class FilmHistory:
    """ζ(t) of the dashpot under the measured voltage, from a stated starting state."""

    def __init__(self, model: ActuatorModel, since: str = "the bench was opened") -> None:
        self.model = model
        self.reset(since)

    def reset(self, since: str = "'film relaxed'") -> None:
        """The film is relaxed now (ζ = λ1p), and the history starts here."""
        self.since = since
        self.zeta = float(self.model.zeta_default)
        self._lam: float | None = None
        self.history_s = 0.0
        self.error: str | None = None

    def _stretch(self, hv_V: float, zeta: float) -> float:
        """The equilibrium stretch at (Φ, ζ): Newton from the last one, else a full search."""
        m = self.model
        lam = self._lam
        if lam is not None:
            for _ in range(12):
                k = float(m.daccel(lam, hv_V, zeta))
                if not k > 0:
                    break
                step = float(m.accel(lam, hv_V, zeta)) / k
                lam -= step
                if abs(step) < 1e-12 * max(1.0, abs(lam)):
                    return lam
        return equilibrium(m, hv_V, zeta).stretch

    def add(self, seconds: float, hv_V: float) -> None:
        """`seconds` more history at a mean HV of `hv_V` (a block, or a stopped interval)."""
        if not (seconds > 0 and math.isfinite(hv_V)) or self.error:
            return
        hv = max(0.0, float(hv_V))
        steps = max(1, math.ceil(seconds / MAX_STEP_S))
        dt = seconds / steps
        rate = self.model.dashpot_rate
        try:
            for _ in range(steps):
                lam = self._stretch(hv, self.zeta)
                self._lam = lam
                z_mid = self.zeta + 0.5 * dt * float(rate(lam, self.zeta))
                lam_mid = self._stretch(hv, z_mid)
                self.zeta += dt * float(rate(lam_mid, z_mid))
        except ModelError as exc:
            self.error = str(exc)
            return
        self.history_s += seconds

    def state(self) -> FilmState:
        return FilmState(
            self.zeta, float(self.model.zeta_default), self.history_s, self.since, self.error
        )
