"""The X Series watchdog timer on the virtual card: expiration states, the expired flag,
clear and reset, the expiration trigger and the WatchdogExpiredEvent terminal.

As NI-DAQmx specifies it (DAQmx Help, "Watchdog Timers"; X Series manual, "Watchdog Timer";
docs/hardware.md §1.3):

- `CreateWatchdogTimerTaskEx(device, name, timeout)` makes a watchdog task; the timeout is
  seconds (> 0, at most (2³² − 1) × 8 ns on X Series) or −1 (the internal timer never
  expires: only the expiration trigger does), else −200668.
- `CfgWatchdogDOExpirStates` gives DIO/PFI lines the state they take on expiry: high, low,
  tristate (the line stops driving) or no change.
- Starting the task starts the timer; `ControlWatchdogTask(RESET_TIMER)` restarts it (the
  "refresh" a program must keep making), `CLEAR_EXPIRATION` unlocks an expired device. A
  reset of an expired timer is −200644.
- On expiry (the timeout elapsed since the last refresh, or the expiration trigger's edge
  on a PFI line) the lines take their states at that instant and stay locked: writes to
  them are −200678 until the expiration is cleared or the device is reset; stopping or
  clearing the watchdog task does not unlock them.
- `expired` is readable only while the task is reserved, committed or running (−200983).
- `/<dev>/WatchdogExpiredEvent` rises at the expiry: a digital-edge trigger on it fires.

The expiry time is exact although the card works lazily: `VirtualDevice.advance` brings the
card up to each expiry before going on, so an AI sample converted after it sees the lines
in their expiration states (the virtual amplifier's interlock, PlantSource).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from nidaqmx.constants import Edge, Level, TriggerType, WDTTaskAction

from labrig.drivers.cards import PXIE_6361
from labrig.drivers.sim.daqmx.channels import digital_lines
from labrig.drivers.sim.daqmx.errors import DaqmxError, E, bad_value

if TYPE_CHECKING:
    from labrig.drivers.sim.daqmx.tasks import VirtualTask

HIGH, LOW, TRISTATE, NO_CHANGE = (
    Level.HIGH.value,
    Level.LOW.value,
    Level.TRISTATE.value,
    Level.NO_CHANGE.value,
)
TRIG_NONE, TRIG_DIG_EDGE = TriggerType.NONE.value, TriggerType.DIGITAL_EDGE.value
RISING, FALLING = Edge.RISING.value, Edge.FALLING.value
#: The X Series watchdog counts (2³² − 1) ticks of 8 ns (docs/hardware.md §1.3).
MAX_TIMEOUT_S = PXIE_6361.watchdog_max_timeout_s
DEFAULT_TIMEOUT_S = 10.0

# Watchdog attribute IDs (nidaqmx/system/watchdog.py and _watchdog_modules/expiration_state.py)
ATTR_TRIG_TYPE = 0x21A3
ATTR_DIG_EDGE_SRC = 0x21A4
ATTR_DIG_EDGE_EDGE = 0x21A5
ATTR_DO_STATE = 0x21A7
ATTR_EXPIRED = 0x21A8
ATTR_TIMEOUT = 0x21A9
ATTR_NETWORK_LOSS = 0x305D
ATTR_AO_OUTPUT_TYPE = 0x305E
ATTR_AO_STATE = 0x305F
ATTR_CO_STATE = 0x3060


@dataclass
class Watchdog:
    """A watchdog task's settings and its timer."""

    timeout_s: float = DEFAULT_TIMEOUT_S
    states: dict[tuple[int, int], int] = field(default_factory=dict)  # line → Level
    trig_type: int = TRIG_NONE
    dig_edge_src: str = ""
    dig_edge_edge: int = RISING
    fed_at: float = math.nan  # wall time of the start or the last refresh
    expired_at: float | None = None

    def deadline(self) -> float:
        """When the timer runs out (inf: never, or not running)."""
        if self.expired_at is not None or self.timeout_s < 0 or math.isnan(self.fed_at):
            return math.inf
        return self.fed_at + self.timeout_s


def check_timeout(timeout_s: float, task: str = "") -> float:
    """−200668 unless −1 or 0 < timeout ≤ the X Series counter's range."""
    t = float(timeout_s)
    if t == -1.0 or (math.isfinite(t) and 0.0 < t <= MAX_TIMEOUT_S):
        return t
    raise DaqmxError(
        E.WATCHDOG_TIMEOUT_OUT_OF_RANGE_AND_NOT_SPECIAL_VAL,
        f"Requested Value: {timeout_s!r}\n\nMaximum Value: {MAX_TIMEOUT_S:.6g}\n\n"
        "Minimum Value: > 0, or -1 (never expires)",
        task=task,
    )


