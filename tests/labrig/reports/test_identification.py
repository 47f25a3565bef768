"""`labrig model fit --report DIR`: the residuals, Fig. 3 and a CSV of every point. The
oracle for the CSV is the sessions' own data (the values read back match the fit's)."""

from __future__ import annotations

import csv

import numpy as np

from labrig.cli import main


def test_the_report_holds_every_point_with_the_fitted_models_band(
    hidden_run, tmp_path, capsys
) -> None:
    report = tmp_path / "report"
    rc = main(["model", "fit", str(hidden_run.track), str(hidden_run.sweep), "--actuator",
               str(hidden_run.start), "--out", str(tmp_path / "f.toml"), "--report", str(report)])
    assert rc == 0
    capsys.readouterr()
    for name in ("residuals.png", "fig3.png"):
        data = (report / name).read_bytes()
        assert data.startswith(b"\x89PNG") and len(data) > 10_000
    with open(report / "points.csv", encoding="utf-8") as f:
        rows = list(csv.DictReader(f))
    kinds = {r["data_set"].split(" ")[0] for r in rows}
    assert {"f_track", "stretch", "f_sweep", "q"} <= kinds
    f_track = [r for r in rows if r["data_set"].startswith("f_track")]
    value = np.array([float(r["value"]) for r in f_track])
    fitted = np.array([float(r["fitted_model"]) for r in f_track])
    lo = np.array([float(r["band_68_lo"]) for r in f_track])
    hi = np.array([float(r["band_68_hi"]) for r in f_track])
    assert np.all(np.isfinite(lo) & np.isfinite(hi)) and np.all(hi > lo)
    assert np.all((lo <= fitted) & (fitted <= hi))  # the band is about the fitted model
    # the fitted model lies on the data (well within 0.1 Hz), the start model does not
    start = np.array([float(r["start_model"]) for r in f_track])
    assert np.max(np.abs(fitted - value)) < 0.1 < np.max(np.abs(start - value))


def test_a_report_path_that_is_a_file_is_refused(hidden_run, tmp_path, capsys) -> None:
    target = tmp_path / "taken"
    target.write_text("x")
    rc = main(["model", "fit", str(hidden_run.sweep), "--actuator", str(hidden_run.start),
               "--out", str(tmp_path / "f.toml"), "--report", str(target)])
    assert rc == 2 and "is a file, not a folder" in capsys.readouterr().err
    assert not (tmp_path / "f.toml").exists()
