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
from nidaqmx.constants import (
    READ_ALL_AVAILABLE,
    WAIT_INFINITELY,
    AcquisitionType,
    LineGrouping,
    ReadRelativeTo,
    RegenerationMode,
    Slope,
)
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
@pytest.mark.parametrize(
    ("timeout_s", "n", "step"),
    [(20.0, 30, 10), (WAIT_INFINITELY, 30, 10), (20.0, 20, 10), (20.0, 30, 25)],
)
def test_a_read_gathered_over_several_waits_keeps_each_channels_samples_in_order(
    card, timeout_s, n, step
) -> None:
    """A two-channel read of n samples (20 or 30) with 10 in when it starts: the card's
    clock moves `step` samples on at each of the reader's checks, so the read is assembled
    from several parts (with a step of 25 the second check finds more than the read still
    wants, and takes only those). DAQmx returns the n samples of each channel in
    acquisition order (ai0 0 … n − 1, ai1 its negation), as a read of samples already there
    would; a timeout of −1 (WAIT_INFINITELY) waits as long as it takes."""
    ai = _continuous(card, "ai0:1")
    ai.start()
    card.clock.now_s += (10 + 1e-6) / FS
    advance = card.device.advance
    reader: list[threading.Thread] = []

    def advance_then_move() -> None:  # each check of the waiting read finds 10 more samples
        advance()
        if threading.current_thread() in reader:
            card.clock.now_s += step / FS

    card.device.advance = advance_then_move  # type: ignore[method-assign]
    got: list[object] = []
    thread = threading.Thread(target=lambda: got.append(card.device.read(ai.name, n, timeout_s)))
    reader.append(thread)
    thread.start()
    thread.join(30.0)
    card.device.advance = advance  # type: ignore[method-assign]
    block, m, status = got[0]  # type: ignore[misc]
    assert (m, status) == (n, 0)
    assert np.shape(block) == (2, n)
    np.testing.assert_array_equal(_index(block[0]), np.arange(n))
    np.testing.assert_array_equal(_index(block[1]), -np.arange(n))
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


def test_a_write_waiting_for_room_never_sleeps_past_its_timeout(card, monkeypatch) -> None:
    """DAQmx Write waits up to its timeout for room in the buffer, then returns −200292 with
    the samples it wrote. Regeneration off, the 100-sample buffer full and the clock
    stopped, a write of 1000 samples (0.1 s of generation) with a 10 ms timeout: each of the
    card's pacing sleeps ends by the deadline, and the write writes nothing."""
    timeout_s = 0.010
    readings: list[float] = []
    sleeps: list[tuple[float, float]] = []

    def monotonic() -> float:
        readings.append(time.monotonic())
        return readings[-1]

    def sleep(s: float) -> None:
        sleeps.append((s, readings[-1]))
        time.sleep(s)

    ao = card.task()
    ao.ao_channels.add_ao_voltage_chan(f"{DEVICE}/ao0", min_val=-5.0, max_val=5.0)
    ao.timing.cfg_samp_clk_timing(FS, sample_mode=AcquisitionType.CONTINUOUS, samps_per_chan=100)
    ao.out_stream.regen_mode = RegenerationMode.DONT_ALLOW_REGENERATION
    ao.out_stream.output_buf_size = 100
    ao.write(np.zeros(100), auto_start=False)
    ao.start()
    monkeypatch.setattr(streams, "time", types.SimpleNamespace(monotonic=monotonic, sleep=sleep))
    with pytest.raises(DaqmxError) as err:
        card.device.write(ao.name, np.zeros((1, 1000)), True, timeout_s)
    monkeypatch.undo()
    assert err.value.code == -200292 and err.value.samps_per_chan_written == 0
    assert f"\n\nTask Name: {ao.name}\n" in err.value.message
    assert sleeps, "the write gave up before its timeout"
    deadline = readings[0] + timeout_s  # the write's first reading is when it began
    for requested, now in sleeps:
        assert requested <= max(1e-4, deadline - now) + 1e-12
    ao.stop()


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


