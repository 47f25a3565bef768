"""DAQmx Read and Write on the virtual card against NI-DAQmx's documented semantics.

NI-DAQmx Help: "Controlling Where in the Buffer to Read" (RelativeTo: current read
position, first sample, most recent sample, reference trigger, first pretrigger sample;
Offset added to it), "Read All Available Samples", the read timeout (−200284 with the
samples read so far), a read past a finite acquisition's last sample (−200278), samples
already overwritten (−200279), implicit start and stop of a read or write, AO values
outside the channel's range (−200561), Write RelativeTo/Offset, and the channel count of
the data (−200524).

AI reads the ramp of test_daqmx_trigger_oracles (each sample tells its index); AO is seen
at the card's pins, and through AI channels wired back to them (`Loop`).
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence

import nidaqmx
import numpy as np
import pytest
from nidaqmx.constants import (
    READ_ALL_AVAILABLE,
    AcquisitionType,
    ReadRelativeTo,
    WriteRelativeTo,
)
from nidaqmx.errors import DaqError

from tests.drivers.test_daqmx_trigger_oracles import DEVICE, FS, RECORD, STEP_V, Card, Unwired

__all__ = ["Card"]


@pytest.fixture
def card() -> Iterator[Card]:
    c = Card(offset_V=0.0)
    try:
        yield c
    finally:
        c.close()


def _index(card: Card, data: object) -> np.ndarray:
    return np.rint(np.atleast_1d(np.asarray(data)) / STEP_V).astype(int)


def _running(
    card: Card,
    samples: int,
    mode: AcquisitionType = AcquisitionType.FINITE,
    n: int = RECORD,
    buffer: int | None = None,
) -> nidaqmx.Task:
    """An AI task started and brought `samples` clock periods on (no read yet)."""
    ai = card.task()
    ai.ai_channels.add_ai_voltage_chan(f"{DEVICE}/ai0", min_val=-10.0, max_val=10.0)
    ai.timing.cfg_samp_clk_timing(FS, sample_mode=mode, samps_per_chan=n)
    if buffer is not None:
        ai.in_stream.input_buf_size = buffer
    ai.start()
    card.clock.now_s += samples / FS
    return ai


def _code(exc: pytest.ExceptionInfo) -> int:
    return int(exc.value.error_code)


# -- where a read starts ----------------------------------------------------------------------
def test_reads_continue_from_the_current_read_position_plus_the_offset(card: Card) -> None:
    ai = _running(card, 40)
    np.testing.assert_array_equal(_index(card, ai.read(5)), np.arange(0, 5))
    np.testing.assert_array_equal(_index(card, ai.read(5)), np.arange(5, 10))
    ai.in_stream.offset = 3
    np.testing.assert_array_equal(_index(card, ai.read(4)), np.arange(13, 17))
    ai.stop()


def test_reads_relative_to_the_first_and_the_most_recent_sample(card: Card) -> None:
    ai = _running(card, 40)
    ai.in_stream.relative_to = ReadRelativeTo.FIRST_SAMPLE
    ai.in_stream.offset = 10
    for _ in range(2):  # the read position does not matter
        np.testing.assert_array_equal(_index(card, ai.read(5)), np.arange(10, 15))
    ai.in_stream.relative_to = ReadRelativeTo.MOST_RECENT_SAMPLE
    ai.in_stream.offset = -6
    np.testing.assert_array_equal(_index(card, ai.read(6)), np.arange(34, 40))
    ai.stop()


def test_reads_relative_to_the_reference_trigger_and_its_first_pretrigger_sample() -> None:
    card = Card(offset_V=-2.0)
    try:
        ai = card.ai()
        level = card.source.value(300) - 0.5 * STEP_V
        ai.triggers.reference_trigger.cfg_anlg_edge_ref_trig(
            f"{DEVICE}/ai0", pretrigger_samples=10, trigger_level=level
        )
        t0 = card.clock.now_s
        ai.start()
        card.clock.now_s = t0 + 0.05
        first = lambda data: int(np.rint((np.asarray(data)[0] + 2.0) / STEP_V))  # noqa: E731
        ai.in_stream.relative_to = ReadRelativeTo.REFERENCE_TRIGGER
        assert first(ai.read(5)) == 300
        ai.in_stream.offset = 4
        assert first(ai.read(5)) == 304
        ai.in_stream.relative_to = ReadRelativeTo.FIRST_PRETRIGGER_SAMPLE
        assert first(ai.read(5)) == 294
        ai.in_stream.offset = 0
        assert first(ai.read(5)) == 290
        ai.stop()
    finally:
        card.close()


# -- how much a read returns ------------------------------------------------------------------
def test_read_all_available_of_a_running_finite_task_waits_for_the_rest(card: Card) -> None:
    """Without read_all_avail_samp, READ_ALL_AVAILABLE on a running finite task reads to
    the end of the acquisition: with 20 of 50 in and the clock stopped, it times out with
    −200284 and the 20 it has; with read_all_avail_samp it returns the 20 at once."""
    ai = _running(card, 20)
    with pytest.raises(DaqError) as err:
        ai.read(READ_ALL_AVAILABLE, timeout=0.0)
    assert _code(err) == -200284 and err.value.samps_per_chan_read == 20
    ai.stop()
    ai2 = _running(card, 20)
    ai2.in_stream.read_all_avail_samp = True
    assert len(ai2.read(READ_ALL_AVAILABLE)) == 20
    assert len(ai2.read(READ_ALL_AVAILABLE)) == 0  # nothing new
    card.clock.now_s += 7 / FS
    assert len(ai2.read(READ_ALL_AVAILABLE)) == 7
    ai2.stop()


def test_read_all_available_of_a_continuous_task_is_what_is_buffered(card: Card) -> None:
    ai = _running(card, 30, AcquisitionType.CONTINUOUS, n=1000)
    np.testing.assert_array_equal(_index(card, ai.read(READ_ALL_AVAILABLE)), np.arange(30))
    assert len(ai.read(READ_ALL_AVAILABLE)) == 0
    card.clock.now_s += 12 / FS
    np.testing.assert_array_equal(_index(card, ai.read(READ_ALL_AVAILABLE)), np.arange(30, 42))
    ai.stop()


def test_a_read_that_times_out_returns_what_it_read_with_200284(card: Card) -> None:
    ai = _running(card, 30, AcquisitionType.CONTINUOUS, n=1000)
    with pytest.raises(DaqError) as err:
        ai.read(45, timeout=0.0)
    assert _code(err) == -200284 and err.value.samps_per_chan_read == 30
    ai.stop()


def test_a_read_beyond_the_last_sample_of_a_finite_task_is_200278(card: Card) -> None:
    ai = _running(card, 100)  # 50 samples, all in
    assert len(ai.read(50)) == 50
    with pytest.raises(DaqError) as err:
        ai.read(1)
    assert _code(err) == -200278 and "beyond the final sample acquired" in str(err.value)
    ai.stop()
    ai2 = _running(card, 100)
    assert len(ai2.read(40)) == 40
    assert len(ai2.read(30)) == 10  # only the last 10 exist: read to the end, no error
    ai2.stop()


def test_samples_already_overwritten_are_200279(card: Card) -> None:
    """A continuous task with a 100-sample buffer, 250 samples on, set to overwrite unread
    samples: the first sample is gone (−200279); a read starting before sample 0 is too;
    the most recent 100 are there."""
    ai = card.task()
    ai.ai_channels.add_ai_voltage_chan(f"{DEVICE}/ai0", min_val=-10.0, max_val=10.0)
    ai.timing.cfg_samp_clk_timing(FS, sample_mode=AcquisitionType.CONTINUOUS, samps_per_chan=100)
    ai.in_stream.input_buf_size = 100
    ai.in_stream.overwrite = nidaqmx.constants.OverwriteMode.OVERWRITE_UNREAD_SAMPLES
    ai.start()
    card.clock.now_s += 250 / FS
    ai.in_stream.relative_to = ReadRelativeTo.FIRST_SAMPLE
    with pytest.raises(DaqError) as err:
        ai.read(5)
    assert _code(err) == -200279
    ai.in_stream.relative_to = ReadRelativeTo.MOST_RECENT_SAMPLE
    ai.in_stream.offset = -100
    np.testing.assert_array_equal(_index(card, ai.read(100)), np.arange(150, 250))
    ai.in_stream.offset = -101
    with pytest.raises(DaqError) as err:
        ai.read(5)
    assert _code(err) == -200279
    ai.stop()


def test_a_read_before_sample_zero_is_200279(card: Card) -> None:
    ai = _running(card, 10)
    ai.in_stream.relative_to = ReadRelativeTo.MOST_RECENT_SAMPLE
    ai.in_stream.offset = -11
    with pytest.raises(DaqError) as err:
        ai.read(5)
    assert _code(err) == -200279 and err.value.samps_per_chan_read == 0
    ai.stop()


# -- implicit start, on-demand reads ----------------------------------------------------------
def test_a_read_of_a_task_not_started_starts_and_stops_it(card: Card) -> None:
    """DAQmx starts a task for a read (AutoStart) and returns it to its former state after:
    the task is not running once the read is back; with AutoStart false it is −200473."""
    ai = card.ai()
    ai.in_stream.read_all_avail_samp = False
    with pytest.raises(DaqError) as err:  # started, but the clock does not move: no samples
        ai.read(5, timeout=0.0)
    assert _code(err) == -200284
    assert ai.is_task_done()  # stopped again after the read
    ai.in_stream.auto_start = False
    with pytest.raises(DaqError) as err:
        ai.read(1)
    assert _code(err) == -200473


def test_on_demand_reads_convert_one_sample_per_read(card: Card) -> None:
    ai = card.task()
    ai.ai_channels.add_ai_voltage_chan(f"{DEVICE}/ai0:1", min_val=-10.0, max_val=10.0)
    np.testing.assert_array_equal(_index(card, ai.read()), [0, 0])  # ai1: −ramp, still 0
    assert _index(card, ai.read(READ_ALL_AVAILABLE)[0]).tolist() == [1]
    data = ai.read(3)
    np.testing.assert_array_equal(_index(card, data[0]), [2, 3, 4])
    np.testing.assert_array_equal(_index(card, data[1]), [-2, -3, -4])


# -- writes -----------------------------------------------------------------------------------
class Loop:
    """AI pins read AO pin k (ai k ← ao k): the card's outputs seen by its inputs."""

    def __call__(self, ao_V: np.ndarray, ai_pins: Sequence[int]) -> np.ndarray:
        return np.vstack([ao_V[pin % ao_V.shape[0]] for pin in ai_pins])


