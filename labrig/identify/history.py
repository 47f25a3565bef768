"""The film along a session's voltage history: the creep model, fast enough for a fit.

The dashpot state ζ creeps with τ ≈ 50 s (models.creep): ζ̇ = dashpot_rate(λ_eq(Φ, ζ), ζ),
with the film at its equilibrium for the present ζ. A fit evaluates this along every
session's history some hundred times, so the equilibria here are found by Newton's method
from the previous one (≈ 10 µs) instead of the statics' bracketing search (≈ 0.4 ms);
the first one, and any Newton step that fails, comes from `models.statics.equilibrium`.
The history is integrated with Heun's method on its own blocks, merged while the voltage
stays within `MERGE_V` and for at most `MAX_STEP_S` (the creep's time scale is 50 s).
The loops (the Heun steps, the Newton solves at the data points, the bracketing search
that starts each chain of them) run compiled (`labrig.identify.history_compiled`, bit for
bit this module's Python loops and the statics' search, which stay as their reference): a
posterior evaluates them thousands of times (docs/decisions/0056).
Where the film vibrates (a tracking run drives it at resonance, up to 0.2 in stretch at
4.5 kV), the dashpot follows the vibration's mean stretch and its rate is averaged over
the vibration (second order in the amplitude): that moves the creep by as much as the
data resolve.

At each data point the model gives the equilibrium stretch λ_eq and the local expansion
of the restoring acceleration g about it (g′ = ω₀², g″, g‴ by central differences of the
analytic g′), from which the small-signal frequency, its backbone shift at a vibration
amplitude a, and the mean stretch shift of that vibration follow.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from labrig.identify.datasets import History
from labrig.models import FullModel, ModelError, equilibrium

MAX_STEP_S = 1.0
MERGE_V = 10.0
_H = 1e-4  # stretch step of the central differences of g′
#: The points of the statics' grid over the domain (`models.statics._roots_on_grid`'s n),
#: which the compiled bracketing search walks
_GRID_POINTS = 600


@dataclass(frozen=True)
class Expansion:
    """λ_eq and g′, g″, g‴ there, per point (arrays)."""

    stretch: np.ndarray
    g1: np.ndarray
    g2: np.ndarray
    g3: np.ndarray

    def small_signal_Hz(self) -> np.ndarray:
        return np.sqrt(self.g1) / (2 * math.pi)

    def backbone_Hz(self, amplitude: np.ndarray) -> np.ndarray:
        """Natural frequency at stretch amplitude a (Lindstedt, quadratic and cubic terms):
        ω = ω₀ + (3k₃/(8ω₀) − 5k₂²/(12ω₀³))·a², k₂ = g″/2, k₃ = g‴/6."""
        w0 = np.sqrt(self.g1)
        k2, k3 = self.g2 / 2, self.g3 / 6
        return (w0 + (3 * k3 / (8 * w0) - 5 * k2**2 / (12 * w0**3)) * amplitude**2) / (2 * math.pi)

    def mean_shift(self, amplitude: np.ndarray) -> np.ndarray:
        """The vibration's shift of the mean stretch: −k₂a²/(2ω₀²)."""
        return -(self.g2 / 2) * amplitude**2 / (2 * self.g1)


