"""The plant's own resonance along a run: the oracle the benchmarks hold a sweep's fit to.

After every block the virtual bench is asked its natural frequency of small vibrations
under the sweep's drive, with the film's creep (`Plant.natural_frequency_Hz`); a fit is then
held to that record at its own reference time (the fit models the creep's drift across the
sweep). Skipped by `labrig bench` (a leading underscore): it holds no benchmark.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from labrig.drivers.sim.plant import Plant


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
