"""Session files held to conventions from outside `labrig.session.store`, all in-process
and fast (the mirrored tests mutation testing runs for store.py).

The oracles: HDF5's file format (the superblock's end-of-file address is the size of a
closed file; a user block is 512·2^k bytes), the CF conventions for packed data
(value = code · scale_factor + add_offset, `_FillValue` for no value), NeXus NXdata
(`signal`, `axes`, `<signal>_errors`), HDF5's chunked storage (a row at a chunk boundary
allocates a whole chunk), the OS's own `strerror`, `getrlimit` and `dup2`, and the
documented layout (docs/recording-format.md).
"""

from __future__ import annotations

import errno
import logging
import os
import resource
import struct
from collections.abc import Callable
from pathlib import Path

import h5py
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from labrig.session import store
from labrig.session.codes import FILL_CODE, RawScale
from labrig.session.errors import StorageError
from labrig.session.records import POINT_FIELDS, TRACK_FIELDS, Point, TrackUpdate
from labrig.session.store import (
    RESERVE_BYTES,
    SessionFileError,
    SessionWriter,
    open_session,
)

FS = 20_000.0
CHUNK = 16384  # the raw datasets' chunk (documented layout)


def _point(i: int) -> Point:
    return Point(100.0 + i, 2150.0, 150.0, 1e-6 * i, 0.1, 1e-8, 1e-9, 2e-9 * i, 0.5, 1.0,
                 i * 100, i * 100 + 99, 150.2, 0.01 * i)


def _writer(path: Path, **kw) -> SessionWriter:
    kw.setdefault("flush_interval_s", 0.0)
    return SessionWriter(path, backend="sim", config_text="[daq]\n", sample_rate_Hz=FS, **kw)


class _Disk:
    """What os.statvfs reports for a disk with `free` bytes left (4 kB blocks)."""

    def __init__(self, free: int) -> None:
        self.f_frsize = 4096
        self.f_bavail = free // 4096


# -- one-line messages and small helpers ---------------------------------------------------
def test_why_names_the_errno_as_the_os_does() -> None:
    text = "Unable to write (file write failed: errno = 28, error message = 'x')\nmore"
    assert store._why(OSError(text)) == f"{os.strerror(28)} [errno 28]"
    assert store._why(None) == "unknown error"
    assert store._why(RuntimeError("\n  \n  first line  \nsecond")) == "first line"
    assert store._why(KeyError()) == "KeyError"  # no text: the exception's kind
    assert store._why(ValueError("x" * 300)) == "x" * 200


def test_with_adds_the_failure_once() -> None:
    fail = StorageError("disk full")
    assert store._with("stopped", None) == "stopped"
    assert store._with("stopped; disk full", fail) == "stopped; disk full"
    assert store._with("stopped", fail) == "stopped; disk full"
    assert store._with("", fail) == "disk full"


def test_retry_calls_until_it_succeeds_at_most_attempts_times() -> None:
    calls: list[int] = []

    def fails_twice() -> None:
        calls.append(1)
        if len(calls) < 3:
            raise OSError("busy")

    assert store._retry(fails_twice) and len(calls) == 3
    calls.clear()
    assert not store._retry(lambda: (calls.append(1), 1 / 0)) and len(calls) == 3
    calls.clear()
    assert not store._retry(lambda: (calls.append(1), 1 / 0), attempts=5) and len(calls) == 5


def test_repoint_makes_a_descriptor_write_to_the_target(tmp_path) -> None:
    """dup2's semantics: after `_repoint(fd, b)`, writes through fd land in b."""
    a, b = tmp_path / "a", tmp_path / "b"
    a.write_bytes(b"")
    b.write_bytes(b"")
    fd = os.open(a, os.O_RDWR)
    try:
        open_before = len(os.listdir("/proc/self/fd"))
        assert store._repoint(fd, str(b)) is True
        assert len(os.listdir("/proc/self/fd")) == open_before  # the replacement is closed
        os.write(fd, b"hello")
    finally:
        os.close(fd)
    assert b.read_bytes() == b"hello" and a.read_bytes() == b""
    assert store._repoint(fd, str(tmp_path / "missing")) is False
    open_before = len(os.listdir("/proc/self/fd"))
    assert store._repoint(-1, str(b)) is False  # dup2 refuses (EBADF)
    assert len(os.listdir("/proc/self/fd")) == open_before  # and the replacement is closed


def test_row_bytes_is_a_whole_chunk_at_each_chunk_boundary(tmp_path) -> None:
    with h5py.File(tmp_path / "c.h5", "w") as f:
        chunked = f.create_dataset("a", shape=(0,), maxshape=(None,), dtype="f8", chunks=(64,))
        plain = f.create_dataset("b", shape=(4,), dtype="i2")  # contiguous: no chunks
        assert [store._row_bytes(n, chunked) for n in (0, 1, 63, 64, 128)] == [512, 0, 0, 512,
                                                                                  512]
        assert store._row_bytes(3, plain) == 2 and store._row_bytes(0, plain) == 2


