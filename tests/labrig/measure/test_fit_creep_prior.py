"""The sweep fit's creep term under the creep model's prior: no drift is taken on noise in
a single pass, a drift the data measure in two passes is kept, and the prior is the
plant's own creep.

Oracles: the parameters synthetic sweeps were made with (no drift; F(t) = F0 + r·t +
½c·t²), the virtual plant's record of its natural frequency (`Plant.natural_frequency_Hz`,
benchmarks/_plant_truth.py) during a sweep, and for seed 119 of the identification
coverage its 21 points and its plant's record, copied here from the cached session and a
replay of it (docs/decisions/0061).
"""

from __future__ import annotations

import math
import tempfile
from pathlib import Path

import numpy as np
import pytest

from benchmarks._plant_truth import NaturalFrequencyRecord
from labrig.bench.config import load_bench, shipped_config
from labrig.bench.instruments import open_bench, plan_bench
from labrig.measure.creep_prior import creep_prior
from labrig.measure.fit import OK, CreepPrior, fit_points, fit_resonance, sdof
from labrig.measure.measurement import run_sweep
from labrig.measure.sweep import SweepSettings
from labrig.session.records import Point

FR, Q, A, PHI = 230.0, 10.0, 2e-5, 3.0
#: the coverage sweep's prior (the believed film at 3000 V over 2.3-20.4 s, as creep_prior
#: gives it): 0.037 Hz/s, -5.1e-4 Hz/s², -4.1e-5 /s
COVERAGE_PRIOR = CreepPrior(0.037, 0.047, -5.1e-4, 1.5e-3, -4.1e-5, 1.4e-4)


