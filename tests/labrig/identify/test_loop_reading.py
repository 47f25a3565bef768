"""The tracked f_r as the phase loop reports it: the loop's lag on a drifting f_r and its
settling after a lock or a DC step (docs/decisions/0060).

Oracles: the loop itself (`labrig.measure.pll.PiLoop`, the code the tracker runs, not the
fit's), fed a known f_r; and hand-stated row tables whose settled rows are counted by hand.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from labrig.bench.config import shipped_config
from labrig.identify.datasets import (
    SETTLE_TIME_CONSTANTS,
    DataSet,
    History,
    SessionData,
    loop_lag_s,
    settled_rows,
)
from labrig.identify.parameters import Film
from labrig.identify.residuals import predict
from labrig.measure.pll import LoopGains, PiLoop
from labrig.models import load_actuator
from labrig.session.store import TRACK_DTYPE


@pytest.mark.parametrize(
    ("bandwidth_Hz", "window_s", "tau_s"), [(1.0, 0.05, 0.0), (1.0, 0.05, 0.03), (0.5, 0.025, 0.01)]
)
def test_the_lag_is_the_loops_own_on_a_ramp(
    bandwidth_Hz: float, window_s: float, tau_s: float
) -> None:
    """The PiLoop fed a ramp of its estimate settles this far behind, whatever Kp."""
    loop = PiLoop(LoopGains.for_bandwidth(bandwidth_Hz, window_s, tau_s), 240.0)
    rate = 0.03  # Hz/s: the 500 V creep at its fastest in the recovery run
    for n in range(2000):
        out = loop.update(240.0 + rate * n * window_s)
    lag = (240.0 + rate * 1999 * window_s - out) / rate
    assert lag == pytest.approx(loop_lag_s(bandwidth_Hz, window_s), rel=1e-9)


def test_the_f_track_prediction_is_what_the_loop_reports_along_the_creep() -> None:
    """The loop fed the film's f_r along a creeping history (window by window) reports the
    lagged prediction to a small fraction of the lag's own size."""
    actuator = load_actuator(shipped_config("sim.toml").parent / "actuators" / "li2021.toml")
    film = Film(actuator, 0.05)
    window_s, bandwidth_Hz = 0.05, 1.0
    t_hist = np.arange(0.05, 40.0, 0.1)
    phi_hist = np.full(t_hist.size, 500.0)
    history = History(t_hist, phi_hist, None)
    t_win = np.arange(0.5, 39.0, window_s)

    def f_track(times: np.ndarray, lag: float) -> np.ndarray:
        d = DataSet(
            "f_track",
            "s.h5",
            times,
            np.full(times.size, 500.0),
            np.full(times.size, 500.0),
            np.zeros(times.size),
            np.ones(times.size),
            np.zeros(times.size),
            lag_s=lag,
        )
        session = SessionData(Path("s.h5"), "tracking", actuator, history, (d,))
        return predict(film, [session])[0]

    f_true = f_track(t_win, 0.0)  # the film's f_r at each window (the loop's estimates)
    loop = PiLoop(LoopGains.for_bandwidth(bandwidth_Hz, window_s, 0.02), float(f_true[0]))
    reported = np.array([loop.update(float(f)) for f in f_true])
    late = t_win > 5.0  # the loop's start transient gone
    lag = loop_lag_s(bandwidth_Hz, window_s)
    lagged = f_track(t_win[late], lag)
    unlagged = f_track(t_win[late], 0.0)
    size = np.max(np.abs(reported[late] - unlagged))
    assert size > 1e-3  # the creep at 500 V: a lag of more than a millihertz
    assert np.max(np.abs(reported[late] - lagged)) < 0.05 * size


def _rows(t: np.ndarray, dc: np.ndarray, locked: np.ndarray) -> np.ndarray:
    rows = np.zeros(t.size, dtype=TRACK_DTYPE)
    rows["time_s"], rows["dc_V"], rows["locked"] = t, dc, locked
    rows["freq_Hz"] = 240.0
    return rows


def test_rows_count_once_the_loop_has_settled_after_a_lock_and_a_step() -> None:
    settle_s = SETTLE_TIME_CONSTANTS / (2 * np.pi * 1.0)  # 1.11 s at 1 Hz
    t = np.round(np.arange(0.0, 10.0, 0.05), 10)
    locked = t >= 1.0  # the lock at 1 s
    dc = np.where(t < 5.0, 500.0, np.minimum(500.0 + (t - 5.0) * 1000.0, 1500.0))  # to 6 s
    unlock = (t >= 8.0) & (t < 8.2)  # a loss of lock at 8.0-8.2 s
    ok = settled_rows(_rows(t, dc, locked & ~unlock), 0.05, settle_s)
    # by hand: locked for settle_s (from 1.0 s, and again from 8.2 s after the loss of lock);
    # no row more than 20 V off within the last settle_s (the ramp's last such row: 5.95 s)
    expected = (
        ((t - 1.0 >= settle_s) & (t <= 5.0))
        | ((t - settle_s > 5.95) & (t < 8.0))
        | (t - 8.2 >= settle_s)
    )
    assert np.array_equal(ok, expected)
    assert ok.sum() == 58 + 18 + 13  # 2.15-5.0 s, 7.1-7.95 s, 9.35-9.95 s


def test_a_gap_in_the_rows_restarts_the_settling() -> None:
    t = np.round(np.concatenate((np.arange(0.0, 3.0, 0.05), np.arange(5.0, 8.0, 0.05))), 10)
    ok = settled_rows(_rows(t, np.full(t.size, 500.0), np.ones(t.size, bool)), 0.05, 1.0)
    assert np.array_equal(ok, ((t >= 1.0) & (t < 3.0)) | (t >= 6.0))
