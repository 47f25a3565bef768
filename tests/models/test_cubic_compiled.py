"""The cubic model's compiled equation of motion (models.cubic_compiled) against the
cubic's own formula (3-1) evaluated by numpy."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from labrig.models.cubic import CubicModel, published_cubic
from labrig.models.dynamics import SineBatch, _rhs_factory, start_state
from labrig.models.errors import ModelError
from labrig.models.frequency_sweep import SweepSettings, settle
from labrig.models.parameters import load_actuator
from labrig.models.protocol import ModelWrapper


@pytest.fixture(scope="module")
def cubic() -> CubicModel:
    return published_cubic(load_actuator())


class _NumpyOnly(ModelWrapper):
    """The cubic seen through delegation: time integration calls `accel`, `dashpot_rate`."""


def _formula(model: CubicModel, y: np.ndarray, t: float, drive: SineBatch,
             damping_rate: float) -> np.ndarray:
    """(3-1) written out: λ̈ = −(C1 + (C2 + C2v Φ²) λ + C3 λ² + C4 λ³) − 2ζ_d ω_n λ̇, ζ̇ = 0."""
    n = drive.omega_rad_s.size
    lam, rate = y[:n], y[n:2 * n]
    phi = drive.dc_V + drive.ac_V * np.sin(drive.omega_rad_s * t + drive.phase_rad)
    g = (model.C1 + (model.C2 + model.C2_voltage * phi**2) * lam + model.C3 * lam**2
         + model.C4 * lam**3)
    return np.concatenate([rate, -g - damping_rate * rate, np.zeros(n)])


@settings(max_examples=60, deadline=None)
@given(n=st.integers(1, 40), seed=st.integers(0, 2**32 - 1),
       t=st.floats(0.0, 30.0), dc=st.floats(0.0, 20_000.0), ac=st.floats(0.0, 2_000.0))
def test_the_compiled_right_hand_side_equals_the_cubic_formula(cubic, n, seed, t, dc, ac):
    rng = np.random.default_rng(seed)
    lam = rng.uniform(0.5, 8.0, n)
    y = np.concatenate([lam, rng.normal(0.0, 300.0, n), lam])
    drive = SineBatch(dc, ac, 2 * math.pi * rng.uniform(50.0, 900.0, n),
                      rng.uniform(0.0, 2 * math.pi, n))
    got = _rhs_factory(cubic, drive, 25.0, n)(t, y)
    scale = np.abs(_formula(cubic, y, t, drive, 25.0)).max()
    np.testing.assert_allclose(got, _formula(cubic, y, t, drive, 25.0), rtol=1e-11,
                               atol=1e-13 * scale)


def test_a_settling_run_is_the_same_through_either_path(cubic):
    """One batch of the sweep around the peak at 2150 V + 150 V AC: the compiled and the
    numpy right-hand sides give the same steady amplitudes and end states."""
    start = start_state(cubic, 2150.0)
    f_n = start.omega_n_rad_s / (2 * math.pi)
    freqs = np.linspace(0.97 * f_n, 1.01 * f_n, 7)
    loose = SweepSettings(rtol=1e-9, atol=1e-11, amplitude_rtol=1e-4)
    fast = settle(cubic, 2150.0, 150.0, 0.02, freqs, loose, start)
    slow = settle(_NumpyOnly(cubic), 2150.0, 150.0, 0.02, freqs, loose, start)
    assert [p.settle_s for p in fast.points] == [p.settle_s for p in slow.points]
    np.testing.assert_allclose([p.amplitude for p in fast.points],
                               [p.amplitude for p in slow.points], rtol=1e-9)
    np.testing.assert_allclose(fast.end_state, slow.end_state, rtol=1e-8, atol=1e-8)


def test_wrong_phase_lengths_are_refused(cubic):
    with pytest.raises(ModelError, match="2 drive phases for 3 trajectories"):
        cubic.sine_batch_rhs(0.0, 1.0, np.ones(3), np.zeros(2), 1.0)
    rhs = cubic.sine_batch_rhs(1000.0, 100.0, np.ones(3), 0.5, 1.0)  # a scalar phase: all
    drive = SineBatch(1000.0, 100.0, np.ones(3), np.full(3, 0.5))
    y = np.array([1.5, 1.6, 1.7, 0.0, 1.0, -1.0, 1.5, 1.6, 1.7])
    np.testing.assert_allclose(rhs(0.3, y), _formula(cubic, y, 0.3, drive, 1.0), rtol=1e-12)
