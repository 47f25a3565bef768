"""The engine's data-driven settling: a point is measured only once the response has settled.

The plan's settle time is a floor; after it the engine keeps reading windows until two
successive lock-in amplitudes agree (`converge_tol`). These tests put a slow transient on
the virtual bench (high Q, creep frozen so that the resonance holds still) and hold the
measured amplitude to the plant's steady state.
"""

from __future__ import annotations

import dataclasses
import math

import pytest

from labrig.bench.config import BenchConfig
from labrig.bench.instruments import Bench, open_bench
from labrig.measure.engine import RunEngine
from labrig.measure.sweep import Plan, PointRequest
from labrig.models import small_signal
from labrig.session.records import Event, Point, Record, SessionStart

DAMPING = 0.002  # Q = 250: the ring-up takes τ = 1/(ζ·ω_r) ≈ 0.33 s at 242 Hz
WINDOW_S = 0.1  # the lock-in window the check compares (min_integrate_s)
TOL = 0.01


@pytest.fixture
def high_q_bench(sim_config: BenchConfig) -> Bench:
    plant = dataclasses.replace(sim_config.plant, damping_ratio=DAMPING, dashpot_creep=False)
    bench = open_bench(dataclasses.replace(sim_config, plant=plant))
    yield bench
    bench.close()


def _request(freq_hz: float, settle_s: float) -> PointRequest:
    return PointRequest(
        freq_hz=freq_hz,
        dc_V=2150.0,
        ac_V=1.0,
        settle_s=settle_s,
        max_settle_s=8.0,
        converge_tol=TOL,
        min_integrate_s=WINDOW_S,
        max_integrate_s=0.2,
        target_rel_stderr=0.02,
    )


def _run(bench: Bench, plan: Plan) -> tuple[list[Point], list[Record]]:
    records: list[Record] = []
    engine = RunEngine(bench, [records.append])
    start = SessionStart("sim", bench.sample_rate_Hz, "", planned_points=2, estimated_s=0.0)
    result = engine.run(plan, start)
    assert result.exit_status == "success", result.reason
    return result.points, records


def test_a_point_is_measured_only_after_the_ring_up_has_settled(high_q_bench: Bench) -> None:
    """Guards: the data-driven settling check (bypassing it must fail this test).

    The drive starts at the resonance with no settle time of its own: only the check can
    wait out the ring-up. Oracle: the plant's steady state, the same point measured after a
    settle of 15 τ (τ from the plant's configured damping), and the analytic bound on what
    a converged check leaves of an e^{−t/τ} transient: successive windows Δ apart differ by
    the fraction (1 − e^{−Δ/τ}) of it, so agreement within `TOL` leaves at most
    TOL / (1 − e^{−Δ/τ}) ≈ 3.9 %. A point taken without the check is 25-30 % low."""
    bench = high_q_bench
    f_r = small_signal(bench.model, 2150.0).frequency_hz
    tau_s = 1.0 / (DAMPING * 2 * math.pi * f_r)

    def plan() -> Plan:
        yield _request(f_r, settle_s=0.0)  # right after the DC ramp: ringing up
        yield _request(f_r, settle_s=15 * tau_s)  # the steady state

    (first, steady), records = _run(bench, plan())
    bound = TOL / (1.0 - math.exp(-WINDOW_S / tau_s))
    assert first.amplitude_m == pytest.approx(steady.amplitude_m, rel=bound + 0.005)
    assert not any(isinstance(r, Event) and r.kind == "warning" for r in records)


def test_wiring_a_steady_response_costs_one_window_of_settling(high_q_bench: Bench) -> None:
    """Guards the other side of the check: once the response is steady, the first two
    windows agree and the point is integrated after one window. The expected value is the
    engine's own rule (one window), so this proves wiring only."""
    bench = high_q_bench
    f_r = small_signal(bench.model, 2150.0).frequency_hz
    tau_s = 1.0 / (DAMPING * 2 * math.pi * f_r)

    def plan() -> Plan:
        yield _request(f_r, settle_s=15 * tau_s)
        yield _request(f_r, settle_s=0.0)  # the same drive again: nothing to settle

    (_, again), _ = _run(bench, plan())
    assert again.settle_s == pytest.approx(WINDOW_S)