@pytest.fixture
def loop() -> Iterator[Card]:
    c = Card()
    c.device.source = Loop()
    try:
        yield c
    finally:
        c.close()


def _ao(card: Card, lo: float = -5.0, hi: float = 5.0, channels: str = "ao0") -> nidaqmx.Task:
    ao = card.task()
    ao.ao_channels.add_ao_voltage_chan(f"{DEVICE}/{channels}", min_val=lo, max_val=hi)
    return ao


def test_an_on_demand_write_sets_the_pin_to_its_last_value_now(loop: Card) -> None:
    ao = _ao(loop)
    assert ao.write([1.0, 2.0, 3.5], auto_start=True) == 3
    assert loop.device.ao_pin_V[0] == 3.5
    ai = loop.task()
    ai.ai_channels.add_ai_voltage_chan(f"{DEVICE}/ai0")
    assert ai.read() == pytest.approx(3.5)
    ao2 = _ao(loop, channels="ao1")
    ao2.out_stream.auto_start = False  # not part of nidaqmx's write(): the property only
    with pytest.raises(DaqError) as err:
        ao2.write(1.0, auto_start=False)
    assert _code(err) == -200846 and err.value.samps_per_chan_written == 0
    assert f"\n\nTask Name: {ao2.name}\n" in str(err.value)
    assert loop.device.ao_pin_V[1] == 0.0  # nothing reached the pin


