"""What the virtual PXIe-6361's counters count and generate: pulse trains in virtual time.

A signal a counter sees is a `PulseTrain`: the card's free-running timebases (100 MHz,
20 MHz, 100 kHz; 50 % duty, running since power-on) or a running CO task's output
(`CtrNInternalOutput`). A terminal nothing drives (a PFI pin with no wire) is `None`: it has
no edges. The measurements are NI's X Series ones: edges counted in (start, now], and
frequency, period and pulse high/low times measured in ticks of the counter's timebase
(`ci_ctr_timebase_src`, 100 MHz by default), so a reading is timebase / whole ticks.

A CO task generates from its start: idle level during the initial delay (two ticks at
least), then the active level (opposite the idle state) for the high time and idle for the
low time, repeated (continuous), `samps_per_chan` times (implicit finite) or once (no
timing). A PFI pin the static DIO drives counts the level changes its writes made. A
write to a running CO task restarts the train at the write's time with the new pulse
(hardware switches at the end of the current period: the difference is one period).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from nidaqmx.constants import CountDirection, Edge, Level, UsageTypeCO

from labrig.drivers.sim.daqmx.errors import DaqmxError, E

#: The X Series' internal timebases (lower-case local name → Hz).
TIMEBASES_HZ: dict[str, float] = {
    "100mhztimebase": 100e6,
    "20mhztimebase": 20e6,
    "100khztimebase": 100e3,
}

#: X Series default routing (NI X Series User Manual, "Default Counter/Timer Routing"):
#: counter → (source PFI, gate PFI). Count-edges counts the source; measurements use the gate.
DEFAULT_PFI: dict[int, tuple[int, int]] = {0: (8, 9), 1: (3, 4), 2: (0, 1), 3: (5, 6)}


@dataclass(frozen=True)
class PulseTrain:
    """A periodic signal: `high_s` at the active level, `low_s` idle, from `t0_s + delay_s`."""

    high_s: float
    low_s: float
    t0_s: float = 0.0
    delay_s: float = 0.0
    idle_high: bool = False
    pulses: float = math.inf  # a finite CO task's pulse count

    @property
    def period_s(self) -> float:
        return self.high_s + self.low_s

    @property
    def level_high_s(self) -> float:
        """How long the line is high in a period (the active phase is low when idle is high)."""
        return self.low_s if self.idle_high else self.high_s

    def _edges_to(self, t_s: float, rising: bool) -> int:
        """Edges of one direction at or before `t_s`."""
        first = self.t0_s + self.delay_s
        # active phase starts the period: idle low → rising first; idle high → falling first
        if rising == self.idle_high:
            first += self.high_s
        if t_s < first:
            return 0
        return int(min(self.pulses, math.floor((t_s - first) / self.period_s + 1e-9) + 1))

    @property
    def end_s(self) -> float:
        """When a finite train's last pulse ends (inf when continuous)."""
        return self.t0_s + self.delay_s + self.pulses * self.period_s

    def edges(self, t_from_s: float, t_to_s: float, rising: bool = True) -> int:
        """Rising (or falling) edges in (t_from_s, t_to_s]."""
        return self._edges_to(t_to_s, rising) - self._edges_to(t_from_s, rising)


@dataclass
class Output:
    """A counter output's line over time: the trains it generated (each until it was
    stopped or rewritten) and the one it generates now (None when stopped)."""

    past: list[tuple[PulseTrain, float]]
    train: PulseTrain | None

    def edges(self, t_from_s: float, t_to_s: float, rising: bool = True) -> int:
        n = 0
        for train, end in self.past:
            if t_from_s < end:
                n += train.edges(t_from_s, min(t_to_s, end), rising)
        if self.train is not None:
            n += self.train.edges(t_from_s, t_to_s, rising)
        return n

    def replace(self, train: PulseTrain | None, now_s: float) -> None:
        """The current train ends now; `train` (None: stopped) follows."""
        if self.train is not None:
            self.past = [*self.past[-999:], (self.train, now_s)]
        self.train = train


