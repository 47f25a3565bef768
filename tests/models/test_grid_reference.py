"""The stability grid's reference: which kind at which cell (harmonic balance's Floquet
analysis decides), and what a folded cell's reference carries."""

from __future__ import annotations

import math
from types import SimpleNamespace

import pytest

from labrig.models import comparison
from labrig.models.comparison import REFERENCE_KINDS, Reference, grid_reference
from labrig.models.errors import NoConvergenceError, StretchLimitError
from labrig.models.frequency_sweep import JUMP_WARNING
from labrig.models.methods import OperatingPoint
from labrig.models.orbit_vertex import OrbitVertex
from labrig.models.statics import film_stretch_limit

OP = OperatingPoint(dc_V=2500.0, ac_V=800.0, damping=0.02)


def _peak(folds: tuple[float, ...], warnings: tuple[str, ...] = ()) -> SimpleNamespace:
    curve = SimpleNamespace(folds_hz=folds, warnings=warnings)
    return SimpleNamespace(freq_hz=254.5, amplitude=0.1, curve=curve)


def _branch(jumped: bool) -> SimpleNamespace:
    return SimpleNamespace(freq_hz=254.51, resolution_hz=0.01, direction="up", jumped=jumped,
                           jump_to_hz=254.52 if jumped else None, steps=40, unsettled=0,
                           max_stretch=1.5)


@pytest.fixture
def calls(monkeypatch, li2021):
    """Wiring only: harmonic balance, the branch sweep, the orbits and the sweep from rest
    replaced by stand-ins that record what was asked."""
    seen: list[str] = []
    state = {"peak": _peak((251.48, 254.83)), "branch": _branch(True),
             "vertex": OrbitVertex(254.505, "7 orbits", 7, 1.5), "rest_reason": "",
             "stop_stretch": None}

    def find_peak(model, dc, ac, damping, settings=None):
        seen.append("hb")
        if isinstance(state["peak"], Exception):
            raise state["peak"]
        return state["peak"]

    def from_rest(params_, op, settings=comparison.GRID_REFERENCE_SETTINGS, model=None):
        seen.append("from-rest")
        return Reference(op.dc_V, op.ac_V, op.damping, 250.0, 1.0, "ok", state["rest_reason"],
                         settings)

    def branch_peak(model, dc, ac, damping, **kw):
        seen.append("branch")
        state["stop_stretch"] = kw.get("stop_stretch")
        if isinstance(state["branch"], Exception):
            raise state["branch"]
        return state["branch"]

    def orbit_vertex(model, dc, ac, damping, peak):
        seen.append("orbits")
        return state["vertex"]

    monkeypatch.setattr(comparison, "find_peak", find_peak)
    monkeypatch.setattr(comparison, "reference", from_rest)
    monkeypatch.setattr("labrig.models.hysteresis.branch_peak", branch_peak)
    monkeypatch.setattr("labrig.models.orbit_vertex.orbit_vertex", orbit_vertex)
    return SimpleNamespace(seen=seen, state=state, params=li2021)


def test_a_single_valued_cell_takes_the_sweep_from_rest(calls) -> None:
    calls.state["peak"] = _peak(())
    ref = grid_reference(calls.params, OP)
    assert (ref.kind, ref.frequency_Hz, calls.seen) == ("from-rest", 250.0, ["hb", "from-rest"])


def test_a_folded_cell_with_a_vertex_takes_the_orbits_vertex_and_no_branch_sweep(calls) -> None:
    ref = grid_reference(calls.params, OP)
    assert (ref.kind, ref.frequency_Hz, ref.status) == ("orbit-vertex", 254.505, "ok")
    assert calls.seen == ["hb", "orbits"]
    assert "251.48, 254.83" in ref.reason and "7 orbits" in ref.reason


def test_a_folded_cell_peaking_at_its_fold_takes_the_branch_peak(calls) -> None:
    """No vertex (the branch ends at its largest amplitude): the stepped sweep's peak."""
    calls.state["vertex"] = OrbitVertex(None, "a peak at a fold", 2, 1.5)
    ref = grid_reference(calls.params, OP)
    assert (ref.kind, ref.frequency_Hz) == ("branch-peak", 254.51)
    assert calls.seen == ["hb", "orbits", "branch"]
    assert "jump to 254.520 Hz" in ref.reason and "a peak at a fold" in ref.reason


def test_where_harmonic_balance_fails_the_branch_peak_decides(calls) -> None:
    calls.state["peak"] = NoConvergenceError("continuation stopped")
    ref = grid_reference(calls.params, OP)
    assert (ref.kind, calls.seen) == ("branch-peak", ["hb", "branch"])
    assert "did not answer (no-convergence)" in ref.reason


