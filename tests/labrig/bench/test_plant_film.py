"""`[sim] actuator`: the virtual plant simulates a film the bench's `[actuator]` does not
describe. The oracle is the plant's own physics (its natural frequency from the film it
was given), not the bench's model."""

from __future__ import annotations

from pathlib import Path

import pytest

from labrig.bench.config import load_bench
from labrig.bench.instruments import plan_bench
from labrig.bench.plant_film import film_differences, plant_film_note
from labrig.identify.hidden_film import write_hidden_film
from labrig.measure.measurement import run_sweep
from labrig.models import ConfigError, FullModel, small_signal
from labrig.replay import reanalyse, session_config
from labrig.session.store import open_session
from tests.labrig.conftest import quick_sweep
from tests.labrig.fast_bench import write_fast_config


def hidden_bench(folder: Path, seed: int = 3) -> Path:
    cfg = write_fast_config(folder)
    write_hidden_film(folder / "actuators" / "li2021.toml", folder / "actuators" / "hid.toml", seed)
    text = cfg.read_text(encoding="utf-8")
    text = text.replace("[sim]\n", '[sim]\nactuator = "actuators/hid.toml"\n')
    cfg.write_text(text, encoding="utf-8")
    return cfg


def test_the_default_plant_is_the_benchs_own_film(tmp_path) -> None:
    config = load_bench(write_fast_config(tmp_path))
    assert config.plant_actuator is None and config.plant_film is config.actuator
    assert plant_film_note(config) is None


def test_the_plant_simulates_the_sim_film_and_the_bench_keeps_its_own(tmp_path) -> None:
    config = load_bench(hidden_bench(tmp_path))
    bench = plan_bench(config)
    try:
        assert bench.plant is not None
        assert bench.plant.params == config.plant_actuator != config.actuator
        # the plant's natural frequency is the hidden film's, not the model's
        hidden = small_signal(FullModel(config.plant_film), 2000.0).frequency_hz
        believed = small_signal(bench.model, 2000.0).frequency_hz
        assert bench.plant.natural_frequency_Hz(2000.0) == pytest.approx(hidden, abs=0.05)
        assert abs(hidden - believed) > 0.1
    finally:
        bench.close()
    note = plant_film_note(config)
    assert note is not None and "mu_alpha_Pa: 55000 →" in note and "hid.toml" in note
    assert len(film_differences(config.actuator, config.plant_film)) == 6


def test_a_missing_sim_actuator_is_one_line(tmp_path) -> None:
    cfg = hidden_bench(tmp_path)
    (tmp_path / "actuators" / "hid.toml").unlink()
    with pytest.raises(ConfigError, match=r"sim\.actuator = 'actuators/hid.toml': no such"):
        load_bench(cfg)


def test_doctor_says_the_films_differ(tmp_path, capsys) -> None:
    from labrig.cli import main

    cfg = hidden_bench(tmp_path)
    main(["doctor", "--config", str(cfg)])
    out = capsys.readouterr().out
    assert "the plant simulates a film other than [actuator]" in out


def test_a_session_records_the_plant_film_and_replays_with_it(tmp_path) -> None:
    config = load_bench(hidden_bench(tmp_path))
    from labrig.bench.instruments import open_bench

    bench = open_bench(config)
    path = tmp_path / "s.h5"
    try:
        run_sweep(bench, quick_sweep(), path)
    finally:
        bench.close()
    session = open_session(path)
    assert session.attrs["plant_actuator"] == (tmp_path / "actuators" / "hid.toml").read_text()
    (tmp_path / "actuators" / "hid.toml").unlink()  # the replay needs only the file
    replayed = session_config(session)
    assert replayed.plant_actuator is not None
    assert not film_differences(replayed.plant_actuator, config.plant_film)
    again = reanalyse(session)
    assert [p.amplitude_m for p in again] == [p.amplitude_m for p in session.point_records()]
