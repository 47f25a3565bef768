"""The film fit for the window: `labrig model fit` run in a process of its own.

The fit is the command line's (`labrig.identify.session_fit.load_problem`, then the least
squares of `labrig.identify.fit`, then the text of FITTED.toml from
`labrig.identify.output.fitted_text`), so the window and `labrig model fit --out` write the
same file. It runs in a child process (multiprocessing, *spawn*), not in a thread of the
window: a least-squares fit is seconds of pure Python and numpy that would hold the
interpreter from the acquisition thread, and a process can be cancelled at once
(`FitJob.cancel` terminates it; nothing has been written). The child reports its stages and
its result on a queue the window's timer drains (`FitJob.poll`, never blocking).

What comes back (`FilmFit`) is plain data: the parameters with their σ (or "not
identified"), χ²_red, the fitted film, the text of FITTED.toml, and the curves the views
draw: the start and the fitted model's small-signal f_r(Φ_DC) with the film relaxed, and
the fitted model's 68 % band, σ_f = √(gᵀ C g) with g the gradient of f_r in the identified
parameters (x = ln value, central differences) and C their covariance from the fit's
Fisher information (as the report's Fig. 3 band, `labrig.reports.identification`).

Plain Python (no Qt): tested without a window.
"""

from __future__ import annotations

import multiprocessing
import os
import queue
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from labrig.models import ActuatorParams

#: Points of the fitted curves over 0 … the bench's HV limit.
CURVE_POINTS = 41
#: Polls (window timer ticks) a result may still arrive in after the fit's process ended.
POLLS_AFTER_END = 5
#: The fit's stages, as the child reports them.
STAGES = ("reading the sessions", "least squares", "identifiability and the band")


@dataclass(frozen=True)
class FitRequest:
    """What to fit: sessions (files or campaign folders) against a start actuator file."""

    start: Path
    sessions: tuple[Path, ...]
    max_dc_V: float  # the curves run from 0 V to this
    free: tuple[str, ...] | None = None  # None: the command line's default (material, damping)

    def describe(self) -> str:
        names = ", ".join(p.name for p in self.sessions[:3])
        more = f" and {len(self.sessions) - 3} more" if len(self.sessions) > 3 else ""
        return f"{names}{more} from {self.start.name}"


@dataclass(frozen=True)
class ParameterRow:
    """One free parameter: its start value and, where the data determine it, value ± σ."""

    name: str
    unit: str
    start: float
    value: float
    stderr: float | None  # None: not identified (kept at its start value)

    @property
    def identified(self) -> bool:
        return self.stderr is not None


@dataclass(frozen=True)
class FitCurves:
    """f_r(Φ_DC) of the start and the fitted model (film relaxed, small-signal) and the
    fitted one's 1σ; NaN where the model has no equilibrium."""

    dc_V: np.ndarray
    start_Hz: np.ndarray
    fitted_Hz: np.ndarray
    sigma_Hz: np.ndarray

    def at(self, dc_V: float) -> tuple[float, float] | None:
        """(fitted f_r, σ) at `dc_V`, interpolated; None outside the curve or its answers."""
        ok = np.isfinite(self.fitted_Hz) & np.isfinite(self.sigma_Hz)
        if ok.sum() < 2 or not self.dc_V[ok][0] <= dc_V <= self.dc_V[ok][-1]:
            return None
        return (float(np.interp(dc_V, self.dc_V[ok], self.fitted_Hz[ok])),
                float(np.interp(dc_V, self.dc_V[ok], self.sigma_Hz[ok])))