def test_beyond_the_film_the_sweep_from_rest_says_so(calls) -> None:
    calls.state["peak"] = StretchLimitError("no peak below the film's stretch limit")
    assert grid_reference(calls.params, OP).kind == "from-rest"
    calls.state["peak"] = _peak((300.0,), ("not physical: the orbit passes the film's limit",))
    assert grid_reference(calls.params, OP).kind == "from-rest"


def test_a_reference_past_the_films_limit_is_not_physical(calls) -> None:
    """The reference orbit's largest stretch against the film's limit (decision 0024)."""
    calls.state["vertex"] = OrbitVertex(254.505, "7 orbits", 7, 50.0)
    assert grid_reference(calls.params, OP).status == "not-physical"
    calls.state["vertex"] = OrbitVertex(None, "a peak at a fold", 2, 1.5)
    calls.state["branch"] = SimpleNamespace(**{**vars(_branch(True)), "max_stretch": 50.0})
    ref = grid_reference(calls.params, OP)
    assert ref.status == "not-physical" and ref.kind == "branch-peak"
    assert math.isfinite(ref.frequency_Hz)


def test_reference_kinds_are_the_three_the_csv_names() -> None:
    assert REFERENCE_KINDS == ("from-rest", "branch-peak", "orbit-vertex")


JUMPED = JUMP_WARNING + ": located only to ±0.0043 Hz"


def test_past_the_film_a_jump_from_rest_is_decided_by_the_branch_sweep(calls) -> None:
    """HB's curve passes the film's limit and the sweep from rest's peak is a jump (a
    basin's edge, 7.5 kV + 2 kV): the branch sweep, stopped at the film's stretch limit,
    says the cell is beyond the film."""
    calls.state["peak"] = StretchLimitError("no peak below the film's stretch limit")
    calls.state["rest_reason"] = JUMPED
    calls.state["branch"] = StretchLimitError("the up sweep's orbit at 476 Hz reaches 7.84")
    ref = grid_reference(calls.params, OP)
    assert calls.seen == ["hb", "from-rest", "branch"]
    assert calls.state["stop_stretch"] == pytest.approx(film_stretch_limit(calls.params))
    assert (ref.status, ref.kind, ref.frequency_Hz) == ("not-physical", "branch-peak", None)
    assert "at 476 Hz" in ref.reason and "250.0000 Hz is a jump" in ref.reason


def test_past_the_film_a_branch_that_turns_over_first_gives_its_peak(calls) -> None:
    calls.state["peak"] = StretchLimitError("no peak below the film's stretch limit")
    calls.state["rest_reason"] = JUMPED
    ref = grid_reference(calls.params, OP)
    assert (ref.status, ref.kind, ref.frequency_Hz) == ("ok", "branch-peak", 254.51)


def test_past_the_film_a_failed_branch_sweep_is_no_reference_not_the_jump(calls) -> None:
    calls.state["peak"] = StretchLimitError("no peak below the film's stretch limit")
    calls.state["rest_reason"] = JUMPED
    calls.state["branch"] = NoConvergenceError("no peak between 155 and 774 Hz")
    ref = grid_reference(calls.params, OP)
    assert ref.frequency_Hz is None and ref.status == "no-convergence"
    assert calls.seen == ["hb", "from-rest", "branch"]


def test_a_not_physical_reference_without_a_frequency_makes_the_row_not_physical() -> None:
    from labrig.models.comparison import Answer, row_of

    ref = Reference(7500.0, 2000.0, 0.02, None, 1.0, "not-physical", "the film tears",
                    comparison.GRID_REFERENCE_SETTINGS, "branch-peak")
    ans = Answer("ode-sweep", "full", 7500.0, 2000.0, 0.02, 306.06, 20.0, "ok", "")
    row = row_of(ans, ref)
    assert (row.status, row.error_Hz) == ("not-physical", None)
    assert "the film tears" in row.reason


def test_the_sweep_from_rest_keeps_its_jump_warning_in_the_reason(monkeypatch, li2021) -> None:
    """Wiring only: the warning that its peak is a jump reaches the reference's reason,
    where the stability grid's reference reads it."""
    found = SimpleNamespace(freq_hz=306.06, warnings=(JUMPED, "another note"))
    monkeypatch.setattr(comparison, "find_resonance", lambda *a, **k: found)
    ref = comparison.reference(li2021, OP)
    assert (ref.status, ref.frequency_Hz, ref.reason) == ("ok", 306.06, JUMPED)
