"""Counter channels on the virtual card: made with DAQmx's Create CI/CO functions, their
settings read back by nidaqmx's property names, and what they count and generate.

The oracle is NI's documented semantics: a pulse train of f Hz gives f·T edges in T seconds
(± 1 for the phase), a frequency measurement of an internal timebase reads its nominal
rate, an idle-high output's pulse is low-going, and the default terminals are the X Series'
default routing (ctr1 counts edges on PFI3). The card runs on a clock the tests set."""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence

import grpc
import nidaqmx
import numpy as np
import pytest
from nidaqmx.constants import (
    AcquisitionType,
    CountDirection,
    Edge,
    Level,
    SampleTimingType,
    UsageTypeCI,
    UsageTypeCO,
)
from nidaqmx.errors import DaqError
from nidaqmx.stream_writers import CounterWriter

from labrig.drivers.sim.daqmx.device import VirtualDevice
from labrig.drivers.sim.daqmx.server import serve
from tests.drivers.conftest_grpc import DEVICE, start_card


@pytest.fixture
def task() -> Iterator[nidaqmx.Task]:
    card = start_card()
    try:
        with (
            grpc.insecure_channel(card.address) as ch,
            nidaqmx.Task("c", grpc_options=nidaqmx.GrpcSessionOptions(ch, "c")) as t,
        ):
            yield t
    finally:
        card.server.stop(0)


def test_a_count_edges_channel_keeps_its_settings(task) -> None:
    chan = task.ci_channels.add_ci_count_edges_chan(
        f"{DEVICE}/ctr1",
        edge=Edge.FALLING,
        initial_count=7,
        count_direction=CountDirection.COUNT_DOWN,
    )
    assert chan.ci_meas_type == UsageTypeCI.COUNT_EDGES
    assert (chan.ci_count_edges_active_edge, chan.ci_count_edges_initial_cnt) == (Edge.FALLING, 7)
    assert chan.ci_count_edges_dir == CountDirection.COUNT_DOWN
    chan.ci_count_edges_initial_cnt = 9
    assert chan.ci_count_edges_initial_cnt == 9
    del chan.ci_count_edges_initial_cnt
    assert chan.ci_count_edges_initial_cnt == 7
    assert chan.ci_count_edges_term == f"/{DEVICE}/PFI3"  # X Series default: ctr1 source
    chan.ci_count_edges_term = "100kHzTimebase"
    assert chan.ci_count_edges_term == f"/{DEVICE}/100kHzTimebase"


def test_a_pulse_output_channel_and_the_counters_the_card_has(task) -> None:
    chan = task.co_channels.add_co_pulse_chan_freq(
        f"{DEVICE}/ctr0", idle_state=Level.HIGH, freq=250.0, duty_cycle=0.25
    )
    assert chan.co_output_type == UsageTypeCO.PULSE_FREQUENCY
    assert (chan.co_pulse_freq, chan.co_pulse_duty_cyc) == (250.0, 0.25)
    assert chan.co_pulse_idle_state == Level.HIGH
    with pytest.raises(DaqError) as err:
        task.co_channels.add_co_pulse_chan_freq(f"{DEVICE}/ctr4")
    assert err.value.error_code == -200170  # the PXIe-6361 has ctr0..ctr3


class Clock:
    """The card's time, set by the test."""

    def __init__(self) -> None:
        self.t_s = 100.0

    def __call__(self) -> float:
        return self.t_s


def _grounded(ao_V: np.ndarray, ai_pins: Sequence[int]) -> np.ndarray:
    """Every wired AI pin at 0 V (these tests read only the AO loopback channels)."""
    return np.zeros((len(ai_pins), ao_V.shape[1]))


@pytest.fixture
def clocked() -> Iterator[tuple[Clock, Callable[[], nidaqmx.Task]]]:
    """A card on a test-set clock, and a factory of tasks on it."""
    clock = Clock()
    device = VirtualDevice(DEVICE, _grounded, noise_V=0.0, clock=clock)
    server = serve(device, "127.0.0.1", 0)
    tasks: list[nidaqmx.Task] = []
    with grpc.insecure_channel(server.address) as ch:

        def make() -> nidaqmx.Task:
            name = f"t{len(tasks)}"
            tasks.append(nidaqmx.Task(name, grpc_options=nidaqmx.GrpcSessionOptions(ch, name)))
            return tasks[-1]

        try:
            yield clock, make
        finally:
            for t in tasks:
                t.close()
            server.stop(0)