class Watchdogs:
    """Watchdog timer tasks of `VirtualDevice` (a mixin: it works on the device's state)."""

    # -- life cycle ------------------------------------------------------------------------
    def create_watchdog(self, device: str, name: str, timeout_s: float, behavior: int) -> tuple:
        with self.lock:
            self.check_device(device)
            check_timeout(timeout_s, name)
            task, new = self.create_task(name, behavior)
            if new:
                task.watchdog = Watchdog(timeout_s=float(timeout_s))
            elif task.watchdog is None:
                raise DaqmxError(E.ACTION_NOT_SUPPORTED_TASK_NOT_WATCHDOG, task=task.name)
            return task, new

    def _watchdog_of(self, task: VirtualTask) -> Watchdog:
        if task.watchdog is None:
            raise DaqmxError(E.ACTION_NOT_SUPPORTED_TASK_NOT_WATCHDOG, task=task.name)
        return task.watchdog

    def cfg_watchdog_do_states(self, task_name: str, lines: str, states: list[int]) -> None:
        with self.lock:
            task = self.task(task_name)
            wd = self._watchdog_of(task)
            task.require_not_running("Configuring watchdog expiration states")
            groups = digital_lines(lines, self.name, self.spec)
            if len(states) != len(groups):
                raise DaqmxError(
                    E.WATCHDOG_CHANNEL_EXPIRATION_STATE_NOT_SPECIFIED,
                    f"Channels: {len(groups)}\n\nExpiration States: {len(states)}",
                    task=task.name,
                )
            for group, state in zip(groups, states, strict=True):
                if state not in (HIGH, LOW, TRISTATE, NO_CHANGE):
                    raise bad_value("DAQmx_Watchdog_DO_ExpirState", state, "", task.name)
                for line in group:
                    wd.states[line] = int(state)
            task.changed()

    def _start_watchdog(self, task: VirtualTask, now: float) -> None:
        wd = self._watchdog_of(task)
        if self.watchdog_expired():
            raise DaqmxError(E.CANT_RESET_EXPIRED_WATCHDOG, task=task.name)
        wd.fed_at = now
        wd.expired_at = None

    def control_watchdog(self, task_name: str, action: int) -> None:
        with self.lock:
            task = self.task(task_name)
            wd = self._watchdog_of(task)
            self.advance()
            if action == WDTTaskAction.RESET_TIMER.value:
                if wd.expired_at is not None:
                    raise DaqmxError(E.CANT_RESET_EXPIRED_WATCHDOG, task=task.name)
                if task.running:
                    wd.fed_at = self.clock()
            elif action == WDTTaskAction.CLEAR_EXPIRATION.value:
                self.clear_watchdog_expiration()
            else:
                raise bad_value("action", action, "reset timer or clear expiration", task.name)

    # -- expiry ------------------------------------------------------------------------------
    def watchdogs(self) -> list[tuple[VirtualTask, Watchdog]]:
        return [(t, t.watchdog) for t in self._tasks.values() if t.watchdog is not None]

    def watchdog_expired(self) -> bool:
        """Whether an expiry locks lines of the card (until cleared or the device reset)."""
        return bool(self._expired_lines)

    def next_watchdog_expiry(self, now: float) -> tuple[float, VirtualTask] | None:
        """The earliest expiry of a running watchdog due by `now`: the timer, or its trigger."""
        best: tuple[float, VirtualTask] | None = None
        for task, wd in self.watchdogs():
            if not task.running or wd.expired_at is not None:
                continue
            t = wd.deadline()
            if wd.trig_type == TRIG_DIG_EDGE and wd.dig_edge_src:
                edge = self._pfi_edge_after(wd.dig_edge_src, wd.dig_edge_edge, wd.fed_at, now)
                if edge is not None:
                    t = min(t, edge)
            if t <= now and (best is None or t < best[0]):
                best = (t, task)
        return best

    def expire_watchdog(self, task: VirtualTask, t: float) -> None:
        """The watchdog of `task` expires at wall time `t`: lines to their states, locked."""
        wd = self._watchdog_of(task)
        wd.expired_at = t
        for (port, line), state in sorted(wd.states.items()):
            if state == NO_CHANGE:
                continue
            if state == TRISTATE:
                self.line_driven[port, line] = False
            else:
                self._set_line(port, line, 1 if state == HIGH else 0, t)
            self._expired_lines.add((port, line))
        self.watchdog_events.append(t)
        del self.watchdog_events[:-64]
        self.changed.notify_all()

    def clear_watchdog_expiration(self) -> None:
        """Unlock the lines (they keep their expiration states until written); a running
        watchdog's timer starts again from now."""
        self._expired_lines.clear()
        now = self.clock()
        for task, wd in self.watchdogs():
            wd.expired_at = None
            if task.running:
                wd.fed_at = now

    def check_not_locked(self, task: VirtualTask) -> None:
        """−200678 for a write to a line an expired watchdog holds."""
        locked = [ln for c in task.digital for ln in c.lines if ln in self._expired_lines]
        if locked:
            port, line = locked[0]
            raise DaqmxError(
                E.WRITE_FAILED_BECAUSE_WATCHDOG_EXPIRED,
                f"Line: {self.name}/port{port}/line{line} (clear the expiration first)",
                task=task.name,
                samps_per_chan_written=0,
            )

    def watchdog_event_after(self, since: float, now: float) -> float | None:
        """The first WatchdogExpiredEvent (a rising edge) in [since, now]."""
        for t in self.watchdog_events:
            if since <= t <= now:
                return t
        return None

    # -- attributes ------------------------------------------------------------------------------
    def get_watchdog_attribute(self, task_name: str, lines: str, attr: int) -> object:
        with self.lock:
            task = self.task(task_name)
            wd = self._watchdog_of(task)
            self.advance()
            if attr == ATTR_EXPIRED:
                if not task.reserved:
                    raise DaqmxError(
                        E.CANNOT_GET_PROPERTY_WHEN_TASK_NOT_RESERVED_COMMITTED_OR_RUNNING,
                        "Property: DAQmx_Watchdog_HasExpired",
                        task=task.name,
                    )
                return wd.expired_at is not None
            if attr == ATTR_TIMEOUT:
                return wd.timeout_s
            if attr == ATTR_TRIG_TYPE:
                return wd.trig_type
            if attr == ATTR_DIG_EDGE_SRC:
                return wd.dig_edge_src
            if attr == ATTR_DIG_EDGE_EDGE:
                return wd.dig_edge_edge
            if attr == ATTR_DO_STATE:
                return self._line_state(task, wd, lines)
            raise self._watchdog_unsupported(task, attr)

    def _line_state(self, task: VirtualTask, wd: Watchdog, lines: str) -> int:
        groups = digital_lines(lines, self.name, self.spec)
        found = {wd.states.get(ln) for g in groups for ln in g}
        if None in found:
            raise DaqmxError(
                E.WATCHDOG_CHANNEL_EXPIRATION_STATE_NOT_SPECIFIED,
                f"Channel Name: {lines}",
                task=task.name,
            )
        if len(found) > 1:
            raise DaqmxError(E.WATCHDOG_STATES_NOT_UNIFORM, f"Channel Name: {lines}", task.name)
        return int(found.pop())  # type: ignore[arg-type]

    def set_watchdog_attribute(
        self, task_name: str, lines: str, attr: int, value: object | None
    ) -> None:
        """Set (or with value None, reset to its default) a watchdog attribute."""
        with self.lock:
            task = self.task(task_name)
            wd = self._watchdog_of(task)
            if attr == ATTR_TIMEOUT:
                wd.timeout_s = (
                    DEFAULT_TIMEOUT_S if value is None else check_timeout(value, task.name)  # type: ignore[arg-type]
                )
            elif attr == ATTR_TRIG_TYPE:
                if value not in (None, TRIG_NONE, TRIG_DIG_EDGE):
                    raise bad_value("DAQmx_WatchdogExpirTrig_Type", value, "none or digital edge")
                wd.trig_type = TRIG_NONE if value is None else int(value)  # type: ignore[arg-type]
            elif attr == ATTR_DIG_EDGE_SRC:
                wd.dig_edge_src = "" if value is None else str(value)
            elif attr == ATTR_DIG_EDGE_EDGE:
                if value not in (None, RISING, FALLING):
                    raise bad_value(
                        "DAQmx_DigEdge_WatchdogExpirTrig_Edge", value, "rising or falling"
                    )
                wd.dig_edge_edge = RISING if value is None else int(value)  # type: ignore[arg-type]
            elif attr == ATTR_DO_STATE:
                groups = digital_lines(lines, self.name, self.spec)
                state = NO_CHANGE if value is None else int(value)  # type: ignore[arg-type]
                if state not in (HIGH, LOW, TRISTATE, NO_CHANGE):
                    raise bad_value("DAQmx_Watchdog_DO_ExpirState", value, "", task.name)
                for g in groups:
                    for ln in g:
                        wd.states[ln] = state
            else:
                raise self._watchdog_unsupported(task, attr)
            task.changed()

    def _watchdog_unsupported(self, task: VirtualTask, attr: int) -> DaqmxError:
        what = {
            ATTR_NETWORK_LOSS: "expir_trig_trig_on_network_conn_loss (cDAQ Ethernet chassis only)",
            ATTR_AO_OUTPUT_TYPE: "ao_output_type (AO expiration states: not on X Series)",
            ATTR_AO_STATE: "ao_state (AO expiration states: not on X Series)",
            ATTR_CO_STATE: "co_state (counter expiration states are not emulated)",
        }.get(attr, f"watchdog attribute 0x{attr:X}")
        return DaqmxError(
            E.ATTRIBUTE_NOT_SUPPORTED_IN_TASK_CONTEXT,
            f"Property: {what}\n\nDevice: {self.name}",
            task=task.name,
        )


__all__ = [
    "HIGH",
    "LOW",
    "MAX_TIMEOUT_S",
    "NO_CHANGE",
    "TRISTATE",
    "Watchdog",
    "Watchdogs",
    "check_timeout",
]
