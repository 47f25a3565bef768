"""Learning a film the model does not know, on the virtual bench (the film fit's must-shows).

Every figure is held to the plant's own film: a seeded draw about the paper's values
(labrig.identify.hidden_film), recorded with the sessions but never read by the fit.

- recovery: the full experiment at 20 kS/s (one tracking run 500-4500 V in 1 kV steps, each
  held 60 s, 100 V AC; one 31-point sweep at 3 kV): how many of the seven default
  parameters the data identify, the largest |value - truth|/σ among them (target < 2.5),
  the refitted model's largest error at 1, 2 and 4 kV against the plant (target ≤ 0.2 Hz),
  the least squares' wall time (target ≤ 10 s), the posterior's (MCMC on 2 processes,
  target ≤ 120 s) with its convergence (acceptance, autocorrelation time), the tracker's
  per-row uncertainty and the bins' σ against the Allan deviation of the rows about the
  fitted model, and the fitted noise model.
- coverage: over 20 seeds of the short experiment (5 kS/s, 15 s holds; from seed 100 on, a
  seed whose measurement fails counted and the next taken), per parameter, how
  often the least squares' 68 % interval (±1σ) and the posterior's (16-84 %) hold the
  truth (target 55-80 % for both) and how often ±2.5σ does. The posterior per seed is
  a chain of a fifth of the default's evaluations (`COVERAGE_POSTERIOR`) on 2 processes.
  With `LABRIG_IDENTIFICATION_CACHE=DIR` the seeds' measurements are kept in DIR and
  reused by the next run (the fit reads only their sessions), so a change of the fit is
  measured on the same data.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np

from labrig.bench.config import load_bench
from labrig.bench.instruments import plan_bench
from labrig.benchmarking import BenchResult
from labrig.identify.datasets import BIN_S, read_session
from labrig.identify.fit import FitResult
from labrig.identify.parameters import DEFAULT_FREE, Film
from labrig.identify.posterior import Posterior, PosteriorSettings, sample_posterior
from labrig.identify.residuals import predict
from labrig.identify.session_fit import FitProblem, load_problem
from labrig.identify.virtual_experiment import HiddenFilmRun, measure_hidden_film
from labrig.measure.pll import allan_deviation
from labrig.models import ConfigError, FullModel, small_signal

UNMEASURED_V = (1000.0, 2000.0, 4000.0)
PLANT_DAMPING = 0.05  # configs/sim.toml's [sim] damping_ratio
#: The coverage's seeds: from the first on, until `COVERAGE_COUNT` were measured and fitted
#: (a seed whose measurement fails, or whose sweep's own fit gives no resonance, is counted
#: and reported, and the next one taken), at most `COVERAGE_SPARE` more.
COVERAGE_FIRST_SEED = 100
COVERAGE_COUNT = 20
COVERAGE_SPARE = 5
POSTERIOR = PosteriorSettings(processes=2)
#: The coverage's chains: a quarter of the default's steps, so that 20 seeds fit the
#: shared machine's hour; their autocorrelation time is reported beside them. The walkers
#: are the default's (twice the sampled dimensions, at least 20: a sweep's curve and
#: capacitance add dimensions, and 18 became too few for emcee's ensemble).
COVERAGE_POSTERIOR = PosteriorSettings(walkers=None, steps=75, burn=15, processes=2)


def _fit(run: HiddenFilmRun) -> tuple[FitProblem, FitResult]:
    problem = load_problem(run.start, [str(run.track), str(run.sweep)], DEFAULT_FREE, None)
    return problem, problem.fit()


def bench_recovery() -> list[BenchResult]:
    with tempfile.TemporaryDirectory() as tmp:
        run = measure_hidden_film(Path(tmp), seed=7, hold_s=60.0)
        problem, result = _fit(run)
        truth = Film(run.truth, PLANT_DAMPING)
        pull_of = {
            n: (result.film.value(n) - truth.value(n)) / err
            for n in DEFAULT_FREE if (err := result.stderr(n)) is not None
        }
        pulls = [abs(v) for v in pull_of.values()]
        worst = max(pull_of, key=lambda n: abs(pull_of[n]))
        bench = plan_bench(load_bench(run.config))
        try:
            assert bench.plant is not None
            fitted = FullModel(result.film.params)
            errors = [
                abs(small_signal(fitted, v).frequency_hz - bench.plant.natural_frequency_Hz(v))
                for v in UNMEASURED_V
            ]
            start_errors = [
                abs(small_signal(bench.model, v).frequency_hz - bench.plant.natural_frequency_Hz(v))
                for v in UNMEASURED_V
            ]
        finally:
            bench.close()
        ratio, bin_ratio = _stderr_over_allan(run.track, result.film, result)
        post = sample_posterior(result, problem.sessions, POSTERIOR)
        post_pulls = [_posterior_pull(post, n, truth.value(n)) for n in post.parameters()]
        sets = [d for s in problem.sessions for d in s.datasets]
        scales = result.noise_scales if result.noise_scales is not None else np.ones(len(sets))
        rhos = result.noise_rhos if result.noise_rhos is not None else np.zeros(len(sets))
        amps = result.noise_amps if result.noise_amps is not None else np.zeros(len(sets))
        noise = [
            BenchResult(f"recovery: noise of {d.name}: white scale s; correlated part "
                        "within a hold, amplitude and rho", float(sc),
                        f"(correlated {am:.3g}, rho {rh:.2f})")
            for d, sc, am, rh in zip(sets, scales, amps, rhos, strict=True) if d.noise_scale
        ]
        return [
            BenchResult("recovery: parameters identified (of 7)", sum(
                result.identified(n) for n in DEFAULT_FREE), ""),
            BenchResult(f"recovery: largest |pull| of an identified parameter ({worst})",
                        max(pulls), "σ", "< 2.5", max(pulls) < 2.5),
            *(BenchResult(f"recovery: pull of {n}, (fitted - truth) / σ", v, "σ")
              for n, v in pull_of.items()),
            BenchResult("recovery: largest f_r error at 1/2/4 kV, fitted model", max(errors),
                        "Hz", "<= 0.2", max(errors) <= 0.2),
            BenchResult("recovery: largest f_r error at 1/2/4 kV, start model",
                        max(start_errors), "Hz"),
            BenchResult("recovery: least squares, one tracking run + one sweep",
                        result.seconds, "s", "<= 10", result.seconds <= 10),
            BenchResult("recovery: chi2_red", result.chi2_red, ""),
            BenchResult("recovery: measurement (DAQ time)", run.measurement_s, "s"),
            BenchResult("recovery: tracker's freq_stderr_Hz / Allan deviation at one row",
                        ratio, ""),
            BenchResult(f"recovery: a bin's stated σ / Allan deviation at {BIN_S:g} s",
                        bin_ratio, ""),
            *noise,
            BenchResult("recovery: posterior (MCMC), one tracking run + one sweep, "
                        f"{POSTERIOR.processes} processes", post.seconds, "s", "<= 120",
                        post.seconds <= 120),
            BenchResult("recovery: posterior's CPU time, this process and its workers (the "
                        "wall time's floor on 2 idle cores: half of it)", post.cpu_seconds, "s"),
            BenchResult("recovery: posterior converged (kept chain >= 50 tau, acceptance)",
                        float(post.converged), "", "1", post.converged),
            BenchResult("recovery: posterior acceptance fraction", post.acceptance, ""),
            BenchResult("recovery: posterior's largest autocorrelation time",
                        float(np.max(post.autocorr_steps)), "steps",
                        f"<= {post.kept_steps / 50:.1f}",
                        float(np.max(post.autocorr_steps)) <= post.kept_steps / 50),
            BenchResult("recovery: posterior, largest |median - truth| / half 16-84 % width",
                        max(post_pulls), "", "< 2.5", max(post_pulls) < 2.5),
        ]


def _stderr_over_allan(track: Path, film: Film, result: FitResult) -> tuple[float, float]:
    """Median per-row σ of the tracked f_r over the Allan deviation, at one update, of the
    rows minus the fitted model along the history (the last hold, locked rows); and the
    median σ the fit gives a bin of that hold (as stated, before the noise scale) over the
    same record's Allan deviation at the bin's length, the standard error of a mean over
    it (an estimate independent of the batch means)."""
    from labrig.identify.datasets import DataSet
    from labrig.session.store import open_session

    session = open_session(track)
    rows = session.track
    assert rows is not None
    last = rows["locked"] & (np.abs(rows["dc_V"] - rows["dc_V"][-1]) < 20)
    sel = rows[last]
    data = read_session(track)
    probe = DataSet("f_track", str(track), sel["time_s"], sel["dc_V"], sel["dc_V"],
                    sel["freq_Hz"], sel["freq_stderr_Hz"], sel["amplitude_m"] / film.params.L1_m)
    single = type(data)(data.path, data.kind, data.actuator, data.history, (probe,))
    (model,) = predict(film, [single])
    residual = sel["freq_Hz"] - model
    rate = 1.0 / float(np.median(np.diff(sel["time_s"])))
    _, dev = allan_deviation(residual, rate, np.array([1.0 / rate, BIN_S]))
    (f_track,) = [d for d in data.datasets if d.kind == "f_track"]
    last = f_track.levels == f_track.levels[-1]
    return (float(np.median(sel["freq_stderr_Hz"]) / dev[0]),
            float(np.median(f_track.sigma[last]) / dev[1]))


def _posterior_pull(post: Posterior, name: str, truth: float) -> float:
    """|median − truth| over the half-width of the 16-84 % interval on truth's side."""
    lo, mid, hi = post.quantiles(name)
    return abs(mid - truth) / ((hi - mid) if truth > mid else (mid - lo))