def test_units_come_from_the_names_and_values_read_back_plain() -> None:
    assert [store._unit(n) for n in ("frequency_Hz", "dc_V", "amplitude_m", "phase_rad",
                                     "settle_s", "current_A", "start_index", "q")] == [
        "Hz", "V", "m", "rad", "s", "A", "", ""]
    assert store._plain(b"abc") == "abc" and type(store._plain(np.float64(2.5))) is float
    assert store._plain(np.int64(3)) == 3 and type(store._plain(np.int64(3))) is int
    assert store._plain([1]) == [1]


def test_the_file_size_limit_is_the_soft_rlimit() -> None:
    soft, _ = resource.getrlimit(resource.RLIMIT_FSIZE)
    want = None if soft == resource.RLIM_INFINITY else soft
    assert store._file_size_limit() == want


# -- the HDF5 superblock: where a file must end -------------------------------------------
@pytest.mark.parametrize("libver", ["earliest", "latest"])
@pytest.mark.parametrize("userblock", [0, 512, 2048])
def test_the_superblock_end_of_a_closed_file_is_its_size(tmp_path, libver, userblock) -> None:
    """HDF5 file format: the end-of-file address (absolute, the user block included) is the
    size of a closed file (superblock v0 for "earliest", v3 for "latest"); such a file is
    opened, not refused as truncated."""
    path = tmp_path / "f.h5"
    with h5py.File(path, "w", libver=libver, userblock_size=userblock) as f:
        f["x"] = np.arange(1000.0)
    data = path.read_bytes()
    head = data[userblock: userblock + 96]
    assert head[:8] == b"\x89HDF\r\n\x1a\n"
    assert head[8] == (0 if libver == "earliest" else 3)
    assert store._superblock_end(head) == len(data)  # absolute: the user block counts
    store._check_bytes(path)  # accepted whole
    if userblock == 0:
        SessionWriter(path.with_name("s.h5"), backend="sim", config_text="",
                      sample_rate_Hz=FS).close("success")
    cut = tmp_path / "cut.h5"
    cut.write_bytes(data[:-1])
    with pytest.raises(SessionFileError, match=rf"truncated: {len(data) - 1} of the "
                                               rf"{len(data)} bytes"):
        store._check_bytes(cut)


def _head(version: int, offsets: int, base: int, eof: int) -> bytes:
    """A superblock head as the HDF5 spec lays it out (v0: addresses from byte 24, v1: 28;
    v2/3: from byte 12), with base address `base` and end-of-file address `eof`."""
    fmt = "<I" if offsets == 4 else "<Q"
    sig = b"\x89HDF\r\n\x1a\n"
    if version >= 2:
        head = sig + bytes([version, offsets, offsets, 0])
    else:
        head = sig + bytes([version, 0, 0, 0, 0, offsets, offsets, 0]) + bytes(8)
        head += bytes(4) if version == 1 else b""
    at = len(head)
    head += struct.pack(fmt, base) + struct.pack(fmt, 0) + struct.pack(fmt, eof)
    assert at == (12 if version >= 2 else 24 if version == 0 else 28)
    return head + bytes(16)


@pytest.mark.parametrize("version", [0, 1, 2, 3])
@pytest.mark.parametrize("offsets", [4, 8])
def test_the_superblock_end_is_read_at_the_specs_offsets(version, offsets) -> None:
    assert store._superblock_end(_head(version, offsets, 512, 4000)) == 4000  # absolute
    assert store._superblock_end(_head(version, offsets, 0, 77)) == 77
    undefined = (1 << (8 * offsets)) - 1
    assert store._superblock_end(_head(version, offsets, 0, undefined)) is None
    assert store._superblock_end(_head(version, offsets, 0, undefined - 1)) == undefined - 1
    short = _head(version, offsets, 0, 77)
    need = (12 if version >= 2 else 24 if version == 0 else 28) + 3 * offsets
    assert store._superblock_end(short[:need]) == 77
    assert store._superblock_end(short[: need - 1]) is None


def test_a_superblock_with_other_offset_sizes_or_too_short_is_not_judged() -> None:
    head = bytearray(_head(2, 8, 0, 77))
    head[9] = 2
    assert store._superblock_end(bytes(head)) is None
    assert store._superblock_end(b"\x89HDF\r\n\x1a\n\x00\x00\x00") is None  # 11 bytes
    head0 = bytearray(_head(0, 4, 0, 77))
    head0[13] = 16
    assert store._superblock_end(bytes(head0)) is None


