"""The tracking trade-off measurement, held to first-order loop theory and to the closed
forms of its statistics."""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass

import numpy as np
import pytest

from labrig.reports.tracking import ADEV_TAUS_S, _tradeoff, characterise, write_tradeoff_chart
from labrig.session.store import TRACK_DTYPE


def test_the_ramp_lag_is_that_of_a_first_order_loop(sim_config, tmp_path) -> None:
    (result,) = characterise(sim_config, [1.0], hold_s=6.0, ramp="1000:2200@200")
    # a type-1 loop of bandwidth B lags a ramp by 1/(2πB): theory, not the loop's code
    assert result.lag_s == pytest.approx(1.0 / (2 * math.pi), rel=0.3)
    assert result.expected_lag_s == pytest.approx(1.0 / (2 * math.pi))
    # the averaging times: those of the list that fit three times into the locked record
    assert result.taus_s == ADEV_TAUS_S[: len(result.taus_s)] and result.taus_s[0] == 0.1
    chart = tmp_path / "tradeoff.png"
    write_tradeoff_chart([result], chart)
    # a PNG of the figure's stated size (11 × 4.6 in at 110 dpi)
    head = chart.read_bytes()[:24]
    assert head[:8] == b"\x89PNG\r\n\x1a\n" and head[12:16] == b"IHDR"
    assert struct.unpack(">II", head[16:24]) == (1210, 506)


@dataclass(frozen=True)
class _Run:
    """What `_tradeoff` reads of a tracking run: the rows, the truth, the update time."""

    rows: np.ndarray
    truth_Hz: np.ndarray
    window_s: float


def _run(time_s: np.ndarray, freq_Hz: np.ndarray, truth_Hz: np.ndarray) -> _Run:
    rows = np.zeros(time_s.size, dtype=TRACK_DTYPE)
    rows["time_s"], rows["freq_Hz"], rows["locked"] = time_s, freq_Hz, True
    return _Run(rows, truth_Hz, float(time_s[1] - time_s[0]))


def test_the_tradeoff_of_known_series_white_noise_and_a_known_lag() -> None:
    """Oracles from outside the report: white frequency noise of rms σ per update T0 has the
    Allan deviation σ/√m at τ = m·T0 (NIST SP 1065, white FM); a tracker that reads the
    truth of L seconds ago on a ramp of slope s lags by L, with an rms error s·L."""
    window_s, sigma, lag_s, slope = 0.05, 4e-3, 0.2, 6.0
    rng = np.random.default_rng(11)
    t = window_s * np.arange(60_000)  # 50 min of a hold: the deviations to ≈ 5 %
    creep = 242.0 + 0.5 * (1.0 - np.exp(-t / 60.0))  # the truth creeps; the error is white
    hold = _run(t, creep + rng.normal(0.0, sigma, t.size), creep)
    tr = t[:2000]
    truth = 200.0 + slope * tr
    ramp = _run(tr, 200.0 + slope * (tr - lag_s), truth)
    result = _tradeoff(0.5, hold, ramp)
    assert result.taus_s == ADEV_TAUS_S
    want = sigma / np.sqrt(np.array(ADEV_TAUS_S) / window_s)
    np.testing.assert_allclose(result.adev_Hz, want, rtol=0.15)
    assert result.lag_s == pytest.approx(lag_s, rel=1e-9)
    assert result.error_rms_Hz == pytest.approx(slope * lag_s, rel=1e-9)
    assert result.ramp_rate_Hz_per_s == pytest.approx(slope, rel=1e-9)
    assert result.expected_lag_s == pytest.approx(1.0 / (2 * math.pi * 0.5))
