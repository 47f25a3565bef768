"""The scene choice fed by the shipped measured table, and its fallback without one."""

from __future__ import annotations

import dataclasses

import pytest

from labrig.measure.measurement import run_sweep
from labrig.measure.method_choice import (
    FALLBACK,
    method_rows,
    predict_for,
    scene_method,
    table_path,
)
from labrig.models import FullModel, load_actuator, small_signal
from labrig.models.methods import OperatingPoint
from tests.labrig.conftest import quick_sweep

OP = OperatingPoint(dc_V=2150.0, ac_V=150.0, damping=0.02)


def test_the_shipped_table_is_read_and_the_scenes_choose_from_it() -> None:
    params = load_actuator()
    assert table_path(params).name == "li2021-methods.csv"
    rows = method_rows(params)
    assert {r.method for r in rows} >= {"small-signal", "harmonic-balance", "ode-sweep"}
    full = FullModel(params)
    live, why = scene_method("live-overlay", full, OP)
    assert live == "small-signal" and "< 1 ms" in why
    offline, why = scene_method("offline-analysis", full, OP)
    assert offline == "harmonic-balance" and "0.05 Hz" in why
    res, _ = predict_for("live-overlay", full, OP)
    assert res.frequency_hz == pytest.approx(small_signal(full, 2150.0).frequency_hz)


def test_without_a_table_the_cheapest_method_is_used_and_said(tmp_path) -> None:
    params = dataclasses.replace(load_actuator(), source=str(tmp_path / "mine.toml"))
    method, why = scene_method("offline-analysis", FullModel(params), OP)
    assert method == FALLBACK and "no measured method table (mine-methods.csv)" in why


def test_a_sweep_compares_like_with_like(sim_bench, session_path) -> None:
    outcome = run_sweep(sim_bench(), quick_sweep(ac_V=20.0, points=8), session_path)
    fit, pred = outcome.fit, outcome.prediction
    # natural frequency against small-signal + creep; peak against harmonic balance + creep
    assert pred.method == "small-signal + creep"
    assert fit.resonance_Hz == pytest.approx(pred.resonance_Hz, abs=0.3)
    assert pred.peak_method == "harmonic-balance + creep"
    assert fit.peak_Hz == pytest.approx(pred.peak_Hz, abs=0.3)
    assert fit.peak_Hz < fit.resonance_Hz  # the damped peak sits below f_r
