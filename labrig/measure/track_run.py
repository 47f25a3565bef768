"""One tracking run: plan, engine, session file (with /track) and summary, closed on every path.

`run_track` is `run_sweep`'s sibling: the model predicts where to start, the engine steps
the tracking plan (labrig.measure.tracking) through its usual exits, the session file gets
`/raw`, `/track` and `/events`, and the summary reports the resonance at the programme's
voltages. On the virtual bench it also measures the tracking error against the plant's
true resonance at the time of every row (drivers.sim.plant.Plant.true_resonance_series).
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from labrig.bench.instruments import Bench
from labrig.bench.plant_film import plant_actuator_text
from labrig.bench.safety import GuardViolation, exit_reason
from labrig.measure.acquisition import Block, raw_scales
from labrig.measure.engine import RunEngine, RunResult
from labrig.measure.measurement import planning_damping, predict
from labrig.measure.model_history import history_method
from labrig.measure.programme import Programme
from labrig.measure.tracking import Start, TrackPlan, TrackSettings, settings_table
from labrig.models import ModelError
from labrig.session.records import Event, Record, SessionStart, SessionStop, TrackUpdate
from labrig.session.store import SessionWriter

#: Where a step's or list entry's resonance is read: the last this many seconds of its hold.
HOLD_AVERAGE_S = 1.0
#: The output write-ahead of a tracking run, in blocks: the loop's drive-change latency is
#: (this + 1) blocks, so tracking passes the low-latency value of
#: docs/decisions/0014-write-ahead.md, not the sweeps' default.
TRACK_WRITE_AHEAD_BLOCKS = 2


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
        if self.truth_Hz is not None:
            out["tracking_error_rms_Hz"] = self.tracking_error_rms_Hz()
            out["tracking_error_small_signal_rms_Hz"] = self.tracking_error_rms_Hz(True)
            out["truth"] = "phase resonance of the plant at each row's state and drive"
        return _finite(out)


def check_track(bench: Bench, settings: TrackSettings, start_hz: float) -> None:
    """Refuse a run the bench's limits forbid, before any file (GuardViolation, one line).
    `start_hz`: the model's prediction (the settings' `start_hz`, if given, wins)."""
    p = settings.programme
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
        raise ModelError(
            f"tracking: the model has no resonance at {p.start_V:g} V to start from"
        )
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
) -> TrackOutcome:
    """Track the resonance through the programme into a new session file at `path`.

    Blocks until the run has ended at 0 V, like `run_sweep`. `record_sinks` get every record
    as it happens (SessionStart, a TrackUpdate per loop update, Events incl. "lock",
    "unlock" and "setting", SessionStop); `engine_hook` gets the engine (pause, abort,
    emergency stop, progress) and `plan_hook` the plan (`set_bandwidth`) before the run.
    `truth`: on the virtual bench, compare every row with the plant's true resonance.
    `write_ahead_blocks`: the output's write-ahead (recorded, so a replay steps alike).
    """
    start = plan_start(bench, settings)
    check_track(bench, settings, start.freq_hz)
    settings = within_guard(bench, settings, start.freq_hz)
    plan = make_plan(bench, settings, start)
    if plan_hook is not None:
        plan_hook(plan)
    writer = SessionWriter(
        path,
        backend=bench.config.backend,
        config_text=bench.config.text
        + "\n"
        + settings_table(settings, start, write_ahead_blocks),
        sample_rate_Hz=bench.sample_rate_Hz,
        actuator_text=bench.config.actuator_path.read_text(encoding="utf-8")
        if bench.config.actuator_path.is_file()
        else "",
        plant_actuator_text=plant_actuator_text(bench.config),
        track=True,
        raw_scales=raw_scales(bench),
    )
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

    engine = RunEngine(
        bench,
        [record, *record_sinks],
        [raw, *block_sinks],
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
        result = engine.run(plan, session_start)
        outcome = _outcome(
            bench, settings, start, path, result, rows, events, plan, offset_s, truth
        )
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
