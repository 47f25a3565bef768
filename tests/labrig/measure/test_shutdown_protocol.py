"""The shutdown protocol (labrig/measure/shutdown.py), step by step, against a scripted card.

The virtual bench's tests (test_shutdown.py) show the path works with the plant; these
show each rule of the module's docstring on its own, with a card double whose monitors read
what the test says and which records every call in order, so that every expected value
comes from the bench file (`dc_ramp_V_per_s`, the current limit, the gain) or from the
protocol itself (0 V at the end, the last reading before the 0 V write), never from the
code under test:

- on demand, each software-timed step lowers the output by `dc_ramp_V_per_s` × the time the
  card holds it, from the HV the monitor reads (else the last command), down to exactly
  0 V; then the safe state's 0 V write;
- a current beyond `current_limit_A` with the drive's polarity drops at once; one against
  it (the film discharging) or exactly at the limit does not;
- an emergency stop, a refused step (the latch), a DAQ that stops answering: each ends the
  ramp at once with its own `Ending`;
- the streamed ramp's ending reports its length on the sample clock and the last sample
  read before the 0 V write.
"""

from __future__ import annotations

import dataclasses
import logging
import math
from collections.abc import Callable

import numpy as np
import pytest

from labrig.bench.config import BenchConfig
from labrig.bench.instruments import Bench
from labrig.bench.safety import GuardViolation, MonitorMismatch
from labrig.drivers.daq import AoChannel, DaqBase, DaqFault, DaqStateError
from labrig.measure.acquisition import Block
from labrig.measure.shutdown import ON_DEMAND_STEP_S, Shutdown, shut_down
from tests.labrig.fast_bench import fast_config


class ScriptedCard(DaqBase):
    """A card whose stream has failed: on demand it records every call in order as
    ("open",), ("write", HV per AO0, *other AO volts), ("hold", s) and ("read",), and its
    HV monitor reads `hv_reading_V` until the first write, then what was written (an
    amplifier that follows its input within one step); its current monitor reads
    `current_A(n)` at the n-th read (0 A by default).

    Failures, each a `DaqFault` as the NI driver raises it: `fail_open`; `fail_read`
    (every on-demand read); `fail_write_at` (the n-th write and every one after it, 0-based);
    `fail_hold_at` (the n-th hold)."""

    def __init__(
        self,
        config: BenchConfig,
        hv_reading_V: float = 1234.5,
        current_A: Callable[[int], float] = lambda n: 0.0,
        *,
        fail_open: bool = False,
        fail_read: bool = False,
        fail_write_at: int | None = None,
        fail_hold_at: int | None = None,
    ) -> None:
        super().__init__()
        self.bench_config = config
        self.hv_V = hv_reading_V
        self.current_A = current_A
        self.fail_open = fail_open
        self.fail_read = fail_read
        self.fail_write_at = fail_write_at
        self.fail_hold_at = fail_hold_at
        self.calls: list[tuple] = []
        self.reads = 0
        self.on_hold: Callable[[int], None] = lambda n: None  # "another thread", mid-hold

    @property
    def writes(self) -> list[float]:
        """Every on-demand AO0 value, as HV (× the amplifier's gain from the bench file)."""
        return [c[1] for c in self.calls if c[0] == "write"]

    @property
    def holds(self) -> list[float]:
        return [c[1] for c in self.calls if c[0] == "hold"]

    def _do_configure(self, config) -> None: ...
    def _do_write(self, block) -> None: ...
    def _do_start(self) -> None: ...
    def _do_read(self, out, timeout_s) -> int:
        return out.shape[1]

    def _do_stop(self) -> None: ...
    def _do_close(self) -> None: ...

    def _do_open_on_demand(self, config) -> None:
        self.calls.append(("open",))
        if self.fail_open:
            raise DaqFault("Device identifier is invalid", -200220)

    def _do_write_now(self, values) -> None:
        n = len(self.writes)
        gain = self.bench_config.amplifier.spec.gain_V_per_V
        self.calls.append(("write", float(values[0]) * gain, *map(float, values[1:])))
        if self.fail_write_at is not None and n >= self.fail_write_at:
            raise DaqFault("the device was removed", -88705)
        self.hv_V = float(values[0]) * gain

    def _do_read_now(self, config) -> np.ndarray:
        self.calls.append(("read",))
        if self.fail_read:
            raise DaqFault("on-demand AI not supported", -200077)
        amp = self.bench_config.amplifier
        raw = np.zeros(len(config.ai))
        raw[config.ai_index("hv_monitor")] = amp.monitor_for_hv(self.hv_V)
        raw[config.ai_index("current_monitor")] = amp.monitor_for_current(
            self.current_A(self.reads)
        )
        self.reads += 1
        return raw

    def _do_hold(self, seconds: float) -> None:
        n = len(self.holds)
        self.calls.append(("hold", seconds))
        if self.fail_hold_at is not None and n == self.fail_hold_at:
            raise DaqStateError("the task was aborted")
        self.on_hold(n)


@dataclasses.dataclass
class Drive:
    dc_V: float
    ac_V: float


