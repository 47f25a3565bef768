"""Harmonic balance: residual, agreement with time integration, folds, super-harmonic."""

from __future__ import annotations

import math

import numpy as np
import pytest

from labrig.models import (
    FullModel,
    ModelError,
    NoConvergenceError,
    load_actuator,
    published_cubic,
    small_signal,
)
from labrig.models.frequency_sweep import SweepSettings, find_resonance, sweep
from labrig.models.harmonic_balance import (
    HarmonicBalance,
    HBSettings,
    find_peak,
    response_at,
    response_curve,
)
from labrig.models.methods import OperatingPoint, resonance


@pytest.fixture(scope="module")
def params():
    return load_actuator()


def test_solution_satisfies_the_balance_and_matches_time_integration(params):
    """Cubic (no dashpot): HB and the settled ODE agree on the amplitude to 1e-5."""
    cubic = published_cubic(params)
    freqs = [230.0, 241.0, 250.0]
    _, samples = response_at(cubic, 2150.0, 150.0, freqs, 0.02)
    ode = sweep(cubic, 2150.0, 150.0, freqs, 0.02, SweepSettings(rtol=1e-10, atol=1e-12,
                                                                 amplitude_rtol=1e-6))
    hb = HarmonicBalance(cubic, 2150.0, 150.0, 0.02)
    for s, p in zip(samples, ode.points, strict=True):
        (point,) = s.points
        om = 2 * math.pi * s.freq_hz / hb.omega_n
        assert np.abs(hb.residual(point.coefficients, om)).max() < 1e-9
        assert point.amplitude == pytest.approx(p.amplitude, rel=1e-5)
        assert point.harmonic_2f == pytest.approx(p.harmonic_2f, rel=1e-3)


@pytest.mark.parametrize(("which", "zeta"), [("full", 0.02), ("cubic", 0.02), ("full", 0.05),
                                             ("cubic", 0.05), ("full", 0.15), ("cubic", 0.15)])
def test_small_drive_resonance_is_the_damped_linear_peak(params, which, zeta):
    """The analytic oracle f_n √(1 − 2ζ_d²), up to the weak nonlinearity at 10 V."""
    model = FullModel(params) if which == "full" else published_cubic(params)
    f_n = small_signal(model, 2150.0).frequency_hz
    peak = find_peak(model, 2150.0, 10.0, zeta)
    assert peak.freq_hz == pytest.approx(f_n * math.sqrt(1 - 2 * zeta**2), abs=0.01)


@pytest.mark.parametrize("zeta", [0.05, 0.1])
def test_full_model_resonance_agrees_with_the_ode_sweep_at_bench_damping(params, zeta):
    """HB (dashpot frozen) against the time-integrated sweep (dashpot live), 150 V AC.

    The sweep's creep over its settling time lifts its peak by ≈ 0.005 Hz here; the two
    must agree within 0.05 Hz (issue 15; ζ_d = 0.05 is the virtual bench's damping).
    """
    full = FullModel(params)
    hb = find_peak(full, 2150.0, 150.0, zeta)
    ode = find_resonance(full, 2150.0, 150.0, zeta, SweepSettings())
    assert abs(hb.freq_hz - ode.freq_hz) < 0.05
    assert hb.amplitude == pytest.approx(ode.amplitude, rel=1e-3)


def test_large_drive_folds_into_hysteresis(params):
    full = FullModel(params)
    curve = response_curve(full, 2150.0, 800.0, 230.0, 270.0, 0.02)
    assert curve.status == "ok" and len(curve.folds_hz) == 2
    lo, hi = sorted(curve.folds_hz)
    assert 245.0 < lo < hi < 255.0  # hardening: the peak bends to higher frequency
    unstable = [p for p in curve.points if not p.stable]
    assert unstable and all(lo - 0.2 <= p.freq_hz <= hi + 0.2 for p in unstable)
    _, samples = response_at(full, 2150.0, 800.0, [240.0, 0.5 * (lo + hi), 260.0], 0.02)
    assert [len(s.points) for s in samples] == [1, 3, 1]  # three solutions inside the fold
    middle = sorted(samples[1].points, key=lambda p: p.amplitude)
    assert [p.stable for p in middle] == [True, False, True]


def test_super_harmonic_peak_near_half_the_resonance(params):
    full = FullModel(params)
    f_r = find_peak(full, 2150.0, 150.0, 0.02).freq_hz
    curve = response_curve(full, 2150.0, 150.0, 100.0, 140.0, 0.02)
    two_f = np.array([p.harmonic_2f for p in curve.points])
    i = int(np.argmax(two_f))
    assert 0 < i < len(two_f) - 1  # an interior peak
    assert curve.freq_hz[i] == pytest.approx(f_r / 2, abs=0.5)
    assert two_f[i] > 5 * max(two_f[0], two_f[-1])


def test_resonance_method_is_registered_and_reports_amplitude(params):
    res = resonance("harmonic-balance", FullModel(params),
                    OperatingPoint(dc_V=2150.0, ac_V=150.0, damping=0.02))
    assert 241.5 < res.frequency_hz < 243.0 and res.amplitude == pytest.approx(0.315, abs=0.01)


def test_failures_are_typed_not_values(params):
    cubic = published_cubic(params)
    with pytest.raises(ModelError):  # undamped: the peak grows to the domain's edge
        find_peak(cubic, 2150.0, 150.0, 0.0)
    with pytest.raises(NoConvergenceError):  # one Newton step per point: tiny steps, so
        # few points are allowed (the start's path in Φ_AC gets through with 5000 of them)
        find_peak(cubic, 2150.0, 150.0, 0.02, HBSettings(max_iter=1, max_points=50))
    with pytest.raises(ModelError, match="Φ_AC = 0"):
        find_peak(cubic, 2150.0, 0.0, 0.02)
    curve = response_curve(cubic, 2150.0, 150.0, 200.0, 300.0, 0.0)
    assert curve.status in ("stretch-limit", "no-convergence") and curve.message
