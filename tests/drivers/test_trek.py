"""TREK amplifier: presets, conversions both ways, and the waveform feasibility check."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

from labrig.drivers.trek import TrekAmplifier, TrekRangeError, TrekSpec

FS = 20_000.0


def _sine(dc_V: float, ac_V: float, freq_hz: float, seconds: float = 0.5) -> np.ndarray:
    t = np.arange(round(seconds * FS)) / FS
    return dc_V + ac_V * np.sin(2 * math.pi * freq_hz * t)


@pytest.fixture
def std() -> TrekAmplifier:
    return TrekAmplifier(TrekSpec.preset("20/20C"))


@pytest.fixture
def hs() -> TrekAmplifier:
    return TrekAmplifier(TrekSpec.preset("20/20C-HS"))


def test_presets_carry_the_datasheet_values() -> None:
    std, hs = TrekSpec.preset("20/20C"), TrekSpec.preset("20/20C-HS")
    assert std.gain_V_per_V == hs.gain_V_per_V == 2000.0
    assert std.output_max_V == hs.output_max_V == 20e3
    assert std.input_max_V == 10.0
    assert std.current_peak_A == 20e-3 and std.current_peak_duration_s is None
    assert hs.current_peak_A == 60e-3 and hs.current_peak_duration_s == 1e-3
    assert hs.current_rms_A == 20e-3
    assert std.slew_V_per_s == 450e6 and hs.slew_V_per_s == 800e6
    assert std.bandwidth_hz == 7.5e3 and hs.bandwidth_hz == 5.2e3


def test_unknown_model_names_the_choices() -> None:
    with pytest.raises(ValueError, match="20/20C-HS"):
        TrekSpec.preset("10/10B")


def test_conversions_round_trip(std: TrekAmplifier) -> None:
    assert std.hv_for_command(1.0) == 2000.0
    assert std.command_for_hv(6000.0) == pytest.approx(3.0)
    hv = np.linspace(-20e3, 20e3, 11)
    np.testing.assert_allclose(std.hv_for_command(std.command_for_hv(hv)), hv)


def test_monitor_scales_come_from_configuration() -> None:
    amp = TrekAmplifier(
        TrekSpec.preset("20/20C"), hv_monitor_V_per_V=1e-3, current_monitor_A_per_V=4e-3
    )
    assert amp.hv_from_monitor(2.0) == pytest.approx(2000.0)
    assert amp.current_from_monitor(2.5) == pytest.approx(10e-3)
    assert amp.monitor_for_hv(amp.hv_from_monitor(3.3)) == pytest.approx(3.3)
    assert amp.monitor_for_current(amp.current_from_monitor(-1.2)) == pytest.approx(-1.2)
    with pytest.raises(ValueError, match="must be > 0"):
        TrekAmplifier(TrekSpec.preset("20/20C"), hv_monitor_V_per_V=0.0)


def test_out_of_range_is_refused_with_the_limit(std: TrekAmplifier) -> None:
    with pytest.raises(TrekRangeError, match="20000 V output range"):
        std.command_for_hv(np.array([0.0, 21e3]))
    with pytest.raises(TrekRangeError, match="±10 V"):
        std.hv_for_command(10.5)


def test_dea_drive_is_feasible(std: TrekAmplifier) -> None:
    verdict = std.check_waveform(_sine(2150, 150, 242), FS, 17e-9)
    assert verdict.ok, verdict.problems
    assert verdict.peak_current_A == pytest.approx(2 * math.pi * 242 * 17e-9 * 150, rel=1e-3)
    assert verdict.rms_current_A == pytest.approx(verdict.peak_current_A / math.sqrt(2), rel=1e-2)


def test_current_limit_reported_with_how_much(std: TrekAmplifier) -> None:
    # The TREK application note's example: 1 nF + 200 pF, 10 kV peak, limit near 265 Hz.
    cap = 1.2e-9
    assert std.check_waveform(_sine(0, 10e3, 250), FS, cap).ok
    verdict = std.check_waveform(_sine(0, 10e3, 400), FS, cap)
    assert not verdict.ok
    expected_mA = 2 * math.pi * 400 * cap * 10e3 * 1e3
    (line,) = [p for p in verdict.problems if p.startswith("peak current")]
    match = re.match(
        r"peak current ([\d.]+) mA exceeds the TREK 20/20C limit 20 mA by ([\d.]+) mA", line
    )
    assert match, line
    assert float(match[1]) == pytest.approx(expected_mA, rel=5e-3)
    assert float(match[2]) == pytest.approx(float(match[1]) - 20, abs=0.1)
    assert any(p.startswith("rms current") for p in verdict.problems)


def test_current_uses_the_capacitance_derivative(std: TrekAmplifier) -> None:
    # Constant voltage on a capacitance that changes: I = V dC/dt, not zero.
    t = np.arange(2000) / FS
    cap = 17e-9 * (1 + 0.1 * np.sin(2 * math.pi * 200 * t))
    verdict = std.check_waveform(np.full(t.size, 5000.0), FS, cap)
    assert verdict.peak_current_A == pytest.approx(5000 * 17e-9 * 0.1 * 2 * math.pi * 200, rel=1e-2)


def test_hs_allows_short_peaks_but_not_long_ones(hs: TrekAmplifier) -> None:
    cap = 10e-9
    # A 0.5 ms ramp at 40 mA, then hold: within 60 mA peak and 1 ms, rms small.
    slope = 40e-3 / cap
    ramp = np.minimum(np.arange(4000) / FS * slope, slope * 0.5e-3)
    short = hs.check_waveform(ramp, FS, cap)
    assert short.ok, short.problems
    # The same current for 3 ms: too long above 20 mA.
    ramp_long = np.minimum(np.arange(4000) / FS * slope, slope * 3e-3)
    long = hs.check_waveform(ramp_long, FS, cap)
    assert not long.ok
    assert any("time above 20 mA" in p and "1 ms" in p for p in long.problems)
    # The standard amplifier refuses even the short one.
    std = TrekAmplifier(TrekSpec.preset("20/20C"))
    assert not std.check_waveform(ramp, FS, cap).ok


def test_margin_derates_the_limits(std: TrekAmplifier) -> None:
    hv = _sine(0, 1000, 150)
    cap = 18e-9  # 17 mA peak
    assert std.check_waveform(hv, FS, cap).ok
    assert not std.check_waveform(hv, FS, cap, margin=0.8).ok


def test_slew_output_range_and_bandwidth(std: TrekAmplifier) -> None:
    step = np.concatenate([np.zeros(10), np.full(10, 15e3)])
    verdict = std.check_waveform(step, 1e6, 0.0)
    assert any(p.startswith("slew rate") for p in verdict.problems)
    assert any(
        p.startswith("peak |HV|") for p in std.check_waveform(_sine(0, 21e3, 10), FS, 0).problems
    )
    high = std.check_waveform(_sine(0, 100, 9000), FS, 1e-12)
    assert any("large-signal bandwidth 7500 Hz" in p for p in high.problems)
    assert std.check_waveform(_sine(1000, 100, 5000), FS, 1e-12).ok


def test_the_bandwidth_check_sits_at_the_datasheet_figures(
    std: TrekAmplifier, hs: TrekAmplifier
) -> None:
    """Guards: the feasibility check refuses content above the datasheet's large-signal
    bandwidth and accepts it just below. Oracle: the Advanced Energy/TREK datasheets (2022),
    written here as numbers: 20/20C "DC to > 7.5 kHz (−3 dB)", 20/20C-HS "DC to > 5.2 kHz
    (1 % distortion)"; ±7 % either side, so a figure 15 % off fails."""
    for amp, datasheet_hz in ((std, 7.5e3), (hs, 5.2e3)):
        assert amp.check_waveform(_sine(0, 100, 0.93 * datasheet_hz), FS, 1e-12).ok
        assert not amp.check_waveform(_sine(0, 100, 1.07 * datasheet_hz), FS, 1e-12).ok


def test_bad_input_is_a_clear_error(std: TrekAmplifier) -> None:
    with pytest.raises(ValueError, match="NaN"):
        std.check_waveform(np.array([0.0, np.nan]), FS, 1e-9)
    with pytest.raises(ValueError, match="1-D"):
        std.check_waveform(np.zeros((2, 3)), FS, 1e-9)