def _pulse_train(make: Callable[[], nidaqmx.Task], **kwargs: object) -> nidaqmx.Task:
    co = make()
    co.co_channels.add_co_pulse_chan_freq(f"{DEVICE}/ctr0", **kwargs)  # type: ignore[arg-type]
    co.timing.cfg_implicit_timing(sample_mode=AcquisitionType.CONTINUOUS)
    co.start()
    return co


def _edge_counter(make: Callable[[], nidaqmx.Task], term: str, **kwargs: object) -> nidaqmx.Task:
    ci = make()
    chan = ci.ci_channels.add_ci_count_edges_chan(f"{DEVICE}/ctr1", **kwargs)  # type: ignore[arg-type]
    chan.ci_count_edges_term = term
    ci.start()
    return ci


def test_a_pulse_train_counted_for_t_seconds_gives_f_times_t_edges(clocked) -> None:
    clock, make = clocked
    co = _pulse_train(make, freq=1000.0, duty_cycle=0.25)
    clock.t_s += 0.0123  # the counter starts at an arbitrary phase of the train
    ci = _edge_counter(make, "Ctr0InternalOutput")
    seen = []
    for _ in range(4):
        clock.t_s += 0.5
        seen.append(ci.read())
    assert [abs(n - 500 * (k + 1)) <= 1 for k, n in enumerate(seen)] == [True] * 4
    co.stop()  # a stopped output has no more edges
    clock.t_s += 1.0
    assert abs(ci.read() - 2000) <= 1


def test_counting_down_from_the_initial_count_on_a_timebase(clocked) -> None:
    clock, make = clocked
    ci = _edge_counter(
        make, "100kHzTimebase", initial_count=5000, count_direction=CountDirection.COUNT_DOWN
    )
    assert ci.read() == 5000
    clock.t_s += 0.01
    assert abs(ci.read() - (5000 - 1000)) <= 1


def test_an_undriven_terminal_has_no_edges_and_no_frequency(clocked) -> None:
    clock, make = clocked
    ci = make()
    ci.ci_channels.add_ci_count_edges_chan(f"{DEVICE}/ctr1", initial_count=3)
    ci.start()
    clock.t_s += 1.0
    assert ci.read() == 3  # nothing drives PFI3 on the virtual bench
    f = make()
    f.ci_channels.add_ci_freq_chan(f"{DEVICE}/ctr2")
    with pytest.raises(DaqError) as err:
        f.read()
    assert err.value.error_code == -200284


def test_frequency_and_period_of_the_100_khz_timebase(clocked) -> None:
    _clock, make = clocked
    f = make()
    f.ci_channels.add_ci_freq_chan(f"{DEVICE}/ctr1").ci_freq_term = "100kHzTimebase"
    assert f.read() == pytest.approx(100e3, abs=1e-6)
    p = make()
    p.ci_channels.add_ci_period_chan(f"{DEVICE}/ctr2").ci_period_term = "100kHzTimebase"
    assert p.read() == pytest.approx(1e-5, abs=1e-12)


def test_an_idle_high_output_pulses_low_for_its_duty_cycle(clocked) -> None:
    _clock, make = clocked
    _pulse_train(make, freq=1000.0, duty_cycle=0.25, idle_state=Level.HIGH)
    ci = make()
    ci.ci_channels.add_ci_pulse_chan_time(
        f"{DEVICE}/ctr1"
    ).ci_pulse_time_term = "Ctr0InternalOutput"
    got = ci.read()
    assert (got.high_time, got.low_time) == pytest.approx((0.75e-3, 0.25e-3), abs=1e-12)


def test_a_write_changes_the_running_pulse_and_its_readback(clocked) -> None:
    _clock, make = clocked
    co = _pulse_train(make, freq=1000.0, duty_cycle=0.5)
    CounterWriter(co.out_stream).write_one_sample_pulse_frequency(2500.0, 0.2)
    assert (co.co_channels[0].co_pulse_freq, co.co_channels[0].co_pulse_duty_cyc) == (2500.0, 0.2)
    ci = make()
    chan = ci.ci_channels.add_ci_pulse_chan_freq(f"{DEVICE}/ctr1")
    chan.ci_pulse_freq_term = "Ctr0InternalOutput"
    got = ci.read()
    assert (got.freq, got.duty_cycle) == pytest.approx((2500.0, 0.2), abs=1e-9)