class Run:
    """An acquisition as the shutdown path sees it: its drive's level, whether it streams
    and failed, the newest block read, and (for the streamed ramp) a scripted
    `ramp_to_zero` that passes `blocks` to its sink and returns `samples`, or raises."""

    def __init__(
        self,
        dc_V: float = 1000.0,
        ac_V: float = 200.0,
        *,
        running: bool = True,
        failed: bool = True,
        last: tuple[float, float] | None = (1180.0, 1175.0),
        blocks: list[Block] | None = None,
        samples: int = 0,
        raises: BaseException | None = None,
    ) -> None:
        self.drive = Drive(dc_V, ac_V)
        self.running = running
        self.stream_failed = failed
        self.last_block = None if last is None else block(*last)
        self.blocks = blocks or []
        self.samples = samples
        self.raises = raises
        self.ramped = 0  # calls of ramp_to_zero

    def ramp_to_zero(self, on_block) -> int:
        self.ramped += 1
        for b in self.blocks:
            self.last_block = b
            on_block(b)
        if self.raises is not None:
            raise self.raises
        return self.samples


def block(drive_V: float, hv_V: float, n: int = 4, start: int = 0) -> Block:
    """A read block whose last sample commands `drive_V` and reads `hv_V` back."""
    drive = np.linspace(drive_V + 30.0, drive_V, n)
    hv = np.linspace(hv_V + 30.0, hv_V, n)
    zeros = np.zeros(n)
    return Block(start, drive, hv, zeros, zeros, np.ones(n, dtype=bool))


@pytest.fixture
def config(tmp_path) -> BenchConfig:
    return fast_config(tmp_path)


def make_bench(config: BenchConfig, card: ScriptedCard) -> Bench:
    bench = Bench(config, card, None)
    card.configure(config.daq)
    return bench


def rate(config: BenchConfig) -> float:
    return config.limits.dc_ramp_V_per_s


def expected_steps(start_V: float, step_V: float) -> list[float]:
    """The on-demand ramp by its definition: down by one step at a time, never below 0 V,
    ending exactly at 0 V."""
    out, now = [], start_V
    while now > 0.0:
        now = max(0.0, now - step_V)
        out.append(now)
    return out


def logged(caplog) -> list[str]:
    """What the shutdown path logged (the log is where a lab user reads why)."""
    return [r.getMessage() for r in caplog.records if r.name == "labrig.measure.shutdown"]


@pytest.fixture(autouse=True)
def _log_info(caplog):
    caplog.set_level(logging.INFO, logger="labrig.measure.shutdown")


def ramp_ends(down: Shutdown, how: str, via: str) -> None:
    assert (down.ending.how, down.ending.via) == (how, via), down


def numbers_are(down: Shutdown, from_hv_V: float, commanded_V: float, monitor_V: float) -> None:
    """A drop's record: the level the shutdown began from, no ramp time, and the command
    and monitor just before the 0 V write (NaN: unreadable)."""
    e = down.ending
    assert e.from_hv_V == pytest.approx(from_hv_V) and e.ramp_s == 0.0
    assert e.commanded_hv_V == pytest.approx(commanded_V)
    assert e.monitor_hv_V == pytest.approx(monitor_V, nan_ok=True)


# -- the on-demand ramp ----------------------------------------------------------------


def test_on_demand_each_step_falls_at_the_configured_rate_to_exactly_0_V(config) -> None:
    """From the monitor's 1234.5 V: every step lowers the output by the bench file's
    dc_ramp_V_per_s × the time the card held the step before it, sample by sample, the
    last step lands on 0 V exactly (not 14.5 V, not below), and the safe state's 0 V write
    follows; the ending states the measured start, the time held, and 0 V commanded."""
    card = ScriptedCard(config, hv_reading_V=1234.5)
    bench = make_bench(config, card)
    acq = Run()
    down = shut_down(bench, acq)
    ramp_ends(down, "ramped", "on-demand")
    assert down.problem is None
    assert rate(config) == 2000.0  # the shipped bench file's ramp rate
    step_V = rate(config) * ON_DEMAND_STEP_S
    assert step_V == pytest.approx(20.0)
    ramp = card.writes[:-1]
    assert ramp == pytest.approx(expected_steps(1234.5, step_V), abs=1e-9)
    assert len(ramp) == 62 and ramp[-1] == 0.0 and ramp[-2] == pytest.approx(14.5)
    assert card.writes[-1] == 0.0  # the safe state's 0 V write
    # sample by sample: each fall is the rate times the hold that came before it
    levels = [1234.5, *ramp]
    holds = card.holds
    assert len(holds) == len(ramp)
    for k in range(len(ramp) - 1):
        assert levels[k] - levels[k + 1] == pytest.approx(rate(config) * holds[k])
    assert levels[-2] - levels[-1] <= rate(config) * holds[-1]  # the last one is shorter
    assert all(h == ON_DEMAND_STEP_S for h in holds)
    e = down.ending
    assert e.from_hv_V == pytest.approx(1234.5)
    assert e.ramp_s == pytest.approx(62 * ON_DEMAND_STEP_S)
    assert e.rate_V_per_s <= rate(config) * (1 + 1e-9)
    assert e.commanded_hv_V == 0.0 and e.monitor_hv_V == pytest.approx(0.0, abs=1e-9)
    assert acq.running is False
    assert bench.guard.last_hv_V == 0.0  # the next run starts from 0 V


