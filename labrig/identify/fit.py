"""The film fit: weighted least squares on the scaled parameters, then identifiability.

`scipy.optimize.least_squares` (trust-region reflective, within the plausible ranges)
minimises the weighted residuals over x = ln(value/start). At the optimum the Fisher
information says which parameters the data determine (labrig.identify.identifiability);
those that are not determined are put back to their start values and the rest refitted,
until the set is stable. σ are the Fisher σ, scaled by √χ²_red where χ²_red > 1 (the data
scatter more than their σ say); a parameter not identified has none.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from labrig.identify.datasets import SessionData
from labrig.identify.identifiability import Fisher, fisher
from labrig.identify.parameters import Film, Scaling
from labrig.identify.residuals import Residuals
from labrig.models import ConfigError

#: Relative step of the finite-difference Jacobian (in x = ln value).
DIFF_STEP = 1e-4
#: Rounds of "fix what is not identified, refit the rest".
MAX_ROUNDS = 4


class FitFailed(RuntimeError):
    """The fit ran and did not converge (exit 1)."""


@dataclass(frozen=True)
class FitResult:
    start: Film
    film: Film  # fitted values; parameters not identified at their start values
    free: tuple[str, ...]
    fisher: Fisher  # over every free parameter, at the final optimum
    chi2_red: float
    n_points: int
    residuals: np.ndarray  # weighted, at the optimum
    evaluations: int
    seconds: float

    def identified(self, name: str) -> bool:
        return self.fisher.identified(name)

    def stderr(self, name: str) -> float | None:
        """σ of the value (its units), or None where it is not identified."""
        if not self.identified(name):
            return None
        return self.film.value(name) * self.fisher.rel_sigma(name)


def fit_film(start: Film, free: tuple[str, ...], sessions: list[SessionData]) -> FitResult:
    """Fit `free` to every data set of `sessions`, starting from `start`."""
    residuals = Residuals(sessions)
    n = residuals.n_points
    if n == 0:
        raise ConfigError("labrig model fit: the sessions hold no quantity the model predicts")
    if n < len(free):
        raise ConfigError(
            f"labrig model fit: {len(free)} free parameters from {n} data points cannot be "
            "identified; free fewer (--free) or add sessions"
        )
    began = time.perf_counter()
    evaluations = 0
    active = free
    film = start
    for _ in range(MAX_ROUNDS):
        scaling = Scaling(active, film if active == free else _reset(film, start, free, active))
        sol, evals = _solve(scaling, residuals)
        evaluations += evals
        film = scaling.film(list(sol.x))
        jac, evals = _jacobian(Scaling(free, film), residuals)
        evaluations += evals
        r = residuals(film)
        dof = max(1, n - len(active))
        chi2 = float(np.sum(r**2) / dof)
        info = fisher(free, jac, scale=max(1.0, chi2))
        kept = tuple(p for p in free if info.identified(p))
        if kept == active:
            break
        if not kept:
            break
        active = kept
    film = _reset(film, start, free, active)
    r = residuals(film)
    chi2 = float(np.sum(r**2) / max(1, n - len(active)))
    if not math.isfinite(chi2) or np.max(np.abs(r)) >= 1e5:
        raise FitFailed("labrig model fit: the fit did not converge (the model cannot follow "
                        "the data from this start file)")
    return FitResult(
        start, film, free, info, chi2, n, r, evaluations, time.perf_counter() - began
    )


def _reset(film: Film, start: Film, free: tuple[str, ...], active: tuple[str, ...]) -> Film:
    """`film` with every free parameter that is not active back at its start value."""
    return film.with_values({p: start.value(p) for p in free if p not in active})


def _solve(scaling: Scaling, residuals: Residuals) -> tuple[object, int]:
    lo, hi = scaling.bounds()

    def fun(x: np.ndarray) -> np.ndarray:
        return residuals(scaling.film(list(x)))

    try:
        sol = least_squares(
            fun, np.zeros(len(scaling.names)), bounds=(lo, hi), diff_step=DIFF_STEP,
            x_scale=1.0, method="trf", max_nfev=200 * (len(scaling.names) + 1),
        )
    except ValueError as exc:  # residuals not finite at the start
        raise FitFailed(f"labrig model fit: the model cannot be evaluated ({exc})") from None
    if not (sol.success or sol.status == 0) or not np.all(np.isfinite(sol.x)):
        raise FitFailed(f"labrig model fit: the fit did not converge ({sol.message})")
    if sol.status == 0:
        raise FitFailed(
            f"labrig model fit: the fit did not converge in {sol.nfev} evaluations"
        )
    return sol, int(sol.nfev + (sol.njev or 0) * len(scaling.names))


def _jacobian(scaling: Scaling, residuals: Residuals) -> tuple[np.ndarray, int]:
    """Central differences of the weighted residuals in x at x = 0."""
    cols = []
    for i in range(len(scaling.names)):
        x = np.zeros(len(scaling.names))
        x[i] = DIFF_STEP
        up = residuals(scaling.film(list(x)))
        x[i] = -DIFF_STEP
        down = residuals(scaling.film(list(x)))
        cols.append((up - down) / (2 * DIFF_STEP))
    return np.column_stack(cols), 2 * len(scaling.names)
