"""The fast paths of harmonic balance's peak search held to oracles of their own.

The refinements' first guesses (a quadratic through three known solutions) against exact
polynomials; Newton with single-precision factors against the equations themselves (the
converged residual, evaluated in double precision, at the solve's tolerance); a node's
extrema against a brute-force synthesis of its Fourier series on a dense grid.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from labrig.models import FullModel, load_actuator
from labrig.models.harmonic_balance import (
    BACK_BY_COLUMN_FROM,
    HarmonicBalance,
    _back,
    _factor,
    _interpolated,
)


def test_interpolated_guess_is_exact_for_a_quadratic_curve() -> None:
    a, b, c = np.array([1.0, -2.0, 0.5]), np.array([0.3, 0.1, -4.0]), np.array([2.0, 0, 1])

    def curve(s: float) -> np.ndarray:
        return a + b * s + c * s * s

    known = {s: curve(s) for s in (0.0, 0.4, 1.1, 3.0)}  # the three nearest to s are used
    for s in (0.2, 0.75, 1.0):
        np.testing.assert_allclose(_interpolated(known, s), curve(s), rtol=0, atol=1e-12)


def test_interpolated_guess_from_two_points_is_the_line() -> None:
    known = {0.0: np.array([1.0, 1.0]), 2.0: np.array([3.0, -1.0])}
    np.testing.assert_allclose(_interpolated(known, 0.5), [1.5, 0.5], atol=1e-15)


def test_single_precision_factors_solve_to_single_precision() -> None:
    rng = np.random.default_rng(3)
    n = 60
    a = rng.normal(size=(n, n)) + n * np.eye(n)  # well conditioned
    x = rng.normal(size=n)
    got = _back(_factor(a.copy()), a @ x)
    assert got.dtype == np.float64
    np.testing.assert_allclose(got, x, rtol=0, atol=1e-5)


def test_a_large_system_s_two_right_hand_sides_solved_column_by_column() -> None:
    """At BACK_BY_COLUMN_FROM unknowns and more `_back` solves the step's and the
    tangent's right-hand sides one at a time: each to single precision against the
    planted solution."""
    rng = np.random.default_rng(5)
    n = BACK_BY_COLUMN_FROM + 31
    a = rng.normal(size=(n, n)) + n * np.eye(n)
    a[0, n - 1] = 3.0 * n  # far from symmetric: a solve of the transpose would miss
    x = rng.normal(size=(n, 2))
    got = _back(_factor(a.copy()), a @ x)
    assert got.dtype == np.float64 and got.shape == (n, 2)
    np.testing.assert_allclose(got, x, rtol=0, atol=1e-5)


@pytest.fixture(scope="module")
def balance() -> HarmonicBalance:
    return HarmonicBalance(FullModel(load_actuator()), 5000.0, 800.0, 0.02, harmonics=24)


def test_newton_with_single_precision_factors_meets_the_equations(balance: HarmonicBalance) -> None:
    """Rounded factors steer the steps only: the solution satisfies R = 0 in double
    precision, far below what single-precision factors alone could resolve (~1e-7)."""
    om = 300.0 * 2.0 * math.pi / balance.omega_n
    x = balance.initial(om)
    scale = max(1.0, float(np.abs(balance.deriv2(x)).max()) * om * om)
    assert float(np.abs(balance.residual(x, om)).max()) / scale < 1e-10


def test_node_extrema_match_a_dense_synthesis(balance: HarmonicBalance) -> None:
    om = 330.0 * 2.0 * math.pi / balance.omega_n
    x = balance.initial(om)
    node = balance.node(np.concatenate([x, [om]]))
    tau = np.linspace(0.0, 2.0 * math.pi, 200_001)
    k = np.arange(1, balance.h + 1)[:, None]
    wave = x[0] + (x[1::2, None] * np.cos(k * tau) + x[2::2, None] * np.sin(k * tau)).sum(0)
    assert node.min_stretch == pytest.approx(wave.min(), abs=1e-9)
    assert node.max_stretch == pytest.approx(wave.max(), abs=1e-9)
    assert node.amplitude == pytest.approx(0.5 * (wave.max() - wave.min()), abs=1e-9)
    point = balance.points([node])[0]
    assert (point.min_stretch, point.max_stretch) == (node.min_stretch, node.max_stretch)
