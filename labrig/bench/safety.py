"""The high-voltage guard: every AO block passes here before the DAQ sees it.

`Guard.command(hv_V)` checks a block of planned amplifier *output* volts against the bench
limits (max |HV|, unipolar, max dV/dt, max current C·dV/dt into the load capacitance, and
the max true field through the model's equilibrium) and returns the AO volts (HV / gain).
A violation is refused whole — nothing of the block reaches the DAQ — with one line saying
which limit, by how much, and where. DC changes go through `ramp`. The monitors are compared
with the command block by block in `MonitorCheck`. `SafeState` writes 0 V on demand and
stops the DAQ.

Ending a run (docs/decisions/0008-shutdown-path.md): whatever drives the output registers a
`StopControl` with `driving(...)` while it runs. `exit_guard` turns every terminating signal
Python can catch (`CATCHABLE_SIGNALS`: SIGINT, SIGTERM, SIGHUP, SIGQUIT; SIGBREAK and the
console's close, logoff and shutdown events on Windows, labrig/bench/console_control.py)
into *requests* on it: the first signal asks for a ramped stop (the handler only sets a
field), a second one gives 0 V at once (from a helper thread, never from the handler
itself), and the interrupt is raised when the guarded block ends, after the ramp, so no file
is torn mid-write. A third signal raises at once, and so does a first one while nothing
drives the output. The guard also runs the safe state from `finally` and `atexit`. What no
handler can catch (SIGKILL, a crash, a frozen PC, power loss) leaves the DAC at its last
value: that is the hardware dead-man's part (docs/measuring.md).
"""

from __future__ import annotations

import _thread
import atexit
import contextlib
import logging
import math
import os
import signal
import sys
import threading
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from types import FrameType
from typing import Protocol, runtime_checkable

import numpy as np

from labrig.bench import console_control
from labrig.drivers.daq import Daq, DaqState

log = logging.getLogger(__name__)


class GuardViolation(ValueError):
    """A planned block would break a bench limit; nothing of it was written."""


class MonitorMismatch(RuntimeError):
    """The amplifier's monitors disagree with the command (wiring, interlock, breakdown).

    `overcurrent` is set when the current limit was exceeded: the output must then drop at
    once, not ramp.
    """

    def __init__(self, message: str, overcurrent: bool = False) -> None:
        super().__init__(message)
        self.overcurrent = overcurrent


@dataclass(frozen=True)
class Limits:
    """Bench limits on the amplifier output, from the bench configuration."""

    max_hv_V: float
    max_slew_V_per_s: float
    max_current_A: float
    load_capacitance_F: float
    dc_ramp_V_per_s: float
    unipolar: bool = True
    max_field_V_per_m: float | None = None


