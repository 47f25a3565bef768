"""The film's posterior by MCMC, started from the least-squares fit (docs/decisions/0044).

What is sampled: x = ln(value/fitted) of every identified parameter (flat prior: the value
log-uniform within its plausible range) and ln s of every data set's noise scale (flat:
it scales the set's whole noise, the white part and the correlated one, whose shape, its
correlation ρ and the two parts' ratio, is held at the least squares'),
the parameters that are not identified held at their start values, as in the least
squares. The data sets' common errors (offsets, the laser's scale: `residuals.Nuisance`)
enter linearly with unit Gaussian priors, so they are integrated out exactly at each
point rather than sampled: with r the whitened residuals at β = 0 and A their Jacobian in
β, −2 ln L = rᵀr + oᵀo − bᵀM⁻¹b + ln det M + ln det C, M = I + AᵀA, b = Aᵀr + o, C the
data's covariance (its σ, noise scales and correlated parts), o the priors' means (0 but
for a tracking session's dashpot start state, which enters through the creep model and is
linearised about the least squares' value: `Residuals.linearise_start_states`, decision
0050). That keeps the chain at
seven to nine dimensions instead of twenty.

The sampler is emcee's ensemble with two moves: an independence Metropolis-Hastings
proposal, a multivariate Student t (ν = `T_DOF`), which mixes in a few steps where the
posterior is near Gaussian, and emcee's differential-evolution move, which follows it
where it is not (a skewed marginal, such as a Gent limit's). The t is centred on the
least-squares optimum with the Laplace covariance widened by `PROPOSAL_WIDEN`; it is fixed
and either move is exact (detailed balance holds for each), so its shape only sets the
speed. (Re-centring it on the burn-in's own mean and covariance was tried: from 30 steps
the covariance in 9 dimensions is too noisy, and the chain mixed worse.)
Convergence is checked, not assumed: emcee's integrated autocorrelation time τ of every
coordinate, the chain (after burn-in) at least
`MIN_TAU_RATIO` τ long, and the acceptance fraction. Each evaluation also returns the
film's prediction at every data point (an emcee blob), so the report's prediction band
costs no more model evaluations.

The serial path is the default; `processes > 1` spreads the walkers' evaluations over a
process pool (spawned, so it is safe from a GUI's threads; a script that calls this with
processes > 1 needs the usual `if __name__ == "__main__":` guard, as spawning does).
"""

from __future__ import annotations

import dataclasses
import math
import multiprocessing
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field

import numpy as np

from labrig.identify.datasets import SessionData
from labrig.identify.fit import FitResult, jacobian
from labrig.identify.parameters import PARAMETERS, Film, Scaling
from labrig.identify.residuals import Residuals
from labrig.models import ConfigError

#: Defaults: walkers (or twice the sampled dimensions, where more), steps per walker and
#: the steps discarded as burn-in.
WALKERS = 20
STEPS = 300
BURN = 40
#: The independence proposal: Student t degrees of freedom, widening of the Laplace σ,
#: and its share of the moves (the rest differential evolution).
T_DOF = 8.0
PROPOSAL_WIDEN = 1.1
INDEPENDENCE_SHARE = 0.85
#: Converged: the kept chain at least this many autocorrelation times long (emcee's own
#: rule for a reliable τ), and the acceptance fraction within these.
MIN_TAU_RATIO = 50.0
ACCEPTANCE = (0.15, 0.98)
#: The fewest walkers an ensemble may have, whatever the dimensions.
MIN_WALKERS = 8
#: A noise scale's ln s is sampled within this of the least squares' value.
LN_SCALE_SPAN = 3.0
#: A step's walkers go to the pool in this many chunks per process: a task per walker cost
#: the parent 0.6 ms of CPU each (pickling, the round trip) against 0.14 ms in chunks of
#: six, and a few chunks a process still let a worker that is slowed take fewer
#: (docs/decisions/0056).
CHUNKS_PER_PROCESS = 2