# -- DAQmx_Read_DefaultNumberOfSamplesToRead: what READ_ALL_AVAILABLE reads --------------------
def test_the_default_number_of_samples_to_read_follows_ni_daqmx_rules(card) -> None:
    """What a read of −1 (READ_ALL_AVAILABLE) reads, the attribute NI's client asks for
    before such a read (DAQmx_Read_DefaultNumberOfSamplesToRead), in closed form: a finite
    acquisition without read_all_avail_samp reads all of its samples not yet read (the
    record while it is not running, the rest of it from the read position while it runs),
    with read_all_avail_samp or continuous what is in the buffer past the read position
    (none while not running); an on-demand task one sample."""
    dev = card.device
    untouched = card.task()  # read_all_avail_samp never set: DAQmx's default is false
    untouched.ai_channels.add_ai_voltage_chan(f"{DEVICE}/ai3", min_val=-10.0, max_val=10.0)
    untouched.timing.cfg_samp_clk_timing(
        FS, sample_mode=AcquisitionType.FINITE, samps_per_chan=RECORD
    )
    assert dev.samples_to_read(dev.task(untouched.name)) == RECORD
    finite = card.ai()  # RECORD samples, read_all_avail_samp set
    finite.in_stream.read_all_avail_samp = False
    task = dev.task(finite.name)
    assert dev.samples_to_read(task) == RECORD  # not running: the whole record
    finite.start()
    card.clock.now_s += (20 + 1e-6) / FS
    assert dev.samples_to_read(task) == RECORD
    assert len(finite.read(7)) == 7
    assert dev.samples_to_read(task) == RECORD - 7  # the rest, from the read position
    finite.in_stream.read_all_avail_samp = True
    assert dev.samples_to_read(task) == 20 - 7  # what is there
    finite.stop()

    cont = _continuous(card)
    ctask = dev.task(cont.name)
    assert dev.samples_to_read(ctask) == 0
    cont.start()
    card.clock.now_s += (30 + 1e-6) / FS
    assert len(cont.read(12)) == 12
    assert dev.samples_to_read(ctask) == 30 - 12
    cont.stop()
    assert dev.samples_to_read(ctask) == 0  # stopped: a read would start it afresh

    on_demand = card.task()
    on_demand.ai_channels.add_ai_voltage_chan(f"{DEVICE}/ai2", min_val=-10.0, max_val=10.0)
    assert dev.samples_to_read(dev.task(on_demand.name)) == 1
    block, m, status = dev.read(on_demand.name, READ_ALL_AVAILABLE, 0.0)  # the card's own −1
    assert (m, status) == (1, 0) and np.shape(block) == (1, 1)


def test_the_default_number_to_read_before_a_reference_trigger_is_the_record(card) -> None:
    """Relative to the first sample (served as the samples come) and before the reference
    trigger, READ_ALL_AVAILABLE without read_all_avail_samp of a finite acquisition wants
    the whole record, RECORD samples, from the first sample: NI-DAQmx waits for all of the
    acquisition's samples. (A read relative to the first pretrigger sample, the default,
    wants the record too; with read_all_avail_samp, nothing until it is complete.)"""
    dev = card.device
    ai = card.ai()
    ai.triggers.reference_trigger.cfg_anlg_edge_ref_trig(
        f"{DEVICE}/ai0", pretrigger_samples=10, trigger_level=5.0
    )
    task = dev.task(ai.name)
    ai.start()
    card.clock.now_s += (20 + 1e-6) / FS
    assert dev.samples_to_read(task) == 0  # read_all_avail_samp: the record is not complete
    ai.in_stream.read_all_avail_samp = False
    assert dev.samples_to_read(task) == RECORD
    ai.in_stream.relative_to = ReadRelativeTo.FIRST_SAMPLE
    assert dev.samples_to_read(task) == RECORD
    ai.in_stream.offset = 5
    assert dev.samples_to_read(task) == RECORD - 5
    ai.stop()


# -- digital reads -----------------------------------------------------------------------------
def test_a_timed_out_read_of_inverted_digital_lines_returns_no_sample_and_200284(card) -> None:
    """A hardware-timed DI read that times out before any sample is in is −200284 with no
    sample read, for lines read inverted (di_invert_lines) as for any others: the empty
    block is one of the task's words, like any block it reads."""
    di = card.task()
    di.di_channels.add_di_chan(
        f"{DEVICE}/port0/line0:3", line_grouping=LineGrouping.CHAN_FOR_ALL_LINES
    )
    di.di_channels.all.di_invert_lines = True
    di.timing.cfg_samp_clk_timing(FS, sample_mode=AcquisitionType.CONTINUOUS, samps_per_chan=1000)
    di.start()
    with pytest.raises(DaqError) as err:
        di.read(5, timeout=0.0)
    assert _code(err) == -200284 and err.value.samps_per_chan_read == 0
    block, m, status = card.device.read(di.name, 5, 0.0, kind="di")  # the card's own answer
    assert (m, status) == (0, -200284)
    assert block.shape == (1, 0) and block.dtype == np.uint32  # no sample, of the task's words
    card.clock.now_s += (3 + 1e-6) / FS
    assert di.read(3, timeout=0.0) == [0b1111] * 3  # undriven lines read 0, inverted 1
    di.stop()


