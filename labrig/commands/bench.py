"""`labrig bench`: run every benchmark in benchmarks/ and print a table."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from labrig.benchmarking import default_directory, discover, run
from labrig.cli_support import EXIT_BAD_INPUT, print_json


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("bench", help="run the performance benchmarks (benchmarks/)")
    p.add_argument(
        "--only", default="", metavar="TEXT", help="run only benchmarks whose name contains TEXT"
    )
    p.add_argument("--dir", type=Path, default=None, help="benchmark folder (default: benchmarks/)")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(handler=run_bench)


def run_bench(args: argparse.Namespace) -> int:
    directory = args.dir or default_directory()
    if not directory.is_dir():
        where = "" if args.dir else (
            "; the benchmarks ship with a labrig checkout, not with the installed wheel: "
            "give --dir CHECKOUT/benchmarks")
        print(f"labrig: error: benchmark folder {directory} not found{where}", file=sys.stderr)
        return EXIT_BAD_INPUT
    benches = [(n, f) for n, f in discover(directory) if args.only in n]
    if not benches:
        print(f"labrig: error: no benchmark matches {args.only!r} in {directory}", file=sys.stderr)
        return EXIT_BAD_INPUT
    print(f"running {len(benches)} benchmark(s) from {directory} ...", file=sys.stderr)
    walls: list[float] = []

    def done(i: int, n: int, name: str, wall_s: float) -> None:
        walls.append(wall_s)
        left = "" if i == n else f"; ~{sum(walls) / i * (n - i):.0f} s left at the mean so far"
        print(f"[{i}/{n}] {name}: {wall_s:.1f} s{left}", file=sys.stderr, flush=True)

    results = run(benches, on_done=done)
    if args.json:
        print_json([r.__dict__ | {"verdict": r.verdict} for r in results])
        return 0
    name_w = max(len(r.name) for r in results)
    print(f"{'benchmark':<{name_w}}  {'figure':>12}  {'unit':<8}  {'target':<18}  verdict")
    for r in results:
        print(f"{r.name:<{name_w}}  {r.value:>12.4g}  {r.unit:<8}  {r.target:<18}  {r.verdict}")
    return 0
