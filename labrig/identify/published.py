"""Published resonances as a data set: the paper's printed f_r against Φ_DC.

A CSV with the columns `series, dc_V, ac_V, resonance_Hz` (the form of
`configs/actuators/li2021-published.csv`) is read as one data set per series: each value
the small-signal resonance of the fresh film (the dashpot relaxed, ζ = λ1p, as the
paper's statics assume) at the effective voltage √(Φ_DC² + Φ_AC²/2). The paper prints
0.1 Hz, so each value's σ is the rounding's, 0.1/√12 Hz.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

from labrig.identify.datasets import DataSet, History, SessionData
from labrig.models import ActuatorParams, ConfigError

COLUMNS = ("series", "dc_V", "ac_V", "resonance_Hz")


def read_published(path: Path, actuator: ActuatorParams, series: str | None) -> SessionData:
    """The rows of `path` whose series contains `series` (all rows where None)."""
    try:
        with open(path, newline="", encoding="utf-8") as f:
            lines = [row for row in f if not row.startswith("#")]
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read the file ({exc.strerror})") from None
    rows = list(csv.DictReader(lines))
    if not rows or any(c not in rows[0] for c in COLUMNS):
        raise ConfigError(f"{path}: a published-points CSV needs the columns {', '.join(COLUMNS)}")
    sets = []
    names = [r["series"] for r in rows]
    for name in dict.fromkeys(names):
        if series is not None and series not in name:
            continue
        chosen = [r for r in rows if r["series"] == name]
        try:
            dc = np.array([float(r["dc_V"]) for r in chosen])
            ac = np.array([float(r["ac_V"]) for r in chosen])
            f = np.array([float(r["resonance_Hz"]) for r in chosen])
        except ValueError as exc:
            raise ConfigError(f"{path}: series {name!r}: {exc}") from None
        phi = np.sqrt(dc**2 + ac**2 / 2)
        sigma = np.array([_printed_step(r["resonance_Hz"]) / math.sqrt(12) for r in chosen])
        sets.append(DataSet("f_published", f"{path}: {name}", np.zeros(f.size), phi, dc, f,
                            sigma))
    if not sets:
        raise ConfigError(f"{path}: no series contains {series!r} (series: "
                          f"{', '.join(dict.fromkeys(names))})")
    history = History(np.zeros(1), np.zeros(1), None)
    return SessionData(path, "published", actuator, history, tuple(sets))


def _printed_step(text: str) -> float:
    """The last printed digit's step: '278.9' → 0.1, '246' → 1."""
    text = text.strip()
    return 10.0 ** -len(text.split(".", 1)[1]) if "." in text else 1.0
