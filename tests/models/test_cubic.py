"""The Taylor cubic: published coefficients, computed expansion, validity range."""

from __future__ import annotations

import pytest

from labrig.models import ModelError, equilibrium, expand_cubic, published_cubic, small_signal
from labrig.models.cubic import local_expansion


def test_published_coefficients_come_from_the_toml(cubic) -> None:
    assert cubic.origin == "published"
    assert cubic.coefficients(0.0) == (-1.0035e7, 4.8363e6, -9.6005e5, 1.142e5)
    c2 = cubic.coefficients(2150.0)[1]
    assert c2 == pytest.approx(4.8363e6 - 12.4574e-3 * 2150.0**2)


def test_computed_expansion_about_the_pre_stretch_vs_published(full, cubic) -> None:
    computed = expand_cubic(full)
    # model.md §3: published/computed ≈ 0.978 (C3), 0.979 (C4), 0.982 (voltage term) [open]
    ratios = (
        cubic.C3 / computed.C3,
        cubic.C4 / computed.C4,
        cubic.C2_voltage / computed.C2_voltage,
    )
    assert ratios == pytest.approx((0.978, 0.979, 0.982), abs=0.001)


def test_computed_cubic_is_exact_to_third_order(full) -> None:
    lam0 = 3.3
    computed = expand_cubic(full, lam0)
    for lam in (lam0 - 1e-3, lam0 + 1e-3):
        # error of a third-order expansion ~ h⁴
        assert computed.accel(lam, 0.0) == pytest.approx(full.accel(lam, 0.0), abs=1e-3)
    assert computed.daccel(lam0, 1000.0) == pytest.approx(full.daccel(lam0, 1000.0), rel=1e-12)


@pytest.mark.parametrize("dc", [1150.0, 2150.0, 3150.0, 6000.0])
def test_cubic_about_the_equilibrium_reproduces_the_full_small_signal(full, dc) -> None:
    eq = equilibrium(full, dc)
    local = expand_cubic(full, eq.stretch)
    assert small_signal(local, dc).frequency_hz == pytest.approx(
        small_signal(full, dc).frequency_hz, abs=1e-6
    )


def test_local_expansion_is_the_same_for_a_cubic_and_its_polynomial(cubic) -> None:
    k = local_expansion(cubic, 3.5, 2150.0)
    assert k[0] == pytest.approx(cubic.accel(3.5, 2150.0))
    assert k[1] == pytest.approx(cubic.daccel(3.5, 2150.0))


def test_valid_range_brackets_the_operating_stretches(full, cubic) -> None:
    lo, hi = cubic.valid_range()
    assert lo < 3.0 < equilibrium(full, 3150.0).stretch < hi < full.stretch_limit


def test_no_published_cubic_for_another_actuator(other) -> None:
    with pytest.raises(ModelError, match="--cubic computed"):
        published_cubic(other)
