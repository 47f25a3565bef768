"""The film fit with and without a sweep's whole response curve and capacitance.

The recovery experiment of benchmarks/identification.py (a hidden film, seed 7, at 20 kS/s:
one tracking run 500-4500 V in 1 kV steps held 60 s at 100 V AC, one 31-point sweep at
3 kV, 50 V AC), fitted twice: with every data set the sessions hold, and with the sweep's
`curve` and `capacitance` left out (what the fit used before). Every figure is held to the
plant's own film, which the fit never reads:

- each identified parameter's |value − truth|/σ with both (target < 2.5 with the curve);
- each parameter's σ with the curve over its σ without (how much the curve adds);
- the permittivity's relative σ from the sweep's capacitance alone (ε the only free value,
  everything else at the full fit's values): whether the capacitance, the physically right
  witness of ε, determines it at the current monitor's calibration and the cable's
  capacitance as the fit's priors state them;
- the current monitor's delay behind the HV monitor read from the sweep, against the
  plant's (half a sample: it differentiates the charge backwards).
About 5 min on the shared machine at a load of 22 (300 s measured).
"""

from __future__ import annotations

import dataclasses
import tempfile
from pathlib import Path

import numpy as np

from labrig.benchmarking import BenchResult
from labrig.identify.datasets import DataSet
from labrig.identify.fit import fit_film
from labrig.identify.parameters import DEFAULT_FREE, Film
from labrig.identify.session_fit import load_problem
from labrig.identify.sweep_curves import current_delay, current_points, sweep_points
from labrig.identify.virtual_experiment import HiddenFilmRun, measure_hidden_film
from labrig.session.store import open_session

PLANT_DAMPING = 0.05  # configs/sim.toml's [sim] damping_ratio
SAMPLE_RATE_HZ = 20000
NEW_KINDS = ("curve", "capacitance")


def bench_curve_and_capacitance() -> list[BenchResult]:
    with tempfile.TemporaryDirectory() as tmp:
        run = measure_hidden_film(Path(tmp), seed=7, hold_s=60.0, sample_rate_Hz=SAMPLE_RATE_HZ)
        return compare(run)


def compare(run: HiddenFilmRun) -> list[BenchResult]:
    """The figures of one measured experiment (its sessions still on disk)."""
    problem = load_problem(run.start, [str(run.track), str(run.sweep)], DEFAULT_FREE, None)
    truth = Film(run.truth, PLANT_DAMPING)
    with_curve = problem.fit()
    without = fit_film(
        problem.start,
        problem.free,
        [
            dataclasses.replace(s, datasets=tuple(d for d in s.datasets if d.kind not in NEW_KINDS))
            for s in problem.sessions
        ],
    )
    # ε from the capacitance alone, everything else at the full fit's values
    capacitance = [
        dataclasses.replace(s, datasets=tuple(d for d in s.datasets if d.kind == "capacitance"))
        for s in problem.sessions
        if s.kind == "sweep"
    ]
    only_eps = fit_film(with_curve.film, ("permittivity_F_per_m",), capacitance)
    session = open_session(run.sweep)
    pts = sweep_points(session)
    assert pts is not None
    got = current_points(session, pts)
    assert got is not None
    delay = current_delay(got.c, got.sc, pts.x, pts.freq, pts.t)
    cap_set = next(d for s in capacitance for d in s.datasets)
    magnitude = capacitance_magnitude_sigma(cap_set, delay.capacitance_F)
    out: list[BenchResult] = []
    pulls = {}
    for n in DEFAULT_FREE:
        err = with_curve.stderr(n)
        old = without.stderr(n)
        if err is not None:
            pulls[n] = (with_curve.film.value(n) - truth.value(n)) / err
            out.append(
                BenchResult(f"with the curve: pull of {n}, (fitted - truth) / σ", pulls[n], "σ")
            )
        if old is not None:
            out.append(
                BenchResult(
                    f"without the curve: pull of {n}",
                    (without.film.value(n) - truth.value(n)) / old,
                    "σ",
                )
            )
        if err is not None and old is not None:
            out.append(BenchResult(f"σ of {n} with the curve / without", err / old, ""))
    worst = max(pulls, key=lambda n: abs(pulls[n]))
    eps_err = only_eps.stderr("permittivity_F_per_m")
    eps = truth.value("permittivity_F_per_m")
    plant_delay_s = 0.5 / SAMPLE_RATE_HZ
    out += [
        BenchResult(
            f"with the curve: largest |pull| ({worst})",
            abs(pulls[worst]),
            "σ",
            "< 2.5",
            abs(pulls[worst]) < 2.5,
        ),
        BenchResult(
            "with the curve: parameters identified (of 7)",
            sum(with_curve.identified(n) for n in DEFAULT_FREE),
            "",
        ),
        BenchResult("with the curve: chi2_red", with_curve.chi2_red, ""),
        BenchResult("with the curve: least squares", with_curve.seconds, "s"),
        BenchResult("without the curve: least squares", without.seconds, "s"),
        BenchResult("with the curve: model evaluations", with_curve.evaluations, ""),
        BenchResult("without the curve: model evaluations", without.evaluations, ""),
        BenchResult(
            "permittivity from the capacitance alone (the rest at the fit): relative σ",
            (eps_err / eps) if eps_err is not None else float("nan"),
            "",
        ),
        BenchResult(
            "permittivity from the capacitance alone: pull",
            (only_eps.film.value("permittivity_F_per_m") - eps) / eps_err
            if eps_err is not None
            else float("nan"),
            "σ",
        ),
        BenchResult(
            "permittivity from the capacitance's magnitude alone: relative σ",
            magnitude,
            "",
        ),
        BenchResult(
            "permittivity, all data: relative σ",
            with_curve.stderr("permittivity_F_per_m") / eps
            if with_curve.stderr("permittivity_F_per_m")
            else float("nan"),
            "",
        ),
        BenchResult(
            "current monitor's delay read from the sweep (plant: half a sample, 25 µs)",
            delay.delay_s * 1e6,
            "µs",
            f"25 ± 3σ (σ {delay.delay_stderr_s * 1e6:.2g})",
            abs(delay.delay_s - plant_delay_s) <= 3 * delay.delay_stderr_s,
        ),
    ]
    return out


def capacitance_magnitude_sigma(cap: DataSet, capacitance_F: float) -> float:
    """The relative σ of ε from the capacitance's magnitude alone: the Fisher information of
    its in-phase parts about C ∝ ε (∂C̃/∂ln ε = C, the motional part held), the set's common
    errors (the current monitor's scale, the cable's capacitance, the drive's AC scale, the
    delay) marginalised with their priors, its σ as stated. What the capacitance says about
    ε by itself, without the resonance's position, which ε also moves through the
    electrostatic softening."""
    n = len(cap) // 2
    sigma = cap.sigma
    eps = np.concatenate([np.full(n, capacitance_F), np.zeros(n)]) / sigma
    columns = [cap.systematic * cap.value / sigma]  # the monitor's scale (relative)
    columns += [c.sigma * c.shape / sigma for c in cap.commons]
    nuisance = np.column_stack(columns)
    inner = np.eye(nuisance.shape[1]) + nuisance.T @ nuisance
    info = eps @ eps - eps @ nuisance @ np.linalg.solve(inner, nuisance.T @ eps)
    return float(1.0 / np.sqrt(info))
