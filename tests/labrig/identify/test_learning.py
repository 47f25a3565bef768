"""Learning the film as a campaign goes (labrig.identify.learning): the `[fit]` table, what a
refit may free, a refit that fails, and the next sweep's plan.

Oracles: the Fisher count (a sweep gives two data points, f_r and Q, so at most two
parameters), the virtual plant's own natural frequency (its hidden film, never read by the
fit), and the sweep settings' own refusals (`sweep_problem`)."""

from __future__ import annotations

from pathlib import Path

import pytest

from labrig.bench.config import load_bench
from labrig.bench.instruments import plan_bench
from labrig.identify import learning
from labrig.identify.datasets import read_session
from labrig.identify.fit import FitFailed
from labrig.identify.learning import (
    WINDOW_LINEWIDTHS,
    Learner,
    LearnSettings,
    determinable,
    read_learn,
)
from labrig.identify.parameters import DEFAULT_FREE
from labrig.identify.session_fit import load_problem
from labrig.identify.virtual_experiment import HiddenFilmRun
from labrig.measure.measurement import Prediction
from labrig.measure.sweep import SweepSettings
from labrig.measure.sweep_config import sweep_problem
from labrig.models import ConfigError, FullModel, small_signal
from labrig.models.config_reader import ConfigReader


def reader(text: str) -> ConfigReader:
    return ConfigReader.parse(text, "c.toml")


def test_without_a_fit_table_nothing_is_learned() -> None:
    assert read_learn(reader('name = "x"\n')) == LearnSettings()
    assert LearnSettings().after_each is False


def test_a_fit_table_is_read() -> None:
    s = read_learn(reader('[fit]\nafter_each = true\nfree = ["mu_alpha_Pa", "damping_ratio"]\n'
                          "window_linewidths = 6\n"))
    assert s == LearnSettings(True, ("mu_alpha_Pa", "damping_ratio"), 6.0)


@pytest.mark.parametrize(
    ("table", "key", "needle"),
    [
        ('after_each = "yes"', "fit.after_each = 'yes'", "true or false"),
        ("after_each = 1", "fit.after_each = 1", "true or false"),
        ("after_each = true\nfree = []", "fit.free = []", "at least one free parameter"),
        ('free = ["mu_alpha_Pa", "bogus"]', "fit.free = ", "'bogus' is no parameter"),
        ('free = ["J_alpha", "J_alpha"]', "fit.free = ", "named twice"),
        ('free = "mu_alpha_Pa"', "fit.free = 'mu_alpha_Pa'", "must be a list"),
        ("window_linewidths = -1", "fit.window_linewidths = -1", ">= 0"),
        ("window_linewidths = 1000", "fit.window_linewidths = 1000", "<= 100"),
        ("after_each = true\nrefit = true", "fit.refit", "unknown key"),
    ],
)
def test_a_bad_fit_table_is_one_line(table: str, key: str, needle: str) -> None:
    with pytest.raises(ConfigError) as err:
        read_learn(reader(f"[fit]\n{table}\n"))
    message = str(err.value)
    assert "\n" not in message and message.startswith("c.toml: ")
    assert key in message and needle in message


def test_one_sweep_determines_at_most_two_parameters(hidden_run: HiddenFilmRun) -> None:
    """A sweep's data sets are its f_r and its Q: two points, so at most two parameters;
    the first of the default order (μ_α) with the damping, which only Q sees."""
    problem = load_problem(hidden_run.start, [str(hidden_run.sweep)], DEFAULT_FREE, None,
                           curves=False)  # as a campaign's refit reads it
    chosen = determinable(problem.start, DEFAULT_FREE, problem.sessions)
    assert chosen == ("mu_alpha_Pa", "damping_ratio")
    assert determinable(problem.start, ("J_alpha", "mu_alpha_Pa"), problem.sessions) == (
        "J_alpha",
    )  # the order is the priority: the second material value is not told apart from one f_r