def test_what_is_not_a_regular_hdf5_file_is_refused_in_one_line(tmp_path) -> None:
    with pytest.raises(SessionFileError, match=r"no such file$"):
        open_session(tmp_path / "none.h5")
    with pytest.raises(SessionFileError, match=r"not a regular file$"):
        open_session(tmp_path)
    (tmp_path / "empty.h5").write_bytes(b"")
    with pytest.raises(SessionFileError, match=r"the file is empty$"):
        open_session(tmp_path / "empty.h5")
    (tmp_path / "text.h5").write_bytes(b"time,amplitude\n" * 200)
    with pytest.raises(SessionFileError, match=r"\(no HDF5 signature\)$"):
        open_session(tmp_path / "text.h5")
    # the signature at 1024 (a 1 kB user block: 512·2^1) is found; a broken file behind it
    (tmp_path / "ub.h5").write_bytes(bytes(1024) + b"\x89HDF\r\n\x1a\n" + bytes(200))
    with pytest.raises(SessionFileError, match="not a readable HDF5 file"):
        open_session(tmp_path / "ub.h5")
    # …but not at 700 (not a user-block size)
    (tmp_path / "odd.h5").write_bytes(bytes(700) + b"\x89HDF\r\n\x1a\n" + bytes(800))
    with pytest.raises(SessionFileError, match="no HDF5 signature"):
        open_session(tmp_path / "odd.h5")


# -- reading: what a session must hold ----------------------------------------------------
@pytest.fixture
def good(tmp_path) -> Path:
    path = tmp_path / "good.h5"
    w = _writer(path, raw_scales={"drive_V": RawScale(1e-3, 0.5)})
    w.append_raw(np.linspace(-1, 1, 300), np.ones(300), np.zeros(300), np.full(300, 1e-6))
    w.append_point(_point(1))
    w.append_point(_point(2))
    w.append_event(0.25, "ending", "ramped (stream): from_hv_V=500 ramp_s=0.25 "
                                   "commanded_hv_V=0 monitor_hv_V=0.5")
    w.close("success", "", {"resonance_Hz": 241.9, "note": None})
    return path


def _edit(path: Path, edit) -> Path:
    with h5py.File(path, "r+") as f:
        edit(f)
    return path


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda f: f.attrs.__setitem__("format_version", 3),
         r"format_version = 3; this labrig reads versions 1, 2$"),
        (lambda f: f.attrs.__setitem__("format", "other"),
         r"format = 'other', expected 'labrig-session': not a labrig session$"),
        (lambda f: f.attrs.__delitem__("format"), r"format = None, expected"),
        (lambda f: (f["raw"].__delitem__("hv_monitor_V"),
                    f["raw"].create_dataset("hv_monitor_V", data=np.ones((2, 2)))),
         r"/raw/hv_monitor_V is not a 1-D dataset$"),
        (lambda f: (f["raw"].__delitem__("hv_monitor_V"),
                    f["raw"].create_dataset("hv_monitor_V", data=np.ones(3, "i2"))),
         r"/raw/hv_monitor_V is neither float nor 16-bit codes with scale_factor$"),
        (lambda f: (f["raw"].__delitem__("hv_monitor_V"),
                    f["raw"].create_dataset("hv_monitor_V", data=np.array([b"a"]))),
         "is neither float nor"),
        (lambda f: f["raw/drive_V"].attrs.__setitem__("scale_factor", 0.0),
         r"/raw/drive_V scale_factor = 0.0, add_offset = 0.5: must be finite, the step "
         r"nonzero$"),
        (lambda f: f["raw/drive_V"].attrs.__setitem__("scale_factor", "x"),
         r"scale_factor = 'x'"),
        (lambda f: f["raw/drive_V"].attrs.__setitem__("sample_rate_Hz", np.nan),
         r"sample_rate_Hz = nan: must be a finite number > 0$"),
        (lambda f: f["raw/drive_V"].attrs.__setitem__("sample_rate_Hz", -5.0),
         r"sample_rate_Hz = -5.0"),
        (lambda f: f["raw/drive_V"].attrs.__setitem__("sample_rate_Hz", "fast"),
         r"sample_rate_Hz = 'fast'"),
        (lambda f: f["raw/drive_V"].attrs.__delitem__("sample_rate_Hz"),
         r"sample_rate_Hz = None"),
        (lambda f: f.__delitem__("events"), r"no /events dataset: not a complete labrig session$"),
        (lambda f: (f.__delitem__("points"),
                    f.create_dataset("points", data=np.zeros(2, [("frequency_Hz", "f8")]))),
         r"/points lacks the field\(s\) dc_V, ac_V, amplitude_m"),
        (lambda f: (f.__delitem__("points"), f.create_group("points")), "no /points dataset"),
        (lambda f: f.create_dataset("track", data=np.zeros(2, [("time_s", "f8")])),
         r"/track lacks the field\(s\) dc_V"),
    ],
)
def test_a_file_lacking_what_a_session_holds_is_refused_in_one_line(good, edit, message) -> None:
    _edit(good, edit)
    with pytest.raises(SessionFileError, match=message) as err:
        open_session(good)
    assert str(err.value).startswith(f"{good}: ") and "\n" not in str(err.value)


