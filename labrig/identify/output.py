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

import numpy as np

from labrig.identify.datasets import DataSet
from labrig.identify.fit import FitResult
from labrig.identify.parameters import PARAMETERS
from labrig.identify.posterior import Posterior
from labrig.identify.toml_text import replace_values


def fitted_text(
    start_text: str, result: FitResult, sessions: list[Path], posterior: Posterior | None = None
) -> str:
    """The start file's text with the fitted values and a `[fit]` table (and its
    `[fit.posterior]` where a posterior was sampled)."""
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
    if posterior is not None:
        lines += posterior_lines(posterior)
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


def noise_json(result: FitResult, sets: list[DataSet]) -> dict[str, dict[str, float]]:
    """Each data set's fitted noise model: `{"scale", "correlated", "rho"}`: the white
    part's scale, the correlated part's amplitude (the data's unit) and its correlation
    between adjacent bins of a hold (1, 0 and 0 where not fitted)."""
    scales = result.noise_scales if result.noise_scales is not None else np.ones(len(sets))
    rhos = result.noise_rhos if result.noise_rhos is not None else np.zeros(len(sets))
    amps = result.noise_amps if result.noise_amps is not None else np.zeros(len(sets))
    return {d.name: {"scale": float(s), "correlated": float(a), "rho": float(r)}
            for d, s, a, r in zip(sets, scales, amps, rhos, strict=True)}


def posterior_json(post: Posterior) -> dict[str, Any]:
    """`{"parameters": {NAME: {"median", "q16", "q84"}}, "noise_scales": {...},
    "acceptance_fraction", "autocorr_steps": {NAME: τ}, "converged", ...}`."""
    params: dict[str, dict[str, float]] = {}
    scales: dict[str, dict[str, float]] = {}
    for n in post.names:
        q16, q50, q84 = (float(v) for v in post.quantiles(n))
        entry = {"median": q50, "q16": q16, "q84": q84}
        (params if n in post.parameters() else scales)[n] = entry
    return {
        "parameters": params,
        "noise_scales": scales,
        "walkers": post.walkers,
        "steps_kept": post.kept_steps,
        "acceptance_fraction": post.acceptance,
        "autocorr_steps": {n: float(t) for n, t in zip(post.names, post.autocorr_steps,
                                                        strict=True)},
        "converged": post.converged,
        "seconds": post.seconds,
        "evaluations": post.evaluations,
        "processes": post.processes,
    }


def posterior_lines(post: Posterior) -> list[str]:
    """FITTED.toml's `[fit.posterior]` table: each sampled value's 16/50/84 % quantiles."""
    lines = ["", "[fit.posterior]  # MCMC (emcee): [16 %, median, 84 %] of each identified value",
             f"converged = {'true' if post.converged else 'false'}",
             f"acceptance_fraction = {post.acceptance:.3g}"]
    for n in post.parameters():
        q = post.quantiles(n)
        lines.append(f"{n} = [{q[0]:.6g}, {q[1]:.6g}, {q[2]:.6g}]")
    return lines


def _q(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'
