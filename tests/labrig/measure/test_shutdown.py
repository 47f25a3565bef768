"""The one shutdown path (labrig/measure/shutdown.py), driven directly on the virtual bench.

Each test brings the drive up to a known level with an `Acquisition`, then ends it one way
and checks what reached the AO (the samples or the on-demand writes, recorded at the DAQ)
against the bench's ramp rate, and the `Ending` returned.
"""

from __future__ import annotations

import threading

import numpy as np
import pytest

from labrig.bench.instruments import Bench, open_bench
from labrig.measure.acquisition import Acquisition
from labrig.measure.drive import DriveGenerator
from labrig.measure.shutdown import ON_DEMAND_STEP_S, shut_down
from tests.labrig.fast_bench import fast_config

DC_V, AC_V, FREQ_HZ = 500.0, 50.0, 230.0


@pytest.fixture
def bench_factory(tmp_path):
    config = fast_config(tmp_path)
    opened: list[Bench] = []

    def make(faults: tuple[tuple[str, float], ...] = ()) -> Bench:
        bench = open_bench(config, faults=faults)
        opened.append(bench)
        return bench

    yield make
    for bench in opened:
        bench.close()


def drive_up(bench: Bench, seconds: float = 0.6) -> Acquisition:
    """Stream with the drive at DC_V + AC_V sin for `seconds` (ramp included)."""
    acq = Acquisition(bench, DriveGenerator(bench.sample_rate_Hz, rate(bench)))
    acq.drive.set(DC_V, AC_V, FREQ_HZ)
    acq.start()
    while acq.samples_read < seconds * bench.sample_rate_Hz:
        acq.read()
    return acq


def rate(bench: Bench) -> float:
    return bench.config.limits.dc_ramp_V_per_s


def record_writes(bench: Bench) -> list[float]:
    """Every on-demand AO0 value written from now on, in HV (wraps the DAQ's write_now)."""
    written: list[float] = []
    real = bench.daq.write_now

    def spy(values) -> None:
        written.append(float(values[0]) * bench.guard.gain)
        real(values)

    bench.daq.write_now = spy  # type: ignore[method-assign]
    return written


def test_a_working_stream_ramps_on_the_clock_no_faster_than_the_ramp_rate(bench_factory) -> None:
    """Guards the normal ending: the peak level falls at the ramp rate, AC first, and the
    blocks of the ramp reach the sinks (the session's /raw)."""
    bench = bench_factory()
    acq = drive_up(bench)
    blocks = []
    down = shut_down(bench, acq, on_block=blocks.append)
    assert down.problem is None
    ending = down.ending
    assert (ending.how, ending.via) == ("ramped", "stream")
    assert ending.from_hv_V == pytest.approx(DC_V + AC_V)
    assert ending.ramp_s == pytest.approx((DC_V + AC_V) / rate(bench), abs=1e-3)
    assert ending.commanded_hv_V == 0.0 and abs(ending.monitor_hv_V) < 20
    drive = np.concatenate([b.drive_V for b in blocks])
    peaks = drive.reshape(-1, bench.block_size).max(axis=1)
    fall_per_s = np.max(-np.diff(peaks)) * bench.sample_rate_Hz / bench.block_size
    assert fall_per_s <= rate(bench) * 1.05
    assert drive[-1] == 0.0 and bench.daq.last_ao_V == 0.0
    assert bench.guard.last_hv_V == 0.0  # the next run starts from 0 V


@pytest.mark.parametrize("fault", ["buffer-overrun", "output-underrun"])
def test_a_failed_stream_ramps_on_demand_in_steps_no_faster_than_the_ramp_rate(
    bench_factory, fault
) -> None:
    """Guards the fallback: after an overrun or underrun the drive is not dropped but
    stepped down on demand, each step at most rate × step interval, ending at 0 V."""
    bench = bench_factory(faults=((fault, 0.5),))
    acq = drive_up(bench, seconds=0.4)
    written = record_writes(bench)
    with pytest.raises(Exception, match=r"overrun|underrun"):
        while True:
            acq.read()
    down = shut_down(bench, acq)
    ending = down.ending
    assert (ending.how, ending.via) == ("ramped", "on-demand"), down
    assert DC_V - AC_V - 20 <= ending.from_hv_V <= DC_V + AC_V + 20  # the measured HV
    assert 0 < ending.rate_V_per_s <= rate(bench) * (1 + 1e-9)
    steps = np.diff([ending.from_hv_V, *written])
    assert np.all(steps <= 1e-9)  # only ever down
    assert np.max(-steps) <= rate(bench) * ON_DEMAND_STEP_S * (1 + 1e-9)
    # sample by sample: one step of the configured rate × the step interval each, from the
    # HV the monitor read, the last one onto exactly 0 V (then the safe state's 0 V)
    step_V = rate(bench) * ON_DEMAND_STEP_S
    n = int(np.ceil(ending.from_hv_V / step_V - 1e-9))
    expected = np.maximum(ending.from_hv_V - step_V * np.arange(1, n + 1), 0.0)
    np.testing.assert_allclose(written[:-1], expected, atol=1e-9)
    assert written[-2] == 0.0 and ending.ramp_s == pytest.approx(n * ON_DEMAND_STEP_S)
    assert written[-1] == 0.0 and bench.daq.last_ao_V == 0.0
    assert abs(ending.monitor_hv_V) < 50  # the amplifier followed the steps down