def test_pulse_ticks_of_a_ticks_output_on_the_100_mhz_timebase(clocked) -> None:
    _clock, make = clocked
    co = make()
    co.co_channels.add_co_pulse_chan_ticks(
        f"{DEVICE}/ctr0", "100MHzTimebase", low_ticks=700, high_ticks=300
    )
    co.timing.cfg_implicit_timing(sample_mode=AcquisitionType.CONTINUOUS)
    co.start()
    ci = make()
    ci.ci_channels.add_ci_pulse_chan_ticks(
        f"{DEVICE}/ctr1"
    ).ci_pulse_ticks_term = "Ctr0InternalOutput"
    got = ci.read()
    assert (got.high_tick, got.low_tick) == (300, 700)


def test_a_counter_output_clocks_ao_and_ai(clocked) -> None:
    """NI's synchronised-waveform wiring: AO updates on the rising edge of Ctr0's pulse, AI
    samples on its falling edge, so AI sample k reads AO sample k of the ramp."""
    clock, make = clocked
    n, rate = 50, 1000.0
    co = make()
    co.co_channels.add_co_pulse_chan_freq(f"{DEVICE}/ctr0", freq=rate)
    co.timing.cfg_implicit_timing(samps_per_chan=n)
    term = f"/{DEVICE}/Ctr0InternalOutput"
    ao, ai = make(), make()
    ao.ao_channels.add_ao_voltage_chan(f"{DEVICE}/ao0", min_val=-5.0, max_val=5.0)
    ao.timing.cfg_samp_clk_timing(rate, source=term, active_edge=Edge.RISING, samps_per_chan=n)
    ai.ai_channels.add_ai_voltage_chan(f"{DEVICE}/_ao0_vs_aognd", min_val=-5.0, max_val=5.0)
    ai.timing.cfg_samp_clk_timing(rate, source=term, active_edge=Edge.FALLING, samps_per_chan=n)
    ramp = [-4.0 + 8.0 * k / (n - 1) for k in range(n)]
    ao.write(ramp)
    ai.start()
    ao.start()
    clock.t_s += 1.0
    assert ai.in_stream.avail_samp_per_chan == 0  # no clock until the counter generates
    co.start()
    clock.t_s += n / rate + 0.01
    assert ai.read(number_of_samples_per_channel=n) == pytest.approx(ramp, abs=1e-3)


def test_a_finite_train_has_its_pulses_and_is_done_after_them(clocked) -> None:
    """Implicit finite timing: samps_per_chan pulses, then the line rests; no timing at all:
    one pulse (NI: a CO task without timing generates a single pulse)."""
    clock, make = clocked
    co = make()
    co.co_channels.add_co_pulse_chan_freq(f"{DEVICE}/ctr0", freq=1000.0)
    co.timing.cfg_implicit_timing(samps_per_chan=25)
    ci = _edge_counter(make, "Ctr0InternalOutput")
    co.start()
    clock.t_s += 0.010
    assert abs(ci.read() - 10) <= 1 and not co.is_task_done()
    clock.t_s += 1.0
    assert ci.read() == 25 and co.is_task_done()
    co.stop()
    co.timing.samp_timing_type = SampleTimingType.ON_DEMAND
    co.start()
    clock.t_s += 1.0
    assert ci.read() == 26 and co.is_task_done()


def test_edges_a_do_line_really_had_on_its_pfi_pin(clocked) -> None:
    """PFI3 is port1/line3: the edges counted are the DO writes' level changes since the
    counter started (an undriven PFI pin rests low)."""
    clock, make = clocked
    do = make()
    do.do_channels.add_do_chan(f"{DEVICE}/port1/line3")
    do.write(True)  # before the counter starts: not counted
    clock.t_s += 0.1
    ci = make()
    ci.ci_channels.add_ci_count_edges_chan(f"{DEVICE}/ctr1")  # default source: PFI3
    ci.start()
    for level in (False, True, False, True, True, False, True):
        clock.t_s += 0.1
        do.write(level)
    assert ci.read() == 3  # rising edges: F→T three times
