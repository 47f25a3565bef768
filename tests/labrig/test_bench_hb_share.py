"""The harmonic-balance share benchmark's machinery (benchmarks/models_hb_grid.py): what its
cached references are keyed by, that a cached cell is not computed again, and that the
cells run in processes keep the grid's order. No physics is run here: the share itself is
`labrig bench --only hb_grid_share`."""

from __future__ import annotations

import math
import shutil
from pathlib import Path

import pytest

import benchmarks.models_hb_grid as hb_grid
import labrig.models as physics
from labrig.benchmarking import BenchResult
from labrig.models.methods import OperatingPoint
from labrig.result_cache import ResultCache


def test_a_cache_with_its_own_code_fingerprint_keys_by_it(tmp_path) -> None:
    inputs = {"op": OperatingPoint(dc_V=5000.0, ac_V=400.0)}
    ResultCache(tmp_path, code="physics but HB, revision A").put("k", inputs, {"f": 1.0})
    assert ResultCache(tmp_path, code="physics but HB, revision A").get("k", inputs) == {"f": 1.0}
    assert ResultCache(tmp_path, code="physics but HB, revision B").get("k", inputs) is None
    assert ResultCache(tmp_path).get("k", inputs) is None  # the whole package's fingerprint


def test_the_reference_fingerprint_ignores_harmonic_balance_only(tmp_path) -> None:
    source = Path(physics.__file__).resolve().parent
    copy = tmp_path / "models"
    shutil.copytree(source, copy, ignore=shutil.ignore_patterns("__pycache__"))
    base = hb_grid.reference_code_fingerprint(copy)
    assert base == hb_grid.reference_code_fingerprint(source)
    for name in ("harmonic_balance.py", "hb_compiled.py"):
        with (copy / name).open("a", encoding="utf-8") as fh:
            fh.write("\n# a faster harmonic balance\n")
    assert hb_grid.reference_code_fingerprint(copy) == base
    with (copy / "hysteresis.py").open("a", encoding="utf-8") as fh:
        fh.write("\n# another branch sweep\n")
    assert hb_grid.reference_code_fingerprint(copy) != base


def _fake_reference(model_name: str, op: OperatingPoint) -> dict[str, object]:
    _fake_reference.calls += 1  # type: ignore[attr-defined]
    return {"reference": {"dc_V": op.dc_V, "ac_V": op.ac_V, "damping": op.damping,
                          "frequency_Hz": 250.0 + op.ac_V / 1000, "elapsed_s": 3.0,
                          "status": "ok", "reason": "", "kind": "from-rest"},
            "load": 1.0, "revision": "abc", "date": "2026-12-25T00:00:00Z"}


def test_a_cached_cell_reference_is_not_computed_again(monkeypatch, tmp_path) -> None:
    """Wiring only: the reference here is a stand-in, so this proves the cache's use."""
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    monkeypatch.setattr(hb_grid, "share_reference", _fake_reference)
    _fake_reference.calls = 0  # type: ignore[attr-defined]
    op = OperatingPoint(dc_V=5000.0, ac_V=400.0, damping=0.05)
    ref, origin = hb_grid.cached_share_reference("cubic", op)
    assert (ref.frequency_Hz, origin) == (250.4, "computed at abc, load 1.0")
    again, origin = hb_grid.cached_share_reference("cubic", op)
    assert again == ref and origin.startswith("cached")
    assert _fake_reference.calls == 1  # type: ignore[attr-defined]
    hb_grid.cached_share_reference("full", op)  # another model: another entry
    assert _fake_reference.calls == 2  # type: ignore[attr-defined]
    monkeypatch.setenv("LABRIG_HB_SHARE_CACHE", "off")
    hb_grid.cached_share_reference("cubic", op)
    assert _fake_reference.calls == 3  # type: ignore[attr-defined]