def test_on_demand_the_calls_come_in_the_protocols_order(config) -> None:
    """Open the card on demand, read where the output is, then for each step: write it,
    hold it one step interval, read the monitors; then the 0 V write, nothing after."""
    card = ScriptedCard(config, hv_reading_V=50.0)
    shut_down(make_bench(config, card), Run())
    step = ("hold", ON_DEMAND_STEP_S)
    assert card.calls == [
        ("open",),
        ("read",),
        ("write", pytest.approx(30.0)),
        step,
        ("read",),
        ("write", pytest.approx(10.0)),
        step,
        ("read",),
        ("write", 0.0),
        step,
        ("read",),
        ("write", 0.0),  # the safe state's
    ]


def test_on_demand_every_other_ao_channel_is_held_at_0_V(config) -> None:
    """On a card with a second AO channel, each on-demand step sets the drive's channel
    and writes 0 V to every other one (one value per channel, as the DAQ requires)."""
    aux = AoChannel("aux", f"{config.daq.device}/ao1", 0.0, 10.0)
    two = dataclasses.replace(config, daq=dataclasses.replace(config.daq, ao=(*config.daq.ao, aux)))
    card = ScriptedCard(two, hv_reading_V=45.0)
    down = shut_down(make_bench(two, card), Run())
    ramp_ends(down, "ramped", "on-demand")
    writes = [c for c in card.calls if c[0] == "write"]
    assert [w[1] for w in writes] == pytest.approx([25.0, 5.0, 0.0, 0.0])
    assert all(w[2:] == (0.0,) for w in writes)


def test_on_demand_starts_from_the_last_command_when_the_monitor_cannot_be_read(
    config, caplog
) -> None:
    """A card that cannot read on demand: the ramp starts from the last command (not from
    0 V, which would be a step), reads nothing more, and says the monitor was unreadable."""
    card = ScriptedCard(config, fail_read=True)
    acq = Run(last=(130.0, 125.0))
    down = shut_down(make_bench(config, card), acq)
    ramp_ends(down, "ramped", "on-demand")
    assert card.writes == pytest.approx([*expected_steps(130.0, 20.0), 0.0])
    assert card.calls.count(("read",)) == 1  # tried once, not at every step
    assert down.ending.from_hv_V == pytest.approx(130.0)
    assert math.isnan(down.ending.monitor_hv_V)
    assert logged(caplog) == [
        "no on-demand monitor reading: on-demand AI not supported (DAQ error -200077)"
    ]


def test_on_demand_starts_from_the_last_command_when_the_monitor_reads_nan(config) -> None:
    """A NaN HV reading is no level to start from: the last command is; the readings at
    the steps that follow still count."""
    card = ScriptedCard(config, hv_reading_V=math.nan)
    down = shut_down(make_bench(config, card), Run(last=(70.0, 71.0)))
    ramp_ends(down, "ramped", "on-demand")
    assert card.writes == pytest.approx([50.0, 30.0, 10.0, 0.0, 0.0])
    assert down.ending.from_hv_V == pytest.approx(70.0)
    assert card.calls.count(("read",)) == 5
    assert down.ending.monitor_hv_V == pytest.approx(0.0, abs=1e-9)


def test_on_demand_with_no_block_ever_read_starts_from_0_V(config) -> None:
    """A run that was stopped before its first read and the monitor unreadable: nothing is
    known above 0 V, so nothing is stepped; the 0 V write still happens."""
    card = ScriptedCard(config, fail_read=True)
    down = shut_down(make_bench(config, card), Run(running=False, failed=True, last=None))
    ramp_ends(down, "ramped", "on-demand")
    assert card.writes == [0.0]
    assert (down.ending.from_hv_V, down.ending.ramp_s, down.ending.commanded_hv_V) == (0, 0, 0)


def test_on_demand_a_negative_reading_at_0_V_starts_at_0_V(config) -> None:
    """Monitor noise around 0 V (−3 V on a unipolar bench) is no level to ramp from."""
    card = ScriptedCard(config, hv_reading_V=-3.0)
    down = shut_down(make_bench(config, card), Run())
    ramp_ends(down, "ramped", "on-demand")
    assert card.writes == [0.0] and down.ending.from_hv_V == 0.0
    assert down.ending.monitor_hv_V == pytest.approx(-3.0)


def test_on_demand_a_reading_above_the_limit_starts_at_the_limit(config) -> None:
    """A glitched monitor (9 kV on a 5 kV bench) never makes the ramp command more than
    the guard's limit: the first step is one step below it."""
    card = ScriptedCard(config, hv_reading_V=9000.0)
    bench = make_bench(config, card)
    top = bench.guard.max_hv_V
    assert top <= config.limits.max_hv_V < 9000.0
    down = shut_down(bench, Run())
    ramp_ends(down, "ramped", "on-demand")
    assert down.ending.from_hv_V == pytest.approx(top)
    assert card.writes[0] == pytest.approx(top - 20.0)
    assert max(card.writes) < top


