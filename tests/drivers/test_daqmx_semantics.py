"""DAQmx semantics of the virtual PXIe-6361, in the project's own words (NI's suite: tools/).

Each test drives the in-process virtual card through NI's own nidaqmx client, the way any
nidaqmx program would, and checks what NI-DAQmx documents for the PXIe-6361: generic
Task.read/write, on-demand and buffered timing, READ_ALL_AVAILABLE, properties, ranges,
refused AO values, the task state machine, events, waveforms, triggers, terminal names,
rate coercion, channel ranges and DIO lines. The default signal is the loopback of
conftest_grpc (ai k = 0.5·ao0 + k mV, exact), so every expected value is known in advance.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator

import grpc
import nidaqmx
import numpy as np
import pytest
from nidaqmx.constants import (
    READ_ALL_AVAILABLE,
    AcquisitionType,
    Edge,
    LineGrouping,
    Slope,
    TaskMode,
    TerminalConfiguration,
    TriggerType,
)
from nidaqmx.error_codes import DAQmxErrors
from nidaqmx.errors import DaqError
from nitypes.waveform import AnalogWaveform

from labrig.drivers.sim.daqmx import PlantSource, VirtualDevice, serve
from tests.drivers.conftest_grpc import DEVICE, LOOP_GAIN, VirtualCard, loopback, virtual_card

__all__ = ["virtual_card"]  # the fixture, imported for pytest

FS = 10_000.0


@pytest.fixture
def channel(virtual_card: VirtualCard) -> Iterator[grpc.Channel]:
    with grpc.insecure_channel(virtual_card.address) as ch:
        yield ch


@pytest.fixture
def new_task(channel: grpc.Channel) -> Iterator:
    """Tasks on the virtual card, closed after the test (NI's own fixture does the same)."""
    made: list[nidaqmx.Task] = []

    def make(name: str = "") -> nidaqmx.Task:
        task = nidaqmx.Task(name, grpc_options=nidaqmx.GrpcSessionOptions(channel, name))
        made.append(task)
        return task

    yield make
    for task in made:
        task.close()


def _error(exc_info: pytest.ExceptionInfo) -> int:
    return int(exc_info.value.error_code)


# -- generic read and write, on demand --------------------------------------------------------
def test_on_demand_write_then_read_returns_the_loopback(new_task) -> None:
    ao, ai = new_task(), new_task()
    ao.ao_channels.add_ao_voltage_chan(f"{DEVICE}/ao0", min_val=0.0, max_val=5.0)
    ai.ai_channels.add_ai_voltage_chan(f"{DEVICE}/ai0:2")
    ao.write(2.0)  # auto-start, on demand: the pin changes now
    assert ai.read() == pytest.approx([LOOP_GAIN * 2.0 + 1e-3 * k for k in range(3)])
    data = ai.read(4)
    assert np.shape(data) == (3, 4)
    assert data[2] == pytest.approx([LOOP_GAIN * 2.0 + 2e-3] * 4)
    assert ai.channel_names == [f"{DEVICE}/ai{k}" for k in range(3)]
    assert ai.channels.name == f"{DEVICE}/ai0:2"  # DAQmx compresses channel lists


def test_names_assigned_to_a_range_are_numbered(new_task) -> None:
    ai = new_task()
    ai.ai_channels.add_ai_voltage_chan(f"{DEVICE}/ai0:3", name_to_assign_to_channel="gauge")
    assert ai.channel_names == ["gauge0", "gauge1", "gauge2", "gauge3"]
    assert ai.channels.name == "gauge0:3"
    assert ai.ai_channels["gauge2"].physical_channel.name == f"{DEVICE}/ai2"


# -- buffered acquisition and READ_ALL_AVAILABLE ----------------------------------------------
def test_finite_read_all_available_unstarted_waits_for_every_sample(new_task) -> None:
    ai = new_task()
    ai.ai_channels.add_ai_voltage_chan(f"{DEVICE}/ai1")
    ai.timing.cfg_samp_clk_timing(FS, sample_mode=AcquisitionType.FINITE, samps_per_chan=100)
    data = ai.read(READ_ALL_AVAILABLE)  # DAQmx: starts, waits for all 100, stops
    assert len(data) == 100
    assert np.allclose(data, 1e-3)
    assert ai.is_task_done()


def test_finite_read_beyond_the_end_returns_what_was_acquired(new_task) -> None:
    ai = new_task()
    ai.ai_channels.add_ai_voltage_chan(f"{DEVICE}/ai0")
    ai.timing.cfg_samp_clk_timing(FS, sample_mode=AcquisitionType.FINITE, samps_per_chan=5)
    assert len(ai.read(10)) == 5


def test_continuous_read_all_available_returns_what_is_buffered(new_task, virtual_card) -> None:
    ai = new_task()
    ai.ai_channels.add_ai_voltage_chan(f"{DEVICE}/ai0")
    ai.timing.cfg_samp_clk_timing(FS, sample_mode=AcquisitionType.CONTINUOUS)
    ai.start()
    first = ai.read(200, timeout=10.0)  # waits for 200 samples
    assert len(first) == 200
    avail = ai.in_stream.avail_samp_per_chan
    rest = ai.read(READ_ALL_AVAILABLE)
    assert len(rest) >= avail  # what was buffered a moment ago, and what came since
    assert ai.in_stream.total_samp_per_chan_acquired >= 200 + len(rest)
    ai.stop()


def test_a_slow_reader_overflows_with_200279(new_task, virtual_card) -> None:
    clock = virtual_card.device.clock
    t = [clock()]
    virtual_card.device.clock = lambda: t[0]  # a controllable clock: no sleeping
    ai = new_task()
    ai.ai_channels.add_ai_voltage_chan(f"{DEVICE}/ai0")
    ai.timing.cfg_samp_clk_timing(FS, sample_mode=AcquisitionType.CONTINUOUS)
    ai.in_stream.input_buf_size = 1000
    ai.start()
    t[0] += 0.2  # 2000 samples into a 1000-sample buffer
    with pytest.raises(DaqError) as err:
        ai.read(10)
    assert _error(err) == DAQmxErrors.SAMPLES_NO_LONGER_AVAILABLE


# -- properties: IDs and types are nidaqmx's, ranges widen ------------------------------------
def test_ranges_widen_to_the_cards_ranges(new_task) -> None:
    ai = new_task()
    chan = ai.ai_channels.add_ai_voltage_chan(f"{DEVICE}/ai0", min_val=-2.5, max_val=2.5)
    assert (chan.ai_min, chan.ai_max) == (-5.0, 5.0)  # the ±5 V range holds ±2.5 V
    assert (chan.ai_rng_low, chan.ai_rng_high) == (-5.0, 5.0)
    chan.ai_max = 0.15
    chan.ai_min = -0.15
    assert chan.ai_rng_high == 0.2
    with pytest.raises(DaqError) as err:
        ai.ai_channels.add_ai_voltage_chan(f"{DEVICE}/ai1", min_val=-12.0, max_val=12.0)
    assert _error(err) == DAQmxErrors.INVALID_ATTRIBUTE_VALUE


def test_channel_timing_trigger_and_stream_properties_round_trip(new_task) -> None:
    ai = new_task()
    chan = ai.ai_channels.add_ai_voltage_chan(f"{DEVICE}/ai0")
    chan.ai_term_cfg = TerminalConfiguration.RSE
    assert chan.ai_term_cfg == TerminalConfiguration.RSE
    ai.timing.cfg_samp_clk_timing(1000.0, sample_mode=AcquisitionType.CONTINUOUS)
    ai.timing.samp_quant_samp_mode = AcquisitionType.FINITE
    assert ai.timing.samp_quant_samp_mode == AcquisitionType.FINITE
    ai.triggers.reference_trigger.pretrig_samples = 50
    assert ai.triggers.reference_trigger.pretrig_samples == 50
    del ai.triggers.reference_trigger.pretrig_samples
    assert ai.triggers.reference_trigger.pretrig_samples == 2  # DAQmx's default
    ai.in_stream.input_buf_size = 5000
    assert ai.in_stream.input_buf_size == 5000
    with pytest.raises(DaqError) as err:  # an AO property on an AI channel
        ai.out_stream.output_buf_size = 2000
    assert _error(err) == DAQmxErrors.ATTRIBUTE_NOT_SUPPORTED_IN_TASK_CONTEXT
    with pytest.raises(DaqError) as err:  # TDMS logging is refused, not silently kept
        ai.in_stream.logging_file_path = "anywhere.tdms"
    assert _error(err) == DAQmxErrors.ATTRIBUTE_NOT_SUPPORTED_IN_TASK_CONTEXT


def test_rates_are_coerced_to_the_timebase(new_task) -> None:
    ai = new_task()
    ai.ai_channels.add_ai_voltage_chan(f"{DEVICE}/ai0")
    ai.timing.cfg_samp_clk_timing(3000.0)
    assert ai.timing.samp_clk_timebase_div == 33333  # 100 MHz / 3 kHz, coerced up
    assert ai.timing.samp_clk_rate == pytest.approx(100e6 / 33333, rel=1e-12)
    ai.timing.samp_clk_timebase_div = 200_000
    assert ai.timing.samp_clk_rate == 500.0


def test_terminal_names_with_or_without_the_device(new_task) -> None:
    ai = new_task()
    ai.ai_channels.add_ai_voltage_chan(f"{DEVICE}/ai0")
    ai.timing.cfg_samp_clk_timing(1000.0)
    assert ai.timing.samp_clk_src == f"/{DEVICE}/ai/SampleClockTimebase"  # onboard clock
    for name in ("PFI3", f"/{DEVICE}/PFI3", f"{DEVICE}/PFI3"):
        ai.triggers.start_trigger.cfg_dig_edge_start_trig(name)
        assert ai.triggers.start_trigger.dig_edge_src == f"/{DEVICE}/PFI3"
    ai.timing.samp_clk_src = "PFI99"  # accepted now, refused when read or verified
    with pytest.raises(DaqError) as err:
        _ = ai.timing.samp_clk_src
    assert _error(err) == DAQmxErrors.INVALID_ROUTING_SOURCE_TERMINAL_NAME_ROUTING


# -- AO limits: DAQmx's error, nothing reaches the pin or the plant ---------------------------
def test_ao_outside_its_range_and_nan_are_refused_before_the_pin(new_task, virtual_card) -> None:
    ao = new_task()
    ao.ao_channels.add_ao_voltage_chan(f"{DEVICE}/ao0", min_val=0.0, max_val=2.5)
    for bad in (5.0, -0.1, float("nan"), float("inf")):
        with pytest.raises(DaqError) as err:
            ao.write(bad)
        assert _error(err) == DAQmxErrors.INVALID_AO_DATA_WRITE
        assert virtual_card.device.ao_pin_V[0] == 0.0
    ao.write(2.5)
    assert virtual_card.device.ao_pin_V[0] == 2.5


def test_a_nan_buffer_is_refused_and_the_next_client_runs_the_plant() -> None:
    from labrig.drivers.sim.plant import Plant, PlantConfig
    from labrig.models import load_actuator

    params, cfg = load_actuator(), PlantConfig()
    source = PlantSource(
        lambda rate: Plant(cfg, params, rate), {"ai1": "hv_monitor"}, default_rate_Hz=FS
    )
    device = VirtualDevice(DEVICE, source, noise_V=0.0)
    with serve(device, port=0) as server, grpc.insecure_channel(server.address) as ch:
        options = nidaqmx.GrpcSessionOptions(ch, "")
        with nidaqmx.Task(grpc_options=options) as ao:
            ao.ao_channels.add_ao_voltage_chan(f"{DEVICE}/ao0", min_val=0.0, max_val=2.5)
            ao.timing.cfg_samp_clk_timing(FS, sample_mode=AcquisitionType.FINITE, samps_per_chan=10)
            with pytest.raises(DaqError) as err:
                ao.write(np.r_[np.zeros(9), np.nan])
            assert _error(err) == DAQmxErrors.INVALID_AO_DATA_WRITE
        with nidaqmx.Task(grpc_options=options) as ai:  # a new client, the same server
            ai.ai_channels.add_ai_voltage_chan(f"{DEVICE}/ai1")
            ai.timing.cfg_samp_clk_timing(
                FS, sample_mode=AcquisitionType.FINITE, samps_per_chan=200
            )
            data = np.asarray(ai.read(READ_ALL_AVAILABLE))
    assert data.shape == (200,) and np.all(np.isfinite(data))
    assert np.abs(data).max() < 0.01  # 0 V drive: the HV monitor reads ~0 V
    assert source.plant is not None and source.plant.samples_processed >= 200


# -- the task state machine -------------------------------------------------------------------
def test_task_states_follow_daqmx(new_task) -> None:
    ai = new_task()
    with pytest.raises(DaqError) as err:
        ai.start()  # no channels
    assert _error(err) == DAQmxErrors.CAN_NOT_PERFORM_OP_WHEN_NO_CHANS_IN_TASK
    ai.ai_channels.add_ai_voltage_chan(f"{DEVICE}/ai0")
    assert ai.is_task_done()  # on demand: nothing to wait for
    ai.start()
    ai.wait_until_done(timeout=1.0)
    with pytest.raises(DaqError) as err:
        ai.start()  # already running
    assert _error(err) == DAQmxErrors.CAN_NOT_PERFORM_OP_WHILE_TASK_RUNNING
    ai.stop()
    ai.timing.cfg_samp_clk_timing(FS, sample_mode=AcquisitionType.CONTINUOUS)
    ai.control(TaskMode.TASK_COMMIT)
    other = new_task()
    other.ai_channels.add_ai_voltage_chan(f"{DEVICE}/ai1")
    with pytest.raises(DaqError) as err:  # the committed task holds the AI
        other.start()
    assert _error(err) == DAQmxErrors.PAL_RESOURCE_RESERVED
    ai.start()
    with pytest.raises(DaqError) as err:
        ai.wait_until_done(timeout=0.01)  # a continuous task never ends by itself
    assert _error(err) == DAQmxErrors.WAIT_UNTIL_DONE_DOES_NOT_INDICATE_DONE
    ai.control(TaskMode.TASK_ABORT)  # back to verified: the AI is free
    other.start()
    other.stop()


# -- events -----------------------------------------------------------------------------------
def test_every_n_samples_and_done_events_of_a_finite_acquisition(new_task) -> None:
    ai = new_task()
    ai.ai_channels.add_ai_voltage_chan(f"{DEVICE}/ai0")
    ai.timing.cfg_samp_clk_timing(FS, sample_mode=AcquisitionType.FINITE, samps_per_chan=1000)
    every: list[int] = []
    done = threading.Event()
    statuses: list[int] = []

    def on_every(task, kind, n, data):
        every.append(n)
        return 0

    def on_done(task, status, data):
        statuses.append(status)
        done.set()
        return 0

    ai.register_every_n_samples_acquired_into_buffer_event(100, on_every)
    ai.register_done_event(on_done)
    ai.start()
    assert done.wait(10.0)
    ai.wait_until_done(timeout=10.0)
    ai.stop()
    assert statuses == [0]
    # the two kinds of event come on their own gRPC streams (as from NI's server), so the
    # last every-N callback may run just after the done one: wait for it, briefly
    deadline = time.monotonic() + 2.0
    while len(every) < 10 and time.monotonic() < deadline:
        time.sleep(0.01)
    assert every == [100] * 10
    with pytest.raises(DaqError) as err:  # an input task has no transferred-from-buffer event
        ai.register_every_n_samples_transferred_from_buffer_event(10, on_every)
    assert (
        _error(err)
        == DAQmxErrors.EVERY_N_SAMPS_TRANSFERRED_FROM_BUFFER_EVENT_NOT_SUPPORTED_BY_DEVICE
    )


# -- waveforms --------------------------------------------------------------------------------
def test_read_waveform_carries_timing_and_channel_name(new_task) -> None:
    ai = new_task()
    ai.ai_channels.add_ai_voltage_chan(f"{DEVICE}/ai2", name_to_assign_to_channel="gauge")
    ai.timing.cfg_samp_clk_timing(1000.0, sample_mode=AcquisitionType.FINITE, samps_per_chan=20)
    wf = ai.read_waveform()
    assert isinstance(wf, AnalogWaveform) and wf.sample_count == 20
    assert wf.channel_name == "gauge"
    assert wf.timing.sample_interval.total_seconds() == pytest.approx(1e-3)
    assert np.allclose(wf.scaled_data, 2e-3)


def test_write_waveform_drives_the_ao_sample_by_sample(new_task, virtual_card) -> None:
    ao, ai = new_task(), new_task()
    ao.ao_channels.add_ao_voltage_chan(f"{DEVICE}/ao0", min_val=0.0, max_val=5.0)
    ao.timing.cfg_samp_clk_timing(
        FS, source=f"/{DEVICE}/ai/SampleClock", sample_mode=AcquisitionType.FINITE,
        samps_per_chan=100,
    )  # fmt: skip
    ai.ai_channels.add_ai_voltage_chan(f"{DEVICE}/ai0")
    ai.timing.cfg_samp_clk_timing(FS, sample_mode=AcquisitionType.FINITE, samps_per_chan=100)
    ramp = AnalogWaveform.from_array_1d(np.linspace(0.0, 4.0, 100))
    assert ao.write(ramp) == 100
    ao.start()
    data = np.asarray(ai.read(100, timeout=10.0))
    np.testing.assert_allclose(data, LOOP_GAIN * ramp.scaled_data, atol=1e-12)


# -- triggers ---------------------------------------------------------------------------------
def test_digital_start_trigger_waits_for_its_edge(new_task) -> None:
    ai, do = new_task(), new_task()
    do.do_channels.add_do_chan(f"{DEVICE}/port1/line0")  # PFI0
    do.write(False)
    ai.ai_channels.add_ai_voltage_chan(f"{DEVICE}/ai0")
    ai.timing.cfg_samp_clk_timing(FS, sample_mode=AcquisitionType.FINITE, samps_per_chan=50)
    ai.triggers.start_trigger.cfg_dig_edge_start_trig("PFI0", Edge.RISING)
    ai.start()
    with pytest.raises(DaqError) as err:  # nothing has driven PFI0: no samples
        ai.read(50, timeout=0.05)
    assert _error(err) == DAQmxErrors.SAMPLES_NOT_YET_AVAILABLE
    assert err.value.samps_per_chan_read == 0
    do.write(True)  # the rising edge
    assert len(ai.read(50, timeout=10.0)) == 50
    ai.stop()


def test_a_trigger_on_a_terminal_nothing_drives_never_fires(new_task) -> None:
    ai = new_task()
    ai.ai_channels.add_ai_voltage_chan(f"{DEVICE}/ai0")
    ai.timing.cfg_samp_clk_timing(FS, sample_mode=AcquisitionType.FINITE, samps_per_chan=10)
    ai.triggers.start_trigger.cfg_dig_edge_start_trig(f"/{DEVICE}/PXI_Trig3")
    ai.start()
    assert not ai.is_task_done()
    with pytest.raises(DaqError) as err:
        ai.read(10, timeout=0.05)
    assert _error(err) == DAQmxErrors.SAMPLES_NOT_YET_AVAILABLE
    ai.stop()


def test_retriggerable_acquisition_runs_once_per_edge(new_task) -> None:
    ai, do = new_task(), new_task()
    do.do_channels.add_do_chan(f"{DEVICE}/port1/line1")  # PFI1
    do.write(False)
    ai.ai_channels.add_ai_voltage_chan(f"{DEVICE}/ai0")
    ai.timing.cfg_samp_clk_timing(FS, sample_mode=AcquisitionType.FINITE, samps_per_chan=20)
    ai.triggers.start_trigger.cfg_dig_edge_start_trig("PFI1")
    ai.triggers.start_trigger.retriggerable = True
    ai.start()
    for _ in range(3):
        do.write(True)
        assert len(ai.read(20, timeout=10.0)) == 20
        do.write(False)
    assert ai.in_stream.total_samp_per_chan_acquired == 60
    ai.stop()


def _reference_triggered(new_task, rate_Hz: float = FS):
    """(ai, do): a 100-sample record on ai0 with 30 pretrigger samples, cut by an edge on
    PFI8 that the DO task makes (held low until the test raises it)."""
    ai, do = new_task(), new_task()
    do.do_channels.add_do_chan(f"{DEVICE}/port2/line0")  # PFI8
    do.write(False)
    ai.ai_channels.add_ai_voltage_chan(f"{DEVICE}/ai0")
    ai.timing.cfg_samp_clk_timing(rate_Hz, sample_mode=AcquisitionType.FINITE,
                                  samps_per_chan=100)
    ai.triggers.reference_trigger.cfg_dig_edge_ref_trig("PFI8", pretrigger_samples=30)
    return ai, do


def test_reference_trigger_keeps_the_pretrigger_samples(new_task) -> None:
    ai, do = _reference_triggered(new_task)
    ai.start()
    time.sleep(0.01)  # the card ignores a reference trigger before its 30 pretrigger samples
    do.write(True)
    data = ai.read(READ_ALL_AVAILABLE, timeout=10.0)
    assert len(data) == 100  # 30 before the trigger, 70 after
    assert ai.is_task_done()
    ai.stop()


def test_a_reference_trigger_before_the_pretrigger_samples_is_ignored(new_task) -> None:
    """The edge at once after the start (before 30 samples at 10 kS/s, 3 ms): DAQmx ignores
    it, so the record never triggers and the read times out with what it has: nothing,
    -200284. (The virtual card had handed out pretrigger samples meanwhile and then failed
    with -200279 once the ring had moved on.)"""
    ai, do = _reference_triggered(new_task, 100.0)  # 30 pretrigger samples take 0.3 s
    ai.start()
    do.write(True)
    with pytest.raises(nidaqmx.DaqReadError) as err:
        ai.read(READ_ALL_AVAILABLE, timeout=0.5)
    assert err.value.error_code == -200284 and err.value.samps_per_chan_read == 0
    assert not ai.is_task_done()
    ai.stop()


def test_a_reference_trigger_after_the_first_block_cuts_the_record_there(new_task) -> None:
    """The edge comes after the card has already been read once while waiting (the usual
    case on a real bench): the record still holds 30 samples before it and 70 after. The
    virtual card had put the trigger `start` samples too late there, and failed the read
    with -200279 whenever the edge missed the first block."""
    ai, do = _reference_triggered(new_task)
    ai.start()
    time.sleep(0.02)  # 200 samples at 10 kS/s: more than the pretrigger and the record
    assert not ai.is_task_done()  # the card is brought up to now, without a trigger
    do.write(True)
    data = ai.read(READ_ALL_AVAILABLE, timeout=10.0)
    assert len(data) == 100
    assert ai.is_task_done()
    ai.stop()


def test_a_read_waiting_for_the_record_lets_another_call_make_the_trigger(new_task) -> None:
    """The edge comes from another thread while the read waits (a DO write, as a trigger
    from the bench would): the read must not hold the card meanwhile. It returns the whole
    record once it is complete, long before its timeout."""
    ai, do = _reference_triggered(new_task)
    ai.start()
    time.sleep(0.01)  # the pretrigger samples are in
    edge = threading.Timer(0.1, do.write, (True,))
    edge.start()
    t0 = time.monotonic()
    try:
        data = ai.read(READ_ALL_AVAILABLE, timeout=5.0)
    finally:
        edge.join()
    assert len(data) == 100 and time.monotonic() - t0 < 2.0
    ai.stop()


def test_polling_a_record_before_it_is_complete_reads_nothing_at_once(new_task) -> None:
    """With read_all_avail_samp, READ_ALL_AVAILABLE returns what can be read now: nothing
    before the record is complete (NI-DAQmx begins reading it only then), without waiting
    for the timeout and without an error."""
    ai, do = _reference_triggered(new_task)
    ai.in_stream.read_all_avail_samp = True
    ai.start()
    t0 = time.monotonic()
    assert len(ai.read(READ_ALL_AVAILABLE, timeout=2.0)) == 0
    assert time.monotonic() - t0 < 1.0
    time.sleep(0.01)
    do.write(True)
    time.sleep(0.05)  # 70 post-trigger samples at 10 kS/s take 7 ms
    assert len(ai.read(READ_ALL_AVAILABLE, timeout=2.0)) == 100
    ai.stop()


def test_analog_edge_start_trigger_fires_on_the_level_crossing(new_task) -> None:
    """ao0 drives ai0 (loopback): the acquisition starts where ai0 rises through 1 V."""
    ao, ai = new_task(), new_task()
    ao.ao_channels.add_ao_voltage_chan(f"{DEVICE}/ao0", min_val=0.0, max_val=5.0)
    ao.write(0.0)
    ai.ai_channels.add_ai_voltage_chan(f"{DEVICE}/ai0")
    ai.timing.cfg_samp_clk_timing(FS, sample_mode=AcquisitionType.FINITE, samps_per_chan=20)
    ai.triggers.start_trigger.cfg_anlg_edge_start_trig(f"{DEVICE}/ai0", Slope.RISING, 1.0)
    assert ai.triggers.start_trigger.trig_type == TriggerType.ANALOG_EDGE
    ai.start()
    with pytest.raises(DaqError) as err:  # ai0 = 0 V: below the level
        ai.read(20, timeout=0.05)
    assert _error(err) == DAQmxErrors.SAMPLES_NOT_YET_AVAILABLE
    ao.write(4.0)  # ai0 = 2 V
    data = ai.read(20, timeout=10.0)
    assert np.allclose(data, 2.0)
    ai.stop()


# -- digital lines and ports ------------------------------------------------------------------
def test_port_lines_read_back_what_a_do_task_drives(new_task) -> None:
    do, di = new_task(), new_task()
    do.do_channels.add_do_chan(f"{DEVICE}/port1", line_grouping=LineGrouping.CHAN_FOR_ALL_LINES)
    di.di_channels.add_di_chan(f"{DEVICE}/port1/line0:7", line_grouping=LineGrouping.CHAN_PER_LINE)
    di.di_channels.all.di_tristate = False  # read what the DO drives
    do.write(0x5A)
    assert di.read() == [bool((0x5A >> k) & 1) for k in range(8)]
    whole = new_task()
    whole.di_channels.add_di_chan(f"{DEVICE}/port1", line_grouping=LineGrouping.CHAN_FOR_ALL_LINES)
    whole.di_channels.all.di_tristate = False
    assert whole.read() == 0x5A
    with pytest.raises(DaqError) as err:  # the PXIe-6361 has three 8-line ports
        new_task().di_channels.add_di_chan(f"{DEVICE}/port3")
    assert _error(err) == DAQmxErrors.PHYSICAL_CHAN_DOES_NOT_EXIST


def test_undriven_lines_read_low(new_task) -> None:
    di = new_task()
    di.di_channels.add_di_chan(f"{DEVICE}/port2", line_grouping=LineGrouping.CHAN_FOR_ALL_LINES)
    assert di.read() == 0  # X Series lines have pull-downs


# -- the source wired to each pin -------------------------------------------------------------
def test_loopback_source_is_the_one_of_conftest() -> None:
    """Wiring check of the helper the tests above rely on (its values are its own)."""
    ao = np.array([[1.0, 2.0], [0.0, 0.0]])
    np.testing.assert_allclose(loopback(ao, (0, 3)), [[0.5, 1.0], [0.503, 1.003]])
