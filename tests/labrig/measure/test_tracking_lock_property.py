"""Property: the loop locks onto any resonance in its band within the time its design states.

Drawn by hypothesis: the DC voltage (where the film sits), the plant's damping ratio (so
its Q = 1/(2ζ), 5 … 25) and where the acquisition starts relative to the plant's true
resonance (anywhere within ±80 % of the band: the resonance is in the band). The virtual
bench at 5 kS/s (tests/labrig/fast_bench.py) with no coarse search, so only the band's
acquisition and the loop are at work.

The stated time comes from the design (docs/tracking.md, labrig/measure/tracking.py), not
from a run: the phase of a single-degree-of-freedom resonator inverts exactly to f_r, so
the first dwell points at the resonance unless it is more than the largest step (two
linewidths f_r/Q) away; the acquisition steps there, needs one dwell that agrees and two
probes a quarter linewidth either side; two dwells more are allowed for the film's
departure from an exact SDOF and its creep just after the step. A dwell costs the
write-ahead, five ring times τ_r = Q/(πf_r) rounded up to whole blocks, and the block
read; the ramp-in settles for one dwell; the lock then needs `lock_windows` windows once
the locked drive has come through the write-ahead.

The oracle for what was locked onto is the plant's own truth (its phase resonance at every
row's state and drive, drivers.sim.plant), never the tracker's numbers.
"""

from __future__ import annotations

import math
from pathlib import Path
from tempfile import TemporaryDirectory

import numpy as np
from hypothesis import example, given, settings
from hypothesis import strategies as st

from labrig.bench.config import load_bench
from labrig.bench.instruments import open_bench
from labrig.measure.programme import steps
from labrig.measure.track_run import TRACK_WRITE_AHEAD_BLOCKS, run_track
from labrig.measure.tracking import TrackSettings
from tests.labrig.fast_bench import write_fast_config

AC_V = 100.0
BAND_HZ = TrackSettings(ac_V=AC_V, programme=steps([2000.0], 1.0, 2000.0)).band_Hz


def _bench(folder: Path, damping_ratio: float):
    path = write_fast_config(folder)
    text = path.read_text(encoding="utf-8")
    assert "damping_ratio = 0.05" in text, "sim.toml no longer sets damping_ratio = 0.05"
    path.write_text(text.replace("damping_ratio = 0.05", f"damping_ratio = {damping_ratio!r}"))
    return open_bench(load_bench(path))


def stated_lock_time_s(
    offset_hz: float, fr_hz: float, q: float, block_s: float, window_s: float, lock_windows: int
) -> float:
    """From reaching the programme's voltage to the lock event, by the design (above)."""
    linewidth = fr_hz / q
    steps_needed = math.ceil(abs(offset_hz) / (2.0 * linewidth))
    # steps, the agreeing dwell, two probes, and two spares: the film is not an exact SDOF,
    # and it creeps fastest right after the step (at 3 kV its f_r moves more than the
    # 0.02 linewidth two dwells must agree within, at Q = 25)
    dwells = steps_needed + 1 + 2 + 2
    settle_blocks = math.ceil(5.0 * q / (math.pi * fr_hz) / block_s)
    dwell_s = (TRACK_WRITE_AHEAD_BLOCKS + settle_blocks + 1) * block_s
    lock_s = TRACK_WRITE_AHEAD_BLOCKS * block_s + (lock_windows + 1) * window_s
    return dwell_s * (1 + dwells) + lock_s


@settings(max_examples=6, deadline=None, derandomize=True)
@example(dc_V=1200.0, damping_ratio=0.02, offset_share=0.8)  # Q = 25, 1.6 linewidths above
@example(dc_V=3000.0, damping_ratio=0.02, offset_share=-0.8)  # and below
@example(dc_V=2000.0, damping_ratio=0.1, offset_share=0.8)  # Q = 5: a third of a linewidth
@given(
    dc_V=st.floats(min_value=1200.0, max_value=3000.0),
    damping_ratio=st.floats(min_value=0.02, max_value=0.1),
    offset_share=st.floats(min_value=-0.8, max_value=0.8),
)
def test_the_loop_locks_onto_any_resonance_in_its_band_within_the_stated_time(
    dc_V: float, damping_ratio: float, offset_share: float
) -> None:
    q = 1.0 / (2.0 * damping_ratio)
    with TemporaryDirectory() as tmp:
        bench = _bench(Path(tmp), damping_ratio)
        try:
            assert bench.plant is not None
            true_hz = bench.plant.true_resonance_Hz(bench.plant.time_s, dc_V, AC_V)
            offset_hz = offset_share * BAND_HZ  # start − truth: the resonance is in the band
            track = TrackSettings(
                ac_V=AC_V,
                programme=steps([dc_V], 1.0, 2000.0),
                start_hz=true_hz + offset_hz,
                search_span_Hz=0.0,
            )
            outcome = run_track(bench, track, Path(tmp) / "s.h5")
            block_s = bench.block_size / bench.sample_rate_Hz
        finally:
            bench.close()
    assert outcome.result.exit_status == "success", outcome.result.reason
    locks = [e for e in outcome.events if e.kind == "lock"]
    assert locks, "never locked"
    took_s = locks[0].time_s - outcome.tracking_from_s
    bound_s = stated_lock_time_s(
        offset_hz, true_hz, q, block_s, outcome.window_s, track.lock_windows
    )
    assert 0.0 < took_s <= bound_s, f"locked after {took_s:.2f} s, stated {bound_s:.2f} s"
    rows, truth = outcome.rows, outcome.truth_Hz
    assert truth is not None
    locked = rows["locked"]
    # locked from the lock event to the end, on the plant's resonance (not a neighbour)
    assert np.all(locked[rows["time_s"] >= locks[0].time_s])
    error = rows["freq_Hz"][locked] - truth[locked]
    assert np.sqrt(np.mean(error**2)) < 0.05
    # and the Q the acquisition fitted from its dwells is the plant's, 1/(2ζ)
    assert abs(rows["q"][-1] / q - 1.0) < 0.1
