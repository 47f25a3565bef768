"""Floquet multipliers of λ'' Ω² + 2ζ_d Ω λ' + k(τ) λ = 0, against oracles written apart.

Constant stiffness: the multipliers are exp(2π s) for the roots s of Ω² s² + 2ζ_d Ω s + k = 0
(closed form). Periodic stiffness (a damped Mathieu equation): the monodromy matrix from
scipy's `solve_ivp` on the 2 × 2 variational system, at tight tolerance.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from labrig.models.floquet import monodromy, multipliers


def _same_pair(a, b, atol: float) -> bool:
    """Two multiplier pairs equal as sets (a complex pair comes in either order)."""
    key = lambda z: (round(abs(z), 6), z.imag)  # noqa: E731
    return bool(np.allclose(sorted(a, key=key), sorted(b, key=key), rtol=1e-9, atol=atol))


@pytest.mark.parametrize(("k", "om", "zeta"), [(1.0, 1.0, 0.05), (2.5, 0.8, 0.15),
                                               (-0.3, 1.2, 0.02), (0.5, 1.0, 0.0)])
def test_constant_stiffness_gives_the_closed_form_multipliers(k, om, zeta) -> None:
    roots = np.roots([om * om, 2.0 * zeta * om, k])
    expected = np.exp(2.0 * math.pi * roots)
    got = multipliers(monodromy(np.full(64, k), om, zeta))
    assert _same_pair(got.mu, expected, atol=1e-12)
    # Liouville: the determinant is exp(−4π ζ_d / Ω), whatever the stiffness
    assert abs(got.mu[0] * got.mu[1]) == pytest.approx(math.exp(-4 * math.pi * zeta / om))
    assert got.stable == (k > 0 and zeta > 0)


def _mathieu_monodromy(k0: float, eps: float, om: float, zeta: float) -> np.ndarray:
    def rhs(tau: float, y: np.ndarray) -> np.ndarray:
        k = k0 * (1.0 + eps * math.cos(tau))
        return np.array([y[1], -(k * y[0] + 2.0 * zeta * om * y[1]) / (om * om)])

    cols = [solve_ivp(rhs, (0.0, 2 * math.pi), e, rtol=1e-11, atol=1e-13).y[:, -1]
            for e in np.eye(2)]
    return np.column_stack(cols)


@pytest.mark.parametrize(("k0", "eps", "om", "zeta"), [
    (1.0, 0.3, 1.0, 0.02),  # on the second Mathieu tongue (k0/Ω² = n²/4, n = 2)
    (0.25, 0.4, 1.0, 0.01),  # parametric resonance at Ω = 2√k0: period doubling
    (1.1, 0.8, 0.9, 0.05),
])
def test_periodic_stiffness_matches_an_independent_integration(k0, eps, om, zeta) -> None:
    steps = 2048
    tau = 2.0 * math.pi * (np.arange(steps) + 0.5) / steps
    got = multipliers(monodromy(k0 * (1.0 + eps * np.cos(tau)), om, zeta))
    want = np.linalg.eigvals(_mathieu_monodromy(k0, eps, om, zeta))
    assert _same_pair(got.mu, want, atol=1e-5)


def test_parametric_resonance_is_named_period_doubling() -> None:
    """k = ¼(1 + 0.4 cos τ) at Ω = 1: the first Mathieu tongue, a multiplier beyond −1."""
    steps = 2048
    tau = 2.0 * math.pi * (np.arange(steps) + 0.5) / steps
    got = multipliers(monodromy(0.25 * (1.0 + 0.4 * np.cos(tau)), 1.0, 0.01))
    assert not got.stable and got.crossing() == "period-doubling"
    assert np.real(max(got.mu, key=abs)) < -1.0
