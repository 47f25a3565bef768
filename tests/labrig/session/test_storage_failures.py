"""Storage failures while recording: a full disk, a write HDF5 cannot make, a removed file.

Each must end the run with the drive ramped down, the file marked failed where it can still
be opened, and (from the command line) exit 1 with one line: never a traceback or a crash.

How the disk fills here, unprivileged and in CI: the child process gets a file-size limit
(RLIMIT_FSIZE, `ulimit -f`) of 600 kB with SIGXFSZ ignored, so a write beyond it fails at
the OS with EFBIG exactly where HDF5 would see ENOSPC on a full disk. Where mounting is
permitted (root), `test_recording_onto_a_600_kB_tmpfs` does the same on a real 600 kB
tmpfs.
"""

from __future__ import annotations

import os
import resource
import shutil
import signal
import subprocess
import sys
import tempfile
import textwrap
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from labrig.session.errors import StorageError
from labrig.session.store import SessionFileError, SessionWriter, open_session
from tests.labrig.fast_bench import write_fast_config

ROOT = Path(__file__).parents[3]
#: the issue's sweep; the RLIMIT tests run it on the quicker bench (tests/labrig/fast_bench.py)
SWEEP = ["sweep", "--dc-V", "2150", "--ac-V", "150", "--start-Hz", "200", "--stop-Hz", "300"]
SWEEP += ["--points", "40"]
LIMIT_BYTES = 600 * 1024


def _file_size_limit(limit: int):
    def preexec() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # EFBIG instead of a kill

    return preexec


def _start(args: list[str], prelude: str = "", **popen) -> subprocess.Popen:
    script = textwrap.dedent(f"""
        import sys
        {prelude}
        from labrig.cli import main
        sys.exit(main({args!r}))
    """)
    return subprocess.Popen(
        [sys.executable, "-c", script],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        cwd=ROOT,
        **popen,
    )


@dataclass
class Ran:
    code: int
    stderr: str
    out: Path


#: the free-space and file-size checks disabled: HDF5 itself meets the full "disk"
BLIND = "import labrig.session.store as s; s.SessionWriter._check_room = lambda *a: None"


def _mount_tmpfs(size: str) -> Path | None:
    if os.geteuid() != 0 or shutil.which("mount") is None:
        return None
    folder = Path(tempfile.mkdtemp(prefix="labrig-tmpfs-"))
    done = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(folder)],
        capture_output=True,
        check=False,
    )
    if done.returncode != 0:
        folder.rmdir()
        return None
    return folder


@pytest.fixture(scope="module")
def runs(tmp_path_factory) -> Iterator[dict[str, Ran]]:
    """The recording runs, side by side: on the file-size limit (checked, and with the
    checks disabled), and on a 600 kB tmpfs where one can be mounted."""
    folder = tmp_path_factory.mktemp("storage")
    bench = ["--config", str(write_fast_config(folder))]
    limited = {"preexec_fn": _file_size_limit(LIMIT_BYTES)}
    plans: dict[str, tuple[list[str], str, dict, Path]] = {
        "full": (bench, "", limited, folder / "full.h5"),
        "inside hdf5": (bench, BLIND, limited, folder / "blind.h5"),
    }
    tmpfs = _mount_tmpfs("600k")
    if tmpfs is not None:
        plans["tmpfs"] = (["--sim"], "", {}, tmpfs / "F.h5")
    try:
        started = {
            name: _start([*SWEEP, *extra, "--out", str(out)], prelude, **popen)
            for name, (extra, prelude, popen, out) in plans.items()
        }
        results = {}
        for name, proc in started.items():
            _, err = proc.communicate(timeout=300)
            results[name] = Ran(proc.returncode, err, plans[name][3])
        yield results
    finally:
        if tmpfs is not None:
            subprocess.run(["umount", str(tmpfs)], check=False)
            tmpfs.rmdir()


def _check_one_line_and_marked(ran: Ran) -> None:
    assert ran.code == 1, (ran.code, ran.stderr)  # not 139 (SIGSEGV)
    lines = ran.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in ran.stderr, ran.stderr
    assert lines[0].startswith("labrig sweep: error: recording failed: ")
    assert str(ran.out) in lines[0]
    assert "ramped to 0 V" in lines[0] and "marked failed" in lines[0]
    session = open_session(ran.out)
    assert session.complete and session.attrs["exit_status"] == "failed"
    assert session.stop_message is not None and session.stop_message.startswith("failed: ")
    assert session.ending is not None and session.ending.how == "ramped"


def test_a_full_disk_ends_the_sweep_ramped_with_one_line_and_a_failed_file(runs) -> None:
    """Guards the full disk: recording stops while HDF5 is intact, the drive ramps down,
    the file is closed and marked failed (with its ending), exit 1, one line."""
    ran = runs["full"]
    _check_one_line_and_marked(ran)
    assert "file-size limit" in ran.stderr
    assert ran.out.stat().st_size <= LIMIT_BYTES


