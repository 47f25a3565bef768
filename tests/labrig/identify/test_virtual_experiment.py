"""The hidden-film experiment's bench: each film and each session has its own plant noise."""

from __future__ import annotations

from pathlib import Path

from labrig.bench.config import load_bench
from labrig.identify.virtual_experiment import hidden_bench, noise_seed


def test_wiring_each_film_seed_writes_its_own_plant_noise_seed(tmp_path: Path) -> None:
    """Wiring only (the seeds come from the code under test): with the shipped file's
    `[sim] seed = 0` for every film, every coverage seed had the same noise realisation."""
    seeds = {}
    for film_seed in (100, 101):
        config, *_ = hidden_bench(tmp_path / str(film_seed), film_seed, sample_rate_Hz=5000)
        plant = load_bench(config).plant
        assert plant is not None
        seeds[film_seed] = plant.seed
        assert plant.seed == noise_seed(film_seed, 0)
    assert seeds[100] != seeds[101]
    assert noise_seed(100, 0) != noise_seed(100, 1)  # the sweep's noise is not the run's
