"""`labrig export` and `labrig replay --points`."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import h5py
import numpy as np
import pytest

from labrig.cli import main
from labrig.session.codes import FILL_CODE, RawScale
from labrig.session.records import POINT_FIELDS, Point
from labrig.session.store import RAW_CHANNELS, SessionWriter

RATE_HZ = 1000.0
SCALES = {
    "drive_V": RawScale(0.6103515625),
    "hv_monitor_V": RawScale(0.6103515625),
    "current_monitor_A": RawScale(6.103515625e-07),
    "displacement_m": RawScale(3.0517578125e-07, 2e-3),
}
UNITS = {"Hz", "V", "m", "rad", "s", "A"}


@pytest.fixture
def session_path(tmp_path: Path) -> Path:
    """A format-2 session of 3 s: raw as 16-bit codes, three points, two events."""
    path = tmp_path / "s.h5"
    w = SessionWriter(
        path, backend="sim", config_text="", sample_rate_Hz=RATE_HZ, raw_scales=SCALES
    )
    t = np.arange(3000) / RATE_HZ
    disp = 2e-3 + 1e-4 * np.sin(2 * np.pi * 5 * t)
    disp[1500] = np.nan  # an invalid laser reading
    w.append_raw(
        np.full(3000, 2150.0), 2150 + 150 * np.sin(2 * np.pi * 5 * t), 1e-5 * np.cos(t), disp
    )
    for i, f in enumerate((230.0, 240.0, 250.0)):
        w.append_point(
            Point(f, 2150, 150, 1e-5 * (i + 1), -1.0, 0, 0, 1e-8, 0.1, 0.2, 900 * i, 900 * i + 500)
        )
    w.append_event(0.5, "warning", "230.000 Hz: not settled within 5 s; measuring anyway")
    w.append_event(2.5, "info", "late")
    w.close("success")
    return path


def _rows(path: Path) -> list[dict[str, str]]:
    with open(path, newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def test_points_csv_has_units_in_the_header(session_path: Path, tmp_path: Path, capsys) -> None:
    out = tmp_path / "out.csv"
    assert main(["export", str(session_path), "--points", "--out", str(out)]) == 0
    rows = _rows(out)
    header = list(rows[0])
    assert header == list(POINT_FIELDS)
    with_units = [h for h in header if not h.endswith("_index")]  # indices are counts
    assert all(h.rpartition("_")[2] in UNITS for h in with_units), header
    assert [float(r["frequency_Hz"]) for r in rows] == [230.0, 240.0, 250.0]
    assert float(rows[1]["amplitude_m"]) == 2e-5


def test_raw_slice_from_1_to_2_s_is_that_slice_of_the_file(
    session_path: Path, tmp_path: Path
) -> None:
    """Checked against /raw read here with h5py: codes × scale_factor + add_offset."""
    out = tmp_path / "raw.csv"
    assert (
        main(["export", str(session_path), "--raw", "--from-s", "1", "--to-s", "2", "--out",
              str(out)])
        == 0
    )
    rows = _rows(out)
    assert list(rows[0]) == ["time_s", *RAW_CHANNELS]
    assert len(rows) == 1000
    assert float(rows[0]["time_s"]) == 1.0 and float(rows[-1]["time_s"]) == 1.999
    with h5py.File(session_path, "r") as f:
        for name in RAW_CHANNELS:
            ds = f["raw"][name]
            codes = ds[1000:2000]
            expected = codes * ds.attrs["scale_factor"] + ds.attrs["add_offset"]
            expected[codes == FILL_CODE] = np.nan
            got = np.array([float(r[name]) if r[name] else np.nan for r in rows])
            assert np.array_equal(got, expected, equal_nan=True), name
    assert rows[500]["displacement_m"] == ""  # the invalid reading stays empty, not a number


def test_events_json_within_a_time_window(session_path: Path, capsys) -> None:
    assert main(["export", str(session_path), "--events", "--to-s", "1", "--json"]) == 0
    events = json.loads(capsys.readouterr().out)
    assert [e["kind"] for e in events] == ["warning"]


@pytest.mark.parametrize(
    ("argv", "says"),
    [
        (["--raw", "--from-s", "2", "--to-s", "9"], "outside the recording (0–3 s"),
        (["--raw", "--from-s", "2", "--to-s", "1"], "from must be below to"),
        (["--out", "missing/out.csv"], "does not exist"),
    ],
)
def test_bad_input_one_line_exit_2_nothing_written(
    session_path: Path, tmp_path: Path, capsys, argv: list[str], says: str
) -> None:
    out = tmp_path / "x.csv"
    argv = [a.replace("missing/", str(tmp_path / "missing") + "/") for a in argv]
    full = ["export", str(session_path), *argv]
    if "--out" not in argv:
        full += ["--out", str(out)]
    assert main(full) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and says in err[0]
    assert not out.exists() and not list(tmp_path.glob(".x.csv.*"))


def test_a_missing_session_is_named(tmp_path: Path, capsys) -> None:
    assert main(["export", str(tmp_path / "none.h5")]) == 2
    assert "none.h5: no such file" in capsys.readouterr().err


def test_a_campaign_folder_exports_as_one_table_naming_each_session(
    session_path: Path, tmp_path: Path, capsys
) -> None:
    import shutil

    folder = tmp_path / "campaign-20261216-120000"
    folder.mkdir()
    for name in ("sweep-01.h5", "sweep-02.h5"):
        shutil.copy(session_path, folder / name)
    (folder / "summary.csv").write_text("not a session\n", encoding="utf-8")
    out = tmp_path / "all.csv"
    assert main(["export", str(folder), "--points", "--out", str(out)]) == 0
    rows = _rows(out)
    assert list(rows[0]) == ["session", *POINT_FIELDS]
    assert [r["session"] for r in rows] == ["sweep-01.h5"] * 3 + ["sweep-02.h5"] * 3
    assert [float(r["frequency_Hz"]) for r in rows] == [230.0, 240.0, 250.0] * 2
    assert "6 rows from 2 sessions" in capsys.readouterr().err

    assert main(["export", str(folder), "--events", "--from-s", "1", "--json"]) == 0
    events = json.loads(capsys.readouterr().out)
    assert [e["session"] for e in events if e["message"] == "late"] == [
        "sweep-01.h5", "sweep-02.h5"
    ]
    assert all(e["time_s"] >= 1 for e in events)

    assert main(["export", str(folder), "--raw", "--out", str(tmp_path / "raw.csv")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--raw exports one session; this folder holds 2" in err[0]
    assert not (tmp_path / "raw.csv").exists()
    empty = tmp_path / "empty"
    empty.mkdir()
    assert main(["export", str(empty)]) == 2
    assert "holds no session files" in capsys.readouterr().err


def test_a_raw_export_is_written_in_chunks_with_progress_and_the_same_rows(
    session_path: Path, tmp_path: Path, monkeypatch
) -> None:
    """Chunked reading and writing changes nothing in the file (oracle: the in-memory slice
    through raw_csv) and reports its progress after each chunk."""
    import io

    import labrig.session.export as export
    from labrig.session.store import open_session

    session = open_session(session_path)
    whole = io.StringIO(newline="")
    export.raw_csv(export.raw_slice(session, 0.5, 2.9), whole)
    monkeypatch.setattr(export, "RAW_CHUNK_ROWS", 700)
    calls: list[tuple[int, int]] = []
    out = export.write_raw(
        session, tmp_path / "raw.csv", 0.5, 2.9, lambda done, n: calls.append((done, n))
    )
    assert out.read_bytes().decode("utf-8") == whole.getvalue()
    assert calls == [(700, 2400), (1400, 2400), (2100, 2400), (2400, 2400)]