def _fake_cell(model_name: str, dc_V: float, ac_V: float, damping: float) -> hb_grid.ShareCell:
    if ac_V > 1000:  # beyond the film: listed, not counted
        return hb_grid.ShareCell(BenchResult(f"{dc_V:g}+{ac_V:g} beyond", 1.0, "s"), "beyond",
                                 None, math.nan)
    ok = dc_V != 10000.0
    return hb_grid.ShareCell(BenchResult(f"{dc_V:g}+{ac_V:g}", 0.01 if ok else 0.2, "Hz", "t",
                                         ok), "inside", ok, 100.0 + dc_V / 1000,
                             hb_grid.TIMED_BY_SWEEP)


@pytest.mark.parametrize("processes", [1, 2])
def test_the_table_keeps_the_grid_order_and_counts_inside_cells_only(monkeypatch,
                                                                      processes) -> None:
    """Wiring only (stand-in cells): the order, the progress rows and the count."""
    monkeypatch.setattr(hb_grid, "share_cell", _fake_cell)
    monkeypatch.setattr(hb_grid, "_warm_worker", lambda: None)
    cells = ((5000.0, 400.0), (10000.0, 400.0), (5000.0, 2000.0), (20000.0, 800.0))
    seen: list[str] = []
    out = hb_grid.share_table("full", 0.02, cells, lambda r: seen.append(r.name), processes)
    assert [r.name for r in out[:4]] == ["5000+400", "10000+400", "5000+2000 beyond",
                                         "20000+800"]
    assert sorted(s.split("] ", 1)[1] for s in seen) == sorted(r.name for r in out[:4])
    assert {s.split("]", 1)[0] for s in seen} == {"[1/4", "[2/4", "[3/4", "[4/4"}
    share = out[4]
    assert "(2 of 3)" in share.name and share.value == pytest.approx(200 / 3)
    assert share.ok is False
    assert (out[5].value, out[6].value) == (pytest.approx(110.0), pytest.approx(105.0))
    assert "median of 3 of the 3 cells" in out[5].name and "0 by the branch" in out[5].name
    assert (out[7].value, out[7].ok) == (0, True)


def test_a_bad_process_count_is_one_clear_line(monkeypatch) -> None:
    monkeypatch.setenv("LABRIG_BENCH_PROCESSES", "two")
    with pytest.raises(Exception, match=r"LABRIG_BENCH_PROCESSES 'two': a whole number >= 1"):
        hb_grid.share_processes()
    monkeypatch.setenv("LABRIG_BENCH_PROCESSES", "1")
    assert hb_grid.share_processes() == 1


def test_a_cell_whose_equilibrium_breaks_the_film_computes_no_reference(monkeypatch) -> None:
    """20 kV DC: the equilibrium's field (748 MV/m, statics) is past the film's breakdown
    field (200 MV/m), so the cell is beyond the film whatever the reference's frequency."""
    def no_reference(model_name, op):
        raise AssertionError("no reference is needed beyond the film's breakdown field")

    monkeypatch.setattr(hb_grid, "cached_share_reference", no_reference)
    cell = hb_grid.share_cell("cubic", 20000.0, 400.0, 0.05)
    assert (cell.where, cell.ok) == ("beyond", None) and math.isnan(cell.ratio)
    assert "breakdown field" in cell.row.name and "not counted" in cell.row.name


def test_a_table_queues_the_next_tables_cells_in_one_pool(monkeypatch) -> None:
    """Wiring only (stand-in cells): the first table leaves the second's 40 cells queued in
    the pool it keeps; the last table closes it."""
    monkeypatch.setattr(hb_grid, "share_cell", _fake_cell)
    monkeypatch.setattr(hb_grid, "_warm_worker", lambda: None)
    first = hb_grid.share_table("full", 0.02, progress=None, processes=2)
    assert len(first) == len(hb_grid.unipolar_cells()) + hb_grid.SHARE_SUMMARY_ROWS
    assert hb_grid._shared is not None
    assert {k[:2] for k in hb_grid._shared.futures} == {("full", 0.02), ("full", 0.05)}
    assert len(hb_grid._shared.futures) == 2 * len(hb_grid.unipolar_cells())
    second = hb_grid.share_table("full", 0.05, progress=None, processes=2)
    n = hb_grid.SHARE_SUMMARY_ROWS
    assert [r.value for r in second[:-n]] == [r.value for r in first[:-n]]
    hb_grid.share_table("cubic", 0.05, progress=None, processes=2)
    assert hb_grid._shared is None


