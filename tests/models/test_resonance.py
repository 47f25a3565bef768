"""Resonance methods against model.md §4 and the limits they must reach."""

from __future__ import annotations

import numpy as np
import pytest

from labrig.models import CubicModel, LinearisationError, elm, elm_paper, small_signal
from labrig.models.averaging import cos_power_averages, weighted_cos

VOLTS = (1150.0, 2150.0, 3150.0)


@pytest.mark.parametrize(
    ("dc", "full_hz", "cubic_hz"),
    list(zip(VOLTS, (242.67, 242.00, 241.26), (241.51, 241.04, 240.69), strict=True)),
)
def test_small_signal_frequencies(full, cubic, dc, full_hz, cubic_hz) -> None:
    assert small_signal(full, dc).frequency_hz == pytest.approx(full_hz, abs=0.05)
    assert small_signal(cubic, dc).frequency_hz == pytest.approx(cubic_hz, abs=0.05)


def test_full_model_stiffens_at_high_voltage(full) -> None:
    assert small_signal(full, 8000.0).frequency_hz == pytest.approx(266, abs=1.0)
    assert small_signal(full, 10000.0).frequency_hz == pytest.approx(320, abs=1.0)


@pytest.mark.parametrize(("dc", "ours"), list(zip(VOLTS, (304.3, 302.6, 299.9), strict=True)))
def test_elm_as_published(cubic, dc, ours) -> None:
    res = elm_paper(cubic, dc)
    assert res.frequency_hz == pytest.approx(ours, abs=0.1)
    assert "not about the equilibrium" in res.warnings[0]


def test_stiffness_conventions(li2021, full) -> None:
    res = small_signal(full, 2150.0)
    omega_sq = (2 * 3.141592653589793 * res.frequency_hz) ** 2
    assert res.stiffness_N_per_m == pytest.approx(li2021.end_mass_kg * omega_sq)
    assert res.stiffness_N_per_m == pytest.approx(1.24e3, rel=0.02)  # "about 1.2 kN/m"
    assert res.stiffness_paper_N_per_m == pytest.approx(0.01408 * omega_sq)


def test_elm_tends_to_small_signal_as_amplitude_vanishes(full, cubic) -> None:
    for model in (full, cubic):
        ss = small_signal(model, 2150.0).frequency_hz
        errors = [abs(elm(model, 2150.0, a).frequency_hz - ss) for a in (0.1, 0.01, 0.001)]
        # ⟨cos³⟩ ≠ 0 under the weight, so the quadratic term makes the shift linear in a
        assert errors[0] / errors[1] == pytest.approx(10, rel=0.05)
        assert errors[1] / errors[2] == pytest.approx(10, rel=0.05)
        assert errors[2] < 0.01
        assert elm(model, 2150.0, 0.0).frequency_hz == pytest.approx(ss, rel=1e-12)


def test_weighted_average_tends_to_the_period_average_as_s_vanishes() -> None:
    exact = cos_power_averages(2.0)
    assert (exact.c2, exact.c3, exact.c4) == pytest.approx((0.5, 1396 / 4225, 9 / 25))
    small = cos_power_averages(1e-4)
    assert (small.c2, small.c3, small.c4) == pytest.approx((0.5, 0.0, 3 / 8), abs=1e-6)
    assert weighted_cos(0, 0.3) == pytest.approx(1.0)
    with pytest.raises(ValueError):
        cos_power_averages(0.0)


def test_linearisation_failure_is_an_error_not_a_number(li2021) -> None:
    # A softening cubic g = k1 x + k3 x³ about λ = 8 (k3 < 0): ω² = k1 + k3 a² ⟨c⁴⟩/⟨c²⟩
    # turns negative for large vibrations, where no real frequency exists.
    k1, k3, x0 = 1.0e6, -5.0e4, 8.0
    poly = np.polynomial.Polynomial([0, k1, 0, k3])(np.polynomial.Polynomial([-x0, 1]))
    soft = CubicModel(li2021, *poly.coef[:2], 0.0, *poly.coef[2:], x0, "computed")
    assert elm(soft, 0.0, 0.0).stretch == pytest.approx(x0)
    assert elm(soft, 0.0, 1.0).frequency_hz > 0
    with pytest.raises(LinearisationError, match="linearisation invalid"):
        elm(soft, 0.0, 6.0)
