"""docs/performance.md and docs/performance/*.md, made from the benchmark results files
(`labrig bench --report`).

docs/performance.md lists every missed target and one line per benchmark module (its
`SUMMARY`, or its docstring's first line; how many figures, met, missed); each module's
own page has how to rerun it and one row per figure with its value, target, verdict, and
the revision, date and machine it was measured on. One page for all of them grew past
what a reader scrolls (300 lines, with about twenty benchmarks). Nothing on the pages is
typed by hand, so a test can hold them to the files (tests/labrig/reports/
test_performance.py): each page must equal `render` of them.
"""

from __future__ import annotations

import ast
import shutil
import textwrap
from pathlib import Path
from typing import Any

#: the folder, under docs/, of the per-benchmark pages
PAGES = "performance"

HEADER = """\
# Performance

Today's figures, made by `labrig bench --report` from `benchmarks/results/*.json` (each
benchmark's latest run: its figures, targets, verdicts, and the revision, date and machine
it was measured on). This page lists every missed target and one line per benchmark; each
benchmark's whole table is on its own page in `docs/performance/`. Do not edit these pages
by hand: a test fails when they differ from those files. How the figures came to be, and
what was tried on the way, is in `docs/investigations/` (dated, never edited after) and the
decisions in `docs/decisions/`.

- `labrig bench --quick`: the figures with targets that cost seconds (CI runs them and fails
  on a missed target); `labrig bench --only NAME`: one benchmark; `labrig bench`: all of
  them (hours). Every run writes `benchmarks/results/<benchmark>.json`; its charts go to
  `benchmarks/results/images/`.
- `labrig bench --report`: these pages from the results files, and the charts copied into
  `docs/images/`.
- Timings are from a shared 2-core machine: claims are ratios measured within one run, and
  the load average at the start of each run is in the machine column.
"""


def machine_label(m: dict[str, Any]) -> str:
    """Short: "2 cores, load 5.3"."""
    load = m.get("load_average_1min")
    return f"{m.get('cores')} cores" + ("" if load is None else f", load {load:g}")


def module_summary(path: Path) -> str:
    """A benchmark module's `SUMMARY` string, else its docstring's first line."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    for node in tree.body:
        if (
            isinstance(node, ast.Assign)
            and any(isinstance(t, ast.Name) and t.id == "SUMMARY" for t in node.targets)
            and isinstance(node.value, ast.Constant)
            and isinstance(node.value.value, str)
        ):
            return " ".join(node.value.value.split())
    doc = ast.get_docstring(tree) or ""
    return doc.strip().split("\n", 1)[0]


def bench_functions(path: Path) -> list[str]:
    """The `bench_*` functions a benchmark module defines, in order."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    return [n.name for n in tree.body
            if isinstance(n, ast.FunctionDef) and n.name.startswith("bench_")]


def _title(module: str) -> str:
    return module.replace("_", " ")


def _value(figure: dict[str, Any]) -> str:
    value = figure["value"]
    text = "–" if value is None else f"{value:.4g}"
    return f"{text} {figure['unit']}".strip()


def _cell(text: str) -> str:
    return text.replace("|", "\\|")