@pytest.mark.parametrize(("status", "where"), [("stretch-limit", "beyond"),
                                               ("no-convergence", "no reference")])
def test_a_reference_at_the_models_stretch_limit_is_beyond_the_film(monkeypatch, status,
                                                                    where) -> None:
    """Wiring only (a stand-in reference): a reference whose response reaches the model's
    stretch limit is not counted; one that failed otherwise is a miss."""
    from labrig.models.comparison import GRID_REFERENCE_SETTINGS, Reference

    def failed(model_name, op):
        return (Reference(op.dc_V, op.ac_V, op.damping, None, 1.0, status,
                          "the stretch reached 0.004681", GRID_REFERENCE_SETTINGS),
                "computed")

    monkeypatch.setattr(hb_grid, "cached_share_reference", failed)
    cell = hb_grid.share_cell("cubic", 7500.0, 800.0, 0.02)
    assert cell.where == where and cell.ok is (None if where == "beyond" else False)
    assert status in cell.row.name


def test_the_benchmarks_figures_are_the_misses_the_share_and_the_ratio(monkeypatch) -> None:
    """Wiring only (stand-in cells): every row to the details, the misses and the summary
    to the page, the worst cell a figure of its own (its verdict on the page)."""
    from labrig import benchmarking

    monkeypatch.setattr(hb_grid, "share_cell", _fake_cell)
    monkeypatch.setattr(hb_grid, "_warm_worker", lambda: None)
    monkeypatch.setattr(hb_grid, "share_table", lambda m, d: _TABLE)
    benchmarking._details.clear()
    figures = hb_grid.share_figures("full", 0.02)
    assert [f.name for f in figures] == ["10000+400", "share", "median", "worst", "no ratio"]
    assert figures[3].target == ">= 100x" and figures[3].ok is True
    assert len(benchmarking._details["cells"]) == 3


_TABLE = [BenchResult("5000+400", 0.01, "Hz", "t", True),
          BenchResult("10000+400", 0.2, "Hz", "t", False),
          BenchResult("5000+2000 beyond", 1.0, "s"),
          BenchResult("share", 50.0, "%", ">= 90 %", False),
          BenchResult("median", 107.5, "x", ">= 100x", True),
          BenchResult("worst", 105.0, "x", ">= 100x", True),
          BenchResult("no ratio", 0, "cells", "0", True)]


def _cell(ok: bool | None, ratio: float, timed_by: str) -> hb_grid.ShareCell:
    return hb_grid.ShareCell(BenchResult("c", 0.0, "Hz"), "inside" if ok is not None else
                             "beyond", ok, ratio, timed_by)


def test_a_counted_cell_without_a_ratio_is_counted_and_fails_the_worst_cell() -> None:
    """The summary's arithmetic on stand-in cells: the median and worst over the cells
    with a ratio, the branch-timed ones named, the cells without one counted with why; a
    cell beyond the film is neither."""
    table = [_cell(True, 150.0, hb_grid.TIMED_BY_SWEEP),
             _cell(True, 120.0, hb_grid.TIMED_BY_SWEEP),
             _cell(True, 9000.0, hb_grid.TIMED_BY_BRANCH),
             _cell(False, math.nan, "none: harmonic balance failed"),
             _cell(None, math.nan, "")]
    share, median, worst, missing = hb_grid.share_summary("full", 0.02, table)
    assert share.value == pytest.approx(75.0) and "(3 of 4)" in share.name
    assert median.value == pytest.approx(150.0)
    assert "median of 3 of the 4 cells inside the film" in median.name
    assert "2 by the compiled sweep from rest" in median.name
    assert "1 by the branch-following sweep" in median.name
    assert worst.value == pytest.approx(120.0) and worst.ok is False  # one cell untimed
    assert worst.name.endswith("cells with a ratio (c)")  # the slowest cell named
    assert (missing.value, missing.ok) == (1, False)
    assert "harmonic balance failed" in missing.name
    complete = hb_grid.share_summary("full", 0.02, table[:3])
    assert complete[2].ok is True and (complete[3].value, complete[3].ok) == (0, True)