def test_a_session_reads_back_as_written(good) -> None:
    s = open_session(good)
    assert s.complete and s.attrs["exit_status"] == "success" and s.sample_rate_Hz == FS
    assert type(s.sample_rate_Hz) is float
    assert s.analysis == {"resonance_Hz": 241.9, "note": "none"}
    assert s.point_records() == [_point(1), _point(2)] and s.track is None
    assert s.ending is not None and s.ending.monitor_hv_V == 0.5
    assert s.stop_message == "success"
    assert s.raw_steps == {"drive_V": 1e-3}
    np.testing.assert_allclose(s.raw["drive_V"], np.linspace(-1, 1, 300), atol=0.5e-3)
    np.testing.assert_array_equal(s.raw["displacement_m"], np.full(300, 1e-6))


def test_the_stored_codes_follow_the_cf_packing_conventions(good) -> None:
    """CF: unpacked = packed · scale_factor + add_offset, `_FillValue` of the packed type."""
    with h5py.File(good, "r") as f:
        ds = f["raw/drive_V"]
        assert ds.dtype == np.int16 and ds.fillvalue == FILL_CODE
        assert ds.attrs["scale_factor"] == 1e-3 and ds.attrs["add_offset"] == 0.5
        assert ds.attrs["_FillValue"] == FILL_CODE and ds.attrs["_FillValue"].dtype == np.int16
        unpacked = ds[()] * ds.attrs["scale_factor"] + ds.attrs["add_offset"]
        assert f["raw/hv_monitor_V"].dtype == np.float64
        assert "scale_factor" not in f["raw/hv_monitor_V"].attrs
        assert np.isnan(f["raw/hv_monitor_V"].fillvalue)
        for name in f["raw"]:
            assert f["raw"][name].chunks == (CHUNK,) and f["raw"][name].fletcher32
            assert f["raw"][name].compression == "gzip" and f["raw"][name].shuffle
            assert f["raw"][name].attrs["sample_rate_Hz"] == FS
    np.testing.assert_allclose(open_session(good).raw["drive_V"], unpacked, rtol=0, atol=1e-15)


def test_a_negative_step_reads_back_and_its_stated_step_is_positive(tmp_path) -> None:
    path = tmp_path / "s.h5"
    w = _writer(path, raw_scales={"displacement_m": RawScale(-1e-9, 1e-6)})
    w.append_raw(*(np.zeros(10),) * 3, np.full(10, 2e-6))
    w.close("success")
    s = open_session(path)
    assert s.raw_steps == {"displacement_m": 1e-9}
    np.testing.assert_allclose(s.raw["displacement_m"], 2e-6, rtol=0, atol=1e-15)


def test_codes_without_add_offset_unpack_with_offset_zero(good) -> None:
    """CF conventions: an absent add_offset is 0 (unpacked = packed · scale_factor)."""
    with h5py.File(good, "r") as f:
        codes = f["raw/drive_V"][()]
    _edit(good, lambda f: f["raw/drive_V"].attrs.__delitem__("add_offset"))
    np.testing.assert_allclose(open_session(good).raw["drive_V"], codes * 1e-3, rtol=0,
                               atol=1e-15)


def test_channels_grown_unequally_by_a_killed_writer_read_as_the_shortest(good) -> None:
    _edit(good, lambda f: f["raw/current_monitor_A"].resize((250,)))
    s = open_session(good)
    assert {len(v) for v in s.raw.values()} == {250}


def test_a_version_1_file_without_the_v2_point_columns_reads(good) -> None:
    def v1(f: h5py.File) -> None:
        f.attrs["format_version"] = 1
        old = f["points"][()]
        names = [n for n in POINT_FIELDS if n not in ("ac_measured_V", "hv_lag_rad")]
        rows = np.zeros(len(old), [(n, old.dtype[n]) for n in names])
        for n in names:
            rows[n] = old[n]
        del f["points"]
        f.create_dataset("points", data=rows)

    s = open_session(_edit(good, v1))
    assert [p.frequency_Hz for p in s.point_records()] == [101.0, 102.0]
    assert np.isnan(s.point_records()[0].ac_measured_V)


def test_a_corrupted_chunk_is_refused_naming_the_dataset(tmp_path) -> None:
    """A Fletcher-32 checksum per chunk: a flipped byte of stored data is refused."""
    path = tmp_path / "s.h5"
    w = _writer(path)
    w.append_raw(*(np.arange(5000.0),) * 4)
    w.close("success")
    with h5py.File(path, "r") as f:
        offset = f["raw/current_monitor_A"].id.get_chunk_info(0).byte_offset
    data = bytearray(path.read_bytes())
    data[offset + 100] ^= 0xFF
    path.write_bytes(bytes(data))
    with pytest.raises(SessionFileError, match=r"/raw/current_monitor_A: checksum mismatch"):
        open_session(path)