def test_a_stopped_run_that_streamed_is_ramped_on_demand(config) -> None:
    """A run no longer streaming (stopped, not failed) but with blocks read: the output may
    still be up, so it is ramped on demand from what the monitor reads."""
    card = ScriptedCard(config, hv_reading_V=40.0)
    down = shut_down(make_bench(config, card), Run(running=False, failed=False))
    ramp_ends(down, "ramped", "on-demand")
    assert card.writes == pytest.approx([20.0, 0.0, 0.0])


# -- the monitors during the on-demand ramp --------------------------------------------


def test_on_demand_an_overcurrent_with_the_drive_polarity_drops_at_once(config) -> None:
    """25 mA sourced into the film (breakdown) at the third step's reading: no further
    step, 0 V at once, and the ending names the level and the reading it dropped from."""
    limit = config.monitor_check.current_limit_A
    assert limit == pytest.approx(0.018)
    card = ScriptedCard(config, hv_reading_V=500.0, current_A=lambda n: 0.025 if n == 3 else 0)
    down = shut_down(make_bench(config, card), Run())
    ramp_ends(down, "dropped: overcurrent", "none")
    assert card.writes == pytest.approx([480.0, 460.0, 440.0, 0.0])
    assert down.problem == "overcurrent during the ramp-down: 25.00 mA exceeds 18.00 mA"
    e = down.ending
    assert e.from_hv_V == pytest.approx(500.0) and e.ramp_s == 0.0
    assert e.commanded_hv_V == pytest.approx(440.0) and e.monitor_hv_V == pytest.approx(440.0)


def test_on_demand_an_overcurrent_against_the_polarity_is_a_discharge_not_a_breakdown(
    config,
) -> None:
    """−25 mA on a positive drive, at the readings of the first three steps, is the film's
    charge flowing back out (an interlock that opened): the ramp goes on to 0 V
    (film_discharging's rule), it is not dropped."""
    card = ScriptedCard(
        config, hv_reading_V=100.0, current_A=lambda n: -0.025 if 1 <= n <= 3 else 0.0
    )
    down = shut_down(make_bench(config, card), Run())
    ramp_ends(down, "ramped", "on-demand")
    assert card.writes == pytest.approx([80.0, 60.0, 40.0, 20.0, 0.0, 0.0])


def test_on_demand_a_current_exactly_at_the_limit_is_allowed(config) -> None:
    """The monitor check's rule: the current may not *exceed* current_limit_A; exactly the
    limit, with the drive's polarity, is not an overcurrent. (A 10 mA limit, which the
    current monitor's 2 mA/V scale reads back exactly: 18 mA would read 18.000000000000002.)"""
    limited = dataclasses.replace(
        config, monitor_check=dataclasses.replace(config.monitor_check, current_limit_A=0.010)
    )
    amp = limited.amplifier
    assert float(amp.current_from_monitor(amp.monitor_for_current(0.010))) == 0.010
    card = ScriptedCard(limited, hv_reading_V=60.0, current_A=lambda n: 0.010)
    down = shut_down(make_bench(limited, card), Run())
    ramp_ends(down, "ramped", "on-demand")
    assert card.writes == pytest.approx([40.0, 20.0, 0.0, 0.0])


def test_on_demand_just_over_the_limit_is_an_overcurrent(config) -> None:
    """0.1 % over the limit with the drive's polarity drops (the rule's other side)."""
    limit = config.monitor_check.current_limit_A
    card = ScriptedCard(config, hv_reading_V=60.0, current_A=lambda n: limit * 1.001)
    down = shut_down(make_bench(config, card), Run())
    ramp_ends(down, "dropped: overcurrent", "none")
    assert card.writes == pytest.approx([40.0, 0.0])


# -- an emergency stop, a latch, a DAQ that stops answering ----------------------------


def test_on_demand_an_emergency_before_a_step_drops_at_once(config) -> None:
    """The emergency comes while the card holds the second step (a card that cannot read,
    so nothing else is looked at in between): the next step is not written; 0 V at once;
    the ending keeps the level reached."""
    card = ScriptedCard(config, fail_read=True)
    stopped: list[bool] = []
    card.on_hold = lambda n: stopped.append(True) if n == 1 else None
    acq = Run(last=(300.0, 301.0))
    down = shut_down(make_bench(config, card), acq, emergency=lambda: bool(stopped))
    ramp_ends(down, "dropped: emergency stop", "none")
    assert card.writes == pytest.approx([280.0, 260.0, 0.0])
    e = down.ending
    assert e.from_hv_V == pytest.approx(300.0) and e.ramp_s == 0.0
    assert e.commanded_hv_V == pytest.approx(260.0) and math.isnan(e.monitor_hv_V)
    assert down.problem is None