def test_the_ode_sweep_falls_back_to_the_branch_sweep_and_says_so(monkeypatch) -> None:
    """Wiring only (stand-in sweeps): where the compiled sweep from rest raises, the
    branch-following sweep is timed and the text names both; where both raise, no ratio."""
    from labrig.models.errors import NoConvergenceError
    from labrig.models.hysteresis import BranchPeak

    def raises(*args, **kwargs):
        raise NoConvergenceError("the amplitude near 251 Hz did not converge")

    def branch(*args, **kwargs):
        return BranchPeak(253.0, 1.9, "up", True, 0.01, 253.01, 0.9, (), 40, 0)

    monkeypatch.setattr(hb_grid, "find_resonance", raises)
    monkeypatch.setattr(hb_grid, "branch_peak", branch)
    seconds, timed_by, text = hb_grid._timed_ode_sweep(hb_grid._FULL, 5000.0, 400.0, 0.02)
    assert timed_by == hb_grid.TIMED_BY_BRANCH and seconds >= 0.0
    assert "did not converge" in text and "branch-following sweep (branch_peak) 253.0000" in text
    monkeypatch.setattr(hb_grid, "branch_peak", raises)
    seconds, timed_by, text = hb_grid._timed_ode_sweep(hb_grid._FULL, 5000.0, 400.0, 0.02)
    assert math.isnan(seconds) and timed_by.startswith("none: the sweep from rest and the")
    assert "compiled ODE sweep from rest raised" in text and "raised too" in text


@pytest.mark.parametrize(("kind", "status", "frequency", "sort"), [
    ("from-rest", "ok", 244.2, hb_grid.SINGLE_VALUED),
    ("orbit-vertex", "ok", 253.0, hb_grid.FOLDED),
    ("branch-peak", "ok", 480.2, hb_grid.FOLDED),
    ("branch-peak", "not-physical", None, hb_grid.BEYOND),
    ("from-rest", "no-convergence", None, hb_grid.NOT_SORTED),
])
def test_the_convergence_cells_are_sorted_by_the_maps_reference(monkeypatch, kind, status,
                                                                frequency, sort) -> None:
    """Wiring only (a stand-in map reference): the kind decides whether the sweep from rest
    is the oracle (single-valued) or a folded cell's basin edge."""
    from labrig.models.comparison import GRID_REFERENCE_SETTINGS, Reference

    def stand_in(model_name, op):
        assert (model_name, op.damping) == ("full", 0.02)
        return (Reference(op.dc_V, op.ac_V, op.damping, frequency, 1.0, status, "r",
                          GRID_REFERENCE_SETTINGS, kind), "cached")

    monkeypatch.setattr(hb_grid, "cached_share_reference", stand_in)
    got, ref, _ = hb_grid.convergence_sort(5000.0, 400.0)
    assert got == sort and ref is not None and ref.kind == kind


def test_the_convergence_sort_needs_no_reference_outside_the_share(monkeypatch) -> None:
    """Past the film's breakdown field at rest (20 kV, statics), and at Φ_AC > Φ_DC (the
    Φ_DC = 0 column, outside the share's cells), no map reference is asked for."""
    def no_reference(model_name, op):
        raise AssertionError("no map reference is needed here")

    monkeypatch.setattr(hb_grid, "cached_share_reference", no_reference)
    assert hb_grid.convergence_sort(20000.0, 400.0)[:2] == (hb_grid.BEYOND, None)
    assert hb_grid.convergence_sort(0.0, 400.0)[:2] == (hb_grid.NOT_SORTED, None)
