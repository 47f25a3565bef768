"""Campaigns: a TOML list of sweeps (and tracking runs) run unattended, each into its own file.

Tracking runs (`[[track]]`, labrig.measure.track_config) run after the sweeps, each on a
fresh bench, into `track-NN.h5`; the summary gets their resonances and a Fig. 3 per run with
the campaign's sweep points beside the tracked curve.

`--dry-run` checks every sweep against the bench's limits (the guard's setpoint check) and
prints the estimated time; a run writes `recordings/<campaign>-<timestamp>/`, one session
per sweep, and a summary (CSV, markdown and the figures of labrig.reports.campaign). Each
sweep opens the bench afresh, so on the virtual bench every sweep starts from a relaxed
film, as the creep-aware prediction assumes.
"""

from __future__ import annotations

import contextlib
import csv
import errno
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from labrig.bench.config import BenchConfig
from labrig.bench.instruments import Bench, open_bench
from labrig.bench.safety import (
    GuardViolation,
    Terminated,
    exit_guard,
    exit_reason,
    raise_if_interrupted,
    signal_requests,
)
from labrig.campaign_result import CampaignResult
from labrig.identify.learning import Learner, LearnSettings, LearnStep, read_learn
from labrig.identify.step_learning import STEP_FREE, StepLearning
from labrig.measure.acquisition import Block
from labrig.measure.measurement import (
    SweepOutcome,
    predict,
    run_sweep,
)
from labrig.measure.sweep import SweepSettings
from labrig.measure.sweep_checks import check_sweep
from labrig.measure.sweep_config import merged, read_sweep, refuse_bench_tables
from labrig.measure.track_config import read_track
from labrig.measure.track_run import TrackOutcome, plan_start, run_track
from labrig.measure.tracking import TrackSettings
from labrig.models.config_reader import ConfigReader
from labrig.output_file import OutputError, write_atomic, write_text
from labrig.session.errors import StorageError
from labrig.session.naming import free_file, stamp
from labrig.session.records import Record

#: The last refit's film in the campaign folder (`[fit] after_each`).
FITTED = "fitted.toml"
#: A campaign's name names its folder, `<name>-YYYYmmdd-HHMMSS`, within the file system's
#: 255-byte limit on a name.
MAX_NAME = 200


@dataclass(frozen=True)
class Campaign:
    name: str
    description: str
    sweeps: tuple[SweepSettings, ...]
    source: Path
    text: str
    tracks: tuple[TrackSettings, ...] = ()
    #: [fit]: refit after each run (labrig.identify.learning)
    fit: LearnSettings = field(default_factory=LearnSettings)


def load_campaign(path: str | Path, dc_ramp_V_per_s: float = 2000.0) -> Campaign:
    """`dc_ramp_V_per_s`: the bench's DC ramp rate, at which tracking steps move."""
    path = Path(path)
    doc = ConfigReader.open(path)
    refuse_bench_tables(doc)
    name = doc.string("name")
    if not name.replace("-", "").replace("_", "").isalnum() or len(name) > MAX_NAME:
        raise doc.fail(
            "name",
            name,
            f"must be 1 to {MAX_NAME} letters, digits, - or _ (it names a folder, with a time "
            "stamp appended)",
        )
    description = doc.string("description", default="")
    defaults = doc.mapping("defaults")
    raw_sweeps = doc.tables("sweep") if doc.has("sweep") or not doc.has("track") else []
    raw_tracks = doc.tables("track") if doc.has("track") else []
    if not raw_sweeps and not raw_tracks:
        raise doc.fail("sweep", [], "a campaign needs at least one [[sweep]] or [[track]]")
    sweeps = tuple(
        read_sweep(ConfigReader(str(path), merged(defaults, t.mapping_all()), f"sweep[{i}]."))
        for i, t in enumerate(raw_sweeps)
    )
    tracks = tuple(read_track(t, dc_ramp_V_per_s) for t in raw_tracks)
    fit = read_learn(doc)
    doc.done()
    assert doc.text is not None  # the text read once
    return Campaign(name, description, sweeps, path, doc.text, tracks, fit)