@pytest.mark.parametrize("bad", [5.001, -5.001, float("nan"), float("inf")])
def test_ao_values_outside_the_range_are_refused_before_any_pin_changes(loop, bad) -> None:
    """−200561 names the channel, the value, its sample and the limits; nothing is written
    (the pin keeps its value, the other channel's too)."""
    ao = _ao(loop, channels="ao0:1")
    ao.write([[1.0], [2.0]])
    with pytest.raises(DaqError) as err:
        ao.write([[0.5, 0.5, 0.5], [0.5, bad, 0.5]])
    assert _code(err) == -200561 and err.value.samps_per_chan_written == 0
    text = str(err.value)
    assert (
        f"\n\nChannel Name: {DEVICE}/ao1\n\nValue Requested: {np.float64(bad)!r} "
        "(sample 1)\n\nMinimum Value: -5\n\nMaximum Value: 5\n\nNothing was written."
        f"\n\nTask Name: {ao.name}\n"
    ) in text
    assert loop.device.ao_pin_V[:2].tolist() == [1.0, 2.0]


def test_ao_values_at_the_limits_are_accepted_within_a_rounding(loop: Card) -> None:
    ao = _ao(loop, lo=0.0, hi=5.0)
    ao.write([0.0, 5.0, 5.0 + 4e-9], auto_start=True)  # within 1e-9 of the 10 V range: a rounding
    assert loop.device.ao_pin_V[0] == pytest.approx(5.0)
    with pytest.raises(DaqError):
        ao.write(5.0 + 1e-7)
    with pytest.raises(DaqError):
        ao.write(-1e-7)


def test_the_rounding_allowed_at_an_ao_limit_includes_its_edge(loop: Card) -> None:
    """The card allows 1e-9 of the channel's range (here the 5 V range) beyond a limit as
    a rounding: a value exactly that far below the minimum or above the maximum is
    written, the next float beyond it refused."""
    ao = _ao(loop, lo=0.0, hi=5.0)
    tol = 1e-9 * 5.0
    for edge, beyond in ((0.0 - tol, -np.inf), (5.0 + tol, np.inf)):
        assert ao.write(edge, auto_start=True) == 1
        assert loop.device.ao_pin_V[0] == edge
        with pytest.raises(DaqError) as err:
            ao.write(float(np.nextafter(edge, beyond)), auto_start=True)
        assert _code(err) == -200561


