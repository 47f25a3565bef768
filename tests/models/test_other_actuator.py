"""A second actuator held to an independent implementation built from the potential energy.

The production code works with the force g = ∂U/∂λ / M written out by hand; here U itself
(model.md §2, Gent logarithms, battery work, spring and preload) is minimised numerically and
its curvature taken by finite differences. Agreement at operating points listed nowhere else
checks the force, its derivative and the derived quantities of a different TOML file.
"""

from __future__ import annotations

import math

import pytest
from scipy.optimize import minimize_scalar

from labrig.models import FullModel, equilibrium, small_signal


def _potential(p, lam: float, phi: float) -> float:
    """U(λ) with ζ = λ1p frozen, in joules, from model.md §2 (independent of models.full)."""
    l2 = p.lambda2_pre
    z = p.lambda1_pre
    w_a = (
        -p.mu_alpha_Pa
        * p.J_alpha
        / 2
        * math.log(1 - (lam**2 + l2**2 + lam**-2 * l2**-2 - 3) / p.J_alpha)
    )
    w_b = (
        -p.mu_beta_Pa
        * p.J_beta
        / 2
        * math.log(1 - (lam**2 / z**2 + 1 + z**2 / lam**2 - 3) / p.J_beta)
    )
    electric = p.permittivity_F_per_m / 2 * (phi / p.L3_m) ** 2 * lam**2 * l2**2
    omega = p.films * p.L1_m * p.L2_m * p.L3_m
    spring = 0.5 * p.spring_stiffness_N_per_m * (lam * p.L1_m - p.spring_free_length_m) ** 2
    # P1 from its definition: Ω ∂Wα/∂λ at λ = λ1p, divided by L1 (numerical derivative here)
    h = 1e-6

    def w_alpha(x: float) -> float:
        inv = x**2 + l2**2 + x**-2 * l2**-2 - 3
        return -p.mu_alpha_Pa * p.J_alpha / 2 * math.log(1 - inv / p.J_alpha)

    p1 = omega * (w_alpha(z + h) - w_alpha(z - h)) / (2 * h) / p.L1_m
    return omega * (w_a + w_b - electric) + spring - p1 * p.L1_m * lam


@pytest.mark.parametrize("phi", [0.0, 733.0, 1777.0, 2890.0])
def test_equilibrium_and_frequency_from_the_potential(other, phi) -> None:
    model = FullModel(other)
    found = minimize_scalar(
        lambda x: _potential(other, x, phi),
        bounds=(1.5, 6.0),
        method="bounded",
        options={"xatol": 1e-10},
    )
    eq = equilibrium(model, phi)
    assert eq.stretch == pytest.approx(found.x, abs=2e-6)

    lam, h = eq.stretch, 1e-4
    curvature = (
        _potential(other, lam + h, phi)
        - 2 * _potential(other, lam, phi)
        + _potential(other, lam - h, phi)
    ) / h**2
    mass = other.density_kg_per_m3 * other.films * other.L1_m * other.L2_m * other.L3_m
    mass *= other.L1_m**2 / 3
    f_independent = math.sqrt(curvature / mass) / (2 * math.pi)
    res = small_signal(model, phi)
    assert res.frequency_hz == pytest.approx(f_independent, rel=1e-5)
    # k_end = (1/L1²) ∂²U/∂λ²
    assert res.stiffness_N_per_m == pytest.approx(curvature / other.L1_m**2, rel=1e-5)