# -- a write waiting for room forever ----------------------------------------------------------
def test_a_write_with_an_infinite_timeout_waits_for_room(monkeypatch) -> None:
    """DAQmx Write with a timeout of −1 (WAIT_INFINITELY) waits as long as room takes to
    come: regeneration off, a 100-sample buffer full, a 40-sample write goes in once the
    generation has taken 40 (the card's clock moved while the write sleeps between its
    checks for room), instead of −200292 at once."""
    from tests.drivers.test_daqmx_stream_oracles import Loop

    card = Card()
    card.device.source = Loop()
    try:
        ao = card.task()
        ao.ao_channels.add_ao_voltage_chan(f"{DEVICE}/ao0", min_val=-5.0, max_val=5.0)
        ao.timing.cfg_samp_clk_timing(
            FS, sample_mode=AcquisitionType.CONTINUOUS, samps_per_chan=100
        )
        ao.out_stream.regen_mode = RegenerationMode.DONT_ALLOW_REGENERATION
        ao.out_stream.output_buf_size = 100
        ao.write(np.zeros(100), auto_start=False)
        ao.start()
        sleeps: list[float] = []

        def sleep(s: float) -> None:  # the write waits for room: the generation goes on
            sleeps.append(s)
            if len(sleeps) == 1:
                card.clock.now_s += (40 + 1e-6) / FS
            time.sleep(s)

        monkeypatch.setattr(
            streams, "time", types.SimpleNamespace(monotonic=time.monotonic, sleep=sleep)
        )
        assert ao.write(np.full(40, 0.5), timeout=WAIT_INFINITELY) == 40
        monkeypatch.undo()
        assert len(sleeps) >= 1  # it did wait
        assert ao.out_stream.curr_write_pos == 140
        ao.stop()
    finally:
        card.close()


# -- an output buffer of a set size ------------------------------------------------------------
@PROPERTY
@given(
    sizes=st.integers(1, 6).flatmap(
        lambda b: (
            st.lists(st.integers(1, b), min_size=1, max_size=b)
            .map(lambda parts: _fill(b, parts))
            .map(lambda parts: (b, parts))
        )
    )
)
def test_an_output_buffer_of_a_set_size_takes_that_many_samples_before_the_start(
    sizes: tuple[int, list[int]],
) -> None:
    """An AO buffer set to B samples (out_stream.output_buf_size) holds B samples per
    channel: before the start, writes of any sizes adding up to B are each taken whole
    (the write returns its count; the write position is their sum), and a write of one
    more sample is refused with none of it written (−200292: no room, and a task not
    running frees none). Then the (continuous) generation plays the B samples in the order
    written."""
    from tests.drivers.test_daqmx_stream_oracles import Loop

    buffer, parts = sizes
    card = Card()
    card.device.source = Loop()
    try:
        ao = card.task()
        ao.ao_channels.add_ao_voltage_chan(f"{DEVICE}/ao0", min_val=-5.0, max_val=5.0)
        ao.timing.cfg_samp_clk_timing(
            FS, sample_mode=AcquisitionType.CONTINUOUS, samps_per_chan=1000
        )
        ao.out_stream.output_buf_size = buffer
        values = 0.1 * (1 + np.arange(buffer))
        written = 0
        for n in parts:
            block = values[written : written + n]
            assert ao.write(block if n > 1 else [float(block[0])], auto_start=False) == n
            written += n
            assert ao.out_stream.curr_write_pos == written
        with pytest.raises(DaqError) as err:
            ao.write([0.5, 0.5] if buffer == 1 else [0.5], auto_start=False, timeout=0.0)
        assert _code(err) == -200292 and err.value.samps_per_chan_written == 0
        ao.start()
        played = []
        for _ in range(buffer):  # one sample clock period at a time: the pin's value
            card.clock.now_s += 1 / FS
            ao.is_task_done()
            played.append(card.device.ao_pin_V[0])
        np.testing.assert_allclose(played, values)
        ao.stop()
    finally:
        card.close()


def _fill(total: int, parts: list[int]) -> list[int]:
    """Write sizes from `parts`, cut or extended to add up to exactly `total`."""
    out: list[int] = []
    for p in parts:
        if sum(out) + p > total:
            break
        out.append(p)
    if sum(out) < total:
        out.append(total - sum(out))
    return out