class FilmAlongHistory:
    """One film (a `FullModel`) integrated along one session's voltage history."""

    def __init__(self, model: FullModel, history: History, compiled: bool = True) -> None:
        self.model = model
        t, v, a = _merged_history(history)
        self.time_s = t
        self.phi_V = v
        self.amplitude = a
        #: the compiled loops' constants (`history_compiled`), None: the Python loops (the
        #: reference they are tested against, and any model other than the full one's)
        self._constants = (
            model.kernel_constants if (compiled and type(model) is FullModel) else None
        )
        z0 = model.zeta_default if history.zeta0 is None else history.zeta0
        self.zeta = self._integrate(z0)
        self._expansions: dict[tuple[bytes, bytes], Expansion] = {}

    def zeta_at(self, t_s: np.ndarray) -> np.ndarray:
        return np.interp(t_s, self.time_s, self.zeta)

    def expansion(self, t_s: np.ndarray, phi_V: np.ndarray) -> Expansion:
        """λ_eq and the expansion of g at the given times and effective voltages (kept: a
        session's sets at the same points, such as a tracking run's f_r and stretch or a
        sweep's curve and capacitance, ask for the same one)."""
        t_s = np.asarray(t_s, dtype=float)
        phi_V = np.asarray(phi_V, dtype=float)
        key = (t_s.tobytes(), phi_V.tobytes())
        kept = self._expansions.get(key)
        if kept is None:
            kept = self._expansions[key] = self._expand(t_s, phi_V)
        return kept

    def _expand(self, t_s: np.ndarray, phi_V: np.ndarray) -> Expansion:
        zeta = self.zeta_at(t_s)
        m = self.model
        order = np.argsort(t_s)
        lam = np.empty(zeta.size)
        lam[order] = self._solve_chain(phi_V[order], zeta[order])
        g1 = np.asarray(m.daccel(lam, phi_V, zeta), dtype=float)
        up = np.asarray(m.daccel(lam + _H, phi_V, zeta), dtype=float)
        down = np.asarray(m.daccel(lam - _H, phi_V, zeta), dtype=float)
        g2 = (up - down) / (2 * _H)
        g3 = (up - 2 * g1 + down) / _H**2
        return Expansion(lam, g1, g2, g3)

    def rest_stretch(self, t_s: float) -> float:
        """λ_eq at 0 V with the dashpot as it was at `t_s` (the laser's zero)."""
        return self._solve(0.0, float(self.zeta_at(np.array([t_s]))[0]), None)

    # -- internals -------------------------------------------------------------------------
    def _solve_chain(self, phi: np.ndarray, zeta: np.ndarray) -> np.ndarray:
        """λ_eq at each point in turn, each solve started from the one before (the first
        from the bracketing search): compiled, with any point whose Newton solve fails
        done by `_solve` (its bracketing search), the rest compiled again after it."""
        lam = np.empty(phi.size)
        guess = None
        k = 0
        while k < phi.size:
            if self._constants is not None and guess is not None:
                from labrig.identify.history_compiled import newton_chain

                done = newton_chain(phi, zeta, lam, k, guess, self._constants)
                if done == phi.size:
                    break
                if done > k:  # the failed point's guess: the last point solved
                    guess = float(lam[done - 1])
                k = done
            guess = self._solve(float(phi[k]), float(zeta[k]), guess)
            lam[k] = guess
            k += 1
        return lam

    def _integrate(self, z0: float) -> np.ndarray:
        t, v, a = self.time_s, self.phi_V, self.amplitude
        zeta = np.empty(t.size)
        zeta[0] = z0
        lam = self._solve(float(v[0]), z0, None)
        i = 0
        while i < t.size - 1:
            if self._constants is not None:  # compiled, up to a step whose Newton fails
                from labrig.identify.history_compiled import heun

                i, lam = heun(t, v, a, zeta, lam, i, self._constants, 2.0)
                if i == t.size - 1:
                    break
            lam = self._step(i, zeta, lam)
            i += 1
        return zeta

    def _step(self, i: int, zeta: np.ndarray, lam: float) -> float:
        """Heun's step i (writes `zeta[i + 1]`) from the previous step's λ_eq `lam`;
        returns this step's."""
        t, v, a = self.time_s, self.phi_V, self.amplitude
        h = float(t[i + 1] - t[i])
        z = float(zeta[i])
        lam = self._solve(float(v[i]), z, lam)
        k1 = self._rate(lam, float(v[i]), z, float(a[i]))
        lam_b = self._solve(float(v[i + 1]), z + h * k1, lam)
        k2 = self._rate(lam_b, float(v[i + 1]), z + h * k1, float(a[i + 1]))
        zeta[i + 1] = z + 0.5 * h * (k1 + k2)
        return lam

    def _rate(self, lam: float, phi: float, zeta: float, amp: float) -> float:
        """The dashpot's rate averaged over a vibration of stretch amplitude `amp` about the
        vibration's mean λ_eq + x0 (x0 = −k₂a²/2ω₀²): r(λm) + r″(λm)·a²/4."""
        m = self.model
        if amp <= 0:
            return float(m.dashpot_rate(lam, zeta))
        g1 = float(m.daccel(lam, phi, zeta))
        g2 = float(m.daccel(lam + _H, phi, zeta) - m.daccel(lam - _H, phi, zeta)) / (2 * _H)
        mean = lam - (g2 / 2) * amp**2 / (2 * g1)
        r0 = float(m.dashpot_rate(mean, zeta))
        curv = float(m.dashpot_rate(mean + _H, zeta) - 2 * r0 + m.dashpot_rate(mean - _H, zeta))
        return r0 + curv / _H**2 * amp**2 / 4

    def _solve(self, phi: float, zeta: float, guess: float | None) -> float:
        m = self.model
        if guess is not None:
            lam = guess
            for _ in range(30):
                g = float(m.accel(lam, phi, zeta))
                d = float(m.daccel(lam, phi, zeta))
                if not (d > 0 and math.isfinite(g)):
                    break
                step = g / d
                lam -= step
                if abs(step) < 1e-13 * lam:
                    return lam
        if self._constants is not None and math.isfinite(phi):
            from labrig.identify.history_compiled import bracketed_equilibrium

            lo, hi = m.stretch_domain(zeta)
            grid = np.geomspace(lo * (1 + 1e-9), hi * (1 - 1e-12), _GRID_POINTS)
            lam, ok = bracketed_equilibrium(grid, phi, zeta, m.params.lambda1_pre, self._constants)
            if ok:
                return lam
        try:
            return equilibrium(m, phi, zeta).stretch
        except ModelError:
            return math.nan