def test_a_refit_moves_the_film_towards_the_plant(hidden_run: HiddenFilmRun) -> None:
    """Oracle: the plant's natural frequency at the swept voltage (its hidden film)."""
    learner = Learner(LearnSettings(True), hidden_run.start)
    step = learner.refit(hidden_run.sweep)
    assert step.warning is None and step.refitted == ("mu_alpha_Pa", "damping_ratio")
    assert learner.film is not None and learner.start is not None
    bench = plan_bench(load_bench(hidden_run.config))
    try:
        assert bench.plant is not None
        truth = bench.plant.natural_frequency_Hz(3000.0)
    finally:
        bench.close()
    start_err = abs(small_signal(FullModel(learner.start.params), 3000.0).frequency_hz - truth)
    learned_err = abs(small_signal(FullModel(learner.film.params), 3000.0).frequency_hz - truth)
    assert learned_err < start_err / 5
    # what was not refitted keeps its start value
    for name in DEFAULT_FREE:
        if name not in step.refitted:
            assert learner.film.value(name) == learner.start.value(name)


def test_a_failed_refit_keeps_the_previous_film(hidden_run: HiddenFilmRun, monkeypatch) -> None:
    learner = Learner(LearnSettings(True), hidden_run.start)
    assert learner.refit(hidden_run.sweep).warning is None
    before = learner.film

    def fail(*_a: object, **_k: object) -> None:
        raise FitFailed("labrig model fit: the fit did not converge in 3 evaluations")

    monkeypatch.setattr(learning, "fit_film", fail)
    step = learner.refit(hidden_run.sweep)
    assert learner.film is before
    assert step.warning is not None and "\n" not in step.warning
    assert step.failed and "failed" in step.warning and "did not converge" in step.warning
    assert "previous refit stays in use" in step.warning


def test_a_session_without_data_is_a_warning_not_a_stop(
    hidden_run: HiddenFilmRun, tmp_path: Path
) -> None:
    learner = Learner(LearnSettings(True), hidden_run.start)
    missing = tmp_path / "none.h5"
    step = learner.refit(missing)
    assert step.warning is not None and "start film stays in use" in step.warning
    assert "skipped" in step.warning and not step.failed
    assert learner.film is None
    assert learner.refit(hidden_run.sweep).warning is None  # the next one still refits


def test_the_next_sweep_is_planned_about_the_refitted_resonance(
    hidden_run: HiddenFilmRun,
) -> None:
    learner = Learner(LearnSettings(True), hidden_run.start)
    campaign = SweepSettings(2000.0, 100.0, 1.0, 500.0, mode="adaptive")
    prediction = Prediction(250.0, "small-signal", 10.0)
    assert learner.plan_sweep(campaign, prediction) == campaign  # nothing learned yet
    learner.refit(hidden_run.sweep)
    planned = learner.plan_sweep(campaign, prediction)
    # the window's linewidth is the refitted film's (Q = 1/2ζ_d), not the planning Q
    assert learner.film is not None
    half = WINDOW_LINEWIDTHS * 250.0 * 2.0 * learner.film.damping_ratio
    assert planned.start_resonance_hz == 250.0
    assert planned.start_hz == pytest.approx(250.0 - half)
    assert planned.stop_hz == pytest.approx(250.0 + half)
    assert sweep_problem(planned) is None
    uniform = SweepSettings(2000.0, 100.0, 1.0, 500.0)
    assert learner.plan_sweep(uniform, prediction) == uniform
    outside = Prediction(600.0, "small-signal", 10.0)
    assert learner.plan_sweep(campaign, outside) == campaign
    edge = learner.plan_sweep(campaign, Prediction(480.0, "small-signal", 10.0))
    assert edge.stop_hz == 500.0  # inside the campaign's window
    keep = Learner(LearnSettings(True, window_linewidths=0.0), hidden_run.start)
    keep.refit(hidden_run.sweep)
    kept = keep.plan_sweep(campaign, prediction)
    assert (kept.start_hz, kept.stop_hz, kept.start_resonance_hz) == (1.0, 500.0, 250.0)


def test_the_prediction_sigma_follows_the_refits_covariance(hidden_run: HiddenFilmRun) -> None:
    """Before a refit there is none; after it, a positive finite σ far below the window."""
    learner = Learner(LearnSettings(True), hidden_run.start)
    assert learner.prediction_sigma_hz(3000.0) == 0.0
    learner.refit(hidden_run.sweep)
    sigma = learner.prediction_sigma_hz(3000.0)
    assert 0 < sigma < 1.0
    assert read_session(hidden_run.sweep).datasets  # the sweep did hold data
