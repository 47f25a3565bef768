"""The compiled kernels of harmonic balance against independent constructions.

`assemble` against the Galerkin matrix built by brute force (the real Fourier basis
sampled on a grid, P·diag(∂g/∂λ)·Γ as dense products, plus the linear part written from
its definition); `monodromy` against the exact exponential of a constant system (scipy's
expm) and against `models.floquet.monodromy`, the numpy path with its pairwise product.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.linalg import expm

from labrig.models.floquet import monodromy as numpy_monodromy
from labrig.models.hb_compiled import assemble, monodromy


def _basis(h: int, samples: int) -> np.ndarray:
    """(samples, 2h + 1): 1, cos τ, sin τ, ..., cos hτ, sin hτ at equally spaced τ."""
    tau = 2.0 * math.pi * np.arange(samples) / samples
    cols = [np.ones(samples)]
    for k in range(1, h + 1):
        cols += [np.cos(k * tau), np.sin(k * tau)]
    return np.stack(cols, axis=1)


@pytest.mark.parametrize("h", [1, 5, 24, 90])
def test_assemble_is_the_galerkin_matrix_plus_the_linear_part(h: int) -> None:
    rng = np.random.default_rng(h)
    samples = 8 * (2 * h + 1) + 16
    tau = 2.0 * math.pi * np.arange(samples) / samples
    # a smooth periodic ∂g/∂λ with harmonics up to 2h (every entry of the matrix is exact)
    dg = 3.0 + sum(
        rng.normal() * np.cos(m * tau) + rng.normal() * np.sin(m * tau) for m in range(1, 2 * h + 1)
    )
    om, damping = 1.3, 0.04
    n = 2 * h + 1
    basis = _basis(h, samples)
    # projection: coefficient of 1 is the mean, of cos/sin twice the mean of the product
    weights = np.full(n, 2.0 / samples)
    weights[0] = 1.0 / samples
    want = (basis * weights).T @ (dg[:, None] * basis)
    for k in range(1, h + 1):
        a, b = 2 * k - 1, 2 * k
        want[a, a] -= (om * k) ** 2  # Ω² d²/dτ² of cos kτ and sin kτ
        want[b, b] -= (om * k) ** 2
        want[a, b] += 2.0 * damping * om * k  # 2ζΩ d/dτ sin kτ = 2ζΩk cos kτ
        want[b, a] -= 2.0 * damping * om * k
    spec = np.fft.rfft(dg) / samples
    big = np.full((n + 1, n + 1), np.nan)
    assemble(spec.real, spec.imag, h, om, damping, big)
    # rounding of the linear part's Ω²k² (1.4e4 at 90 harmonics) sets the scale
    np.testing.assert_allclose(big[:n, :n], want, rtol=0, atol=1e-12 * max(1.0, (om * h) ** 2))
    assert np.isnan(big[n]).all() and np.isnan(big[:, n]).all()  # the border is left alone


@pytest.mark.parametrize(
    ("k", "om", "zeta"),
    [(1.0, 1.0, 0.02), (0.2, 1.7, 0.1), (-0.3, 0.9, 0.05), (4.0, 0.5, 0.0), (0.0025, 1.0, 0.05)],
)
def test_monodromy_of_a_constant_system_is_its_exponential(
    k: float, om: float, zeta: float
) -> None:
    """k constant: y' = A y with A = [[0, 1], [−k/Ω², −2ζ/Ω]] over 2π, exactly expm:
    oscillating steps, growing ones (k < 0), and k = ζ² (w = 0, the limit h)."""
    a = np.array([[0.0, 1.0], [-k / om**2, -2.0 * zeta / om]])
    got = monodromy(np.full((1, 256), k), np.array([om]), zeta)[0]
    np.testing.assert_allclose(got, expm(2.0 * math.pi * a), rtol=1e-9, atol=1e-12)


def test_monodromy_is_the_numpy_paths_to_rounding() -> None:
    rng = np.random.default_rng(7)
    steps = 1024
    tau = 2.0 * math.pi * (np.arange(steps) + 0.5) / steps
    stiff = np.stack(
        [0.8 + 0.5 * np.cos(tau + rng.uniform(0, 6)) + 0.1 * np.sin(3 * tau) for _ in range(4)]
    )
    oms = np.array([0.9, 1.0, 1.1, 2.05])
    got = monodromy(stiff, oms, 0.03)
    want = numpy_monodromy(stiff, oms, 0.03)
    np.testing.assert_allclose(got, want, rtol=1e-10, atol=1e-12)


def test_monodromy_with_both_kinds_of_step_is_the_numpy_paths_to_rounding() -> None:
    """q < 0 on part of the period: the real arithmetic's cos/sin and cosh/sinh branches
    against the numpy path's complex functions."""
    rng = np.random.default_rng(11)
    steps = 2048
    tau = 2.0 * math.pi * (np.arange(steps) + 0.5) / steps
    stiff = np.stack(
        [0.8 + 0.9 * np.cos(tau + rng.uniform(0, 6)) + 0.1 * np.sin(3 * tau) for _ in range(5)]
    )
    oms = np.array([0.85, 0.9, 1.0, 1.1, 2.05])
    want = numpy_monodromy(stiff, oms, 0.03)
    np.testing.assert_allclose(
        monodromy(stiff, oms, 0.03), want, rtol=1e-10, atol=1e-12 * np.abs(want).max()
    )