@dataclass(frozen=True)
class PlannedSweep:
    settings: SweepSettings
    estimated_s: float
    problem: str | None  # why the bench refuses it, if it does
    longest_s: float = math.inf  # an upper bound on its DAQ time


def dry_run(campaign: Campaign, bench: Bench) -> list[PlannedSweep]:
    """Each sweep against the bench (`sweep_checks.check_sweep`), with its estimated time."""
    out = []
    for i, s in enumerate(campaign.sweeps):
        check = check_sweep(bench, s)
        r = check.refusal
        problem = None if r is None else r.text(f"sweep[{i}].{r.key}" if r.key else None)
        out.append(PlannedSweep(s, check.estimated_s, problem, check.longest_s))
    return out


def dry_run_tracks(campaign: Campaign, bench: Bench) -> list[tuple[TrackSettings, str | None]]:
    """Each tracking run against the bench's limits: (settings, why it is refused or None)."""
    from labrig.measure.track_run import check_track

    out = []
    for t in campaign.tracks:
        problem = None
        try:
            check_track(bench, t, plan_start(bench, t).freq_hz)
        except (GuardViolation, ValueError) as exc:
            problem = str(exc)
        out.append((t, problem))
    return out


def campaign_folder(root: Path, campaign: Campaign) -> Path:
    """`<root>/<campaign>-<time>`, never an existing folder."""
    return free_file(root, f"{campaign.name}-{stamp()}", suffix="")


def run_campaign(
    campaign: Campaign,
    config: BenchConfig,
    folder: Path,
    faults: Sequence[tuple[str, float]] = (),
    record_sinks: Sequence[Callable[[Record], None]] = (),
    on_sweep: Callable[[int, SweepSettings], None] | None = None,
    on_learn: Callable[[LearnStep], None] | None = None,
    block_sinks_for: Callable[[Bench], Sequence[Callable[[Block], None]]] | None = None,
) -> CampaignResult:
    """Run every sweep; a sweep that fails ends the campaign (the rest are not attempted).

    With `[fit] after_each`, the film is refitted after each run from the sessions so far
    and the next run planned from it (labrig.identify.learning); `on_learn` gets each
    refit's step (its one line says what was fitted, or why the film stayed as it was).
    `block_sinks_for(bench)`: block sinks for each run on that bench (e.g. the virtual
    plant's truth for a benchmark).

    Signals are requests for the whole campaign (labrig.bench.safety.signal_requests): the
    first SIGINT or SIGTERM ramps the running sweep down, no further sweep starts, the
    summary is written, and then the interrupt is raised. A summary that cannot be written
    is a `StorageError`."""
    outcomes: list[SweepOutcome] = []
    tracks: list[TrackOutcome] = []
    learner = (
        _Learning(Learner(campaign.fit, config.actuator_path), folder, on_learn)
        if campaign.fit.after_each
        else None
    )
    _storage_step(folder, "create the campaign folder", lambda: _make_folder(folder))
    with signal_requests():
        try:
            _storage_step(
                folder / "campaign.toml",
                "write the campaign file",
                lambda: write_text(folder / "campaign.toml", campaign.text),
            )
            stopped = _run_sweeps(
                campaign, config, folder, faults, record_sinks, on_sweep, outcomes, learner,
                block_sinks_for,
            )
            if stopped is None:
                stopped = _run_tracks(
                    campaign, config, folder, faults, record_sinks, tracks, learner,
                    block_sinks_for,
                )
        except BaseException as exc:  # whatever ended it, the sessions so far are summarised
            with contextlib.suppress(Exception):
                write_summary(
                    CampaignResult(folder, tuple(outcomes), _stopped_by(exc), tuple(tracks),
                                   _steps(learner)),
                    config,
                )
            raise
        result = CampaignResult(folder, tuple(outcomes), stopped, tuple(tracks), _steps(learner))
        _storage_step(folder, "write the summary", lambda: write_summary(result, config))
    return result


