"""Replay: re-analysis and a re-run through the replay backend reproduce the points.

The `test_determinism_` tests compare a replay with a recording the same code made: they
show the replay is deterministic, not that the points are right (the sweep's accuracy is
held to the plant's truth in tests/labrig/measure)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from labrig.cli import main
from labrig.measure.measurement import run_sweep
from labrig.replay import open_replay, reanalyse, rerun
from labrig.session.store import open_session
from tests.labrig.conftest import quick_sweep


@pytest.fixture
def recorded(sim_bench, tmp_path):
    path = tmp_path / "recorded.h5"
    run_sweep(sim_bench(), quick_sweep(mode="uniform"), path)
    return path


def test_determinism_reanalysis_reproduces_the_recorded_points(recorded) -> None:
    """Determinism, not correctness: the points were recorded by the same analysis code."""
    session = open_session(recorded)
    assert reanalyse(session) == session.point_records()


def test_determinism_rerun_through_the_replay_backend_reproduces_the_points(recorded) -> None:
    """Determinism, not correctness: the recording was made by the same measurement code."""
    original = open_session(recorded).point_records()
    again = rerun(recorded)
    assert len(again) == len(original)
    for a, b in zip(original, again, strict=True):
        assert a.frequency_Hz == b.frequency_Hz and a.start_index == b.start_index
        assert b.amplitude_m == pytest.approx(a.amplitude_m, rel=1e-9)
        assert b.phase_rad == pytest.approx(a.phase_rad, abs=1e-9)


def test_replay_backend_plays_the_recorded_samples(recorded) -> None:
    session = open_session(recorded)
    bench = open_replay(recorded)
    out = np.empty((3, bench.block_size))
    bench.daq.write(np.zeros((1, bench.block_size)))
    bench.daq.start()
    bench.daq.read(out)
    scaled = bench.scale(out)
    n = bench.block_size
    np.testing.assert_allclose(scaled.hv_V, session.raw["hv_monitor_V"][:n], rtol=1e-12)
    np.testing.assert_allclose(
        scaled.displacement_m, session.raw["displacement_m"][:n], rtol=1e-9, atol=1e-15
    )
    bench.daq.seek(len(session.raw["drive_V"]) - n // 2)
    with pytest.raises(Exception, match="end of recording"):
        bench.daq.read(out)
    bench.close()


def test_cli_replay(capsys, recorded) -> None:
    assert main(["replay", str(recorded), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["reproduced"] and data["max_relative_difference"] == 0.0
    assert data["points"] == data["recorded_points"] == 6
    assert main(["replay", str(recorded), "--rerun", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["reproduced"]


def test_cli_replay_of_a_foreign_file_exits_2(capsys, tmp_path) -> None:
    bad = tmp_path / "bad.h5"
    bad.write_text("nope")
    assert main(["replay", str(bad)]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "not a readable HDF5 file" in err


def test_cli_replay_points_prints_a_table_with_units(capsys, recorded) -> None:
    recorded_points = open_session(recorded).point_records()
    assert main(["replay", str(recorded), "--points"]) == 0
    lines = capsys.readouterr().out.splitlines()
    header = lines[0].split()
    assert header[:4] == ["frequency_Hz", "dc_V", "ac_V", "amplitude_m"]
    rows = [line.split() for line in lines[1 : 1 + len(recorded_points)]]
    assert [float(r[0]) for r in rows] == pytest.approx(
        [p.frequency_Hz for p in recorded_points], abs=1e-4
    )
    assert main(["replay", str(recorded), "--points", "--json"]) == 0
    table = json.loads(capsys.readouterr().out)["points_table"]
    assert len(table) == len(recorded_points)
    assert all(row["replay_difference"] == 0.0 for row in table)  # reanalysis is exact
