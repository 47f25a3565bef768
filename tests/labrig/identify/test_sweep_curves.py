"""A sweep's response curve and capacitance as data sets, held to oracles from outside the
identification: the virtual plant's own film, its capacitance and its sampling (a closed
form), harmonic balance (models.harmonic_balance), and a linear oscillator's closed form."""

from __future__ import annotations

import dataclasses
import json
import math
import shutil

import h5py
import numpy as np
import pytest

from labrig.cli import main
from labrig.drivers.sim.plant import actuator_capacitance_F
from labrig.identify.datasets import History, read_session
from labrig.identify.history import FilmAlongHistory
from labrig.identify.linear_curves import MODEL_LINEAR, stretch_per_volt
from labrig.identify.parameters import Film
from labrig.identify.residuals import predict
from labrig.identify.sweep_curves import (
    adequate_model,
    current_delay,
    current_points,
    pooled_sigma,
    sweep_points,
    with_curves,
)
from labrig.models import FullModel, equilibrium
from labrig.models.harmonic_balance import response_curve
from labrig.session.store import open_session

PLANT_DAMPING = 0.05  # configs/sim.toml's [sim] damping_ratio
SAMPLE_RATE_HZ = 5000.0  # the fixture's virtual bench (tests/labrig/identify/conftest.py)
PARASITIC_F = 150e-12  # configs/sim.toml's [sim] parasitic_capacitance_F


def _sets(run) -> dict:
    return {d.kind: d for d in with_curves(read_session(run.sweep)).datasets}


def test_the_curve_at_the_plants_film_is_the_response_the_plant_drives(hidden_run) -> None:
    """At the plant's own film the predicted curve is the measured one, but for the plant's
    first-order hold: it drives the film with the samples' linear interpolation, whose
    fundamental is sinc²(ω·dt/2) of the samples' the HV monitor reads (a closed form, 0.76 %
    at 240 Hz and 5 kS/s). Divided by it, the points agree to their own σ."""
    truth = Film(hidden_run.truth, PLANT_DAMPING)
    session = with_curves(read_session(hidden_run.sweep))
    sets = [d for d in session.datasets]
    curve = next(d for d in sets if d.kind == "curve")
    pred = predict(truth, [dataclasses.replace(session, datasets=(curve,))])[0]
    n = len(curve) // 2
    x = curve.value[:n] + 1j * curve.value[n:]
    p = pred[:n] + 1j * pred[n:]
    half = math.pi * curve.freq_Hz[:n] / SAMPLE_RATE_HZ
    foh = (np.sin(half) / half) ** 2
    pulls = np.abs(x / foh - p) / curve.sigma[:n]
    assert np.median(pulls) < 2.0, pulls
    assert np.mean(np.abs(x / foh / p)) == pytest.approx(1.0, abs=1e-3)
    assert np.mean(np.abs(x / p)) == pytest.approx(float(np.mean(foh)), abs=1e-3)


def test_the_linear_response_is_harmonic_balance_at_the_sweeps_drive(hidden_run) -> None:
    """The small-signal response (this code) against the periodic solution of the full
    equation of motion (models.harmonic_balance) at the sweep's 3 kV, 50 V AC: the linear
    model is adequate there (what the fit says it uses)."""
    film = Film(hidden_run.truth, PLANT_DAMPING)
    model = FullModel(film.params)
    dc, ac = 3000.0, 50.0
    phi = math.sqrt(dc**2 + ac**2 / 2)
    along = FilmAlongHistory(
        model, History(np.array([0.0, 0.1]), np.array([phi, phi]), model.zeta_default)
    )
    curve = response_curve(model, dc, ac, 225.0, 255.0, PLANT_DAMPING)
    freq = np.array([pt.freq_hz for pt in curve.points])
    hb = np.array([pt.harmonic_f for pt in curve.points]) / ac
    n = freq.size
    h = stretch_per_volt(film, along, np.zeros(n), np.full(n, phi), np.full(n, dc), freq, None)
    assert np.max(np.abs(np.abs(h) / hb - 1)) < 5e-4