def test_on_demand_an_emergency_seen_after_a_reading_drops(config) -> None:
    """The emergency comes while the card holds the second step; the reading after it is
    the ending's monitor value."""
    card = ScriptedCard(config, hv_reading_V=300.0)
    stopped: list[bool] = []
    card.on_hold = lambda n: stopped.append(True) if n == 1 else None
    down = shut_down(make_bench(config, card), Run(), emergency=lambda: bool(stopped))
    ramp_ends(down, "dropped: emergency stop", "none")
    assert card.writes == pytest.approx([280.0, 260.0, 0.0])
    assert down.ending.commanded_hv_V == pytest.approx(260.0)
    assert down.ending.monitor_hv_V == pytest.approx(260.0)


def test_on_demand_an_emergency_at_once_writes_no_step(config) -> None:
    """An emergency already there when the on-demand ramp begins (it came during the
    failed stream's fallback): no step at all."""
    card = ScriptedCard(config, hv_reading_V=300.0)
    calls = iter([False, True])  # shut_down's own first look, then the ramp's

    down = shut_down(make_bench(config, card), Run(), emergency=lambda: next(calls, True))
    ramp_ends(down, "dropped: emergency stop", "none")
    assert card.writes == [0.0]
    numbers_are(down, 300.0, 300.0, 300.0)


def test_on_demand_a_current_spike_after_an_emergency_is_not_called_a_breakdown(config) -> None:
    """The emergency's 0 V (from another thread) came during the hold; the reading after it
    shows 30 mA with the drive's polarity. That is the emergency stop's doing: the ending
    is the emergency stop, not an overcurrent."""
    card = ScriptedCard(config, hv_reading_V=300.0, current_A=lambda n: 0.030 if n >= 2 else 0)
    stopped: list[bool] = []
    card.on_hold = lambda n: stopped.append(True) if n == 1 else None
    down = shut_down(make_bench(config, card), Run(), emergency=lambda: bool(stopped))
    ramp_ends(down, "dropped: emergency stop", "none")
    assert down.problem is None
    assert card.writes == pytest.approx([280.0, 260.0, 0.0])
    numbers_are(down, 300.0, 260.0, 260.0)


def test_on_demand_an_emergency_during_the_last_hold_is_still_an_emergency(config) -> None:
    """The emergency comes while the card holds the last (0 V) step of a card that cannot
    read: the ramp has nothing left to write, but the ending is the emergency stop's."""
    card = ScriptedCard(config, fail_read=True)
    stopped: list[bool] = []
    card.on_hold = lambda n: stopped.append(True) if n == 1 else None
    down = shut_down(
        make_bench(config, card), Run(last=(30.0, 30.0)), emergency=lambda: bool(stopped)
    )
    ramp_ends(down, "dropped: emergency stop", "none")
    assert card.writes == pytest.approx([10.0, 0.0, 0.0])
    numbers_are(down, 30.0, 0.0, math.nan)


def test_on_demand_a_step_refused_by_the_latch_ends_the_ramp(config) -> None:
    """An emergency stop through the safe state from another thread (0 V written and
    latched) with no emergency flag passed: the next step is refused, never written, and
    the ending is the emergency stop."""
    card = ScriptedCard(config, hv_reading_V=300.0)
    bench = make_bench(config, card)
    card.on_hold = lambda n: bench.safe_state.emergency() if n == 2 else None
    down = shut_down(bench, Run())
    ramp_ends(down, "dropped: emergency stop", "none")
    assert card.writes == pytest.approx([280.0, 260.0, 240.0, 0.0, 0.0])
    numbers_are(down, 300.0, 240.0, 0.0)  # the monitor read the emergency's 0 V


def test_on_demand_a_card_that_does_not_open_is_dropped_at_once(config, caplog) -> None:
    """When nothing answers, 0 V is written at once: from the last block's command and
    reading, at the drive's level."""
    card = ScriptedCard(config, fail_open=True)
    down = shut_down(make_bench(config, card), Run(dc_V=1000.0, ac_V=200.0, last=(1180, 1175)))
    ramp_ends(down, "dropped: DAQ unavailable", "none")
    assert card.writes == [0.0] and card.calls.count(("read",)) == 0
    e = down.ending
    assert (e.from_hv_V, e.ramp_s, e.commanded_hv_V, e.monitor_hv_V) == (1200, 0, 1180, 1175)
    assert logged(caplog) == [
        "the DAQ does not answer on demand: Device identifier is invalid (DAQ error -200220)"
    ]