def test_data_for_the_wrong_number_of_channels_is_200524(loop: Card) -> None:
    ao = _ao(loop, channels="ao0:1")
    with pytest.raises(DaqError) as err:
        ao.write([[1.0, 2.0]])
    assert _code(err) == -200524
    # (nidaqmx checks this itself before the call reaches the card: its own message)
    assert "Number of Channels in Task: 2\nNumber of Channels in Data: 1" in str(err.value)


def test_a_write_to_an_input_task_is_refused(card: Card) -> None:
    ai = card.ai()
    with pytest.raises(DaqError):
        ai.write([1.0, 2.0])


def _generated(card: Card, ao: nidaqmx.Task, n: int) -> np.ndarray:
    """What AO0 drives at each of the next n sample-clock edges of a follower AI task
    (AO clocked by the AI sample clock, read back through the loop)."""
    ai = card.task()
    ai.ai_channels.add_ai_voltage_chan(f"{DEVICE}/ai0")
    ai.timing.cfg_samp_clk_timing(FS, sample_mode=AcquisitionType.FINITE, samps_per_chan=n)
    ao.start()
    ai.start()
    card.clock.now_s += (n + 5) / FS
    data = np.asarray(ai.read(n))
    ai.stop()
    ao.stop()
    return data


def _clocked_ao(card: Card, n: int) -> nidaqmx.Task:
    ao = _ao(card)
    ao.timing.cfg_samp_clk_timing(
        FS, source=f"/{DEVICE}/ai/SampleClock", sample_mode=AcquisitionType.FINITE, samps_per_chan=n
    )
    return ao


def test_writes_before_the_start_fill_the_buffer_in_order(loop: Card) -> None:
    ao = _clocked_ao(loop, 8)
    assert ao.write([0.1, 0.2, 0.3], auto_start=False) == 3
    assert ao.write([0.4, 0.5, 0.6, 0.7, 0.8], auto_start=False) == 5
    np.testing.assert_allclose(_generated(loop, ao, 8), [0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8])


def test_write_offsets_place_samples_before_the_start(loop: Card) -> None:
    """Write RelativeTo first sample, Offset 4: the block lands at samples 4…; a write that
    ends beyond the buffer is refused naming DAQmx_Write_Offset; a negative position is
    −200287."""
    ao = _clocked_ao(loop, 8)
    ao.out_stream.output_buf_size = 8
    ao.write([0.1] * 8, auto_start=False)
    ao.out_stream.relative_to = WriteRelativeTo.FIRST_SAMPLE
    ao.out_stream.offset = 4
    ao.write([0.9, 0.8], auto_start=False)
    with pytest.raises(DaqError) as err:
        ao.write([1.0] * 5, auto_start=False)
    assert (
        "\n\nProperty: DAQmx_Write_Offset\n\nRequested Value: 4\n\nthe write ends "
        f"beyond the buffer (8 samples)\n\nTask Name: {ao.name}\n"
    ) in str(err.value)
    ao.out_stream.offset = 3  # samples 3 … 7: ends at the buffer's last sample, fits
    assert ao.write([0.1, 0.9, 0.8, 0.1, 0.1], auto_start=False) == 5
    ao.out_stream.offset = -1
    with pytest.raises(DaqError) as err:
        ao.write([1.0], auto_start=False)
    assert _code(err) == -200287 and err.value.samps_per_chan_written == 0
    assert f"Task Name: {ao.name}\n" in str(err.value)
    ao.out_stream.offset = 0  # the first sample itself: allowed, it is not negative
    ao.write([0.3], auto_start=False)
    ao.out_stream.relative_to = WriteRelativeTo.CURRENT_WRITE_POSITION
    np.testing.assert_allclose(_generated(loop, ao, 8), [0.3, 0.1, 0.1, 0.1, 0.9, 0.8, 0.1, 0.1])


def test_a_write_at_an_offset_while_generating_is_refused(loop: Card) -> None:
    ao = _ao(loop)
    ao.timing.cfg_samp_clk_timing(FS, sample_mode=AcquisitionType.CONTINUOUS, samps_per_chan=100)
    ao.write(np.zeros(100), auto_start=False)
    ao.out_stream.offset = 5  # (a property not settable while the task runs)
    ao.start()
    with pytest.raises(DaqError) as err:
        ao.write(np.zeros(10))
    text = str(err.value)
    assert _code(err) == -200077  # the property's value is not supported
    current = WriteRelativeTo.CURRENT_WRITE_POSITION.value
    assert f"Property: DAQmx_Write_RelativeTo\n\nRequested Value: {current}\n\n" in text
    assert (
        "\n\nwhile a generation runs the virtual card writes at the current position only\n"
    ) in text
    assert f"Task Name: {ao.name}\n" in text
    ao.stop()


