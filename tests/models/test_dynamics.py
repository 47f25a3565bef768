"""Time integration: the start state, linear response, Fig. 5, batches and the stretch limit."""

from __future__ import annotations

import math

import numpy as np
import pytest

from labrig.models import FullModel, ModelError, StretchLimitError, load_actuator, published_cubic
from labrig.models.dynamics import SineDrive, integrate_batch, simulate, start_state
from labrig.models.statics import equilibrium


@pytest.fixture(scope="module")
def full() -> FullModel:
    return FullModel(load_actuator())


def test_without_ac_the_run_stays_at_the_equilibrium_while_the_dashpot_creeps(full):
    r = simulate(full, SineDrive(2150.0, 0.0, 240.0), 0.05, damping=0.02)
    eq = equilibrium(full, 2150.0)
    assert r.stretch[0] == eq.stretch and r.zeta[0] == 3.0
    rate = float(full.dashpot_rate(eq.stretch, 3.0))
    assert r.zeta[-1] - 3.0 == pytest.approx(rate * 0.05, rel=1e-3)
    # The stretch follows the creeping equilibrium quasi-statically, without vibrating.
    crept = equilibrium(full, 2150.0, zeta=float(r.zeta[-1])).stretch
    assert abs(r.stretch[-1] - crept) < 1e-2 * abs(crept - eq.stretch)
    assert np.all(np.diff(r.stretch) >= -1e-12)
    assert np.all(np.isfinite(r.stretch))


def test_small_drive_matches_the_linear_forced_response(full):
    """Off resonance, a small drive gives |F|/√((ω_n² − ω²)² + (2ζω_nω)²)."""
    dc, ac, f, zeta = 2150.0, 5.0, 200.0, 0.05
    start = start_state(full, dc)
    r = simulate(full, SineDrive(dc, ac, f), 0.25, damping=zeta, samples_per_s=128 * f)
    last = r.stretch[-128:]
    amplitude = 0.5 * (last.max() - last.min())
    force = 0.5 * abs(full.accel(start.stretch, dc + ac) - full.accel(start.stretch, dc - ac))
    w, wn = 2 * math.pi * f, start.omega_n_rad_s
    linear = force / math.hypot(wn**2 - w**2, 2 * zeta * wn * w)
    assert amplitude == pytest.approx(linear, rel=0.01)


def _envelope(r, f: float) -> np.ndarray:
    n = round(r.t_s.size / (r.t_s[-1] * f))  # samples per drive period
    k = (r.stretch.size - 1) // n
    periods = r.stretch[: k * n].reshape(k, n)
    return 0.5 * (periods.max(axis=1) - periods.min(axis=1))


def test_fig5_beating_near_resonance_only(full):
    """Paper Fig. 5 (2150 V + 150 V, no added damping): beating at 238 Hz, not at 119/476."""
    env = {f: _envelope(simulate(full, SineDrive(2150.0, 150.0, f), 0.25), f)
           for f in (119.0, 238.0, 476.0)}
    e238 = env[238.0][5:]
    assert e238.max() > 3 * max(env[119.0].max(), env[476.0].max())
    assert e238.min() < 0.5 * e238.max()  # the envelope swings: beating
    for f in (119.0, 476.0):
        assert env[f].max() < 0.1


def test_a_batch_integrates_each_trajectory_as_if_alone(full):
    start = start_state(full, 2150.0)
    freqs = np.array([200.0, 240.0])
    y0 = np.concatenate([np.full(2, start.stretch), np.zeros(2), np.full(2, start.zeta)])
    t = np.linspace(0.0, 0.05, 51)
    rate = start.damping_rate_per_s(0.02)
    both = integrate_batch(full, lambda s: 2150.0 + 150.0 * np.sin(2 * np.pi * freqs * s), y0,
                           (0.0, 0.05), t, rate, start.limits, 1e-10, 1e-12, 1 / 2000)
    for i, f in enumerate(freqs):
        one = simulate(full, SineDrive(2150.0, 150.0, f), 0.05, 0.02, samples_per_s=1000,
                       rtol=1e-10, atol=1e-12)
        assert np.abs(both.y[i] - one.stretch).max() < 1e-7


def test_reaching_the_stretch_limit_stops_the_run(full):
    with pytest.raises(StretchLimitError, match="stretch reached"):
        simulate(full, lambda t: 30000.0 if t > 1e-3 else 0.0, 0.02, dc_V=0.0)


def test_cubic_has_no_dashpot_and_runs_too():
    cubic = published_cubic(load_actuator())
    r = simulate(cubic, SineDrive(2150.0, 150.0, 238.0), 0.05, 0.02)
    assert np.all(r.zeta == cubic.zeta_default)
    assert 3.2 < r.stretch.min() < r.stretch.max() < 4.0


def test_bad_damping_is_refused(full):
    with pytest.raises(ModelError, match="damping"):
        simulate(full, SineDrive(2150.0, 150.0, 238.0), 0.01, damping=-0.1)
