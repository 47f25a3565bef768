"""Learning the film as a campaign goes: refit after each run, plan the next from the refit.

A campaign's `[fit] after_each = true` (docs/identification.md, "Learn as you go") refits the
film after every sweep or tracking run from every session measured so far, with the least
squares of `labrig.identify.fit`, and plans the next run from the refitted film:

- **What is refitted.** The `[fit] free` parameters, in their order of priority, as far as
  the data so far determine them: from the Fisher information of the sessions at the
  present film (`labrig.identify.identifiability`), a parameter joins when, with it, every
  chosen one is still identified (one sweep: its f_r and Q fix one material value and the
  damping; a second voltage adds the next). What the data cannot determine yet keeps its
  start value.
- **What is planned.** An adaptive sweep is planned around the refitted film's resonance
  (`start_resonance_hz`) in a window of ±`window_linewidths` linewidths about it (wider
  where the refit's own uncertainty says so), inside the campaign's window; the sweep's
  search (labrig.measure.sweep) still finds a peak outside it. A tracking run starts at
  the refitted film's resonance (`start_hz`), its band shifted there (decision 0039). Both
  are recorded with the run's settings, so a replay plans alike.
- **A refit that fails** (no quantity in the session, no convergence, a model that cannot
  be evaluated) leaves the previous film in use and says so in one line; it never stops
  the campaign. Refits run between runs, with the bench closed and the output at 0 V.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from labrig.identify.datasets import SessionData
from labrig.identify.fit import FitFailed, FitResult, fit_film, jacobian
from labrig.identify.identifiability import fisher
from labrig.identify.parameters import DEFAULT_FREE, PARAMETERS, Film, Scaling
from labrig.identify.residuals import Residuals
from labrig.identify.session_fit import load_problem
from labrig.measure.measurement import Prediction
from labrig.measure.sweep import SweepSettings, lowest_hz
from labrig.measure.sweep_config import sweep_problem
from labrig.measure.tracking import TrackSettings
from labrig.models import ConfigError, FullModel, ModelError, small_signal
from labrig.models.config_reader import ConfigReader

#: The next sweep's window about the refitted resonance, in linewidths f/Q either side: the
#: adaptive plan's model cluster spans ±3 and its coarse pass skips ±4 (labrig.measure.sweep).
WINDOW_LINEWIDTHS = 4.0
#: The window is at least this many of the refitted prediction's σ either side.
WINDOW_SIGMAS = 3.0
#: The widest window a campaign file may ask for, in linewidths.
MAX_WINDOW_LINEWIDTHS = 100.0
#: Relative step of the prediction's gradient in x = ln(value) (as the fit's Jacobian).
PREDICTION_STEP = 1e-4


@dataclass(frozen=True)
class LearnSettings:
    """A campaign's `[fit]` table."""

    after_each: bool = False
    free: tuple[str, ...] = DEFAULT_FREE  # in order of priority
    window_linewidths: float = WINDOW_LINEWIDTHS  # 0: keep the campaign's window


def read_learn(doc: ConfigReader) -> LearnSettings:
    """The `[fit]` table of a campaign file (absent: no learning); one line per bad value."""
    if not doc.has("fit"):
        return LearnSettings()
    raw_table = doc.mapping("fit")
    raw = raw_table.pop("free", list(DEFAULT_FREE))  # a list of names, checked in `_free`
    table = ConfigReader(doc.source, raw_table, f"{doc.dotted('fit')}.")
    after_each = table.boolean("after_each", default=False)
    free = _free(table, raw, after_each)
    window = table.number(
        "window_linewidths",
        default=WINDOW_LINEWIDTHS,
        ge=0.0,
        le=MAX_WINDOW_LINEWIDTHS,
        why="the next sweep's window about the refitted resonance, in linewidths f/Q either "
        "side; 0 keeps the campaign's window",
    )
    table.done()
    return LearnSettings(after_each, free, window)