def test_a_buffered_write_with_auto_start_starts_the_generation(card) -> None:
    """DAQmx Write's autoStart: a write to a hardware-timed AO task that is not running
    starts it once the samples are in the buffer (a write with auto_start false leaves it
    stopped): 2.5 ms after the write, 25 samples are out; a task written with auto_start
    false has generated none and is not running."""
    ao = card.task()
    ao.ao_channels.add_ao_voltage_chan(f"{DEVICE}/ao0", min_val=-5.0, max_val=5.0)
    ao.timing.cfg_samp_clk_timing(FS, sample_mode=AcquisitionType.FINITE, samps_per_chan=100)
    idle = card.task()
    idle.ao_channels.add_ao_voltage_chan(f"{DEVICE}/ao1", min_val=-5.0, max_val=5.0)
    idle.timing.cfg_samp_clk_timing(FS, sample_mode=AcquisitionType.FINITE, samps_per_chan=100)
    assert idle.write(np.zeros(100), auto_start=False) == 100
    assert ao.write(np.zeros(100), auto_start=True) == 100
    card.clock.now_s += (25 + 1e-6) / FS
    assert ao.out_stream.total_samp_per_chan_generated == 25
    assert not ao.is_task_done()
    assert card.device.task(idle.name).running is False
    assert idle.out_stream.total_samp_per_chan_generated == 0
    ao.stop()


def _looped_ao(card: Card, n: int, mode: AcquisitionType) -> nidaqmx.Task:
    ao = card.task()
    ao.ao_channels.add_ao_voltage_chan(f"{DEVICE}/ao0", min_val=-5.0, max_val=5.0)
    ao.timing.cfg_samp_clk_timing(FS, sample_mode=mode, samps_per_chan=n)
    return ao


def _played(card: Card, ao: nidaqmx.Task, n: int) -> list[float]:
    """AO0's value at each of the next n sample clock periods."""
    played = []
    for _ in range(n):
        card.clock.now_s += 1 / FS
        ao.is_task_done()
        played.append(float(card.device.ao_pin_V[0]))
    return played


def test_an_unset_buffer_grown_before_the_start_keeps_what_was_written() -> None:
    """NI-DAQmx sizes an output buffer that was not set from the samples written before the
    start: 8 samples, then 4 more, are all kept in order, and an 8-sample finite generation
    plays the first 8 as written."""
    from tests.drivers.test_daqmx_stream_oracles import Loop

    card = Card()
    card.device.source = Loop()
    try:
        ao = _looped_ao(card, 8, AcquisitionType.FINITE)
        first = 0.1 * (1 + np.arange(8))
        assert ao.write(first, auto_start=False) == 8
        assert ao.write(np.full(4, 0.9), auto_start=False) == 4  # the buffer grows to 12
        ao.start()
        np.testing.assert_allclose(_played(card, ao, 8), first)
        ao.stop()
    finally:
        card.close()


def test_a_running_generations_buffer_does_not_grow() -> None:
    """The buffer is made when the generation starts (from the samples written before it,
    when its size is not set) and keeps that size: a non-regenerating continuous task of 100
    samples written and started, its clock stopped, has no room for 50 more (−200292 with
    none written, timeout 0) until 50 have been generated."""
    from tests.drivers.test_daqmx_stream_oracles import Loop

    card = Card()
    card.device.source = Loop()
    try:
        ao = _looped_ao(card, 100, AcquisitionType.CONTINUOUS)
        ao.out_stream.regen_mode = RegenerationMode.DONT_ALLOW_REGENERATION
        ao.write(np.zeros(100), auto_start=False)
        ao.start()
        with pytest.raises(DaqError) as err:
            ao.write(np.zeros(50), timeout=0.0)
        assert _code(err) == -200292 and err.value.samps_per_chan_written == 0
        card.clock.now_s += (50 + 1e-6) / FS
        assert ao.write(np.zeros(50), timeout=0.0) == 50
        ao.stop()
    finally:
        card.close()


