"""The virtual PXIe-6361: its tasks, their clocks and buffers, pins, lines and events.

Time is wall time (`clock`, default `time.monotonic`): a running AI task has acquired
floor((now - t0) * rate) samples, a client that reads too slowly overflows its buffer, and
one that writes too slowly starves its output, exactly as on the card. Work is done lazily:
every call first brings the device up to `now` (`advance`). Per AI clock edge the signal
source sees the AO pin voltages and answers the AI pin voltages, so AO sample k drives AI
sample k when AO is clocked from /<dev>/ai/SampleClock (hardware.md §1.2). The plant's own
time is the AI sample clock: while no AI task converts, the plant does not move.

Triggers are found where they happen: a digital edge on a PFI line is a time-stamped change
of that line (a DO write to port1/port2), an analog edge is a level crossing in the samples
the trigger channel converts while the task waits. A trigger on a terminal nothing drives
never fires, as on the card: the read times out.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from typing import Any

import numpy as np
from nidaqmx.constants import (
    OverwriteMode,
    RegenerationMode,
    TaskMode,
    TerminalConfiguration,
    VoltageUnits,
)

from labrig.drivers.sim.daqmx.card import CardSpec, Terminals
from labrig.drivers.sim.daqmx.channels import (
    AnalogChannel,
    DigitalChannel,
    analog_pins,
    assign_names,
    digital_channels,
    line_name,
)
from labrig.drivers.sim.daqmx.errors import DaqmxError, E, bad_value
from labrig.drivers.sim.daqmx.events import Events
from labrig.drivers.sim.daqmx.signals import (
    UNWIRED_MODES,
    SignalSource,
    is_wired,
    simulated_ai,
    simulated_lines,
    zero_source,
)
from labrig.drivers.sim.daqmx.streams import READ_ALL_AVAILABLE, Streams
from labrig.drivers.sim.daqmx.tasks import State, VirtualTask, ring_get, ring_put
from labrig.drivers.sim.daqmx.timing import (
    SAMPLE_CLOCK,
    TRIG_ANLG_EDGE,
    TRIG_ANLG_WIN,
    TRIG_DIG_EDGE,
)
from labrig.drivers.sim.daqmx.triggering import Triggering
from labrig.drivers.sim.daqmx.watchdog import Watchdogs

TERM_DEFAULT = TerminalConfiguration.DEFAULT.value
TERM_DIFF = TerminalConfiguration.DIFF.value
TERM_RSE = TerminalConfiguration.RSE.value
TERM_NRSE = TerminalConfiguration.NRSE.value
VOLTS = VoltageUnits.VOLTS.value
ALLOW_REGEN = RegenerationMode.ALLOW_REGENERATION.value
OVERWRITE = OverwriteMode.OVERWRITE_UNREAD_SAMPLES.value


class VirtualDevice(Triggering, Streams, Events, Watchdogs):
    """A PXIe-6361 named `name`, its tasks and their reservations; thread-safe.

    `source` computes the wired AI pins from the AO pins per block of AI clock edges.
    `noise_V` is the rms noise added to every AI sample (seeded, reproducible).
    `unwired_ai`: what pins the source does not drive read, "ground" or "simulated"
    (signals.py).
    """

    def __init__(
        self,
        name: str = "PXI1Slot2",
        source: SignalSource = zero_source,
        *,
        spec: CardSpec | None = None,
        noise_V: float = 2e-4,
        seed: int = 0,
        clock: Callable[[], float] = time.monotonic,
        max_chunk: int = 65536,
        unwired_ai: str = "ground",
    ) -> None:
        if unwired_ai not in UNWIRED_MODES:
            raise ValueError(f"unwired_ai {unwired_ai!r}: choose one of {UNWIRED_MODES}")
        self.name = name
        self.spec = spec or CardSpec()
        self.source = source
        self.noise_V = noise_V
        self.clock = clock
        self.unwired_ai = unwired_ai
        self.terminals = Terminals(name, self.spec)
        self.present = True  # False: the card was removed (every call → -201003)
        self.ao_pin_V = np.zeros(self.spec.n_ao)  # what each AO pin drives now
        n_ports = len(self.spec.dio_port_lines)
        self.line_out = np.zeros((n_ports, 8), dtype=np.uint8)  # value a DO drives
        self.line_driven = np.zeros((n_ports, 8), dtype=bool)
        self.pfi_edges: list[tuple[float, int, int]] = []  # (time, PFI number, new level)
        self._expired_lines: set[tuple[int, int]] = set()  # held by an expired watchdog
        self.watchdog_events: list[float] = []  # times of WatchdogExpiredEvent
        self._rng = np.random.default_rng(seed)
        self._tasks: dict[str, VirtualTask] = {}
        self.lock = threading.RLock()
        self.changed = threading.Condition(self.lock)  # notified when events are queued
        self._unnamed = 0
        self._max_chunk = max_chunk

    # -- names -------------------------------------------------------------------------

    @property
    def ai_physical(self) -> list[str]:
        return [f"{self.name}/ai{i}" for i in range(self.spec.n_ai)]

    @property
    def ao_physical(self) -> list[str]:
        return [f"{self.name}/ao{i}" for i in range(self.spec.n_ao)]

    @property
    def dio_lines(self) -> list[str]:
        return [
            line_name(self.name, p, k)
            for p, n in enumerate(self.spec.dio_port_lines)
            for k in range(n)
        ]

    @property
    def dio_ports(self) -> list[str]:
        return [f"{self.name}/port{p}" for p in range(len(self.spec.dio_port_lines))]

    @property
    def counters(self) -> list[str]:
        return [f"{self.name}/ctr{i}" for i in range(self.spec.n_counters)]

    @property
    def task_names(self) -> list[str]:
        return list(self._tasks)

    def check_device(self, device: str) -> None:
        dev = device.strip().strip("/").split("/")[0]
        if dev.lower() != self.name.lower():
            raise DaqmxError(
                E.INVALID_DEVICE_ID,
                f"Device Specified: {device}\n\nSuggested Device(s): {self.name}",
            )
        self._check_present()

    def _check_present(self) -> None:
        """-201003 once the card is gone: removed, or a device-missing fault is now due.

        The fault is looked up on every call (not only when an AI task converts), so a
        write made while it is due, 0 V included, is refused as a real card would refuse it.
        """
        if self.present:
            pending = getattr(self.source, "pending_daq_fault", None)
            if callable(pending) and pending(0.0, ("device-missing",)) == "device-missing":
                self.remove()
        if not self.present:
            raise DaqmxError(E.DEV_CANNOT_BE_ACCESSED, f"Device: {self.name}")

    def check_present(self) -> None:
        """The presence check every device call of the server makes first (thread-safe)."""
        with self.lock:
            self._check_present()

    def remove(self) -> None:
        """Simulate the card disappearing (chassis off, cable pulled): -201003 from now on."""
        with self.lock:
            self.present = False
            for t in self._tasks.values():
                if t.running:
                    t.fail(E.DEV_CANNOT_BE_ACCESSED)
            self.changed.notify_all()

    def reset(self) -> None:
        """DAQmx Reset Device: abort every task on the card, outputs to 0 V, lines undriven."""
        with self.lock:
            self._check_present()
            for t in self._tasks.values():
                self._stop(t, State.VERIFIED)
            self.clear_watchdog_expiration()
            self.ao_pin_V[:] = 0.0
            self.line_out[:] = 0
            self.line_driven[:] = False
            self.changed.notify_all()

    # -- tasks -------------------------------------------------------------------------

    def create_task(self, name: str, behavior: int = 0) -> tuple[VirtualTask, bool]:
        """Create (or, with AUTO/attach behaviour, attach to) a task; return it and 'new'."""
        with self.lock:
            if not name:
                name = f"_unnamedTask<{self._unnamed}>"
                self._unnamed += 1
            existing = self._tasks.get(name)
            if existing is not None:
                if behavior == 1:  # INITIALIZE_NEW
                    raise DaqmxError(E.DUPLICATE_TASK, f"Task Name: {name}")
                return existing, False
            if behavior == 2:  # ATTACH_TO_EXISTING
                raise DaqmxError(E.INVALID_TASK, f"Task Name: {name}")
            task = VirtualTask(name)
            self._tasks[name] = task
            return task, True

    def task(self, name: str) -> VirtualTask:
        task = self._tasks.get(name)
        if task is None:
            raise DaqmxError(E.INVALID_TASK, f"Task Name: {name}")
        return task

    def clear_task(self, name: str) -> None:
        with self.lock:
            task = self.task(name)
            self.advance()
            self._stop(task, State.UNVERIFIED)
            for reg in task.events:
                reg.closed = True
            del self._tasks[name]
            self.changed.notify_all()

    # -- channels ----------------------------------------------------------------------

    def _adding(self, task: VirtualTask, kind: str) -> None:
        task.require_not_running("Adding channels")
        self._check_present()
        if task.channels and task.kind != kind:
            raise DaqmxError(
                E.INVALID_PHYS_CHAN_TYPE,
                f"The task holds {task.kind.upper()} channels; a task holds one kind of "
                f"channel ({kind.upper()} requested)",
                task=task.name,
            )

    def add_analog(
        self,
        task_name: str,
        kind: str,
        physical: str,
        assign: str,
        min_V: float,
        max_V: float,
        terminal: int = TERM_DEFAULT,
        units: int = VOLTS,
    ) -> list[AnalogChannel]:
        """CreateAIVoltageChan / CreateAOVoltageChan: voltage channels with DAQmx's ranges."""
        output = kind == "ao"
        with self.lock:
            task = self.task(task_name)
            self._adding(task, kind)
            prop = f"DAQmx_{kind.upper()}_Max"
            if units != VOLTS:
                raise bad_value("units", units, "the virtual card measures volts only", task.name)
            if not (math.isfinite(min_V) and math.isfinite(max_V) and min_V < max_V):
                raise bad_value(prop, f"{min_V:g} .. {max_V:g}", "min must be < max", task.name)
            pins = analog_pins(physical, self.name, self.spec, output)
            rng = (self.spec.ao_range_for if output else self.spec.ai_range_for)(min_V, max_V)
            if rng is None:
                top = max(self.spec.ao_ranges_V if output else self.spec.ai_ranges_V)
                raise bad_value(
                    prop,
                    f"{min_V:g} .. {max_V:g}",
                    f"Maximum Value: {top:g}\n\nMinimum Value: {-top:g}",
                    task.name,
                )
            terminal = self._terminal(task, kind, terminal, pins)
            names = assign_names(assign, [p for _, _, p in pins])
            taken = {c.name.lower() for c in task.channels}
            made = []
            for (pin, loop, phys), nm in zip(pins, names, strict=True):
                if nm.lower() in taken:
                    raise DaqmxError(E.CHAN_ALREADY_IN_TASK, f"Channel Name: {nm}", task=task.name)
                taken.add(nm.lower())
                made.append(
                    AnalogChannel(
                        nm,
                        phys,
                        pin=pin,
                        requested_min_V=float(min_V),
                        requested_max_V=float(max_V),
                        range_V=rng,
                        terminal=terminal,
                        loopback_ao=loop,
                        is_output=output,
                    )
                )
            task.channels.extend(made)
            task.changed()
            return made

    def _terminal(self, task: VirtualTask, kind: str, terminal: int, pins: list) -> int:
        if kind != "ai":
            return TERM_RSE
        if terminal == TERM_DEFAULT:
            terminal = TERM_DIFF
        if terminal not in (TERM_DIFF, TERM_RSE, TERM_NRSE):
            raise bad_value("DAQmx_AI_TermCfg", terminal, "differential, RSE or NRSE", task.name)
        if terminal == TERM_DIFF:
            half = self.spec.n_ai // 2
            bad = [p for p, loop, _ in pins if loop < 0 and p >= half]
            if bad:
                raise bad_value(
                    "DAQmx_AI_TermCfg",
                    "Differential",
                    f"Channel Name: ai{bad[0]} (the negative input of ai{bad[0] - half} in "
                    "differential mode)",
                    task.name,
                )
        return terminal

    def add_digital(
        self, task_name: str, lines: str, assign: str, grouping: int, output: bool
    ) -> list[DigitalChannel]:
        with self.lock:
            task = self.task(task_name)
            kind = "do" if output else "di"
            self._adding(task, kind)
            made = digital_channels(lines, self.name, self.spec, grouping, assign, output)
            taken = {c.name.lower() for c in task.channels}
            used = {ln for c in task.digital for ln in c.lines}
            for ch in made:
                if ch.name.lower() in taken or used & set(ch.lines):
                    raise DaqmxError(
                        E.CHAN_ALREADY_IN_TASK, f"Channel Name: {ch.name}", task=task.name
                    )
                taken.add(ch.name.lower())
                used |= set(ch.lines)
            task.channels.extend(made)
            task.changed()
            return made

    def add_counter(
        self,
        task_name: str,
        physical: str,
        assign: str,
        output: bool,
        settings: dict[str, Any],
        type_value: int,
    ) -> list[Any]:
        """A CI or CO channel (counters.py): its settings are kept; it does not count."""
        from labrig.drivers.sim.daqmx.counters import counter_channels

        with self.lock:
            task = self.task(task_name)
            kind = "co" if output else "ci"
            self._adding(task, kind)
            made = counter_channels(
                physical, self.name, self.spec, assign, output, settings, type_value
            )
            taken = {c.name.lower() for c in task.channels}
            for ch in made:
                if ch.name.lower() in taken:
                    raise DaqmxError(
                        E.CHAN_ALREADY_IN_TASK, f"Channel Name: {ch.name}", task=task.name
                    )
                taken.add(ch.name.lower())
                ch.props["made_with"] = dict(ch.settings)
            task.channels.extend(made)
            task.changed()
            return made

    def channels(self, task: VirtualTask, spec: str) -> list[Any]:
        """The task's channels named by `spec` (virtual or physical names, ranges); all if ''."""
        from labrig.drivers.sim.daqmx.channels import expand

        if not spec.strip():
            if not task.channels:
                raise DaqmxError(E.CAN_NOT_PERFORM_OP_WHEN_NO_CHANS_IN_TASK, task=task.name)
            return list(task.channels)
        out = []
        for nm in expand(spec):
            key = nm.strip().lower()
            match = [c for c in task.channels if key in (c.name.lower(), c.physical.lower())]
            if not match:
                raise DaqmxError(
                    E.PHYSICAL_CHAN_DOES_NOT_EXIST, f"Channel Name: {nm}", task=task.name
                )
            out.extend(m for m in match if m not in out)
        return out

    # -- timing and triggers ---------------------------------------------------------------

    def cfg_samp_clk_timing(
        self,
        task_name: str,
        rate_Hz: float,
        source: str,
        active_edge: int,
        sample_mode: int,
        samps_per_chan: int,
    ) -> None:
        with self.lock:
            task = self.task(task_name)
            task.require_not_running("Configuring timing")
            timing = task.timing
            timing.set_rate(rate_Hz, self.spec, task.name)
            timing.timing_type = SAMPLE_CLOCK
            timing.source = source
            timing.active_edge = active_edge
            timing.sample_mode = sample_mode
            timing.samps_per_chan = int(samps_per_chan)
            task.changed()

    def cfg_implicit_timing(self, task_name: str, sample_mode: int, samps_per_chan: int) -> None:
        """Implicit timing (a counter's own pulses pace it): mode and quantity only."""
        from nidaqmx.constants import SampleTimingType

        with self.lock:
            task = self.task(task_name)
            task.require_not_running("Configuring timing")
            task.timing.timing_type = SampleTimingType.IMPLICIT.value
            task.timing.sample_mode = sample_mode
            task.timing.samps_per_chan = int(samps_per_chan)
            task.changed()

    # -- verification, reservation and the run state --------------------------------------

    def verify(self, task: VirtualTask) -> None:
        """What DAQmx checks on verify: channels, terminals, rates and sample counts."""
        if task.watchdog is not None:
            return  # a watchdog task has no channels; its settings are checked when set
        if not task.channels:
            raise DaqmxError(E.CAN_NOT_PERFORM_OP_WHEN_NO_CHANS_IN_TASK, task=task.name)
        timing = task.timing
        for trig in (task.start_trigger, task.ref_trigger):
            if trig.enabled and not timing.hw_timed:
                raise DaqmxError(E.TRIG_WHEN_ON_DEMAND_SAMP_TIMING, task=task.name)
            if trig.trig_type == TRIG_DIG_EDGE:
                self.terminals.qualify(trig.dig_src, task.name)
            if trig.trig_type in (TRIG_ANLG_EDGE, TRIG_ANLG_WIN):
                src = trig.anlg_src if trig.trig_type == TRIG_ANLG_EDGE else trig.win_src
                if task.kind != "ai" or (
                    self.trigger_source_channel(task, src) is None
                    and not src.strip("/")
                    .lower()
                    .endswith(tuple(f"apfi{i}" for i in range(self.spec.n_apfi)))
                ):
                    raise DaqmxError(E.INVALID_ANALOG_TRIG_SRC, f"Source: {src}", task=task.name)
        if task.ref_trigger.enabled and not task.finite:
            raise bad_value(
                "DAQmx_RefTrig_Type", "reference trigger", "needs a finite acquisition", task.name
            )
        for key, term in task.export_props.items():
            if key.endswith("_output_term") and term:
                self._check_destination(term, task)
        if not timing.hw_timed:
            return
        if not timing.onboard:
            self.terminals.qualify(timing.source, task.name)
        n, s = len(task.channels), self.spec
        if task.kind == "ai":
            max_rate = s.ai_max_rate_Hz(n)
        elif task.kind == "ao":
            max_rate = s.ao_max_rate_Hz(n)
        else:
            if any(p != 0 for c in task.digital for p, _ in c.lines):
                raise bad_value(
                    "DAQmx_SampTimingType",
                    "Sample Clock",
                    f"only port0 of the {s.product_type} is hardware-timed",
                    task.name,
                )
            max_rate = s.do_max_rate_Hz
        if timing.rate_Hz > max_rate * (1 + 1e-9) or timing.rate_Hz < s.min_rate_Hz:
            raise bad_value(
                "DAQmx_SampClk_Rate",
                f"{timing.rate_Hz:g}",
                f"Maximum Value: {max_rate:g}\n\nMinimum Value: {s.min_rate_Hz:g}\n\n"
                f"({n} channel(s); the {s.product_type} converts at most "
                f"{s.ai_max_aggregate_rate_Hz:g} S/s in total over its AI channels)",
                task.name,
            )
        if task.finite and timing.samps_per_chan < 2:
            raise bad_value(
                "DAQmx_SampQuant_SampPerChan",
                timing.samps_per_chan,
                "a finite task acquires or generates at least 2 samples per channel",
                task.name,
            )

    def _check_destination(self, term: str, task: VirtualTask) -> None:
        """An export destination must be a PFI or PXI trigger line of the card."""
        try:
            local = self.terminals.local_name(term, task.name)
        except DaqmxError:
            local = ""
        if not local.startswith(("PFI", "PXI_Trig", "PXI_Star")):
            raise DaqmxError(
                E.INVALID_ROUTING_DESTINATION_TERMINAL_NAME_ROUTING,
                f"Destination Terminal: {term}\n\nDevice: {self.name} (exports go to PFI or "
                "PXI_Trig lines)",
                task=task.name,
            )

    def externally_clocked(self, task: VirtualTask) -> bool:
        """Clocked from a terminal nothing on the virtual card drives (PFI, counters, …)."""
        t = task.timing
        return (
            t.hw_timed and not t.onboard and not (not task.is_input and self._uses_ai_clock(task))
        )

    def _holders(self, task: VirtualTask) -> list[VirtualTask]:
        """Other reserved tasks that hold a resource `task` needs."""
        out = []
        for other in self._tasks.values():
            if other is task or not other.reserved or other.kind != task.kind:
                continue
            if task.kind == "ai":
                out.append(other)  # one AI task at a time: the ADC is multiplexed
            elif task.kind == "ao":
                if set(other.pins) & set(task.pins) or (other.hw_timed and task.hw_timed):
                    out.append(other)
            elif task.kind == "do":
                mine = {ln for c in task.digital for ln in c.lines}
                theirs = {ln for c in other.digital for ln in c.lines}
                if mine & theirs or (other.hw_timed and task.hw_timed):
                    out.append(other)
            elif task.kind == "di" and other.hw_timed and task.hw_timed:
                out.append(other)
        return out

    def _reserve(self, task: VirtualTask) -> None:
        self.verify(task)
        holders = self._holders(task)
        if holders:
            raise DaqmxError(
                E.PAL_RESOURCE_RESERVED,
                f"Device: {self.name}\n\nResource: {task.kind.upper()} "
                f"{', '.join(c.physical for c in task.channels)} (held by task "
                f"{holders[0].name})",
                task=task.name,
            )

    def input_buffer_size(self, task: VirtualTask) -> int:
        if task.input_buffer is not None:
            return task.input_buffer
        if not task.hw_timed:
            return 0
        if task.finite:
            return max(2, task.timing.samps_per_chan)
        r = task.timing.rate_Hz  # DAQmx default buffer sizes for continuous input, by rate
        default = (
            1000 if r <= 100 else 10_000 if r <= 10_000 else 100_000 if r <= 1e6 else 1_000_000
        )
        return max(default, task.timing.samps_per_chan)

    def control(self, task_name: str, action: int) -> None:
        with self.lock:
            task = self.task(task_name)
            self.advance()
            if action == TaskMode.TASK_START.value:
                self.start(task_name)
            elif action == TaskMode.TASK_STOP.value:
                self.stop(task_name)
            elif action == TaskMode.TASK_ABORT.value:
                self._stop(task, State.VERIFIED)
            elif action == TaskMode.TASK_VERIFY.value:
                if not task.running:
                    self.verify(task)
                    task.state = max(task.state, State.VERIFIED)
                    task.explicit_state = task.state
            elif action in (TaskMode.TASK_RESERVE.value, TaskMode.TASK_COMMIT.value):
                if not task.running:
                    self._reserve(task)
                    task.state = (
                        State.COMMITTED if action == TaskMode.TASK_COMMIT.value else State.RESERVED
                    )
                    task.state = max(task.state, task.explicit_state)
                    task.explicit_state = task.state
            elif action == TaskMode.TASK_UNRESERVE.value:
                if not task.running:
                    task.state = task.explicit_state = State.VERIFIED
            else:
                raise bad_value(
                    "action",
                    action,
                    "start, stop, verify, commit, reserve, unreserve or abort",
                    task.name,
                )

    def start(self, task_name: str) -> None:
        with self.lock:
            self._check_present()
            task = self.task(task_name)
            if task.running:
                raise DaqmxError(
                    E.CAN_NOT_PERFORM_OP_WHILE_TASK_RUNNING,
                    "The task is already running.",
                    task=task.name,
                )
            self.advance()
            if task.kind in ("ci", "co"):
                self._start_counter(task, self.clock())
                return
            if task.watchdog is not None:
                self._start_watchdog(task, self.clock())
                task.state = State.RUNNING
                task.explicit_state = max(task.explicit_state, State.VERIFIED)
                return
            self._reserve(task)
            explicit = max(task.explicit_state, State.VERIFIED)
            now = self.clock()
            task.error = None
            task.done_reported = False
            task.t_start = now
            task.ref_trigger_at = None
            for reg in task.events:
                reg.next_count = reg.n_samples
            if task.is_input:
                self._start_input(task, now)
            else:
                self._start_output(task, now)
            task.state = State.RUNNING
            task.explicit_state = explicit

    # -- counters (counting.py) ------------------------------------------------------------

    def _start_counter(self, task: VirtualTask, now: float) -> None:
        """A CI task counts from now; a CO task's pulse train starts now."""
        if task.hw_timed and task.kind == "ci":
            from labrig.drivers.sim.daqmx.counters import not_emulated

            raise not_emulated(task.name, "Sample-clocked (buffered) reading")
        task.t_start = now
        for ch in task.channels:
            ch.t_start = now  # type: ignore[attr-defined]
            if task.kind == "co":
                self._regenerate(task, ch, now)
        task.state = State.RUNNING
        task.explicit_state = max(task.explicit_state, State.VERIFIED)

    def _regenerate(self, task: VirtualTask, ch: Any, now: float) -> None:
        from labrig.drivers.sim.daqmx.counting import Output, co_train

        tb = self._timebase_hz(ch.settings["co_ctr_timebase_src"], task.name)
        from nidaqmx.constants import AcquisitionType, SampleTimingType

        t = task.timing
        finite = (
            t.timing_type == SampleTimingType.IMPLICIT.value
            and t.sample_mode == AcquisitionType.FINITE.value
        )
        # no timing configured: DAQmx generates one pulse
        one = t.timing_type == SampleTimingType.ON_DEMAND.value
        pulses = 1.0 if one else float(t.samps_per_chan) if finite else math.inf
        if ch.output is None:
            ch.output = Output([], None)
        ch.output.replace(co_train(ch.settings, ch.type_value, tb, now, pulses), now)

    def _timebase_hz(self, term: str, task: str) -> float:
        from labrig.drivers.sim.daqmx.counting import TIMEBASES_HZ

        if term.strip().lower() == "onboardclock":
            term = "100MHzTimebase"  # the X Series counters' onboard clock
        local = self.terminals.local_name(term, task).lower()
        if local not in TIMEBASES_HZ:
            from labrig.drivers.sim.daqmx.counters import not_emulated

            raise not_emulated(task, f"A counter timebase from {term} (only the internal ones)")
        return TIMEBASES_HZ[local]

    def counter_signal(self, term: str, task: str) -> Any:
        """The pulse train on a terminal (counting.PulseTrain), None when nothing drives it."""
        import re

        from labrig.drivers.sim.daqmx.counting import TIMEBASES_HZ, timebase_train

        local = self.terminals.local_name(term, task).lower()
        if local in TIMEBASES_HZ:
            return timebase_train(TIMEBASES_HZ[local])
        if re.fullmatch(r"pfi\d+", local):
            from labrig.drivers.sim.daqmx.counting import PfiLine

            return PfiLine(int(local[3:]), self.pfi_edges)
        m = re.fullmatch(r"ctr(\d+)internaloutput", local)
        if m is not None:
            for other in self._tasks.values():
                if other.kind == "co":
                    for ch in other.channels:
                        if ch.counter == int(m.group(1)) and ch.output is not None:  # type: ignore[attr-defined]
                            return ch.output  # type: ignore[attr-defined]
        return None

    def read_counter(self, task_name: str, n: int, what: str) -> list[Any]:
        """`n` on-demand samples of a CI task's first channel, taken now.

        `what`: "u32" (count edges), "f64" (the channel's measurement in its units), "freq"
        (Hz, duty), "time" (high s, low s), "ticks" (high, low). A task not started is
        started for the read (DAQmx's implicit start), so edges counted are 0."""
        from labrig.drivers.sim.daqmx.counters import TERM_OF_TYPE, not_emulated
        from labrig.drivers.sim.daqmx.counting import count, pulse_ticks

        with self.lock:
            self._check_present()
            task = self.task(task_name)
            task.check()
            if task.kind != "ci":
                raise bad_value("task", task.name, "a counter input task", task.name)
            self.advance()
            now = self.clock()
            ch: Any = task.channels[0]
            start = ch.__dict__.get("t_start", now) if task.running else now
            if ch.type_value not in TERM_OF_TYPE:
                raise not_emulated(task.name, "Reading this measurement type")
            term = ch.settings[TERM_OF_TYPE[ch.type_value]]
            train = self.counter_signal(term, task.name)
            from nidaqmx.constants import UsageTypeCI

            if ch.type_value == UsageTypeCI.COUNT_EDGES.value and what in ("u32", "f64"):
                value: Any = count(train, ch.settings, start, now)
                value = float(value) if what == "f64" else value
            elif what == "u32":
                raise not_emulated(task.name, "A u32 read of a measurement (not a count)")
            else:
                tb = self._timebase_hz(ch.settings["ci_ctr_timebase_src"], task.name)
                hi, lo = pulse_ticks(train, tb, task.name, now)
                if what == "freq":
                    value = (tb / (hi + lo), hi / (hi + lo))
                elif what == "time":
                    value = (hi / tb, lo / tb)
                elif what == "ticks":
                    value = (hi, lo)
                else:
                    value = self._ci_f64(ch, hi, lo, tb, train, start, now)
            return [value] * max(1, n)

    def _ci_f64(self, ch: Any, hi: int, lo: int, tb: float, *_: Any) -> float:
        from nidaqmx.constants import UsageTypeCI

        t = ch.type_value
        if t == UsageTypeCI.FREQUENCY.value:
            return tb / (hi + lo)
        if t == UsageTypeCI.PERIOD.value:
            return (hi + lo) / tb
        if t == UsageTypeCI.DUTY_CYCLE.value:
            return hi / (hi + lo)
        if t in (
            UsageTypeCI.PULSE_WIDTH_DIGITAL.value,
            UsageTypeCI.PULSE_WIDTH_DIGITAL_SEMI_PERIOD.value,
        ):
            return hi / tb
        from labrig.drivers.sim.daqmx.counters import not_emulated

        raise not_emulated("", "This counter input measurement")

    def write_counter(
        self, task_name: str, pairs: list[tuple[float, float]], what: str, auto_start: bool
    ) -> int:
        """A CO write: the last (freq, duty) / (high, low time) / (high, low ticks) pair
        becomes the channels' pulse; a running train restarts now with it."""
        names = {
            "freq": ("co_pulse_freq", "co_pulse_duty_cyc"),
            "time": ("co_pulse_high_time", "co_pulse_low_time"),
            "ticks": ("co_pulse_high_ticks", "co_pulse_low_ticks"),
        }[what]
        with self.lock:
            self._check_present()
            task = self.task(task_name)
            task.check()
            if task.kind != "co" or not pairs:
                raise bad_value("task", task.name, "a counter output task", task.name)
            self.advance()
            a, b = pairs[-1]
            for ch in task.channels:
                if names[0] not in ch.settings:  # type: ignore[attr-defined]
                    raise bad_value("write", what, "the pulse type of the channel", task.name)
                cast = type(ch.settings[names[0]])  # type: ignore[attr-defined]
                ch.settings[names[0]], ch.settings[names[1]] = cast(a), cast(b)  # type: ignore[attr-defined]
                if task.running:
                    self._regenerate(task, ch, self.clock())
            if auto_start and not task.running:
                self._start_counter(task, self.clock())
            return len(pairs)

    def _start_input(self, task: VirtualTask, now: float) -> None:
        task.acquired = task.read_pos = task.first_sample = 0
        task.end_sample = math.inf
        task.trig_state = {}
        if task.kind == "di":  # a tristated DI line is an input: it stops driving
            for ch in task.digital:
                if ch.tristate:
                    for port, line in ch.lines:
                        self.line_driven[port, line] = False
        if not task.hw_timed:
            task.buf = None
            task.armed = False
            return
        if task.kind == "ai":
            on_start = getattr(self.source, "on_start", None)
            if callable(on_start):
                on_start(task.timing.rate_Hz)
        n = len(task.channels)
        size = self.input_buffer_size(task)
        if task.finite and size < task.timing.samps_per_chan:
            raise bad_value(
                "DAQmx_Buf_Input_BufSize",
                size,
                f"a finite acquisition of {task.timing.samps_per_chan} samples per channel "
                "needs a buffer at least that large",
                task.name,
            )
        dtype = np.float64 if task.kind == "ai" else np.uint32
        task.buf = np.zeros((n, max(1, size)), dtype=dtype)
        task.armed = True
        task.t0 = math.nan
        self._try_fire_start(task, now)

    def _start_output(self, task: VirtualTask, now: float) -> None:
        if not task.hw_timed:
            task.armed = False
            return
        if task.buf is None or task.written == 0:
            raise DaqmxError(E.OUTPUT_BUFFER_EMPTY, task=task.name)
        task.generated = 0
        task.regen_len = min(task.written, task.buf.shape[1])
        ai = self._running_ai()
        follows_clock = self._uses_ai_clock(task)
        if follows_clock and ai is not None and not ai.armed:
            task.armed = False  # joins the running clock at its next edge
            task.edge0 = ai.acquired + 1
            task.t0 = ai.t0 + task.edge0 / ai.timing.rate_Hz
        else:
            task.armed = True
            task.t0 = math.nan
            self._try_fire_start(task, now)

    def _ai_clock_started(self, ai: VirtualTask, t0: float) -> None:
        """AO/DO tasks waiting for this AI clock or the AI start trigger begin with it."""
        for out in self._tasks.values():
            if out.is_input or not out.running or not out.armed:
                continue
            if self._uses_ai_clock(out) or self._start_source(out).endswith("/ai/starttrigger"):
                out.armed = False
                if self._uses_ai_clock(out):  # output sample k at AI edge edge0 + k
                    out.edge0, out.t0 = ai.acquired, ai.t0
                else:  # its own clock, started by the AI start trigger
                    out.edge0, out.t0 = 0, t0

    def _uses_ai_clock(self, task: VirtualTask) -> bool:
        """An output on the AI sample clock, or on the counter output that clocks the AI."""
        src = task.timing.source.strip().lower()
        if src.endswith("ai/sampleclock"):
            return True
        if task.is_input or not src.endswith("internaloutput"):
            return False
        ai = self._running_ai()
        return (
            ai is not None and ai.timing.source.strip().lower().split("/")[-1] == src.split("/")[-1]
        )

    def counter_clock_edge(self, task: VirtualTask, now: float) -> float | None:
        """A task clocked by CtrNInternalOutput: its first active clock edge since it started,
        if that has come by `now`; its rate becomes the pulse train's (counting.py)."""
        src = task.timing.source.strip()
        if not src.lower().endswith("internaloutput"):
            return None
        out = self.counter_signal(src, task.name)
        train = getattr(out, "train", None)
        if train is None:
            return None
        from nidaqmx.constants import Edge

        first = train.t0_s + train.delay_s
        if (task.timing.active_edge == Edge.RISING.value) == train.idle_high:
            first += train.high_s
        m = max(0, math.ceil((task.t_start - first) / train.period_s - 1e-9))
        t = first + m * train.period_s
        if t > now:
            return None
        task.timing.rate_Hz = 1.0 / train.period_s
        return t

    def _start_source(self, task: VirtualTask) -> str:
        trig = task.start_trigger
        return trig.dig_src.strip().lower() if trig.trig_type == TRIG_DIG_EDGE else ""

    def _ai_clock_ended(self, ai: VirtualTask, out: VirtualTask) -> bool:
        """An output on its own clock, started by the AI start trigger, whose finite AI
        acquisition has ended: its clock goes on (by time, from its own t0) without the AI's.
        (An output on the AI sample clock stops with it.)"""
        return (
            not self._uses_ai_clock(out)
            and ai.finite
            and not ai.start_trigger.retriggerable
            and ai.acquired >= ai.end_sample
        )

    def _follows_ai(self, task: VirtualTask) -> bool:
        return self._uses_ai_clock(task) or self._start_source(task).endswith("/ai/starttrigger")

    def stop(self, task_name: str) -> None:
        with self.lock:
            task = self.task(task_name)
            self.advance()
            self._stop(task, max(task.explicit_state, State.VERIFIED))

    def _stop(self, task: VirtualTask, to_state: State) -> None:
        was_running = task.running
        task.state = to_state if was_running or to_state < task.state else task.state
        task.explicit_state = min(task.explicit_state, task.state)
        task.armed = False
        task.error = None
        if task.kind == "co" and was_running:
            for ch in task.channels:
                if ch.output is not None:  # type: ignore[attr-defined]
                    ch.output.replace(None, self.clock())  # type: ignore[attr-defined]
        if task.watchdog is not None:
            task.watchdog.fed_at = math.nan  # the timer stops; an expiry stays until cleared
        if not task.is_input and task.hw_timed and was_running:
            # DAQmx discards the buffer content of a stopped generation
            task.written = task.generated = task.regen_len = 0
            if task.output_buffer is None:
                task.buf = None

    def _running_ai(self) -> VirtualTask | None:
        for t in self._tasks.values():
            if t.kind == "ai" and t.running and t.hw_timed and t.error is None:
                return t
        return None

    def finished(self, task: VirtualTask) -> bool:
        """A finite task that has acquired or generated all its samples."""
        if not (task.running and task.hw_timed and task.finite):
            return False
        if task.start_trigger.retriggerable:
            return False
        if task.is_input:
            return task.acquired >= task.end_sample
        return task.generated >= task.timing.samps_per_chan

    def is_task_done(self, task_name: str) -> bool:
        with self.lock:
            task = self.task(task_name)
            self.advance()
            task.check()
            if task.kind == "co" and task.running:  # a finite train is done after its pulses
                ends = [ch.output.train.end_s for ch in task.channels if ch.output.train]  # type: ignore[attr-defined]
                return all(end <= self.clock() for end in ends)
            if not task.running or not task.hw_timed:
                return True
            return self.finished(task)

    # -- the clock -----------------------------------------------------------------------

    def advance(self) -> None:
        """Bring every running task up to now: triggers, acquisition, generation, events.

        A watchdog expiry due before now is taken at its own time: the card is brought up
        to it, the lines take their expiration states, and then the card goes on to now."""
        now = self.clock()
        for _ in range(64):  # bounded: each pass expires one watchdog
            due = self.next_watchdog_expiry(now)
            if due is None:
                break
            self._advance_to(due[0])
            self.expire_watchdog(due[1], due[0])
        self._advance_to(now)

    def _advance_to(self, now: float) -> None:
        ai = self._running_ai()
        if ai is not None:
            self._advance_input(ai, now)
        for task in list(self._tasks.values()):
            if not task.running or not task.hw_timed or task.error is not None:
                continue
            if task.kind in ("ci", "co"):
                continue  # counters are read on demand from their pulse trains (counting.py)
            if task.kind == "di":
                self._advance_input(task, now)
            elif not task.is_input:
                if task.armed:  # a trigger found now: its samples up to now go out now too
                    self._try_fire_start(task, now)
                    if task.armed:
                        continue
                if ai is not None and self._follows_ai(task) and not self._ai_clock_ended(ai, task):
                    continue  # moved in _convert_ai, edge by edge with the AI clock
                target = int((now - task.t0) * task.timing.rate_Hz + 1e-9)
                if task.finite:
                    target = min(target, task.timing.samps_per_chan)
                if target > task.generated:
                    self._generate(task, task.generated + np.arange(target - task.generated))
        for task in self._tasks.values():
            self._post_events(task)

    # -- input -----------------------------------------------------------------------------

    def _advance_input(self, task: VirtualTask, now: float) -> None:
        rate = task.timing.rate_Hz
        for _ in range(10_000):  # one pass per retrigger; bounded
            if task.error is not None:
                return
            if task.armed:
                self._try_fire_start(task, now)
                if task.armed:
                    if task.start_trigger.trig_type in (TRIG_ANLG_EDGE, TRIG_ANLG_WIN):
                        self._watch_analog_start(task, now)
                    if task.armed:
                        return
            target = int((now - task.t0) * rate + 1e-9)
            target = int(min(target, task.end_sample))
            while task.acquired < target and task.error is None:
                self._acquire(task, min(target - task.acquired, self._max_chunk))
                target = int(min(target, task.end_sample))
            if (
                task.start_trigger.retriggerable
                and task.finite
                and task.acquired >= task.end_sample
                and task.error is None
            ):
                task.armed = True
                task.t_start = task.t0 + task.acquired / rate
                task.end_sample = math.inf
                continue
            return

    def _room(self, task: VirtualTask) -> int:
        assert task.buf is not None
        cap = task.buf.shape[1]
        if task.read_props.get("overwrite") == OVERWRITE or (
            task.ref_trigger.enabled and task.ref_trigger_at is None
        ):
            return cap
        return cap - (task.acquired - task.read_pos)

    def _acquire(self, task: VirtualTask, n: int) -> None:
        """The next n clock edges of an input task, converted and stored in its buffer."""
        assert task.buf is not None
        n = min(n, self._room(task))
        if n <= 0:
            task.fail(E.SAMPLES_NO_LONGER_AVAILABLE)  # the buffer is full of unread samples
            self._done(task)
            return
        y = self._convert(task, task.acquired, n, follow=True)
        if y is None:
            return
        start = task.acquired
        if task.ref_trigger.enabled and task.ref_trigger_at is None:
            k = self._find_ref_trigger(task, y, start)
            if k is not None:
                task.ref_trigger_at = k
                task.read_pos = k - task.ref_trigger.pretrig_samples
                task.first_sample = task.read_pos
                task.end_sample = k + task.timing.samps_per_chan - task.ref_trigger.pretrig_samples
                keep = int(min(n, task.end_sample - start))
                y, n = y[:, :keep], keep
        ring_put(task.buf, start, y)
        task.acquired += n
        if task.ref_trigger.enabled and task.ref_trigger_at is None:
            task.read_pos = max(task.read_pos, task.acquired - task.ref_trigger.pretrig_samples)
        if task.kind == "ai":
            pending = getattr(self.source, "pending_daq_fault", None)
            if callable(pending):
                self._inject(pending(task.acquired / task.timing.rate_Hz), task)

    def _convert(self, task: VirtualTask, first: int, n: int, follow: bool) -> np.ndarray | None:
        """Samples first..first+n of an input task: AI volts or DI line values."""
        if task.kind == "di":
            return self._convert_di(task, first + np.arange(n))
        ao_V = np.repeat(self.ao_pin_V[:, None], n, axis=1)
        if follow and task.hw_timed:
            self._drive_followers(task, first, n, ao_V)
        try:
            return self._convert_ai(task, ao_V, first + np.arange(n))
        except Exception as exc:  # the plant could not answer: fail the task, not the server
            task.fail(E.DEV_CANNOT_BE_ACCESSED, f"The virtual bench failed: {exc}")
            self._done(task)
            return None

    def _drive_followers(self, ai: VirtualTask, first: int, n: int, ao_V: np.ndarray) -> None:
        """Output tasks that follow the AI clock: their samples at AI edges first..first+n."""
        k = first + np.arange(n)
        rate = ai.timing.rate_Hz
        for out in self._tasks.values():
            if out.is_input or not out.running or not out.hw_timed or out.armed:
                continue
            if out.error is not None or not self._follows_ai(out):
                continue
            if self._uses_ai_clock(out):
                j = k - out.edge0
            else:  # own clock from the AI start trigger: same timebase, its own rate
                j = np.floor((k / rate) * out.timing.rate_Hz + 1e-9).astype(np.int64) - out.edge0
            sel = j >= 0
            if not sel.any():
                continue
            first_j = int(np.argmax(sel))
            js = j[first_j:]
            vals, m = self._generate(out, js)
            if out.kind == "ao":
                for row, pin in enumerate(out.pins):
                    seg = ao_V[pin, first_j:]
                    seg[:m] = vals[row, :m]
                    if m < len(js):
                        seg[m:] = self.ao_pin_V[pin]

    def _convert_ai(self, task: VirtualTask, ao_V: np.ndarray, samples: np.ndarray) -> np.ndarray:
        n = ao_V.shape[1]
        chans = task.analog
        pins = [c.pin for c in chans]
        wired = [c.loopback_ao < 0 and is_wired(self.source, c.pin) for c in chans]
        y = np.zeros((len(chans), n))
        if any(wired) or task.hw_timed:
            # the plant steps on every AI clock edge, whichever pins are scanned
            scan = [p for p, w in zip(pins, wired, strict=True) if w]
            set_lines = getattr(self.source, "set_lines", None)
            if callable(set_lines):  # what the DIO lines drive (undriven: the pull-downs)
                set_lines(self.line_out * self.line_driven)
            got = (
                np.asarray(self.source(ao_V, scan), dtype=float) if scan or task.hw_timed else None
            )
            if got is not None and got.shape != (len(scan), n):
                raise RuntimeError(
                    f"signal source gave shape {got.shape}, expected {(len(scan), n)}"
                )
            rows = iter(range(len(scan)))
            for i, w in enumerate(wired):
                if w and got is not None:
                    y[i] = got[next(rows)]
        for i, ch in enumerate(chans):
            if ch.loopback_ao >= 0:
                y[i] = ao_V[ch.loopback_ao]
            elif not wired[i] and self.unwired_ai == "simulated":
                y[i] = simulated_ai(ch.requested_min_V, ch.requested_max_V, samples, self._rng)
                continue
            if self.noise_V > 0:
                y[i] += self._rng.normal(0.0, self.noise_V, n)
            np.clip(y[i], -ch.range_V * 1.02, ch.range_V * 1.02, out=y[i])
        return y

    def _convert_di(self, task: VirtualTask, samples: np.ndarray) -> np.ndarray:
        """Per channel: the line values packed LSB-first (bit i = the channel's i-th line)."""
        out = np.zeros((len(task.channels), samples.size), dtype=np.uint32)
        for row, ch in enumerate(task.digital):
            for bit, (port, line) in enumerate(ch.lines):
                if self.line_driven[port, line]:
                    vals = np.full(samples.size, int(self.line_out[port, line]), dtype=np.uint32)
                elif self.unwired_ai == "simulated":
                    vals = simulated_lines([line], samples)[0].astype(np.uint32)
                else:
                    vals = np.zeros(samples.size, dtype=np.uint32)  # the lines' pull-down
                out[row] |= vals << np.uint32(bit)
        return out

    def _inject(self, fault: str | None, ai: VirtualTask) -> None:
        """A DAQ fault scheduled on the plant (drivers/sim/faults.py), raised as DAQmx would."""
        if fault == "buffer-overrun":
            ai.fail(E.SAMPLES_NO_LONGER_AVAILABLE)
        elif fault == "output-underrun":
            for out in self._tasks.values():
                if out.kind == "ao" and out.running and out.hw_timed:
                    out.fail(E.GEN_STOPPED_TO_PREVENT_REGEN_OF_OLD_SAMPLES)
        elif fault == "device-missing":
            self.remove()
        # "driver-missing" has no meaning behind a device server: the client's machine
        # needs no driver for gRPC. It is raised by the in-process simulated DAQ only.

    # -- output ------------------------------------------------------------------------------

    def _generate(self, out: VirtualTask, js: np.ndarray) -> tuple[np.ndarray, int]:
        """Output samples `js` (increasing, from out.generated on); underflow stops the task.

        Returns the values (n_ch, len(js)) and how many of them were generated; the pins or
        lines then hold the last generated value.
        """
        assert out.buf is not None
        n_js = len(js)
        if n_js == 0:
            return np.empty((len(out.channels), 0)), 0
        if out.finite:
            js = js[js < out.timing.samps_per_chan]
            n_js = len(js)
            if n_js == 0:
                return np.empty((len(out.channels), 0)), 0
        if out.write_props.get("regen_mode", ALLOW_REGEN) == ALLOW_REGEN:
            m, period = n_js, max(out.regen_len, 1)
        else:
            m = int(np.searchsorted(js, out.written, side="left"))  # js < written are present
            period = out.buf.shape[1]
        if not m:
            vals = np.empty((len(out.channels), 0))
        elif int(js[m - 1]) - int(js[0]) == m - 1:  # consecutive samples: slices
            vals = ring_get(out.buf, int(js[0]), m, period)
        else:
            vals = out.buf[:, js[:m] % period]
        if m:
            out.generated = int(js[m - 1]) + 1
            self._apply_output(out, vals[:, m - 1])
        if m < n_js:
            out.generated = out.written
            out.fail(E.GEN_STOPPED_TO_PREVENT_REGEN_OF_OLD_SAMPLES)
            self._done(out)
        elif out.finite and out.generated >= out.timing.samps_per_chan:
            self._done(out)
        return vals, m

    def _apply_output(self, out: VirtualTask, values: np.ndarray) -> None:
        """The pins or lines of an output task take one sample per channel."""
        if out.kind == "ao":
            for row, pin in enumerate(out.pins):
                self.ao_pin_V[pin] = values[row]
            return
        now = self.clock()
        for row, ch in enumerate(out.digital):
            word = int(values[row])
            for bit, (port, line) in enumerate(ch.lines):
                level = (word >> bit) & 1
                self._set_line(port, line, level, now)

    def _set_line(self, port: int, line: int, level: int, now: float) -> None:
        old = (int(self.line_out[port, line]), bool(self.line_driven[port, line]))
        self.line_out[port, line] = level
        self.line_driven[port, line] = True
        if port >= 1 and old != (level, True):
            pfi = (port - 1) * 8 + line
            before = old[0] if old[1] else 0  # undriven PFI lines rest low (pull-down)
            if before != level:
                self.pfi_edges.append((now, pfi, level))
                del self.pfi_edges[:-4096]


__all__ = ["READ_ALL_AVAILABLE", "VirtualDevice"]