class Guard:
    """Checks planned HV blocks and turns them into AO volts (the only path to the DAQ)."""

    def __init__(
        self,
        limits: Limits,
        gain_V_per_V: float,
        sample_rate_Hz: float,
        field_limit_hv_V: float | None = None,
    ) -> None:
        """`field_limit_hv_V`: the DC voltage at which the equilibrium reaches the field limit
        (from `models.max_dc_for_field`); the effective |HV| limit is the lower of the two."""
        self.limits = limits
        self.gain = gain_V_per_V
        self.sample_rate_Hz = sample_rate_Hz
        self.max_hv_V = min(limits.max_hv_V, field_limit_hv_V or math.inf)
        self._why_max = (
            "the true-field limit" if self.max_hv_V < limits.max_hv_V else "the bench limit"
        )
        self.last_hv_V = 0.0  # the last sample accepted: continuity across blocks

    def at_zero(self) -> None:
        """The output is at 0 V now (the safe state wrote it): the next block starts there."""
        self.last_hv_V = 0.0

    def check_at_zero(self) -> None:
        """Refuse a start while the output is not known to be at 0 V (a run starts there)."""
        if self.last_hv_V != 0.0:
            raise GuardViolation(
                f"the output was last commanded to {self.last_hv_V:.0f} V and is not known to "
                "be at 0 V (the last 0 V write did not reach the DAQ); check the DAQ and open "
                "the bench again"
            )

    def command(self, hv_V: np.ndarray) -> np.ndarray:
        """Check one block of HV samples and return it as AO volts."""
        hv = np.asarray(hv_V, dtype=float)
        if hv.ndim != 1 or hv.size == 0:
            raise GuardViolation(f"an HV block must be a non-empty 1-D array, got {hv.shape}")
        if not np.all(np.isfinite(hv)):
            raise GuardViolation("the HV block holds NaN or inf")
        lim = self.limits
        peak = float(np.max(np.abs(hv)))
        if peak > self.max_hv_V * (1 + 1e-12):
            i = int(np.argmax(np.abs(hv)))
            raise GuardViolation(
                f"|HV| {peak:.1f} V at sample {i} exceeds {self._why_max} {self.max_hv_V:.1f} V "
                f"by {peak - self.max_hv_V:.1f} V"
            )
        low = float(hv.min())
        if lim.unipolar and low < 0:
            raise GuardViolation(f"HV {low:.1f} V is negative; the bench is unipolar")
        steps = np.diff(hv, prepend=self.last_hv_V)
        slew = float(np.max(np.abs(steps))) * self.sample_rate_Hz
        if slew > lim.max_slew_V_per_s * (1 + 1e-9):
            raise GuardViolation(
                f"dV/dt {slew:.4g} V/s exceeds the limit {lim.max_slew_V_per_s:.4g} V/s "
                f"(×{slew / lim.max_slew_V_per_s:.4g}); ramp the change"
            )
        current = lim.load_capacitance_F * slew
        if current > lim.max_current_A * (1 + 1e-9):
            raise GuardViolation(
                f"current C·dV/dt = {current * 1e3:.3g} mA into {lim.load_capacitance_F * 1e12:.0f}"
                f" pF exceeds the limit {lim.max_current_A * 1e3:.3g} mA "
                f"(×{current / lim.max_current_A:.4g})"
            )
        self.last_hv_V = float(hv[-1])
        return hv / self.gain

    def ramp(self, from_V: float, to_V: float) -> np.ndarray:
        """HV samples that move from one DC level to another at the configured ramp rate."""
        rate = self.limits.dc_ramp_V_per_s
        n = max(1, math.ceil(abs(to_V - from_V) / rate * self.sample_rate_Hz))
        return np.linspace(from_V, to_V, n + 1)[1:]

    def check_setpoint(self, dc_V: float, ac_V: float, freq_hz: float) -> None:
        """Refuse a drive Φ_DC + Φ_AC sin 2πft before it starts (one line saying why).

        The peak slew is the sine's 2πf·Φ_AC plus the DC and AC ramps that run with it on
        start and resume; the current is C times that.
        """
        lim = self.limits
        if dc_V + ac_V > self.max_hv_V:
            raise GuardViolation(
                f"DC {dc_V:g} V + AC {ac_V:g} V = {dc_V + ac_V:g} V exceeds {self._why_max} "
                f"{self.max_hv_V:.0f} V"
            )
        if lim.unipolar and ac_V > dc_V:
            raise GuardViolation(
                f"AC {ac_V:g} V above DC {dc_V:g} V would go negative; the bench is unipolar"
            )
        # the sine's slew, plus the DC and AC ramps (they run together on start and resume)
        slew = 2.0 * math.pi * freq_hz * ac_V + 2.0 * lim.dc_ramp_V_per_s
        if slew > lim.max_slew_V_per_s:
            raise GuardViolation(
                f"{ac_V:g} V at {freq_hz:g} Hz slews {slew:.3g} V/s, above the limit "
                f"{lim.max_slew_V_per_s:.3g} V/s"
            )
        current = lim.load_capacitance_F * slew
        if current > lim.max_current_A:
            raise GuardViolation(
                f"{ac_V:g} V at {freq_hz:g} Hz draws {current * 1e3:.3g} mA into "
                f"{lim.load_capacitance_F * 1e9:.3g} nF, above the limit "
                f"{lim.max_current_A * 1e3:.3g} mA"
            )

    def max_ac_V(self, dc_V: float) -> float:
        """The largest AC amplitude allowed on top of `dc_V` (range and unipolarity)."""
        room = self.max_hv_V - dc_V
        return max(0.0, min(room, dc_V) if self.limits.unipolar else room)


