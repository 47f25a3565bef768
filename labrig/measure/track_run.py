"""One tracking run: plan, engine, session file (with /track) and summary, closed on every path.

`run_track` is `run_sweep`'s sibling: the model predicts where to start, the engine steps
the tracking plan (labrig.measure.tracking) through its usual exits, the session file gets
`/raw`, `/track` and `/events`, and the summary reports the resonance at the programme's
voltages. On the virtual bench it also measures the tracking error against the plant's
true resonance at the time of every row (drivers.sim.plant.Plant.true_resonance_series).

With `refit_each_step` (steps and lists) the plan is wrapped in `RefitBetweenSteps`: near the
end of each step's hold the film is refitted from the run so far (in a worker that a
`StepRefits` stands for: labrig.identify.step_learning), the programme's clock waits at the
hold's end, the DC held and the loop tracking on, until the refit is in (at most
`REFIT_WAIT_S`), and the next step's band is centred on the refitted film. Every change is
a "setting" event at the block it applied from, so a replay does the same.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from labrig.bench.instruments import Bench
from labrig.bench.plant_film import plant_actuator_text
from labrig.bench.safety import GuardViolation, exit_reason
from labrig.measure.acquisition import Block, raw_scales
from labrig.measure.block_plan import PlanStop
from labrig.measure.drive import DriveGenerator
from labrig.measure.engine import RunEngine, RunResult
from labrig.measure.measurement import planning_damping, predict
from labrig.measure.model_history import history_method
from labrig.measure.programme import Programme, Segment
from labrig.measure.tracking import Start, TrackPlan, TrackSettings, settings_table
from labrig.models import ConfigError, ModelError
from labrig.session.records import Event, Record, SessionStart, SessionStop, TrackUpdate
from labrig.session.store import SessionWriter

#: Where a step's or list entry's resonance is read: the last this many seconds of its hold.
HOLD_AVERAGE_S = 1.0
#: The output write-ahead of a tracking run, in blocks: the loop's drive-change latency is
#: (this + 1) blocks, so tracking passes the low-latency value of
#: docs/decisions/0014-write-ahead.md, not the sweeps' default.
TRACK_WRITE_AHEAD_BLOCKS = 2
#: A step's refit is asked for this long before its hold ends (at most half the hold), so
#: that it is mostly done when the hold is (s of programme).
REFIT_LEAD_S = 5.0
#: The programme waits at most this long at a hold's end for its refit (s of wall time: a
#: refit's own clock; on the virtual bench, faster than real time, the wait is more of the
#: run's acquisition time); then the next step starts with the film in use and the refit
#: applies when it is in.
REFIT_WAIT_S = 60.0
#: A refit whose prediction at the voltage the loop is locked at is further than this share
#: of the band from the loop's f_r is not used (it would move the band off the resonance).
REFIT_AGREE_BAND = 0.25


@dataclass(frozen=True)
class StepRefit:
    """A refit between steps: the band's offset from the model at each of the programme's
    voltages (the refitted film's resonance less the start film's; None: it failed, the
    film in use stays), its one-line account and its wall time."""

    offsets_Hz: dict[float, float] | None
    message: str
    failed: bool
    seconds: float


class StepRefits(Protocol):
    """Refits in a worker: fed the run's blocks and rows, never waited on."""

    def block(self, hv_V: np.ndarray, displacement_m: np.ndarray) -> None: ...

    def rows(self, rows: np.ndarray) -> None: ...

    def submit(self, label: str) -> None: ...

    def poll(self) -> StepRefit | None: ...

    def close(self) -> None: ...


@dataclass(frozen=True)
class RunRecord:
    """What a `StepRefits` needs of the run: its session file's name and settings, the film
    it believes, the sample rate and the programme's voltages."""

    path: Path
    config_text: str
    actuator_text: str
    sample_rate_Hz: float
    voltages_V: tuple[float, ...]


