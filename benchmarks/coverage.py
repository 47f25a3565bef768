"""Are the fit's uncertainties honest? ±1σ coverage of the plant's true resonance.

The quick-start campaign's 2150 V sweep (150 V AC, adaptive 1–500 Hz, configs/campaigns/
li2021.toml) is measured on the virtual bench with `SEEDS` different noise seeds. The
plant knows its true natural frequency at every instant (`Plant.natural_frequency_Hz`: small
vibrations about its operating point, the dashpot's creep included, the AC drive's mean
square included); each block records it. The truth a fit is compared with is what the fit
claims to measure: that frequency at the fit's reference time (the middle of the sweep's
time span when the fit modelled the creep; docs/decisions/0015-honest-fits.md and
0030-sweep-regression-and-f-r-at-a-stated-time.md say why).

Figures: the share of sweeps whose ±1σ interval holds the truth (target 55–80 %, a correct
1σ gives 68 %), the bias (mean of fit − truth, target |bias| ≤ 0.05 Hz), and for
reference the scatter, the stated σ, χ²_red and the plain SDOF fit of the same points.
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import numpy as np

from benchmarks._plant_truth import sweep_with_truth
from labrig.bench.config import load_bench, shipped_config
from labrig.benchmarking import BenchResult
from labrig.campaign import load_campaign
from labrig.measure.fit import OK, fit_points
from labrig.measure.sweep import SweepSettings

SEEDS = range(1, 25)  # 24 sweeps, seeds distinct from sim.toml's 0
DC_V = 2150.0
CAMPAIGN = Path(__file__).resolve().parent.parent / "configs" / "campaigns" / "li2021.toml"


def _settings() -> SweepSettings:
    sweeps = [s for s in load_campaign(CAMPAIGN).sweeps if s.dc_V == DC_V]
    return sweeps[0]


def _one(seed: int, settings: SweepSettings, folder: Path) -> tuple[float, ...]:
    config = load_bench(shipped_config("sim.toml"))
    # what the fit claims to measure: the plant's record of its own resonance
    outcome, truth, sample_rate_Hz = sweep_with_truth(config, settings,
                                                      folder / f"seed-{seed}.h5", seed)
    fit = outcome.fit
    if fit is None:
        raise RuntimeError(f"seed {seed}: the fit was refused: {outcome.fit_error}")
    params = config.actuator
    plain = fit_points(
        outcome.result.points,
        settings.ac_V,
        params.end_mass_kg,
        params.actuator_mass_kg,
        sample_rate_Hz=sample_rate_Hz,
        terms=(),
    )
    return (
        fit.resonance_Hz - truth.at(fit.reference_time_s),
        fit.resonance_stderr_Hz,
        fit.chi2_reduced,
        float(fit.status != OK),
        plain.resonance_Hz - truth.at(plain.reference_time_s),  # against what it claims
        plain.resonance_stderr_Hz,
        float(np.ptp(truth.freqs_hz)),  # the creep during the sweep
    )


def bench_coverage() -> list[BenchResult]:
    settings = _settings()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for i, seed in enumerate(SEEDS):
            rows.append(_one(seed, settings, Path(tmp)))
            print(f"  coverage: sweep {i + 1}/{len(SEEDS)}", file=sys.stderr, flush=True)
    err, sigma, chi2, mismatch, plain_err, plain_sigma, creep = np.array(rows).T
    covered = float(np.mean(np.abs(err) <= sigma) * 100)
    bias = float(np.mean(err))
    plain_covered = float(np.mean(np.abs(plain_err) <= plain_sigma) * 100)
    n = len(rows)
    label = f"{DC_V:g} V + {settings.ac_V:g} V AC, {n} seeds"
    return [
        BenchResult(
            f"±1σ coverage of the true f_r, {label}", covered, "%", "55–80 %", 55 <= covered <= 80
        ),
        BenchResult(f"bias (fit − truth), {label}", bias, "Hz", "|bias| ≤ 0.05", abs(bias) <= 0.05),
        BenchResult("scatter of fit − truth (std)", float(np.std(err, ddof=1)), "Hz"),
        BenchResult("stated σ (mean)", float(np.mean(sigma)), "Hz"),
        BenchResult("χ²_red (median)", float(np.median(chi2)), ""),
        BenchResult("fits judged model-mismatch", float(np.sum(mismatch)), f"of {n}"),
        BenchResult("true f_r's change during a sweep (mean)", float(np.mean(creep)), "Hz"),
        BenchResult("plain SDOF on the same points: coverage", plain_covered, "%"),
        BenchResult("plain SDOF on the same points: bias", float(np.mean(plain_err)), "Hz"),
    ]