def test_on_demand_a_write_that_fails_mid_ramp_drops_and_says_why(config, caplog) -> None:
    """The card stops answering at the fourth step: no more steps, 0 V is tried (and
    fails: its problem is stated), the ending keeps the last level that was written."""
    card = ScriptedCard(config, hv_reading_V=500.0, fail_write_at=3)
    down = shut_down(make_bench(config, card), Run())
    ramp_ends(down, "dropped: DAQ unavailable", "none")
    assert card.writes == pytest.approx([480.0, 460.0, 440.0, 420.0, 0.0])  # tried
    assert down.problem is not None
    assert down.problem.startswith("0 V could not be written (")
    assert "the device was removed" in down.problem
    e = down.ending
    assert e.from_hv_V == pytest.approx(500.0) and e.commanded_hv_V == pytest.approx(440.0)
    assert e.monitor_hv_V == pytest.approx(440.0)
    assert logged(caplog) == [
        "the on-demand ramp failed: the device was removed (DAQ error -88705)",
        "the 0 V write failed: the device was removed (DAQ error -88705)",
    ]


def test_on_demand_a_hold_that_fails_drops_at_once(config) -> None:
    """A task error during a hold: 0 V at once (the write works), no problem but the
    stream's own."""
    card = ScriptedCard(config, hv_reading_V=500.0, fail_hold_at=1)
    down = shut_down(make_bench(config, card), Run())
    ramp_ends(down, "dropped: DAQ unavailable", "none")
    assert card.writes == pytest.approx([480.0, 460.0, 0.0])
    assert down.problem is None
    assert down.ending.commanded_hv_V == pytest.approx(460.0)
    assert down.ending.monitor_hv_V == pytest.approx(480.0)  # the reading before it


def test_on_demand_a_failure_after_an_emergency_is_the_emergency(config) -> None:
    """The emergency's 0 V made the card's next call fail: that is the emergency stop."""
    card = ScriptedCard(config, hv_reading_V=500.0, fail_hold_at=1)
    down = shut_down(make_bench(config, card), Run(), emergency=lambda: len(card.holds) >= 2)
    ramp_ends(down, "dropped: emergency stop", "none")
    assert card.writes == pytest.approx([480.0, 460.0, 0.0])
    numbers_are(down, 500.0, 460.0, 480.0)


def test_on_demand_the_final_0_V_write_failing_is_stated(config) -> None:
    """Every step written, but the safe state's 0 V write fails: the card is unavailable
    and the ending says so with the reason (the AO holds the last step, 0 V)."""
    card = ScriptedCard(config, hv_reading_V=35.0, fail_write_at=2)
    down = shut_down(make_bench(config, card), Run())
    ramp_ends(down, "dropped: DAQ unavailable", "on-demand")
    assert card.writes == pytest.approx([15.0, 0.0, 0.0])
    assert down.problem is not None and down.problem.startswith("0 V could not be written")
    assert down.ending.ramp_s == pytest.approx(2 * ON_DEMAND_STEP_S)


# -- the streamed ramp and the drops by design -----------------------------------------


def test_the_streamed_ramp_reports_its_clock_time_and_the_last_sample_read(config) -> None:
    """A working stream: every ramp block goes to the sink in order, the ramp's length is
    its samples over the sample rate (from the bench file), the command and monitor are
    the last sample read before the 0 V write; then 0 V and nothing on demand."""
    card = ScriptedCard(config)
    bench = make_bench(config, card)
    blocks = [block(800.0, 790.0, start=0), block(300.0, 310.0, start=4), block(0.0, 4.0, start=8)]
    acq = Run(dc_V=900.0, ac_V=100.0, failed=False, blocks=blocks, samples=2500)
    sink: list[Block] = []
    down = shut_down(bench, acq, on_block=sink.append)
    ramp_ends(down, "ramped", "stream")
    assert down.problem is None
    assert sink == blocks and acq.ramped == 1
    e = down.ending
    assert e.from_hv_V == 1000.0
    assert e.ramp_s == pytest.approx(2500 / config.daq.sample_rate_Hz)
    assert e.ramp_s == pytest.approx(0.5)
    assert (e.commanded_hv_V, e.monitor_hv_V) == (0.0, 4.0)
    assert card.calls == [("write", 0.0)]  # the safe state's 0 V, no on-demand step
    assert acq.running is False and bench.guard.last_hv_V == 0.0


def test_the_streamed_ramp_needs_no_sink(config) -> None:
    card = ScriptedCard(config)
    acq = Run(failed=False, blocks=[block(0.0, 2.0)], samples=500)
    down = shut_down(make_bench(config, card), acq)
    ramp_ends(down, "ramped", "stream")
    assert down.ending.monitor_hv_V == 2.0


def test_the_streamed_ramp_with_no_block_read_states_an_unreadable_monitor(config) -> None:
    card = ScriptedCard(config)
    acq = Run(failed=False, last=None, samples=500)
    down = shut_down(make_bench(config, card), acq)
    ramp_ends(down, "ramped", "stream")
    assert down.ending.commanded_hv_V == 0.0 and math.isnan(down.ending.monitor_hv_V)


def test_the_streamed_ramp_whose_0_V_write_fails_says_so(config) -> None:
    card = ScriptedCard(config, fail_write_at=0)
    acq = Run(failed=False, blocks=[block(0.0, 1.0)], samples=500)
    down = shut_down(make_bench(config, card), acq)
    ramp_ends(down, "dropped: DAQ unavailable", "stream")
    assert down.problem is not None and "the device was removed" in down.problem


