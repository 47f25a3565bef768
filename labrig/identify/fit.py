"""The film fit: weighted least squares on the scaled parameters, then identifiability.

`scipy.optimize.least_squares` (trust-region reflective, within the plausible ranges)
minimises the weighted residuals over x = ln(value/start). At the optimum the Fisher
information says which parameters the data determine (labrig.identify.identifiability);
those that are not determined are put back to their start values and the rest refitted,
until the set is stable. A data set of many points whose σ come from its own scatter
(`DataSet.noise_scale`) has a noise model fitted with the film (docs/decisions/0045 and
0050): a white part, its σ × a noise scale s, and a correlated part within each hold of
amplitude a and correlation ρ between adjacent bins; its residuals are whitened for them
(`Residuals`), s, a and ρ at their restricted maximum likelihood (`noise_parameters`),
alternated with the fit until they move less than `SCALE_TOL`. Each tracking session's
dashpot start state is a nuisance fitted with the film's offsets (`residuals.Nuisance`).
σ are then the Fisher σ, scaled by √χ²_red where χ²_red > 1 (what the one-point sets,
which have no scale, say against the rest); a parameter not identified has none.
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
#: Rounds of "fit the noise scales, refit the film", and when a scale counts as settled.
SCALE_ROUNDS = 6
SCALE_TOL = 0.01
#: The largest correlation ρ of the correlated error between adjacent bins of a hold the
#: fit allows (1 would be an offset of the whole hold: a nuisance of its own already).
RHO_MAX = 0.95
#: The bounds of ln(a/σ), the correlated error's amplitude over the set's median σ.
AMP_MIN, AMP_MAX = -7.0, 5.0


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
    #: each data set's noise scale (its σ as fitted over its σ as stated), in
    #: `residuals.datasets(sessions)` order; 1 for a set without one
    noise_scales: np.ndarray | None = None
    #: each data set's correlation ρ of its correlated error between adjacent bins of a
    #: hold (0 for a set without one), same order
    noise_rhos: np.ndarray | None = None
    #: each data set's correlated error's amplitude a (its unit; 0 for a set without one)
    noise_amps: np.ndarray | None = None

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
        film, betas, evals = _fit_scales(film, active, residuals, betas)
        evaluations += evals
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
        betas, residuals.scales.copy(), residuals.rhos.copy(), residuals.amps.copy(),
    )


def _fit_scales(
    film: Film, active: tuple[str, ...], residuals: Residuals, betas: np.ndarray
) -> tuple[Film, np.ndarray, int]:
    """Each scaled data set's noise model (`noise_parameters`: the white part's scale s, the
    correlated part's amplitude a and correlation ρ), alternated with the fit of the film
    until each moves less than `SCALE_TOL` (s and a relative to the set's σ). Sets
    `residuals.scales`, `.amps` and `.rhos`."""
    scaled = residuals.scaled_sets()
    evaluations = 0
    if not scaled:
        return film, betas, 0
    typical = np.array([float(np.median(d.sigma)) for d in residuals.sets])
    for round_ in range(SCALE_ROUNDS):
        old = (residuals.scales.copy(), residuals.amps.copy(), residuals.rhos.copy())
        evaluations += noise_parameters(film, active, residuals, betas, warm=round_ > 0)
        moved = max(
            float(np.max(np.abs(residuals.scales / old[0] - 1))),
            float(np.max(np.abs(residuals.amps - old[1]) / typical)),
            float(np.max(np.abs(residuals.rhos - old[2]))),
        )
        if moved < SCALE_TOL:
            break
        scaling = Scaling(active, film)
        sol, evals = _solve(scaling, residuals, betas)
        evaluations += evals
        film = scaling.film(list(sol.x[: len(active)]))
        betas = np.asarray(sol.x[len(active) :])
    return film, betas, evaluations


def noise_parameters(
    film: Film,
    active: tuple[str, ...],
    residuals: Residuals,
    betas: np.ndarray,
    warm: bool = False,
) -> int:
    """Set each scaled data set's noise model to its restricted maximum likelihood at the
    fit (the model linearised about it): the white part's scale s, the correlated part's
    amplitude a and its correlation ρ between adjacent bins of a hold (`Residuals`), at the
    minimum of log det C + min_δ |a + Bδ|² + log det BᵀB, with a the whitened residuals and
    their priors' rows, B their Jacobian in the active parameters and the offsets. The last
    term takes account of what the fit itself absorbs (the leverages), so that the noise is
    not biased low by it. Two starts (a small, a large correlated part) guard against the
    likelihood's second minimum, where the white part takes it all. A `warm` call (a later
    round of `_fit_scales`: the film moved a little since the last) starts once, from the
    noise model the residuals hold, in the basin the first round chose. Returns the model
    evaluations spent."""
    from scipy.optimize import minimize

    scaled = list(residuals.scaled_sets())
    starts = np.cumsum([0] + [len(d) for d in residuals.sets])
    keep = (residuals.scales.copy(), residuals.amps.copy(), residuals.rhos.copy())
    residuals.scales = np.ones(len(residuals.sets))
    residuals.amps = np.zeros(len(residuals.sets))
    residuals.rhos = np.zeros(len(residuals.sets))
    try:  # raw: σ-weighted, neither scaled nor whitened (the nuisance columns too)
        jac, evals = jacobian(Scaling(active, film), residuals, betas)
        raw = residuals(film, betas)
    finally:
        residuals.scales, residuals.amps, residuals.rhos = keep
    sigma_sum = {j: float(np.sum(np.log(residuals.sets[j].sigma))) for j in scaled}
    typical = {j: float(np.median(residuals.sets[j].sigma)) for j in scaled}

    def put(u: np.ndarray) -> None:
        for k, j in enumerate(scaled):
            residuals.scales[j] = math.exp(u[3 * k])
            residuals.amps[j] = typical[j] * math.exp(u[3 * k + 1])
            residuals.rhos[j] = u[3 * k + 2]

    def objective(u: np.ndarray) -> float:
        put(u)
        a, b = raw.copy(), jac.copy()
        total = 0.0
        for j in scaled:
            sj = residuals.scales[j]
            part = slice(starts[j], starts[j + 1])
            a[part] = residuals.whiten(j, raw[part] / sj)
            b[part] = residuals.whiten(j, jac[part] / sj)
            total += 2 * (starts[j + 1] - starts[j]) * math.log(sj) + 2 * sigma_sum[j]
            total += sum(2.0 * float(np.sum(np.log(np.diag(c))))
                         for c in residuals.hold_factors(j))
        # one reduced QR gives both: the residual after the best offsets (a minus its
        # projection on B's columns) and log det BᵀB = 2 Σ log |R_ii|
        q, r = np.linalg.qr(b)
        diag = np.abs(np.diag(r))
        rest = a - q @ (q.T @ a)
        logdet = 2.0 * float(np.sum(np.log(diag))) if np.all(diag > 0) else 1e9
        return total + float(rest @ rest) + logdet

    def start(amp: float, rho: float) -> np.ndarray:
        return np.ravel([[math.log(max(keep[0][j], 1e-3)), math.log(amp), rho]
                         for j in scaled])

    def held() -> np.ndarray:
        return np.ravel([[math.log(max(keep[0][j], 1e-3)),
                          min(max(math.log(max(keep[1][j], 1e-300) / typical[j]), AMP_MIN),
                              AMP_MAX),
                          min(max(keep[2][j], 0.0), RHO_MAX)]
                         for j in scaled])

    bounds = [(-7.0, 7.0), (AMP_MIN, AMP_MAX), (0.0, RHO_MAX)] * len(scaled)
    best, value = None, math.inf
    starts_u = (held(),) if warm else (start(0.1, 0.3), start(3.0, 0.7))
    try:
        for u0 in starts_u:
            sol = minimize(objective, u0, method="L-BFGS-B", bounds=bounds)
            if sol.fun < value:
                best, value = sol.x, float(sol.fun)
    finally:
        residuals.scales, residuals.amps, residuals.rhos = keep
    assert best is not None
    put(best)
    return evals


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
        exact = residuals.nuisance_jacobian(scaling.film(list(z[:p])), z[p:])  # before the steps
        cols = []
        for i in range(p):
            step = z.copy()
            step[i] += DIFF_STEP
            cols.append((fun(step) - base) / DIFF_STEP)
        physical = np.column_stack(cols) if cols else np.zeros((base.size, 0))
        return np.hstack([physical, exact])

    # a value that ended at its bound in the last round sits there to rounding, and x = 0
    # may then be a hair outside it
    z0 = np.clip(np.concatenate([np.zeros(p), betas]), lo, hi)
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
    dynamic = sum(nu.session >= 0 for nu in residuals.nuisance)
    return (np.hstack([jac, residuals.nuisance_jacobian(film, betas)]),
            2 * len(scaling.names) + 1 + dynamic)