@dataclass(frozen=True)
class MonitorCheck:
    """Compares the amplifier monitors with the command, block by block.

    The monitor lags the command by `delay_samples` (amplifier and filter delay, from
    configuration); the HV may differ by `hv_tolerance_V` + `hv_tolerance_fraction`·|HV|.
    The current may not exceed `current_limit_A` (a spike means breakdown).
    """

    hv_tolerance_V: float
    hv_tolerance_fraction: float
    delay_samples: int
    current_limit_A: float

    def check(
        self, command_hv_V: np.ndarray, monitor_hv_V: np.ndarray, current_A: np.ndarray
    ) -> None:
        """Raise `MonitorMismatch` with what the monitors show, in one line.

        A breakdown and an opened interlock both collapse the HV, and both can drive the
        current past its limit, so the cause is told from the current's sign at its first
        sample past the limit (`film_discharging`): against the drive's polarity it is the
        film's charge flowing back through the amplifier as its output falls (an interlock
        that opened under load, an amplifier disabled; `overcurrent` False: the drive ramps
        down, harmless with the output off); with the polarity it is the amplifier sourcing
        into a puncture (a breakdown; `overcurrent` True: 0 V at once).
        """
        over_at = np.flatnonzero(np.abs(current_A) > self.current_limit_A)
        peak = float(np.max(np.abs(current_A)))
        d = self.delay_samples
        discharge = False
        if over_at.size:  # the command the output was following at that sample
            first = int(over_at[0])
            drive = command_hv_V[min(max(first - d, 0), len(command_hv_V) - 1)]
            discharge = film_discharging(drive, current_A[first])
        current_text = (
            f"amplifier current {peak * 1e3:.2f} mA exceeds {self.current_limit_A * 1e3:.2f} mA"
        )
        discharge_text = (
            f"the current monitor reads {peak * 1e3:.2f} mA flowing back out of the film (its "
            "discharge through the amplifier as the output falls): interlock open or amplifier "
            "disabled under load, not a breakdown"
        )
        cmd = command_hv_V[: len(command_hv_V) - d] if d else command_hv_V
        mon = monitor_hv_V[d:]
        error = np.abs(mon - cmd)
        allowed = self.hv_tolerance_V + self.hv_tolerance_fraction * np.abs(cmd)
        if np.any(error > allowed):
            i = int(np.argmax(error - allowed))
            hv_text = (
                f"HV monitor reads {mon[i]:.0f} V where {cmd[i]:.0f} V was commanded "
                f"(off by {error[i]:.0f} V, tolerance {allowed[i]:.0f} V)"
            )
            if discharge:
                raise MonitorMismatch(f"{hv_text} and {discharge_text}")
            if over_at.size:
                raise MonitorMismatch(
                    f"{hv_text} and {current_text}: overcurrent — breakdown of the actuator "
                    "(the amplifier sources into it as the HV collapses)",
                    overcurrent=True,
                )
            raise MonitorMismatch(f"{hv_text}: interlock open, amplifier disabled or wiring fault")
        if discharge:
            raise MonitorMismatch(f"HV monitor falling: {discharge_text}")
        if over_at.size:
            raise MonitorMismatch(
                f"{current_text}: overcurrent (possible breakdown of the actuator)",
                overcurrent=True,
            )


def film_discharging(drive_hv_V: float, current_A: float) -> bool:
    """Whether a current is the film's charge flowing back out through the amplifier: it
    runs against the polarity of the drive (the output fell below the film's voltage). A
    breakdown draws current *with* the polarity instead: the amplifier sources into the
    puncture."""
    return float(current_A) * float(drive_hv_V) < 0


