"""Session files: the writer's and the reader's protocol at its edges, in-process and fast
(mirrored tests of store.py's mutation testing).

Oracles from outside `labrig.session.store`: HDF5's own behaviour (a byte copy of a file
open for writing still carries the "open for write" flag, so it is read in SWMR mode; a
reader that asks HDF5 for a file lock is refused while someone else holds an exclusive
flock(2), a reader that does not is not; a flipped byte inside a chunk fails its Fletcher-32
checksum), the OS's getrlimit/setrlimit and stat(2), h5py's own error message for an
attribute it cannot store, and the writer's documented rules (docs/recording-format.md:
data are flushed at least every `flush_interval_s`; the final marking is retried while a
reader holds the file and given up at once after a storage failure).
"""

from __future__ import annotations

import errno
import fcntl
import logging
import os
import resource
import shutil
import time
import types
from datetime import datetime, timedelta
from pathlib import Path

import h5py
import numpy as np
import pytest

from labrig.session import store
from labrig.session.errors import StorageError
from labrig.session.records import TRACK_FIELDS, Point, TrackUpdate
from labrig.session.store import SessionFileError, SessionWriter, open_session


class _Disk:
    """What os.statvfs reports for a disk with `free` bytes left (4 kB blocks)."""

    def __init__(self, free: int) -> None:
        self.f_frsize = 4096
        self.f_bavail = free // 4096


FS = 20_000.0


def _writer(path: Path, **kw) -> SessionWriter:
    kw.setdefault("flush_interval_s", 0.0)
    return SessionWriter(path, backend="sim", config_text="[daq]\n", sample_rate_Hz=FS, **kw)


def _point(i: int) -> Point:
    return Point(
        100.0 + i,
        2150.0,
        150.0,
        1e-6 * i,
        0.1,
        1e-8,
        1e-9,
        2e-9 * i,
        0.5,
        1.0,
        i * 100,
        i * 100 + 99,
        150.2,
        0.01 * i,
    )


# -- reading a file still open for writing --------------------------------------------------
def test_a_file_left_open_for_writing_is_read_without_a_file_lock(tmp_path) -> None:
    """A byte copy of a file being written (what a killed writer leaves) is refused by a
    plain open, so the reader opens it in SWMR mode, and without asking for a file lock:
    with another process's exclusive flock on the file (a writer that does lock), a
    locking reader is refused (HDF5: "unable to lock file"), this one reads."""
    path = tmp_path / "s.h5"
    w = _writer(path)
    w.append_raw(*(np.arange(5.0),) * 4)
    w.flush()
    left = tmp_path / "left.h5"
    shutil.copyfile(path, left)
    w.close("success")
    with pytest.raises(OSError, match="already open for write"):
        h5py.File(left, "r", locking=False)
    fd = os.open(left, os.O_RDONLY)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        with pytest.raises(OSError, match="unable to lock file"):
            h5py.File(left, "r", libver="latest", swmr=True, locking=True)
        s = open_session(left)
    finally:
        os.close(fd)
    assert not s.complete
    assert (s.attrs["exit_status"], s.attrs["reason"]) == ("", "")  # "" while open, after a kill
    created = datetime.fromisoformat(s.attrs["created"])
    assert created.utcoffset() == timedelta(0)  # ISO 8601, UTC
    np.testing.assert_array_equal(s.raw["drive_V"], np.arange(5.0))


