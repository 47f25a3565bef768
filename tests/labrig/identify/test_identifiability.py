"""The Fisher analysis against closed forms: a linear least-squares problem's covariance
is (JᵀJ)⁻¹, and a column the data do not see has no finite σ."""

from __future__ import annotations

import math

import numpy as np
import pytest

from labrig.identify.identifiability import IDENTIFIED_MAX_REL, fisher


def test_independent_parameters_get_their_closed_form_sigma() -> None:
    # residuals r_i = x_i/σ_i (one measurement each): σ(x_i) = σ_i exactly
    sigmas = np.array([0.01, 0.1, 0.5])
    info = fisher(("a", "b", "c"), np.diag(1 / sigmas))
    for name, s in zip("abc", sigmas, strict=True):
        assert info.rel_sigma(name) == pytest.approx(s, rel=1e-12)
    assert info.identified("a") and info.identified("b") and not info.identified("c")
    assert IDENTIFIED_MAX_REL < 0.5


def test_a_parameter_the_data_do_not_see_has_no_sigma() -> None:
    jac = np.array([[1.0, 0.0], [2.0, 0.0], [0.5, 0.0]]) * 100
    info = fisher(("seen", "unseen"), jac)
    assert math.isinf(info.rel_sigma("unseen")) and not info.identified("unseen")
    assert info.rel_sigma("seen") == pytest.approx(1 / (100 * math.sqrt(1 + 4 + 0.25)))
    assert any(c.powers == {"unseen": 1.0} and not c.determined for c in info.combinations)


def test_two_parameters_seen_only_as_a_product_give_one_combination() -> None:
    # r = (x_a + x_b)/σ at two points: only ln(a·b) is determined (σ/√2), a/b not at all
    sigma = 0.01
    jac = np.array([[1.0, 1.0], [1.0, 1.0]]) / sigma
    info = fisher(("a", "b"), jac)
    assert not info.identified("a") and not info.identified("b")
    best = info.combinations[0]
    assert set(best.powers) == {"a", "b"} and best.powers["a"] == pytest.approx(best.powers["b"])
    assert best.rel_sigma == pytest.approx(sigma / math.sqrt(2), rel=1e-9)


def test_nuisance_columns_are_marginalised() -> None:
    """r1 = (x + β·s)/σ, prior r2 = β: var(x) = σ² + s² (the offset adds in quadrature)."""
    sigma, s = 0.02, 0.03
    jac = np.array([[1 / sigma, s / sigma], [0.0, 1.0]])
    info = fisher(("x", "offset"), jac, nuisance=1)
    assert info.names == ("x",)
    assert info.rel_sigma("x") == pytest.approx(math.hypot(sigma, s), rel=1e-9)


def test_the_covariance_scales_with_chi2() -> None:
    info = fisher(("a",), np.array([[10.0]]), scale=4.0)
    assert info.rel_sigma("a") == pytest.approx(0.2)