# -- writing --------------------------------------------------------------------------------
def test_the_documented_attributes_and_the_points_units(tmp_path) -> None:
    path = tmp_path / "s.h5"
    w = SessionWriter(path, backend="nidaqmx", config_text="c", sample_rate_Hz=FS,
                      actuator_text="a", plant_actuator_text="p", t0="2026-01-02T03:04:05",
                      flush_interval_s=0.0)
    w.append_raw(*(np.ones(3),) * 4)
    w.close("success")
    with h5py.File(path, "r") as f:
        a = {k: store._plain(v) for k, v in f.attrs.items()}
        assert (a["format"], a["format_version"], a["backend"], a["config"]) == (
            "labrig-session", 2, "nidaqmx", "c")
        assert (a["actuator"], a["plant_actuator"], a["complete"]) == ("a", "p", True)
        assert f["raw/drive_V"].attrs["t0"] == "2026-01-02T03:04:05"
        assert f["points"].attrs["units"] == ",".join(store._unit(n) for n in POINT_FIELDS)
        assert f["points"].attrs["units"].startswith("Hz,V,V,m,rad,m,m,m,s,s,,,V,rad")
        assert f["points"].chunks == (64,) and f["events"].chunks == (64,)
        assert "track" not in f
    t0 = _writer(tmp_path / "t.h5")
    t0.close("success")
    with h5py.File(tmp_path / "t.h5", "r") as f:
        assert f["raw/drive_V"].attrs["t0"] == f.attrs["created"]


def test_events_are_cut_to_their_fields_and_the_stop_event_takes_the_last_time(tmp_path):
    path = tmp_path / "s.h5"
    w = _writer(path)
    w.append_event(2.0, "a-very-long-kind-name", "é" * 200)  # 400 bytes of UTF-8
    w.append_event(1.0, "info", "earlier")
    w.close("aborted", "interrupted")
    s = open_session(path)
    (t, kind, msg), second, stop = s.events
    assert (t, kind) == (2.0, "a-very-long-kind")  # 16 bytes
    assert msg == "é" * 120  # 240 bytes: 120 two-byte characters
    assert second == (1.0, "info", "earlier")
    assert stop == (2.0, "stop", "aborted: interrupted")


def test_a_stop_event_that_agrees_is_not_repeated_and_one_that_does_not_is(tmp_path) -> None:
    agree, differ = tmp_path / "a.h5", tmp_path / "d.h5"
    w = _writer(agree)
    w.append_event(1.0, "stop", "failed: over limit")
    w.close("failed", "over limit")
    assert [k for _, k, _ in open_session(agree).events] == ["stop"]
    w = _writer(differ)
    w.append_event(1.0, "stop", "failed: over limit")
    w.close("success")
    s = open_session(differ)
    assert [m for _, _, m in s.events] == ["failed: over limit", "success"]
    assert s.stop_message == "success"


def test_the_context_manager_names_the_exception_in_the_reason(tmp_path) -> None:
    path = tmp_path / "s.h5"
    with pytest.raises(ValueError), _writer(path):
        raise ValueError("boom")
    s = open_session(path)
    assert s.attrs["reason"] == "ValueError: boom" and s.stop_message == "failed: ValueError: boom"
    with pytest.raises(KeyboardInterrupt), _writer(tmp_path / "k.h5"):
        raise KeyboardInterrupt
    k = open_session(tmp_path / "k.h5")
    assert (k.attrs["exit_status"], k.attrs["reason"]) == ("aborted", "interrupted")


def test_a_tracking_session_holds_its_track_rows(tmp_path) -> None:
    path = tmp_path / "s.h5"
    w = _writer(path, track=True)
    rows = [TrackUpdate(*(float(i + k) for k in range(len(TRACK_FIELDS) - 2)), i % 2 == 0,
                        300.0 + i) for i in range(3)]
    for r in rows:
        w.append_track(r)
    w.close("success")
    s = open_session(path)
    assert s.track is not None and s.track.dtype["locked"] == np.bool_
    assert [tuple(x.item() for x in row) for row in s.track] == [r.row() for r in rows]
    plain = _writer(tmp_path / "p.h5")
    with pytest.raises(ValueError, match=r"not created for tracking \(SessionWriter\(track"):
        plain.append_track(rows[0])
    plain.close("success")


def test_raw_blocks_wait_for_the_flush_interval_and_must_match_in_length(tmp_path) -> None:
    path = tmp_path / "s.h5"
    w = _writer(path, flush_interval_s=3600.0)
    w.append_raw(*(np.arange(7.0),) * 4)
    assert len(open_session(path).raw["drive_V"]) == 0  # held until the flush
    assert w.samples == 7
    w.flush()
    assert len(open_session(path).raw["drive_V"]) == 7
    w.append_raw(*(np.arange(3.0),) * 4)
    assert w.samples == 10  # every sample appended, flushed or not
    w.flush()
    with pytest.raises(ValueError, match=r"^raw blocks differ in length$"):
        w.append_raw(np.ones(3), np.ones(3), np.ones(2), np.ones(3))
    w.close("success")
    assert len(open_session(path).raw["drive_V"]) == 10