def _single_pass(seed: int, own_sigma: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The coverage's sweep shape (21 points, 200-290 Hz, one pass in 18 s) of a resonance
    that does not drift, 0.13 % relative noise; `own_sigma`: each point's σ as the lock-in
    estimates it from four sub-blocks (σ·√(χ²₆/6)), else the true σ."""
    rng = np.random.default_rng([61, seed])
    f = np.linspace(200.0, 290.0, 21)
    h0 = sdof(f, FR, Q, A, PHI)
    sigma = 1.3e-3 * np.abs(h0)
    h = h0 + (rng.normal(size=f.size) + 1j * rng.normal(size=f.size)) * sigma
    s = sigma * np.sqrt(rng.chisquare(6, size=f.size) / 6) if own_sigma else sigma
    return f, h, s


def test_a_single_pass_without_drift_takes_no_creep_term_under_the_prior() -> None:
    """100 single passes of a resonance that does not drift, each point weighed by its own
    6-degree-of-freedom σ: the F-test alone (nominal 1 %) takes the creep term in several
    (each σ that reads low gives its point a weight the three creep parameters can bend the
    curve to); under the creep model's prior it takes it in none."""
    t = np.linspace(2.3, 20.4, 21)
    plain = with_prior = 0
    for seed in range(100):
        f, h, s = _single_pass(seed, own_sigma=True)
        plain += "creep" in fit_resonance(f, h, s, 1.0, 1.0, time_s=t, terms=("creep",)).terms
        fit = fit_resonance(
            f, h, s, 1.0, 1.0, time_s=t, terms=("creep",), creep_prior=COVERAGE_PRIOR
        )
        with_prior += "creep" in fit.terms
        assert fit.status == OK
    assert plain >= 3  # 5 of these 100 (10 of 200 measured): the test's level is not 1 %
    assert with_prior == 0


def test_a_drift_the_prior_does_not_expect_is_still_measured_in_two_passes() -> None:
    """F(t) = 230 + 0.02·t − ½·0.002·t² measured in two interleaved passes, the prior
    centred on no drift at all (0 ± 0.005 Hz/s, the drift 4 σ away): the data, which
    measure the drift to ±0.0002 Hz/s, keep it."""
    up = np.linspace(200.0, 290.0, 31)
    f = np.r_[up, up[::-1] + 1.5]
    t = np.linspace(-20.0, 20.0, f.size)
    rate, curvature = 0.02, -0.002
    fr_t = FR + rate * t + 0.5 * curvature * t**2
    r = f / fr_t
    rng = np.random.default_rng(13)
    clean = A * np.exp(1j * PHI) / (1 - r * r + 1j * r / Q)
    s = 1e-4 * np.abs(clean)
    h = clean + (rng.normal(size=f.size) + 1j * rng.normal(size=f.size)) * s
    nothing = CreepPrior(0.0, 0.005, 0.0, 1e-3, 0.0, 1e-4)
    fit = fit_resonance(f, h, s, 1.0, 1.0, time_s=t, terms=("creep",), creep_prior=nothing)
    assert fit.terms == ("creep",) and fit.drift_modelled and fit.status == OK
    assert fit.drift_Hz_per_s == pytest.approx(rate, abs=3 * fit.drift_stderr_Hz_per_s)
    assert fit.drift_stderr_Hz_per_s < 0.1 * rate
    assert fit.term_values["drift-curvature"] == pytest.approx(curvature, rel=0.1)
    assert abs(fit.resonance_Hz - FR) < 4 * fit.resonance_stderr_Hz
    assert fit.creep_prior == nothing


def test_the_prior_is_the_plants_own_creep_during_a_sweep() -> None:
    """A 9-point sweep at 2150 V on the shipped virtual bench (its plant's film is the
    bench's): the prior's drift and curvature at the span's middle are the plant's
    recorded natural frequency's, within 2 %."""
    bench = open_bench(load_bench(shipped_config("sim.toml")))
    settings = SweepSettings(dc_V=2150.0, ac_V=50.0, start_hz=200.0, stop_hz=290.0, points=9)
    assert bench.plant is not None
    truth = NaturalFrequencyRecord(bench.plant, settings.dc_V, settings.ac_V)
    with tempfile.TemporaryDirectory() as tmp:
        try:
            outcome = run_sweep(bench, settings, Path(tmp) / "sweep.h5", block_sinks=[truth])
        finally:
            bench.close()
    points = outcome.result.points
    fs = bench.sample_rate_Hz
    span = (points[0].start_index / fs, points[-1].stop_index / fs)
    prior = creep_prior(bench.model, settings.dc_V, span)
    assert prior is not None
    t, f = np.array(truth.times_s), np.array(truth.freqs_hz)
    inside = (t >= span[0]) & (t <= span[1])
    half_curvature, drift, _ = np.polyfit(t[inside] - 0.5 * sum(span), f[inside], 2)
    assert prior.drift_Hz_per_s == pytest.approx(drift, rel=0.02)
    assert prior.curvature_Hz_per_s2 == pytest.approx(2 * half_curvature, rel=0.02)
    assert outcome.fit is not None and "creep" not in outcome.fit.terms


#: seed 119's sweep in the identification coverage (3000 V + 50 V AC, the session's
#: first 2.3 s the DC ramp): frequency (Hz), amplitude (m), phase (rad), stderr (m), first
#: sample at 5 kS/s; each point integrates 500 samples
SEED_119_POINTS = (
    (200.0, 0.0003658741276470411, -0.3419387714212346, 4.223961584442553e-07, 11500),
    (204.5, 0.00041551741352921517, -0.39519393758821214, 5.844899644323928e-07, 16000),
    (209.0, 0.00047979749372305854, -0.47644191238917727, 3.0560498676037133e-07, 20500),
    (213.5, 0.0005645269733524031, -0.5795196937300583, 8.29346926460307e-07, 25000),
    (218.0, 0.0006747665041023592, -0.7344531431691335, 8.248825418654139e-07, 29500),
    (222.5, 0.0008076115959066366, -0.9586218573019413, 1.3813243692600702e-06, 34000),
    (227.0, 0.0009251864838942244, -1.2773396239247248, 1.0182915613126272e-06, 38500),
    (231.5, 0.0009445232123385882, -1.655418264963805, 1.2182803616150387e-06, 43000),
    (236.0, 0.0008416847343930103, -2.010629353683635, 1.117260752402372e-06, 47500),
    (240.5, 0.0006968929205923197, -2.2732139330138588, 1.1319693885089788e-06, 52000),
    (245.0, 0.0005697630626801457, -2.453664894905776, 6.115236551460855e-07, 56500),
    (249.5, 0.0004712270163234588, -2.5775610848860047, 4.944922493694485e-07, 61000),
    (254.0, 0.0003969713037101764, -2.6652740626272484, 5.239938468341727e-07, 65500),
    (258.5, 0.00034035978686677143, -2.7296266070905126, 4.891409149255586e-07, 70000),
    (263.0, 0.00029642753277166396, -2.77779019097849, 4.74739002768356e-07, 74500),
    (267.5, 0.00026178288394450555, -2.8161230198928435, 4.7495555984044086e-07, 79000),
    (272.0, 0.00023347579680161728, -2.847731204637993, 4.4313110228447813e-07, 83500),
    (276.5, 0.00021029209824120843, -2.8740941729994463, 2.354950604779069e-07, 88000),
    (281.0, 0.00019078046312081835, -2.8953482334950027, 3.516154280003892e-07, 92500),
    (285.5, 0.00017447461704549324, -2.912113948966119, 2.1686960513396684e-07, 97000),
    (290.0, 0.00016038267301941297, -2.9264180969785727, 1.085462407477459e-07, 101500),
)
#: its plant's natural frequency (Hz) at these times (s), from the replayed sweep
SEED_119_PLANT_TIMES_S = (2.0, 5.0, 8.0, 11.0, 14.0, 17.0, 20.5)
SEED_119_PLANT_HZ = (230.25396, 230.36564, 230.47394, 230.57866, 230.67975, 230.77717, 230.88616)


def _seed_119() -> list[Point]:
    return [
        Point(f, 3000.0, 50.0, a, phi, math.nan, math.nan, s, 0.1, 0.1, i, i + 500)
        for f, a, phi, s, i in SEED_119_POINTS
    ]


def test_seed_119s_sweep_gives_its_plants_resonance_under_the_prior() -> None:
    """Without the prior the fit took a drift of 1.03 ± 0.18 Hz/s where the plant crept
    0.034 Hz/s (0.63 Hz over the sweep; five of its σ off), Q 12.4 against the plant's 10,
    and refused the sweep as creep-unresolved; under the believed film's prior it takes no
    creep, and its f_r is the plant's at its stated time within 3 σ."""
    points = _seed_119()
    fs = 5000.0
    plant_drift = (SEED_119_PLANT_HZ[-1] - SEED_119_PLANT_HZ[0]) / (
        SEED_119_PLANT_TIMES_S[-1] - SEED_119_PLANT_TIMES_S[0]
    )
    before = fit_points(points, 50.0, 1.0, 1.0, sample_rate_Hz=fs)
    assert "creep" in before.terms and before.drift_Hz_per_s is not None
    assert abs(before.drift_Hz_per_s - plant_drift) > 5 * before.drift_stderr_Hz_per_s
    model = plan_bench(load_bench(shipped_config("sim.toml"))).model  # the start film
    span = (points[0].start_index / fs, points[-1].stop_index / fs)
    prior = creep_prior(model, 3000.0, span)
    assert prior is not None
    fit = fit_points(points, 50.0, 1.0, 1.0, sample_rate_Hz=fs, creep_prior=prior)
    assert "creep" not in fit.terms and fit.status == OK
    assert fit.reference_time_s is not None
    plant = float(np.interp(fit.reference_time_s, SEED_119_PLANT_TIMES_S, SEED_119_PLANT_HZ))
    assert abs(fit.resonance_Hz - plant) < 3 * fit.resonance_stderr_Hz
    assert fit.q == pytest.approx(10.0, rel=0.02)
