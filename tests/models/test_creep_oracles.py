"""Creep held to oracles from outside `models.creep`: a one-pole relaxation in closed form,
and the quasi-static ODE integrated independently (its own root finder, another solver).

`zeta_after` integrates ζ̇ = dashpot_rate(λ_eq(ζ), ζ) with the equilibrium re-solved at
every step. Two ways to know the answer without it:

- a film whose equilibrium stretch does not depend on ζ and whose dashpot relaxes
  linearly, ζ̇ = (λ − ζ)/τ: then ζ(t) = λ + (ζ0 − λ)·e^(−t/τ) exactly (a one-pole
  relaxation with time constant τ);
- the paper's full model, with λ_eq(ζ) found by scipy's brentq on g(λ, Φ, ζ) = 0 (not by
  `models.statics`) and the ODE integrated by scipy's implicit Radau method at tight
  tolerances (not the RK45 `zeta_after` uses).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from labrig.models import FullModel, ModelError, small_signal
from labrig.models.creep import resonance_after, zeta_after
from labrig.models.protocol import Float, ModelWrapper

TAU_S = 20.0


class OnePole(ModelWrapper):
    """The full model's restoring force with the dashpot frozen at its default (so the
    equilibrium stretch is the same for every ζ) and a linear dashpot ζ̇ = (λ − ζ)/τ."""

    def __init__(self, model: FullModel, tau_s: float = TAU_S) -> None:
        super().__init__(model)
        self.tau_s = tau_s

    def accel(self, lam: Float, phi_V: Float, zeta: Float | None = None) -> Float:
        return self._model.accel(lam, phi_V, self._model.zeta_default)

    def daccel(self, lam: Float, phi_V: Float, zeta: Float | None = None) -> Float:
        return self._model.daccel(lam, phi_V, self._model.zeta_default)

    def stretch_domain(self, zeta: float | None = None) -> tuple[float, float]:
        return self._model.stretch_domain(self._model.zeta_default)

    def dashpot_rate(self, lam: Float, zeta: Float) -> Float:
        return (lam - zeta) / self.tau_s


def _stretch(model: FullModel, dc_V: float, zeta: float) -> float:
    """The equilibrium stretch by brentq, bracketed from the pre-stretch upwards (the
    stable root nearest it: g changes sign there at these voltages)."""
    lo = model.params.lambda1_pre * 0.9
    hi = lo
    while model.accel(hi, dc_V, zeta) < 0 or hi == lo:
        hi += 0.05
    return brentq(lambda lam: model.accel(lam, dc_V, zeta), lo, hi, xtol=1e-14)


def _independent_zeta(model: FullModel, dc_V: float, t_s: np.ndarray, zeta0: float) -> np.ndarray:
    sol = solve_ivp(
        lambda _t, y: [model.dashpot_rate(_stretch(model, dc_V, y[0]), y[0])],
        (0.0, float(t_s.max())),
        [zeta0],
        method="Radau",
        t_eval=t_s,
        rtol=1e-10,
        atol=1e-12,
    )
    assert sol.success
    return sol.y[0]


@pytest.fixture(scope="module")
def one_pole(full: FullModel) -> OnePole:
    return OnePole(full)


def test_a_linear_dashpot_relaxes_as_one_pole_with_its_time_constant(one_pole, full) -> None:
    """ζ(t) = λ + (ζ0 − λ)e^(−t/τ), at times given out of order (each value at its own time),
    from the default ζ0 (the pre-stretch) and from a given one."""
    lam = _stretch(full, 2150.0, full.zeta_default)
    t = np.array([40.0, 0.0, 5.0, 100.0, 20.0])
    for zeta0, given in ((full.zeta_default, None), (3.4, 3.4)):
        got = zeta_after(one_pole, 2150.0, t, zeta0=given)
        want = lam + (zeta0 - lam) * np.exp(-t / TAU_S)
        np.testing.assert_allclose(got, want, rtol=0, atol=3e-8)  # rtol 1e-8 of ζ ≈ 3
    # one time constant: 1 − 1/e of the way, whatever the starting point
    z = zeta_after(one_pole, 2150.0, [TAU_S], zeta0=2.0)[0]
    assert (z - 2.0) / (lam - 2.0) == pytest.approx(1.0 - math.exp(-1.0), abs=3e-8)


def test_a_scalar_time_gives_one_value_and_time_zero_is_the_start(one_pole, full) -> None:
    z = zeta_after(one_pole, 2150.0, 7.5, zeta0=2.9)
    lam = _stretch(full, 2150.0, full.zeta_default)
    assert z.shape == (1,)
    assert z[0] == pytest.approx(lam + (2.9 - lam) * math.exp(-7.5 / TAU_S), abs=3e-8)
    np.testing.assert_array_equal(zeta_after(one_pole, 2150.0, [0.0, 0.0], zeta0=2.9), [2.9, 2.9])
    np.testing.assert_array_equal(zeta_after(one_pole, 2150.0, 0.0), [full.zeta_default])


def test_the_full_model_creeps_as_the_independently_integrated_ode(full) -> None:
    """At 2150 V the film creeps from ζ = λ1p towards ζ = λ: `zeta_after` agrees with the
    Radau integration of the same physics through brentq's equilibria to 1e-6."""
    t = np.array([0.0, 3.0, 30.0, 55.0, 200.0])
    want = _independent_zeta(full, 2150.0, t, full.zeta_default)
    got = zeta_after(full, 2150.0, t[::-1])[::-1]
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-6)
    assert want[-1] - want[0] > 0.05  # it did creep: the test is not of a constant


def test_the_resonance_after_creep_is_the_small_signal_one_at_the_crept_state(full) -> None:
    zeta = _independent_zeta(full, 1500.0, np.array([0.0, 60.0]), 3.2)[-1]
    got = resonance_after(full, 1500.0, 60.0, zeta0=3.2)
    assert got.frequency_hz == pytest.approx(
        small_signal(full, 1500.0, zeta=zeta).frequency_hz, rel=1e-7
    )
    assert got.frequency_hz != pytest.approx(small_signal(full, 1500.0).frequency_hz, rel=1e-4)


def test_negative_times_are_refused_and_zero_is_not(one_pole) -> None:
    with pytest.raises(ModelError, match=r"^creep times must be >= 0 s$"):
        zeta_after(one_pole, 2150.0, [5.0, -1e-9])
    assert zeta_after(one_pole, 2150.0, [0.0, 1.0]).shape == (2,)


class Runaway(OnePole):
    """A dashpot that blows up in finite time (ζ̇ = ζ²·1e3): no integrator can follow it."""

    def dashpot_rate(self, lam: Float, zeta: Float) -> Float:
        return 1e3 * zeta * zeta


def test_an_integration_that_fails_is_a_model_error_saying_so(full) -> None:
    with pytest.raises(ModelError, match=r"^creep integration failed: \S"):
        zeta_after(Runaway(full), 2150.0, [10.0])
