"""A film the model does not know: a seeded draw around an actuator's material values.

The virtual bench's `[sim] actuator` takes such a file as the plant's truth, so that an
identification can be tested against a truth that no test states in code: the values come
from a seeded random draw (log-normal about the start file's), and only the draw's seed and
spread are written down.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from labrig.identify.parameters import MATERIAL
from labrig.identify.toml_text import replace_values
from labrig.models import ActuatorParams, ConfigError
from labrig.models.config_reader import ConfigReader
from labrig.models.parameters import read_actuator

#: The material values a hidden film draws ([material] keys): what a fit frees by default.
DRAWN = MATERIAL


def hidden_film_text(start_text: str, seed: int, spread: float = 0.05) -> str:
    """The start actuator's TOML text with each `DRAWN` value multiplied by exp(N(0, spread))
    (seeded), and a name saying it was drawn. Comments and every other value are kept."""
    if not 0 < spread <= 0.3:
        raise ConfigError(f"hidden film: spread {spread!r} must be in (0, 0.3] (log-normal σ)")
    rng = np.random.default_rng(seed)
    factors = {key: math.exp(rng.normal(0.0, spread)) for key in DRAWN}
    start = read_actuator(ConfigReader.parse(start_text, "<start film>"))
    values = {key: getattr(start, key) * f for key, f in factors.items()}
    text = replace_values(start_text, "material", values)
    return replace_values(text, None, {"name": f"{start.name} (hidden film, seed {seed})"})


def write_hidden_film(start: Path, out: Path, seed: int, spread: float = 0.05) -> ActuatorParams:
    """Write a hidden film beside a bench file; returns it (for the test's truth only)."""
    text = hidden_film_text(start.read_text(encoding="utf-8"), seed, spread)
    out.write_text(text, encoding="utf-8")
    return read_actuator(ConfigReader.parse(text, str(out)))
