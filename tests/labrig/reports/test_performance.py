"""docs/performance.md and docs/performance/*.md are the benchmark results files, rendered:
each page in the checkout must equal `render` of benchmarks/results/*.json, so a figure
typed into a page, or a results file committed without `labrig bench --report`, fails
here."""

from __future__ import annotations

import copy
import re
from pathlib import Path

from labrig.benchmark_results import load_all
from labrig.reports.performance import render

ROOT = Path(__file__).resolve().parents[3]
BENCHMARKS = ROOT / "benchmarks"
DOCS = ROOT / "docs"
PAGE = DOCS / "performance.md"


def _pages() -> list[Path]:
    return [PAGE, *sorted((DOCS / "performance").glob("*.md"))]


def test_the_pages_are_the_results_files() -> None:
    results = load_all(BENCHMARKS / "results")
    assert results, "no results files in benchmarks/results"
    expected = render(results, BENCHMARKS)
    on_disk = {str(p.relative_to(DOCS)): p.read_text(encoding="utf-8") for p in _pages()}
    assert sorted(on_disk) == sorted(expected), "a benchmark page is missing or left over"
    for relative, text in expected.items():
        assert on_disk[relative] == text, (
            f"docs/{relative} differs from benchmarks/results/*.json: run `labrig bench "
            "--report` (and commit the results files the page was made from)"
        )


def test_every_missed_target_is_on_the_first_page() -> None:
    """A reader who opens only docs/performance.md still sees every miss."""
    text = PAGE.read_text(encoding="utf-8")
    for data in load_all(BENCHMARKS / "results").values():
        for run in data["functions"].values():
            for figure in run["figures"]:
                if figure["verdict"] == "MISSED":
                    assert f"| {figure['name'].replace('|', chr(92) + '|')} |" in text


def test_every_figure_of_the_results_is_on_the_page_with_its_verdict() -> None:
    """Independent of `render`'s layout: each figure's name, target and verdict appear on
    one table row of the page, with the revision it was measured at."""
    rows = [line for page in _pages()[1:] for line in page.read_text(encoding="utf-8")
            .splitlines() if line.startswith("| ")]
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
    assert any("| 4321 " in text for text in render(changed, BENCHMARKS).values())


def test_the_pages_stay_short() -> None:
    for page in _pages():
        assert len(page.read_text(encoding="utf-8").splitlines()) <= 300, page.name
