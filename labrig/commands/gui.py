"""`labrig gui`: the desktop program (live bench, virtual bench, or a replay).

Qt is imported only when the command runs (inside `labrig.gui`), so the rest of the CLI
never loads it.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from labrig.cli_support import add_bench_arguments, positive_float, renamed


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "gui", help="the desktop program: live spectrum with the model, sweeps, Fig. 3, replay"
    )
    add_bench_arguments(p)
    p.add_argument("--replay", type=Path, default=None, metavar="FILE", help="play a session")
    p.add_argument(
        "--speed",
        type=positive_float,
        default=None,
        metavar="X",
        help="virtual bench: run its clock at X times real time (default 1; 2.5 with "
        "--screenshot); replay: the play speed",
    )
    p.add_argument(
        "--recordings",
        type=Path,
        default=None,
        metavar="DIR",
        help="folder for session files (default: recordings/; a temporary one with --screenshot)",
    )
    p.add_argument(
        "--load",
        type=Path,
        action="append",
        default=[],
        metavar="FILE",
        help="add a recorded session's resonance to the Fig. 3 view (repeatable)",
    )
    p.add_argument(
        "--screenshot",
        type=Path,
        default=None,
        metavar="PNG",
        help="run a sweep for --run-for-s seconds, save the window as a PNG, exit",
    )
    p.add_argument(
        "--run-for-s",
        dest="run_for",
        type=positive_float,
        default=None,
        metavar="SECONDS",
        help="with --screenshot (required with it): wall time the sweep runs before the picture",
    )
    p.add_argument(
        "--script",
        type=Path,
        default=None,
        metavar="ACTIONS.toml",
        help="run these user actions on the window (docs/gui.md), then exit; with --report",
    )
    p.add_argument(
        "--report",
        type=Path,
        default=None,
        metavar="REPORT.json",
        help="where --script writes its report: one entry after every action",
    )
    p.add_argument(
        "--screenshot-dir",
        type=Path,
        default=None,
        metavar="DIR",
        help="where a script's screenshot actions save their PNGs",
    )
    renamed(p, "--run-for", "--run-for-s")  # the spelling before decision 0043
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from labrig.gui.launch import main

    return main(args)
