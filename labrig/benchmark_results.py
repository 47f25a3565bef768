"""The results of `labrig bench`: one JSON file per benchmark module, with each figure,
its target and verdict, and the revision, date and machine it was measured on.

`benchmarks/results/<module>.json` holds, per benchmark function, its latest run:
``{"benchmark": module, "functions": {function: {"revision", "date", "machine", "wall_s",
"figures": [{"name", "value", "unit", "target", "verdict"}], "details"}}}``. Running one
function rewrites only its entry, so a file can hold functions measured at different
revisions, each saying which. The files are committed when the figures in the docs change;
docs/performance.md is made from them (labrig/reports/performance.py).
"""

from __future__ import annotations

import datetime as dt
import json
import math
import os
import platform
import subprocess
from pathlib import Path
from typing import Any

from labrig.benchmarking import BenchResult


def default_results_directory(benchmarks: Path) -> Path:
    """`results/` inside the benchmark folder."""
    return benchmarks / "results"


def revision(checkout: Path) -> str:
    """The checkout's short commit, with "+changes" when tracked files differ from it
    (the results folder aside), or "unknown" outside a git checkout."""
    try:
        head = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], cwd=checkout, capture_output=True,
            text=True, timeout=10, check=True,
        ).stdout.strip()
        changed = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no", "--", ".",
             ":(exclude)benchmarks/results", ":(exclude)docs/performance.md",
             ":(exclude)docs/images"],
            cwd=checkout, capture_output=True, text=True, timeout=10, check=True,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return head + ("+changes" if changed else "")


def machine() -> dict[str, Any]:
    """What the figures were measured on: CPU, cores, Python, the 1-minute load average."""
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as fh:
            for line in fh:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    try:
        load: float | None = round(os.getloadavg()[0], 2)
    except OSError:
        load = None
    return {"cpu": cpu, "cores": os.cpu_count(), "python": platform.python_version(),
            "load_average_1min": load}


def _figure(r: BenchResult) -> dict[str, Any]:
    value = float(r.value)
    return {"name": r.name, "value": value if math.isfinite(value) else None, "unit": r.unit,
            "target": r.target, "verdict": r.verdict}


def record(
    directory: Path,
    qualified_name: str,
    results: list[BenchResult],
    details: dict[str, object],
    wall_s: float,
    revision_: str,
    when: dt.datetime | None = None,
) -> Path:
    """Write one benchmark function's run into `directory/<module>.json` (the file's
    other functions are kept) and return the file's path."""
    module, function = qualified_name.split(".", 1)
    path = directory / f"{module}.json"
    data = load_file(path) if path.is_file() else {"benchmark": module, "functions": {}}
    when = when or dt.datetime.now(dt.UTC)
    data["functions"][function] = {
        "revision": revision_,
        "date": when.strftime("%Y-%m-%dT%H:%M:%SZ"),
        "machine": machine(),
        "wall_s": round(wall_s, 1),
        "figures": [_figure(r) for r in results],
        "details": details,
    }
    directory.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".json.part")
    tmp.write_text(json.dumps(data, indent=1, ensure_ascii=False, default=_plain) + "\n",
                   encoding="utf-8")
    tmp.replace(path)  # never a half-written file
    return path


def _plain(value: object) -> object:
    """numpy scalars and arrays as plain numbers and lists."""
    for attr in ("tolist", "item"):
        if hasattr(value, attr):
            return getattr(value, attr)()
    raise TypeError(f"{type(value).__name__} is not JSON-able")


def load_file(path: Path) -> dict[str, Any]:
    data = json.loads(path.read_text(encoding="utf-8"))
    if not isinstance(data, dict) or not isinstance(data.get("functions"), dict):
        raise ValueError(f"{path}: not a benchmark results file (no 'functions' table)")
    return data


def load_all(directory: Path) -> dict[str, dict[str, Any]]:
    """Every results file of `directory`, by module name."""
    return {p.stem: load_file(p) for p in sorted(directory.glob("*.json"))}