def test_a_full_output_buffer_is_200292_after_the_timeout(loop: Card) -> None:
    """Regeneration off, 100-sample buffer, clock stopped: 100 fit, the next write cannot
    (−200292, with the samples it did write)."""
    ao = _ao(loop)
    ao.timing.cfg_samp_clk_timing(FS, sample_mode=AcquisitionType.CONTINUOUS, samps_per_chan=100)
    ao.out_stream.regen_mode = nidaqmx.constants.RegenerationMode.DONT_ALLOW_REGENERATION
    ao.out_stream.output_buf_size = 100
    ao.write(np.zeros(60), auto_start=False)
    ao.start()
    ao.write(np.zeros(40), timeout=0.0)
    with pytest.raises(DaqError) as err:
        ao.write(np.zeros(10), timeout=0.0)
    assert _code(err) == -200292
    with pytest.raises(DaqError) as err:  # waiting (in real time) for room that never comes
        ao.write(np.zeros(10), timeout=0.05)
    assert _code(err) == -200292 and err.value.samps_per_chan_written == 0
    loop.clock.now_s += 30 / FS  # 30 generated: room for 30
    assert ao.write(np.zeros(30), timeout=0.0) == 30
    ao.stop()


def test_on_demand_digital_reads_of_a_simulated_card_count_samples() -> None:
    """NI's simulated devices read a counter on undriven lines (line k = bit k of the
    sample number): successive on-demand reads of port0 as one channel give 0, 1, 2, …,
    with no warning."""
    import warnings

    from nidaqmx.constants import LineGrouping

    card = Card()
    card.device.unwired_ai = "simulated"
    try:
        di = card.task()
        di.di_channels.add_di_chan(
            f"{DEVICE}/port0/line0:7", line_grouping=LineGrouping.CHAN_FOR_ALL_LINES
        )
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            assert [di.read() for _ in range(3)] == [0, 1, 2]
            assert di.read(4) == [3, 4, 5, 6]
            ai = card.task()  # and an undriven AI pin reads NI's simulated sine, in range
            ai.ai_channels.add_ai_voltage_chan(f"{DEVICE}/ai7", min_val=-1.0, max_val=1.0)
            card.device.source = Unwired()
            values = np.asarray(ai.read(20))
            assert np.all(np.abs(values) <= 0.98) and np.ptp(values) > 0.1
    finally:
        card.close()


class Hooked:
    """A source with the optional `on_demand` hook (PlantSource makes its plant there) that
    drives AI pins 0 and 1 only; it records each hook call before the conversion."""

    def __init__(self) -> None:
        self.calls: list[str] = []

    def wired(self, pin: int) -> bool:
        return pin in (0, 1)

    def on_demand(self) -> None:
        self.calls.append("hook")

    def __call__(self, ao_V: np.ndarray, ai_pins: Sequence[int]) -> np.ndarray:
        self.calls.append("convert")
        return np.full((len(ai_pins), ao_V.shape[1]), 1.25)


def _reference_triggered(card: Card, level_V: float):
    """An AI task of `card` with an analog-edge reference trigger on ai0 at `level_V` and 10
    pretrigger samples."""
    ai = card.ai()
    ai.triggers.reference_trigger.cfg_anlg_edge_ref_trig(
        f"{DEVICE}/ai0", pretrigger_samples=10, trigger_level=level_V
    )
    return ai


def test_an_on_demand_read_of_a_wired_pin_calls_the_sources_hook_first() -> None:
    """The source protocol: before an on-demand conversion of a pin the source drives, the
    card calls its `on_demand` (once per read); a read of undriven pins only does not."""
    card = Card()
    source = Hooked()
    card.device.source = source
    try:
        ai = card.task()
        ai.ai_channels.add_ai_voltage_chan(f"{DEVICE}/ai1", min_val=-10.0, max_val=10.0)
        assert ai.read() == pytest.approx(1.25)
        assert ai.read(3) == pytest.approx([1.25] * 3)
        assert source.calls == ["hook", "convert", "hook", "convert"]
        other = card.task()
        other.ai_channels.add_ai_voltage_chan(f"{DEVICE}/ai5", min_val=-10.0, max_val=10.0)
        source.calls.clear()
        assert other.read() == pytest.approx(0.0)  # undriven: ground
        assert "hook" not in source.calls
    finally:
        card.close()


