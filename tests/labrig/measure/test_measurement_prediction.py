"""The sweep's model prediction after creep, held to the virtual bench's own truth.

The plant integrates the film's dashpot sample by sample, so it knows the actuator's state
ζ at every instant; the small-signal resonance at that ζ is the resonance the bench really
had when the sweep passed it. `run_sweep` predicts the same from the quasi-static creep
model (models/creep.py), a different computation.
"""

from __future__ import annotations

from dataclasses import dataclass

import pytest

from labrig.bench.config import BenchConfig
from labrig.bench.instruments import open_bench
from labrig.measure.measurement import SweepOutcome, planning_damping, run_sweep
from labrig.measure.sweep import SweepSettings
from labrig.models import ActuatorModel, small_signal
from labrig.models.methods import OperatingPoint, resonance
from tests.labrig.conftest import quick_sweep

#: Long enough that the sweep reaches the resonance about 14 s after the DC was applied,
#: when creep has raised it by about 0.5 Hz (ten times the tolerance below).
SWEEP: SweepSettings = quick_sweep(start_hz=200.0, stop_hz=250.0, points=26)


@dataclass(frozen=True)
class Crept:
    outcome: SweepOutcome
    model: ActuatorModel
    damping: float
    fresh_Hz: float  # small-signal f_r of the relaxed film (ζ at its start value)
    truth_Hz: float  # the plant's f_r at the moment the prediction is for
    zeta_at: dict[int, float]  # the plant's ζ at the end of every block (sample index)
    sample_rate_Hz: float

    def truth_between(self, t0_s: float, t1_s: float) -> float:
        """The plant's small-signal f_r averaged over the blocks that end in [t0, t1] (the
        nearest block when none does)."""
        ks = [k for k in self.zeta_at if t0_s <= k / self.sample_rate_Hz <= t1_s]
        if not ks:
            mid = 0.5 * (t0_s + t1_s) * self.sample_rate_Hz
            ks = [min(self.zeta_at, key=lambda k: abs(k - mid))]
        dc = self.outcome.settings.dc_V
        return sum(
            small_signal(self.model, dc, zeta=self.zeta_at[k]).frequency_hz for k in ks
        ) / len(ks)


@pytest.fixture(scope="module")
def crept(sim_config: BenchConfig, tmp_path_factory: pytest.TempPathFactory) -> Crept:
    """One sweep on a fresh virtual bench, with the plant's ζ noted at every block."""
    bench = open_bench(sim_config)
    zeta_at: dict[int, float] = {}

    def note_state(block) -> None:  # the unpaced virtual bench has generated up to here
        zeta_at[block.stop_index] = bench.plant.state.zeta

    try:
        path = tmp_path_factory.mktemp("creep") / "session.h5"
        outcome = run_sweep(bench, SWEEP, path, block_sinks=[note_state])
        damping = planning_damping(bench, outcome.fit)
    finally:
        bench.close()
    pred = outcome.prediction
    assert pred is not None and pred.creep_time_s is not None, "no creep-aware prediction"
    index = round(pred.creep_time_s * sim_config.daq.sample_rate_Hz)
    at = min(zeta_at, key=lambda k: abs(k - index))
    return Crept(
        outcome,
        bench.model,
        damping,
        small_signal(bench.model, SWEEP.dc_V).frequency_hz,
        small_signal(bench.model, SWEEP.dc_V, zeta=zeta_at[at]).frequency_hz,
        zeta_at,
        sim_config.daq.sample_rate_Hz,
    )


def test_the_creep_corrected_prediction_is_the_plants_true_resonance(crept: Crept) -> None:
    """Guards: the creep correction of the prediction (a wrong sign, or none, fails).

    Oracle: the plant's truth, the small-signal resonance at the dashpot state ζ the plant
    had at the moment the prediction is for. The creep shift is about 0.5 Hz; prediction
    and truth must agree within 0.05 Hz, and so must the fit of the measured points (the
    whole chain) against the truth at the time the fit says its value is for (its
    reference time, labrig/measure/fit.py)."""
    pred, fit = crept.outcome.prediction, crept.outcome.fit
    assert pred is not None and fit is not None
    assert crept.truth_Hz - crept.fresh_Hz > 0.3  # the scene has creep worth correcting
    assert pred.resonance_Hz == pytest.approx(crept.truth_Hz, abs=0.05)
    assert fit.time_span_s is not None and fit.reference_time_s is not None
    truth = crept.truth_between(fit.reference_time_s, fit.reference_time_s)
    assert fit.resonance_Hz == pytest.approx(truth, abs=0.05)
    # like with like: the prediction is the plant's truth at the moment the fit's f_r is for
    assert truth - crept.fresh_Hz > 0.3
    assert pred.resonance_Hz == pytest.approx(truth, abs=0.05)


def test_the_peak_prediction_moves_with_the_creep_too(crept: Crept) -> None:
    """Guards: the creep shift applied to the peak prediction (harmonic balance at the
    drive), with its sign. Oracle: the plant's truth as above for the shift, and harmonic
    balance at the sweep's drive and damping for the unshifted peak (computed here, not by
    `run_sweep`): peak = HB peak + (true f_r − fresh f_r) within 0.05 Hz."""
    pred, fit = crept.outcome.prediction, crept.outcome.fit
    assert pred is not None and pred.peak_Hz is not None
    assert fit is not None and fit.reference_time_s is not None
    op = OperatingPoint(SWEEP.dc_V, SWEEP.ac_V, damping=crept.damping)
    hb_peak_Hz = resonance("harmonic-balance", crept.model, op).frequency_hz
    assert pred.peak_Hz == pytest.approx(hb_peak_Hz + crept.truth_Hz - crept.fresh_Hz, abs=0.05)
    # the shift is the plant's creep up to the moment the fit's f_r is for
    truth = crept.truth_between(fit.reference_time_s, fit.reference_time_s)
    assert pred.peak_Hz == pytest.approx(hb_peak_Hz + truth - crept.fresh_Hz, abs=0.05)
