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
    betas: np.ndarray | None = None  # the data sets' fitted offsets, in units of their prior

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
    betas = np.zeros(residuals.n_nuisance)
    for _ in range(MAX_ROUNDS):
        scaling = Scaling(active, _reset(film, start, free, active))
        sol, evals = _solve(scaling, residuals, betas)
        evaluations += evals
        film = scaling.film(list(sol.x[: len(active)]))
        betas = np.asarray(sol.x[len(active) :])
        info, chi2, evals = _analyse(film, free, residuals, betas, len(active))
        evaluations += evals
        kept = tuple(p for p in free if info.identified(p))
        if kept == active or not kept:
            break
        active = kept
    else:  # the rounds ran out: the last set, at its start values outside it, analysed
        film = _reset(film, start, free, active)
        info, _, evals = _analyse(film, free, residuals, betas, len(active))
        evaluations += evals
    # the last round's film has every parameter outside `active` at its start value, so
    # its analysis stands
    r = residuals(film, betas)
    chi2 = float(np.sum(r[:n] ** 2) / max(1, n - len(active)))
    if not math.isfinite(chi2) or np.max(np.abs(r)) >= 1e5:
        raise FitFailed("labrig model fit: the fit did not converge (the model cannot follow "
                        "the data from this start file)")
    return FitResult(
        start, film, free, info, chi2, n, r[:n], evaluations, time.perf_counter() - began,
        betas,
    )


def _analyse(
    film: Film, free: tuple[str, ...], residuals: Residuals, betas: np.ndarray, n_active: int
) -> tuple[Fisher, float, int]:
    """The Fisher analysis over every free parameter (the offsets marginalised) and χ²_red."""
    jac, evals = jacobian(Scaling(free, film), residuals, betas)
    r = residuals(film, betas)
    chi2 = float(np.sum(r[: residuals.n_points] ** 2) / max(1, residuals.n_points - n_active))
    names = free + residuals.nuisance_names()
    return fisher(names, jac, scale=max(1.0, chi2), nuisance=residuals.n_nuisance), chi2, evals


def _reset(film: Film, start: Film, free: tuple[str, ...], active: tuple[str, ...]) -> Film:
    """`film` with every free parameter that is not active back at its start value."""
    return film.with_values({p: start.value(p) for p in free if p not in active})


def _solve(scaling: Scaling, residuals: Residuals, betas: np.ndarray) -> tuple[object, int]:
    lo, hi = scaling.bounds()
    p = len(scaling.names)
    nb = residuals.n_nuisance
    lo, hi = lo + [-np.inf] * nb, hi + [np.inf] * nb

    def fun(z: np.ndarray) -> np.ndarray:
        return residuals(scaling.film(list(z[:p])), z[p:])

    def jac(z: np.ndarray) -> np.ndarray:
        """Forward differences in x (each a model evaluation), exact in β."""
        base = fun(z)
        exact = residuals.nuisance_jacobian(scaling.film(list(z[:p])))  # before the steps
        cols = []
        for i in range(p):
            step = z.copy()
            step[i] += DIFF_STEP
            cols.append((fun(step) - base) / DIFF_STEP)
        physical = np.column_stack(cols) if cols else np.zeros((base.size, 0))
        return np.hstack([physical, exact])

    z0 = np.concatenate([np.zeros(p), betas])
    try:
        sol = least_squares(
            fun, z0, jac=jac, bounds=(lo, hi), x_scale=1.0, method="trf",
            max_nfev=100 * (p + 1),
        )
    except ValueError as exc:  # residuals not finite at the start
        raise FitFailed(f"labrig model fit: the model cannot be evaluated ({exc})") from None
    if sol.status <= 0 or not np.all(np.isfinite(sol.x)):
        raise FitFailed(
            f"labrig model fit: the fit did not converge in {sol.nfev} evaluations"
        )
    return sol, int(sol.nfev + (sol.njev or 0) * (p + 2))


def jacobian(
    scaling: Scaling, residuals: Residuals, betas: np.ndarray
) -> tuple[np.ndarray, int]:
    """∂(weighted residuals)/∂(x, β) at x = 0: central differences in x, exact in β."""
    cols = []
    for i in range(len(scaling.names)):
        x = np.zeros(len(scaling.names))
        x[i] = DIFF_STEP
        up = residuals(scaling.film(list(x)), betas)
        x[i] = -DIFF_STEP
        down = residuals(scaling.film(list(x)), betas)
        cols.append((up - down) / (2 * DIFF_STEP))
    jac = np.column_stack(cols) if cols else np.zeros((len(betas), 0))
    film = scaling.film([0.0] * len(scaling.names))
    return np.hstack([jac, residuals.nuisance_jacobian(film)]), 2 * len(scaling.names) + 1