def test_points_plot_is_nexus_nxdata(good) -> None:
    with h5py.File(good, "r") as f:
        g = f["points_plot"]
        assert f.attrs["default"] == "points_plot"
        assert g.attrs["NX_class"] == "NXdata" and g.attrs["signal"] == "amplitude_m"
        assert g.attrs["axes"] == "frequency_Hz"
        assert [store._plain(x) for x in g.attrs["auxiliary_signals"]] == ["phase_rad"]
        assert g.attrs["title"] == "displacement amplitude against drive frequency"
        np.testing.assert_array_equal(g["amplitude_m_errors"][()], [2e-9, 4e-9])
        np.testing.assert_array_equal(g["frequency_Hz"][()], [101.0, 102.0])
        assert g["frequency_Hz"].attrs["units"] == "Hz"
        assert g["frequency_Hz"].attrs["long_name"] == "frequency (Hz)"
        assert g["hv_lag_rad"].attrs["long_name"] == "hv_lag (rad)"
        assert set(g) == {"frequency_Hz", "amplitude_m", "phase_rad", "ac_measured_V",
                          "hv_lag_rad", "amplitude_m_errors"}


def test_a_session_without_points_gets_no_plot_group(tmp_path) -> None:
    w = _writer(tmp_path / "s.h5")
    w.close("success")
    with h5py.File(tmp_path / "s.h5", "r") as f:
        assert "points_plot" not in f and "default" not in f.attrs


def test_closing_twice_is_harmless_and_a_closed_writer_refuses_more(tmp_path) -> None:
    w = _writer(tmp_path / "s.h5")
    w.close("success")
    w.close("failed", "again")
    assert open_session(tmp_path / "s.h5").attrs["exit_status"] == "success"
    with pytest.raises(StorageError, match=r"s\.h5: the session file is closed$"):
        w.append_raw(*(np.ones(2),) * 4)
    with pytest.raises(StorageError, match="is closed"):
        w.append_point(_point(1))


# -- values round-trip or are flagged -----------------------------------------------------
@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                  HealthCheck.function_scoped_fixture])
@given(values=st.lists(st.one_of(st.floats(-40.0, 40.0), st.just(float("nan"))), min_size=1,
                       max_size=40))
def test_property_stored_values_round_trip_or_are_flagged(tmp_path_factory, values) -> None:
    """Codes of 1 mV step around 0 V hold −32.767 … +32.767 V: a value inside reads back
    within half a step, NaN reads back as NaN, and a value beyond is clipped to the end
    code *and counted* (`clipped`, with a warning): never silently changed, never NaN."""
    step = 1e-3
    path = tmp_path_factory.mktemp("rt") / "s.h5"
    w = _writer(path, raw_scales={"hv_monitor_V": RawScale(step)})
    v = np.asarray(values)
    w.append_raw(np.zeros(len(v)), v, np.zeros(len(v)), np.zeros(len(v)))
    w.close("success")
    got = open_session(path).raw["hv_monitor_V"]
    lo, hi = -32767 * step, 32767 * step
    beyond = np.isfinite(v) & ((v < lo - step / 2) | (v > hi + step / 2))
    assert w.clipped == int(beyond.sum())
    np.testing.assert_array_equal(np.isnan(got), np.isnan(v))
    inside = np.isfinite(v) & ~beyond
    assert np.all(np.abs(got[inside] - v[inside]) <= step / 2 + 1e-12)
    np.testing.assert_allclose(got[beyond], np.clip(v[beyond], lo, hi), rtol=0, atol=1e-12)


def test_a_clipped_value_is_logged_with_its_count(tmp_path, caplog) -> None:
    w = _writer(tmp_path / "s.h5", raw_scales={"drive_V": RawScale(1e-3)})
    with caplog.at_level(logging.WARNING, logger="labrig.session.store"):
        w.append_raw(np.array([-50.0, 0.0, 50.0, 60.0]), *(np.zeros(4),) * 3)
    w.close("success")
    assert w.clipped == 3
    assert any(r.getMessage().endswith(": 3 drive_V values beyond the codes")
               for r in caplog.records)


# -- storage: room for each write ----------------------------------------------------------
def test_a_flush_needs_room_for_whole_new_chunks_plus_the_reserve(tmp_path, monkeypatch):
    """100 pending samples of four float64 channels start one new 16384-sample chunk each:
    4 × 16384 × 8 B = 512 kB, plus the 128 kB reserve. Exactly that much free is enough;
    one 4 kB block less stops the recording with the figures in kB."""
    need = 4 * CHUNK * 8 + RESERVE_BYTES
    w = _writer(tmp_path / "ok.h5", flush_interval_s=3600.0)
    w.append_raw(*(np.ones(100),) * 4)
    monkeypatch.setattr(os, "statvfs", lambda p: _Disk(need))
    w.flush()
    w.close("success")
    w = _writer(tmp_path / "full.h5", flush_interval_s=3600.0)
    w.append_raw(*(np.ones(100),) * 4)
    monkeypatch.setattr(os, "statvfs", lambda p: _Disk(need - 4096))
    with pytest.raises(StorageError, match=rf"the disk is full \({(need - 4096) // 1024} kB "
                                           rf"free, about {need // 1024} kB needed to go on\); "
                                           r"recording stopped$"):
        w.flush()
    with pytest.raises(StorageError, match="the disk is full"):
        w.close("success")
    s = open_session(tmp_path / "full.h5")
    assert s.attrs["exit_status"] == "failed" and len(s.raw["drive_V"]) == 0