def test_a_record_not_yet_complete_reads_nothing_or_waits_for_all_of_it() -> None:
    """NI-DAQmx reads a reference-triggered record only once it is complete: before the
    trigger, READ_ALL_AVAILABLE with read_all_avail_samp returns nothing at once; without
    it the read wants the whole record and times out with −200284 and 0 samples; after
    the trigger and the post-trigger samples the whole record comes."""
    card = Card(offset_V=-2.0)
    try:
        ai = _reference_triggered(card, card.source.value(300) - 0.5 * STEP_V)
        t0 = card.clock.now_s
        ai.start()
        card.clock.now_s = t0 + 0.02  # 200 samples: no trigger yet
        assert len(ai.read(READ_ALL_AVAILABLE)) == 0
        ai.in_stream.read_all_avail_samp = False
        with pytest.raises(DaqError) as err:
            ai.read(READ_ALL_AVAILABLE, timeout=0.0)
        assert _code(err) == -200284 and err.value.samps_per_chan_read == 0
        card.clock.now_s = t0 + 0.05
        data = np.asarray(ai.read(READ_ALL_AVAILABLE, timeout=0.0))
        np.testing.assert_array_equal(
            np.rint((data + 2.0) / STEP_V).astype(int), np.arange(290, 290 + RECORD)
        )
        ai.stop()
    finally:
        card.close()


def test_read_all_relative_to_the_first_sample_before_the_reference_trigger(card) -> None:
    """Relative to the first sample (the caller's explicit choice, served as samples come)
    and before the reference trigger, READ_ALL_AVAILABLE of a finite task wants the
    record's length: 20 samples in, it times out with −200284 and those 20."""
    ai = _reference_triggered(card, 5.0)
    ai.in_stream.read_all_avail_samp = False
    ai.in_stream.relative_to = ReadRelativeTo.FIRST_SAMPLE
    ai.start()
    card.clock.now_s += 20 / FS
    with pytest.raises(DaqError) as err:
        ai.read(READ_ALL_AVAILABLE, timeout=0.0)
    assert _code(err) == -200284 and err.value.samps_per_chan_read == 20
    ai.stop()


def test_a_write_waiting_for_room_writes_all_of_its_block_once_there_is_room(loop) -> None:
    """A write longer than the free space writes what fits and waits for the rest (DAQmx
    Write's timeout): regeneration off, a 100-sample buffer holding 70 samples not yet
    generated, a 50-sample write puts 30 in and waits; once the generation has taken 40
    (the card's clock moved by another thread when the buffer is full), the other 20 go
    in: the write returns 50, and 120 samples have been written in all."""
    import threading
    import time

    ao = _ao(loop)
    ao.timing.cfg_samp_clk_timing(FS, sample_mode=AcquisitionType.CONTINUOUS, samps_per_chan=100)
    ao.out_stream.regen_mode = nidaqmx.constants.RegenerationMode.DONT_ALLOW_REGENERATION
    ao.out_stream.output_buf_size = 100
    ao.write(np.zeros(70), auto_start=False)
    ao.start()
    task = loop.device.task(ao.name)

    def move_once_full() -> None:
        give_up = time.monotonic() + 20.0
        while task.written < 100 and time.monotonic() < give_up:  # the write's first part
            time.sleep(0.001)
        loop.clock.now_s += 40 / FS

    mover = threading.Thread(target=move_once_full)
    mover.start()
    try:
        assert ao.write(np.full(50, 0.5), timeout=20.0) == 50
    finally:
        mover.join()
    assert ao.out_stream.curr_write_pos == 120
    ao.stop()


def test_a_read_failed_by_the_card_reports_the_samples_it_read() -> None:
    """A buffered read that the card fails (the plant stops answering: −201003) is a read
    error that says how many samples it read: none here."""
    from tests.drivers.test_daqmx_trigger_oracles import Failing

    card = Card()
    card.device.source = Failing(after=20)
    try:
        ai = card.ai()
        ai.start()
        card.clock.now_s += 0.05
        with pytest.raises(DaqError) as err:
            ai.read(10)
        assert _code(err) == -201003 and err.value.samps_per_chan_read == 0
        assert f"\n\nTask Name: {ai.name}\n" in str(err.value)
    finally:
        card.close()


