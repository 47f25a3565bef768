"""The virtual card's watchdog timer, driven by NI's nidaqmx client, against what NI-DAQmx
specifies (DAQmx Help, "Watchdog Timers"; X Series manual; docs/hardware.md §1.3): expiration
states, the expired flag, reset and clear, the expiration trigger, WatchdogExpiredEvent, and
the virtual amplifier's interlock wired to a guarded line.

The card runs on a `ManualClock` the test moves (tests/drivers/served_card.py): a timeout is
a number of seconds the test lets pass, not a sleep a loaded machine can stretch into an
expiry nobody asked for.
"""

from __future__ import annotations

from collections.abc import Iterator

import grpc
import nidaqmx
import numpy as np
import pytest
from nidaqmx.constants import AcquisitionType, Edge, Level, TriggerType
from nidaqmx.errors import DaqError
from nidaqmx.system.watchdog import DOExpirationState, WatchdogTask

from labrig.drivers.sim import plant as plant_mod
from labrig.drivers.sim.daqmx import PlantSource, VirtualDevice, serve
from tests.drivers.conftest_grpc import DEVICE
from tests.drivers.served_card import ManualClock

FS = 20_000.0
LINE = f"{DEVICE}/port0/line0"


class Card:
    def __init__(self, device: VirtualDevice, channel: grpc.Channel) -> None:
        self.device, self.channel = device, channel
        self.clock: ManualClock = device.clock  # type: ignore[assignment]

    def wait(self, seconds: float) -> None:
        """Let `seconds` of the card's time pass."""
        self.clock.now_s += seconds

    def options(self, name: str) -> nidaqmx.GrpcSessionOptions:
        return nidaqmx.GrpcSessionOptions(self.channel, name)

    def task(self, name: str) -> nidaqmx.Task:
        return nidaqmx.Task(name, grpc_options=self.options(name))

    def watchdog(self, timeout_s: float, name: str = "wd") -> WatchdogTask:
        return WatchdogTask(DEVICE, name, timeout_s, grpc_options=self.options(name))


def _serve(device: VirtualDevice) -> Iterator[Card]:
    with serve(device, port=0) as server, grpc.insecure_channel(server.address) as ch:
        yield Card(device, ch)


@pytest.fixture
def card() -> Iterator[Card]:
    yield from _serve(VirtualDevice(DEVICE, noise_V=0.0, clock=ManualClock(100.0)))


def test_an_unrefreshed_watchdog_drives_its_lines_to_their_expiration_states(card) -> None:
    """Oracle: NI's semantics. Until the timeout the DO task's levels hold; after it, the
    lines take their expiration states (low, high, tristate), `expired` is True, a write to
    a locked line is -200678, a timer reset -200644; clearing the expiration unlocks."""
    lines = f"{DEVICE}/port0/line0:2"
    with card.watchdog(0.2) as wd, card.task("do") as do:
        wd.cfg_watchdog_do_expir_states(
            [
                DOExpirationState(f"{DEVICE}/port0/line0", Level.LOW),
                DOExpirationState(f"{DEVICE}/port0/line1", Level.HIGH),
                DOExpirationState(f"{DEVICE}/port0/line2", Level.TRISTATE),
            ]
        )
        do.do_channels.add_do_chan(
            lines, line_grouping=nidaqmx.constants.LineGrouping.CHAN_PER_LINE
        )
        wd.start()
        do.write([True, False, True])
        for _ in range(3):  # refreshed: it never expires
            card.wait(0.05)
            wd.reset_timer()
        card.wait(0.199)
        assert not wd.expired  # 0.199 s after the last refresh: not yet
        card.wait(0.002)
        assert wd.expired
        dev = card.device
        assert [int(dev.line_out[0, k]) for k in (0, 1)] == [0, 1]
        assert not dev.line_driven[0, 2]  # tristated: the line no longer drives
        with pytest.raises(DaqError) as err:
            do.write([True, False, True])
        assert err.value.error_code == -200678
        with pytest.raises(DaqError) as err:
            wd.reset_timer()
        assert err.value.error_code == -200644
        wd.clear_expiration()
        assert not wd.expired
        do.write([True, True, True])
        assert int(dev.line_out[0, 0]) == 1