class SafeState:
    """Brings the amplifier input to 0 V and stops the DAQ; safe to call many times.

    The 0 V write happens however `stop()` fails, and afterwards the guard (if given) is
    told the output is at 0 V, so the next run starts from there. `emergency()` also
    latches: until `rearm()` (the next stream's start) `write_step` refuses, so a ramp the
    owner thread writes on demand can never raise the output again after an emergency stop
    from another thread wrote 0 V.
    """

    def __init__(self, daq: Daq, guard: Guard | None = None) -> None:
        self.daq = daq
        self.guard = guard
        # Re-entrant: the owner thread may already hold it (a second Ctrl-C while it is
        # inside), and a plain lock would deadlock there.
        self._lock = threading.RLock()
        self.latched = False

    def __call__(self) -> None:
        with self._lock:
            if self.daq.state is DaqState.CLOSED or self.daq.config is None:
                return
            n_ao = len(self.daq.config.ao)
            try:
                self.daq.stop()
            except Exception as exc:  # the 0 V write below must still happen
                log.warning("stopping the DAQ failed: %s", exc)
            finally:  # ... even when stop() raised something else
                self.daq.write_now([0.0] * n_ao)
            if self.guard is not None:
                self.guard.at_zero()

    def emergency(self) -> None:
        """0 V now, and latch: no on-demand step may follow it."""
        with self._lock:
            self.latched = True
            self()

    def write_step(self, ao_V: Sequence[float]) -> bool:
        """One on-demand step of a ramp-down, unless an emergency stop has latched 0 V."""
        with self._lock:
            if self.latched:
                return False
            self.daq.write_now(ao_V)
            return True

    def rearm(self) -> None:
        """A new stream starts: the latch of an earlier emergency stop is released."""
        with self._lock:
            self.latched = False


@runtime_checkable
class Stoppable(Protocol):
    """Something that drives the output and can be asked to end (from any thread)."""

    def request_stop(self, reason: str) -> None:
        """Ramp down and end soon; quick and lock-free (a signal handler calls it)."""
        ...

    def emergency_stop(self, reason: str = "emergency stop") -> None:
        """0 V at once; thread-safe, but never called from the owner's signal handler."""
        ...


class StopControl:
    """The requests made of one run that drives the output: a ramped stop, or 0 V at once.

    The owner thread polls `reason` and `emergency`; any thread may ask. `request_stop`
    only sets a field (the first reason stays). `emergency_stop` sets the flag first, then
    writes 0 V through the safe state (its lock serialises that with the owner's calls), so
    the owner's next DAQ call fails and it knows why.
    """

    def __init__(self, safe_state: Callable[[], None]) -> None:
        self.safe_state = safe_state
        self.reason: str | None = None
        self.emergency = False

    def request_stop(self, reason: str) -> None:
        if self.reason is None:
            self.reason = reason

    def emergency_stop(self, reason: str = "emergency stop") -> None:
        self.emergency = True
        self.reason = reason if self.reason is None else f"{self.reason}; then {reason}"
        latch = getattr(self.safe_state, "emergency", None)
        (latch if callable(latch) else self.safe_state)()


class Terminated(SystemExit):
    """A terminating signal other than SIGINT ended the program, after the safe state.

    The exit code is 128 + the signal's number (143 for SIGTERM, 129 SIGHUP, 131 SIGQUIT);
    `name` is what caught it (the signal's name, or a Windows console event's).
    """

    def __init__(self, signum: int, name: str | None = None) -> None:
        super().__init__(128 + signum)
        self.signum = signum
        self.name = name or signal.Signals(signum).name


def exit_reason(exc: SystemExit) -> str:
    """The reason a run records when a `SystemExit` ends it: the signal's name when a
    signal caused it (`Terminated`), else the exit code."""
    if isinstance(exc, Terminated):
        return f"terminated ({exc.name})"
    return f"terminated (exit {exc.code})"


#: Every terminating signal a handler can catch on this platform (SIGKILL and SIGSTOP
#: cannot be caught; SIGBREAK is Windows' Ctrl-Break).
CATCHABLE_SIGNALS: tuple[signal.Signals, ...] = tuple(
    getattr(signal, name)
    for name in ("SIGINT", "SIGTERM", "SIGHUP", "SIGQUIT", "SIGBREAK")
    if hasattr(signal, name)
)

