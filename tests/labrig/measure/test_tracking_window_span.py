"""The tracker's window estimate against a simulated linear resonator, across the edge where
a window's whole periods of f/2 change in number.

The lock-in demodulates whole periods of f/2 from a window's start, so a 250-sample window
at 5 kS/s spans 5 such periods (≈ 42 ms) below 240 Hz and 6 (50 ms) from 240 Hz up. A
window that follows a step of the dither carries the previous frequency's phase over the
span it demodulates; the correction for it must use that span. Before it did, a dither
whose two sides fell either side of 240 Hz moved the mean estimate by
δ·(w(50 ms) − w(42 ms))/2 ≈ −26 mHz: the "low state" of the coverage runs
(docs/investigations/2026-12-25-the-trackers-two-states.md).

The oracle is the resonator's own natural frequency: the displacement is the response of
x'' + (ω_r/Q)x' + ω_r²x = ω_r²F to the drive the plan's generator makes, integrated by
scipy's `lsim`, which the tracker does not use; and, closed-loop on the virtual bench, the
plant's own phase resonance (`run_track`'s truth per row).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import signal

from labrig.bench.config import load_bench, shipped_config
from labrig.measure.acquisition import Block
from labrig.measure.drive import DriveGenerator
from labrig.measure.programme import steps
from labrig.measure.track_run import run_track
from labrig.measure.tracking import Start, TrackPlan, TrackSettings
from labrig.models import FullModel
from tests.labrig.fast_bench import fast_config

FS = 5000.0
N = 500  # two 250-sample windows per block
Q = 9.5
DC_V, AC_V = 2000.0, 150.0
DITHER_LINEWIDTHS = 0.05
SETTLE_BLOCKS = 10
DITHER_BLOCKS = 40  # 20 dither periods of two blocks


@pytest.fixture(scope="module")
def model():
    return FullModel(load_bench(shipped_config("sim.toml")).actuator)


def _periods_of_half_f(freq_hz: float) -> int:
    """Whole periods of f/2 in a 250-sample window: the oracle of the span, by hand."""
    return math.floor(250 * freq_hz / (2.0 * FS))


def _estimates(model, fr_hz: float, dither: bool) -> np.ndarray:
    """The plan's f_r estimate of every dithered window, the drive held open-loop at
    f_r ± δ by blocks (+δ, −δ, … as the plan dithers with two windows per side)."""
    settings = TrackSettings(
        ac_V=AC_V,
        programme=steps([DC_V], 10.0, 2000.0),
        dither_linewidths=DITHER_LINEWIDTHS,
        dither_windows=2,
    )
    plan = TrackPlan(
        settings, Start(fr_hz, Q, "small-signal", 0.05), model, FS, N, 2000.0, 2.0e-3, 3.0e-3
    )
    plan._lock_on(fr_hz, Q)
    delta = DITHER_LINEWIDTHS * fr_hz / Q if dither else 0.0
    drive = DriveGenerator(FS, 1.0e6)
    drive.set(DC_V, AC_V, fr_hz)
    drive.block(1)  # the DC and AC at their targets from here on
    drive.samples = 0
    drive._phase = 0.0
    freqs = [fr_hz] * SETTLE_BLOCKS + [
        fr_hz + (delta if k % 2 == 0 else -delta) for k in range(DITHER_BLOCKS)
    ]
    hv = []
    for f in freqs:
        drive.set(DC_V, AC_V, f)
        hv.append(drive.block(N))
    hv_V = np.concatenate(hv)
    omega = 2.0 * math.pi * fr_hz
    t = np.arange(hv_V.size) / FS
    resonator = signal.lti([omega**2 * 1e-9], [1.0, omega / Q, omega**2])
    _, disp, _ = signal.lsim(resonator, hv_V - DC_V, t)
    out = []
    for k, f in enumerate(freqs):
        a, b = k * N, (k + 1) * N
        block = Block(a, hv_V[a:b], hv_V[a:b], np.zeros(N), disp[a:b], np.ones(N, bool))
        for w in plan._windows(block, (f, f)):
            plan._track(w)
            if k >= SETTLE_BLOCKS + 2:  # whole dither periods once the dither has begun
                out.append(plan._last_estimate)
    return np.asarray(out)


@pytest.mark.parametrize("fr_hz", [238.9, 238.0])
def test_the_dithered_estimate_is_the_resonators_either_side_of_the_span_edge(model, fr_hz) -> None:
    delta = DITHER_LINEWIDTHS * fr_hz / Q
    straddles = _periods_of_half_f(fr_hz + delta) != _periods_of_half_f(fr_hz - delta)
    assert straddles == (fr_hz == 238.9)  # the two cases are the ones meant
    steady = _estimates(model, fr_hz, dither=False)
    assert np.mean(steady) == pytest.approx(fr_hz, abs=0.5e-3)  # the oracle's own check
    dithered = _estimates(model, fr_hz, dither=True)
    assert dithered.size % 4 == 0
    # the uneven correction was ≈ −26 mHz here; the first-order correction leaves < 0.5 mHz
    assert np.mean(dithered) == pytest.approx(fr_hz, abs=2e-3)


def _closed_loop_error_hz(tmp_path, dither_linewidths: float) -> tuple[float, float, float]:
    """One 8 s hold at 4000 V on the fast virtual bench: mean f_r − the plant's phase
    resonance over the locked rows from 2 s after the lock, and the dither's two sides."""
    from labrig.bench.instruments import open_bench

    bench = open_bench(fast_config(tmp_path))
    try:
        settings = TrackSettings(
            ac_V=AC_V,
            programme=steps([4000.0], 8.0, 2000.0),
            dither_linewidths=dither_linewidths,
        )
        outcome = run_track(bench, settings, tmp_path / "s.h5")
    finally:
        bench.close()
    assert outcome.result.exit_status == "success", outcome.result.reason
    rows = outcome.rows
    locked = rows["locked"].astype(bool)
    assert locked.sum() > 120
    locked[: int(np.argmax(locked)) + 40] = False
    error = float(np.mean(rows["freq_Hz"][locked] - outcome.truth_Hz[locked]))
    drive, loop = rows["drive_freq_Hz"][locked], rows["freq_Hz"][locked]
    return error, float(drive[drive < loop].mean()), float(drive[drive > loop].mean())


def test_closed_loop_a_dither_across_the_span_edge_moves_the_tracked_f_r_no_further(
    tmp_path,
) -> None:
    """At 4000 V the plant's resonance is ≈ 241.5 Hz: a dither of 0.05 linewidths stays above
    240 Hz, one of 0.08 reaches below it. Measured against the plant's truth, before the fix
    the wider dither read 44 mHz lower than the narrow one (−52.9 against −9.1 mHz, the
    closed form −42 mHz); the loop's lag behind the film's creep is common to both."""
    narrow, low, _ = _closed_loop_error_hz(tmp_path / "narrow", 0.05)
    assert _periods_of_half_f(low) == _periods_of_half_f(low + 2.4)  # no straddle
    wide, low, high = _closed_loop_error_hz(tmp_path / "wide", 0.08)
    assert _periods_of_half_f(low) < _periods_of_half_f(high)  # the straddle
    assert abs(wide - narrow) < 10e-3
