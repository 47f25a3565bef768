"""The fit's added terms recover what synthetic data were made with: a roll-off of the
measuring chain, a drift that curves in time, and a resonator damped below Q = 1.

Oracles: the parameters the data were computed from (|H| × (1 + κ(f/f_max)²); F(t) =
F0 + r·t + ½c·t² from the middle of the span; the SDOF at Q = 0.9), never a fit's output.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from labrig.measure.fit import fit_resonance, sdof

FR, Q, A, PHI = 242.0, 10.0, 1.2e-6, 3.0


def _noisy(h: np.ndarray, rel: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    sigma = rel * np.abs(h)
    return h + (rng.normal(size=h.shape) + 1j * rng.normal(size=h.shape)) * sigma, sigma


def test_a_roll_off_of_the_chain_is_recovered_with_the_resonance() -> None:
    """|H| × (1 + κ(f/f_max)²) with κ = −0.05 (a chain losing 5 % at the top frequency)."""
    f = np.linspace(150.0, 350.0, 41)
    kappa = -0.05
    rolled = sdof(f, FR, Q, A, PHI) * (1.0 + kappa * (f / f[-1]) ** 2)
    h, s = _noisy(rolled, 2e-4, seed=12)
    fit = fit_resonance(f, h, s, 1.0, 1.0, terms=("roll-off",))
    assert fit.terms == ("roll-off",)
    assert fit.roll_off == pytest.approx(kappa, rel=0.05)
    assert fit.roll_off_reference_Hz == f[-1]
    assert abs(fit.resonance_Hz - FR) < 4 * fit.resonance_stderr_Hz
    grid = np.array([160.0, 242.0, 345.0])
    want = sdof(grid, FR, Q, A, PHI) * (1.0 + kappa * (grid / f[-1]) ** 2)
    np.testing.assert_allclose(fit.response(grid), want, rtol=2e-3)


def test_a_curving_drift_is_recovered_in_two_passes() -> None:
    """F(t) = 242 + 0.02·t − ½·0.002·t² (t from the middle of a 40 s span), the points
    measured in two interleaved passes: the fit's drift and curvature are those, its f_r is
    F at the middle, 242 Hz."""
    up = np.linspace(200.0, 290.0, 31)
    f = np.r_[up, up[::-1] + 1.5]  # up, then down between the first pass's points
    t = np.linspace(-20.0, 20.0, f.size)
    rate, curvature = 0.02, -0.002
    fr_t = FR + rate * t + 0.5 * curvature * t**2
    r = f / fr_t
    h, s = _noisy(A * np.exp(1j * PHI) / (1 - r * r + 1j * r / Q), 1e-4, seed=13)
    fit = fit_resonance(f, h, s, 1.0, 1.0, time_s=t, terms=("creep",))
    assert fit.terms == ("creep",) and fit.drift_modelled
    assert fit.drift_Hz_per_s == pytest.approx(rate, abs=3 * fit.drift_stderr_Hz_per_s)
    assert fit.term_values["drift-curvature"] == pytest.approx(curvature, rel=0.1)
    assert abs(fit.resonance_Hz - FR) < 4 * fit.resonance_stderr_Hz


def test_a_resonator_damped_below_q_of_one_is_fitted() -> None:
    """Q = 0.9 (a peak still exists above Q = 1/√2, at f_r·√(1 − 1/2Q²) = 0.62 f_r)."""
    f = np.geomspace(40.0, 600.0, 41)
    h, s = _noisy(sdof(f, FR, 0.9, A, PHI), 1e-4, seed=14)
    fit = fit_resonance(f, h, s, 1.0, 1.0, terms=())
    assert fit.q == pytest.approx(0.9, rel=0.01)
    assert fit.resonance_Hz == pytest.approx(FR, rel=0.01)
    assert fit.peak_Hz == pytest.approx(FR * math.sqrt(1 - 1 / (2 * 0.9**2)), rel=0.01)
