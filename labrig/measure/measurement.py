"""One measured sweep: plan, engine, session file and fit, closed properly on every path.

`run_sweep` predicts the resonance with the model (it seeds the plan's settle times and the
adaptive search), streams everything into one session file, fits the points at the end and
writes the fit beside the model's prediction into `/analysis`. Whatever ends the run —
the last point, an abort, a fault, an exception, Ctrl-C — the output is at 0 V and the file
is complete with its exit status.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from labrig.bench.instruments import Bench
from labrig.bench.plant_film import plant_actuator_text
from labrig.bench.safety import exit_reason
from labrig.measure.acquisition import Acquisition, Block, raw_scales
from labrig.measure.creep_prior import creep_prior
from labrig.measure.engine import RunEngine, RunResult
from labrig.measure.fit import FitError, ResonanceFit, fit_points
from labrig.measure.method_choice import predict_for
from labrig.measure.sweep import (
    Plan,
    Resonator,
    SweepSettings,
    adaptive_plan,
    estimate_duration,
    grid,
    longest_duration,
    planned_points,
    uniform_plan,
)
from labrig.measure.sweep_limits import within_search_limits
from labrig.measure.sweep_warnings import SweepWarnings
from labrig.models import ActuatorModel, ModelError, small_signal
from labrig.models.creep import resonance_after
from labrig.models.methods import OperatingPoint, resonance
from labrig.session.errors import StorageError
from labrig.session.records import Event, ExitStatus, Point, Record, SessionStart, SessionStop
from labrig.session.store import SessionWriter

#: Q assumed for planning when nothing better is known (the real bench is heavily damped).
DEFAULT_Q = 20.0


@dataclass(frozen=True)
class Prediction:
    resonance_Hz: float
    method: str
    q: float
    fresh_resonance_Hz: float | None = None  # before any creep (ζ = λ1p)
    creep_time_s: float | None = None  # time after the DC step the prediction is for
    peak_Hz: float | None = None  # peak of the response curve (HB at the drive) + creep
    peak_method: str | None = None


@dataclass(frozen=True)
class SweepOutcome:
    path: Path
    result: RunResult
    fit: ResonanceFit | None
    fit_error: str | None
    prediction: Prediction | None
    estimated_s: float
    settings: SweepSettings
    #: one line per warning: not settled, laser invalid, clipped, fit mismatch or refusal
    warnings: tuple[str, ...] = ()

    @property
    def fit_status(self) -> str:
        """ "ok" or "model-mismatch" (the fit's verdict), or "refused" (no fit)."""
        return self.fit.status if self.fit is not None else "refused"

    def summary(self) -> dict[str, Any]:
        """The outcome as plain values: the CLI's JSON and a campaign's summary row."""
        fit, pred, result = self.fit, self.prediction, self.result
        return {
            "file": str(self.path),
            "dc_V": self.settings.dc_V,
            "ac_V": self.settings.ac_V,
            "resonance_Hz": fit.resonance_Hz if fit else None,
            "resonance_stderr_Hz": fit.resonance_stderr_Hz if fit else None,
            "q": fit.q if fit else None,
            "q_stderr": fit.q_stderr if fit else None,
            "stiffness_N_per_m": fit.stiffness_N_per_m if fit else None,
            "stiffness_stderr_N_per_m": fit.stiffness_stderr_N_per_m if fit else None,
            "stiffness_paper_N_per_m": fit.stiffness_paper_N_per_m if fit else None,
            "model_resonance_Hz": pred.resonance_Hz if pred else None,
            "model_method": pred.method if pred else None,
            "model_resonance_fresh_Hz": pred.fresh_resonance_Hz if pred else None,
            "points": len(result.points),
            "duration_s": result.measurement_s,  # measurement time (DAQ)
            "wall_s": result.wall_s,
            "exit_status": result.exit_status,
            "reason": result.reason,
            "fit_status": self.fit_status,
            "fit_reason": (fit.status_reason if fit else self.fit_error) or "",
            "chi2_reduced": fit.chi2_reduced if fit else None,
            "fit_terms": list(fit.terms) if fit else [],
            "drift_Hz_per_s": fit.drift_Hz_per_s if fit else None,
            "warnings": list(self.warnings),
        }


def planning_damping(bench: Bench, fit: ResonanceFit | None = None) -> float:
    """The damping ratio to predict with: the virtual bench's own, else the fit's, else
    the planning default."""
    plant = bench.config.plant
    if plant is not None and plant.damping_ratio > 0:
        return plant.damping_ratio
    if fit is not None and fit.q > 0:
        return 1.0 / (2.0 * fit.q)
    return 1.0 / (2.0 * DEFAULT_Q)


def predict(
    bench: Bench, dc_V: float, ac_V: float = 0.0, model: ActuatorModel | None = None
) -> Prediction | None:
    """The model's resonance for planning (the sweep-planning scene) and the Q to plan with;
    `model`: another film's (a refitted one) instead of the bench's."""
    damping = planning_damping(bench)
    op = OperatingPoint(dc_V=dc_V, ac_V=ac_V, damping=damping)
    try:
        res, _why = predict_for("sweep-planning", model or bench.model, op)
    except ModelError:
        return None
    return Prediction(res.frequency_hz, res.method, 1.0 / (2.0 * damping))


def planning_resonator(settings: SweepSettings, prediction: Prediction | None) -> Resonator:
    """What the plan assumes: the settings' `start_resonance_hz` (with the prediction's Q),
    else the prediction, else mid-range with the default Q.

    One function for the sweep, its dry run and its replay, so that all plan alike."""
    q = prediction.q if prediction is not None else DEFAULT_Q
    if settings.start_resonance_hz is not None:  # the user's (or a refitted model's) start
        return Resonator(settings.start_resonance_hz, q)
    if prediction is not None:
        return Resonator(prediction.resonance_Hz, prediction.q)
    return Resonator(float(np.median(grid(settings))), DEFAULT_Q)


def estimate_for(bench: Bench, settings: SweepSettings, resonator: Resonator) -> float:
    """The plan's expected DAQ time on this bench (its block size, latency and ramp rate)."""
    block_s = bench.block_size / bench.sample_rate_Hz
    return estimate_duration(
        settings,
        resonator,
        block_s=block_s,
        latency_s=(Acquisition.WRITE_AHEAD_BLOCKS + 1) * block_s,
        ramp_V_per_s=bench.config.limits.dc_ramp_V_per_s,
    )


def longest_for(bench: Bench, settings: SweepSettings, resonator: Resonator) -> float:
    """An upper bound on the plan's DAQ time on this bench (`longest_duration`)."""
    block_s = bench.block_size / bench.sample_rate_Hz
    return longest_duration(
        settings,
        resonator,
        block_s=block_s,
        latency_s=(Acquisition.WRITE_AHEAD_BLOCKS + 1) * block_s,
        ramp_V_per_s=bench.config.limits.dc_ramp_V_per_s,
    )


def make_plan(settings: SweepSettings, resonator: Resonator) -> Plan:
    if settings.mode == "adaptive":
        return adaptive_plan(settings, resonator)
    return uniform_plan(settings, resonator)


def sweep_text(settings: SweepSettings) -> str:
    """The sweep settings as TOML, stored with the session for provenance."""
    lines = ["[sweep]"]
    for key in (
        "dc_V",
        "ac_V",
        "start_hz",
        "stop_hz",
        "points",
        "spacing",
        "mode",
        "resolution_hz",
        "max_points",
        "start_resonance_hz",
        "search_span_hz",
        "search_span_low_hz",
    ):
        value = getattr(settings, key)
        if value is None:  # not given: TOML has no null
            continue
        lines.append(f"{key} = {value!r}" if isinstance(value, str) else f"{key} = {value}")
    for table in ("settle", "integrate"):
        lines.append(f"[sweep.{table}]")
        rules = getattr(settings, table)
        lines += [f"{k} = {v}" for k, v in vars(rules).items()]
    return "\n".join(lines).replace("'", '"') + "\n"


def run_sweep(
    bench: Bench,
    settings: SweepSettings,
    path: Path,
    record_sinks: Sequence[Callable[[Record], None]] = (),
    block_sinks: Sequence[Callable[[Block], None]] = (),
    engine_hook: Callable[[RunEngine], None] | None = None,
    on_laser_invalid: str = "abort",
) -> SweepOutcome:
    """Measure one sweep into a new session file at `path`."""
    bench.guard.check_setpoint(settings.dc_V, settings.ac_V, settings.stop_hz)  # before any file
    bench.guard.check_at_zero()
    settings = within_search_limits(bench, settings)  # recorded as cut, so a replay alike
    prediction = predict(bench, settings.dc_V, settings.ac_V)
    resonator = planning_resonator(settings, prediction)
    estimated = estimate_for(bench, settings, resonator)
    planned = planned_points(settings)
    warnings = SweepWarnings.for_bench(bench)
    writer = SessionWriter(
        path,
        backend=bench.config.backend,
        config_text=bench.config.text + "\n" + sweep_text(settings),
        sample_rate_Hz=bench.sample_rate_Hz,
        actuator_text=bench.config.actuator_path.read_text(encoding="utf-8")
        if bench.config.actuator_path.is_file()
        else "",
        plant_actuator_text=plant_actuator_text(bench.config),
        raw_scales=raw_scales(bench),
    )

    def record(rec: Record) -> None:
        if isinstance(rec, Point):
            writer.append_point(rec)
        elif isinstance(rec, Event):
            writer.append_event(rec.time_s, rec.kind, rec.message)
        elif isinstance(rec, SessionStop):
            writer.close(rec.exit_status, rec.reason, rec.analysis)

    def raw(block: Block) -> None:
        writer.append_raw(block.drive_V, block.hv_V, block.current_A, block.displacement_m)

    sinks = [record, warnings.record, *record_sinks]
    engine = RunEngine(
        bench, sinks, [raw, warnings.block, *block_sinks], on_laser_invalid=on_laser_invalid
    )
    start = SessionStart(
        backend=bench.config.backend,
        sample_rate_Hz=bench.sample_rate_Hz,
        config_text=bench.config.text,
        planned_points=planned,
        estimated_s=estimated,
        model_resonance_Hz=prediction.resonance_Hz if prediction else None,
        model_method=prediction.method if prediction else None,
    )
    # From here on the file exists: whatever ends this function, it is closed and marked.
    try:
        if engine_hook is not None:
            engine_hook(engine)
        result = engine.run(make_plan(settings, resonator), start)
        fit, fit_error = _fit(bench, result.points, settings)
        if fit is not None and prediction is not None:
            prediction = _offline_prediction(bench, settings, result.points, fit, prediction)
        if result.points:
            warnings.fit_result(fit, fit_error)
        for message in warnings.late_messages:  # into the file's events and the GUI's list
            for sink in (record, *record_sinks):
                sink(Event(result.samples / bench.sample_rate_Hz, "warning", message))
        engine.finish(_analysis(fit, fit_error, prediction, warnings.messages))
        writer.close(result.exit_status, result.reason)  # no-op when the stop record closed it
    except StorageError as exc:  # the file could not be written: one line, exit 1
        with contextlib.suppress(StorageError):
            writer.close("failed", f"recording failed: {exc}")
        raise StorageError(_storage_failure(exc, writer, engine)) from None
    except KeyboardInterrupt:
        _close_after(writer, "aborted", "interrupted (Ctrl-C)", prediction)
        raise
    except SystemExit as exc:  # a SIGTERM that reached here (labrig.bench.safety.Terminated)
        _close_after(writer, "aborted", exit_reason(exc), prediction)
        raise
    except BaseException as exc:
        _close_after(writer, "failed", f"{type(exc).__name__}: {exc}", prediction)
        raise
    return SweepOutcome(
        path, result, fit, fit_error, prediction, estimated, settings, tuple(warnings.messages)
    )


def _close_after(
    writer: SessionWriter, status: ExitStatus, reason: str, prediction: Prediction | None
) -> None:
    """Close the file on the way out of an exception (which goes on; a storage failure
    meanwhile is in `writer.failure`)."""
    with contextlib.suppress(StorageError):
        writer.close(status, reason, _analysis(None, "not fitted", prediction))


def _storage_failure(exc: StorageError, writer: SessionWriter, engine: RunEngine) -> str:
    """The one line for a run the disk (or the file) failed: what, the output, the file."""
    ending = engine.last_result.ending if engine.last_result is not None else None
    if ending is None:
        output = "the output was never raised"
    elif ending.dropped:
        output = f"the output {ending.how.replace(': ', ' to 0 V: ')}"
    else:
        output = "the output was ramped to 0 V"
    marked = (
        "the file is marked failed"
        if writer.marked
        else "the file could not be marked failed (it reads as not closed cleanly)"
    )
    return f"recording failed: {exc}; {output}; {marked}"


def _offline_prediction(
    bench: Bench,
    settings: SweepSettings,
    points: list[Point],
    fit: ResonanceFit,
    planned: Prediction,
) -> Prediction:
    """The model values the measured resonance is compared with, like with like.

    The fit's f_r is the *natural* frequency at vanishing amplitude at its reference time
    (the span's middle when the fit followed the creep): it is compared with the
    small-signal frequency after the film's creep at the same time (without times, when
    the sweep passed the resonance). The AC
    drive's own softening of the film (its mean square, −0.0075 Hz at 150 V,
    docs/decisions/0015-honest-fits.md) is left out of the prediction. The fit's *peak*
    frequency (where the amplitude is largest, lower by √(1 − 1/2Q²)) is compared with
    harmonic balance at the sweep's drive and damping (a peak is a property of the forced
    response, which only harmonic balance and the ODE sweep compute; harmonic balance is
    the offline-analysis scene's choice), shifted by the same creep. The DC is applied as
    the session starts, to a film relaxed at the pre-stretch (the virtual bench's start
    state and model.md's ζ(0) = λ1p).
    """
    try:
        if fit.reference_time_s is not None:
            t_s = fit.reference_time_s
            crept = resonance_after(bench.model, settings.dc_V, t_s).frequency_hz
        else:
            nearest = min(points, key=lambda p: abs(p.frequency_Hz - fit.resonance_Hz))
            t_s = nearest.start_index / bench.sample_rate_Hz
            crept = resonance_after(bench.model, settings.dc_V, t_s).frequency_hz
    except ModelError:
        return planned
    fresh = small_signal(bench.model, settings.dc_V).frequency_hz
    op = OperatingPoint(
        dc_V=settings.dc_V, ac_V=settings.ac_V, damping=planning_damping(bench, fit)
    )
    try:
        peak = resonance("harmonic-balance", bench.model, op)
        peak_Hz: float | None = peak.frequency_hz + (crept - fresh)
        peak_method: str | None = "harmonic-balance + creep"
    except ModelError:  # e.g. no convergence at a large drive: no peak prediction
        peak_Hz = peak_method = None
    return Prediction(
        crept,
        "small-signal + creep",
        planned.q,
        fresh_resonance_Hz=fresh,
        creep_time_s=t_s,
        peak_Hz=peak_Hz,
        peak_method=peak_method,
    )


def _fit(
    bench: Bench, points: list[Point], settings: SweepSettings
) -> tuple[ResonanceFit | None, str | None]:
    """The sweep's resonance fit, its creep term held to the bench model's creep over the
    points' span (`creep_prior`: the DC applied as the session starts, as the offline
    prediction has it)."""
    params = bench.config.actuator
    prior = None
    if points:
        fs = bench.sample_rate_Hz
        span = (min(p.start_index for p in points) / fs, max(p.stop_index for p in points) / fs)
        prior = creep_prior(bench.model, settings.dc_V, span)
    try:
        fit = fit_points(
            points,
            settings.ac_V,
            params.end_mass_kg,
            params.actuator_mass_kg,
            sample_rate_Hz=bench.sample_rate_Hz,
            creep_prior=prior,
        )
    except FitError as exc:
        return None, str(exc)
    return fit, None


def _analysis(
    fit: ResonanceFit | None,
    fit_error: str | None,
    prediction: Prediction | None,
    warnings: Sequence[str] = (),
) -> dict[str, Any]:
    out: dict[str, Any] = {
        "fit_status": fit.status if fit else "refused",
        "fit_reason": (fit.status_reason if fit else fit_error) or "",
        "warnings": "\n".join(warnings),
    }
    if fit is not None:
        out.update(
            {
                "resonance_Hz": fit.resonance_Hz,
                "resonance_stderr_Hz": fit.resonance_stderr_Hz,
                "q": fit.q,
                "q_stderr": fit.q_stderr,
                "stiffness_N_per_m": fit.stiffness_N_per_m,
                "stiffness_stderr_N_per_m": fit.stiffness_stderr_N_per_m,
                "stiffness_paper_N_per_m": fit.stiffness_paper_N_per_m,
                "chi2_reduced": fit.chi2_reduced,
                "fit_dof": fit.dof,
                "fit_terms": ", ".join(fit.terms),
            }
        )
        if fit.runs_p is not None:
            out["fit_runs_p"] = fit.runs_p
        if fit.drift_Hz_per_s is not None:
            out["drift_Hz_per_s"] = fit.drift_Hz_per_s
            out["drift_stderr_Hz_per_s"] = fit.drift_stderr_Hz_per_s
        if fit.time_span_s is not None:
            out["fit_time_from_s"], out["fit_time_to_s"] = fit.time_span_s
        if fit.reference_time_s is not None:
            out["fit_reference_time_s"] = fit.reference_time_s
            out["fit_drift_modelled"] = fit.drift_modelled
    if prediction is not None:
        out.update(
            {
                "model_resonance_Hz": prediction.resonance_Hz,
                "model_method": prediction.method,
                "model_q": prediction.q,
            }
        )
        if prediction.fresh_resonance_Hz is not None:
            out["model_resonance_fresh_Hz"] = prediction.fresh_resonance_Hz
            out["model_creep_time_s"] = prediction.creep_time_s
        if prediction.peak_Hz is not None:
            out["model_peak_Hz"] = prediction.peak_Hz
            out["model_peak_method"] = prediction.peak_method
    if fit is not None and fit.peak_Hz is not None:
        out["peak_Hz"] = fit.peak_Hz
    return {k: v for k, v in out.items() if not (isinstance(v, float) and not math.isfinite(v))}
