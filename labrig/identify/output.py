"""What a film fit writes: the fitted actuator file, its JSON and its table.

FITTED.toml is the start file with the fitted values in place (comments kept) and a
`[fit]` table of provenance: the sessions with their SHA-256, the date, χ²_red, which
parameters were free and which the data determined, the damping ratio (not an actuator
value, so it lives here), and each fitted value's σ. It is written atomically (a
temporary file beside it, then a rename), so a failed fit never leaves half a file.
"""

from __future__ import annotations

import hashlib
import math
import os
import tempfile
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from labrig.identify.fit import FitResult
from labrig.identify.parameters import PARAMETERS
from labrig.identify.toml_text import replace_values


def fitted_text(start_text: str, result: FitResult, sessions: list[Path]) -> str:
    """The start file's text with the fitted values and a `[fit]` table."""
    text = start_text.split("\n[fit]", 1)[0].rstrip("\n") + "\n"
    by_table: dict[str, dict[str, float | str]] = {}
    for name in result.free:
        p = PARAMETERS[name]
        if p.field is None or not result.identified(name):
            continue
        assert p.table is not None
        by_table.setdefault(p.table, {})[p.key] = float(f"{result.film.value(name):.6g}")
    for table, values in by_table.items():
        text = replace_values(text, table, values)
    ident = [n for n in result.free if result.identified(n)]
    lines = [
        "",
        "[fit]  # written by `labrig model fit` (docs/identification.md): provenance, not physics",
        f'date = "{datetime.now(UTC).isoformat(timespec="seconds")}"',
        "sessions = [" + ", ".join(_q(str(s)) for s in sessions) + "]",
        "sha256 = [" + ", ".join(_q(sha256(s)) for s in sessions) + "]",
        f"chi2_red = {result.chi2_red:.4g}",
        f"n_points = {result.n_points}",
        "free = [" + ", ".join(_q(n) for n in result.free) + "]",
        "identified = [" + ", ".join(_q(n) for n in ident) + "]",
        "not_identified = ["
        + ", ".join(_q(n) for n in result.free if n not in ident)
        + "]  # kept at their start values",
        f"damping_ratio = {result.film.damping_ratio:.6g}  # added viscous damping, Q = 1/2ζ_d",
        "",
        "[fit.stderr]  # one standard error of each identified value, in its unit",
    ]
    for n in ident:
        err = result.stderr(n)
        assert err is not None
        lines.append(f"{n} = {err:.3g}")
    return text + "\n".join(lines) + "\n"


def write_atomically(path: Path, text: str) -> None:
    """Write `text` to `path` through a temporary file in the same folder, then rename."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def as_json(result: FitResult, models_used: dict[str, str]) -> dict[str, Any]:
    """`{"parameters": {NAME: {"value", "stderr", "identified"}}, "chi2_red", "n_points",
    "correlations", ...}`: stderr is null for a parameter not identified."""
    params = {}
    for n in result.free:
        ok = result.identified(n)
        params[n] = {
            "value": result.film.value(n),
            "stderr": result.stderr(n),
            "identified": ok,
            "start": result.start.value(n),
        }
    return {
        "parameters": params,
        "chi2_red": result.chi2_red,
        "n_points": result.n_points,
        "correlations": result.fisher.correlations(),
        "combinations": [
            {
                "powers": c.powers,
                "rel_sigma": c.rel_sigma if math.isfinite(c.rel_sigma) else None,
                "determined": c.determined,
            }
            for c in result.fisher.combinations
        ],
        "models": models_used,
        "seconds": result.seconds,
        "evaluations": result.evaluations,
    }


def _q(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'