@pytest.mark.parametrize("fault", ["device-missing", "driver-missing"])
def test_when_nothing_answers_0_V_is_written_at_once(bench_factory, fault) -> None:
    """Guards the last resort: a card that does not answer on demand is not waited for."""
    bench = bench_factory(faults=((fault, 0.5),))
    acq = drive_up(bench, seconds=0.4)
    with pytest.raises(Exception, match=r"not found|not installed"):
        while True:
            acq.read()
    down = shut_down(bench, acq)
    assert (down.ending.how, down.ending.via) == ("dropped: DAQ unavailable", "none")
    assert down.ending.commanded_hv_V > DC_V - AC_V - 1  # the step it had to take
    assert bench.daq.last_ao_V == 0.0


def test_an_overcurrent_on_the_way_down_drops_at_once(bench_factory) -> None:
    """Guards the by-design drop: a breakdown during the ramp is not ramped into."""
    bench = bench_factory(faults=(("overcurrent", 0.75),))
    acq = drive_up(bench, seconds=0.6)
    down = shut_down(bench, acq)
    assert (down.ending.how, down.ending.via) == ("dropped: overcurrent", "none")
    assert down.problem is not None and "overcurrent during the ramp-down" in down.problem
    assert bench.daq.last_ao_V == 0.0


def test_an_emergency_stop_from_another_thread_ends_the_on_demand_ramp_at_0_V(
    bench_factory,
) -> None:
    """Guards the latch: once the emergency stop's 0 V is written, the ramp's next (higher)
    step must not follow it."""
    bench = bench_factory(faults=(("buffer-overrun", 0.5),))
    acq = drive_up(bench, seconds=0.4)
    with pytest.raises(Exception, match="overrun"):
        while True:
            acq.read()
    written = record_writes(bench)
    stopped = threading.Event()
    real_hold = bench.daq.hold

    def hold(seconds: float) -> None:
        real_hold(seconds)
        if len(written) == 5 and not stopped.is_set():  # mid-ramp, from another thread
            t = threading.Thread(target=bench.safe_state.emergency)
            t.start()
            t.join()
            stopped.set()

    bench.daq.hold = hold  # type: ignore[method-assign]
    down = shut_down(bench, acq, emergency=stopped.is_set)
    assert down.ending.how == "dropped: emergency stop"
    first_zero = written.index(0.0)
    assert first_zero == 5 and set(written[first_zero:]) == {0.0}
    assert bench.daq.last_ao_V == 0.0


def test_a_run_that_never_streamed_needs_no_ramp(bench_factory) -> None:
    """Guards the trivial ending (e.g. a refusal before the first block): nothing ramps."""
    bench = bench_factory()
    acq = Acquisition(bench, DriveGenerator(bench.sample_rate_Hz, rate(bench)))
    down = shut_down(bench, acq)
    assert (down.ending.how, down.ending.via, down.ending.from_hv_V) == ("ramped", "none", 0.0)


def test_an_emergency_stop_between_a_read_and_the_next_block_is_an_abort(
    bench_factory, tmp_path
) -> None:
    """Guards the race seen with two signals 5 ms apart: the emergency stop's 0 V (from
    another thread) resets the guard while the engine is about to queue its next block,
    whose continuity check then fails; that is the emergency stop, not a guard failure."""
    from labrig.measure.measurement import run_sweep
    from tests.labrig.conftest import quick_sweep

    bench = bench_factory()
    holder: dict = {}
    real = bench.guard.command

    def command(hv):
        holder["calls"] = holder.get("calls", 0) + 1
        if holder["calls"] == 8:  # the drive is up; stop from "the Qt thread", then check
            t = threading.Thread(target=holder["engine"].emergency_stop)
            t.start()
            t.join()
        return real(hv)

    bench.guard.command = command  # type: ignore[method-assign]
    outcome = run_sweep(
        bench,
        quick_sweep(dc_V=DC_V, ac_V=AC_V, start_hz=200.0, stop_hz=300.0, points=2),
        tmp_path / "s.h5",
        engine_hook=lambda e: holder.__setitem__("engine", e),
    )
    assert (outcome.result.exit_status, outcome.result.reason) == ("aborted", "emergency stop")
    assert outcome.result.ending.how == "dropped: emergency stop"
    assert bench.daq.last_ao_V == 0.0 and bench.guard.last_hv_V == 0.0


def test_an_emergency_stop_during_the_streamed_ramp_ends_it_at_once(bench_factory) -> None:
    """Guards "a second signal or the emergency stop during the ramp gives 0 V at once"
    even when the stream itself keeps working (the stop's 0 V came from elsewhere)."""
    bench = bench_factory()
    acq = drive_up(bench)
    blocks: list = []
    down = shut_down(bench, acq, emergency=lambda: len(blocks) >= 2, on_block=blocks.append)
    assert (down.ending.how, down.ending.via) == ("dropped: emergency stop", "none")
    assert len(blocks) == 2  # not the whole ramp
    assert down.ending.commanded_hv_V > 0.5 * (DC_V + AC_V)
    assert bench.daq.last_ao_V == 0.0
