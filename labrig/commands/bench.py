"""`labrig bench`: run the benchmarks in benchmarks/, print a table, write the results.

Every benchmark's figures go to `<results>/<module>.json` (labrig/benchmark_results.py);
the exit code is 1 when a target was missed, so CI fails on it. `--report` makes
docs/performance.md and a page per benchmark in docs/performance/ from the results files,
and copies their charts into docs/images/.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from labrig.benchmark_results import default_results_directory, load_all, record, revision
from labrig.benchmarking import BenchResult, default_directory, discover, is_quick, run
from labrig.cli_support import EXIT_BAD_INPUT, print_json, say_error

#: The exit code of a run in which a target was missed.
EXIT_TARGET_MISSED = 1


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("bench", help="run the performance benchmarks (benchmarks/)")
    p.add_argument(
        "--only", default="", metavar="TEXT", help="run only benchmarks whose name contains TEXT"
    )
    p.add_argument("--quick", action="store_true",
                   help="run only the quick set (seconds each, with targets; what CI runs)")
    p.add_argument("--dir", type=Path, default=None, metavar="DIR",
                   help="the benchmark folder to run (default: benchmarks/)")
    p.add_argument("--results", type=Path, default=None, metavar="DIR",
                   help="where the results files and charts go "
                        "(default: <benchmark folder>/results)")
    p.add_argument("--report", action="store_true",
                   help="run nothing: make docs/performance.md and docs/performance/*.md from "
                        "the results files and copy their charts into docs/images/")
    p.add_argument("--docs", type=Path, default=None, metavar="DIR",
                   help="the docs folder --report writes into (default: docs/ of the checkout)")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(handler=run_bench)


def run_bench(args: argparse.Namespace) -> int:
    directory = args.dir or default_directory()
    if not directory.is_dir():
        where = "" if args.dir else (
            "; the benchmarks ship with a labrig checkout, not with the installed wheel: "
            "give --dir CHECKOUT/benchmarks")
        say_error(args, f"benchmark folder {directory} not found{where}")
        return EXIT_BAD_INPUT
    results_dir = args.results or default_results_directory(directory)
    if args.report:
        return _report(directory, results_dir, args.docs or directory.parent / "docs")
    benches = [(n, f) for n, f in discover(directory)
               if args.only in n and (not args.quick or is_quick(f))]
    if not benches:
        which = "quick " if args.quick else ""
        say_error(args, f"no {which}benchmark matches {args.only!r} in {directory}")
        return EXIT_BAD_INPUT
    print(f"running {len(benches)} benchmark(s) from {directory} ...", file=sys.stderr)
    walls: list[float] = []
    rev = revision(directory.parent)

    def done(i: int, n: int, name: str, wall_s: float) -> None:
        walls.append(wall_s)
        left = "" if i == n else f"; ~{sum(walls) / i * (n - i):.0f} s left at the mean so far"
        print(f"[{i}/{n}] {name}: {wall_s:.1f} s{left}", file=sys.stderr, flush=True)

    def save(name: str, got: list[BenchResult], details: dict[str, object], wall_s: float) -> None:
        record(results_dir, name, got, details, wall_s, rev)

    results = run(benches, on_done=done, on_result=save, output=results_dir / "images")
    missed = [r for r in results if r.ok is False]
    if args.json:
        print_json([r.__dict__ | {"verdict": r.verdict} for r in results])
    else:
        name_w = max(len(r.name) for r in results)
        print(f"{'benchmark':<{name_w}}  {'figure':>12}  {'unit':<8}  {'target':<18}  verdict")
        for r in results:
            print(f"{r.name:<{name_w}}  {r.value:>12.4g}  {r.unit:<8}  {r.target:<18}  {r.verdict}")
    print(f"results in {results_dir}", file=sys.stderr)
    if missed:
        print(f"labrig bench: error: {len(missed)} target(s) missed: " + "; ".join(
            f"{r.name} = {r.value:.4g} {r.unit} (target {r.target})" for r in missed),
            file=sys.stderr)
        return EXIT_TARGET_MISSED
    return 0


def _report(directory: Path, results_dir: Path, docs: Path) -> int:
    from labrig.reports.performance import copy_images, render, write_pages

    if not results_dir.is_dir():
        print(f"labrig bench: error: results folder {results_dir} not found (run labrig bench "
              "first)", file=sys.stderr)
        return EXIT_BAD_INPUT
    try:
        results = load_all(results_dir)
    except ValueError as exc:  # json.JSONDecodeError too
        print(f"labrig bench: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    written = write_pages(render(results, directory), docs)
    copied = copy_images(results_dir, docs / "images")
    print(f"wrote {docs / 'performance.md'} and {len(written) - 1} benchmark page(s) from "
          f"{len(results)} results file(s); copied {len(copied)} chart(s) into "
          f"{docs / 'images'}", file=sys.stderr)
    return 0