def test_expiry_takes_effect_at_its_own_time_however_late_the_next_call(card) -> None:
    """The card is lazy (it works when a call comes), but the expiry is time-stamped: a
    rising edge on WatchdogExpiredEvent at last refresh + timeout, whenever it is noticed."""
    with card.watchdog(0.1) as wd:
        wd.cfg_watchdog_do_expir_states([DOExpirationState(LINE, Level.LOW)])
        wd.start()
        t_start = card.clock.now_s
        card.wait(0.4)  # nothing calls the card meanwhile
        assert wd.expired
        (t_expired,) = card.device.watchdog_events
        assert t_expired - t_start == pytest.approx(0.1, abs=1e-9)


def test_expired_is_readable_only_while_the_task_runs(card) -> None:
    with card.watchdog(0.5) as wd:
        with pytest.raises(DaqError) as err:
            _ = wd.expired
        assert err.value.error_code == -200983
        wd.start()
        assert wd.expired is False


def test_timeout_bounds_and_properties(card) -> None:
    """0, negative or beyond the X Series range is -200668; the properties NI's own
    watchdog tests read have NI's defaults (edge rising, source ''), and resetting the
    timeout restores NI's 10 s (-1, never expiring on its own, is held by the
    expiration-trigger test)."""
    for bad in (0.0, -2.0, 40.0):
        with pytest.raises(DaqError) as err:
            card.watchdog(bad, name=f"bad{bad}")
        assert err.value.error_code == -200668
    with card.watchdog(-1) as wd:
        wd.cfg_watchdog_do_expir_states([DOExpirationState(LINE, Level.TRISTATE)])
        assert wd.timeout == -1
        assert wd.expir_trig_dig_edge_edge == Edge.RISING
        assert wd.expir_trig_dig_edge_src == ""
        assert wd.expiration_states[LINE].do_state == Level.TRISTATE
        wd.timeout = 2
        assert wd.timeout == 2
        del wd.timeout
        assert wd.timeout == 10
        wd.start()  # NI's default timeout again: 10 s
        card.wait(9.99)
        assert not wd.expired
        card.wait(0.02)
        assert wd.expired


def test_the_expiration_trigger_expires_it_on_a_pfi_edge(card) -> None:
    """Expiration trigger: a digital edge on PFI0 (port1/line0) expires a timer that would
    never expire on its own."""
    with card.watchdog(-1) as wd, card.task("pfi") as pfi:
        wd.cfg_watchdog_do_expir_states([DOExpirationState(LINE, Level.LOW)])
        wd.expir_trig_trig_type = TriggerType.DIGITAL_EDGE
        wd.expir_trig_dig_edge_src = "PFI0"
        pfi.do_channels.add_do_chan(f"{DEVICE}/port1/line0")
        pfi.write(False)
        wd.start()
        card.wait(3600.0)
        assert not wd.expired
        pfi.write(True)
        assert wd.expired


def test_watchdog_expired_event_starts_a_triggered_acquisition(card) -> None:
    """WatchdogExpiredEvent as a digital start trigger: an AI task armed on it acquires once
    the watchdog expires (its samples then exist), and not before."""
    with card.watchdog(0.1) as wd, card.task("ai") as ai:
        wd.cfg_watchdog_do_expir_states([DOExpirationState(LINE, Level.LOW)])
        ai.ai_channels.add_ai_voltage_chan(f"{DEVICE}/ai0")
        ai.timing.cfg_samp_clk_timing(1000.0, sample_mode=AcquisitionType.FINITE, samps_per_chan=10)
        ai.triggers.start_trigger.cfg_dig_edge_start_trig(f"/{DEVICE}/WatchdogExpiredEvent")
        ai.start()
        wd.start()
        card.wait(0.099)
        assert not wd.expired
        assert ai.in_stream.avail_samp_per_chan == 0  # armed, not triggered
        card.wait(0.001 + 10 / 1000.0)  # the expiry, then ten sample periods
        assert len(ai.read(10, timeout=0.0)) == 10
        assert wd.expired


