"""The run engine: a plan on a bench, one stream of records, 0 V on every way out.

States: idle → running ⇄ paused → (aborting) → done. For each `PointRequest` the engine sets
the drive, waits for the commanded change to reach the read side, settles (the plan's rule,
then until successive lock-in estimates agree), integrates whole cycles until the
uncertainty target is met, and emits a `Point`. Every block goes to the raw sinks (session
file, GUI ring buffer) as it is read. `pause()` ramps to 0 V and `resume()` repeats the
current point; `abort()` ramps down and ends the run; `emergency_stop()` writes 0 V at once
from any thread. A laser fault, a monitor mismatch, an overcurrent, a DAQ fault, a sink
that fails (a full disk under the session file) or an exception ends the run with its
reason. Every way out goes through `labrig.measure.shutdown.shut_down` (ramped where it
can be, dropped by design on an overcurrent or an emergency stop), then the run writes an
`ending` event and its `stop` event, whose status is always the run's exit status.
While it runs, the engine is `driving` the output: a signal caught by `exit_guard` asks it
to stop (labrig/bench/safety.py).
"""

from __future__ import annotations

import contextlib
import logging
import math
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from enum import Enum

import numpy as np

from labrig.bench.instruments import Bench
from labrig.bench.safety import (
    GuardViolation,
    MonitorMismatch,
    StopControl,
    driving,
    exit_reason,
)
from labrig.drivers.daq import DaqFault, DaqStateError
from labrig.measure.acquisition import Acquisition, Block
from labrig.measure.block_plan import BlockPlan, PlanStop
from labrig.measure.drive import DriveGenerator
from labrig.measure.lockin import Harmonics, analyse_many, hv_lag_rad, transfer_stderr
from labrig.measure.shutdown import Shutdown, shut_down
from labrig.measure.sweep import Plan, PointRequest
from labrig.session.errors import StorageError
from labrig.session.records import (
    Ending,
    Event,
    ExitStatus,
    Point,
    Record,
    SessionStart,
    SessionStop,
)

log = logging.getLogger(__name__)

RecordSink = Callable[[Record], None]
BlockSink = Callable[[Block], None]


class EngineState(Enum):
    IDLE = "idle"
    RUNNING = "running"
    PAUSED = "paused"
    ABORTING = "aborting"
    DONE = "done"


class _Stop(Exception):
    """Internal: end the run with this status and reason."""

    def __init__(
        self,
        status: ExitStatus,
        reason: str,
        drop: str | None = None,
        cause: BaseException | None = None,
    ) -> None:
        super().__init__(reason)
        self.status = status
        self.reason = reason
        self.drop = drop  # "overcurrent" or "emergency stop": 0 V at once, no ramp
        self.cause = cause  # raised again once the output is at 0 V (a failed sink)


class _Repeat(Exception):
    """Internal: the point was interrupted by a pause; measure it again."""


@dataclass
class RunResult:
    exit_status: ExitStatus
    reason: str
    points: list[Point] = field(default_factory=list)
    wall_s: float = 0.0  # wall time of the run (the virtual clock may run faster)
    samples: int = 0
    ending: Ending | None = None
    measurement_s: float = 0.0  # measurement time (DAQ): samples / sample rate