def render(results: dict[str, dict[str, Any]], benchmarks: Path) -> dict[str, str]:
    """The pages for `results` (`benchmark_results.load_all`), by their path under docs/:
    `performance.md` (every missed target, one line per benchmark, in the order of the
    benchmark files of `benchmarks`, then the modules without results with the command that
    measures them) and `performance/<module>.md` (the module's whole table)."""
    modules = sorted(p.stem for p in benchmarks.glob("*.py") if not p.name.startswith("_"))
    pages: dict[str, str] = {}
    index = ["| benchmark | what it measures | figures | targets met | missed | measured |",
             "|---|---|---|---|---|---|"]
    missed_rows: list[str] = []
    missing = []
    for module in modules:
        data = results.get(module)
        if data is None:
            missing.append(module)
            continue
        summary = module_summary(benchmarks / f"{module}.py")
        link = f"{PAGES}/{module}.md"
        figures = [(run, f) for run in data["functions"].values() for f in run["figures"]]
        met = sum(f["verdict"] == "ok" for _, f in figures)
        missed = [(run, f) for run, f in figures if f["verdict"] == "MISSED"]
        dates = sorted(run["date"][:10] for run in data["functions"].values())
        when = dates[0] if dates[0] == dates[-1] else f"{dates[0]} – {dates[-1]}"
        index.append(f"| [{_title(module)}]({link}) | {_cell(summary)} | {len(figures)} | "
                     f"{met} | {len(missed)} | {when} |")
        missed_rows += [
            f"| [{_title(module)}]({link}) | {_cell(f['name'])} | {_cell(_value(f))} | "
            f"{_cell(f['target'] or '–')} | {run['revision']} ({run['date'][:10]}) |"
            for run, f in missed
        ]
        pages[link] = _module_page(module, data, summary, benchmarks)
    out = [HEADER]
    out.append("## Missed targets\n")
    if missed_rows:
        out += ["| benchmark | figure | value | target | revision |", "|---|---|---|---|---|",
                *missed_rows, ""]
    else:
        out.append("None: every figure with a target meets it.\n")
    out.append("## Benchmarks\n")
    out += [*index, ""]
    if missing:
        out.append("## Not in this table\n")
        out.append(_wrap(
            "These benchmarks were not run for this page (several take an hour or more on "
            "two cores); their last documented figures, with the revision and date they "
            "were measured at, are in `docs/investigations/`. Each command below writes its "
            "results file; `labrig bench --report` then adds it here."
        ) + "\n")
        for module in missing:
            out.append(_wrap(
                f"- {_title(module)}: {module_summary(benchmarks / f'{module}.py')} "
                f"`labrig bench --only {module}`", indent="  "
            ))
        out.append("")
    pages["performance.md"] = "\n".join(out).rstrip("\n") + "\n"
    return pages


def _module_page(module: str, data: dict[str, Any], summary: str, benchmarks: Path) -> str:
    """One benchmark's page: what it measures, how to rerun it, every figure."""
    out = [f"# Performance: {_title(module)} (`benchmarks/{module}.py`)\n",
           _wrap(summary + f" Rerun: `labrig bench --only {module}`. Made by `labrig bench "
                 "--report` from its results file; all benchmarks: "
                 "[the performance page](../performance.md).") + "\n",
           "| figure | value | target | verdict | revision | machine |",
           "|---|---|---|---|---|---|"]
    for run in data["functions"].values():
        when = run["date"][:10]
        where = machine_label(run["machine"])
        for figure in run["figures"]:
            verdict = figure["verdict"] or "–"
            out.append(
                f"| {_cell(figure['name'])} | {_cell(_value(figure))} | "
                f"{_cell(figure['target'] or '–')} | {verdict} | "
                f"{run['revision']} ({when}) | {where} |"
            )
    absent = [f for f in bench_functions(benchmarks / f"{module}.py")
              if f not in data["functions"]]
    if absent:
        out.append("")
        out.append(_wrap("Not run for this page: " + ", ".join(
            f"`{f}` (`labrig bench --only {module}.{f}`)" for f in absent) + "."))
    return "\n".join(out).rstrip("\n") + "\n"


def write_pages(pages: dict[str, str], docs: Path) -> list[Path]:
    """Write `pages` under `docs` (each through a temporary file, so a page is never half
    written) and remove the per-benchmark pages of benchmarks no longer in `pages`."""
    written = []
    for relative, text in pages.items():
        path = docs / relative
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(".md.part")
        tmp.write_text(text, encoding="utf-8")
        tmp.replace(path)
        written.append(path)
    folder = docs / PAGES
    for stale in sorted(folder.glob("*.md")) if folder.is_dir() else []:
        if f"{PAGES}/{stale.name}" not in pages:
            stale.unlink()
    return written


def _wrap(text: str, indent: str = "") -> str:
    return textwrap.fill(text, 92, subsequent_indent=indent, break_on_hyphens=False,
                         break_long_words=False)


def copy_images(results_dir: Path, docs_images: Path) -> list[Path]:
    """Copy the charts of `results_dir/images/` into `docs_images`; the copies."""
    source = results_dir / "images"
    copied = []
    if source.is_dir():
        docs_images.mkdir(parents=True, exist_ok=True)
        for path in sorted(source.glob("*.png")):
            copied.append(Path(shutil.copy2(path, docs_images / path.name)))
    return copied
