"""Where the virtual plant's film differs from the film the bench believes in.

`[sim] actuator` lets the virtual bench simulate a film its `[actuator]` does not describe
(the truth an identification must find). Doctor and the run summaries say so, naming each
value that differs, so a run on such a bench is never mistaken for one on the model's film.
"""

from __future__ import annotations

import dataclasses

from labrig.bench.config import BenchConfig
from labrig.models import ActuatorParams

#: Fields that name or locate a film rather than describe it.
_NOT_PHYSICS = {"name", "source"}


def film_differences(believed: ActuatorParams, plant: ActuatorParams) -> list[str]:
    """'field: believed → plant' for every physical value that differs (empty: the same)."""
    out = []
    for f in dataclasses.fields(ActuatorParams):
        if f.name in _NOT_PHYSICS:
            continue
        a, b = getattr(believed, f.name), getattr(plant, f.name)
        if a != b:
            out.append(f"{f.name}: {_show(a)} → {_show(b)}")
    return out


def plant_film_note(config: BenchConfig) -> str | None:
    """One line saying that (and how) the virtual plant's film differs, or None."""
    if config.plant is None or config.plant_actuator is None:
        return None
    diffs = film_differences(config.actuator, config.plant_actuator)
    if not diffs:
        return None
    where = config.plant_actuator_path or "[sim] actuator"
    return (
        f"virtual bench: the plant simulates a film other than [actuator] ({where}): "
        + "; ".join(diffs)
    )


def _show(value: object) -> str:
    return f"{value:.6g}" if isinstance(value, float) else str(value)


def plant_actuator_text(config: BenchConfig) -> str:
    """The `[sim] actuator` file's text, recorded with a session for its replay ("" where
    the plant simulates the bench's own `[actuator]`, or the file is gone)."""
    path = config.plant_actuator_path
    if config.plant is None or path is None or not path.is_file():
        return ""
    return path.read_text(encoding="utf-8")
