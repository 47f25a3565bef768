"""A campaign that learns the film as it goes (`[fit] after_each`): the next sweep and the
next tracking run planned from the refitted film, a refit that fails, and the bad input.

The oracle is the virtual plant's own truth (its natural frequency of small vibrations,
recorded after every block), on a hidden film made stiffer so that its resonance is ≈ 34 Hz
above the start model's; the refit never reads that film."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from labrig.bench.config import load_bench
from labrig.bench.instruments import Bench
from labrig.campaign import FITTED, load_campaign, run_campaign
from labrig.cli import main
from labrig.identify import learning
from labrig.identify.fit import FitFailed
from labrig.models import load_actuator
from tests.labrig.measure.test_tracking_search import far_config

CAMPAIGN = """
name = "learn"
[defaults]
ac_V = 100
start_hz = 1
stop_hz = 500
mode = "adaptive"
[fit]
after_each = true
free = ["mu_alpha_Pa", "permittivity_F_per_m", "damping_ratio"]
[[sweep]]
dc_V = 1500
[[sweep]]
dc_V = 2500
"""
TRACK = "[[track]]\nac_V = 100\nsteps = [2000]\nhold_s = 3\n"


def _truth_sinks(records: list[list[tuple[float, float, float]]]):
    def sinks(bench: Bench):
        plant = bench.plant
        assert plant is not None
        record: list[tuple[float, float, float]] = []
        records.append(record)

        def sink(block) -> None:
            dc = float(np.mean(block.hv_V))
            record.append((plant.time_s, dc, plant.natural_frequency_Hz(dc, 100.0)))

        return [sink]

    return sinks


def test_the_next_runs_are_planned_from_the_refitted_film(tmp_path: Path) -> None:
    config_path = far_config(tmp_path)
    config = load_bench(config_path)
    path = tmp_path / "c.toml"
    path.write_text(CAMPAIGN + TRACK)
    records: list[list[tuple[float, float, float]]] = []
    steps: list[object] = []
    result = run_campaign(load_campaign(path), config, tmp_path / "out",
                          on_learn=steps.append, block_sinks_for=_truth_sinks(records))
    assert result.stopped_early is None
    first, second = result.outcomes
    assert first.settings.start_resonance_hz is None  # planned from the start model
    assert first.prediction is not None and second.fit is not None
    # the plant's natural frequency where the second sweep measured its peak
    _, _, truth = max(records[1], key=lambda r: r[1])  # at the sweep's DC (not the ramp)
    assert abs(first.prediction.resonance_Hz - first.fit.resonance_Hz) > 20  # far film
    assert second.settings.start_resonance_hz == pytest.approx(truth, abs=1.0)
    assert second.settings.start_hz > 1.0 and second.settings.stop_hz < 500.0  # narrowed
    assert abs(second.fit.resonance_Hz - truth) < 0.5
    (track,) = result.tracks
    assert track.settings.start_hz is not None
    assert track.result.exit_status == "success" and track.lock_fraction > 0.5
    assert len(result.learning) == 3 and all(s.warning is None for s in result.learning)
    fitted = load_actuator(tmp_path / "out" / FITTED)
    assert fitted.mu_alpha_Pa != config.actuator.mu_alpha_Pa
    assert "## Learning the film" in (tmp_path / "out" / "summary.md").read_text()


def test_a_refit_that_fails_leaves_the_start_film_and_the_campaign_goes_on(
    tmp_path: Path, monkeypatch
) -> None:
    def fail(*_a: object, **_k: object) -> None:
        raise FitFailed("labrig model fit: the fit did not converge in 3 evaluations")

    monkeypatch.setattr(learning, "fit_film", fail)
    config = load_bench(far_config(tmp_path))
    path = tmp_path / "c.toml"
    path.write_text(CAMPAIGN)
    result = run_campaign(load_campaign(path), config, tmp_path / "out")
    assert result.stopped_early is None and len(result.outcomes) == 2
    assert all(o.result.exit_status == "success" for o in result.outcomes)
    assert result.outcomes[1].settings.start_resonance_hz is None  # the start film planned it
    assert [s.failed and s.warning is not None for s in result.learning] == [True, True]
    assert not (tmp_path / "out" / FITTED).exists()


def test_the_cli_says_each_refit_in_one_line(tmp_path: Path, capsys) -> None:
    config_path = far_config(tmp_path)
    path = tmp_path / "c.toml"
    path.write_text(CAMPAIGN)
    assert main(["campaign", str(path), "--config", str(config_path), "--out",
                 str(tmp_path / "rec")]) == 0
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if "refit after" in line]
    assert len(lines) == 2 and "mu_alpha_Pa = " in lines[0]


@pytest.mark.parametrize(
    ("fit", "needle"),
    [
        ('after_each = "yes"', "fit.after_each = 'yes': must be true or false"),
        ("after_each = true\nfree = []", "fit.free = []: a refit after each run needs"),
    ],
)
def test_a_bad_fit_table_is_refused_before_anything_runs(
    tmp_path: Path, capsys, fit: str, needle: str
) -> None:
    path = tmp_path / "c.toml"
    table = 'after_each = true\nfree = ["mu_alpha_Pa", "permittivity_F_per_m", "damping_ratio"]\n'
    assert table in CAMPAIGN
    path.write_text(CAMPAIGN.replace(table, fit + "\n"))
    out = tmp_path / "rec"
    assert main(["campaign", str(path), "--sim", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(path) in err[0] and needle in err[0]
    assert not out.exists() or not any(out.iterdir())
