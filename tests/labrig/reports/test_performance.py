"""docs/performance.md is the benchmark results files, rendered: the page in the checkout
must equal `render` of benchmarks/results/*.json, so a figure typed into the page, or a
results file committed without `labrig bench --report`, fails here."""

from __future__ import annotations

import copy
import re
from pathlib import Path

from labrig.benchmark_results import load_all
from labrig.reports.performance import render

ROOT = Path(__file__).resolve().parents[3]
BENCHMARKS = ROOT / "benchmarks"
PAGE = ROOT / "docs" / "performance.md"


def test_the_page_is_the_results_files() -> None:
    results = load_all(BENCHMARKS / "results")
    assert results, "no results files in benchmarks/results"
    expected = render(results, BENCHMARKS)
    assert PAGE.read_text(encoding="utf-8") == expected, (
        "docs/performance.md differs from benchmarks/results/*.json: run `labrig bench "
        "--report` (and commit the results files the page was made from)"
    )


def test_every_figure_of_the_results_is_on_the_page_with_its_verdict() -> None:
    """Independent of `render`'s layout: each figure's name, target and verdict appear on
    one table row of the page, with the revision it was measured at."""
    rows = [line for line in PAGE.read_text(encoding="utf-8").splitlines()
            if line.startswith("| ")]
    for data in load_all(BENCHMARKS / "results").values():
        for run in data["functions"].values():
            for figure in run["figures"]:
                name = figure["name"].replace("|", "\\|")
                hits = [r for r in rows if r.startswith(f"| {name} |") and run["revision"] in r]
                assert hits, f"{figure['name']} is not on the page"
                cells = [c.strip() for c in re.split(r"(?<!\\)\|", hits[0])]
                assert cells[4] == (figure["verdict"] or "–")


def test_a_changed_figure_changes_the_page() -> None:
    """Wiring only: `render` carries a value through (what the first test relies on)."""
    results = load_all(BENCHMARKS / "results")
    changed = copy.deepcopy(results)
    run = next(iter(next(iter(changed.values()))["functions"].values()))
    run["figures"][0]["value"] = 4321.0
    assert render(changed, BENCHMARKS) != render(results, BENCHMARKS)
    assert "| 4321 " in render(changed, BENCHMARKS)


def test_the_page_stays_short() -> None:
    """300 lines, and 20 for the harmonic-balance share's section (its four tables' share
    and speed ratio each; every cell's row is in the results file's details instead)."""
    assert len(PAGE.read_text(encoding="utf-8").splitlines()) <= 320
