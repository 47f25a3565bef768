"""The paper's published resonances, read from data shipped beside the actuator file.

`<actuator>-published.csv` (for the paper's actuator `configs/actuators/li2021-published.csv`)
holds the values as printed, with which result each is and its drive. They are shown in
Fig. 3 for comparison only. The paper prints no stiffness numbers: the stiffness beside each
is computed from the printed frequency, as k_end = m_end·ω² at the free end (labrig's
convention) and as the paper's (3-17), k = m·ω² with its m (the actuator file's
`mass.actuator_kg`). Plain Python (no Qt).
"""

from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass
from pathlib import Path

from labrig.models import ActuatorParams, ConfigError


@dataclass(frozen=True)
class Published:
    series: str
    dc_V: float
    ac_V: float
    resonance_Hz: float
    stiffness_N_per_m: float  # k_end = m_end·ω², from the printed f
    stiffness_paper_N_per_m: float  # m·ω², the paper's (3-17), from the printed f


def published_path(params: ActuatorParams) -> Path:
    source = Path(params.source)
    return source.with_name(f"{source.stem}-published.csv")


def published_values(params: ActuatorParams) -> list[Published]:
    """The published values for this actuator ([] when none ship with it)."""
    path = published_path(params)
    if not path.is_file():
        return []
    lines = path.read_text(encoding="utf-8").splitlines(True)
    text = "".join(line for line in lines if not line.startswith("#"))
    out = []
    for n, row in enumerate(csv.DictReader(io.StringIO(text)), start=2):
        try:
            f = float(row["resonance_Hz"])
            dc, ac = float(row["dc_V"]), float(row["ac_V"])
        except (KeyError, TypeError, ValueError):
            raise ConfigError(
                f"{path}: row {n}: needs series, dc_V, ac_V and resonance_Hz as numbers"
            ) from None
        if not (f > 0 and math.isfinite(f) and dc >= 0):
            raise ConfigError(f"{path}: row {n}: resonance_Hz {f!r} must be > 0, dc_V >= 0")
        omega_sq = (2 * math.pi * f) ** 2
        out.append(
            Published(
                row["series"], dc, ac, f,
                params.end_mass_kg * omega_sq, params.actuator_mass_kg * omega_sq,
            )
        )
    return out