def _inside_posterior(post: Posterior, name: str, truth: float) -> bool:
    lo, _, hi = post.quantiles(name)
    return bool(lo <= truth <= hi)


#: A folder the coverage keeps its seeds' measurements in between runs (each seed's
#: sessions and `run.pkl`), so that a change of the fit is measured on the same data; unset,
#: the seeds are measured into a temporary folder. The fit reads only the sessions.
CACHE_VARIABLE = "LABRIG_IDENTIFICATION_CACHE"


def bench_coverage() -> list[BenchResult]:
    import os

    kept = os.environ.get(CACHE_VARIABLE)
    if kept:
        Path(kept).mkdir(parents=True, exist_ok=True)
        return coverage(Path(kept))
    with tempfile.TemporaryDirectory() as tmp:
        return coverage(Path(tmp))


def coverage(folder: Path, settings: PosteriorSettings = COVERAGE_POSTERIOR) -> list[BenchResult]:
    """The coverage over `COVERAGE_COUNT` seeds, measuring each seed into `folder` (a seed whose
    `run.pkl` is there already is not measured again: the same experiment, kept)."""
    import pickle

    inside_1: dict[str, list[bool]] = {n: [] for n in DEFAULT_FREE}
    inside_25: dict[str, list[bool]] = {n: [] for n in DEFAULT_FREE}
    inside_post: dict[str, list[bool]] = {n: [] for n in DEFAULT_FREE}
    seconds, post_seconds, failed, unconverged = [], [], [], []
    tau_ratio: list[float] = []
    fitted: list[int] = []
    for seed in range(COVERAGE_FIRST_SEED, COVERAGE_FIRST_SEED + COVERAGE_COUNT + COVERAGE_SPARE):
        if len(fitted) == COVERAGE_COUNT:
            break
        kept = folder / str(seed) / "run.pkl"
        if kept.exists():
            with open(kept, "rb") as f:
                run = pickle.load(f)
        else:
            try:
                run = measure_hidden_film(folder / str(seed), seed, hold_s=15.0,
                                          sample_rate_Hz=5000, sweep_points=21)
            except RuntimeError:  # the measurement itself failed: counted, not fitted
                failed.append(seed)
                continue
            with open(kept, "wb") as f:
                pickle.dump(run, f)
        try:
            problem, result = _fit(run)
        except ConfigError:  # a session without a quantity the fit reads (the sweep's fit
            failed.append(seed)  # gave no resonance): a failed measurement
            continue
        fitted.append(seed)
        seconds.append(result.seconds)
        truth = Film(run.truth, PLANT_DAMPING)
        for n in DEFAULT_FREE:
            err = result.stderr(n)
            if err is None:
                continue
            pull = abs(result.film.value(n) - truth.value(n)) / err
            inside_1[n].append(pull <= 1.0)
            inside_25[n].append(pull <= 2.5)
        post = sample_posterior(result, problem.sessions, settings)
        post_seconds.append(post.seconds)
        tau_ratio.append(post.kept_steps / float(np.max(post.autocorr_steps)))
        if not post.converged:
            unconverged.append(seed)
        for n in post.parameters():
            inside_post[n].append(_inside_posterior(post, n, truth.value(n)))
    out = []
    for n in DEFAULT_FREE:
        k = len(inside_1[n])
        if k == 0:
            out.append(BenchResult(f"coverage: {n} identified in no seed", 0, "seeds"))
            continue
        frac = float(np.mean(inside_1[n]))
        out.append(BenchResult(f"coverage: {n}, least squares, truth within ±1σ ({k} seeds "
                               "identified)", 100 * frac, "%", "55-80", 0.55 <= frac <= 0.80))
        post_frac = float(np.mean(inside_post[n])) if inside_post[n] else float("nan")
        out.append(BenchResult(f"coverage: {n}, posterior, truth within 16-84 % "
                               f"({len(inside_post[n])} seeds)", 100 * post_frac, "%",
                               "55-80", 0.55 <= post_frac <= 0.80))
        out.append(BenchResult(f"coverage: {n}, least squares, truth within ±2.5σ", 100 * float(
            np.mean(inside_25[n])), "%"))
    out.append(BenchResult(f"coverage: seeds fitted (from {COVERAGE_FIRST_SEED} on)",
                           len(fitted), "", f">= {COVERAGE_COUNT}",
                           len(fitted) >= COVERAGE_COUNT))
    out.append(BenchResult("coverage: seeds whose measurement failed (tracking run failed, or "
                           "the sweep's fit gave no resonance)"
                           + (f": {', '.join(map(str, failed))}" if failed else ""),
                           len(failed), "", "0", not failed))
    out.append(BenchResult("coverage: seeds whose (short) chain was < 50 tau or off "
                           "in acceptance", len(unconverged), ""))
    out.append(BenchResult("coverage: kept chain / largest tau, smallest over seeds",
                           min(tau_ratio), ""))
    out.append(BenchResult("coverage: least squares, median over seeds",
                           float(np.median(seconds)), "s", "<= 10",
                           float(np.median(seconds)) <= 10))
    out.append(BenchResult("coverage: posterior (short chain, 2 processes), median "
                           "over seeds", float(np.median(post_seconds)), "s"))
    return out
