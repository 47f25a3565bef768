"""Equilibria against model.md §3, stability, and the breakdown-field voltage."""

from __future__ import annotations

import dataclasses

import pytest

from labrig.models import (
    CubicModel,
    ModelError,
    StretchLimitError,
    all_equilibria,
    equilibrium,
    max_dc_for_field,
)
from labrig.models.statics import film_limit_warnings, is_physical

# model.md §3: Φ_DC, paper λ_eq, published cubic, full model
TABLE = [
    (0.0, None, 3.488, 3.480),
    (1150.0, 3.5129, 3.5130, 3.5054),
    (2150.0, 3.5762, 3.5764, 3.5693),
    (3150.0, 3.6807, 3.6811, 3.6750),
]


@pytest.mark.parametrize(("dc", "paper", "cubic_ref", "full_ref"), TABLE)
def test_equilibria_match_the_table(full, cubic, dc, paper, cubic_ref, full_ref) -> None:
    assert equilibrium(full, dc).stretch == pytest.approx(full_ref, abs=5e-4)
    # The table prints 3 decimals at 0 V, 4 elsewhere.
    assert equilibrium(cubic, dc).stretch == pytest.approx(cubic_ref, abs=1e-4 if paper else 5e-4)
    if paper is not None:
        assert equilibrium(cubic, dc).stretch == pytest.approx(paper, abs=5e-4)


def test_no_pull_in_below_25_kV(full, cubic) -> None:
    previous = 0.0
    for dc in range(0, 25001, 2500):
        eq = equilibrium(full, float(dc))
        assert eq.stable and eq.stiffness_per_s2 > 0
        assert eq.stretch > previous  # the actuator keeps extending with voltage
        previous = eq.stretch
        assert eq.stretch < full.stretch_limit


def test_cubic_extrapolates_past_the_gent_limit_and_says_so(full, cubic) -> None:
    eq = equilibrium(cubic, 20000.0)
    assert eq.stretch == pytest.approx(9.5, abs=0.05)
    assert eq.stretch > full.stretch_limit
    assert eq.warnings and "outside its valid range" in eq.warnings[0]
    assert not equilibrium(cubic, 2150.0).warnings


def test_all_roots_are_listed_and_the_unstable_ones_flagged(li2021) -> None:
    # A softening cubic with three positive roots: stable, unstable, stable.
    # g = (λ-2)(λ-3)(λ-4) = λ³ - 9λ² + 26λ - 24
    cub = CubicModel(li2021, -24.0, 26.0, 0.0, -9.0, 1.0, 3.0, "computed")
    roots = all_equilibria(cub, 0.0)
    assert [round(r.stretch, 9) for r in roots] == [2.0, 3.0, 4.0]
    assert [r.stable for r in roots] == [True, False, True]
    with pytest.raises(ModelError, match="no stable equilibrium"):
        # g = -(λ - 3)(λ² + 1): one root, unstable
        equilibrium(CubicModel(li2021, 3.0, -1.0, 0.0, 3.0, -1.0, 3.0, "computed"), 0.0)
    with pytest.raises(StretchLimitError):
        equilibrium(CubicModel(li2021, 1.0, 0.0, 0.0, 0.0, 1.0, 3.0, "computed"), 0.0)


def test_max_dc_for_a_breakdown_field(full) -> None:
    dc, eq = max_dc_for_field(full, 100e6)
    assert eq.true_field_V_per_m == pytest.approx(100e6, rel=1e-9)
    assert dc == pytest.approx(5000.0, rel=0.01)  # model.md: ≈ 100 MV/m at 5 kV
    lower, _ = max_dc_for_field(full, 50e6)
    assert lower < dc
    with pytest.raises(ModelError):
        max_dc_for_field(full, -1.0)


def test_non_finite_voltage_is_refused(full) -> None:
    with pytest.raises(ModelError, match="not a finite number"):
        equilibrium(full, float("nan"))


def _true_field(params, dc_V: float, stretch: float) -> float:
    """E = Φ λ1 λ2 / L3, written out again from model.md (thickness L3/(λ1 λ2))."""
    return dc_V / (params.L3_m / (stretch * params.lambda2_pre))


def test_an_answer_beyond_the_films_breakdown_field_is_flagged(full) -> None:
    p = full.params
    eq = equilibrium(full, 1e9)
    assert _true_field(p, 1e9, eq.stretch) > p.breakdown_field_V_per_m
    assert eq.stable and not is_physical(eq.warnings)
    assert any("breakdown field" in w and "200 MV/m" in w for w in eq.warnings)
    # the Gent locking stretch, solved here by bisection: I1 - 3 = J_alpha with λ2 held
    lo, hi = p.lambda1_pre, 50.0
    for _ in range(200):
        mid = (lo + hi) / 2
        i1 = mid**2 + p.lambda2_pre**2 + 1 / (mid * p.lambda2_pre) ** 2
        lo, hi = (mid, hi) if i1 - 3 < p.J_alpha else (lo, mid)
    assert eq.stretch >= 0.95 * lo
    assert any("stretch limit" in w and f"{lo:.4g}" in w for w in eq.warnings)


@pytest.mark.parametrize("dc", [0.0, 2150.0, 5000.0])
def test_answers_within_the_films_limits_carry_no_flag(full, dc) -> None:
    eq = equilibrium(full, dc)
    assert _true_field(full.params, dc, eq.stretch) < full.params.breakdown_field_V_per_m
    assert is_physical(eq.warnings)


def test_the_field_flag_falls_back_to_the_polymer_ceiling_without_a_breakdown_field(
    full,
) -> None:
    bare = dataclasses.replace(full.params, breakdown_field_V_per_m=None)
    # 300 MV/m at 5 kV-ish is beyond this film's 200 MV/m but below any polymer's 1 GV/m
    stretch = 4.0
    dc = 300e6 * bare.L3_m / (stretch * bare.lambda2_pre)
    assert not is_physical(film_limit_warnings(full.params, dc, stretch))
    assert is_physical(film_limit_warnings(bare, dc, stretch))
    assert not is_physical(film_limit_warnings(bare, 5 * dc, stretch))
