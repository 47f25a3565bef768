"""The options that choose where `model compare` and `model study` compute: cache, scheduler."""

from __future__ import annotations

import argparse
import sys

from labrig.result_cache import ResultCache, cache_root
from labrig.task_runner import LOCAL, SERIAL, RunStats, TaskRunner


def scheduler_address(text: str) -> str:
    """'local', 'none', or a scheduler address (tcp://HOST:PORT, HOST:PORT)."""
    if text in (LOCAL, SERIAL):
        return text
    rest = text.split("://", 1)[1] if "://" in text else text
    host, _, port = rest.rpartition(":")
    if not host or not port.isdigit():
        raise argparse.ArgumentTypeError(
            f"{text!r} is not 'local', 'none' or a scheduler address tcp://HOST:PORT")
    return text


def add_engine_arguments(parser: argparse.ArgumentParser, cached: bool = True) -> None:
    """--scheduler (and --no-cache when the command caches)."""
    parser.add_argument(
        "--scheduler", default=SERIAL, metavar="ADDRESS", type=scheduler_address,
        help=f"where the independent tasks run: '{SERIAL}' (default) one after another in "
             f"this process; '{LOCAL}' starts a Dask cluster of one single-threaded worker "
             "process per core; tcp://HOST:PORT uses a running `dask scheduler` whose workers "
             "have labrig installed (both need pip install 'labrig[cluster]')")
    if cached:
        parser.add_argument(
            "--no-cache", action="store_true",
            help="compute everything again and store nothing (default: reuse results from "
                 f"{cache_root()}, honouring XDG_CACHE_HOME)")


def runner_of(args: argparse.Namespace) -> TaskRunner:
    """The runner the options ask for (close it after use)."""
    cache = ResultCache(enabled=not getattr(args, "no_cache", True))
    return TaskRunner(args.scheduler, cache)


def describe(stats: RunStats) -> str:
    """One line: computed / cached, and where."""
    if stats.computed == 0:
        return f"nothing computed, {stats.cached} task(s) from the cache"
    where = ("in this process" if stats.scheduler == SERIAL
             else f"on {stats.workers} Dask worker(s) ({stats.scheduler})")
    return f"{stats.computed} task(s) computed {where}, {stats.cached} from the cache"


def print_notes(stats: RunStats) -> None:
    for note in dict.fromkeys(stats.notes):
        print(f"note: {note}", file=sys.stderr)
