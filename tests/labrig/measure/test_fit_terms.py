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


def test_the_f_test_of_an_added_term_is_scipys_f_distribution() -> None:
    """p = P(F > (Δχ²/Δν)/(χ²₁/ν₁)) with Δν the parameters added, the textbook F-test."""
    from scipy.stats import f as f_distribution

    from labrig.measure.fit import _added_p, _Stage

    empty = np.zeros(0)
    before = _Stage((), empty, 100.0, 78, empty, empty)
    after = _Stage(("delay",), empty, 80.0, 77, empty, empty)
    want = f_distribution.sf((20.0 / 1) / (80.0 / 77), 1, 77)
    assert _added_p(before, after) == pytest.approx(want, rel=1e-12)
    three = _Stage(("creep",), empty, 70.0, 75, empty, empty)
    assert _added_p(before, three) == pytest.approx(
        f_distribution.sf((30.0 / 3) / (70.0 / 75), 3, 75), rel=1e-12
    )


def test_the_runs_test_of_an_unbalanced_sequence_is_the_textbook_value() -> None:
    """One positive among nine negatives in the middle: 3 runs, n₊ = 1, n₋ = 9; mean
    2n₊n₋/n + 1 = 2.8, variance (μ − 1)(μ − 2)/(n − 1) = 0.16 (below one)."""
    from labrig.measure.fit import runs_test_p

    seq = np.r_[-np.ones(4), 1.0, -np.ones(5)]
    mean = 2 * 1 * 9 / 10 + 1
    var = (mean - 1) * (mean - 2) / 9
    z = (3 - mean) / math.sqrt(var)
    assert runs_test_p(seq) == pytest.approx(0.5 * math.erfc(-z / math.sqrt(2)), rel=1e-12)


def test_the_fit_states_its_normalised_residuals_and_their_runs_test() -> None:
    """The residuals are (data − fitted response)/stderr per component, in frequency order;
    the runs test is the smaller of the two components' p-values, doubled (Bonferroni)."""
    from labrig.measure.fit import runs_test_p

    f = np.linspace(150.0, 350.0, 41)
    h, s = _noisy(sdof(f, FR, Q, A, PHI), 2e-4, seed=16)
    fit = fit_resonance(f, h, s, 1.0, 1.0, terms=())
    res = np.array(fit.residuals)
    np.testing.assert_allclose(res, (h - fit.response(f)) / s, rtol=1e-6, atol=1e-9)
    p_re, p_im = runs_test_p(res.real), runs_test_p(res.imag)
    assert fit.runs_p == pytest.approx(min(1.0, 2 * min(p_re, p_im)), rel=1e-12)