def test_a_write_to_a_line_the_expired_watchdog_holds_is_200678(card: Card) -> None:
    """NI-DAQmx: once a watchdog has expired, its lines keep their expiration states and a
    write to one of them is −200678 until the expiration is cleared."""
    from nidaqmx.constants import Level
    from nidaqmx.system.watchdog import DOExpirationState, WatchdogTask

    do = card.task()
    do.do_channels.add_do_chan(f"{DEVICE}/port0/line0")
    do.write(True)
    wd = WatchdogTask(
        DEVICE, "wd", 0.01, grpc_options=nidaqmx.GrpcSessionOptions(card.channel, "wd")
    )
    try:
        wd.cfg_watchdog_do_expir_states([DOExpirationState(f"{DEVICE}/port0/line0", Level.LOW)])
        wd.start()
        card.clock.now_s += 0.02
        with pytest.raises(DaqError) as err:
            do.write(True)
        assert _code(err) == -200678
    finally:
        wd.close()


def test_the_cards_own_refusal_of_data_for_another_channel_count_names_both() -> None:
    """The card's Write (the gRPC server calls it with one row per channel; a Python
    caller may hand it anything): data of 3 rows for a 2-channel task, or a flat array,
    is −200524 naming the channels in the task and in the data, as DAQmx's message does."""
    from labrig.drivers.sim.daqmx.errors import DaqmxError

    card = Card()
    try:
        ao = _ao(card, channels="ao0:1")
        for block, n_data in ((np.zeros((3, 4)), 3), (np.zeros(6), 1)):
            with pytest.raises(DaqmxError) as err:
                card.device.write(ao.name, block, True, 0.0)
            assert err.value.code == -200524
            assert (
                f"Number of Channels in Task: 2\n\nNumber of Channels in Data: {n_data}\n"
                in err.value.message
            )
    finally:
        card.close()


def test_a_record_whose_trigger_has_come_but_not_its_end_still_reads_nothing() -> None:
    """NI-DAQmx begins a read of a reference-triggered record once the acquisition has
    ended, not at the trigger: the trigger is at sample 300 (10 pretrigger samples, the
    record 290 … 339); at sample 310 the record is not complete and READ_ALL_AVAILABLE
    (read_all_avail_samp) returns nothing; at 400 it returns the record."""
    card = Card(offset_V=-2.0)
    try:
        ai = _reference_triggered(card, card.source.value(300) - 0.5 * STEP_V)
        t0 = card.clock.now_s
        ai.start()
        card.clock.now_s = t0 + 310.5 / FS
        assert len(ai.read(READ_ALL_AVAILABLE)) == 0
        card.clock.now_s = t0 + 400 / FS
        data = np.asarray(ai.read(READ_ALL_AVAILABLE))
        np.testing.assert_array_equal(
            np.rint((data + 2.0) / STEP_V).astype(int), np.arange(290, 290 + RECORD)
        )
        ai.stop()
    finally:
        card.close()


def test_a_count_read_of_a_record_not_yet_complete_waits_even_with_read_all_avail_samp(
    card,
) -> None:
    """read_all_avail_samp changes what READ_ALL_AVAILABLE means, not a read of a count
    (NI-DAQmx Help, "Read All Available Samples"): before the reference trigger, a read of
    the record's 50 samples waits for them and times out with −200284 and none."""
    ai = _reference_triggered(card, 5.0)  # read_all_avail_samp set
    ai.start()
    card.clock.now_s += 20 / FS
    with pytest.raises(DaqError) as err:
        ai.read(RECORD, timeout=0.0)
    assert _code(err) == -200284 and err.value.samps_per_chan_read == 0
    ai.stop()


def test_a_retriggerable_read_past_the_current_record_waits_for_the_next_one() -> None:
    """A retriggerable acquisition's samples go on with each trigger: 20 samples into its
    first 50-sample record, a read at sample 60 (offset 60 from the start) is of samples
    not yet acquired (−200284, none read), not of samples that will never come
    (−200278, which ends a finite acquisition that is not retriggerable)."""
    from tests.drivers.test_daqmx_trigger_oracles import _retriggered

    card = Card()
    try:
        ai, t0 = _retriggered(card, buffer=1000)
        card.clock.now_s = t0 + 70 / FS  # the crossing at 50: 20 samples in
        assert ai.in_stream.total_samp_per_chan_acquired == 20
        ai.in_stream.relative_to = ReadRelativeTo.FIRST_SAMPLE
        ai.in_stream.offset = 60
        with pytest.raises(DaqError) as err:
            ai.read(5, timeout=0.0)
        assert _code(err) == -200284 and err.value.samps_per_chan_read == 0
        ai.stop()
    finally:
        card.close()