@dataclass(frozen=True)
class FilmFit:
    """A fit that ran: what the window shows, saves and uses."""

    request: FitRequest
    rows: tuple[ParameterRow, ...]
    chi2_red: float
    n_points: int
    seconds: float  # the least squares' own time
    models: dict[str, str]  # data-set kind → the model method used for it
    fitted: ActuatorParams
    damping_ratio: float
    text: str  # FITTED.toml, as `labrig model fit --out` writes it
    curves: FitCurves
    files: tuple[Path, ...]  # every file the fit read
    skipped: tuple[str, ...] = ()  # "file: why" of campaign sessions without data
    advice: dict[str, str | None] = field(default_factory=dict)  # not identified → what would
    pid: int = 0  # the process that ran the fit

    @property
    def not_identified(self) -> list[str]:
        return [r.name for r in self.rows if not r.identified]

    def summary_lines(self) -> list[str]:
        """The fit in lines of text: χ²_red, each parameter, what was not identified."""
        lines = [f"χ²_red {self.chi2_red:.3g} over {self.n_points} points "
                 f"({self.seconds:.1f} s of least squares)"]
        for r in self.rows:
            if r.identified:
                lines.append(f"{r.name} = {r.value:.5g} ± {r.stderr:.2g} {r.unit} "
                             f"(start {r.start:.5g})".replace("  ", " "))
        if self.not_identified:
            lines.append("not identified (start value kept): " + ", ".join(self.not_identified))
        for name, what in self.advice.items():
            lines.append(f"to identify {name}: {what or 'none of the standard measurements'}")
        return lines


@dataclass(frozen=True)
class FitStage:
    index: int  # into STAGES
    at_s: float  # since the job started


@dataclass(frozen=True)
class FitError:
    """The fit did not give a result: one line saying why (bad input, or no convergence)."""

    message: str


FitMessage = FitStage | FilmFit | FitError


def fit_curves(result: Any, max_dc_V: float, n: int = CURVE_POINTS) -> FitCurves:
    """The start and fitted f_r(Φ_DC) and the fitted one's σ from the covariance of the
    identified parameters (`result`: a `labrig.identify.fit.FitResult`)."""
    from labrig.identify.fit import DIFF_STEP
    from labrig.identify.parameters import Scaling

    dc = np.linspace(0.0, max_dc_V, n)
    names = tuple(p for p in result.free if result.identified(p))
    fitted = _resonances(result.film.params, dc)
    start = _resonances(result.start.params, dc)
    if not names:
        return FitCurves(dc, start, fitted, np.zeros(n))
    idx = [result.free.index(p) for p in names]
    cov = result.fisher.covariance[np.ix_(idx, idx)]
    scaling = Scaling(names, result.film)
    grads = np.empty((len(names), n))
    for i in range(len(names)):
        x = np.zeros(len(names))
        x[i] = DIFF_STEP
        up = _resonances(scaling.film(list(x)).params, dc)
        x[i] = -DIFF_STEP
        down = _resonances(scaling.film(list(x)).params, dc)
        grads[i] = (up - down) / (2 * DIFF_STEP)
    sigma = np.sqrt(np.maximum(np.einsum("ip,ij,jp->p", grads, cov, grads), 0.0))
    return FitCurves(dc, start, fitted, sigma)


def _resonances(params: ActuatorParams, dc: np.ndarray) -> np.ndarray:
    from labrig.models import FullModel, ModelError, small_signal

    model = FullModel(params)
    out = np.full(dc.shape, np.nan)
    for i, v in enumerate(dc):
        try:
            out[i] = small_signal(model, float(v)).frequency_hz
        except ModelError:
            continue
    return out


