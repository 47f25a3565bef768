"""A hidden film measured once per test module: short holds on a 5 kS/s virtual bench."""

from __future__ import annotations

from pathlib import Path

import pytest

from labrig.identify.virtual_experiment import HiddenFilmRun, measure_hidden_film

#: The seed of the draw; the film's values are stated nowhere in code.
SEED = 11


@pytest.fixture(scope="package")
def hidden_run(tmp_path_factory: pytest.TempPathFactory) -> HiddenFilmRun:
    folder: Path = tmp_path_factory.mktemp("hidden")
    return measure_hidden_film(folder, SEED, hold_s=15.0, sample_rate_Hz=5000, sweep_points=21)