def test_the_current_gives_the_plants_capacitance_and_its_sampling_delay(hidden_run) -> None:
    """The model-free reading C̃·e^{iωτ} = a + b·X of the current monitor: τ is the plant's
    backward difference of the charge (half a sample, 100 µs at 5 kS/s) and a, divided by
    that difference's gain sinc(ω·dt/2), the plant's capacitance (film plus cable) at the
    sweep's stretch: above the fresh film's at 3 kV, by less than its creep adds."""
    session = open_session(hidden_run.sweep)
    pts = sweep_points(session)
    got = current_points(session, pts)
    found = current_delay(got.c, got.sc, pts.x, pts.freq, pts.t)
    assert found.delay_s == pytest.approx(0.5 / SAMPLE_RATE_HZ, rel=0.01)
    assert abs(found.delay_s - 0.5 / SAMPLE_RATE_HZ) < 3 * found.delay_stderr_s
    w_dt = 2 * math.pi * pts.freq / SAMPLE_RATE_HZ
    gain = float(np.mean(np.sin(w_dt / 2) / (w_dt / 2)))
    model = FullModel(hidden_run.truth)
    fresh = equilibrium(model, float(np.mean(pts.phi))).stretch
    plant_c = float(actuator_capacitance_F(hidden_run.truth, fresh)) + PARASITIC_F
    assert plant_c < found.capacitance_F / gain < 1.02 * plant_c


def test_the_delay_of_a_linear_oscillators_current_is_recovered_within_its_sigma() -> None:
    """Synthetic: X from the closed form of a linear oscillator across its resonance, the
    current C̃ = e^{−iωτ}(a + b·X) with white noise of a known σ."""
    rng = np.random.default_rng(3)
    f = np.linspace(200.0, 290.0, 21)
    w, wn, zeta = 2 * math.pi * f, 2 * math.pi * 240.0, 0.05
    x = 3e-2 / (wn**2 - w**2 + 2j * zeta * wn * w)
    a, b, tau = 19e-9, 2.2e-3, 80e-6
    sigma = 2e-11 * np.ones(f.size)
    c = np.exp(-1j * w * tau) * (a + b * x)
    pulls = []
    for _ in range(40):
        noisy = c + sigma * (rng.normal(size=f.size) + 1j * rng.normal(size=f.size))
        found = current_delay(noisy, sigma, x, f)
        pulls.append((found.delay_s - tau) / found.delay_stderr_s)
        assert found.capacitance_F == pytest.approx(a, rel=1e-3)
    assert np.std(pulls) == pytest.approx(1.0, abs=0.35)
    assert abs(np.mean(pulls)) < 0.5


def test_the_fit_names_the_model_of_each_set_and_uses_the_curve(hidden_run) -> None:
    sets = _sets(hidden_run)
    assert {"curve", "capacitance", "f_sweep", "q"} <= set(sets)
    curve, cap = sets["curve"], sets["capacitance"]
    assert len(curve) == len(cap) == 2 * 21  # every point resolved, in-phase and quadrature
    names = {c.name for c in curve.commons} | {c.name for c in cap.commons}
    assert names == {
        "laser delay",
        "parasitic capacitance",
        "current delay",
        "drive AC scale",
        "drive AC slope",
    }
    assert curve.model and cap.model.startswith(curve.model)


def test_a_large_drive_is_refused_with_its_reason(hidden_run) -> None:
    """Ten times the measured amplitude: the backbone moves the response by many σ, and
    the curve is not given to the fit (only harmonic balance would predict it)."""
    session = open_session(hidden_run.sweep)
    pts = sweep_points(session)
    data = read_session(hidden_run.sweep)
    film, history = Film(data.actuator, PLANT_DAMPING), data.history
    model, why = adequate_model(film, history, pts)
    assert model is not None and why == ""
    large = dataclasses.replace(pts, amp=10 * pts.amp)
    model, why = adequate_model(film, history, large)
    assert model is None and "harmonic balance" in why
    tiny = dataclasses.replace(pts, amp=1e-3 * pts.amp)
    assert adequate_model(film, history, tiny)[0] == MODEL_LINEAR


