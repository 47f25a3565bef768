"""Learning pays: refitting the film after each sweep (`[fit] after_each`) saves sweep time.

Against the same campaign planned from the start model, on a film the model does not know.

The plant's film is a seeded hidden draw about the paper's values (labrig.identify.
hidden_film, seeds `SEEDS`) made `STIFFER` in μ_α, so that its resonance is ≈ 34 Hz above
the start model's at every voltage. Five adaptive sweeps, 1000–4000 V DC, 100 V AC, 1–500 Hz,
each on a fresh virtual bench at 5 kS/s; the same campaign file with `after_each = false`
and `true`.

The oracle is the plant's own truth, never the sweeps' numbers: its natural frequency of
small vibrations under the drive (`Plant.natural_frequency_Hz`, recorded after every block)
at each fit's stated time. A sweep "knows f_r within ±0.2 Hz" from the first point after
which the fit of the points so far (the sweep's own fit, `labrig.measure.fit.fit_points`)
is within ±0.2 Hz of the truth at its stated time and stays so to the last point; its
measurement time to there is the DAQ time up to that point's end (the DC ramp included).
The campaign's figure is the sum over its five sweeps (a sweep that never gets there
counts whole, and the figure says so). Also: each campaign's whole DAQ time and points as
run. The ratios pool the three films' sweeps (and the worst film's is given too). Takes
about 4 min on a quiet 2-core machine (25 min at a load of 25–38).
"""

from __future__ import annotations

import math
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from functools import partial
from pathlib import Path

import numpy as np

from labrig.bench.config import BenchConfig, load_bench
from labrig.bench.instruments import Bench
from labrig.benchmarking import BenchResult, record_details, wall_seconds
from labrig.campaign import load_campaign, run_campaign
from labrig.campaign_result import CampaignResult
from labrig.identify.toml_text import replace_values
from labrig.identify.virtual_experiment import hidden_bench
from labrig.measure.fit import FitError, fit_points
from labrig.measure.measurement import SweepOutcome

#: The hidden films' draws (each made `STIFFER`).
SEEDS = (7, 11, 23)
#: The hidden film's μ_α is the draw's times this (its resonance ≈ 34 Hz above the model's).
STIFFER = 1.5
LEVELS_V = (1000.0, 1750.0, 2500.0, 3250.0, 4000.0)
AC_V = 100.0
TOLERANCE_HZ = 0.2
TARGET_RATIO = 0.6
SAMPLE_RATE_HZ = 5000


def campaign_text(after_each: bool) -> str:
    sweeps = "".join(f"\n[[sweep]]\ndc_V = {v:g}\n" for v in LEVELS_V)
    return (
        f'name = "learning-{"on" if after_each else "off"}"\n'
        f"[defaults]\nac_V = {AC_V:g}\nstart_hz = 1\nstop_hz = 500\nmode = \"adaptive\"\n"
        f"[fit]\nafter_each = {str(after_each).lower()}\n{sweeps}"
    )


def far_bench(folder: Path, seed: int) -> tuple[Path, float]:
    """A bench file whose plant holds the hidden film made `STIFFER` in μ_α; and its μ_α."""
    config, _, hidden, truth = hidden_bench(folder, seed=seed, sample_rate_Hz=SAMPLE_RATE_HZ)
    mu = truth.mu_alpha_Pa * STIFFER
    hidden.write_text(
        replace_values(hidden.read_text(encoding="utf-8"), "material", {"mu_alpha_Pa": mu}),
        encoding="utf-8",
    )
    return config, mu


@dataclass(frozen=True)
class SweepTiming:
    dc_V: float
    points: int
    daq_s: float  # the whole sweep
    to_tolerance_s: float  # until f_r is known within the tolerance (the whole if never)
    points_to_tolerance: int
    reached: bool
    error_Hz: float  # the final fit against the truth at its stated time
    model_error_Hz: float  # the planning prediction against the truth then


def timing(outcome: SweepOutcome, truth: list[tuple[float, float]], config: BenchConfig
           ) -> SweepTiming:
    """When the sweep's fit of its points so far first stays within the tolerance."""
    params = config.actuator
    times, values = np.array(truth).T
    rate = config.daq.sample_rate_Hz
    points = outcome.result.points
    inside = []
    for k in range(1, len(points) + 1):
        try:
            fit = fit_points(points[:k], outcome.settings.ac_V, params.end_mass_kg,
                             params.actuator_mass_kg, sample_rate_Hz=rate)
        except FitError:
            inside.append(False)
            continue
        t = fit.reference_time_s if fit.reference_time_s is not None else times[-1]
        inside.append(abs(fit.resonance_Hz - float(np.interp(t, times, values))) <= TOLERANCE_HZ)
    first = len(points)
    while first > 0 and inside[first - 1]:
        first -= 1
    reached = bool(inside and inside[-1])
    daq_s = outcome.result.measurement_s
    upto = points[first].stop_index / rate if reached else daq_s
    fit = outcome.fit
    ref = fit.reference_time_s if fit is not None and fit.reference_time_s is not None else 0.0
    at = float(np.interp(ref, times, values))
    error = fit.resonance_Hz - at if fit is not None else math.nan
    model = outcome.settings.start_resonance_hz or (
        outcome.prediction.resonance_Hz if outcome.prediction is not None else math.nan
    )
    return SweepTiming(outcome.settings.dc_V, len(points), daq_s, upto,
                       first + 1 if reached else len(points), reached, error, model - at)