def test_a_regenerating_write_while_running_replaces_only_samples_already_generated() -> None:
    """Regeneration allowed (DAQmx's default), a continuous task regenerating its 10
    written samples (0.1 … 1.0): while it runs, a write can only take the place of samples
    already generated. With the clock stopped there is no room (−200292 with none written);
    after 4 samples are out, 4 new ones (−0.1 … −0.4) go in where the first 4 were, and the
    waveform goes on with the old samples 5 … 10 and then the new ones."""
    from tests.drivers.test_daqmx_stream_oracles import Loop

    card = Card()
    card.device.source = Loop()
    try:
        ao = _looped_ao(card, 1000, AcquisitionType.CONTINUOUS)
        wave = 0.1 * (1 + np.arange(10))
        ao.write(wave, auto_start=False)
        ao.start()
        with pytest.raises(DaqError) as err:
            ao.write(np.full(2, -0.5), timeout=0.0)
        assert _code(err) == -200292 and err.value.samps_per_chan_written == 0
        np.testing.assert_allclose(_played(card, ao, 4), wave[:4])
        new = -0.1 * (1 + np.arange(4))
        assert ao.write(new, timeout=0.0) == 4
        np.testing.assert_allclose(_played(card, ao, 10), np.concatenate((wave[4:], new)))
        ao.stop()
    finally:
        card.close()


# -- the card's answers to a read, called directly ---------------------------------------------
def test_the_cards_refusals_of_a_read_name_the_task_and_read_nothing(card) -> None:
    """The card's Read, as a Python caller sees it: past the last sample of a finite task
    −200278 with NI's sentence, before the oldest sample kept −200279; each names the task
    and reads no sample."""
    ai = card.ai()  # RECORD samples
    ai.start()
    card.clock.now_s += (RECORD + 10) / FS
    dev = card.device
    assert dev.read(ai.name, RECORD, 0.0)[1] == RECORD
    with pytest.raises(DaqmxError) as err:
        dev.read(ai.name, 1, 0.0)
    assert err.value.code == -200278 and err.value.samps_per_chan_read == 0
    assert (
        "\n\nAttempted to read a sample beyond the final sample acquired.\n\nTask Name: "
        f"{ai.name}\n" in err.value.message
    )
    ai.stop()
    cont = _continuous(card)
    cont.in_stream.relative_to = ReadRelativeTo.MOST_RECENT_SAMPLE
    cont.in_stream.offset = -5
    cont.start()  # nothing acquired yet: sample −5 does not exist
    with pytest.raises(DaqmxError) as err:
        dev.read(cont.name, 1, 0.0)
    assert err.value.code == -200279 and err.value.samps_per_chan_read == 0
    assert f"\n\nTask Name: {cont.name}\n" in err.value.message
    cont.stop()


def test_the_cards_read_all_available_of_a_continuous_task_is_what_is_buffered(card) -> None:
    """READ_ALL_AVAILABLE (−1) as the C API sends it to the card (nidaqmx asks the number
    first): a continuous acquisition 30 samples on returns those 30, status 0."""
    ai = _continuous(card)
    ai.start()
    card.clock.now_s += (30 + 1e-6) / FS
    block, m, status = card.device.read(ai.name, READ_ALL_AVAILABLE, 0.0)
    assert (m, status) == (30, 0)
    np.testing.assert_array_equal(_index(block[0]), np.arange(30))
    ai.stop()


def test_a_read_of_no_samples_while_a_record_is_not_complete_returns_at_once(card) -> None:
    """A read of 0 samples returns at once with none and no error, even while the
    reference-triggered record it would read is not complete, as READ_ALL_AVAILABLE with
    read_all_avail_samp does; a read of 1 sample, or READ_ALL_AVAILABLE without
    read_all_avail_samp, waits for the record (−200284 with none at a timeout of 0)."""
    ai = card.ai()
    ai.triggers.reference_trigger.cfg_anlg_edge_ref_trig(
        f"{DEVICE}/ai0", pretrigger_samples=10, trigger_level=5.0
    )
    ai.start()
    card.clock.now_s += (20 + 1e-6) / FS
    began = time.monotonic()
    block, m, status = card.device.read(ai.name, 0, 5.0)
    assert (m, status) == (0, 0) and block.shape == (1, 0)
    assert time.monotonic() - began < 2.5  # not the 5 s timeout
    block, m, status = card.device.read(ai.name, 1, 0.0)
    assert (m, status) == (0, -200284) and block.shape == (1, 0)
    # READ_ALL_AVAILABLE as the C API sends it: with read_all_avail_samp nothing, at once;
    # without it the whole record, which is not there (−200284 with none)
    began = time.monotonic()
    block, m, status = card.device.read(ai.name, READ_ALL_AVAILABLE, 5.0)
    assert (m, status) == (0, 0) and time.monotonic() - began < 2.5
    ai.in_stream.read_all_avail_samp = False
    block, m, status = card.device.read(ai.name, READ_ALL_AVAILABLE, 0.0)
    assert (m, status) == (0, -200284)
    ai.stop()