def test_a_task_cleared_while_a_read_waits_ends_the_read_with_200088() -> None:
    """DAQmx: a task cleared (by another thread) while a read of it waits makes the read
    fail with −200088 (the task is not valid), naming the task. The read waits for a
    reference-triggered record that never comes; it is cleared once the read has been
    through its loop (the card's advance called from the reader's thread)."""
    import threading

    from labrig.drivers.sim.daqmx.errors import DaqmxError

    card = Card()
    try:
        ai = _reference_triggered(card, 5.0)
        ai.start()
        name = ai.name  # (asked of the card, which will not know it once it is cleared)
        waiting = threading.Event()
        advance = card.device.advance

        def advance_and_tell() -> None:
            advance()
            if threading.current_thread() is reader:
                waiting.set()

        card.device.advance = advance_and_tell  # type: ignore[method-assign]
        outcome: list[BaseException] = []

        def read() -> None:
            try:
                card.device.read(name, RECORD, 30.0)
            except BaseException as exc:  # handed to the test's thread
                outcome.append(exc)

        reader = threading.Thread(target=read)
        reader.start()
        assert waiting.wait(30.0)
        card.device.clear_task(name)
        reader.join(30.0)
        assert len(outcome) == 1 and isinstance(outcome[0], DaqmxError)
        assert outcome[0].code == -200088 and outcome[0].samps_per_chan_read == 0
        assert f"Task Name: {name}" in outcome[0].message
        card.tasks.remove(ai)
        with pytest.raises(DaqError) as err:  # the card no longer has it
            ai.close()
        assert _code(err) == -200088
    finally:
        card.close()


def test_the_cards_read_of_a_task_of_another_kind_names_both_kinds() -> None:
    """The card's Read of a task that holds no channels, or channels of another kind than
    the read's, is refused naming what the task holds and what the read is for (a Python
    caller reaches it directly; nidaqmx asks the card for the channels first), with NI's
    codes for each: −200478 (no channels), −200460 (no input channels: an AO task, read
    as AI or as its own kind, as ReadRaw does), −200525 (input channels of another type
    than the read's: a DI task read as AI)."""
    from nidaqmx.constants import LineGrouping

    from labrig.drivers.sim.daqmx.errors import DaqmxError

    card = Card()
    try:
        ao, empty, di = _ao(card), card.task(), card.task()
        di.di_channels.add_di_chan(
            f"{DEVICE}/port0/line0", line_grouping=LineGrouping.CHAN_PER_LINE
        )
        for task, holds, code, kind in (
            (ao, "AO", -200460, "ai"),
            (ao, "AO", -200460, "ao"),
            (empty, "no", -200478, "ai"),
            (di, "DI", -200525, "ai"),
        ):
            with pytest.raises(DaqmxError) as err:
                card.device.read(task.name, 1, 0.0, kind=kind)
            assert err.value.code == code
            assert (
                f"\n\nThe task holds {holds} channels; this read is for {kind.upper()}\n\n"
            ) in err.value.message
            assert f"\n\nTask Name: {task.name}\n" in err.value.message
            assert err.value.samps_per_chan_read == 0
    finally:
        card.close()


def test_writes_before_the_start_grow_a_buffer_whose_size_is_not_set() -> None:
    """NI-DAQmx sizes an output buffer that was not set from the samples written before
    the start: an 8-sample finite task takes a write of 8 and then 4 more before it starts
    (12 in the buffer), not −200292 for a buffer of 8."""
    card = Card()
    try:
        ao = _clocked_ao(card, 8)
        assert ao.write([0.1] * 8, auto_start=False) == 8
        assert ao.write([0.2] * 4, auto_start=False) == 4
        assert ao.out_stream.curr_write_pos == 12
    finally:
        card.close()


def test_the_cards_write_to_a_task_without_channels_is_200478() -> None:
    """DAQmx refuses an operation on a task that holds no channels with −200478 ("Task
    contains no channels"); the card's Write, called directly, does too."""
    from labrig.drivers.sim.daqmx.errors import DaqmxError

    card = Card()
    try:
        empty = card.task()
        with pytest.raises(DaqmxError) as err:
            card.device.write(empty.name, np.zeros((1, 2)), True, 0.0)
        assert err.value.code == -200478 and err.value.samps_per_chan_written == 0
    finally:
        card.close()


def test_the_cards_write_refusals_and_an_empty_write_name_the_task_and_count() -> None:
    """The card's Write, called directly: to an input task it is refused with NI's −200459
    (the task holds no output channels) naming the task (nothing written); an on-demand
    write of no samples writes none and says so."""
    from labrig.drivers.sim.daqmx.errors import DaqmxError

    card = Card()
    try:
        ai, ao = card.ai(), _ao(card)
        with pytest.raises(DaqmxError) as err:
            card.device.write(ai.name, np.zeros((1, 2)), True, 0.0)
        assert err.value.code == -200459  # NI's WriteNoOutputChansInTask
        assert f"\n\nWrites need an output task.\n\nTask Name: {ai.name}\n" in err.value.message
        assert err.value.samps_per_chan_written == 0
        assert card.device.write(ao.name, np.zeros((1, 0)), True, 0.0) == 0
    finally:
        card.close()
