"""Harmonic balance labels a period doubling: the principal parametric resonance near 2 f_n.

The drive Φ_DC + Φ_AC sin ωt modulates the film's stiffness at ω, so a perturbation of the
period-1 response obeys a damped Mathieu equation δ̈ + 2ζω_n δ̇ + ω_n²(1 + ε cos ωt) δ = 0.
Its principal instability tongue (closed form, first order in ε) is centred on ω = 2ω_n
and reaches ω = 2ω_n(1 ± σ) with σ² = (ε/4)² − ζ²: its width w in frequency obeys
w² + (4 f_n ζ)² = (ε f_n)², the same for every damping, and closes for ζ > ε/4. Inside it a
Floquet multiplier lies beyond −1, so both edges are period doublings, never folds.
f_n is the small-signal resonance (the linearisation about the equilibrium, not harmonic
balance); ε is not needed: the closed form is checked between two dampings.
"""

from __future__ import annotations

import math

import pytest

from labrig.models import load_actuator, published_cubic, small_signal
from labrig.models.harmonic_balance import HBCurve, response_curve

DC_V, AC_V = 2150.0, 1000.0


@pytest.fixture(scope="module")
def cubic():
    return published_cubic(load_actuator())


@pytest.fixture(scope="module")
def f_n(cubic) -> float:
    return small_signal(cubic, DC_V).frequency_hz


def _tongue(curve: HBCurve) -> tuple[float, float]:
    kinds = [b.kind for b in curve.bifurcations]
    assert kinds == ["period-doubling", "period-doubling"], kinds
    lo, hi = (b.freq_hz for b in curve.bifurcations)
    return lo, hi


def test_the_parametric_resonance_near_twice_f_n_is_labelled_period_doubling(cubic, f_n):
    """Lightly damped (ζ = 0.002), 1000 V AC on 2150 V DC, swept 440 … 540 Hz: two period
    doublings centred on 2 f_n, the period-1 branch unstable between them with its largest
    multiplier real and beyond −1, and the curve warns of the f/2 response."""
    curve = response_curve(cubic, DC_V, AC_V, 440.0, 540.0, 0.002)
    assert curve.status == "ok"
    lo, hi = _tongue(curve)
    assert 0.5 * (lo + hi) == pytest.approx(2.0 * f_n, rel=2e-3)
    inside = [p for p in curve.points if lo < p.freq_hz < hi]
    assert inside and all(not p.stable for p in inside)
    for p in inside:
        big = max(p.floquet.mu, key=abs)
        assert abs(big.imag) < 1e-12 and big.real < -1.0
    assert all(p.stable for p in curve.points if p.freq_hz < lo - 1.0 or p.freq_hz > hi + 1.0)
    assert any("period doubling" in w for w in curve.warnings)


def test_the_tongue_narrows_with_damping_as_the_damped_mathieu_equation_says(cubic, f_n):
    """w² + (4 f_n ζ)² is the same at ζ = 0.002 and 0.007 (to the node spacing), and the
    tongue is closed at ζ = 0.012, above the threshold ε/4 that the ζ = 0.002 width gives."""
    widths = {}
    for zeta in (0.002, 0.007):
        lo, hi = _tongue(response_curve(cubic, DC_V, AC_V, 440.0, 540.0, zeta))
        widths[zeta] = hi - lo
    invariant = {z: w * w + (4.0 * f_n * z) ** 2 for z, w in widths.items()}
    assert invariant[0.007] == pytest.approx(invariant[0.002], rel=0.15)
    threshold = math.sqrt(invariant[0.002]) / (4.0 * f_n)  # ε/4
    assert 0.007 < threshold < 0.012
    closed = response_curve(cubic, DC_V, AC_V, 440.0, 540.0, 0.012)
    assert closed.status == "ok" and not closed.bifurcations
    assert all(p.stable for p in closed.points)