def run(folder: Path, config_path: Path, after_each: bool) -> tuple[CampaignResult, list]:
    config = load_bench(config_path)
    path = folder / f"learning-{after_each}.toml"
    path.write_text(campaign_text(after_each), encoding="utf-8")
    campaign = load_campaign(path, config.limits.dc_ramp_V_per_s)
    records: list[list[tuple[float, float]]] = []
    dc = [0.0]

    def sinks(bench: Bench) -> list[Callable[[object], None]]:
        plant = bench.plant
        assert plant is not None
        record: list[tuple[float, float]] = []
        records.append(record)
        return [lambda _b: record.append((plant.time_s, plant.natural_frequency_Hz(dc[0], AC_V)))]

    def on_sweep(_i: int, settings: object) -> None:
        dc[0] = settings.dc_V  # type: ignore[attr-defined]

    result = run_campaign(campaign, config, folder / f"out-{after_each}", on_sweep=on_sweep,
                          block_sinks_for=sinks)
    if result.stopped_early:
        raise RuntimeError(f"learning benchmark: campaign stopped early: {result.stopped_early}")
    return result, [timing(o, r, config) for o, r in zip(result.outcomes, records, strict=True)]


def bench_learning() -> list[BenchResult]:
    per_seed = []
    with tempfile.TemporaryDirectory() as tmp:
        for seed in SEEDS:
            folder = Path(tmp) / str(seed)
            folder.mkdir()
            config, mu = far_bench(folder, seed)
            wall_off, (_, without) = wall_seconds(partial(run, folder, config, False))
            wall_on, (learned, with_) = wall_seconds(partial(run, folder, config, True))
            per_seed.append((seed, mu, without, with_, learned, wall_off, wall_on))
    record_details("seeds", [
        {
            "seed": seed,
            "mu_alpha_Pa": mu,
            "without": [vars(t) for t in without],
            "with_after_each": [vars(t) for t in with_],
            "refits": [step.text() for step in learned.learning],
            "wall_s": {"without": wall_off, "with_after_each": wall_on},
        }
        for seed, mu, without, with_, learned, wall_off, wall_on in per_seed
    ])
    all_off = [t for row in per_seed for t in row[2]]
    all_on = [t for row in per_seed for t in row[3]]
    steps = [s for row in per_seed for s in row[4].learning]
    to_off = sum(t.to_tolerance_s for t in all_off)
    to_on = sum(t.to_tolerance_s for t in all_on)
    ratio = to_on / to_off
    ratios = [sum(t.to_tolerance_s for t in row[3]) / sum(t.to_tolerance_s for t in row[2])
              for row in per_seed]
    n = len(all_off)
    failed = sum(s.failed for s in steps)
    skipped = sum(s.warning is not None and not s.failed for s in steps)
    far = min(abs(row[2][0].model_error_Hz) for row in per_seed)
    worst = max(abs(t.error_Hz) for t in all_on)
    k = len(SEEDS)
    return [
        BenchResult(f"start model's smallest error at the first sweep ({k} films)", far, "Hz",
                    ">= 20", far >= 20),
        BenchResult(f"time to f_r ± 0.2 Hz, 5 sweeps × {k} films, without after_each",
                    to_off, "s"),
        BenchResult(f"time to f_r ± 0.2 Hz, 5 sweeps × {k} films, with after_each", to_on, "s"),
        BenchResult("time to f_r ± 0.2 Hz, with / without", ratio, "", f"<= {TARGET_RATIO}",
                    ratio <= TARGET_RATIO),
        BenchResult("time to f_r ± 0.2 Hz, with / without, worst film", max(ratios), "",
                    f"<= {TARGET_RATIO}", max(ratios) <= TARGET_RATIO),
        BenchResult("points to f_r ± 0.2 Hz, without after_each",
                    sum(t.points_to_tolerance for t in all_off), "points"),
        BenchResult("points to f_r ± 0.2 Hz, with after_each",
                    sum(t.points_to_tolerance for t in all_on), "points"),
        BenchResult("sweeps reaching f_r ± 0.2 Hz, without after_each",
                    sum(t.reached for t in all_off), f"of {n}", f"{n}",
                    all(t.reached for t in all_off)),
        BenchResult("sweeps reaching f_r ± 0.2 Hz, with after_each",
                    sum(t.reached for t in all_on), f"of {n}", f"{n}",
                    all(t.reached for t in all_on)),
        BenchResult("whole campaigns' DAQ time, with / without",
                    sum(t.daq_s for t in all_on) / sum(t.daq_s for t in all_off), ""),
        BenchResult("whole campaigns' points, with / without",
                    sum(t.points for t in all_on) / sum(t.points for t in all_off), ""),
        BenchResult("largest final |f_r - truth|, with after_each", worst, "Hz", "<= 0.2",
                    worst <= TOLERANCE_HZ),
        BenchResult("refits that failed", failed, f"of {len(steps)}", "0", failed == 0),
        BenchResult("refits skipped or unchanged (a sweep without an ok fit: the film stays)",
                    skipped, f"of {len(steps)}"),
        BenchResult("refits' wall time, median", float(np.median([s.seconds for s in steps])),
                    "s"),
        BenchResult("campaign wall time, without after_each (sum)",
                    sum(row[5] for row in per_seed), "s"),
        BenchResult("campaign wall time, with after_each, refits included (sum)",
                    sum(row[6] for row in per_seed), "s"),
    ]
