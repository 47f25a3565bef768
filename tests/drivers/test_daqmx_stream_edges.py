"""DAQmx Read and Write at their edges on the virtual card, against NI-DAQmx's semantics.

The cases the stream oracles (test_daqmx_stream_oracles.py) leave out and mutation testing
of drivers/sim/daqmx/streams.py found untested: a read assembled from samples that came
over several waits (the channels kept apart, in order), a timed-out read answering at its
timeout rather than a pacing sleep later, READ_ALL_AVAILABLE of a finite acquisition that
is still waiting for its start trigger (NI-DAQmx C reference, DAQmxReadAnalogF64: "If the
task acquires a finite number of samples and you set this parameter to -1, the function
waits for the task to acquire all requested samples"), the counts and task names in the
card's refusals, and invariants of the read position over any sequence of reads.

AI reads the ramp of test_daqmx_trigger_oracles (ai0 sample k reads k·STEP_V, ai1 the
negated ramp), on a clock only the test moves.
"""

from __future__ import annotations

import threading
import time
import types
from collections.abc import Iterator

import nidaqmx
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from nidaqmx.constants import READ_ALL_AVAILABLE, AcquisitionType, Slope
from nidaqmx.errors import DaqError

from labrig.drivers.sim.daqmx import streams
from labrig.drivers.sim.daqmx.errors import DaqmxError
from tests.drivers.test_daqmx_trigger_oracles import DEVICE, FS, PROPERTY, RECORD, STEP_V, Card


@pytest.fixture
def card() -> Iterator[Card]:
    c = Card(offset_V=0.0)
    try:
        yield c
    finally:
        c.close()


def _index(data: object) -> np.ndarray:
    return np.rint(np.asarray(data) / STEP_V).astype(int)


def _code(exc: pytest.ExceptionInfo) -> int:
    return int(exc.value.error_code)


def _continuous(card: Card, channels: str = "ai0") -> nidaqmx.Task:
    ai = card.task()
    ai.ai_channels.add_ai_voltage_chan(f"{DEVICE}/{channels}", min_val=-10.0, max_val=10.0)
    ai.timing.cfg_samp_clk_timing(FS, sample_mode=AcquisitionType.CONTINUOUS, samps_per_chan=1000)
    return ai


# -- a read whose samples come over several waits ---------------------------------------------
def test_a_read_gathered_over_several_waits_keeps_each_channels_samples_in_order(card) -> None:
    """A two-channel read of 30 samples with 10 in when it starts: the card's clock moves 10
    samples on at each of the reader's checks, so the read is assembled from three parts.
    DAQmx returns the 30 samples of each channel in acquisition order (ai0 0 … 29, ai1 its
    negation), as a read of samples already there would."""
    ai = _continuous(card, "ai0:1")
    ai.start()
    card.clock.now_s += (10 + 1e-6) / FS
    advance = card.device.advance
    reader: list[threading.Thread] = []

    def advance_then_move() -> None:  # each check of the waiting read finds 10 more samples
        advance()
        if threading.current_thread() in reader:
            card.clock.now_s += 10 / FS

    card.device.advance = advance_then_move  # type: ignore[method-assign]
    got: list[object] = []
    thread = threading.Thread(target=lambda: got.append(card.device.read(ai.name, 30, 20.0)))
    reader.append(thread)
    thread.start()
    thread.join(30.0)
    card.device.advance = advance  # type: ignore[method-assign]
    block, m, status = got[0]  # type: ignore[misc]
    assert (m, status) == (30, 0)
    assert np.shape(block) == (2, 30)
    np.testing.assert_array_equal(_index(block[0]), np.arange(30))
    np.testing.assert_array_equal(_index(block[1]), -np.arange(30))
    ai.stop()


# -- a read's timeout -------------------------------------------------------------------------
def test_a_read_waiting_for_samples_never_sleeps_past_its_timeout(card, monkeypatch) -> None:
    """DAQmx Read waits up to its timeout for the samples, then returns −200284 with what it
    has. Waiting for 1000 samples at 10 kS/s (0.1 s of acquisition) with a 10 ms timeout
    and the clock stopped, the card's pacing sleeps (at most 50 ms each) must each end by
    the deadline: no sleep asks for more than what is left of the 10 ms when it begins."""
    timeout_s = 0.010
    readings: list[float] = []  # every monotonic reading the card takes
    sleeps: list[tuple[float, float]] = []  # (requested, the last reading before it)

    def monotonic() -> float:
        readings.append(time.monotonic())
        return readings[-1]

    def sleep(s: float) -> None:
        sleeps.append((s, readings[-1]))
        time.sleep(s)

    ai = _continuous(card)
    ai.start()
    card.clock.now_s += (5 + 1e-6) / FS
    monkeypatch.setattr(streams, "time", types.SimpleNamespace(monotonic=monotonic, sleep=sleep))
    block, m, status = card.device.read(ai.name, 1000, timeout_s)
    monkeypatch.undo()
    assert (m, status) == (5, -200284) and np.shape(block) == (1, 5)
    assert sleeps, "the read returned before its timeout"
    deadline = readings[0] + timeout_s  # the read's first reading is when it began
    for requested, now in sleeps:
        assert requested <= max(1e-4, deadline - now) + 1e-12
    ai.stop()