def _run_tracks(
    campaign: Campaign,
    config: BenchConfig,
    folder: Path,
    faults: Sequence[tuple[str, float]],
    record_sinks: Sequence[Callable[[Record], None]],
    tracks: list[TrackOutcome],
    learner: _Learning | None = None,
    block_sinks_for: Callable[[Bench], Sequence[Callable[[Block], None]]] | None = None,
) -> str | None:
    """Each tracking run on a freshly opened bench, under its own exit guard."""
    for i, settings in enumerate(campaign.tracks):
        raise_if_interrupted()  # a signal between two runs: none more starts
        bench = open_bench(config, faults=faults)
        try:
            if learner is not None:
                settings = learner.plan_track(bench, settings)
            with exit_guard(bench.safe_state):
                outcome = run_track(
                    bench, settings, folder / f"track-{i + 1:02d}.h5", record_sinks=record_sinks,
                    block_sinks=block_sinks_for(bench) if block_sinks_for else (),
                    refits_for=_step_learning(config, learner).refits_for
                    if settings.refit_each_step
                    else None,
                )
        finally:
            bench.close()
        tracks.append(outcome)
        if outcome.result.exit_status != "success":
            return f"tracking run {i + 1} {outcome.result.exit_status}: {outcome.result.reason}"
        if learner is not None:
            learner.refit(outcome.path)
    return None


def _step_learning(config: BenchConfig, learning: _Learning | None
                   ) -> StepLearning:
    """A `[[track]]` table's refits between its steps: from the campaign's film so far and
    its sessions so far (with `[fit] after_each`), else from the start file. They free
    `STEP_FREE` (the `[fit]` table's `free` is for the refits between runs)."""
    if learning is None or learning.learner.start is None:
        return StepLearning.prepare(config.actuator_path, [])
    learner = learning.learner
    assert learner.start is not None
    return StepLearning(learner.start, learner.film or learner.start, STEP_FREE,
                        list(learner.sessions))


class _Learning:
    """A campaign's learner and where its steps are told (between runs, at 0 V)."""

    def __init__(
        self, learner: Learner, folder: Path, on_learn: Callable[[LearnStep], None] | None
    ) -> None:
        self.learner = learner
        self.folder = folder
        self.on_learn = on_learn

    def refit(self, session: Path) -> None:
        """Refit with `session`; a refit that fitted anything writes `fitted.toml`."""
        from labrig.identify.output import fitted_text

        step = self.learner.refit(session)
        result = self.learner.result
        if step.refitted and result is not None:
            start_text = self.learner.start_path.read_text(encoding="utf-8")
            used = [s.path for s in self.learner.sessions]
            _storage_step(
                self.folder / FITTED,
                "write the refitted film",
                lambda: write_text(self.folder / FITTED, fitted_text(start_text, result, used)),
            )
        if self.on_learn is not None:
            self.on_learn(step)

    def plan_sweep(self, bench: Bench, settings: SweepSettings) -> SweepSettings:
        model = self.learner.model()
        if model is None:
            return settings
        prediction = predict(bench, settings.dc_V, settings.ac_V, model=model)
        return self.learner.plan_sweep(settings, prediction)

    def plan_track(self, bench: Bench, settings: TrackSettings) -> TrackSettings:
        model = self.learner.model()
        if model is None:
            return settings
        prediction = predict(bench, settings.programme.start_V, settings.ac_V, model=model)
        return self.learner.plan_track(
            settings, prediction.resonance_Hz if prediction is not None else None
        )


def _steps(learning: _Learning | None) -> tuple[LearnStep, ...]:
    return () if learning is None else tuple(learning.learner.steps)


def _make_folder(folder: Path) -> None:
    folder.mkdir(parents=True, exist_ok=False)


def _storage_step(path: Path, what: str, step: Callable[[], object]) -> None:
    """Run a file-writing step; a full disk or an I/O error is one `StorageError` line."""
    try:
        step()
    except OutputError as exc:  # during a run: the disk failed it (exit 1), as for a session
        raise StorageError(f"{path}: cannot {what} ({exc})") from None
    except OSError as exc:
        if exc.errno not in (errno.ENOSPC, errno.EDQUOT, errno.EIO, errno.EROFS, errno.EFBIG):
            raise
        raise StorageError(f"{path}: cannot {what} ({exc.strerror})") from None


