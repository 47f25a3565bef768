"""The film's creep history: the GUI's incremental integration against models.creep's own."""

from __future__ import annotations

import pytest

from labrig.bench.config import load_bench, shipped_config
from labrig.gui.film import FilmHistory
from labrig.models import FullModel
from labrig.models.creep import zeta_after


@pytest.fixture(scope="module")
def model() -> FullModel:
    return FullModel(load_bench(shipped_config("sim.toml")).actuator)


def test_a_held_voltage_creeps_as_the_adaptive_integrator_says(model: FullModel) -> None:
    # oracle: models.creep.zeta_after (solve_ivp, a global equilibrium search at each step)
    film = FilmHistory(model)
    for _ in range(300):  # 30 s of 0.1 s blocks at 2000 V
        film.add(0.1, 2000.0)
    expected = float(zeta_after(model, 2000.0, 30.0)[0])
    assert film.state().zeta == pytest.approx(expected, abs=1e-5)
    assert film.state().zeta > model.zeta_default  # it did creep


def test_the_history_carries_over_from_one_voltage_to_the_next(model: FullModel) -> None:
    film = FilmHistory(model)
    film.add(20.0, 2000.0)  # a long interval is split into steps
    for _ in range(100):
        film.add(0.1, 500.0)
    z1 = float(zeta_after(model, 2000.0, 20.0)[0])
    expected = float(zeta_after(model, 500.0, 10.0, zeta0=z1)[0])
    assert film.state().zeta == pytest.approx(expected, abs=1e-5)


def test_film_relaxed_starts_the_history_again(model: FullModel) -> None:
    film = FilmHistory(model)
    film.add(30.0, 3000.0)
    assert film.state().zeta != model.zeta_default
    film.reset("'film relaxed' was chosen")
    state = film.state()
    assert state.zeta == model.zeta_default and state.history_s == 0.0
    assert "film relaxed" in state.text
