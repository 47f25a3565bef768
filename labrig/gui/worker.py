"""The GUI's worker threads: a sweep or a tracking run on a live bench, or a recorded
session played back.

Plain Python (no Qt), so the threading can be tested and benchmarked on its own. The Qt
thread calls the control methods (they only set flags or call the engine's thread-safe
controls) and pulls everything else: records and run outcomes from `messages` (a queue),
samples from `buffer` (a ring buffer). Nothing here ever calls into the GUI.

The emergency stop is the exception to "only set flags": it calls the engine's
`emergency_stop()` (or the bench's `safe_state()` when no run is going) in the calling
thread, so 0 V reaches the DAQ at once, not when the worker next looks at its flags.

Exit paths: a run ends through the engine's one shutdown path (labrig/measure/shutdown.py)
whatever ends it — the plan, abort, closing the window (abort, then the emergency stop if
the ramp does not finish in time), the emergency stop, a fault or an error in the worker —
and the next run starts normally: the guard knows the output is at 0 V, the DAQ is set up
again (`Bench.ready_for_stream`).
"""

from __future__ import annotations

import contextlib
import logging
import queue
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from labrig.bench.config import BenchConfig
from labrig.bench.instruments import Bench, open_bench
from labrig.bench.safety import GuardViolation, MonitorMismatch
from labrig.drivers.daq import DaqFault, DaqStateError
from labrig.drivers.sim.plant import PlantError
from labrig.measure.acquisition import Acquisition, Block
from labrig.measure.drive import DriveGenerator
from labrig.measure.engine import RunEngine
from labrig.measure.measurement import SweepOutcome, run_sweep
from labrig.measure.sweep import SweepSettings
from labrig.measure.track_run import TRACK_WRITE_AHEAD_BLOCKS, TrackOutcome, run_track
from labrig.measure.tracking import TrackPlan, TrackSettings
from labrig.models import ConfigError, ModelError
from labrig.replay import EndOfRecording, open_replay, recorded_sweep
from labrig.session.errors import StorageError
from labrig.session.naming import free_file, stamp
from labrig.session.records import Event, Point, Record
from labrig.session.store import SessionFileError

from .ring_buffer import RingBuffer

log = logging.getLogger(__name__)

#: Ring-buffer channels, in order (SI units; the names say which).
CHANNELS = ("drive_V", "hv_V", "current_A", "displacement_m")
#: Seconds of samples the GUI keeps (the trace shows the last few, the spectrum one).
BUFFER_S = 6.0
#: Below this the high voltage counts as off (the HV indicator, the E-stop timing).
HV_MEASURED_OFF_V = 20.0


@dataclass(frozen=True)
class RunFinished:
    """The worker's last word on a run: the outcome, or what went wrong in plain words."""

    path: Path | None
    outcome: SweepOutcome | TrackOutcome | None
    error: str | None


Message = Record | RunFinished


def open_gui_bench(
    config: BenchConfig, *, speed: float | None = 1.0, faults: Sequence[tuple[str, float]] = ()
) -> Bench:
    """The bench for the GUI: on the virtual bench, a clock at `speed` × real time.

    `speed` 1 is real time (what the bench does); more runs the virtual bench's clock
    faster (screenshots, tests); None runs it as fast as the reader reads. A hardware
    backend ignores `speed`.
    """
    if config.backend != "sim" or speed is None:
        return open_bench(config, faults=faults, paced=False if speed is None else None)
    return open_bench(config, faults=faults, paced=True, speed=speed)


def plain_error(exc: BaseException) -> str:
    """One line a researcher can act on (our own errors already are; others get a prefix)."""
    if isinstance(exc, GuardViolation):
        return f"refused by the safety guard: {exc}"
    if isinstance(exc, MonitorMismatch):
        return f"the amplifier's monitors disagree with the command: {exc}"
    if isinstance(exc, DaqFault):
        return f"the DAQ reported a fault: {exc}"
    if isinstance(exc, (ConfigError, ModelError, SessionFileError, PlantError, StorageError)):
        return str(exc)
    return f"unexpected error ({type(exc).__name__}): {exc}"