def test_an_emergency_during_the_streamed_ramp_drops_after_that_block(config) -> None:
    """The emergency is seen after the second block reached the sink: no third block, 0 V,
    the command and monitor of the second block's last sample."""
    card = ScriptedCard(config)
    blocks = [block(800.0, 790.0), block(600.0, 610.0), block(400.0, 410.0)]
    acq = Run(failed=False, blocks=blocks, samples=3000)
    sink: list[Block] = []
    down = shut_down(
        make_bench(config, card), acq, emergency=lambda: len(sink) >= 2, on_block=sink.append
    )
    ramp_ends(down, "dropped: emergency stop", "none")
    assert sink == blocks[:2]
    e = down.ending
    assert (e.from_hv_V, e.ramp_s, e.commanded_hv_V, e.monitor_hv_V) == (1200, 0, 600, 610)
    assert card.calls == [("write", 0.0)]


def test_an_overcurrent_during_the_streamed_ramp_drops_with_the_monitors_words(config) -> None:
    card = ScriptedCard(config)
    exc = MonitorMismatch("amplifier current 25.00 mA exceeds 18.00 mA", overcurrent=True)
    acq = Run(failed=False, blocks=[block(700.0, 650.0)], raises=exc)
    down = shut_down(make_bench(config, card), acq)
    ramp_ends(down, "dropped: overcurrent", "none")
    assert down.problem == (
        "overcurrent during the ramp-down: amplifier current 25.00 mA exceeds 18.00 mA"
    )
    numbers_are(down, 1200.0, 700.0, 650.0)
    assert card.calls == [("write", 0.0)]


@pytest.mark.parametrize(
    "error",
    [
        DaqFault("Onboard device memory overflow", -200361),
        DaqStateError("DAQ is stopped"),
        GuardViolation("dV/dt 3e+06 V/s exceeds the limit"),
    ],
    ids=["fault", "state", "guard"],
)
def test_a_stream_that_fails_during_its_ramp_goes_on_on_demand(config, error, caplog) -> None:
    """The stream fails mid-ramp: the ramp goes on on demand from the monitor's reading,
    and the ending carries what failed."""
    card = ScriptedCard(config, hv_reading_V=45.0)
    acq = Run(failed=False, blocks=[block(60.0, 45.0)], raises=error)
    down = shut_down(make_bench(config, card), acq)
    ramp_ends(down, "ramped", "on-demand")
    assert down.problem == f"the stream failed during the ramp-down ({error})"
    assert card.writes == pytest.approx([25.0, 5.0, 0.0, 0.0])
    assert card.calls[0] == ("open",)
    assert logged(caplog) == [
        f"the stream failed during the ramp-down ({error}); ramping on demand"
    ]


def test_a_stream_failure_that_the_emergency_caused_is_the_emergency(config) -> None:
    card = ScriptedCard(config)
    flag: list[bool] = []

    class Failing(Run):
        def ramp_to_zero(self, on_block) -> int:
            flag.append(True)  # the emergency's 0 V stopped the task ...
            raise DaqStateError("DAQ is stopped")  # ... so the next call fails

    acq = Failing(failed=False)
    down = shut_down(make_bench(config, card), acq, emergency=lambda: bool(flag))
    ramp_ends(down, "dropped: emergency stop", "none")
    assert card.calls == [("write", 0.0)]
    numbers_are(down, 1200.0, 1180.0, 1175.0)


def test_a_stream_failure_and_then_no_card_states_the_streams_failure(config) -> None:
    """The stream failed, then the card does not open on demand: 0 V at once, and the
    ending's problem is the stream's failure."""
    card = ScriptedCard(config, fail_open=True)
    gone = DaqFault("the device was removed", -88705)
    acq = Run(failed=False, blocks=[block(60.0, 45.0)], raises=gone)
    down = shut_down(make_bench(config, card), acq)
    ramp_ends(down, "dropped: DAQ unavailable", "none")
    assert down.problem == f"the stream failed during the ramp-down ({gone})"


@pytest.mark.parametrize("drop", ["overcurrent", "emergency stop"])
def test_a_drop_by_design_writes_0_V_at_once_without_any_ramp(config, drop) -> None:
    card = ScriptedCard(config)
    acq = Run(failed=False, blocks=[block(1.0, 1.0)])
    down = shut_down(make_bench(config, card), acq, drop=drop)
    ramp_ends(down, f"dropped: {drop}", "none")
    assert acq.ramped == 0 and card.calls == [("write", 0.0)]
    e = down.ending
    assert (e.from_hv_V, e.ramp_s, e.commanded_hv_V, e.monitor_hv_V) == (1200, 0, 1180, 1175)
    assert down.problem is None and acq.running is False


def test_an_emergency_already_there_overrides_the_drop_asked_for(config) -> None:
    card = ScriptedCard(config)
    acq = Run(failed=False)
    down = shut_down(make_bench(config, card), acq, drop="overcurrent", emergency=lambda: True)
    ramp_ends(down, "dropped: emergency stop", "none")
    assert acq.ramped == 0