def refit_holds(programme: Programme) -> list[Segment]:
    """The holds a refit follows: every step's or list entry's but the last."""
    return [s for s in programme.segments if s.kind == "hold"][:-1]


class RefitBetweenSteps:
    """A `TrackPlan` with a refit after each step's hold (a BlockPlan).

    Per block, before the plan steps it: take a finished refit; ask for the present hold's
    refit `REFIT_LEAD_S` before its end; hold the programme's clock at the hold's end while
    that refit runs (the DC stays at the step's voltage and the loop tracks on; at most
    `REFIT_WAIT_S`); and centre the band of the step the programme is at or goes to next on
    the latest refit, once per refit and step. A locked loop's lock-on offset (what it
    measured) is not second-guessed: a refit that disagrees with the lock at its present
    voltage by more than `REFIT_AGREE_BAND` of the band is not used.
    """

    def __init__(
        self,
        plan: TrackPlan,
        refits: StepRefits,
        description: str,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.plan = plan
        self.clock = clock
        self.refits = refits
        self.description = description
        self.holds = refit_holds(plan.s.programme)
        self.steps: list[StepRefit] = []
        self.held_s = 0.0  # the programme's clock waited this long for refits (s of DAQ)
        self._next = 0  # the next hold to ask a refit after
        self._asked: int | None = None  # the hold whose refit is running
        self._waited: set[int] = set()  # holds the programme has waited at
        self._held_from: int | None = None  # sample index the programme was held from
        self._held_since = 0.0  # and the clock's time then
        self._offsets: dict[float, float] | None = None
        self._generation = 0
        self._applied: set[tuple[int, float]] = set()
        self._unsent: list[TrackUpdate] = []
        self._last: TrackUpdate | None = None

    @property
    def finished(self) -> bool:
        return self.plan.finished

    @property
    def progress(self) -> tuple[int, int]:
        return self.plan.progress

    def begin(self, drive: DriveGenerator) -> Sequence[Record]:
        records = list(self.plan.begin(drive))
        records.append(Event(drive.samples / self.plan.fs, "info", self.description))
        return records

    def interrupted(self, drive: DriveGenerator) -> Sequence[Record]:
        return self.plan.interrupted(drive)

    def step(self, block: Block, drive: DriveGenerator) -> Sequence[Record]:
        records = self._before(block)
        try:
            out = list(self.plan.step(block, drive))
        except PlanStop as stop:
            raise PlanStop(stop.status, stop.reason, [*records, *stop.records]) from None
        for rec in out:
            if isinstance(rec, TrackUpdate):
                self._unsent.append(rec)
                self._last = rec
        return [*records, *out]

    # -- per block ----------------------------------------------------------------------
    def _before(self, block: Block) -> list[Record]:
        plan, t = self.plan, self.plan.t_prog
        now = block.start_index / plan.fs
        records: list[Record] = []
        result = self.refits.poll()
        if result is not None:
            records += self._take(result, now)
        if self._asked is None and self._next < len(self.holds):
            hold = self.holds[self._next]
            if t >= hold.end_s - min(REFIT_LEAD_S, 0.5 * hold.duration_s) - 1e-9:
                if self._unsent:
                    self.refits.rows(track_array(self._unsent))
                    self._unsent = []
                self.refits.submit(f"after {hold.to_V:g} V")
                self._asked = self._next
                self._next += 1
        if self._asked is not None and self._held_from is None:
            hold = self.holds[self._asked]
            at_end = t + plan.block_s > hold.end_s - 1e-9 and t <= hold.end_s + 1e-9
            if at_end and self._asked not in self._waited:
                self._waited.add(self._asked)
                plan.hold_programme(True)
                self._held_from = block.start_index
                self._held_since = self.clock()
        elif self._held_from is not None and self.clock() - self._held_since > REFIT_WAIT_S:
            records.append(
                Event(
                    now,
                    "warning",
                    (
                        f"tracking: the refit is still running after {REFIT_WAIT_S:g} s; the "
                        "next step starts with the film in use, the refit applies when it is in"
                    ),
                )
            )
            self._release_at(now)
        self._centre()
        return records

    def _take(self, result: StepRefit, now: float) -> list[Record]:
        self.steps.append(result)
        self._asked = None
        records: list[Record] = []
        if result.failed or result.offsets_Hz is None:
            records.append(Event(now, "warning", f"tracking: {result.message}"))
        else:
            problem = self._disagrees(result.offsets_Hz)
            if problem is None:
                self._offsets = result.offsets_Hz
                self._generation += 1
                records.append(Event(now, "info", f"tracking: {result.message}"))
            else:
                message = f"{result.message}; not used: {problem}; the previous film stays in use"
                self.steps[-1] = replace(result, failed=True, message=message)
                records.append(Event(now, "warning", f"tracking: {message}"))
        if self._held_from is not None:
            self._release_at(now)
        return records

    def _disagrees(self, offsets: dict[float, float]) -> str | None:
        """Why the refit contradicts the locked loop at its present voltage, or None."""
        last = self._last
        if last is None or not last.locked or not offsets:
            return None
        level = min(offsets, key=lambda v: abs(v - last.dc_V))
        if abs(level - last.dc_V) > 2.0:  # between two voltages: nothing to compare
            return None
        off = last.freq_Hz - (last.model_freq_Hz + offsets[level])
        if abs(off) <= REFIT_AGREE_BAND * self.plan.s.band_Hz:
            return None
        return (
            f"its f_r at {level:g} V is {off:+.2f} Hz off the locked loop's {last.freq_Hz:.2f} Hz"
        )

    def _release_at(self, now: float) -> None:
        assert self._held_from is not None
        self.held_s += now - self._held_from / self.plan.fs
        self._held_from = None
        self.plan.hold_programme(False)

    def _centre(self) -> None:
        """Centre the band on the latest refit at the step the programme is at or (in a
        hold's last block, or held at its end) goes to next."""
        if self._offsets is None:
            return
        plan, t = self.plan, self.plan.t_prog
        segments = plan.s.programme.segments
        seg = plan.s.programme.segment_at(t)
        target = seg.to_V
        if seg.kind == "hold" and (
            self._held_from is not None or t + plan.block_s > seg.end_s - 1e-9
        ):
            i = segments.index(seg)
            if i + 1 < len(segments):
                target = segments[i + 1].to_V
        key = (self._generation, target)
        if key in self._applied or target not in self._offsets:
            return
        self._applied.add(key)
        plan.set_band_offset(self._offsets[target])


@dataclass(frozen=True)
class TrackOutcome:
    path: Path
    result: RunResult
    settings: TrackSettings
    start: Start
    rows: np.ndarray  # structured, the /track table
    events: tuple[Event, ...]
    samples: int
    sample_rate_Hz: float
    tracking_from_s: float  # when the drive first reached the programme's start voltage
    window_s: float  # one loop update
    truth_Hz: np.ndarray | None = None  # virtual bench: the plant's phase resonance per row
    truth_small_signal_Hz: np.ndarray | None = None
    resonance_at: list[dict[str, Any]] = field(default_factory=list)
    #: with `refit_each_step`: each refit between steps, and how long the programme waited
    refits: tuple[StepRefit, ...] = ()
    refit_wait_s: float = 0.0

    @property
    def duration_s(self) -> float:
        """Measurement time: the samples the DAQ acquired over its rate."""
        return self.samples / self.sample_rate_Hz

    @property
    def lock_fraction(self) -> float:
        """Time locked over the time from reaching the start voltage to the last row."""
        rows = self.rows
        if rows.size == 0:
            return 0.0
        window = self.window_s
        span = float(rows["time_s"][-1] + 0.5 * window - self.tracking_from_s)
        return min(1.0, float(np.sum(rows["locked"])) * window / span) if span > 0 else 0.0

    def tracking_error_rms_Hz(self, small_signal: bool = False) -> float | None:
        truth = self.truth_small_signal_Hz if small_signal else self.truth_Hz
        if truth is None:
            return None
        locked = self.rows["locked"]
        if not locked.any():
            return None
        err = self.rows["freq_Hz"][locked] - truth[locked]
        return float(np.sqrt(np.mean(err**2)))

    def summary(self) -> dict[str, Any]:
        """The CLI's JSON and a campaign's summary row."""
        out: dict[str, Any] = {
            "file": str(self.path),
            "points": int(self.rows.size),
            "duration_s": self.duration_s,
            "wall_s": self.result.wall_s,
            "lock_fraction": self.lock_fraction,
            "exit_status": self.result.exit_status,
            "reason": self.result.reason,
            "programme": f"{self.settings.programme.kind} {self.settings.programme.text}",
            "ac_V": self.settings.ac_V,
            "bandwidth_Hz": self.settings.bandwidth_Hz,
            "model_method": self.start.model_method,
            "resonance_at": self.resonance_at,
        }
        if self.settings.refit_each_step:
            out["refits"] = [r.message for r in self.refits]
            out["refit_wait_s"] = self.refit_wait_s
        if self.truth_Hz is not None:
            out["tracking_error_rms_Hz"] = self.tracking_error_rms_Hz()
            out["tracking_error_small_signal_rms_Hz"] = self.tracking_error_rms_Hz(True)
            out["truth"] = "phase resonance of the plant at each row's state and drive"
        return _finite(out)


def check_track(bench: Bench, settings: TrackSettings, start_hz: float) -> None:
    """Refuse a run the bench's limits forbid, before any file (GuardViolation, one line),
    and a refit between steps of a programme without steps (ConfigError).
    `start_hz`: the model's prediction (the settings' `start_hz`, if given, wins)."""
    p = settings.programme
    if settings.refit_each_step and p.kind == "ramp":
        raise ConfigError(
            "tracking: refit_each_step = true needs steps or a list (a ramp has no holds "
            "to refit after)"
        )
    if settings.start_hz is not None:
        start_hz = settings.start_hz
    top_hz = start_hz + settings.band_Hz
    bench.guard.check_setpoint(p.max_V, settings.ac_V, top_hz)
    bench.guard.check_setpoint(p.min_V, settings.ac_V, top_hz)


def within_guard(bench: Bench, settings: TrackSettings, start_hz: float) -> TrackSettings:
    """The settings with `search_span_Hz` cut to what the bench's limits allow at the
    programme's voltages (the slew and the current grow with the frequency), so a search
    never asks the guard for a drive it refuses. The cut span is recorded with the run."""
    first = settings.start_hz if settings.start_hz is not None else start_hz
    p = settings.programme

    def allowed(span: float) -> bool:
        try:
            for dc in (p.max_V, p.min_V):
                bench.guard.check_setpoint(dc, settings.ac_V, first + span)
        except GuardViolation:
            return False
        return True

    if settings.search_span_Hz <= settings.band_Hz or allowed(settings.search_span_Hz):
        return settings
    low, high = settings.band_Hz, settings.search_span_Hz  # check_track passed the band
    for _ in range(30):
        mid = 0.5 * (low + high)
        low, high = (mid, high) if allowed(mid) else (low, mid)
    return replace(settings, search_span_Hz=low)


def estimated_s(settings: TrackSettings, dc_ramp_V_per_s: float) -> float:
    """The run's expected length: the programme, the DC ramp in and out at the bench's
    rate, and about 3 s of acquisition (the programme's clock stands still while unlocked,
    so a lost lock adds to it)."""
    p = settings.programme
    return p.duration_s + 2 * p.max_V / dc_ramp_V_per_s + 3.0


def plan_start(bench: Bench, settings: TrackSettings) -> Start:
    """The model's prediction at the first voltage, the Q to plan with, the overlay method."""
    p = settings.programme
    prediction = predict(bench, p.start_V, settings.ac_V)
    damping = planning_damping(bench)
    if prediction is None:
        raise ModelError(f"tracking: the model has no resonance at {p.start_V:g} V to start from")
    method, _ = history_method(bench.model, p.start_V, settings.ac_V, damping)
    return Start(prediction.resonance_Hz, prediction.q, method, damping)


def make_plan(bench: Bench, settings: TrackSettings, start: Start) -> TrackPlan:
    params = bench.config.actuator
    return TrackPlan(
        settings,
        start,
        bench.model,
        bench.sample_rate_Hz,
        bench.block_size,
        bench.config.limits.dc_ramp_V_per_s,
        params.end_mass_kg,
        params.actuator_mass_kg,
    )


def run_track(
    bench: Bench,
    settings: TrackSettings,
    path: Path,
    record_sinks: Sequence[Callable[[Record], None]] = (),
    block_sinks: Sequence[Callable[[Block], None]] = (),
    engine_hook: Callable[[RunEngine], None] | None = None,
    on_laser_invalid: str = "abort",
    truth: bool = True,
    plan_hook: Callable[[TrackPlan], None] | None = None,
    write_ahead_blocks: int = TRACK_WRITE_AHEAD_BLOCKS,
    refits_for: Callable[[RunRecord], tuple[StepRefits, str]] | None = None,
) -> TrackOutcome:
    """Track the resonance through the programme into a new session file at `path`.

    Blocks until the run has ended at 0 V, like `run_sweep`. `record_sinks` get every record
    as it happens (SessionStart, a TrackUpdate per loop update, Events incl. "lock",
    "unlock" and "setting", SessionStop); `engine_hook` gets the engine (pause, abort,
    emergency stop, progress) and `plan_hook` the plan (`set_bandwidth`) before the run.
    `truth`: on the virtual bench, compare every row with the plant's true resonance.
    `write_ahead_blocks`: the output's write-ahead (recorded, so a replay steps alike).
    `refits_for`: with `settings.refit_each_step`, makes the worker that refits between
    steps and the line that describes it (labrig.identify.step_learning); required then.
    """
    if settings.refit_each_step and refits_for is None:
        raise ConfigError("tracking: refit_each_step = true, but no refit was set up for it")
    start = plan_start(bench, settings)
    check_track(bench, settings, start.freq_hz)
    settings = within_guard(bench, settings, start.freq_hz)
    plan = make_plan(bench, settings, start)
    if plan_hook is not None:
        plan_hook(plan)
    config_text = bench.config.text + "\n" + settings_table(settings, start, write_ahead_blocks)
    actuator_text = (
        bench.config.actuator_path.read_text(encoding="utf-8")
        if bench.config.actuator_path.is_file()
        else ""
    )
    refits: StepRefits | None = None
    stepped: TrackPlan | RefitBetweenSteps = plan
    if settings.refit_each_step and refits_for is not None:
        voltages = tuple(sorted({s.to_V for s in settings.programme.segments}))
        refits, description = refits_for(
            RunRecord(path, config_text, actuator_text, bench.sample_rate_Hz, voltages)
        )
        stepped = RefitBetweenSteps(plan, refits, description)
    try:
        writer = SessionWriter(
            path,
            backend=bench.config.backend,
            config_text=config_text,
            sample_rate_Hz=bench.sample_rate_Hz,
            actuator_text=actuator_text,
            plant_actuator_text=plant_actuator_text(bench.config),
            track=True,
            raw_scales=raw_scales(bench),
        )
    except BaseException:
        if refits is not None:
            refits.close()
        raise
    rows: list[TrackUpdate] = []
    events: list[Event] = []

    def record(rec: Record) -> None:
        if isinstance(rec, TrackUpdate):
            rows.append(rec)
            writer.append_track(rec)
        elif isinstance(rec, Event):
            events.append(rec)
            writer.append_event(rec.time_s, rec.kind, rec.message)
        elif isinstance(rec, SessionStop):
            writer.close(rec.exit_status, rec.reason, rec.analysis)

    def raw(block: Block) -> None:
        writer.append_raw(block.drive_V, block.hv_V, block.current_A, block.displacement_m)

    fed = [] if refits is None else [lambda b: refits.block(b.hv_V, b.displacement_m)]
    engine = RunEngine(
        bench,
        [record, *record_sinks],
        [raw, *fed, *block_sinks],
        on_laser_invalid=on_laser_invalid,
        write_ahead_blocks=write_ahead_blocks,
    )
    p = settings.programme
    session_start = SessionStart(
        backend=bench.config.backend,
        sample_rate_Hz=bench.sample_rate_Hz,
        config_text=bench.config.text,
        planned_points=math.ceil(p.duration_s / plan.window_s),
        estimated_s=estimated_s(settings, bench.config.limits.dc_ramp_V_per_s),
        model_resonance_Hz=start.freq_hz,
        model_method=start.model_method,
    )
    offset_s = bench.plant.time_s if bench.plant is not None else 0.0
    try:
        if engine_hook is not None:
            engine_hook(engine)
        result = engine.run(stepped, session_start)
        outcome = _outcome(
            bench, settings, start, path, result, rows, events, plan, offset_s, truth
        )
        if isinstance(stepped, RefitBetweenSteps):
            outcome = replace(outcome, refits=tuple(stepped.steps), refit_wait_s=stepped.held_s)
        engine.finish(_analysis(outcome))
        writer.close(result.exit_status, result.reason)
    except KeyboardInterrupt:
        writer.close("aborted", "interrupted (Ctrl-C)")
        raise
    except SystemExit as exc:
        writer.close("aborted", exit_reason(exc))
        raise
    except BaseException as exc:
        writer.close("failed", f"{type(exc).__name__}: {exc}")
        raise
    finally:
        if refits is not None:
            refits.close()
    return outcome


def track_array(rows: Sequence[TrackUpdate]) -> np.ndarray:
    from labrig.session.store import TRACK_DTYPE

    return np.array([r.row() for r in rows], dtype=TRACK_DTYPE)


def _outcome(
    bench: Bench,
    settings: TrackSettings,
    start: Start,
    path: Path,
    result: RunResult,
    rows: list[TrackUpdate],
    events: list[Event],
    plan: TrackPlan,
    offset_s: float,
    truth: bool,
) -> TrackOutcome:
    table = track_array(rows)
    truth_hz = truth_small = None
    if truth and bench.plant is not None and table.size:
        t = table["time_s"] + offset_s
        truth_hz = bench.plant.true_resonance_series(t, table["dc_V"], table["ac_V"])
        truth_small = bench.plant.true_resonance_series(
            t, table["dc_V"], table["ac_V"], "small-signal"
        )
    tracking_from = plan.tracking_from_s if plan.tracking_from_s is not None else 0.0
    return TrackOutcome(
        path,
        result,
        settings,
        start,
        table,
        tuple(events),
        result.samples,
        bench.sample_rate_Hz,
        tracking_from,
        plan.window_s,
        truth_hz,
        truth_small,
        resonance_at(table, settings.programme),
    )


def resonance_at(rows: np.ndarray, programme: Programme) -> list[dict[str, Any]]:
    """The resonance at each of the programme's report points, from the locked rows.

    On a ramp: linear interpolation in Φ_DC between the locked rows either side of the
    voltage, on the leg (up or down) it belongs to. After a step or a list entry: the mean
    of the last `HOLD_AVERAGE_S` of locked rows at that voltage. The uncertainty is the
    loop's own (`freq_stderr_Hz` of the nearest row).
    """
    out: list[dict[str, Any]] = []
    locked = rows[rows["locked"]] if rows.size else rows
    if locked.size == 0:
        return out
    if programme.kind == "ramp":
        legs = _ramp_legs(locked, programme)
        for rep in programme.reports:
            leg = legs.get(rep.direction)
            value = _crossing(leg, rep.dc_V) if leg is not None else None
            if value is not None:
                out.append({"dc_V": rep.dc_V, "direction": rep.direction, **value})
        return out
    after = -math.inf
    for rep in programme.reports:
        at = np.abs(locked["dc_V"] - rep.dc_V) < 2.0
        times = locked["time_s"]
        candidates = np.flatnonzero(at & (times > after))
        if candidates.size == 0:
            continue
        # the plateau: the contiguous run of rows at this voltage from the first candidate
        first = candidates[0]
        last = first
        while last + 1 < locked.size and at[last + 1]:
            last += 1
        after = times[last]
        sel = locked[first : last + 1]
        sel = sel[sel["time_s"] >= sel["time_s"][-1] - HOLD_AVERAGE_S]
        out.append(
            {
                "dc_V": rep.dc_V,
                "direction": rep.direction,
                **_values(sel, float(np.mean(sel["freq_Hz"]))),
            }
        )
    return out


def _ramp_legs(rows: np.ndarray, programme: Programme) -> dict[str, np.ndarray]:
    if len(programme.segments) == 1:
        return {programme.segments[0].direction: rows}
    turn = int(np.argmax(rows["dc_V"]))  # "updown": up to the top, then down
    return {"up": rows[: turn + 1], "down": rows[turn:]}


def _crossing(rows: np.ndarray, dc_V: float) -> dict[str, Any] | None:
    dc = rows["dc_V"]
    if rows.size < 2 or not dc.min() - 2.0 <= dc_V <= dc.max() + 2.0:
        return None  # (2 V: the measured DC at a ramp's end may stop short of the nominal)
    i = int(np.argmin(np.abs(dc - dc_V)))
    j = i + 1 if (i + 1 < rows.size and (dc[i + 1] - dc_V) * (dc[i] - dc_V) <= 0) else i - 1
    j = min(max(j, 0), rows.size - 1)
    if dc[j] == dc[i]:
        return _values(rows[i : i + 1], float(rows["freq_Hz"][i]))
    w = (dc_V - dc[i]) / (dc[j] - dc[i])
    pair = rows[[i, j]]
    freq = float((1 - w) * rows["freq_Hz"][i] + w * rows["freq_Hz"][j])
    return _values(pair, freq, w)


def _values(rows: np.ndarray, freq: float, w: float | None = None) -> dict[str, Any]:
    def mix(name: str) -> float:
        if w is None or rows.size < 2:
            return float(np.mean(rows[name]))
        return float((1 - w) * rows[name][0] + w * rows[name][1])

    return {
        "resonance_Hz": freq,
        "resonance_stderr_Hz": float(rows["freq_stderr_Hz"][-1]),
        "q": mix("q"),
        "stiffness_N_per_m": mix("stiffness_N_per_m"),
        "stiffness_paper_N_per_m": mix("stiffness_paper_N_per_m"),
        "model_resonance_Hz": mix("model_freq_Hz"),
        "time_s": mix("time_s"),
    }


def _analysis(outcome: TrackOutcome) -> dict[str, Any]:
    summary = outcome.summary()
    out: dict[str, Any] = {
        "kind": "tracking",
        "lock_fraction": summary["lock_fraction"],
        "points": summary["points"],
        "model_method": summary["model_method"],
        "resonance_at_json": json.dumps(summary["resonance_at"]),
    }
    for key in ("tracking_error_rms_Hz", "tracking_error_small_signal_rms_Hz"):
        if summary.get(key) is not None:
            out[key] = summary[key]
    return out


def _finite(obj: Any) -> Any:
    """JSON-ready: NaN and inf become None."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_finite(v) for v in obj]
    return obj
