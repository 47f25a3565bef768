"""Sweep plans: settle and integrate rules, the uniform grid, and the adaptive search."""

from __future__ import annotations

import math

import numpy as np
import pytest

from labrig.measure.fit import fit_resonance, sdof
from labrig.measure.sweep import (
    IntegrateRules,
    PointRequest,
    Resonator,
    SettleRules,
    SweepSettings,
    adaptive_plan,
    estimate_duration,
    grid,
    integrate_time,
    request,
    settle_time,
    uniform_plan,
)
from labrig.session.records import Point

TRUE = Resonator(241.7, 25.0)


def respond(req: PointRequest, rng: np.random.Generator, noise: float = 0.01) -> Point:
    """A synthetic SDOF actuator answering a request (amplitude in metres)."""
    h = sdof(np.array([req.freq_hz]), TRUE.resonance_hz, TRUE.q, 2e-9, -0.1)[0] * req.ac_V
    sigma = noise * 2e-9 * req.ac_V
    h += (rng.normal() + 1j * rng.normal()) * sigma
    return Point(
        req.freq_hz,
        req.dc_V,
        req.ac_V,
        abs(h),
        float(np.angle(h)),
        0.0,
        0.0,
        sigma,
        req.settle_s,
        req.min_integrate_s,
        0,
        0,
    )


def run(plan, seed: int = 0) -> list[Point]:
    rng = np.random.default_rng(seed)
    points: list[Point] = []
    try:
        req = next(plan)
        while True:
            points.append(respond(req, rng))
            req = plan.send(points[-1])
    except StopIteration:
        return points


def test_settle_and_integrate_rules_take_the_largest_term() -> None:
    rules = SettleRules(min_s=0.05, min_cycles=10, ring_constants=5, max_s=10)
    assert settle_time(1.0, rules, TRUE) == pytest.approx(10.0)  # 10 cycles of 1 Hz
    ring = 5 * 25 / (math.pi * 241.7)
    assert settle_time(300.0, rules, TRUE) == pytest.approx(ring)
    assert settle_time(300.0, rules, Resonator(241.7, 0.6)) == pytest.approx(0.05)
    assert integrate_time(2.0, IntegrateRules(min_s=0.1, min_cycles=10)) == pytest.approx(2.0)


def test_the_fixed_settle_leaves_room_for_the_settling_check() -> None:
    """At 1 Hz ten cycles (10 s) exceed the 5 s maximum; the fixed wait is capped so the
    data-driven check (two lock-in windows of min(2 s, 10 cycles) = 2 s) still fits,
    otherwise the first window ends past the maximum and the point warns unchecked."""
    s = SweepSettings(2150, 150, 1, 500)
    r = request(s, 1.0, TRUE, "grid")
    assert r.min_integrate_s == pytest.approx(2.0)
    assert r.settle_s == pytest.approx(5.0 - 2 * 2.0)
    assert r.settle_s + 2 * r.min_integrate_s <= r.max_settle_s
    # where the rules fit anyway nothing changes: the ring-down 5·Q/(πf_r) at 100 Hz
    assert request(s, 100.0, TRUE, "grid").settle_s == pytest.approx(5 * 25 / (math.pi * 241.7))


def test_uniform_plan_walks_the_grid() -> None:
    s = SweepSettings(2150, 150, 1, 500, points=11, spacing="log")
    freqs = [r.freq_hz for r in uniform_plan(s, TRUE)]
    np.testing.assert_allclose(freqs, np.geomspace(1, 500, 11))
    assert len(grid(SweepSettings(2150, 150, 1, 500, points=500))) == 500


def test_adaptive_plan_locates_the_resonance_with_few_points() -> None:
    s = SweepSettings(2150, 150, 1, 500, mode="adaptive", resolution_hz=0.05)
    model = Resonator(242.0, 25.0)  # the model is a little off, as it will be
    for seed in range(5):
        points = run(adaptive_plan(s, model), seed)
        assert len(points) <= 60  # against 500 for 1 Hz steps
        fit = _fit(points)
        assert fit.resonance_Hz == pytest.approx(TRUE.resonance_hz, abs=0.05)
        assert fit.resonance_stderr_Hz <= 0.05


def test_adaptive_plan_refines_on_the_fit_when_the_model_is_far_off() -> None:
    s = SweepSettings(2150, 150, 1, 500, mode="adaptive")
    for model in (Resonator(300.0, 25.0), Resonator(200.0, 10.0)):
        points = run(adaptive_plan(s, model))
        near = [p for p in points if abs(p.frequency_Hz - TRUE.resonance_hz) < TRUE.linewidth_hz]
        assert len(near) >= 4  # a dense cluster around the fitted peak
        assert _fit(points).resonance_Hz == pytest.approx(TRUE.resonance_hz, abs=0.05)


def _fit(points: list[Point]):
    f = np.array([p.frequency_Hz for p in points])
    h = np.array([p.amplitude_m * np.exp(1j * p.phase_rad) for p in points])
    return fit_resonance(f, h, np.array([p.stderr_m for p in points]), 1.0, 1.0)


def test_estimated_duration_adds_settle_and_integrate() -> None:
    s = SweepSettings(
        2150,
        150,
        100,
        300,
        points=3,
        settle=SettleRules(min_s=1.0, max_s=1.0),
        integrate=IntegrateRules(min_s=0.5, max_s=0.5),
    )
    # per point: latency 0.3 s + settle 1.0 s + two windows of 0.5 s; ramps 2 × 2150/2000 s
    per_point = 0.3 + 1.0 + 2 * 0.5
    assert estimate_duration(s, TRUE) == pytest.approx(3 * per_point)
    assert estimate_duration(s, TRUE, ramp_V_per_s=2000.0) == pytest.approx(
        3 * per_point + 2 * 2150 / 2000
    )
    adaptive = SweepSettings(2150, 150, 1, 500, mode="adaptive")
    assert (
        estimate_duration(adaptive, TRUE)
        < estimate_duration(SweepSettings(2150, 150, 1, 500, points=500), TRUE) / 5
    )


def test_adaptive_plan_over_a_range_just_beside_the_prediction() -> None:
    # the range lies inside the coarse pass's guard band but outside the model cluster
    # (no search beyond it: test_sweep_search.py has the search)
    s = SweepSettings(2150, 150, 322.0, 336.0, mode="adaptive", search_span_hz=0.0)
    points = run(adaptive_plan(s, Resonator(241.7, 10.0)))
    assert len(points) >= 12
    assert all(322.0 <= p.frequency_Hz <= 336.0 for p in points)
