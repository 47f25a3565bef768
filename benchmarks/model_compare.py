"""`labrig model compare` with the 9 × 6 stability map: cold and warm cache, serial and Dask.

Each figure runs the command itself (`labrig.cli.main`) in this process, with
XDG_CACHE_HOME pointed at a fresh temporary folder, so "cold" starts from an empty cache
and "warm" repeats the same command on the cache the cold run filled. Targets on 2 cores
(issue 14): ≤ 15 min cold, ≤ 30 s warm. The serial-to-Dask speed-up is measured on one
row of the map (Φ_AC = 400 V, nine DC voltages, no comparison points beyond 2150 V) with
--no-cache, serial then on the default local cluster, in the same run.

`bench_compare_report_full_map` times only what a warm run does after reading the cache:
the report's files (CSVs, compare.png, stability.png, summary.md) from rows of the full
9 × 6 map's size, made up here (each status and a spread of errors: a chart's cost is its
cells and labels, not their values). It runs in seconds, so it can be repeated where the
cold run cannot.
"""

from __future__ import annotations

import contextlib
import io
import os
import random
import tempfile
import time
from pathlib import Path

from labrig.benchmarking import BenchResult
from labrig.cli import main
from labrig.models.comparison import (
    GRID_REFERENCE_SETTINGS,
    METHODS,
    MODELS,
    STABILITY_AC_V,
    STABILITY_DC_V,
    CompareSettings,
    MethodRow,
    Reference,
)
from labrig.reports.compare import ReportTimes, write_files

COMPARE = ["model", "compare", "--dc-V", "2150", "--ac-V", "150", "--damping", "0.02"]
COLD_TARGET_S = 15 * 60.0
WARM_TARGET_S = 30.0


def _run(argv: list[str]) -> float:
    start = time.perf_counter()
    with contextlib.redirect_stdout(io.StringIO()):
        code = main(argv)
    if code != 0:
        raise RuntimeError(f"labrig {' '.join(argv)} exited {code}")
    return time.perf_counter() - start


@contextlib.contextmanager
def _cache_home(folder: Path):
    old = os.environ.get("XDG_CACHE_HOME")
    os.environ["XDG_CACHE_HOME"] = str(folder)
    try:
        yield
    finally:
        if old is None:
            os.environ.pop("XDG_CACHE_HOME", None)
        else:
            os.environ["XDG_CACHE_HOME"] = old


def bench_compare_cold_and_warm() -> list[BenchResult]:
    with tempfile.TemporaryDirectory() as tmp, _cache_home(Path(tmp) / "cache"):
        cold = _run([*COMPARE, "--scheduler", "local", "--out", str(Path(tmp) / "cold")])
        warm = _run([*COMPARE, "--scheduler", "local", "--out", str(Path(tmp) / "warm")])
    return [
        BenchResult("model compare, 9 × 6 map, cold cache, local Dask", cold, "s",
                    f"<= {COLD_TARGET_S:g} s", cold <= COLD_TARGET_S),
        BenchResult("model compare, 9 × 6 map, warm cache", warm, "s",
                    f"<= {WARM_TARGET_S:g} s", warm <= WARM_TARGET_S),
    ]


def bench_serial_to_dask_speedup() -> list[BenchResult]:
    row = ["--grid-ac-V", "400", "--no-cache"]
    with tempfile.TemporaryDirectory() as tmp, _cache_home(Path(tmp) / "cache"):
        serial = _run([*COMPARE, *row, "--scheduler", "none", "--out", str(Path(tmp) / "s")])
        dask = _run([*COMPARE, *row, "--scheduler", "local", "--out", str(Path(tmp) / "d")])
    return [
        BenchResult("model compare, one map row (9 cells), serial", serial, "s"),
        BenchResult("model compare, one map row (9 cells), local Dask", dask, "s"),
        BenchResult("serial time / Dask time (same row)", serial / dask, "x",
                    f"> 1 on {os.cpu_count()} cores", serial / dask > 1.0),
    ]