def test_an_unresolved_current_is_one_line_and_the_fit_goes_on(
    hidden_run, tmp_path, capsys
) -> None:
    """The current monitor's channel replaced by noise far above the signal: the
    capacitance is not used, the output says why in one line, the curve is still fitted."""
    noisy = tmp_path / "noisy-sweep.h5"
    shutil.copy(hidden_run.sweep, noisy)
    with h5py.File(noisy, "r+") as f:
        ds = f["raw/current_monitor_A"]
        rng = np.random.default_rng(9)
        ds[...] = np.clip(rng.normal(0.0, 12000.0, ds.shape), -32767, 32767).astype(ds.dtype)
    out = tmp_path / "fitted.toml"
    rc = main(
        [
            "model",
            "fit",
            str(hidden_run.track),
            str(noisy),
            "--actuator",
            str(hidden_run.start),
            "--out",
            str(out),
            "--json",
        ]
    )
    assert rc == 0
    result = json.loads(capsys.readouterr().out)
    (line,) = result["not_used"]
    assert line.startswith("capacitance (noisy-sweep.h5): not resolved: current monitor noise")
    assert "curve (noisy-sweep.h5)" in result["models"]
    assert "capacitance (noisy-sweep.h5)" not in result["models"]


def _lorentzian_sweeps(rng: np.random.Generator, sweeps: int):
    """Sweeps of a resonance whose noise is known: an additive part and a relative part, and
    each point's own σ drawn as a lock-in of four sub-blocks reads it (σ²·χ²₆/6)."""
    f = np.linspace(200.0, 290.0, 21)
    x = 1.0 / (240.0**2 - f**2 + 2j * 0.05 * 240.0 * f)
    true = np.sqrt(1e-3 * np.abs(x).max() ** 2 + 1e-3 * np.abs(x) ** 2)
    for _ in range(sweeps):
        own = true * np.sqrt(rng.chisquare(6, f.size) / 6)
        noisy = x + true * (rng.normal(size=f.size) + 1j * rng.normal(size=f.size))
        yield f, x, true, own, noisy


def test_the_pooled_sigma_is_the_noise_model_each_points_own_sigma_samples() -> None:
    rng = np.random.default_rng(5)
    errors, own_errors = [], []
    for _, x, true, own, _ in _lorentzian_sweeps(rng, 50):
        comps = np.column_stack([np.ones(x.size), np.abs(x) ** 2])
        pooled = pooled_sigma(own, comps, np.full(x.size, 500.0))
        errors.append(pooled / true - 1)
        own_errors.append(own / true - 1)
    # 21 points of 6 degrees of freedom: 126 for two parameters, a few per cent per sweep
    assert abs(float(np.mean(errors))) < 0.02
    assert float(np.std(errors)) < 0.1
    # each point's own σ: 0.45-1.55 of the truth (95 %), a spread of 0.29
    assert 0.25 < float(np.std(own_errors)) < 0.33


def test_weighing_by_the_pooled_sigma_gives_honest_pulls_where_the_own_sigma_does_not() -> None:
    """A resonance's width (its loss, as the curve fixes ζ_d) fitted by weighted least squares
    from sweeps of known noise: with each point's own σ the pulls scatter more than the
    Fisher σ (after the noise scale) say; with the pooled σ they are honest."""
    rng = np.random.default_rng(9)
    pulls: dict[str, list[float]] = {"own": [], "pooled": []}
    for f, x, _, own, noisy in _lorentzian_sweeps(rng, 400):
        comps = np.column_stack([np.ones(x.size), np.abs(x) ** 2])
        dx = x * x * (-2j * 240.0 * f)  # ∂x/∂(ζ) at ζ = 0.05 (linear about the truth)
        for name, sigma in (
            ("own", own),
            ("pooled", pooled_sigma(own, comps, np.full(f.size, 1.0))),
        ):
            a = np.concatenate([dx.real, dx.imag]) / np.concatenate([sigma, sigma])
            b = np.concatenate([(noisy - x).real, (noisy - x).imag]) / np.concatenate(
                [sigma, sigma]
            )
            est = float(a @ b / (a @ a))
            chi2 = float(np.sum((b - a * est) ** 2)) / (b.size - 1)
            pulls[name].append(est / math.sqrt(chi2 / float(a @ a)))
    print({k: float(np.std(v)) for k, v in pulls.items()})
    assert float(np.std(pulls["own"])) > 1.12
    assert 0.92 < float(np.std(pulls["pooled"])) < 1.08