def test_a_drop_whose_0_V_write_fails_states_it(config) -> None:
    card = ScriptedCard(config, fail_write_at=0)
    down = shut_down(make_bench(config, card), Run(), drop="overcurrent")
    ramp_ends(down, "dropped: overcurrent", "none")
    assert down.problem is not None and down.problem.startswith("0 V could not be written")


def test_a_run_never_driven_is_ramped_from_0_V_and_its_0_V_write_checked(config) -> None:
    card = ScriptedCard(config)
    down = shut_down(make_bench(config, card), Run(running=False, failed=False, last=None))
    ramp_ends(down, "ramped", "none")
    e = down.ending
    assert (e.from_hv_V, e.ramp_s, e.commanded_hv_V) == (0.0, 0.0, 0.0)
    assert math.isnan(e.monitor_hv_V) and card.calls == [("write", 0.0)]
    failing = ScriptedCard(config, fail_write_at=0)
    down = shut_down(make_bench(config, failing), Run(running=False, failed=False, last=None))
    ramp_ends(down, "dropped: DAQ unavailable", "none")
    assert down.problem is not None and "the device was removed" in down.problem


def test_every_problem_on_the_way_down_is_stated_in_order(config) -> None:
    """The stream failed, then the card did not open, then the 0 V write failed: the
    ending's problem states both, the stream's first, separated by "; "."""
    card = ScriptedCard(config, fail_open=True, fail_write_at=0)
    gone = DaqFault("Onboard device memory overflow", -200361)
    acq = Run(failed=False, blocks=[block(60.0, 45.0)], raises=gone)
    down = shut_down(make_bench(config, card), acq)
    ramp_ends(down, "dropped: DAQ unavailable", "none")
    assert down.problem == (
        f"the stream failed during the ramp-down ({gone}); "
        "0 V could not be written (the device was removed (DAQ error -88705))"
    )


def test_a_ramp_on_demand_whose_0_V_write_fails_states_both_problems(config) -> None:
    """The stream failed, the on-demand ramp reached 0 V, the final 0 V write failed."""
    card = ScriptedCard(config, hv_reading_V=30.0, fail_write_at=2)
    gone = DaqFault("Onboard device memory overflow", -200361)
    acq = Run(failed=False, blocks=[block(40.0, 30.0)], raises=gone)
    down = shut_down(make_bench(config, card), acq)
    ramp_ends(down, "dropped: DAQ unavailable", "on-demand")
    assert card.writes == pytest.approx([10.0, 0.0, 0.0])
    assert down.problem == (
        f"the stream failed during the ramp-down ({gone}); "
        "0 V could not be written (the device was removed (DAQ error -88705))"
    )


def test_on_demand_the_stream_is_no_longer_running_while_the_steps_go_out(config) -> None:
    """Ramping on demand means the stream is over: the acquisition says so from the first
    step on (nothing may read or queue a block meanwhile)."""
    card = ScriptedCard(config, hv_reading_V=50.0)
    acq = Run()
    seen: list[bool] = []
    card.on_hold = lambda n: seen.append(acq.running)
    shut_down(make_bench(config, card), acq)
    assert seen == [False, False, False]


def test_on_demand_a_residual_below_one_volt_is_stepped_to_0_V_too(config) -> None:
    """0.8 V left on the output is above 0 V: one step (smaller than the rate allows) takes
    it to exactly 0 V and is held one interval, then the safe state's 0 V."""
    card = ScriptedCard(config, hv_reading_V=0.8)
    down = shut_down(make_bench(config, card), Run())
    ramp_ends(down, "ramped", "on-demand")
    assert card.writes == [0.0, 0.0]
    assert down.ending.ramp_s == pytest.approx(ON_DEMAND_STEP_S)
    assert down.ending.from_hv_V == pytest.approx(0.8)


def test_on_demand_a_failure_after_a_failed_stream_states_the_streams_failure(config) -> None:
    """The stream failed, then a hold failed mid-ramp on demand: 0 V at once, and the
    ending's problem is still the stream's failure."""
    card = ScriptedCard(config, hv_reading_V=100.0, fail_hold_at=1)
    gone = DaqFault("Onboard device memory overflow", -200361)
    acq = Run(failed=False, blocks=[block(110.0, 100.0)], raises=gone)
    down = shut_down(make_bench(config, card), acq)
    ramp_ends(down, "dropped: DAQ unavailable", "none")
    assert down.problem == f"the stream failed during the ramp-down ({gone})"
    numbers_are(down, 100.0, 60.0, 80.0)


def test_the_streamed_ending_records_the_last_command_whatever_it_was(config) -> None:
    """The ending states the last command read before the 0 V write, not an assumed 0 V:
    a ramp whose last block still commanded 2 V shows it."""
    card = ScriptedCard(config)
    acq = Run(failed=False, blocks=[block(2.0, 3.0)], samples=500)
    down = shut_down(make_bench(config, card), acq)
    ramp_ends(down, "ramped", "stream")
    assert (down.ending.commanded_hv_V, down.ending.monitor_hv_V) == (2.0, 3.0)
