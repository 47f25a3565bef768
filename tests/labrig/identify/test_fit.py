"""Recovery of a hidden film: the oracle is the virtual plant's own film (a seeded draw the
fit never reads) and the plant's natural frequency, not anything the fit computes."""

from __future__ import annotations

import json
import shutil

import h5py
import numpy as np
import pytest

from labrig.bench.config import load_bench
from labrig.bench.instruments import plan_bench
from labrig.cli import main
from labrig.identify.hidden_film import hidden_film_text
from labrig.identify.parameters import DEFAULT_FREE, PARAMETERS, Film
from labrig.models import FullModel, load_actuator, small_signal

#: Voltages the tracking run (500 … 4500 V) and the sweep (3000 V) did not measure.
UNMEASURED_V = (1000.0, 2000.0, 4000.0)


def fit_json(run, tmp_path, capsys, *extra: str, sessions=None, name="fitted.toml") -> dict:
    out = tmp_path / name
    files = sessions or [str(run.track), str(run.sweep)]
    rc = main(["model", "fit", *files, "--actuator", str(run.start), "--out", str(out),
               "--json", *extra])
    assert rc == 0
    return json.loads(capsys.readouterr().out)


def test_every_identified_parameter_is_within_2_5_sigma_of_the_hidden_truth(
    hidden_run, tmp_path, capsys
) -> None:
    result = fit_json(hidden_run, tmp_path, capsys)
    truth = Film(hidden_run.truth, 0.05)  # the [sim] damping ratio of configs/sim.toml
    params = result["parameters"]
    assert set(params) == set(DEFAULT_FREE)
    identified = [n for n, p in params.items() if p["identified"]]
    assert len(identified) >= 5  # the material's moduli, creep, permittivity and damping
    for name, p in params.items():
        if p["identified"]:
            pull = (p["value"] - truth.value(name)) / p["stderr"]
            assert abs(pull) < 2.5, (name, p, truth.value(name))
        else:  # not identified: the start value, and no σ at all
            assert p["stderr"] is None and p["value"] == p["start"]
    assert result["chi2_red"] < 3 and result["n_points"] > 50


def test_the_fitted_film_predicts_the_plant_at_voltages_not_measured(
    hidden_run, tmp_path, capsys
) -> None:
    fit_json(hidden_run, tmp_path, capsys)
    fitted = FullModel(load_actuator(tmp_path / "fitted.toml"))  # a normal actuator file
    bench = plan_bench(load_bench(hidden_run.config))
    try:
        assert bench.plant is not None
        for v in UNMEASURED_V:
            plant = bench.plant.natural_frequency_Hz(v)
            assert abs(small_signal(fitted, v).frequency_hz - plant) < 0.2
            start = small_signal(bench.model, v).frequency_hz
            assert abs(start - plant) > 0.2  # the start model could not (or the test is void)
    finally:
        bench.close()


def test_the_fit_never_reads_the_plants_film(hidden_run, tmp_path, capsys) -> None:
    """The stored plant film is altered (another draw); the fit's answer is the same."""
    first = fit_json(hidden_run, tmp_path, capsys)
    altered = []
    for name in ("track", "sweep"):
        copy = tmp_path / f"{name}-altered.h5"
        shutil.copy(getattr(hidden_run, name), copy)
        with h5py.File(copy, "r+") as f:
            assert f.attrs["plant_actuator"]  # the plant's film was recorded
            f.attrs["plant_actuator"] = hidden_film_text(
                hidden_run.start.read_text(encoding="utf-8"), seed=999, spread=0.2
            )
        altered.append(str(copy))
    second = fit_json(hidden_run, tmp_path, capsys, sessions=altered, name="again.toml")
    for name, p in first["parameters"].items():
        assert second["parameters"][name] == p
    assert second["chi2_red"] == first["chi2_red"]


def test_fitted_file_keeps_the_start_file_and_records_the_fit(hidden_run, tmp_path, capsys):
    result = fit_json(hidden_run, tmp_path, capsys)
    text = (tmp_path / "fitted.toml").read_text(encoding="utf-8")
    start = hidden_run.start.read_text(encoding="utf-8")
    assert text.startswith(start.split("[material]")[0])  # comments and geometry unchanged
    import tomllib

    fit = tomllib.loads(text)["fit"]
    assert fit["sessions"] == [str(hidden_run.track), str(hidden_run.sweep)]
    assert len(fit["sha256"]) == 2 and all(len(h) == 64 for h in fit["sha256"])
    for name, p in result["parameters"].items():
        if p["identified"] and PARAMETERS[name].field is not None:
            assert fit["stderr"][name] == pytest.approx(p["stderr"], rel=1e-2)
            assert tomllib.loads(text)["material"][name] == pytest.approx(p["value"], rel=1e-5)
        elif not p["identified"]:
            assert name not in fit["stderr"] and name in fit["not_identified"]
    assert fit["damping_ratio"] == pytest.approx(result["parameters"]["damping_ratio"]["value"])
    assert np.isfinite(fit["chi2_red"])


def test_a_campaign_folder_is_read_and_its_empty_sessions_skipped(hidden_run, tmp_path, capsys):
    """A folder of sessions gives the same fit as its files named one by one; a session in
    it without any quantity (a run that measured nothing) is skipped with a note."""
    from labrig.session.store import SessionWriter

    named = fit_json(hidden_run, tmp_path, capsys, name="named.toml")
    folder = tmp_path / "campaign"
    folder.mkdir()
    shutil.copy(hidden_run.track, folder / "a-track.h5")
    shutil.copy(hidden_run.sweep, folder / "b-sweep.h5")
    with SessionWriter(folder / "c-empty.h5", backend="sim", config_text="[daq]\n\n[sweep]\n",
                       sample_rate_Hz=5000.0,
                       actuator_text=hidden_run.start.read_text(encoding="utf-8")):
        pass
    out = tmp_path / "folder.toml"
    rc = main(["model", "fit", str(folder), "--actuator", str(hidden_run.start), "--out",
               str(out), "--json"])
    captured = capsys.readouterr()
    assert rc == 0 and "skipped" in captured.err and "c-empty.h5" in captured.err
    result = json.loads(captured.out)
    assert result["skipped"] == [str(folder / "c-empty.h5")]
    for name, p in named["parameters"].items():
        assert result["parameters"][name]["value"] == pytest.approx(p["value"], rel=1e-9)
