"""The stability grid's reference: which kind at which cell (harmonic balance's Floquet
analysis decides), and what a folded cell's reference carries."""

from __future__ import annotations

import math
from types import SimpleNamespace

import pytest

from labrig.models import comparison
from labrig.models.comparison import REFERENCE_KINDS, Reference, grid_reference
from labrig.models.errors import NoConvergenceError, StretchLimitError
from labrig.models.methods import OperatingPoint
from labrig.models.orbit_vertex import OrbitVertex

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
             "vertex": OrbitVertex(254.505, "7 orbits", 7, 1.5)}

    def find_peak(model, dc, ac, damping, settings=None):
        seen.append("hb")
        if isinstance(state["peak"], Exception):
            raise state["peak"]
        return state["peak"]

    def from_rest(params_, op, settings=comparison.GRID_REFERENCE_SETTINGS, model=None):
        seen.append("from-rest")
        return Reference(op.dc_V, op.ac_V, op.damping, 250.0, 1.0, "ok", "", settings)

    def branch_peak(model, dc, ac, damping, **kw):
        seen.append("branch")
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
