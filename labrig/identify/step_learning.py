"""Learning the film within one tracking run: a refit between its voltage steps.

`labrig track --refit-each-step` (a `[[track]]` table's `refit_each_step = true`) refits the
film after each step's hold from the run's own data so far and any sessions given, with the
campaign's refit (`labrig.identify.learning.refit_film`: called, not copied), and the run
centres the next step's band on the refitted film (labrig.measure.track_run, `StepRefits`).

**Where the refit runs.** In a process of its own, started with the run: the acquisition
thread only hands it each block's HV and laser samples and, at a refit, the new `/track`
rows, through a queue (a put of a few kilobytes; it never waits on the fit, and the fit
never holds the acquisition's interpreter lock). The worker keeps the run's record as it
grows and builds the run's data sets from it as `labrig.identify.datasets` builds them from
a session file (`session_data`, the same code), so the refit sees what a fit of the file
would. The session file itself is never read while it is written.

**What a refit gives.** The band's offset from the start model at each of the programme's
voltages: the refitted film's small-signal resonance there less the start film's. A refit
that fails (no convergence, a model that cannot be evaluated, data that determine nothing)
keeps the previous film, and says so in one line.
"""

from __future__ import annotations

import contextlib
import math
import multiprocessing
import os
import queue
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from labrig.identify.datasets import BIN_S, SessionData, session_data
from labrig.identify.fit import FitFailed
from labrig.identify.learning import refit_film
from labrig.identify.parameters import Film
from labrig.identify.session_fit import fitted_damping, load_problem
from labrig.measure.track_run import RunRecord, StepRefit
from labrig.models import ConfigError, FullModel, ModelError, load_actuator, small_signal
from labrig.session.store import POINT_DTYPE, Session

#: How long `close` gives the worker to end on its own before it is terminated (s).
CLOSE_S = 2.0
#: What a refit between steps frees by default: the stiffness scale and the damping. One
#: run's holds so far (f_r, Q and the stretch at one or a few voltages, seconds each) fix
#: these two within a second; with the whole `DEFAULT_FREE` the Fisher test admits up to
#: six from one hold, and the least squares then often fails to converge within its budget
#: (after tens of seconds; measured on the virtual bench).
STEP_FREE = ("mu_alpha_Pa", "damping_ratio")
#: The worker's niceness: below the acquisition, which must never wait for the CPU.
WORKER_NICE = 10


@dataclass(frozen=True)
class _Setup:
    """What the worker needs once: the films, the free names, the sessions given, and the
    run's own recorded settings and film (the in-memory session's attributes)."""

    start: Film
    present: Film
    free: tuple[str, ...]
    given: tuple[SessionData, ...]
    voltages_V: tuple[float, ...]
    path: Path
    config_text: str
    actuator_text: str
    sample_rate_Hz: float


def offsets_hz(start: Film, film: Film, voltages_V: tuple[float, ...]) -> dict[float, float]:
    """The refitted film's small-signal resonance less the start film's, at each voltage."""
    a, b = FullModel(start.params), FullModel(film.params)
    return {
        v: small_signal(b, v).frequency_hz - small_signal(a, v).frequency_hz for v in voltages_V
    }


def finite(data: SessionData) -> SessionData:
    """The run's data sets whose every value and σ is finite: a hold's first bin has no
    scatter of its own to take σ from until the level has a few batches (a refit then
    waits for the next hold)."""
    kept = tuple(
        s for s in data.datasets if np.all(np.isfinite(s.value)) and np.all(np.isfinite(s.sigma))
    )
    return replace(data, datasets=kept)


def _refit(
    setup: _Setup,
    present: Film,
    hv: list[np.ndarray],
    disp: list[np.ndarray],
    rows: list[np.ndarray],
    label: str,
) -> tuple[StepRefit, Film]:
    """One refit of the run so far (and the sessions given); the film to go on from."""
    began = time.perf_counter()
    kept = "the previous film stays in use"
    try:
        track = np.concatenate(rows) if rows else np.zeros(0)
        session = Session(
            setup.path,
            {"config": setup.config_text, "actuator": setup.actuator_text},
            {
                "hv_monitor_V": np.concatenate(hv).astype(float),
                "displacement_m": np.concatenate(disp).astype(float),
            },
            setup.sample_rate_Hz,
            np.zeros(0, dtype=POINT_DTYPE),
            [],
            {},
            track,
        )
        own = finite(session_data(session))
        sessions = [*setup.given, own] if own.datasets else list(setup.given)
        if not sessions:
            raise ConfigError(
                f"no {BIN_S:g} s bin of locked rows on a steady voltage with its scatter yet"
            )
        refit = refit_film(setup.start, present, setup.free, sessions)
        if refit is None or not refit.values:
            return StepRefit(
                None,
                f"refit {label}: the data so far determine none of {', '.join(setup.free)}; {kept}",
                True,
                time.perf_counter() - began,
            ), present
        offsets = offsets_hz(setup.start, refit.film, setup.voltages_V)
    except (
        ConfigError,
        FitFailed,
        ModelError,
        ValueError,
        ArithmeticError,
        np.linalg.LinAlgError,
    ) as exc:
        why = str(exc).removeprefix("labrig model fit: ")
        return StepRefit(
            None, f"refit {label} failed ({why}); {kept}", True, time.perf_counter() - began
        ), present
    seconds = time.perf_counter() - began
    shown = ", ".join(f"{n} = {v:.4g} ± {s:.2g}" for n, (v, s) in refit.values.items())
    chi2 = refit.result.chi2_red
    return StepRefit(
        offsets, f"refit {label}: {shown} (χ²_red {chi2:.2f}, {seconds:.1f} s)", False, seconds
    ), refit.film