@dataclass(frozen=True)
class PosteriorSettings:
    walkers: int | None = None  # None: `WALKERS`, or twice the sampled dimensions if more
    steps: int = STEPS
    burn: int = BURN
    processes: int = 1  # 1: the serial path
    seed: int = 0

    def check(self, ndim: int = 0) -> None:
        """One line (ConfigError) for settings emcee cannot run or that prove nothing (with
        `ndim` 0: what can be said before the fit, without the sampled dimensions)."""
        need = max(2 * ndim, MIN_WALKERS)
        if self.walkers is not None and self.walkers < need:
            if ndim == 0:
                raise ConfigError(f"labrig model fit: --walkers {self.walkers}: too few "
                                  f"(at least {MIN_WALKERS}, and twice the sampled dimensions)")
            raise ConfigError(
                f"labrig model fit: --walkers {self.walkers}: too few for {ndim} sampled "
                f"dimensions (at least {need}: twice the dimensions, emcee's ensemble needs it)"
            )
        if self.burn < 0 or self.steps <= self.burn + 10:
            raise ConfigError(
                f"labrig model fit: --chain-steps {self.steps}: must exceed the burn-in "
                f"({self.burn}) by more than 10"
            )
        if self.processes < 1:
            raise ConfigError(f"labrig model fit: --processes {self.processes}: must be ≥ 1")


@dataclass(frozen=True)
class Posterior:
    """The kept samples and what says whether they can be trusted."""

    names: tuple[str, ...]  # identified parameters, then "noise scale of <set>"
    samples: np.ndarray  # (draws, dims): values in their units; noise scales as s
    predictions: np.ndarray  # (draws, points): the film's prediction at every data point
    acceptance: float  # mean acceptance fraction
    autocorr_steps: np.ndarray  # τ per dimension, in steps
    kept_steps: int
    walkers: int
    seconds: float
    evaluations: int
    processes: int
    least_squares: dict[str, float] = field(default_factory=dict)  # the start (the optimum)
    #: CPU seconds of the sampling, this process's and its pool workers' (NaN where the
    #: workers' cannot be read: no `resource` module, as on Windows)
    cpu_seconds: float = math.nan

    @property
    def converged(self) -> bool:
        tau = float(np.max(self.autocorr_steps)) if self.autocorr_steps.size else math.inf
        return (
            math.isfinite(tau)
            and self.kept_steps >= MIN_TAU_RATIO * tau
            and ACCEPTANCE[0] <= self.acceptance <= ACCEPTANCE[1]
        )

    def quantiles(self, name: str, q: tuple[float, ...] = (16.0, 50.0, 84.0)) -> np.ndarray:
        return np.percentile(self.samples[:, self.names.index(name)], q)

    def parameters(self) -> tuple[str, ...]:
        return tuple(n for n in self.names if n in PARAMETERS)


