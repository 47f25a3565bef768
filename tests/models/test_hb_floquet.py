"""Harmonic balance's Floquet multipliers against oracles it does not compute.

A perturbation δ of a periodic solution λ(τ) obeys Ω² δ'' + 2ζ_d Ω δ' + k(τ) δ = 0 with
k(τ) = ∂g/∂λ(λ(τ), Φ(τ))/ω_n², Φ(τ) = Φ_DC + Φ_AC sin τ. Three oracles:

- **Liouville** (any solution, any model): the product of the two multipliers is
  exp(−4π ζ_d/Ω), whatever k(τ) is.
- **Closed form** at a small drive: k is 1 (ω_n is the linearisation's) up to the tiny
  modulation, so the multipliers are exp(2π s) for the roots of Ω² s² + 2ζ_d Ω s + 1 = 0:
  |μ| = exp(−2π ζ_d/Ω), arg μ = ±2π √(1 − ζ_d²)/Ω.
- **Independent integration** at a large drive (the folded curve of 800 V AC, with an
  unstable middle branch): λ(τ) summed here from the point's coefficients, k(τ) from the
  model's own ∂g/∂λ at every τ scipy asks for, the monodromy matrix from `solve_ivp` on
  the 2 × 2 variational system at tight tolerance.
"""

from __future__ import annotations

import cmath
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from labrig.models import FullModel, load_actuator, published_cubic
from labrig.models.harmonic_balance import HarmonicBalance, response_curve

DC_V = 2150.0


@pytest.fixture(scope="module")
def params():
    return load_actuator()


def _omega(hb: HarmonicBalance, freq_hz: float) -> float:
    return 2.0 * math.pi * freq_hz / hb.omega_n


@pytest.mark.parametrize("zeta", [0.02, 0.1])
def test_at_a_small_drive_the_multipliers_are_the_linear_resonators_closed_form(params, zeta):
    """1 V AC on 2150 V DC, 200 … 300 Hz: every point's pair is exp(2πs) of the damped linear
    resonator at its own Ω, and every point is stable (no bifurcation)."""
    cubic = published_cubic(params)
    curve = response_curve(cubic, DC_V, 1.0, 200.0, 300.0, zeta)
    hb = HarmonicBalance(cubic, DC_V, 1.0, zeta)
    assert curve.status == "ok" and len(curve.points) > 10
    assert not curve.bifurcations and all(p.stable for p in curve.points)
    for p in curve.points:
        om = _omega(hb, p.freq_hz)
        s = complex(-zeta, math.sqrt(1.0 - zeta * zeta)) / om
        want = sorted(
            [cmath.exp(2 * math.pi * s), cmath.exp(2 * math.pi * s.conjugate())],
            key=lambda z: z.imag,
        )
        got = sorted(p.floquet.mu, key=lambda z: z.imag)
        np.testing.assert_allclose(got, want, atol=2e-4, err_msg=f"{p.freq_hz} Hz")
        assert p.floquet.largest == pytest.approx(math.exp(-2 * math.pi * zeta / om), rel=1e-3)


def _monodromy_by_integration(
    model, hb: HarmonicBalance, coefficients: np.ndarray, om: float
) -> np.ndarray:
    """The variational system's monodromy from scipy, with λ(τ) summed from the Fourier
    coefficients a0 + Σ a_k cos kτ + b_k sin kτ (not harmonic balance's synthesis)."""
    a0, a, b = coefficients[0], coefficients[1::2], coefficients[2::2]
    k = np.arange(1, a.size + 1)

    def stiffness(tau: float) -> float:
        lam = a0 + float(np.sum(a * np.cos(k * tau) + b * np.sin(k * tau)))
        phi = hb.dc_V + hb.ac_V * math.sin(tau)
        return float(model.daccel(lam, phi, hb.zeta)) / hb.omega_n**2

    def rhs(tau: float, y: np.ndarray) -> np.ndarray:
        return np.array([y[1], -(stiffness(tau) * y[0] + 2 * hb.damping * om * y[1]) / om**2])

    cols = [
        solve_ivp(rhs, (0.0, 2 * math.pi), e, rtol=1e-10, atol=1e-12).y[:, -1] for e in np.eye(2)
    ]
    return np.column_stack(cols)


def test_on_a_folded_curve_the_multipliers_match_an_independent_integration(params):
    """800 V AC (the hysteresis cell of test_harmonic_balance.py): a stable point on each
    side of the fold and the unstable middle branch, each point's multipliers against the
    integrated monodromy; the unstable one has a real multiplier beyond +1 (a fold's), and
    Liouville holds at every point of the curve."""
    full = FullModel(params)
    zeta = 0.02
    curve = response_curve(full, DC_V, 800.0, 230.0, 270.0, zeta)
    hb = HarmonicBalance(full, DC_V, 800.0, zeta)
    assert curve.status == "ok"
    for p in curve.points:
        om = _omega(hb, p.freq_hz)
        product = p.floquet.mu[0] * p.floquet.mu[1]
        assert abs(product.imag) < 1e-9
        assert product.real == pytest.approx(math.exp(-4 * math.pi * zeta / om), rel=1e-9)
    unstable = [p for p in curve.points if not p.stable]
    stable = [p for p in curve.points if p.stable]
    assert unstable and stable
    chosen = [stable[0], unstable[len(unstable) // 2], stable[-1]]
    for p in chosen:
        om = _omega(hb, p.freq_hz)
        want = np.linalg.eigvals(_monodromy_by_integration(full, hb, p.coefficients, om))
        want = sorted(want, key=lambda z: (-abs(z), z.imag))
        got = sorted(p.floquet.mu, key=lambda z: (-abs(z), z.imag))
        np.testing.assert_allclose(got, want, rtol=1e-4, atol=1e-5, err_msg=f"{p.freq_hz} Hz")
    big = max(unstable[len(unstable) // 2].floquet.mu, key=abs)
    assert abs(big.imag) < 1e-12 and big.real > 1.0
    assert [b.kind for b in curve.bifurcations] == ["fold", "fold"]