def test_samples_filling_the_open_chunk_need_no_new_one(tmp_path, monkeypatch) -> None:
    """After 16 000 samples, 384 more fit the first chunk (no new chunk, but at least one
    chunk is counted: `max(chunks, 1)`), 385 start the second: two chunks' worth."""
    w = _writer(tmp_path / "s.h5", flush_interval_s=3600.0)
    w.append_raw(*(np.ones(16_000),) * 4)
    w.flush()
    w.append_raw(*(np.ones(384),) * 4)
    assert w._raw_bytes_needed() == 4 * CHUNK * 8
    w.append_raw(*(np.ones(1),) * 4)
    assert w._raw_bytes_needed() == 4 * CHUNK * 8
    w.append_raw(*(np.ones(CHUNK),) * 4)  # 16 000 + 385 + 16 384: into a third chunk
    assert w._raw_bytes_needed() == 2 * 4 * CHUNK * 8
    w.flush()
    assert w._raw_bytes_needed() == 0
    w.close("success")
    codes = _writer(tmp_path / "c.h5", raw_scales={"drive_V": RawScale(1e-3)},
                    flush_interval_s=3600.0)
    codes.append_raw(*(np.ones(10),) * 4)
    assert codes._raw_bytes_needed() == CHUNK * (2 + 8 * 3)  # int16 codes: 2 bytes a sample
    codes.close("success")