class LogPosterior:
    """ln p(θ | data) up to a constant, θ = (x of the identified, ln s of the scaled sets),
    the common errors integrated out; with the film's predictions as the blob."""

    def __init__(self, result: FitResult, sessions: list[SessionData]) -> None:
        self.residuals = Residuals(sessions, result.noise_scales, result.noise_rhos,
                                   result.noise_amps)
        self.residuals.linearise_start_states(result.film, result.betas)
        self.base_scales = self.residuals.scales.copy()
        self.base_amps = self.residuals.amps.copy()
        self.names = tuple(n for n in result.free if result.identified(n))
        self.scaled = self.residuals.scaled_sets()
        self.scaling = Scaling(self.names, result.film)
        lo, hi = self.scaling.bounds()
        self.lo = np.array(lo + [-LN_SCALE_SPAN] * len(self.scaled))
        self.hi = np.array(hi + [LN_SCALE_SPAN] * len(self.scaled))
        self.n = self.residuals.n_points
        self.width = sum(len(d) for d in self.residuals.sets)

    @property
    def ndim(self) -> int:
        return len(self.names) + len(self.scaled)

    def film(self, theta: np.ndarray) -> Film:
        return self.scaling.film(list(theta[: len(self.names)]))

    def __call__(self, theta: np.ndarray) -> tuple[float, np.ndarray]:
        blank = np.full(self.width, np.nan)
        theta = np.asarray(theta, dtype=float)
        if not (np.all(np.isfinite(theta)) and np.all(theta > self.lo)
                and np.all(theta < self.hi)):
            return -math.inf, blank
        res = self.residuals
        scales, amps = self.base_scales.copy(), self.base_amps.copy()
        for k, j in enumerate(self.scaled):  # the set's whole noise, white and correlated
            factor = math.exp(theta[len(self.names) + k])
            scales[j] *= factor
            amps[j] *= factor
        res.scales, res.amps = scales, amps
        film = self.film(theta)
        preds = res.predict(film)
        flat = np.concatenate(preds) if preds else blank
        if not np.all(np.isfinite(flat)):
            return -math.inf, blank
        full = res(film)
        r, o = full[: self.n], full[self.n :]  # o: the priors' rows at β = 0 (their means)
        a = res.nuisance_jacobian(film)[: self.n]
        m = np.eye(a.shape[1]) + a.T @ a
        b = a.T @ r + o
        chol = np.linalg.cholesky(m)
        z = np.linalg.solve(chol, b)
        chi = float(r @ r + o @ o - z @ z)
        log_det_m = 2.0 * float(np.sum(np.log(np.diag(chol))))
        return -0.5 * (chi + log_det_m + res.log_det()), flat

    def laplace(self, result: FitResult) -> np.ndarray:
        """The covariance of θ at the optimum: the Fisher information over the identified
        parameters with the common errors marginalised (the rest held), and 1/(2n) for
        each ln s."""
        p = len(self.names)
        self.residuals.scales = self.base_scales.copy()
        self.residuals.amps = self.base_amps.copy()
        betas = result.betas if result.betas is not None else np.zeros(
            self.residuals.n_nuisance)
        # a linearised start state is the departure from the least squares' (0 at it)
        jac, _ = jacobian(self.scaling, self.residuals, betas - self.residuals.prior_offsets)
        info = jac.T @ jac
        marginal = info[:p, :p] - info[:p, p:] @ np.linalg.solve(info[p:, p:], info[p:, :p])
        cov = np.zeros((self.ndim, self.ndim))
        cov[:p, :p] = np.linalg.pinv(marginal)
        for k, j in enumerate(self.scaled):
            cov[p + k, p + k] = 1.0 / (2.0 * len(self.residuals.sets[j]))
        return cov