def test_a_write_that_fails_inside_hdf5_never_crashes_the_process(runs) -> None:
    """Guards the failure the free-space check cannot see coming (another writer fills the
    disk, an I/O error): HDF5 itself fails to write. Before, that gave a dozen tracebacks
    and SIGSEGV at exit; now exit 1 with one line, and a file that still opens."""
    ran = runs["inside hdf5"]
    assert ran.code == 1, (ran.code, ran.stderr)
    lines = ran.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in ran.stderr, ran.stderr
    assert "File too large" in lines[0] and "ramped to 0 V" in lines[0]
    # what HDF5 left either opens (as at its last good flush) or is refused in one line
    try:
        session = open_session(ran.out)
    except SessionFileError as exc:
        assert str(ran.out) in str(exc) and "\n" not in str(exc)
    else:
        assert session.attrs["exit_status"] in ("", "failed")


def test_recording_onto_a_600_kB_tmpfs(runs) -> None:
    """Guards the issue's own case, on a real full file system where one may be mounted."""
    if "tmpfs" not in runs:
        pytest.skip("mounting a tmpfs is not permitted here (the file-size-limit test covers it)")
    _check_one_line_and_marked(runs["tmpfs"])
    assert "the disk is full" in open_session(runs["tmpfs"].out).attrs["reason"]


def _writer(path: Path) -> SessionWriter:
    return SessionWriter(
        path, backend="sim", config_text="", sample_rate_Hz=20_000.0, flush_interval_s=0.0
    )


def test_a_file_removed_while_recording_is_a_storage_error(tmp_path) -> None:
    """Guards the removed file: without the check the writes go on into a deleted inode and
    the run "succeeds" with nothing on disk."""
    path = tmp_path / "s.h5"
    w = _writer(path)
    w.append_raw(*(np.ones(100),) * 4)
    path.unlink()
    with pytest.raises(StorageError, match="removed while recording"):
        w.append_raw(*(np.ones(100),) * 4)
    with pytest.raises(StorageError, match="removed while recording"):
        w.close("success")
    assert w.closed and not w.marked


class _Interrupting:
    """A value whose conversion raises KeyboardInterrupt: an interrupt mid-append."""

    def __float__(self) -> float:
        raise KeyboardInterrupt


def test_an_append_cut_short_leaves_no_blank_event_row(tmp_path) -> None:
    """Guards /events against an interrupt between the resize and the write of a row (what
    a signal handler that raises could do): the next append takes the row, close trims a
    trailing one, and the last stop event still agrees with the exit status."""
    path = tmp_path / "s.h5"
    w = _writer(path)
    w.append_event(0.1, "info", "first")
    with pytest.raises(KeyboardInterrupt):
        w._append_row("events", (_Interrupting(), b"info", b"torn"))
    w.append_event(0.2, "info", "second")
    with pytest.raises(KeyboardInterrupt):
        w._append_row("events", (_Interrupting(), b"info", b"torn"))
    w.close("aborted", "interrupted")
    s = open_session(path)
    assert [m for _, _, m in s.events] == ["first", "second", "aborted: interrupted"]
    assert s.attrs["exit_status"] == "aborted"


class _Disk:
    """What os.statvfs reports for a disk with `free` bytes left."""

    def __init__(self, free: int) -> None:
        self.f_frsize = 4096
        self.f_bavail = free // 4096


def test_no_room_to_start_writes_no_file(tmp_path, monkeypatch) -> None:
    """Guards "nothing half-written": a disk too full to hold a session refuses it before
    any byte, with a StorageError (exit 1), not a half-made file."""
    monkeypatch.setattr(os, "statvfs", lambda path: _Disk(64 * 1024))
    path = tmp_path / "s.h5"
    with pytest.raises(StorageError, match="the disk is full"):
        _writer(path)
    assert not path.exists()


def test_a_disk_filling_up_stops_recording_but_still_takes_the_ending(tmp_path, monkeypatch):
    """Guards the reserve: once the disk is about full, raw data and points stop, but the
    run's `ending` and `stop` events and the marking still fit."""
    path = tmp_path / "s.h5"
    w = _writer(path)
    w.append_raw(*(np.ones(100),) * 4)
    monkeypatch.setattr(os, "statvfs", lambda p: _Disk(600 * 1024))  # < 4 chunks + reserve
    with pytest.raises(StorageError, match="the disk is full"):
        w.append_raw(*(np.ones(20_000),) * 4)
    with pytest.raises(StorageError):
        w.append_raw(*(np.ones(100),) * 4)
    w.append_event(
        1.0,
        "ending",
        "ramped (stream): from_hv_V=500 ramp_s=0.25 commanded_hv_V=0 monitor_hv_V=0.5",
    )
    w.append_event(1.0, "stop", "failed: recording failed")
    with pytest.raises(StorageError):
        w.close("failed", "recording failed")
    assert w.marked
    s = open_session(path)
    assert s.complete and s.attrs["exit_status"] == "failed" and len(s.raw["drive_V"]) == 100
    assert s.ending is not None and s.stop_message.startswith("failed")
