"""Truncated Taylor arithmetic against series known in closed form."""

from __future__ import annotations

import math

import numpy as np
import pytest

from labrig.models.taylor import Taylor


def test_reciprocal_and_powers() -> None:
    x = Taylor.variable(2.0, 4)
    # 1/x about 2: Σ (-1)^k h^k / 2^(k+1)
    np.testing.assert_allclose((1.0 / x).c, [(-1) ** k / 2 ** (k + 1) for k in range(5)])
    # x**-3 derivatives: -3 x^-4, 12 x^-5, -60 x^-6
    d = (x**-3).derivatives()
    np.testing.assert_allclose(d[:4], [2**-3, -3 * 2**-4, 12 * 2**-5, -60 * 2**-6])


def test_rational_expression_matches_exact_derivatives() -> None:
    x0 = 0.7
    t = Taylor.variable(x0, 3)
    f = (t * t + 1.0) / (3.0 - t)
    # f = (x² + 1)/(3 − x): compare with derivatives by sympy-free hand algebra:
    # f = -x - 3 + 10/(3 - x) → f' = -1 + 10/(3-x)², f'' = 20/(3-x)³, f''' = 60/(3-x)⁴
    u = 3 - x0
    expected = [(x0**2 + 1) / u, -1 + 10 / u**2, 20 / u**3, 60 / u**4]
    np.testing.assert_allclose(f.derivatives(), expected, rtol=1e-13)


def test_non_integer_power_is_refused() -> None:
    with pytest.raises(TypeError):
        Taylor.variable(1.0, 2) ** 0.5  # type: ignore[operator]
    assert math.isfinite(float((Taylor.variable(1.0, 2) ** 0).c[0]))
