"""Counter channels on the virtual card: made with DAQmx's Create CI/CO functions, their
settings read back by nidaqmx's property names; the counting itself is not emulated and
says so (−200452) instead of returning numbers."""

from __future__ import annotations

from collections.abc import Iterator

import grpc
import nidaqmx
import pytest
from nidaqmx.constants import CountDirection, Edge, Level, UsageTypeCI, UsageTypeCO
from nidaqmx.errors import DaqError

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


def test_a_count_edges_channel_keeps_its_settings_and_refuses_to_run(task) -> None:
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
    with pytest.raises(DaqError) as err:
        task.start()
    assert err.value.error_code == -200452 and "do not count" in str(err.value)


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