def _free(table: ConfigReader, raw: object, after_each: bool) -> tuple[str, ...]:
    allowed = f"must be a list of parameter names ({', '.join(PARAMETERS)}), each once"
    if not isinstance(raw, list) or not all(isinstance(n, str) for n in raw):
        raise table.fail("free", raw, allowed)
    if not raw and after_each:
        raise table.fail(
            "free", raw, "a refit after each run needs at least one free parameter (" +
            allowed[8:] + ")"
        )
    for name in raw:
        if name not in PARAMETERS:
            raise table.fail("free", raw, f"{name!r} is no parameter; {allowed}")
    if len(set(raw)) != len(raw):
        raise table.fail("free", raw, f"a parameter is named twice; {allowed}")
    return tuple(raw)


def determinable(film: Film, candidates: tuple[str, ...], sessions: list[SessionData]
                 ) -> tuple[str, ...]:
    """The candidates (in their order) the sessions determine together, at `film`: each
    joins when, with it, every chosen parameter is identified by the Fisher information
    (and there are no more of them than data points)."""
    residuals = Residuals(sessions)
    n = residuals.n_points
    if n == 0 or not candidates:
        return ()
    betas = np.zeros(residuals.n_nuisance)
    jac, _ = jacobian(Scaling(candidates, film), residuals, betas)
    nuisance = list(range(len(candidates), jac.shape[1]))
    chosen: list[str] = []
    for name in candidates:
        trial = [*chosen, name]
        if len(trial) > n:
            break
        cols = [candidates.index(c) for c in trial] + nuisance
        info = fisher(
            (*trial, *residuals.nuisance_names()), jac[:, cols], nuisance=residuals.n_nuisance
        )
        if all(info.identified(c) for c in trial):
            chosen = trial
    return tuple(chosen)


@dataclass(frozen=True)
class Refit:
    """A refit's film (the start film with the identified values), its fit and those values
    (value, σ)."""

    film: Film
    result: FitResult
    values: dict[str, tuple[float, float]]


def refit_film(start: Film, present: Film, free: tuple[str, ...], sessions: list[SessionData]
               ) -> Refit | None:
    """Fit the `free` names the sessions determine at `present` (`determinable`), from
    there; what is not identified keeps its start value. None: they determine none.
    Raises as `fit_film` does (FitFailed, ModelError, …)."""
    chosen = determinable(present, free, sessions)
    if not chosen:
        return None
    base = start.with_values({n: present.value(n) for n in chosen})
    result = fit_film(base, chosen, sessions)
    kept = {n: result.film.value(n) for n in chosen if result.identified(n)}
    values = {n: (v, result.stderr(n) or math.nan) for n, v in kept.items()}
    return Refit(start.with_values(kept), result, values)


@dataclass(frozen=True)
class LearnStep:
    """One refit: after which session, what it fitted (value, σ), and its verdict."""

    after: Path
    refitted: tuple[str, ...]
    values: dict[str, tuple[float, float]]
    chi2_red: float | None
    seconds: float
    warning: str | None = None  # why nothing was refitted
    failed: bool = False  # the fit ran and failed (not: a session without usable data)

    def text(self) -> str:
        """One line: the refitted values, or why the film is unchanged."""
        if self.warning:
            return self.warning
        shown = ", ".join(f"{n} = {v:.4g} ± {s:.2g}" for n, (v, s) in self.values.items())
        return (
            f"refit after {self.after.name}: {shown} (χ²_red {self.chi2_red:.2f}, "
            f"{self.seconds:.1f} s)"
        )