def sample_posterior(
    result: FitResult,
    sessions: list[SessionData],
    settings: PosteriorSettings | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> Posterior:
    """Sample the posterior from the least-squares optimum; `progress(step, steps)`."""
    import emcee

    s = settings or PosteriorSettings()
    target = LogPosterior(result, sessions)
    if not target.names:
        raise ConfigError(
            "labrig model fit: --posterior: the data identify none of the free parameters, "
            "so there is no posterior to sample"
        )
    s.check(target.ndim)
    if s.walkers is None:
        s = dataclasses.replace(s, walkers=max(WALKERS, 2 * target.ndim))
    assert s.walkers is not None
    began = time.perf_counter()
    cpu_began, workers_began = time.process_time(), _children_cpu_s()
    rng = np.random.default_rng(s.seed)
    proposal = _StudentT(target.laplace(result) * PROPOSAL_WIDEN**2, T_DOF)
    start = proposal.draw(rng, s.walkers)
    start = np.clip(start, target.lo + 1e-9, target.hi - 1e-9)
    pool = None
    if s.processes > 1:  # a worker that cannot start breaks the pool (an error, no respawn)
        pool = ProcessPoolExecutor(
            s.processes, mp_context=multiprocessing.get_context("spawn"),
            initializer=_pool_init, initargs=(target,),
        )
    done = 0

    def run(proposal: _StudentT, begin: np.ndarray, steps: int) -> emcee.EnsembleSampler:
        nonlocal done
        sampler = emcee.EnsembleSampler(
            s.walkers, target.ndim, _pooled if pool is not None else target,
            moves=[(emcee.moves.MHMove(proposal.propose), INDEPENDENCE_SHARE),
                   (emcee.moves.DEMove(), 1.0 - INDEPENDENCE_SHARE)],
            pool=None if pool is None else _ChunkedPool(pool, s.processes),
            blobs_dtype=[("prediction", float, (target.width,))],
        )
        sampler.random_state = np.random.RandomState(s.seed + done).get_state()
        for _ in sampler.sample(begin, iterations=steps):
            done += 1
            if progress is not None:
                progress(done, s.steps)
        return sampler

    try:
        state = start
        if s.burn > 0:
            state = run(proposal, start, s.burn).get_chain()[-1]
        sampler = run(proposal, state, s.steps - s.burn)
    finally:
        if pool is not None:  # waits for the workers, so that their CPU time is counted
            pool.shutdown(cancel_futures=True)
    cpu_s = time.process_time() - cpu_began + (_children_cpu_s() - workers_began)
    chain = sampler.get_chain(flat=True)
    blobs = sampler.get_blobs(flat=True)["prediction"]
    tau = sampler.get_autocorr_time(quiet=True, tol=0)
    p = len(target.names)
    values = np.empty_like(chain)
    for i, name in enumerate(target.names):
        values[:, i] = result.film.value(name) * np.exp(chain[:, i])
    for k, j in enumerate(target.scaled):
        values[:, p + k] = target.base_scales[j] * np.exp(chain[:, p + k])
    names = target.names + tuple(
        f"noise scale of {target.residuals.sets[j].name}" for j in target.scaled
    )
    return Posterior(
        names, values, np.asarray(blobs), float(np.mean(sampler.acceptance_fraction)),
        np.asarray(tau, dtype=float), s.steps - s.burn, s.walkers,
        time.perf_counter() - began, s.walkers * s.steps, s.processes,
        {n: result.film.value(n) for n in target.names}, cpu_s,
    )


def _children_cpu_s() -> float:
    """CPU seconds of this process's finished children (the pool's workers, once shut
    down); NaN without the `resource` module."""
    try:
        import resource
    except ImportError:  # Windows
        return math.nan
    used = resource.getrusage(resource.RUSAGE_CHILDREN)
    return used.ru_utime + used.ru_stime


class _ChunkedPool:
    """emcee's pool: the executor's map, a step's walkers in `CHUNKS_PER_PROCESS` chunks a
    process (the results in the walkers' order, as one task a walker gives them)."""

    def __init__(self, executor: ProcessPoolExecutor, processes: int) -> None:
        self.executor = executor
        self.processes = processes

    def map(self, fn: Callable, items: object) -> list:
        todo = list(items)  # type: ignore[call-overload]
        size = max(1, math.ceil(len(todo) / (CHUNKS_PER_PROCESS * self.processes)))
        return list(self.executor.map(fn, todo, chunksize=size))


class _StudentT:
    """A multivariate Student t (about `mean`, 0 by default): the independence proposal
    and the walkers' start."""

    def __init__(self, cov: np.ndarray, dof: float, mean: np.ndarray | None = None) -> None:
        self.dim = cov.shape[0]
        self.chol = np.linalg.cholesky(cov + 1e-300 * np.eye(self.dim))
        self.inv = np.linalg.inv(cov)
        self.dof = dof
        self.mean = np.zeros(self.dim) if mean is None else np.asarray(mean, dtype=float)

    def draw(self, rng: np.random.Generator | np.random.RandomState, n: int) -> np.ndarray:
        z = rng.standard_normal((n, self.dim)) @ self.chol.T
        w = rng.chisquare(self.dof, size=n) / self.dof
        return self.mean + z / np.sqrt(w)[:, None]

    def log_density(self, x: np.ndarray) -> np.ndarray:
        d = x - self.mean
        q = np.einsum("ij,jk,ik->i", d, self.inv, d)
        return -0.5 * (self.dof + self.dim) * np.log1p(q / self.dof)

    def propose(
        self, coords: np.ndarray, random: np.random.RandomState
    ) -> tuple[np.ndarray, np.ndarray]:
        """emcee's MHMove: new positions drawn independently of the old, and the log of
        q(old)/q(new), which makes the move exact."""
        new = self.draw(random, coords.shape[0])
        return new, self.log_density(coords) - self.log_density(new)


_TARGET: LogPosterior | None = None


def _pool_init(target: LogPosterior) -> None:
    global _TARGET
    _TARGET = target


def _pooled(theta: np.ndarray) -> tuple[float, np.ndarray]:
    assert _TARGET is not None
    return _TARGET(theta)
