"""The benchmark harness behind `labrig bench`.

Benchmarks live as files in `benchmarks/` (not tests: timings on a shared machine are
noisy, so claims are ratios measured in one run). Each file defines functions named
`bench_*` that return one `BenchResult` or a list of them; those marked `@quick` cost
seconds and make `labrig bench --quick`, the set CI runs. A benchmark's files (figures,
charts) go to `output_path(name)`, its extra numbers to `record_details`; the runner writes
both, with the figures, into the results folder (labrig/benchmark_results.py), from which
`labrig bench --report` makes docs/performance.md.
"""

from __future__ import annotations

import importlib.util
import math
import os
import sys
import tempfile
import time
import timeit
import types
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TypeVar

import numpy as np


@dataclass(frozen=True)
class BenchResult:
    """One measured figure and the target it is held to."""

    name: str
    value: float
    unit: str
    target: str = ""
    ok: bool | None = None  # None: no pass/fail target

    @property
    def verdict(self) -> str:
        return {True: "ok", False: "MISSED", None: ""}[self.ok]


BenchFunction = Callable[[], object]
F = TypeVar("F", bound=BenchFunction)


def quick(fn: F) -> F:
    """Mark a benchmark as one of the quick set (seconds, with targets): `labrig bench
    --quick` and CI run these."""
    fn.quick = True  # type: ignore[attr-defined]
    return fn


def is_quick(fn: BenchFunction) -> bool:
    return bool(getattr(fn, "quick", False))


#: Where the running benchmark writes its files (set by `run`; a temporary folder when a
#: benchmark is called outside the runner).
_output: Path | None = None
#: The running benchmark's extra numbers (`record_details`), written beside its figures.
_details: dict[str, object] = {}


def output_path(name: str) -> Path:
    """Where a benchmark writes the file `name` (a chart): the results folder's images/,
    never docs/ (`labrig bench --report` copies them there)."""
    global _output
    if _output is None:
        _output = Path(tempfile.mkdtemp(prefix="labrig-bench-"))
    _output.mkdir(parents=True, exist_ok=True)
    return _output / name


def record_details(key: str, value: object) -> None:
    """Keep `value` (JSON-able) under `key` in the running benchmark's results file."""
    _details[key] = value


def per_call_seconds(fn: Callable[[], object], repeat: int = 5, min_time_s: float = 0.2) -> float:
    """Best-of-`repeat` time of one call, each repeat long enough to time reliably."""
    timer = timeit.Timer(fn)
    number, _ = timer.autorange()
    number = max(number, int(number * min_time_s / 0.2))
    return min(timer.repeat(repeat=repeat, number=number)) / number


def wall_seconds(fn: Callable[[], object]) -> tuple[float, object]:
    """Wall time of one call, and what it returned (for long, single runs)."""
    start = time.perf_counter()
    out = fn()
    return time.perf_counter() - start, out


def resident_bytes() -> float:
    """Resident set size of this process, from Linux's /proc (NaN where there is none):
    what the operating system really holds for it, allocator pools and C libraries
    included, which `tracemalloc` does not see."""
    try:
        with open("/proc/self/statm", encoding="ascii") as fh:
            return float(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError, IndexError):
        return math.nan


def slope(x: Sequence[float], y: Sequence[float]) -> float:
    """Least-squares slope of y against x (NaN with fewer than two distinct x)."""
    xs, ys = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    if xs.size < 2 or np.ptp(xs) == 0:
        return math.nan
    return float(np.polyfit(xs, ys, 1)[0])


def default_directory() -> Path:
    """`benchmarks/` beside the packages (the checkout)."""
    return Path(__file__).resolve().parent.parent / "benchmarks"


#: The name benchmark modules are registered under (`benchmarks.models_dynamics`).
PACKAGE = "benchmarks"


def discover(directory: Path) -> list[tuple[str, Callable[[], object]]]:
    """All `bench_*` functions of `directory/*.py`, in file and definition order."""
    found: list[tuple[str, Callable[[], object]]] = []
    # As an import of benchmarks.x does: the package first, then each module in
    # sys.modules and on the package. Dataclasses look their module up there, and pickle
    # imports `benchmarks.x` to send a benchmark's own class to a sweep's process pool.
    package = sys.modules.get(PACKAGE)
    if package is None or list(getattr(package, "__path__", [])) != [str(directory)]:
        package = types.ModuleType(PACKAGE)
        package.__path__ = [str(directory)]
        sys.modules[PACKAGE] = package
    for path in sorted(directory.glob("*.py")):
        if path.name.startswith("_"):
            continue
        spec = importlib.util.spec_from_file_location(f"{PACKAGE}.{path.stem}", path)
        assert spec is not None and spec.loader is not None
        module = importlib.util.module_from_spec(spec)
        sys.modules[spec.name] = module
        setattr(package, path.stem, module)
        spec.loader.exec_module(module)
        for name, fn in vars(module).items():
            if name.startswith("bench_") and callable(fn):
                found.append((f"{path.stem}.{name}", fn))
    return found


def run(
    benches: Iterable[tuple[str, BenchFunction]],
    on_done: Callable[[int, int, str, float], None] | None = None,
    on_result: Callable[[str, list[BenchResult], dict[str, object], float], None] | None = None,
    output: Path | None = None,
) -> list[BenchResult]:
    """Run each benchmark in turn; `on_done(i, n, name, wall_s)` after the i-th of n, and
    `on_result(name, results, details, wall_s)` with what it measured. Its files go to
    `output` (see `output_path`)."""
    global _output
    todo = list(benches)
    results: list[BenchResult] = []
    if output is not None:
        _output = output
    for i, (name, fn) in enumerate(todo, start=1):
        _details.clear()
        t0 = time.perf_counter()
        out = fn()
        wall = time.perf_counter() - t0
        got = list(out) if isinstance(out, list) else [out]
        results.extend(got)  # type: ignore[arg-type]
        if on_result is not None:
            on_result(name, got, dict(_details), wall)  # type: ignore[arg-type]
        if on_done is not None:
            on_done(i, len(todo), name, wall)
    return results
