"""The model provider alone (no window): its value is the models' small-signal answer at
the film's creep state; a finished sweep is compared at the state of its nearest point."""

from __future__ import annotations

import pytest

from labrig.bench.config import BenchConfig
from labrig.bench.instruments import open_bench
from labrig.gui.model_provider import ModelProvider
from labrig.measure.measurement import planning_damping
from labrig.models import small_signal
from labrig.session.records import Point


@pytest.fixture
def provider(sim_config: BenchConfig):
    bench = open_bench(sim_config)
    yield ModelProvider(lambda: bench, lambda: (225.0, 260.0)), bench
    bench.close()


def _point(freq_Hz: float) -> Point:
    return Point(freq_Hz, 1000.0, 100.0, 1e-6, 0.0, 0.0, 0.0, 1e-8, 0.1, 0.2, 0, 1)


def test_the_value_is_small_signal_at_the_films_creep_state(provider) -> None:
    models, bench = provider
    relaxed = small_signal(bench.model, 2000.0).frequency_hz  # the oracle: models' own answer
    assert models.value_at(2000.0).frequency_Hz == pytest.approx(relaxed, abs=1e-6)
    models.film.add(120.0, 2000.0)  # two minutes at 2 kV: the dashpot creeps
    zeta = models.film.state().zeta
    assert zeta != pytest.approx(bench.model.zeta_default, abs=1e-4)
    crept = small_signal(bench.model, 2000.0, zeta=zeta).frequency_hz
    # the provider rounds ζ to 1e-5 for its cache: within a millihertz
    assert models.value_at(2000.0).frequency_Hz == pytest.approx(crept, abs=1e-3)
    assert abs(crept - relaxed) > 0.05
    models.relax()
    assert models.value_at(2000.0).frequency_Hz == pytest.approx(relaxed, abs=1e-6)


def test_the_damping_is_the_planning_damping_of_the_bench(provider) -> None:
    models, bench = provider
    assert models.damping(1000.0) == pytest.approx(planning_damping(bench))


def test_a_finished_sweep_is_compared_at_the_film_state_of_its_nearest_point(provider) -> None:
    models, bench = provider
    points = [_point(f) for f in (230.0, 240.0, 250.0)]
    zetas = [bench.model.zeta_default, 3.2, 3.3]
    value = models.value_for_run(1000.0, points, zetas, fr_Hz=241.0)
    assert value.zeta == 3.2
    assert value.frequency_Hz == pytest.approx(
        small_signal(bench.model, 1000.0, zeta=3.2).frequency_hz, abs=1e-6
    )


def test_the_cubic_has_no_creep_and_the_present_curve_is_rate_limited(provider) -> None:
    models, _ = provider
    value = models.value_at(1500.0)
    assert models.present_curves(value) is not None  # the first one is drawn at once
    assert models.present_curves(value) is None  # then not again within CURVE_EVERY_S
    assert models.choose("cubic") and not models.choose("cubic")
    assert models.name == "cubic"
    models.film.add(120.0, 2000.0)
    assert models.film.state().zeta == pytest.approx(models.model.zeta_default)