def _stopped_by(exc: BaseException) -> str:
    if isinstance(exc, KeyboardInterrupt):
        return "interrupted (SIGINT)"
    if isinstance(exc, Terminated):
        return exit_reason(exc)
    return f"{type(exc).__name__}: {exc}"


def _run_sweeps(
    campaign: Campaign,
    config: BenchConfig,
    folder: Path,
    faults: Sequence[tuple[str, float]],
    record_sinks: Sequence[Callable[[Record], None]],
    on_sweep: Callable[[int, SweepSettings], None] | None,
    outcomes: list[SweepOutcome],
    learner: _Learning | None = None,
    block_sinks_for: Callable[[Bench], Sequence[Callable[[Block], None]]] | None = None,
) -> str | None:
    """Each sweep on a freshly opened bench, under its own exit guard (0 V on signals)."""
    for i, settings in enumerate(campaign.sweeps):
        raise_if_interrupted()  # a signal between two sweeps: none more starts
        if on_sweep is not None:
            on_sweep(i, settings)
        bench = open_bench(config, faults=faults)
        try:
            if learner is not None:
                settings = learner.plan_sweep(bench, settings)
            with exit_guard(bench.safe_state):
                outcome = run_sweep(
                    bench,
                    settings,
                    folder / f"sweep-{i + 1:02d}-{settings.dc_V:g}V.h5",
                    record_sinks=record_sinks,
                    block_sinks=block_sinks_for(bench) if block_sinks_for else (),
                )
        finally:
            bench.close()
        outcomes.append(outcome)
        if outcome.result.exit_status != "success":
            return (
                f"sweep {i + 1} ({settings.dc_V:g} V) {outcome.result.exit_status}: "
                f"{outcome.result.reason}"
            )
        if learner is not None:
            learner.refit(outcome.path)
    return None


SUMMARY_COLUMNS = (
    "dc_V",
    "ac_V",
    "resonance_Hz",
    "resonance_stderr_Hz",
    "q",
    "q_stderr",
    "stiffness_N_per_m",
    "stiffness_stderr_N_per_m",
    "stiffness_paper_N_per_m",
    "model_resonance_Hz",
    "model_method",
    "model_resonance_fresh_Hz",
    "points",
    "duration_s",
    "exit_status",
    "file",
    "chi2_reduced",
    "fit_status",
    "fit_reason",
    "warnings",
)


def summary_rows(result: CampaignResult) -> list[dict[str, object]]:
    rows = []
    for o in result.outcomes:
        row = o.summary()
        row["file"] = o.path.name
        row["warnings"] = " | ".join(row["warnings"])  # one CSV cell
        rows.append({k: row[k] for k in SUMMARY_COLUMNS})
    return rows