def test_a_point_at_a_chunk_boundary_needs_its_chunk_and_the_reserve(tmp_path, monkeypatch):
    """The first row of /points starts a 64-row chunk (64 × 112 B); with exactly that plus
    the reserve free it is written; with less it is refused."""
    row = 64 * store.POINT_DTYPE.itemsize
    w, v = _writer(tmp_path / "s.h5"), _writer(tmp_path / "v.h5")
    monkeypatch.setattr(os, "statvfs", lambda p: _Disk(row + RESERVE_BYTES + 4095))
    w.append_point(_point(1))
    w.append_point(_point(2))  # inside the chunk: needs only the reserve
    monkeypatch.setattr(os, "statvfs", lambda p: _Disk(RESERVE_BYTES + 4096))
    w.append_point(_point(3))
    w.close("success")
    assert len(open_session(tmp_path / "s.h5").points) == 3
    monkeypatch.setattr(os, "statvfs", lambda p: _Disk(row + RESERVE_BYTES - 4096))
    with pytest.raises(StorageError, match="the disk is full"):
        v.append_point(_point(1))
    # events still go in from half the reserve after such a stop
    v.append_event(1.0, "info", "still written")
    monkeypatch.setattr(os, "statvfs", lambda p: _Disk(RESERVE_BYTES // 2 - 8192))
    with pytest.raises(StorageError):
        v.append_event(2.0, "info", "no room even for this")
    with pytest.raises(StorageError):
        v.close("success")
    s = open_session(tmp_path / "v.h5")
    assert s.events[0][2] == "still written"


def test_the_file_size_limit_stops_recording_in_one_line(tmp_path, monkeypatch) -> None:
    w = _writer(tmp_path / "s.h5", flush_interval_s=3600.0)
    size = (tmp_path / "s.h5").stat().st_size
    need = 4 * CHUNK * 8
    w.append_raw(*(np.ones(100),) * 4)
    monkeypatch.setattr(store, "_file_size_limit", lambda: size + need + RESERVE_BYTES)
    w.flush()  # exactly at the limit: allowed
    w.append_raw(*(np.ones(CHUNK),) * 4)
    size = (tmp_path / "s.h5").stat().st_size
    limit = size + need + RESERVE_BYTES - 1
    monkeypatch.setattr(store, "_file_size_limit", lambda: limit)
    with pytest.raises(StorageError, match=rf"exceed the file-size limit \({limit // 1024} kB, "
                                           r"ulimit -f\); recording stopped$"):
        w.flush()
    with pytest.raises(StorageError):
        w.close("success")


def test_a_file_replaced_while_recording_is_a_storage_error(tmp_path) -> None:
    path = tmp_path / "s.h5"
    w = _writer(path)
    w.append_raw(*(np.ones(10),) * 4)
    other = tmp_path / "other"
    other.write_bytes(b"x")
    os.replace(other, path)
    with pytest.raises(StorageError, match=r"the file was replaced while recording; recording "
                                           r"stopped$"):
        w.append_raw(*(np.ones(10),) * 4)
    with pytest.raises(StorageError, match="replaced"):
        w.close("success")
    assert path.read_bytes() == b"x"  # the other file is not touched


def _fail_next_flush(
    w: SessionWriter, monkeypatch: pytest.MonkeyPatch, before: Callable[[], None] | None = None
) -> None:
    """The writer's next HDF5 flush fails with EIO (after `before()`, if given); later
    flushes work."""
    real = w._h5.flush
    state = {"fail": True}

    def flaky() -> None:
        if state.pop("fail", False):
            if before is not None:
                before()
            raise OSError(errno.EIO, "Input/output error")
        real()

    monkeypatch.setattr(w._h5, "flush", flaky)


def test_a_write_failing_inside_hdf5_is_one_storage_error_and_the_file_stays_intact(
    tmp_path, monkeypatch
) -> None:
    """An I/O error inside a write (EIO from the flush): the writer re-points the file's
    descriptor, flushes from there, and the file closes marked failed with the reason."""
    path = tmp_path / "s.h5"
    w = _writer(path)
    w.append_raw(*(np.ones(10),) * 4)
    _fail_next_flush(w, monkeypatch)
    with pytest.raises(StorageError, match=r"cannot write the session file \(\[Errno 5\] "
                                           r"Input/output error\)$"):
        w.append_point(_point(1))
    with pytest.raises(StorageError, match="cannot write"):
        w.append_raw(*(np.ones(10),) * 4)
    with pytest.raises(StorageError, match="cannot write"):
        w.close("success")
    assert w.marked
    s = open_session(path)
    assert s.attrs["exit_status"] == "failed" and "Input/output error" in s.attrs["reason"]
    assert len(s.raw["drive_V"]) == 10


def test_a_session_that_cannot_be_set_up_leaves_no_file(tmp_path, monkeypatch) -> None:
    path = tmp_path / "s.h5"
    monkeypatch.setattr(store, "provenance", lambda: {"bad": object()})
    with pytest.raises(StorageError, match=r"s\.h5: cannot set up the session file \("):
        _writer(path)
    assert not path.exists()


def test_after_a_recovered_write_failure_the_ending_still_fits_in_half_the_reserve(
    tmp_path, monkeypatch, caplog
) -> None:
    """An I/O error inside a flush (once): the failure is logged at debug level with its
    traceback, nothing pending is left (it counts for no room any more), so the
    run's ending still goes in from half the reserve; a disk with less than that refuses
    it with the one StorageError, not a crash."""
    path = tmp_path / "s.h5"
    w = _writer(path, flush_interval_s=3600.0, track=True)
    w.append_raw(*(np.ones(10),) * 4)
    _fail_next_flush(w, monkeypatch)
    with caplog.at_level(logging.DEBUG, logger="labrig.session.store"), pytest.raises(
        StorageError
    ):
        w.flush()
    (record,) = [r for r in caplog.records if r.getMessage() == "session write failed"]
    assert record.levelno == logging.DEBUG and record.exc_info[1].errno == errno.EIO
    event = 64 * store.EVENT_DTYPE.itemsize  # the first row of /events starts a chunk
    monkeypatch.setattr(os, "statvfs", lambda p: _Disk(event + RESERVE_BYTES // 2 + 4096))
    w.append_event(1.0, "ending", "ramped (stream): from_hv_V=0 ramp_s=0 commanded_hv_V=0 "
                                  "monitor_hv_V=0")
    monkeypatch.setattr(os, "statvfs", lambda p: _Disk(RESERVE_BYTES // 2))
    for k in range(63):  # inside the chunk: half the reserve is enough
        w.append_event(2.0, "info", f"{k}")
    with pytest.raises(StorageError, match="cannot write the session file"):
        w.append_event(3.0, "info", "no room")
    monkeypatch.setattr(os, "statvfs", lambda p: _Disk(10 * RESERVE_BYTES))
    with pytest.raises(StorageError):
        w.close("success")
    s = open_session(path)
    assert s.ending is not None and s.attrs["exit_status"] == "failed"
    # the block was in HDF5 when its flush failed; the flush from the re-pointed
    # descriptor completed, so the file holds it
    assert len(s.raw["drive_V"]) == 10


def test_a_write_failing_after_the_file_was_replaced_never_writes_into_the_other_file(
    tmp_path, monkeypatch
) -> None:
    """The path is replaced by another file and the next flush fails: the writer must not
    re-point its descriptor at the path (that would write HDF5 metadata into the other
    file); it flushes into /dev/null and closes, and the other file keeps its bytes."""
    path = tmp_path / "s.h5"
    w = _writer(path)
    w.append_raw(*(np.ones(10),) * 4)

    def replace_the_file() -> None:
        other = tmp_path / "other"
        other.write_bytes(b"someone else's data" * 100)
        os.replace(other, path)

    _fail_next_flush(w, monkeypatch, before=replace_the_file)
    with pytest.raises(StorageError, match="Input/output error"):
        w.append_point(_point(1))
    assert path.read_bytes() == b"someone else's data" * 100
    assert not w._h5.id.valid  # closed from /dev/null
    with pytest.raises(StorageError, match="Input/output error"):
        w.append_event(1.0, "info", "after the failure")
    with pytest.raises(StorageError):
        w.close("success")
    assert path.read_bytes() == b"someone else's data" * 100 and not w.marked