def run_fit(request: FitRequest, report: Any = None) -> FilmFit | FitError:
    """The fit, as `labrig model fit` runs it (in the calling thread): a `FilmFit`, or a
    `FitError` with the one line the command line prints. `report(stage_index)` is told
    each stage."""
    from labrig.identify.fit import FitFailed
    from labrig.identify.output import fitted_text
    from labrig.identify.parameters import DEFAULT_FREE, PARAMETERS
    from labrig.identify.residuals import datasets, models_used
    from labrig.identify.session_fit import load_problem
    from labrig.identify.suggest import suggestions
    from labrig.models import ConfigError, ModelError

    tell = report or (lambda _i: None)
    free = request.free or DEFAULT_FREE
    try:
        tell(0)
        problem = load_problem(request.start, [str(p) for p in request.sessions], free, None)
        tell(1)
        result = problem.fit()
        tell(2)
        if not any(result.identified(n) for n in free):
            return FitError(
                "the data determine none of the free parameters "
                f"({', '.join(free)}): measure more (a tracking run through DC steps, a sweep)"
            )
        advice = suggestions(result, problem.sessions)
        curves = fit_curves(result, request.max_dc_V)
        text = fitted_text(request.start.read_text(encoding="utf-8"), result, problem.files)
    except (ConfigError, FitFailed, ModelError, OSError) as exc:
        return FitError(str(exc))
    rows = tuple(
        ParameterRow(n, PARAMETERS[n].unit, result.start.value(n), result.film.value(n),
                     result.stderr(n))
        for n in free
    )
    return FilmFit(
        request, rows, float(result.chi2_red), int(result.n_points), float(result.seconds),
        models_used(datasets(problem.sessions)), result.film.params,
        float(result.film.damping_ratio),
        text, curves, tuple(problem.files), tuple(f"{f}: {why}" for f, why in problem.skipped),
        dict(advice), os.getpid(),
    )


def _child(request: FitRequest, out: Any) -> None:
    """The child process: each stage, then the result (or its error), on `out`."""
    began = time.monotonic()
    try:
        result = run_fit(request, lambda i: out.put(FitStage(i, time.monotonic() - began)))
    except Exception as exc:  # anything unforeseen: one line, never a traceback in the window
        result = FitError(f"unexpected error in the fit ({type(exc).__name__}): {exc}")
    out.put(result)


class FitJob:
    """One fit in a child process; `poll()` from the window's timer, `cancel()` at will."""

    def __init__(self, request: FitRequest) -> None:
        self.request = request
        self.started = time.monotonic()
        self._polls_since_end = 0
        self.stage: FitStage | None = None
        self.outcome: FilmFit | FitError | None = None
        self.cancelled = False
        ctx = multiprocessing.get_context("spawn")  # never fork a process with Qt threads
        self._queue = ctx.Queue()
        self._process = ctx.Process(
            target=_child, args=(request, self._queue), name="labrig-film-fit", daemon=True
        )
        self._process.start()

    @property
    def done(self) -> bool:
        return self.outcome is not None

    @property
    def elapsed_s(self) -> float:
        return time.monotonic() - self.started

    def poll(self) -> list[FitMessage]:
        """What the child has said since the last call (never blocks)."""
        out: list[FitMessage] = []
        if self.outcome is not None:
            return out
        while True:
            try:
                msg = self._queue.get_nowait()
            except queue.Empty:
                break
            out.append(msg)
            if isinstance(msg, FitStage):
                self.stage = msg
            else:
                self.outcome = msg
                self._process.join(0)  # reaped if it has ended; never waited for
                return out
        if not self._process.is_alive():
            # a result put just before the end may reach the queue a moment after it: give
            # it a few more polls (the window's timer ticks) instead of waiting here
            self._polls_since_end += 1
            if self._polls_since_end > POLLS_AFTER_END:
                code = self._process.exitcode
                self.outcome = FitError(
                    f"the fit's process ended without a result (exit code {code})")
                out.append(self.outcome)
        return out

    def cancel(self) -> None:
        """End the fit now (nothing is written)."""
        if self.outcome is not None:
            return
        self.cancelled = True
        self._process.terminate()
        self._process.join(0)  # reaped now if it has ended, else by the next process start
        self.outcome = FitError("the fit was cancelled")
        self._queue.close()

    def describe_progress(self) -> str:
        stage = self.stage
        what = STAGES[stage.index] if stage is not None else "starting the fit's process"
        return f"fitting the film: {what} ({self.elapsed_s:.0f} s)"

