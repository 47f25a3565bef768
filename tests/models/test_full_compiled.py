"""The compiled equation of motion (models.full_compiled) against the numpy one.

The oracle is the full model's own `accel` and `dashpot_rate` (the formulas of model.md §2
as first written, not the one-pass rewrite the kernel holds), evaluated by numpy; and a
whole settling run of the sweep through both paths."""

from __future__ import annotations

import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from labrig.models import full_compiled
from labrig.models.dynamics import SineBatch, _rhs_factory, start_state
from labrig.models.frequency_sweep import SweepSettings, settle
from labrig.models.full import FullModel
from labrig.models.parameters import load_actuator
from labrig.models.protocol import ModelWrapper


@pytest.fixture(scope="module")
def full() -> FullModel:
    return FullModel(load_actuator())


class _NumpyOnly(ModelWrapper):
    """The full model seen through delegation: its class does not define the compiled
    right-hand side, so time integration calls `accel` and `dashpot_rate`."""


def _numpy_rhs(model: FullModel, y: np.ndarray, t: float, drive: SineBatch,
               damping_rate: float) -> np.ndarray:
    n = drive.omega_rad_s.size
    lam, rate, zeta = y[:n], y[n:2 * n], y[2 * n:]
    phi = drive(t)
    return np.concatenate([rate, -model.accel(lam, phi, zeta) - damping_rate * rate,
                           model.dashpot_rate(lam, zeta)])


@settings(max_examples=60, deadline=None)
@given(n=st.integers(1, 40), seed=st.integers(0, 2**32 - 1),
       t=st.floats(0.0, 30.0), dc=st.floats(0.0, 20_000.0), ac=st.floats(0.0, 2_000.0))
def test_the_compiled_right_hand_side_equals_the_model_formulas(full, n, seed, t, dc, ac):
    rng = np.random.default_rng(seed)
    lo, hi = full.stretch_domain()
    lam = rng.uniform(lo + 0.05, hi - 0.05, n)
    zeta = lam * rng.uniform(0.8, 1.2, n)
    y = np.concatenate([lam, rng.normal(0.0, 300.0, n), zeta])
    drive = SineBatch(dc, ac, 2 * math.pi * rng.uniform(50.0, 900.0, n),
                      rng.uniform(0.0, 2 * math.pi, n))
    expected = _numpy_rhs(full, y, t, drive, 25.0)
    ok = np.isfinite(expected)
    got = _rhs_factory(full, drive, 25.0, n)(t, y)
    np.testing.assert_allclose(got[ok], expected[ok], rtol=1e-11, atol=1e-9)


def test_outside_the_domain_it_gives_what_numpy_gives(full):
    """A trial stage at λ = 0 or past the Gent lock must come back as numpy's inf/NaN or
    meaningless value (the solver rejects the step), not as a ZeroDivisionError from
    compiled code."""
    hi = full.stretch_domain()[1]
    y = np.array([0.0, hi + 0.5, 0.0, 0.0, 1.0, 1.0])
    drive = SineBatch(1000.0, 0.0, np.ones(2), np.zeros(2))
    with np.errstate(all="ignore"):
        got = _rhs_factory(full, drive, 1.0, 2)(0.0, y)
        expected = _numpy_rhs(full, y, 0.0, drive, 1.0)
    assert not np.isfinite(got[2])
    np.testing.assert_allclose(got, expected, rtol=1e-12, equal_nan=True)


def test_a_settling_run_is_the_same_through_either_path(full):
    """One batch of the sweep (7 frequencies around the peak at 10 kV + 800 V AC, settled
    to 1e-4): the compiled and the numpy right-hand sides give the same steady amplitudes
    and end states."""
    start = start_state(full, 10_000.0)
    f_n = start.omega_n_rad_s / (2 * math.pi)
    freqs = np.linspace(0.97 * f_n, 1.01 * f_n, 7)
    loose = SweepSettings(rtol=1e-9, atol=1e-11, amplitude_rtol=1e-4)
    fast = settle(full, 10_000.0, 800.0, 0.02, freqs, loose, start)
    slow = settle(_NumpyOnly(full), 10_000.0, 800.0, 0.02, freqs, loose, start)
    assert [p.settle_s for p in fast.points] == [p.settle_s for p in slow.points]
    np.testing.assert_allclose([p.amplitude for p in fast.points],
                               [p.amplitude for p in slow.points], rtol=1e-9)
    np.testing.assert_allclose(fast.end_state, slow.end_state, rtol=1e-8, atol=1e-8)


