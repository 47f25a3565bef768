"""The loop's arithmetic against closed forms of the SDOF resonator and of first-order loops."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from labrig.measure.pll import (
    LoopGains,
    PiLoop,
    QFromDither,
    allan_deviation,
    drive_ratio,
    natural_frequency,
    transient_weight,
)


def sdof_phase(f: float, fr: float, q: float) -> float:
    h = 1.0 / (1.0 - (f / fr) ** 2 + 1j * (f / fr) / q)
    return float(np.angle(h))


@pytest.mark.parametrize("f", [180.0, 230.0, 242.0, 250.0, 320.0])
def test_one_phase_points_at_the_natural_frequency(f) -> None:
    assert natural_frequency(f, sdof_phase(f, 242.0, 10.0), 10.0) == pytest.approx(242.0)


def test_the_drive_ratio_puts_the_phase_at_the_setpoint() -> None:
    for setpoint in (-0.5, -math.pi / 2, -2.5):
        r = drive_ratio(setpoint, 10.0)
        assert sdof_phase(242.0 * r, 242.0, 10.0) == pytest.approx(setpoint)


def test_a_loop_of_bandwidth_b_is_a_first_order_low_pass() -> None:
    gains = LoopGains.for_bandwidth(1.0, 0.05, tau_s=0.0)
    loop = PiLoop(gains, 0.0)
    out = [loop.update(1.0) for _ in range(200)]
    t = 0.05 * np.arange(1, 201)
    np.testing.assert_allclose(out, 1 - np.exp(-2 * math.pi * t), atol=1e-9)
    with pytest.raises(ValueError, match="too high"):
        LoopGains.for_bandwidth(10.0, 0.05, 0.0)


def test_the_transient_weight_of_a_first_order_envelope() -> None:
    tau, window = 0.013, 0.05
    t = np.linspace(0, window, 100001)
    assert transient_weight(window, tau) == pytest.approx(np.mean(np.exp(-t / tau)), rel=1e-4)


def test_q_from_a_dithered_phase_record() -> None:
    est = QFromDither(40)
    rng = np.random.default_rng(1)
    for k in range(40):
        fr = 242.0 + 0.01 * k  # a drifting resonance
        f = fr + (1.2 if (k // 2) % 2 == 0 else -1.2)
        est.add(0.05 * k, f, sdof_phase(f, fr, 10.0) + rng.normal(0, 1e-4))
    q = est.estimate()
    assert q is not None and q.q == pytest.approx(10.0, rel=5e-3) and q.stderr < 0.05


@settings(max_examples=40, deadline=None)
@given(
    n=st.integers(min_value=4, max_value=400),
    rate=st.sampled_from([1.0, 10.0, 20000.0 / 2000]),
    seed=st.integers(min_value=0, max_value=2**31),
    drift=st.floats(min_value=-1.0, max_value=1.0),
)
def test_allan_deviation_matches_allantools(n: int, rate: float, seed: int, drift: float) -> None:
    """The oracle is allantools' oadev (kept in the test extra only: it pulls pytest, sphinx
    and numpydoc with it), on white noise with a drift, at taus from 1 sample past the
    record (which both must drop)."""
    allantools = pytest.importorskip("allantools")
    rng = np.random.default_rng(seed)
    freq = 240.0 + rng.normal(0.0, 0.01, n) + drift * np.arange(n) / n
    taus = np.array([0.4, 1, 2, 3, 5, 8, 13, 40, 100, 1000]) / rate
    taus_a, dev_a, _, _ = allantools.oadev(freq, rate=rate, data_type="freq", taus=taus)
    taus_l, dev_l = allan_deviation(freq, rate, taus)
    np.testing.assert_allclose(taus_l, taus_a, rtol=1e-12)
    np.testing.assert_allclose(dev_l, dev_a, rtol=1e-9, atol=1e-15)


def test_allan_deviation_of_white_frequency_noise_is_sigma_over_sqrt_m() -> None:
    """Closed form: white frequency noise of rms σ has σ_y(mτ0) = σ/√m."""
    rng = np.random.default_rng(7)
    sigma = 0.02
    freq = rng.normal(0.0, sigma, 200_000)
    taus, dev = allan_deviation(freq, 1.0, np.array([1.0, 4.0, 16.0]))
    np.testing.assert_allclose(dev, sigma / np.sqrt(taus), rtol=0.03)