def write_summary(result: CampaignResult, config: BenchConfig) -> None:
    """summary.csv, summary.md and the figures, into the campaign folder."""
    from labrig.reports.campaign import write_figures

    rows = summary_rows(result)

    def write_csv(fh: Any) -> None:
        writer = csv.DictWriter(fh, fieldnames=SUMMARY_COLUMNS)
        writer.writeheader()
        writer.writerows(rows)

    write_atomic(result.folder / "summary.csv", write_csv)
    lines = [
        f"# Campaign {result.folder.name}",
        "",
        "| DC (V) | resonance (Hz) | model (Hz) | measured − model (Hz) | Q | k_end (N/m) | "
        "m·ω² (kN/m) | χ²_red | fit | status |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        if r["resonance_Hz"] is None:
            lines.append(
                f"| {r['dc_V']} | – | {_f(r['model_resonance_Hz'], 2)} | – | – | – | – | – | "
                f"{r['fit_status']} | {r['exit_status']} |"
            )
            continue
        diff = (
            "–"
            if r["model_resonance_Hz"] is None
            else f"{r['resonance_Hz'] - r['model_resonance_Hz']:+.3f}"  # type: ignore[operator]
        )
        lines.append(
            f"| {r['dc_V']:g} | {r['resonance_Hz']:.3f} ± {r['resonance_stderr_Hz']:.3f} | "
            f"{_f(r['model_resonance_Hz'], 3)} | {diff} | {r['q']:.1f} | "
            f"{r['stiffness_N_per_m']:.1f} ± {r['stiffness_stderr_N_per_m']:.1f} | "
            f"{r['stiffness_paper_N_per_m'] / 1e3:.1f} | {r['chi2_reduced']:.2f} | "
            f"{r['fit_status']} | {r['exit_status']} |"
        )
    lines += [
        "",
        "Model: the small-signal resonance of the full model after the creep of the film, "
        "over the same time as the measured value (see docs/models.md). χ²_red and fit: "
        "how well the fitted model describes each sweep (`ok`, `model-mismatch` or "
        "`creep-unresolved`, see docs/measuring.md).",
        "Figures: `fig3-resonance-stiffness.png`, `fig4-response.png`.",
    ]
    warned = [(o, o.warnings) for o in result.outcomes if o.warnings]
    if warned:
        lines += ["", "## Warnings", ""]
        for o, warnings in warned:
            lines += [f"- {o.path.name} ({o.settings.dc_V:g} V): {w}" for w in warnings]
    lines += _track_lines(result, config)
    lines += _learning_lines(result)
    if result.stopped_early:
        lines += ["", f"**Stopped early:** {result.stopped_early}"]
    write_text(result.folder / "summary.md", "\n".join(lines) + "\n")
    if result.outcomes:
        write_figures(result, config)


def _track_lines(result: CampaignResult, config: BenchConfig) -> list[str]:
    """The tracking runs' resonances, and a Fig. 3 of each with the sweeps' points."""
    from labrig.reports.tracking import SweepMark, fig3

    if not result.tracks:
        return []
    marks = [
        SweepMark(o.settings.dc_V, o.fit.resonance_Hz, o.fit.resonance_stderr_Hz,
                  o.fit.stiffness_N_per_m)
        for o in result.outcomes
        if o.fit is not None
    ]
    lines = ["", "## Tracking runs", ""]
    for i, t in enumerate(result.tracks, 1):
        s = t.summary()
        lines.append(
            f"{i}. `{t.path.name}`: {s['programme']} at {s['ac_V']:g} V AC, loop "
            f"{s['bandwidth_Hz']:g} Hz, locked {s['lock_fraction']:.1%}, {s['exit_status']}"
        )
        lines += ["", "| DC (V) | leg | f_r (Hz) | model (Hz) | Q | k_end (N/m) |",
                  "|---|---|---|---|---|---|"]
        for r in s["resonance_at"]:
            lines.append(
                f"| {r['dc_V']:g} | {r['direction']} | {r['resonance_Hz']:.3f} ± "
                f"{r['resonance_stderr_Hz']:.3f} | {r['model_resonance_Hz']:.3f} | "
                f"{r['q']:.1f} | {r['stiffness_N_per_m']:.0f} |"
            )
        if t.rows.size:
            name = f"track-{i:02d}-fig3.png"
            fig3(t.rows, result.folder / name, f"Tracking run {i}: {s['programme']}", marks,
                 t.truth_Hz, config.actuator.end_mass_kg)
            lines += ["", f"Figure: `{name}`.", ""]
    return lines


def _learning_lines(result: CampaignResult) -> list[str]:
    """`[fit] after_each`: each refit's line, and how each next run was planned."""
    if not result.learning:
        return []
    lines = ["", "## Learning the film (`[fit] after_each`)", ""]
    lines += [f"- {step.text()}" for step in result.learning]
    planned = [o for o in result.outcomes if o.settings.start_resonance_hz is not None]
    if planned:
        lines += ["", "| DC (V) | planned at (Hz) | window (Hz) | measured (Hz) |",
                  "|---|---|---|---|"]
        for o in planned:
            s = o.settings
            measured = f"{o.fit.resonance_Hz:.3f}" if o.fit is not None else "–"
            lines.append(f"| {s.dc_V:g} | {s.start_resonance_hz:.3f} | {s.start_hz:.1f}–"
                         f"{s.stop_hz:.1f} | {measured} |")
    if any(step.refitted for step in result.learning):
        lines += ["", "The last refit's film: `fitted.toml` (a normal actuator file)."]
    return lines


def _f(value: object, digits: int) -> str:
    return f"{value:.{digits}f}" if isinstance(value, float) else "–"