#: Statuses drawn on the made-up map, "ok" weighted as on a real one.
_STATUSES = ("ok",) * 6 + ("stretch-limit", "outside-valid-range", "no-convergence",
                           "linearisation-invalid", "no-drive", "no-reference")


def _made_up_row(rnd: random.Random, method: str, model: str, dc: float, ac: float,
                 status: str) -> MethodRow:
    error = rnd.choice((-1, 1)) * 10 ** rnd.uniform(-3, 2.5)
    if status not in ("ok", "outside-valid-range") and rnd.random() < 0.7:
        error = None  # most failures have no answer at all
    return MethodRow(method, model, dc, ac, 0.02, None if error is None else 240.0 + error,
                     240.0, error, 10 ** rnd.uniform(-6, 2), status,
                     "" if status == "ok" else "made up for the benchmark")


def bench_compare_report_full_map() -> list[BenchResult]:
    """The report files of `model compare --dc-V 2150` with the 9 × 6 map (540 map rows, 10
    comparison rows), from made-up rows: the part of a warm run after the cache reads."""
    rnd = random.Random(14)
    grid = [_made_up_row(rnd, m, mo, dc, ac, rnd.choice(_STATUSES))
            for dc in STABILITY_DC_V for ac in STABILITY_AC_V for m in METHODS for mo in MODELS]
    rows = [_made_up_row(rnd, m, mo, 2150.0, 150.0, "ok") for m in METHODS for mo in MODELS]
    refs = [Reference(2150.0, 150.0, 0.02, 240.0, 5.0, "ok", "", GRID_REFERENCE_SETTINGS)]
    with tempfile.TemporaryDirectory() as tmp:
        write_files(Path(tmp), rows, refs, grid, ReportTimes(0.0, 0.0),
                    CompareSettings())  # once first: imports matplotlib, loads the fonts
        start = time.perf_counter()
        written = write_files(Path(tmp), rows, refs, grid, ReportTimes(0.0, 0.0),
                              CompareSettings())
        elapsed = time.perf_counter() - start
    return [BenchResult(f"model compare report files, 9 × 6 map ({len(written)} files)",
                        elapsed, "s", f"well inside the {WARM_TARGET_S:g} s warm run",
                        elapsed <= WARM_TARGET_S / 2)]


STUDY_HB = """[study]
name = "bench-hb"
method = "harmonic-balance"
ac_V = 150
damping = 0.02
voltages_V = [0, 1000, 2000, 3000, 4000]
[grid]
prestretch_lambda1 = [2.5, 3.0, 3.5]
spring_stiffness_N_per_m = [200.0, 289.02]
films = [1, 2]
"""


def bench_study_serial_to_dask_speedup() -> list[BenchResult]:
    """`labrig model study` with harmonic balance (12 designs × 5 voltages, tasks of
    seconds): serial, then on a local cluster (--scheduler local), --no-cache, in one run."""
    with tempfile.TemporaryDirectory() as tmp, _cache_home(Path(tmp) / "cache"):
        study = Path(tmp) / "bench-hb.toml"
        study.write_text(STUDY_HB, encoding="utf-8")
        base = ["model", "study", str(study), "--no-cache"]
        serial = _run([*base, "--scheduler", "none", "--out", str(Path(tmp) / "s")])
        dask = _run([*base, "--scheduler", "local", "--out", str(Path(tmp) / "d")])
        same = (Path(tmp) / "s" / "points.csv").read_bytes() == (
            Path(tmp) / "d" / "points.csv").read_bytes()
    return [
        BenchResult("model study, HB, 12 designs × 5 voltages, serial", serial, "s"),
        BenchResult("model study, HB, same, local Dask", dask, "s",
                    "points.csv identical", same),
        BenchResult("serial time / Dask time (study)", serial / dask, "x",
                    f"> 1 on {os.cpu_count()} cores", serial / dask > 1.0 and same),
    ]