def test_a_scalar_phase_is_every_trajectorys_and_wrong_lengths_are_refused(full):
    """The compiled loop reads its length from the drive and checks no bounds: a scalar
    phase once read past the end of a length-1 array (numpy broadcast it). Now it is
    broadcast as numpy does, and a drive for another number of trajectories is refused."""
    from labrig.models.errors import ModelError

    lam = np.full(4, 2.4)
    y = np.concatenate([lam, np.zeros(4), np.full(4, 2.2)])
    drive = SineBatch(5000.0, 800.0, 2 * math.pi * np.array([200.0, 240.0, 260.0, 300.0]),
                      np.float64(0.7))  # type: ignore[arg-type]
    got = _rhs_factory(full, drive, 10.0, 4)(0.013, y)
    np.testing.assert_allclose(got, _numpy_rhs(full, y, 0.013, drive, 10.0), rtol=1e-12)
    with pytest.raises(ModelError, match="3 sine drives for a batch of 4"):
        _rhs_factory(full, SineBatch(0.0, 1.0, np.ones(3), np.zeros(3)), 1.0, 4)
    with pytest.raises(ModelError, match="2 drive phases for 3 trajectories"):
        full.sine_batch_rhs(0.0, 1.0, np.ones(3), np.zeros(2), 1.0)


def test_both_paths_take_the_same_steps(full):
    """Not only the same answer: the solver takes the same steps through either
    right-hand side (the same number of evaluations over 0.1 s at 10 kV + 800 V AC)."""
    from labrig.models.dynamics import integrate_batch

    start = start_state(full, 10_000.0)
    f_n = start.omega_n_rad_s / (2 * math.pi)
    n = 8
    drive = SineBatch(10_000.0, 800.0, 2 * math.pi * np.linspace(0.95, 1.05, n) * f_n,
                      np.zeros(n))
    y0 = np.concatenate([np.full(n, start.stretch), np.zeros(n), np.full(n, start.zeta)])
    rate = start.damping_rate_per_s(0.02)
    runs = [integrate_batch(m, drive, y0, (0.0, 0.1), np.array([]), rate, start.limits, 1e-9,
                            1e-11, 1.0 / (8 * 1.05 * f_n)) for m in (full, _NumpyOnly(full))]
    assert runs[0].steps == runs[1].steps
    np.testing.assert_allclose(runs[0].end_state, runs[1].end_state, rtol=1e-9, atol=1e-9)



def _numba_cache_path(env: dict[str, str]) -> Path:
    """Where numba's own cache locator puts the kernels' machine code, asked in a new
    process (the setting is read when the module defines its functions)."""
    code = ("from labrig.models import full_compiled as f; "
            "print(f.sine_batch_rhs._cache._cache_path)")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                         text=True, check=True, timeout=120)
    return Path(out.stdout.strip())


def test_the_compiled_code_goes_to_the_user_cache_folder(tmp_path: Path) -> None:
    """Never beside the module (read-only in a system-wide install): the user cache folder,
    or NUMBA_CACHE_DIR when the user sets it."""
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    env["XDG_CACHE_HOME"] = str(tmp_path / "cache home")
    path = _numba_cache_path(env)
    assert path.is_relative_to(tmp_path / "cache home" / "labrig" / "numba"), path
    assert not path.is_relative_to(Path(full_compiled.__file__).parent)
    env["NUMBA_CACHE_DIR"] = str(tmp_path / "mine")
    assert _numba_cache_path(env).is_relative_to(tmp_path / "mine")
