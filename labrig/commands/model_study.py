"""`labrig model study STUDY.toml --out DIR`: a grid of actuator designs × DC voltages."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from labrig.cli_support import output_problem, print_json
from labrig.commands.engine_options import (
    add_engine_arguments,
    describe,
    print_notes,
    runner_of,
)
from labrig.models.errors import ConfigError


def register(msub: argparse._SubParsersAction) -> None:
    st = msub.add_parser(
        "study", help="design study: tuning range, f_r range and validity over a design grid")
    st.add_argument("study", type=Path, metavar="STUDY.toml",
                    help="the study file (example: configs/studies/prestretch-films.toml)")
    st.add_argument("--out", type=Path, required=True, metavar="DIR",
                    help="the DIR to write designs.csv, points.csv and study.png into")
    st.add_argument("--json", action="store_true",
                    help="print the files written and designs.csv's rows as JSON")
    add_engine_arguments(st)
    st.set_defaults(handler=run_study_command)


def run_study_command(args: argparse.Namespace) -> int:
    from labrig.reports.study import design_columns, read_study, run_study, write_study

    study = read_study(args.study)
    problem = output_problem(args.out, folder=True, make_parents=True)
    if problem:
        raise ConfigError(f"--out {args.out}: {problem}")
    start = time.perf_counter()
    with runner_of(args) as runner:
        designs, points, summaries = run_study(study, runner)
    elapsed = time.perf_counter() - start
    written = write_study(study, args.out, designs, points, summaries)
    print_notes(runner.stats)
    valid = sum(1 for s in summaries if s.valid_points > 0)
    text = (f"study {study.name!r}: {len(designs)} designs × {len(study.voltages_V)} voltages "
            f"({valid} valid at some voltage) in {elapsed:.1f} s; {describe(runner.stats)}; "
            f"wrote {', '.join(written)} to {args.out}")
    if not args.json:
        print(text)
        return 0
    print(text, file=sys.stderr)
    import csv

    with (args.out / "designs.csv").open(newline="", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    print_json({"out": str(args.out), "files": written, "elapsed_s": elapsed,
                "columns": list(design_columns(study)), "designs": rows,
                "tasks": {"computed": runner.stats.computed, "cached": runner.stats.cached,
                          "scheduler": runner.stats.scheduler,
                          "workers": runner.stats.workers}})
    return 0
