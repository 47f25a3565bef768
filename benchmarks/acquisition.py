"""Acquisition pipeline throughput, and adaptive against uniform sweeps on the virtual bench.

1. Throughput: the engine runs a recorded sweep again on the replay backend (so the
   samples cost nothing to produce, as on the real card) with recording to HDF5 and the
   lock-in; AI samples per second (3 channels) against the PXIe-6361's 1 MS/s aggregate
   maximum, the fastest of `REPLAYS` runs. Target ≥ 4×. The same run on the virtual
   bench's plant is given for reference (it includes simulating the physics).
2. Locating the resonance to 0.2 Hz: the uniform 1–500 Hz sweep in 1 Hz steps against the
   adaptive sweep, with the virtual bench's noise; the figure is the measurement time (DAQ
   time, what the bench would spend), and the ratio. Target: adaptive ≤ a tenth. A sweep
   has located f_r when its fit is within 0.2 Hz of the plant's truth (its natural
   frequency under the drive, with the film's creep, at the fit's reference time; as in
   benchmarks/tracking.py) and states a standard error within 0.2 Hz.
"""

from __future__ import annotations

import dataclasses
import tempfile
from pathlib import Path

from benchmarks._plant_truth import sweep_with_truth
from labrig.bench.config import load_bench, shipped_config
from labrig.bench.instruments import open_bench
from labrig.benchmarking import BenchResult, wall_seconds
from labrig.measure.measurement import SweepOutcome, run_sweep
from labrig.measure.sweep import IntegrateRules, SettleRules, SweepSettings
from labrig.replay import open_replay
from labrig.session.store import open_session

CARD_AGGREGATE_S_PER_S = 1e6
#: Replays timed for the throughput; the fastest counts.
REPLAYS = 5


def _sweep(config, settings: SweepSettings, path: Path) -> tuple[float, SweepOutcome]:
    bench = open_bench(config)
    try:
        return wall_seconds(lambda: run_sweep(bench, settings, path))  # type: ignore[return-value]
    finally:
        bench.close()


def _sweep_with_truth(config, settings: SweepSettings, path: Path) -> tuple[SweepOutcome, float]:
    """A sweep and the plant's true f_r at its fit's reference time (NaN without a fit)."""
    outcome, truth, _ = sweep_with_truth(config, settings, path)
    fit = outcome.fit
    return outcome, (float("nan") if fit is None else truth.at(fit.reference_time_s))


def bench_pipeline_throughput() -> list[BenchResult]:
    config = load_bench(shipped_config("sim.toml"))
    settings = SweepSettings(2150.0, 20.0, 200.0, 280.0, points=30)
    with tempfile.TemporaryDirectory() as tmp:
        recorded = Path(tmp) / "recorded.h5"
        plant_wall = _sweep(config, settings, recorded)[1].result.wall_s
        samples = len(open_session(recorded).raw["drive_V"])
        n_ai = len(config.daq.ai)
        walls = []
        for i in range(REPLAYS):  # the fastest of a few: the machine's load only slows a run
            bench = open_replay(recorded)
            try:
                # the engine's run (read, scale, guard, record, lock-in), not the fit and
                # the model prediction that `run_sweep` adds after it (0.7 s of 1.9 s here)
                outcome = run_sweep(bench, settings, Path(tmp) / f"again-{i}.h5")
                walls.append(outcome.result.wall_s)
            finally:
                bench.close()
        replay_wall = min(walls)
    replay_rate = samples * n_ai / replay_wall
    plant_rate = samples * n_ai / plant_wall
    return [
        BenchResult(
            "pipeline (replay source) + HDF5 + lock-in",
            replay_rate / CARD_AGGREGATE_S_PER_S,
            "× 1 MS/s",
            ">= 4×",
            replay_rate >= 4 * CARD_AGGREGATE_S_PER_S,
        ),
        BenchResult(
            "pipeline on the virtual bench (incl. plant)",
            plant_rate / CARD_AGGREGATE_S_PER_S,
            "× 1 MS/s",
            "reference",
        ),
    ]


def bench_adaptive_vs_uniform() -> list[BenchResult]:
    config = load_bench(shipped_config("sim.toml"))
    config = dataclasses.replace(config, plant=dataclasses.replace(config.plant, seed=7))
    common = dict(settle=SettleRules(), integrate=IntegrateRules())
    uniform = SweepSettings(2150.0, 150.0, 1.0, 500.0, points=500, **common)
    adaptive = SweepSettings(
        2150.0, 150.0, 1.0, 500.0, mode="adaptive", resolution_hz=0.05, **common
    )
    out = []
    times = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name, settings in (("uniform 1 Hz steps", uniform), ("adaptive", adaptive)):
            outcome, truth_hz = _sweep_with_truth(config, settings, Path(tmp) / f"{name}.h5")
            fit = outcome.fit
            t = outcome.result.samples / config.daq.sample_rate_Hz
            error_hz = fit.resonance_Hz - truth_hz if fit is not None else float("nan")
            located = fit is not None and abs(error_hz) <= 0.2 and fit.resonance_stderr_Hz <= 0.2
            times[name] = t
            if name == "adaptive":
                out.append(
                    BenchResult(f"{name}: DAQ time to locate f_r", t, "s", "within 0.2 Hz", located)
                )
            else:
                # the baseline: its time is the ratio's denominator, not a target of ours;
                # one that ends beyond 0.2 Hz of the truth (the film creeps through its
                # minutes-long single crossing) would need longer, so its time is then a
                # lower bound and the ratio an upper one
                what = "locates f_r" if located else "a lower bound: it misses 0.2 Hz"
                out.append(BenchResult(f"{name}: DAQ time ({what})", t, "s", "reference"))
            out.append(BenchResult(f"{name}: fit − plant's truth", error_hz, "Hz", "reference"))
            stderr = fit.resonance_stderr_Hz if fit is not None else float("nan")
            out.append(BenchResult(f"{name}: the fit's standard error", stderr, "Hz", "reference"))
    ratio = times["adaptive"] / times["uniform 1 Hz steps"]
    out.append(
        BenchResult("adaptive / uniform measurement time", ratio, "ratio", "<= 0.1", ratio <= 0.1)
    )
    return out