def default_recording(directory: Path, dc_V: float, kind: str = "") -> Path:
    """recordings/gui-<time>-<dc>V.h5 (a tracking run: gui-track-…, at its first
    voltage), never an existing file."""
    head = f"gui-{kind}-" if kind else "gui-"
    return free_file(directory, f"{head}{stamp()}-{dc_V:g}V")


@dataclass(frozen=True)
class EstopTiming:
    """How fast the measured HV fell after an emergency stop (the script report's figure).

    `below_after_s` is physical time from the 0 V write to the first measured HV sample
    below the threshold: on the sample clock, plus, on hardware, the wall time the DAQ
    spent stopped meanwhile (the amplifier kept decaying). The virtual bench's physics is
    frozen while its DAQ is stopped, so there the stopped interval is no time at all.
    None until such a sample has been measured.
    """

    pressed_at: float  # time.monotonic() of the press
    below_after_s: float | None


class LiveRunner:
    """Owns one bench in a worker thread: sweeps and tracking runs when asked, an idle
    monitor otherwise. A tracking run is run exactly as a sweep is (`run_track` in place of
    `run_sweep`), with the write-ahead tracking needs (`TRACK_WRITE_AHEAD_BLOCKS`).

    Between sweeps the thread keeps the DAQ streaming with the output held at 0 V (AO
    samples of 0 V through the guard), so the HV indicator, the trace and the film's
    history always come from the measured monitors, also after a stop or an emergency
    stop. Blocks from both go to `buffer`; records and run outcomes to `messages`.
    """

    def __init__(
        self,
        bench: Bench,
        recordings_dir: Path = Path("recordings"),
        *,
        speed: float | None = 1.0,
        buffer_s: float = BUFFER_S,
        on_laser_invalid: str = "abort",
        monitor: bool = True,
    ) -> None:
        self.bench = bench
        self.recordings_dir = Path(recordings_dir)
        self.speed = speed
        self.on_laser_invalid = on_laser_invalid
        self.monitor_enabled = monitor
        fs = bench.sample_rate_Hz
        self.buffer = RingBuffer(CHANNELS, max(round(buffer_s * fs), 2 * bench.block_size))
        self.messages: queue.SimpleQueue[Message] = queue.SimpleQueue()
        #: (seconds, mean measured HV) per block, in order, for the film's history
        self.history: queue.SimpleQueue[tuple[float, float]] = queue.SimpleQueue()
        self._engine: RunEngine | None = None
        self.path: Path | None = None
        self.settings: SweepSettings | TrackSettings | None = None
        self.plan: TrackPlan | None = None  # the running tracking run's plan
        self.started_at = 0.0  # monotonic time the run was started
        self.abort_requested = False
        self.last_exit_status: str | None = None
        self.underruns = 0
        self.estops = 0
        self.estop: EstopTiming | None = None
        self.monitor_error: str | None = None
        # the acquisition's timing, written by the worker thread, read by the GUI
        self._task = 0  # acquisition tasks started (monitor or sweep)
        self._task_kind = ""
        self._estop_task = -1
        self._origin: float | None = None  # monotonic time of sample 0 of the task
        self._stopped_at: float | None = None
        self.write_ahead_samples = Acquisition.WRITE_AHEAD_BLOCKS * bench.block_size
        self.samples_received = 0
        self.lag_samples = 0.0
        self.max_lag_samples = 0.0
        self.margin_s = self.write_ahead_samples / fs
        self.min_margin_s = self.margin_s  # of the present run (or monitor)
        self.worst_margin_s = self.margin_s  # since the program started
        self.freq_since: tuple[float, int] | None = None  # (drive Hz, first sample index)
        self.drive_V = 0.0  # mean commanded HV of the newest block
        self.drive_trend = 0  # +1 ramping up, -1 ramping down, 0 steady
        self._seen_request: object = None
        # the bench thread
        self._jobs: queue.SimpleQueue[tuple[SweepSettings | TrackSettings, Path]] = (
            queue.SimpleQueue()
        )
        self._sweeping = threading.Event()  # a sweep is queued or running
        self._quit = threading.Event()
        self._wake = threading.Event()
        self._thread = threading.Thread(target=self._loop, name="labrig-bench", daemon=True)
        self._thread.start()
        self._estop_pending = False  # an emergency stop before the worker's engine existed
        self._abort_pending: str | None = None  # an abort before it existed (the reason)

    # -- state (any thread) -----------------------------------------------------------------
    @property
    def busy(self) -> bool:
        """A sweep is queued or running (the idle monitor does not count)."""
        return self._sweeping.is_set()

    @property
    def engine(self) -> RunEngine | None:
        return self._engine

    @property
    def state(self) -> str:
        engine = self._engine
        if engine is not None and self.busy:
            return engine.state.value
        return "running" if self.busy else "idle"

    @property
    def mode(self) -> str:
        """The present (or last) run's kind: "sweep" or "track"."""
        return "track" if isinstance(self.settings, TrackSettings) else "sweep"

    @property
    def monitoring(self) -> bool:
        """The idle monitor is streaming (0 V out, monitors measured)."""
        return self._task_kind == "monitor" and self.monitor_error is None

    @property
    def paced(self) -> bool:
        return self.speed is not None and self.bench.config.backend != "replay"

    @property
    def input_buffer_samples(self) -> int:
        return self.bench.config.daq.input_buffer_samples

    @property
    def write_ahead_s(self) -> float:
        """The output's write-ahead in seconds of the bench's clock."""
        return self.write_ahead_samples / self.bench.sample_rate_Hz

    @property
    def write_ahead_wall_s(self) -> float:
        """The same in wall-clock seconds (`margin_s` is one: a clock at `speed` × real
        time runs the write-ahead dry in 1/speed of its bench seconds)."""
        return self.write_ahead_s / (self.speed or 1.0)

    def drain(self, limit: int = 1000) -> list[Message]:
        """Every message waiting (never blocks)."""
        out: list[Message] = []
        while len(out) < limit:
            try:
                out.append(self.messages.get_nowait())
            except queue.Empty:
                break
        return out

    # -- control (the Qt thread) ------------------------------------------------------------
    def start_sweep(self, settings: SweepSettings, path: Path | None = None) -> Path:
        """Check the setpoint against the guard, then run the sweep in the worker thread."""
        if self.busy:
            raise RuntimeError("a run is going; abort it first")
        self.bench.guard.check_setpoint(settings.dc_V, settings.ac_V, settings.stop_hz)
        path = path or default_recording(self.recordings_dir, settings.dc_V)
        self._queue(settings, path)
        return path

    def start_track(self, settings: TrackSettings, path: Path | None = None) -> Path:
        """Run a tracking run in the worker thread (`run_track` checks it against the bench
        before any file, as `labrig track` does)."""
        if self.busy:
            raise RuntimeError("a run is going; abort it first")
        start_V = settings.programme.start_V
        path = path or default_recording(self.recordings_dir, start_V, "track")
        self._queue(settings, path)
        return path

    def _queue(self, settings: SweepSettings | TrackSettings, path: Path) -> None:
        self.path, self.settings = path, settings
        self._engine = None
        self.plan = None
        self.abort_requested = False
        self._estop_pending = False
        self._abort_pending = None
        self.samples_received = 0
        self.lag_samples = self.max_lag_samples = 0.0
        self.min_margin_s = self.write_ahead_wall_s
        self.started_at = time.monotonic()
        self._sweeping.set()
        self._jobs.put((settings, path))
        self._wake.set()

    def set_bandwidth(self, bandwidth_Hz: float) -> None:
        """The running tracking loop's bandwidth, from now (the plan applies it at its next
        block and records it); ConfigError when the loop cannot carry it."""
        plan = self.plan
        if plan is None or not self.busy:
            raise RuntimeError("no tracking run is going")
        plan.set_bandwidth(bandwidth_Hz)

    def pause(self) -> None:
        if self._engine is not None:
            self._engine.pause()

    def resume(self) -> None:
        if self._engine is not None:
            self._engine.resume()

    def abort(self, reason: str = "aborted by the user") -> None:
        self.abort_requested = True
        engine = self._engine
        if engine is not None and self.busy:
            engine.abort(reason)
        elif self.busy:  # the worker has not built its engine yet: it aborts it at once
            self._abort_pending = reason
            engine = self._engine
            if engine is not None:  # it was built meanwhile
                engine.abort(reason)

    def emergency_stop(self) -> None:
        """0 V now, from the calling thread; a run then ends as aborted."""
        self.estops += 1
        self._estop_task = self._task
        self.estop = EstopTiming(time.monotonic(), None)
        engine = self._engine
        if engine is not None and self.busy:
            engine.emergency_stop()
        else:
            if self.busy:  # the worker has not built its engine yet: it stops it at once
                self._estop_pending = True
            self.bench.safe_state.emergency()
            engine = self._engine
            if engine is not None and self.busy:  # it was built meanwhile
                engine.emergency_stop()

    def join(self, timeout_s: float | None = None) -> bool:
        """Wait for the sweep to end; True when none is going."""
        deadline = None if timeout_s is None else time.monotonic() + timeout_s
        while self.busy:
            if deadline is not None and time.monotonic() > deadline:
                return False
            time.sleep(0.01)
        return True

    def close(self, timeout_s: float = 10.0) -> None:
        """End any run (ramped; at once if it does not end in time), then close the bench."""
        if self.busy:
            self.abort("the window was closed during the run")
            if not self.join(timeout_s):
                self.emergency_stop()
                self.join(timeout_s)
        self._quit.set()
        self._wake.set()
        with contextlib.suppress(DaqStateError):
            self.bench.safe_state()  # wakes the monitor's read
        self._thread.join(timeout_s)
        self.bench.close()

    def replace_bench(self, bench: Bench) -> None:
        """Another bench (e.g. another actuator): only between runs; the old one is closed."""
        if self.busy:
            raise RuntimeError("a run is going; the bench cannot change now")
        self._quit.set()
        self._wake.set()
        with contextlib.suppress(DaqStateError):
            self.bench.safe_state()  # wakes the monitor's read
        self._thread.join(10.0)
        self.bench.close()
        self.bench = bench
        fs = bench.sample_rate_Hz
        self.buffer = RingBuffer(CHANNELS, max(self.buffer.capacity, 2 * bench.block_size))
        self.write_ahead_samples = Acquisition.WRITE_AHEAD_BLOCKS * bench.block_size
        self.margin_s = self.min_margin_s = self.worst_margin_s = self.write_ahead_samples / fs
        self._stopped_at = None
        self._quit.clear()
        self._thread = threading.Thread(target=self._loop, name="labrig-bench", daemon=True)
        self._thread.start()

    # -- the bench thread -------------------------------------------------------------------
    def _loop(self) -> None:
        while not self._quit.is_set():
            try:
                settings, path = self._jobs.get_nowait()
            except queue.Empty:
                if self.monitor_enabled:
                    self._monitor()
                else:
                    self._wake.wait(0.1)
                    self._wake.clear()
                continue
            try:
                self._run(settings, path)
            finally:
                self._sweeping.clear()

    def _new_task(self, kind: str) -> None:
        blocks = TRACK_WRITE_AHEAD_BLOCKS if kind == "track" else Acquisition.WRITE_AHEAD_BLOCKS
        self.write_ahead_samples = blocks * self.bench.block_size
        stopped = self._stopped_at
        if stopped is not None and self.bench.plant is None:
            # hardware: the film saw the stopped interval at 0 V (the output's safe state)
            self.history.put((time.monotonic() - stopped, 0.0))
        self._stopped_at = None
        self._origin = None
        self._task += 1
        self._task_kind = kind
        self._seen_request = None
        self.freq_since = None

    def _end_task(self) -> None:
        self._stopped_at = time.monotonic()
        self._task_kind = ""

    def _monitor(self) -> None:
        """Stream 0 V and read the monitors until a sweep is asked for (or the DAQ fails)."""
        bench = self.bench
        fs = bench.sample_rate_Hz
        block_s = bench.block_size / fs
        try:
            bench.ready_for_stream()  # a stopped card is set up again
            acq = Acquisition(bench, DriveGenerator(fs, bench.config.limits.dc_ramp_V_per_s))
            self._new_task("monitor")
            acq.start()
            self.monitor_error = None
            self.min_margin_s = self.write_ahead_wall_s
            while self._jobs.empty() and not self._quit.is_set():
                self._on_block(acq.read())
                if self.speed is None:  # a virtual clock: hold idle time to real time
                    self._wake.wait(block_s)
                    self._wake.clear()
        except Exception as exc:  # any failure: say it and retry; the thread must live on
            if not self._quit.is_set():
                self.monitor_error = plain_error(exc)
                expected = isinstance(exc, (DaqFault, DaqStateError, GuardViolation, PlantError))
                log.log(logging.DEBUG if expected else logging.ERROR, "idle monitor stopped: %s",
                        exc, exc_info=not expected)
                self._wake.wait(0.5)  # retry (or run the sweep) after a pause
                self._wake.clear()
        finally:  # 0 V once more; a DAQ that is gone has already been reported
            self._safe_state_once_more()
            self._end_task()

    def _safe_state_once_more(self) -> None:
        """The output to 0 V after a task; whatever fails here was reported by the task
        (a DAQ gone, a plant that could not answer), and the thread must live on."""
        try:
            self.bench.safe_state()
        except (DaqStateError, DaqFault):
            pass
        except Exception:  # anything else: on the log, not the end of the thread
            log.exception("the safe state after a task failed")

    def _hook(self, engine: RunEngine) -> None:
        self._engine = engine
        if self._abort_pending is not None:
            engine.abort(self._abort_pending)
        if self._estop_pending:
            engine.emergency_stop()

    def _plan_hook(self, plan: TrackPlan) -> None:
        self.plan = plan

    def _on_block(self, block: Block) -> None:
        self.buffer.write(
            (block.drive_V, block.hv_V, block.current_A, block.displacement_m), block.start_index
        )
        now = time.monotonic()
        fs = self.bench.sample_rate_Hz * (self.speed or 1.0)
        n = len(block.drive_V)
        # sample 0's time: no block can arrive before its last sample was taken
        origin = now - block.stop_index / fs
        if self._origin is None or origin < self._origin:
            self._origin = origin
        self.samples_received = block.stop_index
        if self.paced:
            self.lag_samples = max(0.0, (now - self._origin) * fs - block.stop_index)
            self.max_lag_samples = max(self.max_lag_samples, self.lag_samples)
            # written and not yet generated: what is left before the output runs dry
            self.margin_s = (self.write_ahead_samples - self.lag_samples) / fs
            self.min_margin_s = min(self.min_margin_s, self.margin_s)
            self.worst_margin_s = min(self.worst_margin_s, self.margin_s)
        drive = float(np.mean(block.drive_V))
        step = drive - self.drive_V
        # a DC ramp moves the block mean by ramp rate × block (200 V at 2000 V/s and 0.1 s);
        # the AC's residual in a block mean is a few volts: a quarter of the ramp tells them
        # apart
        ramp = self.bench.config.limits.dc_ramp_V_per_s * n / self.bench.sample_rate_Hz
        self.drive_trend = 0 if abs(step) < 0.25 * ramp else (1 if step > 0 else -1)
        self.drive_V = drive
        engine = self._engine
        request = engine.current if engine is not None and self._task_kind == "sweep" else None
        if request is not self._seen_request:
            self._seen_request = request
            # the drive was set before this read: it reaches the read side after the
            # blocks written ahead of it
            since = block.start_index + self.write_ahead_samples + self.bench.block_size
            self.freq_since = None if request is None else (request.freq_hz, since)
        self.history.put((n / self.bench.sample_rate_Hz, float(np.mean(block.hv_V))))
        self._check_estop(block)

    def _check_estop(self, block: Block) -> None:
        timing = self.estop
        if timing is None or timing.below_after_s is not None or self._task <= self._estop_task:
            return
        below = np.flatnonzero(np.abs(block.hv_V) < HV_MEASURED_OFF_V)
        if not below.size:
            return
        index = block.start_index + int(below[0])
        fs = self.bench.sample_rate_Hz
        if self.bench.plant is not None:  # the virtual bench stood still while stopped
            after = index / fs
        else:
            assert self._origin is not None
            after = self._origin + index / (fs * (self.speed or 1.0)) - timing.pressed_at
        self.estop = EstopTiming(timing.pressed_at, max(0.0, after))

    def _run(self, settings: SweepSettings | TrackSettings, path: Path) -> None:
        tracking = isinstance(settings, TrackSettings)
        self._new_task("track" if tracking else "sweep")
        try:
            # after a run, the card must be set up again; a card gone or failing here is
            # the run's failure, reported like any other (it had killed the bench thread)
            self.bench.ready_for_stream()
            outcome: SweepOutcome | TrackOutcome
            sinks = dict(
                record_sinks=[self.messages.put],
                block_sinks=[self._on_block],
                engine_hook=self._hook,
                on_laser_invalid=self.on_laser_invalid,
            )
            if isinstance(settings, TrackSettings):
                outcome = run_track(
                    self.bench,
                    settings,
                    path,
                    plan_hook=self._plan_hook,
                    write_ahead_blocks=TRACK_WRITE_AHEAD_BLOCKS,
                    **sinks,
                )
            else:
                outcome = run_sweep(self.bench, settings, path, **sinks)
        except Exception as exc:  # the GUI shows it in plain words
            log.debug("run failed", exc_info=True)
            self.last_exit_status = "failed"
            self.messages.put(RunFinished(path, None, plain_error(exc)))
        else:
            result = outcome.result
            self.last_exit_status = result.exit_status
            if "underrun" in result.reason:
                self.underruns += 1
            self.messages.put(RunFinished(path, outcome, None))
        finally:  # 0 V once more; a DAQ that is gone has already been reported
            self._safe_state_once_more()
            self._end_task()