@dataclass
class PfiLine:
    """A PFI pin as the card's static DIO drives it: the recorded level changes
    (device.pfi_edges: time, PFI number, new level). Not periodic: it counts, it has no
    frequency."""

    pfi: int
    changes: list[tuple[float, int, int]]

    def edges(self, t_from_s: float, t_to_s: float, rising: bool = True) -> int:
        want = 1 if rising else 0
        return sum(
            1
            for t, line, level in self.changes
            if line == self.pfi and level == want and t_from_s < t <= t_to_s
        )


def timebase_train(freq_hz: float) -> PulseTrain:
    half = 0.5 / freq_hz
    return PulseTrain(half, half)


def ticks(duration_s: float, timebase_hz: float) -> int:
    """Whole timebase ticks in a duration (at least one)."""
    return max(1, round(duration_s * timebase_hz))


def co_train(
    settings: dict,
    type_value: int,
    timebase_hz: float,
    t0_s: float,
    pulses: float = math.inf,
) -> PulseTrain:
    """The pulse a CO channel's settings describe, quantised to its timebase's ticks."""
    idle_high = settings.get("co_pulse_idle_state") == Level.HIGH.value
    if type_value == UsageTypeCO.PULSE_FREQUENCY.value:
        period = ticks(1.0 / float(settings.get("co_pulse_freq", 1.0)), timebase_hz)
        high = min(period - 1, ticks(period * float(settings.get("co_pulse_duty_cyc", 0.5)), 1))
        low = period - high
        delay = float(settings.get("co_pulse_freq_initial_delay", 0.0))
    elif type_value == UsageTypeCO.PULSE_TIME.value:
        high = ticks(float(settings.get("co_pulse_high_time", 0.01)), timebase_hz)
        low = ticks(float(settings.get("co_pulse_low_time", 0.01)), timebase_hz)
        delay = float(settings.get("co_pulse_time_initial_delay", 0.0))
    else:
        high = max(1, int(settings.get("co_pulse_high_ticks", 100)))
        low = max(1, int(settings.get("co_pulse_low_ticks", 100)))
        delay = int(settings.get("co_pulse_ticks_initial_delay", 0)) / timebase_hz
    delay = max(delay, 2 / timebase_hz)  # the X Series' shortest initial delay: 2 ticks
    return PulseTrain(high / timebase_hz, low / timebase_hz, t0_s, delay, idle_high, pulses)


def count(train: PulseTrain | None, settings: dict, t_start_s: float, now_s: float) -> int:
    """CI count edges: the initial count plus (or minus) the edges since start, in 32 bits."""
    n = 0
    if train is not None:
        rising = settings.get("ci_count_edges_active_edge", Edge.RISING.value) == Edge.RISING.value
        n = train.edges(t_start_s, now_s, rising)
    if settings.get("ci_count_edges_dir", CountDirection.COUNT_UP.value) == (
        CountDirection.COUNT_DOWN.value
    ):
        n = -n
    return (int(settings.get("ci_count_edges_initial_cnt", 0)) + n) % 2**32


def pulse_ticks(
    signal: PulseTrain | Output | PfiLine | None, timebase_hz: float, task: str, now_s: float
) -> tuple[int, int]:
    """(high, low) ticks of the line measured by a counter on `timebase_hz`, now."""
    train = signal.train if isinstance(signal, Output) else signal
    if not isinstance(train, PulseTrain) or train.end_s <= now_s:
        train = None  # a static PFI line, or a finite train that has ended: no period
    if train is None:
        raise DaqmxError(
            E.SAMPLES_NOT_YET_AVAILABLE,
            "The counter's terminal has no signal: nothing on the virtual card drives it.",
            task=task,
        )
    high = ticks(train.level_high_s, timebase_hz)
    low = ticks(train.period_s - train.level_high_s, timebase_hz)
    return high, low


__all__ = [
    "DEFAULT_PFI",
    "TIMEBASES_HZ",
    "Output",
    "PfiLine",
    "PulseTrain",
    "co_train",
    "count",
    "pulse_ticks",
    "ticks",
    "timebase_train",
]