#: The signal a Windows console event reaches the main thread as (SIGBREAK there; SIGTERM
#: where there is none, so that a test elsewhere runs the same path).
CONSOLE_SIGNAL: signal.Signals = getattr(signal, "SIGBREAK", signal.SIGTERM)

#: What drives the output right now, in any thread (appends and removes are atomic).
_driving: list[Stoppable] = []


@dataclass(frozen=True)
class _Caught:
    """One delivery: the signal's number and the name it is recorded under."""

    signum: int
    name: str


def _reason(caught: _Caught) -> str:
    if caught.signum == signal.SIGINT:
        return f"interrupted ({caught.name})"
    return f"terminated ({caught.name})"


def _interrupt(caught: _Caught) -> BaseException:
    if caught.signum == signal.SIGINT:
        return KeyboardInterrupt()
    return Terminated(caught.signum, caught.name)


class _Signals:
    """The process's signal routing while a guard is active in the main thread.

    Python runs a handler once however many times its signal arrived before the main thread
    got to it (two Ctrl-C 5 ms apart while it is inside a long C call), so the handler also
    counts the deliveries through the wakeup fd, where the C-level handler writes one byte
    per delivery.

    `console_handler` is the Windows console handler routine (labrig/bench/console_control.py)
    while the routing is installed: registered with the system on Windows, and callable
    with a control code anywhere (a test does that). It hands its event to the main thread
    as `CONSOLE_SIGNAL`, under the event's name, so the event takes the very path a signal
    takes.
    """

    def __init__(self) -> None:
        self.depth = 0
        self.previous: dict[int, object] = {}
        self.received: list[_Caught] = []
        self.safe_states: list[Callable[[], None]] = []
        self.wakeup: tuple[int, int, int] | None = None  # read end, write end, previous fd
        self._counted: dict[int, int] = {}
        self._console_names: list[str] = []  # console events on their way to the main thread
        self.finished = threading.Event()  # the program is exiting (set at exit)
        self.console_handler: Callable[[int], bool] | None = None
        self._remove_console: Callable[[], None] | None = None
        atexit.register(self.finished.set)

    def first_reason(self) -> str | None:
        return _reason(self.received[0]) if self.received else None

    def install(self) -> None:
        self.received = []
        self._counted = {}
        self._console_names = []
        for sig in CATCHABLE_SIGNALS:
            self.previous[sig] = signal.signal(sig, self.handler)
        self.console_handler = console_control.console_handler(
            self._deliver_console_event, self.finished, self._drop_from_console
        )
        if sys.platform == "win32":
            self._remove_console = console_control.register(self.console_handler)
        r, w = os.pipe()
        os.set_blocking(r, False)
        os.set_blocking(w, False)
        try:
            previous = signal.set_wakeup_fd(w, warn_on_full_buffer=False)
        except ValueError:  # not possible here: count one delivery per handler call
            os.close(r)
            os.close(w)
            return
        self.wakeup = (r, w, previous)

    def uninstall(self) -> None:
        if self._remove_console is not None:
            self._remove_console()
            self._remove_console = None
        self.console_handler = None
        for sig, handler in self.previous.items():
            signal.signal(sig, handler)  # type: ignore[arg-type]
        self.previous.clear()
        self.received = []
        if self.wakeup is not None:
            r, w, previous = self.wakeup
            self.wakeup = None
            signal.set_wakeup_fd(previous)
            os.close(r)
            os.close(w)

    def _deliveries(self, signum: int) -> int:
        """How many times `signum` arrived since the handler last ran (at least once)."""
        if self.wakeup is not None:
            while True:
                try:
                    data = os.read(self.wakeup[0], 512)
                except (BlockingIOError, OSError):
                    break
                if not data:
                    break
                for byte in data:
                    self._counted[byte] = self._counted.get(byte, 0) + 1
        return max(1, self._counted.pop(signum, 0))

    def _deliver_console_event(self, name: str) -> None:
        """From the console handler's thread: the main thread gets `CONSOLE_SIGNAL`, and
        its handler records it under `name`."""
        self._console_names.append(name)
        _thread.interrupt_main(CONSOLE_SIGNAL)

    def _drop_from_console(self, why: str) -> None:
        """From the console handler's thread, when the ramp cannot end in time: 0 V now."""
        _drop_now(tuple(_driving), tuple(self.safe_states), why)

    def _name(self, signum: int) -> str:
        if signum == CONSOLE_SIGNAL and self._console_names:
            return self._console_names.pop(0)
        return signal.Signals(signum).name

    def handler(self, signum: int, frame: FrameType | None) -> None:
        for _ in range(self._deliveries(signum)):
            self._one(_Caught(signum, self._name(signum)))

    def _one(self, caught: _Caught) -> None:
        """First signal: ask what drives the output for a ramped stop (raise at once when
        nothing does). Second: 0 V at once (a helper thread does the DAQ work; this thread
        may be inside a DAQ call). Third: raise now."""
        self.received.append(caught)
        targets = tuple(_driving)
        if len(self.received) == 1:
            if not targets:
                raise _interrupt(caught)
            for target in targets:
                target.request_stop(_reason(caught))
        elif len(self.received) == 2:
            why = f"0 V at once on a second {caught.name}"
            threading.Thread(
                target=_drop_now,
                args=(targets, tuple(self.safe_states), why),
                name="labrig-0V",
                daemon=True,
            ).start()
        else:
            raise _interrupt(self.received[0])