class Learner:
    """The film as learned so far from a campaign's sessions."""

    def __init__(self, settings: LearnSettings, start_path: Path) -> None:
        self.settings = settings
        self.start_path = start_path
        self.start: Film | None = None  # the start file's film (read with the first session)
        self.film: Film | None = None  # None until a refit succeeded
        self.result: FitResult | None = None  # the last refit that succeeded
        self.sessions: list[SessionData] = []
        self.steps: list[LearnStep] = []

    def refit(self, session: Path) -> LearnStep:
        """Add `session` and refit; a failure keeps the previous film (its step says why)."""
        began = time.perf_counter()
        kept = "the start film" if self.film is None else "the previous refit"
        try:
            step = self._refit(session, began)
        except ConfigError as exc:  # the session cannot be used (no quantity, another film)
            why = str(exc).removeprefix("labrig model fit: ")
            step = LearnStep(session, (), {}, None, time.perf_counter() - began,
                             f"refit after {session.name} skipped ({why}); {kept} stays in use")
        except (FitFailed, ModelError, ValueError, ArithmeticError, OSError,
                np.linalg.LinAlgError) as exc:  # OSError: a session h5py cannot read
            why = str(exc).removeprefix("labrig model fit: ")
            step = LearnStep(session, (), {}, None, time.perf_counter() - began,
                             f"refit after {session.name} failed ({why}); {kept} stays in use",
                             failed=True)
        self.steps.append(step)
        return step

    def _refit(self, session: Path, began: float) -> LearnStep:
        problem = load_problem(
            self.start_path, [str(session)], self.settings.free, None, curves=False
        )
        if self.start is None:
            self.start = problem.start
        self.sessions += problem.sessions
        refit = refit_film(self.start, self.film or self.start, self.settings.free,
                           self.sessions)
        if refit is None:
            return LearnStep(
                session, (), {}, None, time.perf_counter() - began,
                f"refit after {session.name}: the sessions so far determine none of "
                f"{', '.join(self.settings.free)}; the film is unchanged",
            )
        self.film, self.result = refit.film, refit.result
        return LearnStep(session, tuple(refit.values), refit.values, refit.result.chi2_red,
                         time.perf_counter() - began)

    # -- planning the next run ---------------------------------------------------------------
    def prediction_sigma_hz(self, dc_V: float) -> float:
        """σ of the refitted film's small-signal f_r at `dc_V`, from the last refit's
        covariance (0 before any refit, inf where it cannot be evaluated)."""
        result, film = self.result, self.film
        if result is None or film is None:
            return 0.0
        names = [n for n in result.fisher.names if result.identified(n)
                 and PARAMETERS[n].field is not None]
        if not names:
            return 0.0
        try:
            base = small_signal(FullModel(film.params), dc_V).frequency_hz
            grad = []
            for n in names:
                stepped = film.with_values({n: film.value(n) * math.exp(PREDICTION_STEP)})
                f = small_signal(FullModel(stepped.params), dc_V).frequency_hz
                grad.append((f - base) / PREDICTION_STEP)
        except ModelError:
            return math.inf
        idx = [result.fisher.names.index(n) for n in names]
        cov = result.fisher.covariance[np.ix_(idx, idx)]
        g = np.asarray(grad)
        variance = float(g @ cov @ g)
        return math.sqrt(variance) if math.isfinite(variance) and variance >= 0 else math.inf

    def plan_sweep(self, settings: SweepSettings, prediction: Prediction | None
                   ) -> SweepSettings:
        """The next sweep's settings from the refitted film's `prediction` at its DC: an
        adaptive sweep starts there, in a window of ±`window_linewidths` about it (at least
        `WINDOW_SIGMAS` of the prediction's σ) inside the campaign's. Unchanged before any
        refit, for a uniform sweep, or where the prediction is outside the window."""
        if self.film is None or prediction is None or settings.mode != "adaptive":
            return settings
        f = prediction.resonance_Hz
        if not settings.start_hz < f < settings.stop_hz:
            return settings
        planned = replace(settings, start_resonance_hz=f)
        if self.settings.window_linewidths > 0:
            sigma = self.prediction_sigma_hz(settings.dc_V)
            # the refitted film's own Q: on a real bench the planning Q is a default, and
            # on the virtual one the plant's truth, which a refit must not lean on
            zeta = self.film.damping_ratio
            q = 1.0 / (2.0 * zeta) if zeta > 0 else prediction.q
            half = max(self.settings.window_linewidths * f / q, WINDOW_SIGMAS * sigma)
            if math.isfinite(half):
                narrowed = replace(
                    planned,
                    start_hz=max(settings.start_hz, f - half, lowest_hz(settings)),
                    stop_hz=min(settings.stop_hz, f + half),
                )
                if sweep_problem(narrowed) is None:
                    planned = narrowed
        return planned if sweep_problem(planned) is None else settings

    def plan_track(self, settings: TrackSettings, prediction_hz: float | None) -> TrackSettings:
        """The next tracking run starts at the refitted film's resonance at its first
        voltage (unless the campaign gives a start)."""
        if self.film is None or prediction_hz is None or settings.start_hz is not None:
            return settings
        return replace(settings, start_hz=prediction_hz)

    def model(self) -> FullModel | None:
        """The refitted film's model (None before any refit)."""
        return None if self.film is None else FullModel(self.film.params)
