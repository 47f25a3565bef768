"""Numerical stepped sweep: convergence, the amplitude definition, resonance, both cores."""

from __future__ import annotations

import math
import os
from dataclasses import replace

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
from labrig.models.methods import RESONANCE_METHODS, OperatingPoint, resonance

FAST = SweepSettings(freq_tol_hz=0.05)


@pytest.fixture(scope="module")
def params():
    return load_actuator()


@pytest.mark.parametrize("zeta", [0.02, 0.05, 0.15])
def test_small_drive_resonance_is_the_damped_linear_peak(params, zeta):
    """Φ_AC → small: the displacement peak of a damped linear oscillator, f_n √(1 − 2ζ_d²).

    An analytic oracle at light damping and at the bench's (0.05) and beyond: 2.0 Hz and
    5.4 Hz below f_n at 0.05 and 0.15, so the damping term is really in the sweep.
    """
    cubic = published_cubic(params)
    f_n = small_signal(cubic, 2150.0).frequency_hz
    found = find_resonance(cubic, 2150.0, 10.0, zeta, FAST)
    assert found.freq_hz == pytest.approx(f_n * math.sqrt(1 - 2 * zeta**2), abs=0.01)
    assert all(p.converged for lev in found.levels for p in lev.points)


def test_full_model_small_drive_within_0p1_hz_of_small_signal(params):
    full = FullModel(params)
    res = resonance("ode-sweep", full, OperatingPoint(dc_V=2150.0, ac_V=10.0, damping=0.02))
    assert abs(res.frequency_hz - small_signal(full, 2150.0).frequency_hz) < 0.1
    assert res.method == "ode-sweep" and "ode-sweep" in RESONANCE_METHODS


def test_amplitude_is_half_max_minus_min_and_harmonics_are_consistent(params):
    cubic = published_cubic(params)
    result = sweep(cubic, 2150.0, 10.0, [200.0, 242.0, 300.0], 0.02, FAST)
    for p in result.points:
        assert p.converged
        assert p.amplitude == pytest.approx(0.5 * (p.max_stretch - p.min_stretch), rel=1e-12)
        assert p.harmonic_f == pytest.approx(p.amplitude, rel=0.02)  # nearly sinusoidal
        assert p.harmonic_2f < 0.05 * p.harmonic_f and p.harmonic_half < 1e-3 * p.amplitude
    amps = result.amplitude
    assert amps[1] > 5 * max(amps[0], amps[2])  # resonant amplification


def test_two_workers_and_one_give_the_same_numbers(params, process_start_method):
    """A process pool of two (forked, and spawned as on Windows) against one process."""
    cubic = published_cubic(params)
    freqs = np.linspace(230.0, 250.0, 4)
    two = sweep(cubic, 2150.0, 150.0, freqs, 0.02, replace(FAST, workers=2))
    one = sweep(cubic, 2150.0, 150.0, freqs, 0.02, replace(FAST, workers=1))
    assert one.workers_used == 1
    if (os.cpu_count() or 1) >= 2:  # the pool really ran (not its serial fallback)
        assert two.workers_used == 2
    assert np.allclose(two.amplitude, one.amplitude, rtol=1e-5)


def test_without_damping_the_amplitude_never_converges(params):
    cubic = published_cubic(params)
    settings = replace(FAST, undamped_duration_s=0.15, points_per_level=6, workers=1)
    with pytest.raises(NoConvergenceError, match="no damping"):
        find_resonance(cubic, 2150.0, 150.0, 0.0, settings)
    result = sweep(cubic, 2150.0, 150.0, [240.0], 0.0, settings)
    assert not result.points[0].converged and "never decays" in result.warnings[0]


def test_no_drive_is_an_error_not_a_number(params):
    with pytest.raises(ModelError, match="Φ_AC = 0"):
        find_resonance(published_cubic(params), 2150.0, 0.0, 0.02)