# -- a corrupted chunk of each table names the file and the dataset -------------------------
@pytest.mark.parametrize("name", ["raw/current_monitor_A", "points", "events", "track"])
def test_a_corrupted_chunk_of_any_table_is_refused_naming_file_and_dataset(tmp_path, name):
    path = tmp_path / "s.h5"
    w = _writer(path, track=True)
    w.append_point(_point(1))
    w.append_event(1.0, "info", "an event")
    w.append_track(TrackUpdate(*(1.0,) * (len(TRACK_FIELDS) - 2), True, 300.0))
    w.append_raw(*(np.linspace(0.0, 1.0, 5000),) * 4)
    w.close("success")
    with h5py.File(path, "r") as f:
        info = f[name].id.get_chunk_info(0)
    data = bytearray(path.read_bytes())
    data[info.byte_offset + info.size // 2] ^= 0xFF
    path.write_bytes(bytes(data))
    with pytest.raises(SessionFileError) as caught:
        open_session(path)
    assert str(caught.value) == (
        f"{path}: /{name}: checksum mismatch (the data were altered after they were written)"
    )


@pytest.mark.parametrize(
    "text",
    [
        "Can't synchronously read data (incorrect metadata checksum after all read attempts)",
        "Can't synchronously read data (data error detected by Fletcher32)",
        "Can't synchronously read data (filter returned failure during read)",
    ],
)
def test_a_checksum_failure_of_hdf5_is_named_a_checksum_mismatch(text) -> None:
    """HDF5 names a failed check in several words: a failed metadata checksum (a chunk
    index of a `libver="latest"` file), the Fletcher-32 filter's own error, the filter
    pipeline's failure (what h5py shows for a flipped byte in a chunk). Each, alone, is a
    checksum mismatch to the user."""

    class Dataset:
        name = "/raw/drive_V"

        def __getitem__(self, key):
            raise OSError(text)

    with pytest.raises(SessionFileError) as caught:
        store._read(Path("s.h5"), Dataset())  # type: ignore[arg-type]
    assert str(caught.value) == (
        "s.h5: /raw/drive_V: checksum mismatch (the data were altered after they were written)"
    )


# -- what cannot be read at all -------------------------------------------------------------
def test_a_path_through_a_file_is_refused_with_the_os_reason(tmp_path) -> None:
    """stat(2) of "file/x" fails with ENOTDIR (not "no such file"): one line, the OS's words."""
    (tmp_path / "file").write_bytes(b"x")
    path = tmp_path / "file" / "x.h5"
    with pytest.raises(SessionFileError) as caught:
        open_session(path)
    assert str(caught.value) == (
        f"{path}: cannot read it ([Errno {errno.ENOTDIR}] {os.strerror(errno.ENOTDIR)}: '{path}')"
    )


def test_a_file_that_cannot_be_opened_for_its_signature_is_one_line(tmp_path, monkeypatch):
    path = tmp_path / "s.h5"
    w = _writer(path)
    w.close("success")

    def refuse(*args, **kwargs):
        raise OSError(errno.EIO, os.strerror(errno.EIO))

    monkeypatch.setattr(store, "open", refuse, raising=False)
    with pytest.raises(SessionFileError) as caught:
        open_session(path)
    assert str(caught.value) == f"{path}: cannot read it ([Errno 5] {os.strerror(errno.EIO)})"


# -- the file-size limit is the process's own -----------------------------------------------
def test_a_finite_file_size_limit_is_read_in_bytes() -> None:
    """setrlimit(RLIMIT_FSIZE) with a finite soft limit (1 TiB, far above anything the
    tests write): `_file_size_limit` returns it as an int; the unlimited limit gives None."""
    soft, hard = resource.getrlimit(resource.RLIMIT_FSIZE)
    limit = 1 << 40
    if hard != resource.RLIM_INFINITY and hard < limit:
        limit = hard
    resource.setrlimit(resource.RLIMIT_FSIZE, (limit, hard))
    try:
        got = store._file_size_limit()
    finally:
        resource.setrlimit(resource.RLIMIT_FSIZE, (soft, hard))
    assert got == limit and type(got) is int


# -- setting up -----------------------------------------------------------------------------
def test_a_failed_set_up_names_what_hdf5_refused(tmp_path, monkeypatch) -> None:
    """The reason is h5py's own message for the attribute it cannot store (found by asking
    h5py directly, in another file)."""
    with h5py.File(tmp_path / "probe.h5", "w") as probe, pytest.raises(TypeError) as refused:
        probe.attrs["bad"] = object()
    why = str(refused.value).strip().splitlines()[0]
    path = tmp_path / "s.h5"
    monkeypatch.setattr(store, "provenance", lambda: {"bad": object()})
    with pytest.raises(StorageError) as caught:
        _writer(path)
    assert str(caught.value) == f"{path}: cannot set up the session file ({why})"
    assert not path.exists()


# -- flushing on time -----------------------------------------------------------------------
class _Clock:
    """A monotonic clock the test moves (the writer reads `time.monotonic`)."""

    def __init__(self) -> None:
        self.now = 1000.0

    def monotonic(self) -> float:
        return self.now


def test_raw_blocks_are_flushed_once_the_interval_has_passed(tmp_path, monkeypatch) -> None:
    """flush_interval_s = 10 s on a clock the test moves: a block appended 5 s after the
    last flush waits in memory; the next, at 10 s, is written with it."""
    clock = _Clock()
    monkeypatch.setattr(
        store, "time", types.SimpleNamespace(monotonic=clock.monotonic, sleep=time.sleep)
    )
    path = tmp_path / "s.h5"
    w = _writer(path, flush_interval_s=10.0)
    clock.now += 5.0
    w.append_raw(*(np.ones(4),) * 4)
    assert len(open_session(path).raw["drive_V"]) == 0
    clock.now += 5.0
    w.append_raw(*(np.ones(3),) * 4)
    assert len(open_session(path).raw["drive_V"]) == 7
    w.close("success")


# -- the final marking ----------------------------------------------------------------------
def _refusing_h5py(times: int, calls: list[str]) -> types.SimpleNamespace:
    """h5py whose File refuses its first `times` openings "r+" (a reader holding the file),
    then opens as h5py does."""

    def file(path, mode="r", **kwargs):
        if mode == "r+" and times > len(calls):
            calls.append(mode)
            raise OSError(errno.EAGAIN, "unable to lock file")
        return h5py.File(path, mode, **kwargs)

    return types.SimpleNamespace(File=file, string_dtype=h5py.string_dtype, Dataset=h5py.Dataset)


def test_the_marking_waits_for_a_reader_holding_the_file(tmp_path, monkeypatch) -> None:
    """The file refused twice at close (a reader holding it): the marking is retried and
    the file ends complete, with its status."""
    path = tmp_path / "s.h5"
    w = _writer(path)
    w.append_point(_point(1))
    calls: list[str] = []
    monkeypatch.setattr(store, "h5py", _refusing_h5py(2, calls))
    w.close("success")
    monkeypatch.undo()
    assert calls == ["r+", "r+"] and w.marked
    s = open_session(path)
    assert s.complete and s.attrs["exit_status"] == "success"


def test_after_a_storage_failure_an_unmarkable_file_is_given_up_at_once(
    tmp_path, monkeypatch, caplog
) -> None:
    """After a storage failure there is no reader to wait for: one refusal ends the
    marking, the StorageError raised is the storage failure, and the marking's own failure
    is logged (debug) with the file and the status."""
    path = tmp_path / "s.h5"
    w = _writer(path)
    w.append_point(_point(1))
    path.unlink()
    with pytest.raises(StorageError, match="removed while recording"):
        w.append_point(_point(2))
    calls: list[str] = []
    monkeypatch.setattr(store, "h5py", _refusing_h5py(20, calls))
    with (
        caplog.at_level(logging.DEBUG, logger="labrig.session.store"),
        pytest.raises(StorageError, match="removed while recording"),
    ):
        w.close("success")
    assert calls == ["r+"] and not w.marked
    assert any(
        r.getMessage().startswith(f"{path}: could not mark the session failed (")
        for r in caplog.records
    )


def test_a_removed_file_cannot_be_marked_and_says_so_in_the_debug_log(tmp_path, caplog):
    """The file removed while recording: closing raises the storage failure and logs the
    marking's own failure (no such file) at debug level."""
    path = tmp_path / "s.h5"
    w = _writer(path)
    w.append_point(_point(1))
    path.unlink()
    with (
        caplog.at_level(logging.DEBUG, logger="labrig.session.store"),
        pytest.raises(StorageError, match="removed while recording"),
    ):
        w.close("success")
    assert not w.marked
    (record,) = [r for r in caplog.records if "could not mark" in r.getMessage()]
    assert record.getMessage().startswith(f"{path}: could not mark the session failed (")
    assert "No such file or directory" in record.getMessage()


# -- the documented layout, as h5py reads it ------------------------------------------------
def test_every_dataset_carries_the_documented_filters_and_grows(tmp_path) -> None:
    """docs/recording-format.md: "Every dataset is chunked with HDF5's filters shuffle, gzip
    (level 4) and Fletcher-32" (the /points_plot copies too); the tables and channels are
    extendible (maxshape None) and start empty; a float channel's fill value is NaN, a code
    channel's the CF `_FillValue` −32768. Read with h5py's own dataset properties."""
    path = tmp_path / "s.h5"
    w = _writer(path, track=True, raw_scales={"drive_V": store.RawScale(1e-3)})
    w.append_raw(*(np.ones(3),) * 4)
    w.append_point(_point(1))
    w.append_event(1.0, "info", "x")
    w.append_track(TrackUpdate(*(1.0,) * (len(TRACK_FIELDS) - 2), True, 300.0))
    w.close("success")
    seen = []
    with h5py.File(path, "r") as f:

        def check(name: str, obj: object) -> None:
            if isinstance(obj, h5py.Dataset):
                seen.append(name)
                assert (obj.compression, obj.compression_opts) == ("gzip", 4), name
                assert obj.shuffle and obj.fletcher32, name

        f.visititems(check)
        for name in ("raw/drive_V", "raw/hv_monitor_V", "points", "events", "track"):
            assert f[name].maxshape == (None,), name
        for name in store.RAW_CHANNELS:  # the chunk the room check counts whole chunks of
            assert f[f"raw/{name}"].chunks == (store._CHUNK,), name
        assert f["raw/drive_V"].dtype == np.int16 and f["raw/drive_V"].fillvalue == -32768
        assert f["raw/drive_V"].attrs["_FillValue"] == -32768
        assert f["raw/hv_monitor_V"].dtype == np.float64
        assert np.isnan(f["raw/hv_monitor_V"].fillvalue)
        assert f["raw/drive_V"].attrs["sample_rate_Hz"] == FS
        assert len(f["track"]) == 1 and len(f["points"]) == 1 and len(f["raw/drive_V"]) == 3
    assert {
        "raw/drive_V",
        "points",
        "events",
        "track",
        "points_plot/frequency_Hz",
        "points_plot/amplitude_m_errors",
    } <= set(seen)
    assert len(seen) == 4 + 3 + 6  # the raw channels, the three tables, the plot's columns


# -- the writer's defaults and its first moments --------------------------------------------
def test_by_default_raw_data_are_flushed_every_half_second(tmp_path, monkeypatch) -> None:
    """docs/recording-format.md: "raw data are flushed at least every 0.5 s". With the
    default interval, on a clock the test moves, a block 0.4 s after the start waits, one
    at 0.5 s is written with it."""
    clock = _Clock()
    monkeypatch.setattr(
        store, "time", types.SimpleNamespace(monotonic=clock.monotonic, sleep=time.sleep)
    )
    path = tmp_path / "s.h5"
    w = SessionWriter(path, backend="sim", config_text="", sample_rate_Hz=FS)
    assert w.flush_interval_s == 0.5
    assert w._raw_bytes_needed() == 0  # nothing pending yet: no room needed for raw data
    clock.now += 0.4
    w.append_raw(*(np.ones(2),) * 4)
    assert len(open_session(path).raw["drive_V"]) == 0
    clock.now += 0.1
    w.append_raw(*(np.ones(2),) * 4)
    assert len(open_session(path).raw["drive_V"]) == 4
    w.close("success")


def test_a_session_without_an_actuator_or_events_is_still_complete(tmp_path) -> None:
    """The actuator texts default to "" (the documented value where the plant simulates
    `actuator`), the folders of a new path are made, no `/track` without tracking, and a
    run without events ends with one stop event at time 0 (the last time seen)."""
    path = tmp_path / "new" / "folders" / "s.h5"
    w = SessionWriter(path, backend="sim", config_text="", sample_rate_Hz=FS)
    w.close("success")
    s = open_session(path)
    assert (s.attrs["actuator"], s.attrs["plant_actuator"]) == ("", "")
    assert s.track is None and s.events == [(0.0, "stop", "success")]


def test_after_a_storage_stop_closing_still_writes_its_stop_event(tmp_path, monkeypatch):
    """The disk full, events refused even from half the reserve: close's own stop event may
    use all of the reserve, so the file still says how the run ended."""
    path = tmp_path / "s.h5"
    w = _writer(path)
    w.append_event(0.5, "info", "before")  # /events' first chunk exists: the stop fits in it
    monkeypatch.setattr(os, "statvfs", lambda p: _Disk(4096))
    with pytest.raises(StorageError, match="the disk is full"):
        w.append_point(_point(1))
    with pytest.raises(StorageError, match="the disk is full"):
        w.append_event(1.0, "info", "refused")
    with pytest.raises(StorageError, match="the disk is full"):
        w.close("success")
    s = open_session(path)
    assert s.attrs["exit_status"] == "failed"
    assert s.stop_message is not None and s.stop_message.startswith("failed: ")
    assert "the disk is full" in s.stop_message


def test_a_failed_set_up_logs_the_failure_with_its_traceback(tmp_path, monkeypatch, caplog):
    monkeypatch.setattr(store, "provenance", lambda: {"bad": object()})
    with (
        caplog.at_level(logging.DEBUG, logger="labrig.session.store"),
        pytest.raises(StorageError),
    ):
        _writer(tmp_path / "s.h5")
    (record,) = [r for r in caplog.records if r.getMessage() == "session write failed"]
    assert isinstance(record.exc_info[1], TypeError)


def test_a_read_error_that_is_no_checksum_failure_is_named_by_the_os() -> None:
    """An I/O error while reading a dataset (HDF5 names the errno) is not called a checksum
    mismatch: the line gives the OS's own words for the errno."""

    class Dataset:
        name = "/points"

        def __getitem__(self, key):
            raise OSError(
                "Can't synchronously read data (file read failed: time = Fri Dec 25, "
                "filename = 's.h5', file descriptor = 5, errno = 5, error message = "
                "'Input/output error', buf = 0x1, total read size = 512, bytes this sub-read "
                "= 512, bytes actually read = 18446744073709551615, offset = 4096)"
            )

    with pytest.raises(SessionFileError) as caught:
        store._read(Path("s.h5"), Dataset())  # type: ignore[arg-type]
    assert str(caught.value) == f"s.h5: /points: {os.strerror(errno.EIO)} [errno 5]"


def test_wiring_an_unexpected_error_while_reading_is_one_line_naming_the_file(
    tmp_path, monkeypatch
) -> None:
    """Wiring (the reader made to fail inside): any error HDF5 or h5py raises while a session
    is read becomes one SessionFileError naming the file and the error's first line."""
    path = tmp_path / "s.h5"
    _writer(path).close("success")

    def broken(path, f):
        raise ValueError("unreadable attribute\nsecond line")

    monkeypatch.setattr(store, "_read_session", broken)
    with pytest.raises(SessionFileError) as caught:
        open_session(path)
    assert str(caught.value) == f"{path}: not a readable session (unreadable attribute)"


def test_a_reader_of_a_growing_file_sees_exactly_the_rows_written(tmp_path) -> None:
    """While the file is written (and if the writer were killed now), /points and /events
    hold exactly the rows appended so far: no blank row, not even a last one."""
    path = tmp_path / "s.h5"
    w = _writer(path)
    for i in range(1, 4):
        w.append_point(_point(i))
        w.append_event(float(i), "info", f"point {i}")
        s = open_session(path)
        assert s.point_records() == [_point(k) for k in range(1, i + 1)]
        assert [m for _, _, m in s.events] == [f"point {k}" for k in range(1, i + 1)]
    w.close("success")


def test_after_a_storage_stop_points_stay_refused_when_room_comes_back(tmp_path, monkeypatch):
    """Recording stopped for a full disk stays stopped: with room again, a point is still
    refused with the same failure (only the run's events may follow)."""
    path = tmp_path / "s.h5"
    w = _writer(path)
    monkeypatch.setattr(os, "statvfs", lambda p: _Disk(4096))
    with pytest.raises(StorageError, match="the disk is full") as first:
        w.append_point(_point(1))
    monkeypatch.setattr(os, "statvfs", lambda p: _Disk(1 << 30))
    with pytest.raises(StorageError) as again:
        w.append_point(_point(2))
    assert again.value is first.value
    w.append_event(1.0, "ending", "after the stop")
    with pytest.raises(StorageError):
        w.close("success")
    s = open_session(path)
    assert len(s.points) == 0 and s.events[0][2] == "after the stop"


def test_a_message_cut_inside_a_character_reads_back_with_the_replacement_character(tmp_path):
    """/events' message is 240 bytes of UTF-8: "a" then 200 "é" (2 bytes each) is cut after
    the first byte of the 120th "é"; reading decodes what is left, the broken character as
    U+FFFD (Python's "replace" handler), instead of refusing the file."""
    path = tmp_path / "s.h5"
    w = _writer(path)
    w.append_event(1.0, "info", "a" + "é" * 200)
    w.close("success")
    (_, _, message), _stop = open_session(path).events
    assert message == "a" + "é" * 119 + "\ufffd"


def test_the_clipped_count_adds_up_over_flushes(tmp_path) -> None:
    """Codes of 1 mV hold ±32.767 V: 2 values beyond in one flush and 1 in the next are 3
    clipped values in all (the count is the session's, not the last flush's)."""
    w = _writer(tmp_path / "s.h5", raw_scales={"drive_V": store.RawScale(1e-3)})
    w.append_raw(np.array([40.0, -40.0, 1.0]), *(np.ones(3),) * 3)
    w.append_raw(np.array([50.0, 0.0]), *(np.ones(2),) * 3)
    w.close("success")
    assert w.clipped == 3


# -- room for the /track rows ---------------------------------------------------------------
def test_a_flush_needs_room_for_the_track_chunk_it_starts_too(tmp_path, monkeypatch) -> None:
    """HDF5's chunked storage: the first row of a /track chunk allocates the whole chunk,
    1024 rows × 121 bytes (uncompressed, the worst case) = 124 kB, nearly the 128 kB
    reserve. The room check before a flush counts it: exactly that plus the reserve free is
    enough, one 4 kB block less stops the recording cleanly (the file is marked failed),
    instead of HDF5 running out of disk inside the flush."""
    row = TrackUpdate(*(1.0,) * (len(TRACK_FIELDS) - 2), True, 300.0)
    chunk = 1024 * store.TRACK_DTYPE.itemsize
    w = _writer(tmp_path / "ok.h5", track=True, flush_interval_s=3600.0)
    full = tmp_path / "full.h5"
    v = _writer(full, track=True, flush_interval_s=3600.0)
    w.append_track(row)
    assert w._raw_bytes_needed() == chunk
    monkeypatch.setattr(os, "statvfs", lambda p: _Disk(chunk + store.RESERVE_BYTES + 4095))
    w.flush()
    w.append_track(row)  # inside the open chunk: it is rewritten, one chunk's worth again
    assert w._raw_bytes_needed() == chunk
    w.close("success")
    v.append_track(row)
    monkeypatch.setattr(os, "statvfs", lambda p: _Disk(chunk + store.RESERVE_BYTES - 4096))
    with pytest.raises(StorageError, match="the disk is full"):
        v.flush()
    with pytest.raises(StorageError, match="the disk is full"):
        v.close("success")
    s = open_session(full)
    assert s.attrs["exit_status"] == "failed" and s.complete and len(s.track) == 0


def test_a_file_hdf5_cannot_open_is_refused_with_hdf5s_reason(tmp_path) -> None:
    """A signature at a user-block offset and nothing valid behind it: the line names the
    file and HDF5's own reason for refusing it (h5py's error, asked directly)."""
    path = tmp_path / "ub.h5"
    path.write_bytes(bytes(1024) + b"\x89HDF\r\n\x1a\n" + bytes(200))
    with pytest.raises(OSError) as direct:
        h5py.File(path, "r", locking=False)
    with pytest.raises(SessionFileError) as caught:
        open_session(path)
    assert str(caught.value) == f"{path}: not a readable HDF5 file ({store._why(direct.value)})"
    assert "unknown error" not in str(caught.value)


@pytest.mark.parametrize("size", [12, 13])
def test_a_file_too_short_for_a_superblock_is_one_line(tmp_path, size) -> None:
    """The HDF5 signature and a version-0 byte, then the file ends before byte 13 (the
    size of offsets in a version-0/1 superblock): one line, not a traceback (this used to
    raise IndexError)."""
    path = tmp_path / "short.h5"
    path.write_bytes((b"\x89HDF\r\n\x1a\n" + bytes(8))[:size])
    assert store._superblock_end(path.read_bytes()) is None
    with pytest.raises(SessionFileError, match=r"short\.h5: not a readable HDF5 file \("):
        open_session(path)


def test_a_locking_reader_does_not_keep_the_file_unmarked(tmp_path) -> None:
    """A reader that locks (h5py's default: a shared flock while it has the file open)
    holds the file when the writer closes: the marking opens it without asking for a lock,
    so the file still ends complete (a locking open for writing would be refused for as
    long as the reader holds it)."""
    path = tmp_path / "s.h5"
    w = _writer(path)
    w.append_point(_point(1))
    fd = os.open(path, os.O_RDONLY)
    try:
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
        w.close("success")
    finally:
        os.close(fd)
    assert w.marked and open_session(path).attrs["exit_status"] == "success"


def test_a_close_failing_inside_hdf5_marks_the_file_failed(tmp_path, monkeypatch) -> None:
    """HDF5's close itself fails once (EIO): the writer recovers, and the file is marked
    failed with the I/O error in the reason, not with the status the caller asked for."""
    path = tmp_path / "s.h5"
    w = _writer(path)
    w.append_point(_point(1))
    real = w._h5.close
    state = {"fail": True}

    def flaky() -> None:
        if state.pop("fail", False):
            raise OSError(errno.EIO, os.strerror(errno.EIO))
        real()

    monkeypatch.setattr(w._h5, "close", flaky)
    with pytest.raises(StorageError, match="Input/output error"):
        w.close("success")
    s = open_session(path)
    assert s.attrs["exit_status"] == "failed" and "Input/output error" in s.attrs["reason"]


def test_a_session_read_back_knows_its_file(tmp_path) -> None:
    """The Session names the file it was read from (as given: a str becomes that Path)."""
    path = tmp_path / "s.h5"
    _writer(path).close("success")
    assert open_session(str(path)).path == path


def test_a_sample_rate_below_one_hertz_is_a_rate(tmp_path) -> None:
    """docs/recording-format.md: `sample_rate_Hz` must be "a finite number > 0": 0.5 Hz
    (a slow logger) is read, not refused."""
    path = tmp_path / "s.h5"
    SessionWriter(path, backend="sim", config_text="", sample_rate_Hz=0.5).close("success")
    assert open_session(path).sample_rate_Hz == 0.5


def test_a_file_that_cannot_be_marked_is_one_storage_error(tmp_path, monkeypatch) -> None:
    """No storage failure, but the marking refused every time (a reader that never lets go):
    close gives up after its retries and raises one StorageError saying the session could
    not be marked; until then the writer had not marked it."""
    path = tmp_path / "s.h5"
    w = _writer(path)
    assert not w.marked
    calls: list[str] = []
    monkeypatch.setattr(store, "h5py", _refusing_h5py(100, calls))
    monkeypatch.setattr(
        store, "time", types.SimpleNamespace(monotonic=time.monotonic, sleep=lambda s: None)
    )
    with pytest.raises(StorageError, match=r"s\.h5: could not mark the session success \("):
        w.close("success")
    assert len(calls) == 20 and not w.marked


def test_no_room_to_start_is_the_disk_full_line(tmp_path, monkeypatch) -> None:
    """Less than twice the reserve free when the session is created: the one line is the
    room check's own (the disk is full, with the figures), and no file is left."""
    monkeypatch.setattr(os, "statvfs", lambda p: _Disk(store.RESERVE_BYTES))
    path = tmp_path / "s.h5"
    with pytest.raises(StorageError) as caught:
        _writer(path)
    assert str(caught.value) == (
        f"{path}: the disk is full (128 kB free, about 256 kB needed to go on); recording stopped"
    )
    assert not path.exists()
