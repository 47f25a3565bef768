"""The tracked f_r as the phase loop reports it: the loop's lag on a drifting f_r
(docs/decisions/0060).

Oracle: the loop itself (`labrig.measure.pll.PiLoop`, the code the tracker runs, not the
fit's), fed a known f_r.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from labrig.bench.config import shipped_config
from labrig.identify.datasets import (
    DataSet,
    History,
    SessionData,
    loop_lag_s,
)
from labrig.identify.parameters import Film
from labrig.identify.residuals import predict
from labrig.measure.pll import LoopGains, PiLoop
from labrig.models import load_actuator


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