#: The merged steps of the histories seen last (a fit integrates one history hundreds of
#: times; the merge does not depend on the film): id → (history, steps).
_MERGED: dict[tuple[int, int, int], tuple[History, tuple[np.ndarray, np.ndarray, np.ndarray]]] = {}


def _merged_history(history: History) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The merged steps, kept by the history's arrays (not the `History` object: a moved
    start state, `dataclasses.replace(history, zeta0=…)`, is a new object with the same
    arrays, and the posterior makes one at every evaluation)."""
    key = (id(history.time_s), id(history.phi_rms_V), id(history.amplitude))
    kept = _MERGED.get(key)
    if kept is not None and (
        kept[0].time_s is history.time_s
        and kept[0].phi_rms_V is history.phi_rms_V
        and kept[0].amplitude is history.amplitude
    ):
        return kept[1]
    amp = history.amplitude if history.amplitude.size else np.zeros(history.time_s.size)
    steps = _merged(history.time_s, history.phi_rms_V, amp)
    if len(_MERGED) >= 32:
        _MERGED.clear()
    _MERGED[key] = (history, steps)
    return steps


def _merged(
    t: np.ndarray, v: np.ndarray, a: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The history's points, merged while the voltage stays within MERGE_V and for at most
    MAX_STEP_S (a step's voltage and amplitude are its means)."""
    if t.size == 0:
        return np.zeros(1), np.zeros(1), np.zeros(1)
    keep_t, keep_v, keep_a = [float(t[0])], [float(v[0])], [float(a[0])]
    start = 0
    for i in range(1, t.size):
        if abs(v[i] - v[start]) > MERGE_V or t[i] - t[start] >= MAX_STEP_S or i == t.size - 1:
            keep_t.append(float(t[i]))
            keep_v.append(float(np.mean(v[start + 1 : i + 1])))
            keep_a.append(float(np.mean(a[start + 1 : i + 1])))
            start = i
    return np.asarray(keep_t), np.asarray(keep_v), np.asarray(keep_a)
