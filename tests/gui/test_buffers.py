"""The Qt-free parts: ring buffer, min/max decimation, spectrum scaling, model overlay."""

from __future__ import annotations

import threading

import numpy as np
import pytest

from labrig.gui.decimate import MinMaxDecimator, minmax
from labrig.gui.overlay import overlay_resonance
from labrig.gui.ring_buffer import RingBuffer
from labrig.gui.spectrum import AmplitudeSpectrum
from labrig.models import FullModel, load_actuator, small_signal


def test_ring_buffer_keeps_the_newest_samples_across_the_wrap() -> None:
    rb = RingBuffer(("a", "b"), 10)
    for start in range(0, 24, 4):
        block = np.arange(start, start + 4, dtype=float)
        rb.write((block, -block), start)
    out = np.full((2, 8), np.nan)
    start, count = rb.latest(out)
    assert (start, count) == (16, 8)
    np.testing.assert_array_equal(out[0], np.arange(16, 24))
    np.testing.assert_array_equal(out[1], -np.arange(16, 24))
    assert rb.end_index == 24 and rb.gaps == 0


def test_ring_buffer_counts_gaps_and_restarts_on_a_new_run() -> None:
    rb = RingBuffer(("a",), 100)
    rb.write((np.ones(10),), 0)
    rb.write((np.ones(10),), 15)  # five samples never arrived
    assert rb.gaps == 5
    out = np.zeros((1, 50))
    assert rb.latest(out) == (15, 10)  # only what follows the gap
    rb.write((np.full(4, 2.0),), 0)  # a new run starts at 0 again
    assert rb.latest(out) == (0, 4)


def test_ring_buffer_reader_never_sees_half_a_block() -> None:
    rb = RingBuffer(("a",), 5000)
    stop = threading.Event()

    def writer() -> None:
        i = 0
        while not stop.is_set():
            rb.write((np.full(1000, float(i)),), i * 1000)
            i += 1

    t = threading.Thread(target=writer)
    t.start()
    out = np.zeros((1, 1000))
    try:
        for _ in range(2000):
            start, count = rb.latest(out)
            if count == 1000 and start % 1000 == 0:
                assert np.all(out[0] == out[0, 0])
    finally:
        stop.set()
        t.join()


def test_minmax_keeps_a_single_sample_spike_that_striding_loses() -> None:
    y = np.zeros(100_000)
    y[12_345] = 5.0
    x, d = minmax(y, 500)
    assert d.max() == 5.0
    assert y[::200].max() == 0.0  # naive striding misses it
    dec = MinMaxDecimator(100_000, 500)
    assert len(dec(y)) == 1000
    first = np.argmax(d) // 2 * 2  # the pixel column's (min, max) pair holds the spike
    assert x[first] <= 12_345 <= x[first + 1]


def test_minmax_envelope_of_a_sine_is_its_amplitude() -> None:
    t = np.arange(250_000) / 250_000
    y = 3.0 * np.sin(2 * np.pi * 240 * t)
    _, d = minmax(y, 1000)
    assert d.max() == pytest.approx(3.0, rel=1e-3)
    assert d.min() == pytest.approx(-3.0, rel=1e-3)


def test_spectrum_peak_equals_the_sine_amplitude() -> None:
    fs = 20_000.0
    t = np.arange(20_000) / fs
    y = 1e-3 + 2e-6 * np.sin(2 * np.pi * 242.0 * t) + 1e-7 * np.sin(2 * np.pi * 484.0 * t)
    spec = AmplitudeSpectrum(20_000, fs, 800.0)
    amp = spec(y)
    assert spec.resolution_Hz == 1.0
    assert spec.freq_Hz[np.argmax(amp)] == pytest.approx(242.0)
    assert amp.max() == pytest.approx(2e-6, rel=1e-3)
    assert spec.value_at(484.0) == pytest.approx(1e-7, rel=1e-2)
    y[100:200] = np.nan  # invalid laser samples do not poison the spectrum
    assert np.isfinite(spec(y)).all()


def test_overlay_is_the_scene_method_at_the_present_dc() -> None:
    model = FullModel(load_actuator())
    line = overlay_resonance(model, 2150.0)
    assert line.method == "small-signal"
    assert line.frequency_Hz == pytest.approx(small_signal(model, 2150.0).frequency_hz)
    assert "small-signal" in line.label and f"{line.frequency_Hz:.2f} Hz" in line.label


def test_rolling_minmax_matches_the_one_shot_decimation_of_the_window() -> None:
    from labrig.gui.decimate import RollingMinMax

    rng = np.random.default_rng(3)
    signal = rng.standard_normal(60_000)
    rb = RingBuffer(("a",), 30_000)
    dec = RollingMinMax(1, 100, 200, chunk=20_000)  # 100 columns × 200 = the last 20 000
    for start in range(0, 60_000, 700):  # blocks that do not line up with the columns
        rb.write((signal[start : start + 700],), start)
        end = dec.update(rb, (0,))
    assert end == 60_000
    x, y = dec.series()
    window = signal[40_000:]
    np.testing.assert_array_equal(y[0, 0::2], window.reshape(100, 200).min(axis=1))
    np.testing.assert_array_equal(y[0, 1::2], window.reshape(100, 200).max(axis=1))
    assert x[0] == -19_999 and x[-1] == 0