class RunEngine:
    """Runs plans on one bench; the thread that calls `run` owns the DAQ meanwhile."""

    def __init__(
        self,
        bench: Bench,
        record_sinks: Sequence[RecordSink] = (),
        block_sinks: Sequence[BlockSink] = (),
        on_laser_invalid: str = "abort",
        write_ahead_blocks: int | None = None,
    ) -> None:
        """`write_ahead_blocks`: the output's write-ahead (None: the sweeps' default,
        `Acquisition.WRITE_AHEAD_BLOCKS`); a low-latency plan (tracking) passes its own."""
        if on_laser_invalid not in ("abort", "pause"):
            raise ValueError("on_laser_invalid must be 'abort' or 'pause'")
        self.bench = bench
        self.record_sinks = list(record_sinks)
        self.block_sinks = list(block_sinks)
        self.on_laser_invalid = on_laser_invalid
        self.write_ahead_blocks = write_ahead_blocks
        self.state = EngineState.IDLE
        self._pause = threading.Event()
        self.control = StopControl(bench.safe_state)
        self._sink_failure: Exception | None = None
        self._sink_failure_seen = False  # raised as the run's stop cause already
        self._broken_sinks: set[int] = set()
        self.last_result: RunResult | None = None
        self.current: PointRequest | None = None
        self.progress: tuple[int, int] = (0, 0)  # points done, points planned (estimate)

    # -- control (any thread) -------------------------------------------------------------
    def pause(self) -> None:
        self._pause.set()

    def resume(self) -> None:
        self._pause.clear()

    def abort(self, reason: str = "aborted by the user") -> None:
        """Ramp down and end the run as aborted (the first reason given stays)."""
        self.control.request_stop(reason)

    def emergency_stop(self, reason: str = "emergency stop") -> None:
        """0 V now, from whatever thread; the run then ends as aborted."""
        self.control.emergency_stop(reason)

    # -- the run ----------------------------------------------------------------------------
    def run(self, plan: Plan | BlockPlan, start: SessionStart) -> RunResult:
        """Measure every point the plan asks for (or step a block plan to its end); returns
        once the output is at 0 V.

        An exception (a failed sink, a bug, an interrupt outside `exit_guard`) is raised
        again after the shutdown, the `ending` and the `stop` event."""
        self.state = EngineState.RUNNING
        self.progress = (0, start.planned_points)
        t0 = time.monotonic()
        self._emit(start)
        drive = DriveGenerator(self.bench.sample_rate_Hz, self.bench.config.limits.dc_ramp_V_per_s)
        acq = Acquisition(self.bench, drive, self.write_ahead_blocks)
        points: list[Point] = []
        status: ExitStatus = "success"
        reason = ""
        drop: str | None = None
        pending: BaseException | None = None
        with driving(self.control):
            try:
                self._check_sinks()
                acq.start()
                if isinstance(plan, BlockPlan):  # the extension point: a plan acting per block
                    self._run_block_plan(acq, drive, plan)
                request = None if isinstance(plan, BlockPlan) else next(plan, None)
                while request is not None:
                    self.current = request
                    try:
                        point = self._measure(acq, drive, request)
                    except _Repeat:
                        continue
                    points.append(point)
                    self.progress = (len(points), max(start.planned_points, len(points)))
                    self._emit(point)
                    self._check_sinks()
                    request = _send(plan, point)
            except _Stop as stop:
                status, reason, drop, pending = stop.status, stop.reason, stop.drop, stop.cause
            except (GuardViolation, DaqFault, DaqStateError) as exc:
                if self.control.emergency:  # the emergency stop's 0 V, from another thread,
                    # fails the owner's next DAQ call or the guard's continuity check
                    status, reason = "aborted", self.control.reason or "emergency stop"
                elif isinstance(exc, GuardViolation):  # nothing of the block was written
                    status, reason = "failed", f"refused by the safety guard: {exc}"
                else:
                    status, reason = "failed", f"DAQ: {exc}"
            except KeyboardInterrupt as exc:
                status, reason, pending = "aborted", "interrupted (Ctrl-C)", exc
            except SystemExit as exc:
                status, reason, pending = "aborted", exit_reason(exc), exc
            except Exception as exc:
                status, reason, pending = "failed", f"{type(exc).__name__}: {exc}", exc
                log.debug("run failed", exc_info=True)
            finally:
                late = self._end(acq, status, reason, drop, points, t0)
        if pending is None:
            pending = late
        if pending is not None:
            raise pending
        assert self.last_result is not None
        return self.last_result

    def _end(
        self,
        acq: Acquisition,
        status: ExitStatus,
        reason: str,
        drop: str | None,
        points: list[Point],
        t0: float,
    ) -> BaseException | None:
        """The shutdown path, then the `ending` and `stop` events; returns an interrupt that
        came during the shutdown (raised after the events are written)."""
        late: BaseException | None = None
        try:
            down = shut_down(
                self.bench,
                acq,
                drop=drop,
                emergency=lambda: self.control.emergency,
                on_block=self._forward,
            )
        except BaseException as exc:  # e.g. a third Ctrl-C during the ramp: 0 V at once
            late = exc
            with contextlib.suppress(Exception):
                self.bench.safe_state()
            down = Shutdown(
                Ending("dropped: emergency stop", "none", 0.0, 0.0, 0.0, math.nan),
                f"interrupted during the ramp-down ({type(exc).__name__})",
            )
        if self.control.emergency:
            if status == "failed":
                reason = f"{reason}; then {self.control.reason}"
            else:
                status, reason = "aborted", self.control.reason or "emergency stop"
        if down.problem and status == "success":
            status, reason = "failed", down.problem
        elif down.problem:
            reason = f"{reason}; {down.problem}"
        self.state = EngineState.DONE
        self.current = None
        fs = self.bench.sample_rate_Hz
        t_s = acq.samples_read / fs
        if down.ending.via == "on-demand":
            t_s += down.ending.ramp_s
        for closing in (
            Event(t_s, "ending", down.ending.message()),
            Event(t_s, "stop", f"{status}: {reason}" if reason else status),
        ):
            self._feed(self.record_sinks, closing, last_try=True)
        self.last_result = RunResult(
            status,
            reason,
            points,
            time.monotonic() - t0,
            acq.samples_read,
            down.ending,
            acq.samples_read / self.bench.sample_rate_Hz,
        )
        return late

    # -- one point --------------------------------------------------------------------------
    def _measure(self, acq: Acquisition, drive: DriveGenerator, req: PointRequest) -> Point:
        fs = self.bench.sample_rate_Hz
        drive.set(req.dc_V, req.ac_V, req.freq_hz)
        changed_at = drive.samples  # generation index after which the change applies
        # wait for the ramp (if any) to finish, then the plan's settle time
        while not drive.settled:
            self._next(acq, drive)
        settle_from = max(changed_at, drive.samples)
        blocks: list[Block] = []
        while True:
            block = self._next(acq, drive)
            if block.start_index >= settle_from + req.settle_s * fs:
                blocks.append(block)
                break
        # data-driven settling: two successive windows agree
        window = max(1, round(req.min_integrate_s * fs / self.bench.block_size))
        previous = None
        while True:
            while len(blocks) < window:
                blocks.append(self._next(acq, drive))
            amp = _lockin(blocks, fs, req.freq_hz)[0].amplitude
            elapsed = (blocks[-1].stop_index - settle_from) / fs
            if previous is not None and abs(amp - previous) <= req.converge_tol * max(amp, 1e-30):
                break
            if elapsed >= req.max_settle_s:
                # the plan leaves room for two windows (`settle_time`), so this is a verdict
                # on the data: the last two estimates still disagree
                change = (
                    f"successive amplitudes differ by "
                    f"{abs(amp - previous) / max(amp, 1e-30):.1%}, more than "
                    f"{req.converge_tol:.0%}"
                    if previous is not None
                    else "no two estimates to compare"
                )
                self._emit(
                    Event(
                        blocks[-1].stop_index / fs,
                        "warning",
                        f"{req.freq_hz:.3f} Hz: not settled within "
                        f"{req.max_settle_s:g} s ({change}); measuring anyway "
                        "(allow longer with settle.max_s in a sweep table)",
                    )
                )
                break
            previous, blocks = amp, []
        settle_s = (blocks[0].start_index - changed_at) / fs
        # integrate until the uncertainty target, within [min, max]
        while True:
            disp, hv, command = _lockin(blocks, fs, req.freq_hz)
            stderr = transfer_stderr(disp, hv)  # the transfer's: counts the HV monitor's noise
            integrate_s = sum(len(b.drive_V) for b in blocks) / fs
            if integrate_s >= req.min_integrate_s and (
                stderr <= req.target_rel_stderr * disp.amplitude
                or integrate_s >= req.max_integrate_s
            ):
                break
            blocks.append(self._next(acq, drive))
        ratio = disp.fundamental / hv.fundamental
        return Point(
            frequency_Hz=req.freq_hz,
            dc_V=req.dc_V,
            ac_V=req.ac_V,
            amplitude_m=disp.amplitude,
            phase_rad=float(np.angle(ratio)),
            amplitude_2f_m=abs(disp.second),
            amplitude_half_f_m=abs(disp.half),
            stderr_m=stderr,
            settle_s=settle_s,
            integrate_s=integrate_s,
            start_index=blocks[0].start_index,
            stop_index=blocks[-1].stop_index,
            ac_measured_V=hv.amplitude,
            hv_lag_rad=hv_lag_rad(hv, command),
        )

    # -- a block plan ---------------------------------------------------------------------
    def _run_block_plan(self, acq: Acquisition, drive: DriveGenerator, plan: BlockPlan) -> None:
        """Hand every block to the plan through `_next` (so the guard, the checks, abort and
        pause act as for a sweep); the run's exits stay in `run`."""
        for record in plan.begin(drive):
            self._emit(record)
        while not plan.finished:
            try:
                block = self._next(acq, drive)
                records = plan.step(block, drive)
            except _Repeat:
                records = plan.interrupted(drive)
            except PlanStop as stop:
                for record in stop.records:
                    self._emit(record)
                raise _Stop(stop.status, stop.reason) from None
            for record in records:
                self._emit(record)
            self._check_sinks()
            self.progress = plan.progress

    def _next(self, acq: Acquisition, drive: DriveGenerator) -> Block:
        """Read one block, hand it to the sinks, and act on conditions and requests."""
        block = acq.read()
        self._forward(block)
        fs = self.bench.sample_rate_Hz
        self._check_sinks()
        try:
            self.bench.config.monitor_check.check(block.drive_V, block.hv_V, block.current_A)
        except MonitorMismatch as exc:
            drop = "overcurrent" if exc.overcurrent else None
            raise _Stop("failed", str(exc), drop=drop) from None
        if not block.laser_valid.all():
            bad = int((~block.laser_valid).sum())
            message = f"laser reading invalid ({bad} of {len(block.laser_valid)} samples)"
            self._emit(Event(block.start_index / fs, "fault", message))
            if self.on_laser_invalid == "abort":
                raise _Stop("failed", message)
            self._pause.set()
        self._check_requests()
        if self._pause.is_set():
            self._paused(acq, drive)
            raise _Repeat
        return block

    def _check_requests(self) -> None:
        control = self.control
        if control.reason is not None:
            drop = "emergency stop" if control.emergency else None
            raise _Stop("aborted", control.reason, drop=drop)

    def _check_sinks(self) -> None:
        """End the run when a sink failed (e.g. the disk under the session file is full)."""
        exc = self._sink_failure
        if exc is not None and not self._sink_failure_seen:
            self._sink_failure_seen = True
            why = f"recording failed: {exc}" if isinstance(exc, StorageError) else None
            raise _Stop("failed", why or f"{type(exc).__name__}: {exc}", cause=exc)

    def _paused(self, acq: Acquisition, drive: DriveGenerator) -> None:
        fs = self.bench.sample_rate_Hz
        self.state = EngineState.PAUSED
        self._emit(Event(acq.samples_read / fs, "pause", "paused: output ramped to 0 V"))
        keep = (drive.dc_V, drive.ac_V, drive.freq_hz)
        drive.zero()
        while self._pause.is_set() and self.control.reason is None:
            self._forward(acq.read())  # keep streaming (at 0 V): the buffers never overrun
            self._check_sinks()
        self._check_requests()
        drive.set(*keep)
        self.state = EngineState.RUNNING
        self._emit(Event(acq.samples_read / fs, "resume", "resumed: repeating the point"))

    def _forward(self, block: Block) -> None:
        self._feed(self.block_sinks, block)

    def _emit(self, record: Record) -> None:
        self._feed(self.record_sinks, record)

    def _feed(
        self, sinks: Sequence[Callable[..., None]], item: object, last_try: bool = False
    ) -> None:
        """Give `item` to every sink; a sink that raises is dropped from then on and its
        error ends the run (at the next check), while the other sinks go on.

        `last_try`: the run's closing records (`ending`, `stop`) go to dropped sinks too,
        once: a session file that could not take more data may still take them (the
        writer keeps a reserve for exactly that)."""
        for sink in sinks:
            if id(sink) in self._broken_sinks and not last_try:
                continue
            try:
                sink(item)
            except Exception as exc:
                if id(sink) in self._broken_sinks:
                    continue
                self._broken_sinks.add(id(sink))
                log.debug("sink %r failed", sink, exc_info=True)
                if self._sink_failure is None:
                    self._sink_failure = exc

    def finish(self, analysis: dict[str, object]) -> None:
        """Emit the session stop with the analysis of the last run; a sink that fails on it
        (the session file's close on a full disk) is raised here."""
        last = self.last_result
        assert last is not None, "finish() comes after run()"
        before = self._sink_failure
        self._emit(SessionStop(last.exit_status, last.reason, analysis))
        if self._sink_failure is not None and self._sink_failure is not before:
            raise self._sink_failure


def _lockin(
    blocks: list[Block], fs: float, freq_hz: float
) -> tuple[Harmonics, Harmonics, Harmonics]:
    """Lock-in of the displacement, the measured HV and the command over one whole-cycle
    span (one shared design: the command costs one more column)."""
    disp, hv, command = analyse_many(
        [
            np.concatenate([b.displacement_m for b in blocks]),
            np.concatenate([b.hv_V for b in blocks]),
            np.concatenate([b.drive_V for b in blocks]),
        ],
        fs,
        freq_hz,
        blocks[0].start_index,
    )
    return disp, hv, command


def _send(plan: Plan, point: Point) -> PointRequest | None:
    try:
        return plan.send(point)
    except StopIteration:
        return None