def test_the_virtual_amplifier_honours_the_guarded_interlock_line() -> None:
    """End to end on the plant: with the amplifier's interlock on port0/line0, the HV is
    there while the DO drives the line high and a refreshed watchdog guards it; when the
    refreshes stop, the HV falls below 50 V within the timeout plus the discharge (the film
    at the 20 mA current limit: C·V/I, under a millisecond for 100 V on tens of nF)."""
    from labrig.models import load_actuator

    cfg = plant_mod.PlantConfig()
    plant = plant_mod.Plant(cfg, load_actuator(), FS)
    source = PlantSource(plant, {"ai1": "hv_monitor"}, interlock_line=(0, 0))
    timeout_s = 0.5
    for c in _serve(VirtualDevice(DEVICE, source, noise_V=0.0, clock=ManualClock(100.0))):
        with (
            c.watchdog(timeout_s) as wd,
            c.task("en") as en,
            c.task("ao") as ao,
            c.task("ai") as ai,
        ):
            wd.cfg_watchdog_do_expir_states([DOExpirationState(LINE, Level.LOW)])
            en.do_channels.add_do_chan(LINE)
            ao.ao_channels.add_ao_voltage_chan(f"{DEVICE}/ao0", min_val=0.0, max_val=2.5)
            ai.ai_channels.add_ai_voltage_chan(f"{DEVICE}/ai1")
            ai.timing.cfg_samp_clk_timing(FS, sample_mode=AcquisitionType.CONTINUOUS)
            ai.in_stream.input_buf_size = 40_000
            ao.write(0.05)  # 100 V behind the ×2000 amplifier
            ai.start()  # the line is undriven: the interlock is open, no HV
            c.wait(400 / FS)
            off = np.array(ai.read(400, timeout=0.0)) * 2000
            wd.start()
            en.write(True)
            for _ in range(4):
                c.wait(400 / FS)
                on = np.array(ai.read(400, timeout=0.0)) * 2000
                wd.reset_timer()
            c.wait(timeout_s + 0.2)
            after = np.array(ai.read(nidaqmx.constants.READ_ALL_AVAILABLE)) * 2000
            assert wd.expired
            timer = c.device.task("wd").watchdog
            fed_at, expired_at = timer.fed_at, timer.expired_at
            t0, first = c.device.task("ai").t0, c.device.task("ai").read_pos - len(after)
    assert np.max(np.abs(off)) < 10.0  # the amplifier's output noise (~1 V rms) only
    assert np.mean(on[-100:]) == pytest.approx(100.0, rel=0.02)
    below = np.flatnonzero(after < 50.0)
    assert below.size and np.all(after[below[0] :] < 50.0)
    discharge_s = 100.0 * 25e-9 / cfg.amplifier.spec.current_peak_A
    assert expired_at - fed_at == pytest.approx(timeout_s, abs=1e-9)
    # the fall, in the AI clock's time, after the expiry: the amplifier's discharge only
    fall_s = t0 + (first + below[0]) / FS
    # (the card converts up to the expiry's sample, so the first low sample may be one
    # sample period early)
    assert -1 / FS <= fall_s - expired_at <= discharge_s + 2 / FS


def test_sim_server_refuses_an_interlock_line_the_card_lacks(capsys) -> None:
    from labrig.commands.sim_server import main

    with pytest.raises(SystemExit) as exit_info:
        main(["--interlock-line", "port9/line0", "--port", "0"])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err.strip()
    assert "--interlock-line" in err and "ports 0..2" in err and "\n" not in err
