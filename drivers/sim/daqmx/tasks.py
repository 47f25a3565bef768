"""A DAQmx task on the virtual card: channels, timing, triggers, buffer, state and events.

DAQmx's task state model (docs/virtual-device.md §Task states): a task is unverified,
verified, reserved, committed or running. `start` passes through verify, reserve and commit;
`stop` returns the task to the state it had before `start` (at least verified); `abort`
and `unreserve` return it to verified; changing the configuration of a task that is not
running makes it unverified again. Reads and writes of a task that is not running start it
implicitly and stop it again when they are done.
"""

from __future__ import annotations

import enum
import math
import queue
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from labrig.drivers.sim.daqmx.channels import AnalogChannel, Channel, DigitalChannel
from labrig.drivers.sim.daqmx.errors import DaqmxError, E
from labrig.drivers.sim.daqmx.timing import FINITE, Timing, Trigger


class State(enum.IntEnum):
    UNVERIFIED = 0
    VERIFIED = 1
    RESERVED = 2
    COMMITTED = 3
    RUNNING = 4


@dataclass
class EventRegistration:
    """One registered event stream: the queue its RPC drains, and what it waits for."""

    kind: str  # "every_n", "done", "signal"
    events: queue.SimpleQueue[tuple[Any, ...]] = field(default_factory=queue.SimpleQueue)
    n_samples: int = 0
    event_type: int = 0  # EveryNSamplesEventType or Signal id
    next_count: int = 0  # every_n: the sample count that fires next
    closed: bool = False


@dataclass
class VirtualTask:
    """One DAQmx task: configuration, state and stream counters."""

    name: str
    channels: list[Channel] = field(default_factory=list)
    timing: Timing = field(default_factory=Timing)
    start_trigger: Trigger = field(default_factory=Trigger)
    ref_trigger: Trigger = field(default_factory=Trigger)
    read_props: dict[str, Any] = field(default_factory=dict)
    write_props: dict[str, Any] = field(default_factory=dict)
    export_props: dict[str, Any] = field(default_factory=dict)
    input_buffer: int | None = None  # explicit (in_stream.input_buf_size)
    output_buffer: int | None = None  # explicit (out_stream.output_buf_size)
    state: State = State.UNVERIFIED
    explicit_state: State = State.UNVERIFIED  # where stop returns to
    error: DaqmxError | None = None
    # stream state, per channel (samples)
    buf: np.ndarray | None = None
    written: int = 0  # output: samples per channel written since the buffer was made
    generated: int = 0  # output: samples per channel generated
    regen_len: int = 0  # output regeneration: length of the waveform that repeats
    acquired: int = 0  # input: samples per channel in the buffer's sample numbering
    read_pos: int = 0  # input: next sample to read
    first_sample: int = 0  # input: sample number of the first sample of the acquisition
    end_sample: float = math.inf  # input: the acquisition ends before this sample number
    t0: float = math.nan  # wall time of clock edge 0 (NaN while waiting for a trigger)
    t_start: float = math.nan  # wall time the task started (armed)
    edge0: int = 0  # output on the AI clock: AI edge index of output sample 0
    armed: bool = False  # waiting for a start trigger or the clock it follows
    ref_trigger_at: int | None = None  # input: sample number of the reference trigger
    on_demand_samples: int = 0  # on-demand input: conversions done (simulated patterns)
    trig_state: dict[str, Any] = field(default_factory=dict)  # analog trigger detectors
    events: list[EventRegistration] = field(default_factory=list)
    done_reported: bool = False
    watchdog: Any = None  # a watchdog timer task's Watchdog (watchdog.py), else None

    # -- what the task is --------------------------------------------------------------
    @property
    def kind(self) -> str:
        if self.watchdog is not None:
            return "wdt"
        return self.channels[0].kind if self.channels else ""

    @property
    def is_input(self) -> bool:
        return self.kind in ("ai", "di")

    @property
    def analog(self) -> list[AnalogChannel]:
        return [c for c in self.channels if isinstance(c, AnalogChannel)]

    @property
    def digital(self) -> list[DigitalChannel]:
        return [c for c in self.channels if isinstance(c, DigitalChannel)]

    @property
    def pins(self) -> list[int]:
        return [c.pin for c in self.analog]

    @property
    def hw_timed(self) -> bool:
        return self.timing.hw_timed

    @property
    def finite(self) -> bool:
        return self.timing.sample_mode == FINITE

    @property
    def running(self) -> bool:
        return self.state == State.RUNNING

    @property
    def reserved(self) -> bool:
        return self.state >= State.RESERVED

    # -- configuration changes --------------------------------------------------------
    def changed(self) -> None:
        """The configuration changed: a task that is not running must be verified again."""
        if self.state == State.RUNNING:
            return
        self.state = State.UNVERIFIED
        self.explicit_state = State.UNVERIFIED

    def require_not_running(self, what: str) -> None:
        if self.running:
            raise DaqmxError(E.CAN_NOT_PERFORM_OP_WHILE_TASK_RUNNING, what, task=self.name)

    # -- errors -----------------------------------------------------------------------
    def fail(self, code: int, detail: str = "") -> None:
        if self.error is None:
            self.error = DaqmxError(code, detail, task=self.name)

    def check(self) -> None:
        if self.error is not None:
            raise DaqmxError(
                self.error.code,
                task=self.name,
                samps_per_chan_read=0 if self.is_input else None,
            )

    # -- events ------------------------------------------------------------------------
    def registration(self, kind: str) -> EventRegistration | None:
        for reg in self.events:
            if reg.kind == kind and not reg.closed:
                return reg
        return None


def ring_get(buf: np.ndarray, start: int, n: int, period: int = 0) -> np.ndarray:
    """Samples start..start+n of a ring buffer of `period` columns (default: all), copied.

    At most two slices: a fancy index would cost several times as much per sample."""
    period = period or buf.shape[1]
    s = start % period
    if s + n <= period:
        return buf[:, s : s + n].copy()
    if n <= period:
        return np.concatenate((buf[:, s:period], buf[:, : n - (period - s)]), axis=1)
    return buf[:, (start + np.arange(n)) % period]


def ring_put(buf: np.ndarray, start: int, data: np.ndarray, period: int = 0) -> None:
    """Store `data` (n_ch, n) at samples start..start+n of a ring of `period` columns."""
    period = period or buf.shape[1]
    n = data.shape[1]
    s = start % period
    if n > period:  # only the last `period` samples survive
        ring_put(buf, start + n - period, data[:, n - period :], period)
        return
    first = min(n, period - s)
    buf[:, s : s + first] = data[:, :first]
    if first < n:
        buf[:, : n - first] = data[:, first:]


__all__ = ["EventRegistration", "State", "VirtualTask", "ring_get", "ring_put"]
