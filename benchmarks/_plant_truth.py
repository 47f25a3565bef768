"""The plant's own resonance along a run: the oracle the benchmarks hold a sweep's fit to.

After every block the virtual bench is asked its natural frequency of small vibrations
under the sweep's drive, with the film's creep (`Plant.natural_frequency_Hz`); a fit is then
held to that record at its own reference time (the fit models the creep's drift across the
sweep). Skipped by `labrig bench` (a leading underscore): it holds no benchmark.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from labrig.bench.instruments import open_bench
from labrig.measure.measurement import SweepOutcome, run_sweep

if TYPE_CHECKING:
    from labrig.bench.config import BenchConfig
    from labrig.drivers.sim.plant import Plant
    from labrig.measure.sweep import SweepSettings


class NaturalFrequencyRecord:
    """A block sink (`run_sweep(..., block_sinks=[record])`) keeping (plant time, f_n)."""

    def __init__(self, plant: Plant, dc_V: float, ac_V: float) -> None:
        self.plant, self.dc_V, self.ac_V = plant, float(dc_V), float(ac_V)
        self.times_s: list[float] = []
        self.freqs_hz: list[float] = []

    def __call__(self, _block: object) -> None:
        self.times_s.append(self.plant.time_s)
        self.freqs_hz.append(self.plant.natural_frequency_Hz(self.dc_V, self.ac_V))

    def at(self, t_s: float | None) -> float:
        """f_n at plant time `t_s` (None: the newest), interpolated between blocks."""
        if not self.times_s:
            raise ValueError("the plant's record is empty: no block was read")
        t = self.times_s[-1] if t_s is None else t_s
        return float(np.interp(t, self.times_s, self.freqs_hz))


def sweep_with_truth(config: BenchConfig, settings: SweepSettings, path: Path,
                     seed: int | None = None) -> tuple[SweepOutcome, NaturalFrequencyRecord, float]:
    """A sweep on the virtual bench `config` (its plant's noise seed set to `seed` where
    given), the plant's record of its own resonance along it, and the bench's sample rate
    (S/s); the bench is closed whatever happens."""
    if seed is not None:
        assert config.plant is not None
        config = dataclasses.replace(config, plant=dataclasses.replace(config.plant, seed=seed))
    bench = open_bench(config)
    assert bench.plant is not None
    truth = NaturalFrequencyRecord(bench.plant, settings.dc_V, settings.ac_V)
    try:
        outcome = run_sweep(bench, settings, path, block_sinks=[truth])
    finally:
        bench.close()
    return outcome, truth, bench.sample_rate_Hz
