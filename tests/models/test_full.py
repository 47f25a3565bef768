"""Physical invariants of the full model (2-9, 2-10)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from labrig.models import FullModel, equilibrium
from labrig.models.taylor import Taylor


def test_restoring_acceleration_vanishes_at_equilibrium(full) -> None:
    for dc in (0.0, 1150.0, 2150.0, 5000.0):
        eq = equilibrium(full, dc)
        scale = full.daccel(eq.stretch, dc) * eq.stretch
        assert abs(full.accel(eq.stretch, dc)) < 1e-10 * scale


@settings(max_examples=200, deadline=None)
@given(
    lam=st.floats(1.2, 8.0),
    phi=st.floats(0.0, 2.0e4),
    zeta=st.floats(2.0, 4.0),
)
def test_analytic_derivative_equals_numerical(full, lam, phi, zeta) -> None:
    lo, hi = full.stretch_domain(zeta)
    h = 1e-6 * lam
    if not lo < lam - h and lam + h < hi:
        return
    numeric = (full.accel(lam + h, phi, zeta) - full.accel(lam - h, phi, zeta)) / (2 * h)
    analytic = full.daccel(lam, phi, zeta)
    taylor = full.accel(Taylor.variable(lam, 1), phi, zeta).c[1]
    assert analytic == pytest.approx(taylor, rel=1e-10, abs=1e-3)
    assert analytic == pytest.approx(numeric, rel=1e-5, abs=1e-2 * abs(full.accel(lam, phi, zeta)))


def test_array_evaluation_matches_scalar(full) -> None:
    lam = np.linspace(3.0, 5.0, 7)
    np.testing.assert_allclose(full.accel(lam, 2150.0), [full.accel(x, 2150.0) for x in lam])


def test_stretch_limit_is_the_gent_locking_of_branch_alpha(li2021) -> None:
    full = FullModel(li2021)
    hi = full.stretch_limit
    assert hi == pytest.approx(8.246, abs=5e-4)
    invariant = hi**2 + li2021.lambda2_pre**2 + 1 / (hi**2 * li2021.lambda2_pre**2)
    assert invariant - 3 == pytest.approx(li2021.J_alpha, rel=1e-12)


def test_dashpot_rests_at_zeta_equal_lambda_and_follows_the_stretch(full) -> None:
    assert full.dashpot_rate(3.5, 3.5) == pytest.approx(0.0, abs=1e-15)
    assert full.dashpot_rate(3.6, 3.5) > 0  # stretched beyond the dashpot: it extends
    assert full.dashpot_rate(3.4, 3.5) < 0
    # Linearised relaxation rate about λ = ζ: dζ̇/dζ = −1/(τv) ⇒ creep time ≈ τv (plus spring).
    h = 1e-6
    slope = (full.dashpot_rate(3.5, 3.5 + h) - full.dashpot_rate(3.5, 3.5 - h)) / (2 * h)
    assert slope == pytest.approx(-1.0 / full.params.tau_v_s, rel=1e-4)


def test_pre_stretch_force_balances_branch_alpha_at_zero_voltage(full) -> None:
    # At λ = ζ = λ1p the film force equals P1, so only the spring term remains in g.
    p = full.params
    spring_only = 3 * p.spring_stiffness_N_per_m / (p.density_kg_per_m3 * p.volume_m3)
    spring_only *= p.lambda1_pre - p.spring_free_length_m / p.L1_m
    assert full.accel(p.lambda1_pre, 0.0) == pytest.approx(spring_only, rel=1e-12)
