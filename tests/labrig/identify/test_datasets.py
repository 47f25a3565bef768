"""A tracked bin's σ: the standard error of its mean corrected for the rows' correlation,
held to closed forms (white noise: σ/√n; an AR(1) record: the variance of its mean), and
the fit's within-hold whitening held to the explicit covariance's own determinant."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from labrig.bench.config import shipped_config
from labrig.identify.datasets import (
    DataSet,
    History,
    SessionData,
    batch_means,
    batch_rows,
    bin_sigma,
)
from labrig.identify.residuals import Residuals
from labrig.models import load_actuator


def _bins(rows: np.ndarray, per_bin: int, batch: int) -> list[tuple[np.ndarray, np.ndarray]]:
    t = np.arange(rows.size) * 0.05
    out = []
    for k in range(rows.size // per_bin):
        sl = slice(k * per_bin, (k + 1) * per_bin)
        out.append(batch_means(t[sl], rows[sl], batch))
    return out


def test_a_batch_is_whole_dither_periods_at_least_batch_s_long() -> None:
    assert batch_rows(0.05, 2) == 8  # 4-row dither period, 0.4 s
    assert batch_rows(0.05, 3) == 12  # 6-row period: two of them
    assert batch_rows(0.025, 2) == 16


def test_white_rows_give_sigma_over_root_n() -> None:
    rng = np.random.default_rng(5)
    rows = rng.normal(0.0, 0.04, 40 * 400)
    sigma = bin_sigma(_bins(rows, 40, 8), np.zeros(400, int))
    assert np.median(sigma) == pytest.approx(0.04 / math.sqrt(40), rel=0.08)


def test_correlated_rows_give_the_variance_of_their_mean() -> None:
    """AR(1) rows, φ = 0.6 (the loop's rows decay about so): Var(mean of n) = σ²/n ·
    [1 + 2 Σ_k (1 − k/n) φ^k] (closed form), four times σ²/n. Batches of 8 rows are two
    integrated correlation times, where batch means read about 15 % low (their own lag-1
    correlation); the fitted noise scale takes up the rest. The naive σ/√n is half."""
    rng = np.random.default_rng(6)
    phi, s, n, bins = 0.6, 0.03, 40, 600
    e = rng.normal(0.0, s * math.sqrt(1 - phi**2), n * bins)
    rows = np.empty_like(e)
    rows[0] = rng.normal(0.0, s)
    for i in range(1, e.size):
        rows[i] = phi * rows[i - 1] + e[i]
    factor = 1 + 2 * sum((1 - k / n) * phi**k for k in range(1, n))
    expected = s / math.sqrt(n) * math.sqrt(factor)
    sigma = bin_sigma(_bins(rows, n, 8), np.zeros(bins, int))
    assert np.median(sigma) == pytest.approx(expected, rel=0.2)
    assert expected > 1.8 * s / math.sqrt(n)


def test_the_sigma_is_pooled_per_voltage_level() -> None:
    rng = np.random.default_rng(7)
    quiet, loud = rng.normal(0, 0.01, 40 * 50), rng.normal(0, 0.05, 40 * 50)
    batches = _bins(np.concatenate([quiet, loud]), 40, 8)
    sigma = bin_sigma(batches, np.repeat([5, 15], 50))
    assert np.median(sigma[:50]) == pytest.approx(0.01 / math.sqrt(40), rel=0.15)
    assert np.median(sigma[50:]) == pytest.approx(0.05 / math.sqrt(40), rel=0.15)


def test_the_whitening_inverts_each_holds_white_plus_correlated_covariance() -> None:
    """rᵀC⁻¹r and ln det C of the explicit covariance, C = (s·σ)² on the diagonal plus a
    correlated part a²·ρ^|k| within each hold (numpy's solve and slogdet), equal the
    whitened residuals' square sum and `Residuals.log_det`."""
    actuator = load_actuator(shipped_config("sim.toml").parent / "actuators" / "li2021.toml")
    dc = np.repeat([500.0, 1500.0], 6)
    t = np.arange(12) * 2.0
    sigma = np.linspace(0.004, 0.009, 12)
    value = np.random.default_rng(8).normal(0, 0.01, 12)
    d = DataSet("f_track", "s.h5", t, dc, dc, value, sigma, noise_scale=True)
    res = Residuals([SessionData(Path("s.h5"), "tracking", actuator,
                                 History(t, dc, None), (d,))],
                    scales=np.array([1.7]), rhos=np.array([0.55]), amps=np.array([0.006]))
    r = value / (1.7 * sigma)
    w = res.whiten(0, r)
    corr = np.zeros((12, 12))
    for block in (slice(0, 6), slice(6, 12)):
        idx = np.arange(12)[block]
        corr[np.ix_(idx, idx)] = 0.55 ** np.abs(np.subtract.outer(idx, idx))
    cov = np.diag((1.7 * sigma) ** 2) + 0.006**2 * corr
    assert float(w @ w) == pytest.approx(float(value @ np.linalg.solve(cov, value)), rel=1e-10)
    assert res.log_det() == pytest.approx(np.linalg.slogdet(cov)[1], rel=1e-10)


def test_the_model_predicts_what_each_q_estimator_reads() -> None:
    """A Q reading is predicted as (1 + the estimator's bias)/(2ζ_d): the constants measured
    against the virtual plant's own Q (docs/decisions/0050), by session kind."""
    from labrig.identify.parameters import Film
    from labrig.identify.residuals import Q_READ_BIAS, predict

    actuator = load_actuator(shipped_config("sim.toml").parent / "actuators" / "li2021.toml")
    one = np.array([0.0])
    q = DataSet("q", "s.h5", one, one, one, np.array([9.9]), np.array([0.1]))
    film = Film(actuator, 0.05)
    for kind in ("sweep", "tracking"):
        session = SessionData(Path("s.h5"), kind, actuator, History(one, one, None), (q,))
        (pred,) = predict(film, [session])
        assert pred[0] == pytest.approx(10.0 * (1 + Q_READ_BIAS[kind]), rel=1e-12)


def test_a_start_state_nuisance_is_the_session_recorded_from_that_state() -> None:
    """The dashpot start state's nuisance β moves a tracking session's predictions exactly
    as the session's history started at ζ0 + β·σ would (the creep model run from that
    state directly); its linearised column (the posterior's) agrees to first order."""
    import dataclasses

    from labrig.identify.parameters import Film
    from labrig.identify.residuals import DASHPOT_START_SIGMA, predict

    actuator = load_actuator(shipped_config("sim.toml").parent / "actuators" / "li2021.toml")
    t = np.arange(0.05, 30.0, 0.1)
    phi = np.where(t < 15.0, 1500.0, 3000.0)
    times = np.arange(1.0, 30.0, 2.0)
    dc = np.where(times < 15.0, 1500.0, 3000.0)
    f = DataSet("f_track", "s.h5", times, dc, dc, np.full(times.size, 240.0),
                np.full(times.size, 0.003), np.zeros(times.size), noise_scale=True)
    session = SessionData(Path("s.h5"), "tracking", actuator, History(t, phi, None), (f,))
    film = Film(actuator, 0.05)
    res = Residuals([session])
    (k,) = [i for i, nu in enumerate(res.nuisance) if nu.session == 0]
    betas = np.zeros(res.n_nuisance)
    betas[k] = 0.3
    moved = res.predict(film, betas)[0]
    started = dataclasses.replace(session, history=dataclasses.replace(
        session.history, zeta0=actuator.lambda1_pre + 0.3 * DASHPOT_START_SIGMA))
    assert np.allclose(moved, predict(film, [started])[0], rtol=0, atol=1e-12)
    assert np.ptp(moved - res.predict(film)[0]) > 1e-3  # it does move them
    linear = Residuals([session])
    linear.linearise_start_states(film, np.zeros(res.n_nuisance))
    step = np.zeros(res.n_nuisance)
    step[k] = 0.01
    exact = res(film, step)[: res.n_points] - res(film)[: res.n_points]
    approx = linear(film, step)[: res.n_points] - linear(film)[: res.n_points]
    assert np.allclose(approx, exact, rtol=0.02, atol=1e-6)
