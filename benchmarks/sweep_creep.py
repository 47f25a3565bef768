"""A sweep's creep term against the plant's drift: none taken on noise, every resolved one kept.

docs/decisions/0061-a-sweeps-creep-term.md says why.

Two kinds of sweep, both right after the DC step, each with the virtual plant's record of
its natural frequency (`Plant.natural_frequency_Hz` after every block,
benchmarks/_plant_truth.py):

- **single passes**: the identification coverage's sweep (3000 V + 50 V AC, 21 points at
  200-290 Hz, 5 kS/s) of the hidden films `FILMS` (labrig.identify.hidden_film), each with
  `NOISE_DRAWS` noise seeds; the plant drifts 0.03-0.04 Hz/s, which one pass cannot
  resolve (the drift's σ with the term forced in is 0.6-1.2 Hz/s): every creep term taken
  is a false one;
- **adaptive sweeps** (the resonance measured twice) of the shipped film at 2150 V + 150 V
  AC, noise seeds `ADAPTIVE_SEEDS`: the drift is resolved to ≈ 0.001 Hz/s, every sweep
  should take the term and its drift hold the plant's.

Each sweep's fit is the one `run_sweep` makes (with the creep model's prior); the same
points are fitted without the prior too (the fit as it was before 0061), for the figure
beside it. Took 5.2 min (215 s + 97 s) at a load of 9-10 on the shared 2 cores.
"""

from __future__ import annotations

import dataclasses
import tempfile
from pathlib import Path

import numpy as np

from benchmarks._plant_truth import sweep_with_truth
from labrig.bench.config import load_bench, shipped_config
from labrig.benchmarking import BenchResult
from labrig.identify.virtual_experiment import (
    LASER_CALIBRATION,
    SWEEP_AC_V,
    SWEEP_DC_V,
    hidden_bench,
    noise_seed,
)
from labrig.measure.fit import ResonanceFit, fit_points
from labrig.measure.sweep import SweepSettings

FILMS = range(100, 121)  # the identification coverage's seeds
NOISE_DRAWS = 2  # the coverage's own noise seed and one more per film
ADAPTIVE_SEEDS = range(1, 9)
ADAPTIVE = SweepSettings(dc_V=2150.0, ac_V=150.0, start_hz=1.0, stop_hz=500.0, mode="adaptive")
SINGLE = SweepSettings(dc_V=SWEEP_DC_V, ac_V=SWEEP_AC_V, start_hz=200.0, stop_hz=290.0, points=21)


@dataclasses.dataclass(frozen=True)
class _Sweep:
    fit: ResonanceFit | None  # run_sweep's: with the prior
    unheld: ResonanceFit | None  # the same points without the prior
    plant_drift_Hz_per_s: float  # the plant's at the middle of the points' span


def _measure(config_path: Path, seed: int, settings: SweepSettings, out: Path) -> _Sweep:
    config = load_bench(config_path)
    outcome, truth, fs = sweep_with_truth(config, settings, out, seed)
    points = outcome.result.points
    params = config.actuator
    unheld = fit_points(
        points, settings.ac_V, params.end_mass_kg, params.actuator_mass_kg, sample_rate_Hz=fs
    )
    t0, t1 = min(p.start_index for p in points) / fs, max(p.stop_index for p in points) / fs
    t, f = np.array(truth.times_s), np.array(truth.freqs_hz)
    inside = (t >= t0) & (t <= t1)
    drift = float(np.polyfit(t[inside] - 0.5 * (t0 + t1), f[inside], 2)[1])
    return _Sweep(outcome.fit, unheld, drift)


def _creep(fit: ResonanceFit | None) -> bool:
    return fit is not None and "creep" in fit.terms


def bench_single_passes() -> list[BenchResult]:
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for film in FILMS:
            folder = Path(tmp) / str(film)
            config, *_ = hidden_bench(folder, film, 5000, laser_calibration=LASER_CALIBRATION)
            for k in range(NOISE_DRAWS):
                seed = noise_seed(film, 1) + 1000 * k
                rows.append(_measure(config, seed, SINGLE, folder / f"sweep-{k}.h5"))
    n = len(rows)
    taken = sum(_creep(r.fit) for r in rows)
    unheld = sum(_creep(r.unheld) for r in rows)
    refused = sum(r.fit is None or r.fit.status != "ok" for r in rows)
    label = f"{len(FILMS)} films × {NOISE_DRAWS} noise seeds"
    return [
        BenchResult(
            f"single passes ({label}): the plant's drift (median)",
            float(np.median([r.plant_drift_Hz_per_s for r in rows])),
            "Hz/s",
        ),
        BenchResult(
            f"single passes ({label}): creep term taken (the plant's drift is unresolved: "
            "each is false)",
            taken,
            f"of {n}",
            "0",
            taken == 0,
        ),
        BenchResult(
            "single passes: creep term taken without the prior (the fit before 0061)",
            unheld,
            f"of {n}",
        ),
        BenchResult(
            "single passes: fits not ok (creep-unresolved, mismatch, refused)",
            refused,
            f"of {n}",
            "0",
            refused == 0,
        ),
    ]


def bench_adaptive_sweeps() -> list[BenchResult]:
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for seed in ADAPTIVE_SEEDS:
            rows.append(
                _measure(shipped_config("sim.toml"), seed, ADAPTIVE, Path(tmp) / f"{seed}.h5")
            )
    n = len(rows)
    taken = sum(_creep(r.fit) for r in rows)
    pulls = [
        (r.fit.drift_Hz_per_s - r.plant_drift_Hz_per_s) / r.fit.drift_stderr_Hz_per_s
        for r in rows
        if r.fit is not None and r.fit.drift_Hz_per_s is not None and r.fit.drift_stderr_Hz_per_s
    ]
    held = sum(abs(p) <= 3.0 for p in pulls)
    label = f"2150 V + 150 V AC, {n} seeds"
    return [
        BenchResult(
            f"adaptive sweeps ({label}): the plant's drift (median)",
            float(np.median([r.plant_drift_Hz_per_s for r in rows])),
            "Hz/s",
        ),
        BenchResult(
            f"adaptive sweeps ({label}): creep term taken", taken, f"of {n}", f"{n}", taken == n
        ),
        BenchResult(
            "adaptive sweeps: fitted drift within 3 σ of the plant's",
            held,
            f"of {n}",
            f"{n}",
            held == n,
        ),
        BenchResult(
            "adaptive sweeps: creep term taken without the prior",
            sum(_creep(r.unheld) for r in rows),
            f"of {n}",
        ),
    ]
