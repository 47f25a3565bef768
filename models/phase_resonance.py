"""Phase resonance: the drive frequency at which the response is in quadrature with the drive.

A phase-locked loop that holds the displacement at −90° from the drive settles where the
fundamental of the periodic response is in quadrature with the fundamental of the voltage.
For a linear oscillator that is the natural frequency whatever the damping; under a finite
drive it is the backbone frequency at the response's amplitude (to leading order in the
nonlinearity), so it moves with Φ_AC: +0.01 Hz at 1150 V and +0.09 Hz at 3150 V for the
paper's actuator at 150 V AC and ζ_d = 0.05, +0.08 and +0.56 Hz at ζ_d = 0.02.

It is found by harmonic balance (`models.harmonic_balance.HarmonicBalance`, all harmonics
of the Φ² forcing and the Gent nonlinearity) at the given dashpot state, solving for the Ω
at which the sin τ coefficient of λ(τ) vanishes (the drive is Φ_DC + Φ_AC sin τ, so the
in-phase part of the fundamental is its sin τ part). With Φ_AC = 0 it is the small-signal
frequency. A solver object keeps the last solution as the next starting guess, so a
sequence of nearby states (a plant's truth along a run) costs a few Newton steps each.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from scipy.optimize import brentq

from labrig.models.dynamics import start_state
from labrig.models.errors import NoConvergenceError
from labrig.models.harmonic_balance import HarmonicBalance, HBSettings
from labrig.models.protocol import ActuatorModel
from labrig.models.resonance import small_signal

#: The search brackets Ω = ω/ω_n within these half-widths, widening in turn.
_BRACKETS = (0.01, 0.03, 0.1)


class PhaseResonance:
    """Finds phase-resonance frequencies, warm-starting each solve from the previous one."""

    def __init__(self, settings: HBSettings | None = None) -> None:
        self.settings = settings or HBSettings(harmonics=8)
        self._x: np.ndarray | None = None  # last periodic solution (HB coefficients)
        self._om = 1.0  # and its Ω

    def __call__(
        self,
        model: ActuatorModel,
        dc_V: float,
        ac_V: float,
        damping: float,
        zeta: float | None = None,
    ) -> float:
        """The phase-resonance frequency (Hz) at Φ_DC + Φ_AC sin ωt, dashpot held at ζ."""
        if ac_V == 0.0:
            return small_signal(model, dc_V, zeta=zeta).frequency_hz
        start = start_state(model, dc_V, zeta)
        hb = HarmonicBalance(model, dc_V, ac_V, damping, self.settings, start=start)

        def in_phase(om: float) -> float:
            x = self._solve(hb, om)
            return float(x[2])  # coefficient of sin τ in λ(τ)

        om = self._secant(in_phase, self._om)
        if om is None:
            om = self._bracketed(in_phase, model, dc_V, ac_V)
        self._om = om
        return float(om * start.omega_n_rad_s / (2.0 * math.pi))

    @staticmethod
    def _secant(fn: Callable[[float], float], om0: float) -> float | None:
        """Secant steps from the last Ω (b1(Ω) is nearly linear there); None if they fail."""
        try:
            a, fa = om0, fn(om0)
            b = om0 + 1e-4
            fb = fn(b)
            for _ in range(12):
                if fb == fa:
                    return None
                c = b - fb * (b - a) / (fb - fa)
                if abs(c - b) < 1e-11:
                    return c
                if abs(c - om0) > _BRACKETS[0]:
                    return None
                a, fa, b, fb = b, fb, c, fn(c)
        except NoConvergenceError:
            return None
        return None

    @staticmethod
    def _bracketed(
        fn: Callable[[float], float], model: ActuatorModel, dc_V: float, ac_V: float
    ) -> float:
        for half in _BRACKETS:
            lo, hi = 1.0 - half, 1.0 + half
            try:
                f_lo, f_hi = fn(lo), fn(hi)
            except NoConvergenceError:
                continue
            if f_lo * f_hi < 0:
                return float(brentq(fn, lo, hi, xtol=1e-11, rtol=1e-12))
        raise NoConvergenceError(
            f"phase resonance ({model.name}) at {dc_V:g} V DC, {ac_V:g} V AC: no quadrature "
            f"within ±{_BRACKETS[-1]:.0%} of the small-signal frequency"
        )

    def _solve(self, hb: HarmonicBalance, om: float) -> np.ndarray:
        """The periodic solution at Ω, from the last one when it converges, else afresh."""
        if self._x is not None and self._x.size == hb.n:
            try:
                x = hb.solve_at(om, self._x)
            except Exception:  # the module's private Newton failure: start from rest instead
                x = hb.initial(om)
        else:
            x = hb.initial(om)
        self._x = x
        return x


def phase_resonance(
    model: ActuatorModel,
    dc_V: float,
    ac_V: float,
    damping: float,
    zeta: float | None = None,
) -> float:
    """One phase-resonance frequency (Hz); see `PhaseResonance` for sequences."""
    return PhaseResonance()(model, dc_V, ac_V, damping, zeta)
