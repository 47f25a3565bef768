"""Session files: layout, exit statuses, live reading, and survival of SIGKILL."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time

import h5py
import numpy as np
import pytest

from labrig.session.errors import StorageError
from labrig.session.records import Point
from labrig.session.store import SessionFileError, SessionWriter, open_session

FS = 20_000.0


def point(i: int) -> Point:
    return Point(
        100.0 + i,
        2150.0,
        150.0,
        1e-6 * i,
        0.1,
        1e-8,
        1e-9,
        1e-9,
        0.5,
        1.0,
        i * 100,
        i * 100 + 99,
        150.2,
        0.01 * i,
    )


def writer(path, **kw) -> SessionWriter:
    return SessionWriter(
        path, backend="sim", config_text="[daq]\nbackend = 'sim'\n", sample_rate_Hz=FS, **kw
    )


def test_round_trip_of_the_documented_layout(tmp_path) -> None:
    path = tmp_path / "s.h5"
    w = writer(path)
    for k in range(3):
        block = np.arange(1000, dtype=float) + 1000 * k
        w.append_raw(block, block * 2, block * 3, block * 4)
    w.append_point(point(1))
    w.append_event(0.5, "info", "settled")
    w.close("success", "", {"resonance_Hz": 241.9, "q": 30.0, "model_method": "small-signal"})

    with h5py.File(path, "r") as f:
        assert f.attrs["format"] == "labrig-session" and f.attrs["format_version"] == 2
        assert set(f["raw"]) == {"drive_V", "hv_monitor_V", "current_monitor_A", "displacement_m"}
        assert f["raw/drive_V"].attrs["sample_rate_Hz"] == FS
    s = open_session(path)
    assert s.complete and s.attrs["exit_status"] == "success" and s.attrs["backend"] == "sim"
    assert "backend = 'sim'" in s.attrs["config"]
    np.testing.assert_array_equal(s.raw["displacement_m"], np.arange(3000.0) * 4)
    assert s.point_records() == [point(1)]
    # close adds the stop event the writer was not given: the last one always says the status
    assert s.events == [(0.5, "info", "settled"), (0.5, "stop", "success")]
    assert s.analysis["resonance_Hz"] == 241.9 and s.analysis["model_method"] == "small-signal"


@pytest.mark.parametrize(
    ("exc", "status"), [(None, "success"), (KeyboardInterrupt, "aborted"), (ValueError, "failed")]
)
def test_context_manager_records_the_exit_status(tmp_path, exc, status) -> None:
    path = tmp_path / "s.h5"
    try:
        with writer(path) as w:
            w.append_point(point(2))
            if exc is not None:
                raise exc("boom")
    except (KeyboardInterrupt, ValueError):
        pass
    s = open_session(path)
    assert s.complete and s.attrs["exit_status"] == status
    assert len(s.points) == 1


def test_never_overwrites_and_refuses_foreign_files(tmp_path) -> None:
    path = tmp_path / "s.h5"
    writer(path).close("success")
    with pytest.raises(SessionFileError, match="exists already"):
        writer(path)
    other = tmp_path / "other.h5"
    with h5py.File(other, "w") as f:
        f.attrs["format"] = "something-else"
    with pytest.raises(SessionFileError, match="expected 'labrig-session'"):
        open_session(other)
    (tmp_path / "junk.h5").write_text("not hdf5")
    with pytest.raises(SessionFileError, match="not a readable HDF5 file"):
        open_session(tmp_path / "junk.h5")


def test_a_reader_follows_the_file_while_it_is_written(tmp_path) -> None:
    path = tmp_path / "s.h5"
    w = writer(path, flush_interval_s=0.0)
    w.append_raw(*(np.ones(500),) * 4)
    live = open_session(path)
    assert not live.complete and len(live.raw["drive_V"]) == 500
    w.append_raw(*(np.ones(500),) * 4)
    assert len(open_session(path).raw["drive_V"]) == 1000
    w.close("success")


def test_sigkill_mid_session_leaves_a_readable_file(tmp_path) -> None:
    path = tmp_path / "killed.h5"
    script = textwrap.dedent(f"""
        import numpy as np, time
        from labrig.session.store import SessionWriter
        w = SessionWriter({str(path)!r}, backend="sim", config_text="", sample_rate_Hz=20000.0,
                          flush_interval_s=0.1)
        k = 0
        while True:
            w.append_raw(*(np.full(2000, float(k)),) * 4)
            k += 1
            if k == 5:
                print("writing", flush=True)
            time.sleep(0.01)
    """)
    proc = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True)
    assert proc.stdout is not None and proc.stdout.readline().strip() == "writing"
    time.sleep(0.6)
    seen = len(open_session(path).raw["drive_V"])
    time.sleep(0.3)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(timeout=10)
    s = open_session(path)
    assert not s.complete and s.attrs["exit_status"] == ""
    data = s.raw["drive_V"]
    assert len(data) >= seen >= 10_000
    # every block is whole and in order: block k holds the value k
    blocks = data[: len(data) // 2000 * 2000].reshape(-1, 2000)
    np.testing.assert_array_equal(blocks[:, 0], np.arange(len(blocks)))
    assert np.all(blocks == blocks[:, :1])


def test_a_reader_following_the_file_does_not_keep_it_incomplete(tmp_path) -> None:
    path = tmp_path / "s.h5"
    w = writer(path, flush_interval_s=0.0)
    w.append_raw(*(np.ones(100),) * 4)
    follower = subprocess.Popen(
        [
            sys.executable,
            "-c",
            textwrap.dedent(f"""
            import time, h5py
            with h5py.File({str(path)!r}, "r", libver="latest", swmr=True) as f:
                print(len(f["raw/drive_V"]), flush=True)
                time.sleep(3)
        """),
        ],
        stdout=subprocess.PIPE,
        text=True,
    )
    assert follower.stdout is not None and follower.stdout.readline().strip() == "100"
    w.close("success")  # while the other process still has the file open
    assert follower.poll() is None
    follower.wait(timeout=10)
    assert open_session(path).complete


def test_a_failed_last_write_still_marks_the_file_failed(tmp_path, monkeypatch) -> None:
    path = tmp_path / "s.h5"
    w = writer(path)
    w.append_point(point(1))
    w.append_raw(*(np.ones(100),) * 4)

    def disk_full() -> None:
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(w, "_write_pending", disk_full)
    with pytest.raises(StorageError, match="No space left"):
        w.close("success")
    s = open_session(path)
    assert s.complete and s.attrs["exit_status"] == "failed"
    assert "No space left" in s.attrs["reason"] and len(s.points) == 1
    assert s.stop_message is not None and s.stop_message.startswith("failed: ")


def test_an_unwritable_location_is_one_clear_error(tmp_path) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(SessionFileError, match="cannot create the session file"):
        writer(blocker / "s.h5")


def test_a_session_under_a_path_with_spaces_and_accents_opens_while_another_process_holds_it(
    tmp_path,
) -> None:
    """Windows keeps a file busy while any process has it open, and a lab's folder may be
    `C:\\Users\\Zoë\\Mes essais`: a session is written there, then read back (and summarised)
    while another process (HDF5's default file locking, no SWMR, as HDFView or a script
    would open it) holds it open; the writer also closes its file while that process reads."""
    folder = tmp_path / "Zoë's lab" / "enregistrements d'été"
    folder.mkdir(parents=True)
    path = folder / "sweep 2150 V – ü.h5"
    w = writer(path, flush_interval_s=0.0)
    w.append_raw(*(np.ones(100),) * 4)
    holder = subprocess.Popen(
        [sys.executable, "-c", textwrap.dedent("""
            import sys, time, h5py
            with h5py.File(sys.argv[1], "r", libver="latest", swmr=True) as f:
                print(len(f["raw/drive_V"]), flush=True)
                sys.stdin.readline()
        """), str(path)],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, encoding="utf-8",
    )
    try:
        assert holder.stdout is not None and holder.stdout.readline().strip() == "100"
        w.append_point(point(1))
        w.close("success")  # while the other process has it open
        s = open_session(path)
        assert s.complete and s.point_records() == [point(1)]
    finally:
        assert holder.stdin is not None
        holder.stdin.write("\n")
        holder.stdin.flush()
        holder.wait(timeout=20)
    plain = subprocess.Popen(
        [sys.executable, "-c", textwrap.dedent("""
            import sys, h5py
            with h5py.File(sys.argv[1], "r") as f:
                print(f.attrs["exit_status"], flush=True)
                sys.stdin.readline()
        """), str(path)],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, encoding="utf-8",
    )
    try:
        assert plain.stdout is not None and plain.stdout.readline().strip() == "success"
        assert open_session(path).complete  # read while the other process holds it
    finally:
        assert plain.stdin is not None
        plain.stdin.write("\n")
        plain.stdin.flush()
        plain.wait(timeout=20)
    assert plain.returncode == 0 and holder.returncode == 0
