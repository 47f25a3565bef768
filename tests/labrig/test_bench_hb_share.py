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


def _fake_cell(model_name: str, dc_V: float, ac_V: float, damping: float
               ) -> tuple[BenchResult, str, bool | None, float]:
    if ac_V > 1000:  # beyond the film: listed, not counted
        return BenchResult(f"{dc_V:g}+{ac_V:g} beyond", 1.0, "s"), "beyond", None, math.nan
    ok = dc_V != 10000.0
    return (BenchResult(f"{dc_V:g}+{ac_V:g}", 0.01 if ok else 0.2, "Hz", "t", ok), "inside",
            ok, 100.0 + dc_V / 1000)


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
    row, where, ok, ratio = hb_grid.share_cell("cubic", 20000.0, 400.0, 0.05)
    assert (where, ok) == ("beyond", None) and math.isnan(ratio)
    assert "breakdown field" in row.name and "not counted" in row.name


def test_a_table_queues_the_next_tables_cells_in_one_pool(monkeypatch) -> None:
    """Wiring only (stand-in cells): the first table leaves the second's 40 cells queued in
    the pool it keeps; the last table closes it."""
    monkeypatch.setattr(hb_grid, "share_cell", _fake_cell)
    monkeypatch.setattr(hb_grid, "_warm_worker", lambda: None)
    first = hb_grid.share_table("full", 0.02, progress=None, processes=2)
    assert len(first) == len(hb_grid.unipolar_cells()) + 3
    assert hb_grid._shared is not None
    assert {k[:2] for k in hb_grid._shared.futures} == {("full", 0.02), ("full", 0.05)}
    assert len(hb_grid._shared.futures) == 2 * len(hb_grid.unipolar_cells())
    second = hb_grid.share_table("full", 0.05, progress=None, processes=2)
    assert [r.value for r in second[:-3]] == [r.value for r in first[:-3]]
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
    row, got, ok, _ = hb_grid.share_cell("cubic", 7500.0, 800.0, 0.02)
    assert got == where and ok is (None if where == "beyond" else False)
    assert status in row.name


def test_the_benchmarks_figures_are_the_misses_the_share_and_the_ratio(monkeypatch) -> None:
    """Wiring only (stand-in cells): every row to the details, the misses and the summary
    to the page."""
    from labrig import benchmarking

    monkeypatch.setattr(hb_grid, "share_cell", _fake_cell)
    monkeypatch.setattr(hb_grid, "_warm_worker", lambda: None)
    monkeypatch.setattr(hb_grid, "share_table", lambda m, d: _TABLE)
    benchmarking._details.clear()
    figures = hb_grid.share_figures("full", 0.02)
    assert [f.name for f in figures] == ["10000+400", "share", "median (worst cell 105.0x)"]
    assert len(benchmarking._details["cells"]) == 3


_TABLE = [BenchResult("5000+400", 0.01, "Hz", "t", True),
          BenchResult("10000+400", 0.2, "Hz", "t", False),
          BenchResult("5000+2000 beyond", 1.0, "s"),
          BenchResult("share", 50.0, "%", ">= 90 %", False),
          BenchResult("median", 107.5, "x", ">= 100x", True),
          BenchResult("worst", 105.0, "x", ">= 100x", True)]