class ReplayRunner:
    """Plays a recorded session through the replay backend in a worker thread.

    Samples stream from the `ReplayDaq` (scaled by the bench, as in a live run) into
    `buffer`; the recorded points (a sweep) or /track rows and events (a tracking run)
    become visible as the play position passes them. Play, pause, speed and seek are flags
    the worker acts on before its next block.
    """

    def __init__(self, path: str | Path, speed: float = 1.0, buffer_s: float = BUFFER_S) -> None:
        self.path = Path(path)
        self.bench = open_replay(self.path, speed)
        self.daq = self.bench.daq
        self.session = self.daq.session  # type: ignore[attr-defined]
        self.points: list[Point] = self.session.point_records()
        try:
            self.settings: SweepSettings | None = recorded_sweep(self.session)
        except (SessionFileError, ConfigError):
            self.settings = None
        first = self.points[0] if self.points else None
        self.dc_V = self.settings.dc_V if self.settings else (first.dc_V if first else 0.0)
        self.ac_V = self.settings.ac_V if self.settings else (first.ac_V if first else 0.0)
        #: a tracking session's /track rows (None: a sweep), and when each row was complete
        self.track: np.ndarray | None = self.session.track
        fs = self.bench.sample_rate_Hz
        self._track_done = np.zeros(0, dtype=np.int64)
        if self.track is not None and self.track.size:
            self.ac_V = float(self.track["ac_V"][0])
            self.dc_V = float(self.track["dc_V"][0])
            # a row is known once its window (half an update either side) was read
            half = 0.5 * float(np.min(np.diff(self.track["time_s"]), initial=0.05))
            self._track_done = np.round((self.track["time_s"] + half) * fs).astype(np.int64)
        self.buffer = RingBuffer(CHANNELS, max(round(buffer_s * fs), 2 * self.bench.block_size))
        self._drive = self.session.raw["drive_V"]
        self._speed = speed
        self._seek: int | None = None
        self._playing = threading.Event()
        self._quit = threading.Event()
        self.ended = False
        self.error: str | None = None
        self._thread = threading.Thread(target=self._run, name="labrig-replay", daemon=True)
        self._thread.start()

    @property
    def sample_rate_Hz(self) -> float:
        return self.bench.sample_rate_Hz

    @property
    def position(self) -> int:
        return int(self.daq.position)  # type: ignore[attr-defined]

    @property
    def length(self) -> int:
        return int(self.daq.length)  # type: ignore[attr-defined]

    @property
    def playing(self) -> bool:
        return self._playing.is_set()

    @property
    def speed(self) -> float:
        return self._speed

    def play(self) -> None:
        if self.ended:
            self.seek(0)
        self._playing.set()

    def pause(self) -> None:
        self._playing.clear()

    def set_speed(self, speed: float) -> None:
        if not speed > 0:
            raise ValueError("speed must be > 0")
        self._speed = speed

    def seek(self, sample_index: int) -> None:
        self.ended = False
        self._seek = int(np.clip(sample_index, 0, self.length))

    @property
    def tracking(self) -> bool:
        return self.track is not None

    def visible_track(self, position: int | None = None) -> np.ndarray:
        """The /track rows the play position has passed."""
        if self.track is None:
            return np.zeros(0)
        pos = self.position if position is None else position
        return self.track[: int(np.searchsorted(self._track_done, pos, side="right"))]

    def visible_events(self, position: int | None = None) -> list[Event]:
        """The recorded events the play position has passed, in order."""
        pos = self.position if position is None else position
        fs = self.bench.sample_rate_Hz
        return [Event(t, kind, text) for t, kind, text in self.session.events if t * fs <= pos]

    def visible_points(self, position: int | None = None) -> list[Point]:
        pos = self.position if position is None else position
        return [p for p in self.points if p.stop_index <= pos]

    def frequency_at(self, position: int) -> float | None:
        """The drive frequency at a sample: the point measured there, or the next one (a
        tracking run: the newest update's drive frequency)."""
        if self.track is not None:
            rows = self.visible_track(position)
            return float(rows["drive_freq_Hz"][-1]) if rows.size else None
        for p in self.points:
            if position < p.stop_index:
                return p.frequency_Hz
        return self.points[-1].frequency_Hz if self.points else None

    def close(self) -> None:
        self._quit.set()
        self._playing.set()
        self._thread.join(5.0)
        self.bench.close()

    def _fill_before(self, index: int) -> None:
        """Show the recording up to `index` at once (a seek while paused shows data)."""
        raw = self.session.raw
        lo = max(0, index - self.buffer.capacity)
        self.buffer.reset(lo)
        if index > lo:
            self.buffer.write(
                tuple(
                    raw[k][lo:index]
                    for k in ("drive_V", "hv_monitor_V", "current_monitor_A", "displacement_m")
                ),
                lo,
            )

    def _run(self) -> None:
        daq, n = self.daq, self.bench.block_size
        out = np.empty((len(self.bench.config.daq.ai), n))
        try:
            daq.write(np.zeros((1, n)))
            daq.start()
            self.buffer.reset(0)
            while not self._quit.is_set():
                if self._seek is not None:
                    index, self._seek = self._seek, None
                    daq.seek(index)  # type: ignore[attr-defined]
                    self._fill_before(index)
                if not self._playing.is_set():
                    self._playing.wait(0.05)
                    if self._playing.is_set():
                        daq.seek(daq.position)  # type: ignore[attr-defined]  # new time base
                    continue
                if daq.speed != self._speed:  # type: ignore[attr-defined]
                    daq.speed = self._speed  # type: ignore[attr-defined]
                    daq.seek(daq.position)  # type: ignore[attr-defined]
                pos = self.position
                try:
                    daq.read(out, timeout_s=60.0)
                except EndOfRecording:
                    self.ended = True
                    self._playing.clear()
                    continue
                s = self.bench.scale(out)
                drive = self._drive[pos : pos + n]
                if len(drive) < n:
                    drive = np.pad(drive, (0, n - len(drive)))
                self.buffer.write((drive, s.hv_V, s.current_A, s.displacement_m), pos)
        except Exception as exc:
            log.debug("replay failed", exc_info=True)
            self.error = plain_error(exc)