def _worker(setup: _Setup, inbox: Any, outbox: Any) -> None:
    """The refit process: keep the run's record, refit on request, until told to stop."""
    if hasattr(os, "nice"):  # POSIX: the acquisition comes first
        with contextlib.suppress(OSError):
            os.nice(WORKER_NICE)
    hv: list[np.ndarray] = []
    disp: list[np.ndarray] = []
    rows: list[np.ndarray] = []
    present = setup.present
    while True:
        message = inbox.get()
        kind = message[0]
        if kind == "block":
            hv.append(message[1])
            disp.append(message[2])
        elif kind == "rows":
            rows.append(message[1])
        elif kind == "refit":
            result, present = _refit(setup, present, hv, disp, rows, message[1])
            outbox.put(result)
        else:
            return


class StepLearner:
    """`StepRefits` in a worker process: hand it the run's blocks and rows as they come."""

    def __init__(
        self,
        start: Film,
        free: tuple[str, ...],
        given: list[SessionData],
        voltages_V: tuple[float, ...],
        path: Path,
        config_text: str,
        actuator_text: str,
        sample_rate_Hz: float,
        present: Film | None = None,
    ) -> None:
        self.free = free
        self.given = tuple(given)
        setup = _Setup(
            start,
            present or start,
            free,
            self.given,
            voltages_V,
            path,
            config_text,
            actuator_text,
            sample_rate_Hz,
        )
        context = multiprocessing.get_context("spawn")
        self._inbox = context.Queue()
        self._outbox = context.Queue()
        self._process = context.Process(
            target=_worker,
            args=(setup, self._inbox, self._outbox),
            daemon=True,
            name="labrig-step-refit",
        )
        self._process.start()
        self._pending = 0

    def block(self, hv_V: np.ndarray, displacement_m: np.ndarray) -> None:
        self._inbox.put(("block", hv_V.astype(np.float32), displacement_m.astype(np.float32)))

    def rows(self, rows: np.ndarray) -> None:
        if rows.size:
            self._inbox.put(("rows", rows))

    def submit(self, label: str) -> None:
        self._pending += 1
        self._inbox.put(("refit", label))

    def poll(self) -> StepRefit | None:
        """A finished refit, or None (never waits)."""
        if self._pending == 0:
            return None
        try:
            result: StepRefit = self._outbox.get_nowait()
        except queue.Empty:
            if self._process.is_alive():
                return None
            self._pending = 0
            return StepRefit(
                None,
                "refit failed (its process ended, exit code "
                f"{self._process.exitcode}); the previous film stays in use",
                True,
                math.nan,
            )
        self._pending -= 1
        return result

    def close(self) -> None:
        """End the worker: asked to stop, terminated if a refit is still running."""
        with contextlib.suppress(OSError, ValueError):  # a queue already broken
            self._inbox.put(("stop",))
        self._process.join(CLOSE_S if self._pending == 0 else 0.0)
        if self._process.is_alive():
            self._process.terminate()
            self._process.join(CLOSE_S)
        self._inbox.close()
        self._outbox.close()
        self._inbox.cancel_join_thread()
        self._outbox.cancel_join_thread()


@dataclass
class StepLearning:
    """A tracking run's refits between steps, set up before the run: the start film, the
    sessions given (read once, here) and, when there are any, the film they give."""

    start: Film
    present: Film  # the sessions given fitted, or the start film
    free: tuple[str, ...]
    given: list[SessionData]
    #: the line about the fit of the sessions given before the run (None: none given)
    before: str | None = None

    @classmethod
    def prepare(
        cls, start_path: Path, sessions: list[str], free: tuple[str, ...] = STEP_FREE
    ) -> StepLearning:
        """Read the start film and the sessions given (one-line ConfigError for a bad one,
        as `labrig model fit`) and fit those before the run; a fit that fails keeps the
        start film and says so (`before`)."""
        if not sessions:
            start = Film(load_actuator(start_path), fitted_damping(start_path))
            return cls(start, start, free, [])
        problem = load_problem(start_path, sessions, free, None)
        learning = cls(problem.start, problem.start, free, problem.sessions)
        names = ", ".join(Path(s).name for s in sessions)
        try:
            refit = refit_film(problem.start, problem.start, free, problem.sessions)
        except (FitFailed, ModelError, ValueError, ArithmeticError, np.linalg.LinAlgError) as exc:
            learning.before = f"fit of {names} failed ({exc}); the start film is used"
            return learning
        if refit is None or not refit.values:
            learning.before = f"{names} determine none of {', '.join(free)}; the start film is used"
            return learning
        learning.present = refit.film
        shown = ", ".join(f"{n} = {v:.4g} ± {s:.2g}" for n, (v, s) in refit.values.items())
        learning.before = f"fit of {names} before the run: {shown}"
        return learning

    def start_hz(self, dc_V: float) -> float | None:
        """The present film's small-signal resonance at `dc_V` (None: not fitted, or the
        model has none there): where the run's acquisition starts."""
        if self.present is self.start:
            return None
        try:
            return small_signal(FullModel(self.present.params), dc_V).frequency_hz
        except ModelError:
            return None

    def refits_for(self, record: RunRecord) -> tuple[StepLearner, str]:
        """The worker for one run (`run_track`'s `refits_for`) and the line describing it."""
        learner = StepLearner(
            self.start,
            self.free,
            self.given,
            record.voltages_V,
            record.path,
            record.config_text,
            record.actuator_text,
            record.sample_rate_Hz,
            self.present,
        )
        given = ", ".join(s.path.name for s in self.given) or "none"
        line = (
            f"tracking: refit after each step's hold (free: {', '.join(self.free)}; "
            f"sessions given: {given})"
        )
        return learner, line
