"""Scene choice: cheapest method within budget, from measured errors and costs."""

from __future__ import annotations

import pytest

from labrig.models import ModelError, load_actuator
from labrig.models.comparison import CompareSettings, MethodRow, measure, measure_steps
from labrig.models.frequency_sweep import SweepSettings
from labrig.models.methods import OperatingPoint
from labrig.models.scenes import SCENES, choose, nearest_rows

OP = OperatingPoint(dc_V=2150.0, ac_V=150.0, damping=0.02)
#: A reduced comparison (same code path): a looser reference, no ODE sweep under test.
REDUCED = CompareSettings(
    reference=SweepSettings(rtol=1e-9, atol=1e-11, amplitude_rtol=1e-5, freq_tol_hz=0.02),
    methods=("small-signal", "elm-paper", "elm", "harmonic-balance"),
    static_repeats=3,
)


#: What `measure` reported through its progress callback while making the rows.
STEPS: list[str] = []


@pytest.fixture(scope="module")
def rows() -> list[MethodRow]:
    return measure(load_actuator(), OP, REDUCED, on_step=STEPS.append)[1]


def test_measure_reports_each_step_for_a_progress_bar(rows) -> None:
    assert len(STEPS) == measure_steps(REDUCED) == 1 + len(rows)
    assert STEPS[0] == "reference"
    assert STEPS[1:] == [f"{r.method}/{r.model}" for r in rows]


def test_live_overlay_at_2150_V_picks_a_sub_millisecond_method(rows):
    """The choice, on this machine's measured costs (benchmarks/models_dynamics.py has the
    speed itself): the fastest row within both budgets, else none within budget; and,
    independent of the machine, a method accurate enough for the overlay exists at 2150 V
    (the full model's small-signal frequency, well inside 1 Hz)."""
    scene = SCENES["live-overlay"]
    choice = choose("live-overlay", OP, rows)
    fits = [r for r in rows if r.status == "ok" and r.error_Hz is not None
            and abs(r.error_Hz) <= scene.error_budget_Hz and r.elapsed_s <= scene.time_budget_s]
    assert choice.within_budget == bool(fits)
    if fits:
        best = min(fits, key=lambda r: r.elapsed_s)
        assert (choice.method, choice.model) == (best.method, best.model)
        assert "cheapest" in choice.reason and "2150 V DC" in choice.reason
    small = next(r for r in rows if (r.method, r.model) == ("small-signal", "full"))
    assert abs(small.error_Hz) <= scene.error_budget_Hz


def test_offline_analysis_picks_a_method_within_0p05_hz(rows):
    choice = choose("offline-analysis", OP, rows)
    assert choice.within_budget
    assert choice.estimated_error_Hz is not None and abs(choice.estimated_error_Hz) <= 0.05
    # The cheaper methods were rejected for their error, and the choice says so.
    assert "rejected" in choice.reason
    assert choice.as_dict()["method"] == choice.method


def test_outside_valid_range_and_failures_are_never_picked():
    def row(method: str, err: float | None, t: float, status: str = "ok") -> MethodRow:
        return MethodRow(method, "cubic", 20000.0, 0.0, 0.02, None if err is None else 1.0,
                         1.0, err, t, status)

    measured = [row("small-signal", 0.01, 1e-5, "outside-valid-range"),
                row("elm-paper", None, 1e-6, "linearisation-invalid"),
                row("elm", 0.02, 2e-4)]
    choice = choose("safety-limits", OperatingPoint(20000.0, 0.0, 0.02), measured)
    assert choice.method == "elm"
    verdicts = {c.method: c.verdict for c in choice.candidates}
    assert verdicts["small-signal"] == "outside the model's valid range"
    assert "linearisation-invalid" in verdicts["elm-paper"]


def test_no_fit_is_said_plainly_and_nearest_point_is_used():
    measured = [MethodRow("small-signal", "full", 5000.0, 500.0, 0.02, 250.0, 255.0, -5.0, 1e-4,
                          "ok"),
                MethodRow("small-signal", "full", 1150.0, 150.0, 0.02, 242.0, 242.1, -0.1, 1e-4,
                          "ok")]
    choice = choose("offline-analysis", OperatingPoint(4800.0, 450.0, 0.02), measured)
    assert not choice.within_budget and choice.measured_at == (5000.0, 500.0, 0.02)
    assert "no method meets both budgets" in choice.reason
    assert len(nearest_rows(measured, OperatingPoint(1000.0, 150.0, 0.02))) == 1
    with pytest.raises(ModelError, match="unknown scene"):
        choose("nowhere", OP, measured)


def test_rows_at_the_nearest_measured_damping_decide():
    """At the bench's ζ_d = 0.05 a method measured there counts, not the 0.02 rows nearer
    in voltage; with no exact match the nearest damping is used, and the reason says so."""
    def row(method: str, dc: float, damping: float, err: float, t: float) -> MethodRow:
        return MethodRow(method, "full", dc, 150.0, damping, 242.0 + err, 242.0, err, t, "ok")

    measured = [row("small-signal", 2150.0, 0.02, -0.2, 1e-4),
                row("harmonic-balance", 2150.0, 0.02, -0.02, 0.02),
                row("small-signal", 1150.0, 0.05, -2.0, 1e-4),
                row("harmonic-balance", 1150.0, 0.05, -0.005, 0.02),
                row("small-signal", 1150.0, 0.1, -2.4, 1e-4)]
    sweep = choose("sweep-planning", OperatingPoint(2150.0, 150.0, 0.05), measured)
    assert sweep.measured_at == (1150.0, 150.0, 0.05)
    assert sweep.method == "harmonic-balance"  # small-signal misses by 2 Hz at this damping
    near = choose("sweep-planning", OperatingPoint(1150.0, 150.0, 0.06), measured)
    assert near.measured_at[2] == 0.05 and "damping 0.06" in near.reason
    assert {r.damping for r in nearest_rows(measured, OperatingPoint(2150.0, 150.0, 0.2))} == {0.1}