# -- READ_ALL_AVAILABLE before the start trigger ----------------------------------------------
def _waiting_for_its_trigger(card: Card, retriggerable: bool = False) -> nidaqmx.Task:
    """A finite AI task of RECORD samples on an analog edge start trigger at 9 V, which
    the ramp does not reach for 9000 samples (not read_all_avail_samp)."""
    ai = card.task()
    ai.ai_channels.add_ai_voltage_chan(f"{DEVICE}/ai0", min_val=-10.0, max_val=10.0)
    ai.timing.cfg_samp_clk_timing(FS, sample_mode=AcquisitionType.FINITE, samps_per_chan=RECORD)
    ai.triggers.start_trigger.cfg_anlg_edge_start_trig(f"{DEVICE}/ai0", Slope.RISING, 9.0)
    ai.triggers.start_trigger.retriggerable = retriggerable
    ai.in_stream.read_all_avail_samp = False
    return ai


def test_read_all_available_of_a_finite_task_waiting_for_its_trigger_waits(card) -> None:
    """NI-DAQmx: READ_ALL_AVAILABLE of a finite acquisition without read_all_avail_samp
    waits for the task to acquire all its samples. Started, 20 sample periods on and no
    trigger yet (none acquired), the read wants the RECORD samples (the default number to
    read is the record) and times out with −200284 and none, rather than returning an
    empty block at once."""
    ai = _waiting_for_its_trigger(card)
    ai.start()
    card.clock.now_s += 20 / FS
    assert ai.in_stream.total_samp_per_chan_acquired == 0
    task = card.device.task(ai.name)
    assert card.device.samples_to_read(task) == RECORD
    with pytest.raises(DaqError) as err:
        ai.read(READ_ALL_AVAILABLE, timeout=0.0)
    assert _code(err) == -200284 and err.value.samps_per_chan_read == 0
    ai.stop()


def test_read_all_available_of_a_rearmed_retriggerable_task_wants_the_next_record() -> None:
    """A retriggerable finite acquisition re-armed after its first record, that record read:
    READ_ALL_AVAILABLE without read_all_avail_samp wants the next record's RECORD samples
    (nidaqmx's own rule for such a read: samp_quant_samp_per_chan from the read position)
    and times out with −200284 and none while no trigger comes."""
    from tests.drivers.test_daqmx_trigger_oracles import _retriggered

    card = Card()
    try:
        ai, t0 = _retriggered(card, buffer=1000)
        ai.in_stream.read_all_avail_samp = False
        card.clock.now_s = t0 + (50 + RECORD + 1) / FS  # crossing at 50: the first record in
        assert ai.in_stream.total_samp_per_chan_acquired == RECORD
        assert len(ai.read(RECORD)) == RECORD
        task = card.device.task(ai.name)
        assert task.armed  # waiting for the next crossing, at conversion 250
        assert card.device.samples_to_read(task) == RECORD
        with pytest.raises(DaqError) as err:
            ai.read(READ_ALL_AVAILABLE, timeout=0.0)
        assert _code(err) == -200284 and err.value.samps_per_chan_read == 0
        ai.stop()
    finally:
        card.close()


# -- the card's refusals: their counts and task names ------------------------------------------
def test_a_read_refused_for_auto_start_false_read_nothing(card) -> None:
    """DAQmx: a read of a task that is not running, with AutoStart false, is −200473 and
    reads no sample (samps_per_chan_read 0), naming the task."""
    ai = card.ai()
    ai.in_stream.auto_start = False
    with pytest.raises(DaqmxError) as err:
        card.device.read(ai.name, 5, 0.0)
    assert err.value.code == -200473 and err.value.samps_per_chan_read == 0
    assert f"Task Name: {ai.name}\n" in err.value.message


def test_the_cards_refusal_of_data_for_another_channel_count_names_the_task(card) -> None:
    """−200524 from the card's Write names the task, as every DAQmx error of a task does,
    and writes nothing."""
    ao = card.task()
    ao.ao_channels.add_ao_voltage_chan(f"{DEVICE}/ao0:1", min_val=-5.0, max_val=5.0)
    with pytest.raises(DaqmxError) as err:
        card.device.write(ao.name, np.zeros((3, 4)), True, 0.0)
    assert err.value.code == -200524 and err.value.samps_per_chan_written == 0
    assert f"\n\nTask Name: {ao.name}\n" in err.value.message


# -- the read position over any sequence of reads ----------------------------------------------
@PROPERTY
@given(counts=st.lists(st.integers(0, 40), min_size=1, max_size=6), ahead=st.integers(0, 120))
def test_successive_reads_return_consecutive_samples_and_advance_the_position(
    counts: list[int], ahead: int
) -> None:
    """Reads from the current read position (DAQmx's default RelativeTo, Offset 0) of a
    continuous acquisition `ahead` samples on: each read of n returns the next n samples
    (as many as there are, with −200284 when fewer, timeout 0), and the read position
    (curr_read_pos) and the available samples (avail_samp_per_chan) are what the reads
    say: position = samples read, available = acquired − position."""
    card = Card(offset_V=0.0)
    try:
        ai = _continuous(card)
        ai.start()
        card.clock.now_s += (ahead + 1e-6) / FS
        pos = 0
        for n in counts:
            want = min(n, ahead - pos)
            if want < n:
                with pytest.raises(DaqError) as err:
                    ai.read(n, timeout=0.0)
                assert _code(err) == -200284 and err.value.samps_per_chan_read == want
            else:
                data = ai.read(n, timeout=0.0)
                np.testing.assert_array_equal(_index(data), np.arange(pos, pos + n))
            pos += want
            assert ai.in_stream.curr_read_pos == pos
            assert ai.in_stream.avail_samp_per_chan == ahead - pos
        ai.stop()
    finally:
        card.close()