def _drop_now(targets: tuple[Stoppable, ...], safe_states: tuple, why: str) -> None:
    try:
        for target in targets:
            target.emergency_stop(why)
        if not targets:
            for safe_state in safe_states:
                safe_state()
    except Exception as exc:  # nothing to report to: the owner's next call fails anyway
        log.warning("0 V on the second signal failed: %s", exc)


_signals = _Signals()


@contextlib.contextmanager
def driving(target: Stoppable) -> Iterator[None]:
    """While inside, signals that `exit_guard` catches are requests to `target`.

    A signal that arrived before (while nothing was driving) is passed on at once."""
    _driving.append(target)
    try:
        pending = _signals.first_reason()
        if pending is not None:
            target.request_stop(pending)
        yield
    finally:
        _driving.remove(target)


def raise_if_interrupted() -> None:
    """Raise the interrupt a signal asked for (a loop between runs checks this)."""
    if _signals.received:
        raise _interrupt(_signals.received[0])


@contextlib.contextmanager
def signal_requests(safe_state: Callable[[], None] | None = None) -> Iterator[None]:
    """Terminating signals become stop requests (see the module docstring) inside the block.

    Nests: the outermost block installs the handlers and restores the previous ones. When a
    signal arrived, leaving a block raises KeyboardInterrupt (SIGINT) or `Terminated` (any other),
    unless an exception is leaving it already. Outside the main thread it does nothing
    (Python runs signal handlers in the main thread only).
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    state = _signals
    if state.depth == 0:
        state.install()
    state.depth += 1
    if safe_state is not None:
        state.safe_states.append(safe_state)
    leaving: BaseException | None = None
    try:
        yield
    except BaseException as exc:
        leaving = exc
        raise
    finally:
        if safe_state is not None:
            state.safe_states.remove(safe_state)
        state.depth -= 1
        received = list(state.received)
        if state.depth == 0:
            state.uninstall()
        if received and leaving is None:
            raise _interrupt(received[0])


@contextlib.contextmanager
def exit_guard(safe_state: Callable[[], None]) -> Iterator[None]:
    """Run `safe_state` on leaving the block however it is left, and at exit; route signals.

    Inside, the first terminating signal (`CATCHABLE_SIGNALS`, and the Windows console's
    events) asks whatever is `driving` the output to ramp down and end; the block then ends
    with KeyboardInterrupt (SIGINT) or `Terminated` (any other: a SystemExit with code
    128 + the signal's number) after the output is at 0 V, so `finally` blocks further up
    still run. Handlers are restored afterwards.
    """
    atexit.register(safe_state)
    with signal_requests(safe_state):
        try:
            yield
        finally:
            try:
                safe_state()
            finally:
                atexit.unregister(safe_state)
