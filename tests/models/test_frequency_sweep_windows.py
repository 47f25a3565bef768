"""The sweep's settling windows and sample times, over the whole damping range of real benches.

Property-based: for any batch (f_min ≤ f ≤ f_max), damping ratio, small-signal frequency
and samples per period, every window of `window_s` holds every frequency's measurement
block of `sample_times`, locked to whole drive periods. Until issue 15 the window shrank
to 4/f_min at ζ_d ≥ 0.04 and frequencies just above f_min got sample times before the
window's start (`ValueError: Values in t_eval are not within t_span`).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from labrig.models import ModelError
from labrig.models.dynamics import start_state
from labrig.models.frequency_sweep import (
    _PAD,
    SweepSettings,
    run_batch,
    sample_times,
    window_s,
)

batches = st.tuples(
    st.floats(1.0, 5000.0),  # f_min, Hz
    st.floats(1.0, 3.0),  # f_max / f_min
    st.floats(0.0, 1.0),  # where f lies between them
    st.one_of(st.just(0.0), st.floats(0.001, 0.7)),  # ζ_d
    st.floats(0.2, 5.0),  # f_n / f_min
    st.sampled_from([8, 16, 63, 64, 256]),  # samples per drive period
    st.integers(0, 20000),  # windows already run
)


@settings(max_examples=200, deadline=None)
@given(batches)
def test_every_sample_lies_inside_its_window_and_is_phase_locked(case) -> None:
    f_min, ratio, where, damping, fn_ratio, s, k = case
    f_max = f_min * ratio
    freqs = np.array([f_min, f_min + where * (f_max - f_min), f_max])
    omega_n = 2.0 * math.pi * fn_ratio * f_min
    window = window_s(freqs, damping, omega_n, s)
    if damping > 0:  # one decay time at least
        assert window >= 1.0 / (damping * omega_n)
    t0 = k * window
    t1 = t0 + window
    times = sample_times(t1, freqs, s)
    assert times.shape == (3, 2 * s + 2 * _PAD)
    assert np.all(times >= t0) and np.all(times <= t1)
    spacing = np.diff(times, axis=1)
    period = 1.0 / freqs[:, None]
    assert np.allclose(spacing, period / s, rtol=1e-6, atol=1e-9 * t1)
    # the core block starts at a whole number of drive periods and spans exactly two
    start = times[:, _PAD] * freqs
    assert np.allclose(start, np.round(start), atol=1e-6 * max(1.0, t1 * f_max))
    assert np.allclose(times[:, _PAD + 2 * s] - times[:, _PAD], 2.0 * period[:, 0])


def test_heavily_damped_batch_just_above_f_min_runs(cubic) -> None:
    """The case that crashed: ζ_d = 0.05, frequencies just above the batch's lowest."""
    start = start_state(cubic, 1150.0)
    f_n = start.omega_n_rad_s / (2 * math.pi)
    freqs = f_n * np.array([0.88, 0.8801, 0.9])
    points = run_batch(cubic, 1150.0, 150.0, 0.05, freqs, SweepSettings(workers=1), start)
    assert all(p.converged for p in points)
    assert all(p.settle_s > 0 and p.amplitude > 0 for p in points)


def test_settings_refuse_too_few_samples() -> None:
    with pytest.raises(ModelError, match="samples_per_period"):
        SweepSettings(samples_per_period=4)
