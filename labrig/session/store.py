"""Recorded sessions: one HDF5 file per sweep, written as the data arrive.

The writer opens the file in HDF5's single-writer/multiple-reader mode (SWMR): readers can
follow it while it grows, and because SWMR writes keep the file consistent at every flush,
a process killed with SIGKILL leaves a file h5py opens, with everything up to the last
flush (at most `flush_interval_s` lost). SWMR forbids changing attributes, so the final
state (`complete`, `exit_status`, `reason`, `/analysis`) is written after a clean close by
reopening the file read-write; a file that was never closed cleanly keeps `complete =
false`. The layout is documented in docs/recording-format.md.
"""

from __future__ import annotations

import contextlib
import errno
import logging
import math
import os
import re
import stat
import struct
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, NoReturn

import h5py
import numpy as np

from labrig.models.errors import ConfigError
from labrig.session.codes import FILL_CODE, RawScale
from labrig.session.errors import StorageError
from labrig.session.provenance import provenance
from labrig.session.records import (
    POINT_FIELDS,
    POINT_FIELDS_V2,
    TRACK_FIELDS,
    Ending,
    ExitStatus,
    Point,
    TrackUpdate,
    point_from_row,
)

log = logging.getLogger(__name__)

FORMAT = "labrig-session"
FORMAT_VERSION = 2
#: Versions this labrig reads (version 1: float64 raw data, no filters).
READABLE_VERSIONS = (1, 2)
RAW_CHANNELS = ("drive_V", "hv_monitor_V", "current_monitor_A", "displacement_m")
POINT_DTYPE = np.dtype([(name, "i8" if name.endswith("_index") else "f8") for name in POINT_FIELDS])
EVENT_DTYPE = np.dtype([("time_s", "f8"), ("kind", "S16"), ("message", "S240")])
TRACK_DTYPE = np.dtype([(name, "?" if name == "locked" else "f8") for name in TRACK_FIELDS])
_CHUNK = 16384
#: HDF5 filters on every dataset of a version-2 file: byte shuffle + gzip (the smallest of
#: the options measured in docs/investigations/2026-12-16-session-size.md) and a Fletcher-32
#: checksum per chunk, so a
#: corrupted chunk is refused when read instead of replayed.
_FILTERS: dict[str, Any] = {
    "shuffle": True,
    "compression": "gzip",
    "compression_opts": 4,
    "fletcher32": True,
}


class SessionFileError(ConfigError):
    """A file is not a readable labrig session (the message says why): bad input, exit 2."""


#: Space kept free beyond what a write needs, so that the file can still be closed and
#: marked failed when the disk fills up.
RESERVE_BYTES = 128 * 1024


class SessionWriter:
    """Appends raw blocks, points and events to a new session file.

    Storage failures. Before each write the writer checks that the file is still the one
    it created and that the disk has room for the write plus `RESERVE_BYTES`; if not, it
    stops writing while HDF5 is still intact, so the file closes cleanly and is marked
    failed. Any other write failure (an I/O error; h5py raises RuntimeError, OSError and
    others) leaves HDF5's cache dirty, and a plain close then fails and crashes the
    process at exit; the writer instead re-points the file's descriptor (at the file
    opened afresh, else at /dev/null) and flushes and closes from there (`_recover`).
    Either way every later call raises the one `StorageError` in `failure`, and `close`
    marks the file failed where the file can still be opened.
    """

    def __init__(
        self,
        path: str | Path,
        *,
        backend: str,
        config_text: str,
        sample_rate_Hz: float,
        actuator_text: str = "",
        plant_actuator_text: str = "",
        t0: str | None = None,
        flush_interval_s: float = 0.5,
        track: bool = False,
        raw_scales: Mapping[str, RawScale] | None = None,
    ) -> None:
        """`track`: the session holds a tracking run; a `/track` table is created (SWMR
        allows no new datasets once the file is being followed). `raw_scales`: the code
        step of each raw channel (`labrig.measure.acquisition.raw_scales`); those channels
        are stored as 16-bit codes, the others as float64. `plant_actuator_text`: the
        virtual plant's own film where it differs from the bench's (`[sim] actuator`), kept
        for the replay; an identification never reads it."""
        self.path = Path(path)
        self._scales = {k: v for k, v in (raw_scales or {}).items() if k in RAW_CHANNELS}
        self.clipped = 0  # finite raw values beyond a channel's codes (clipped when stored)
        if self.path.exists():
            raise SessionFileError(f"{self.path}: exists already; sessions are never overwritten")
        self.flush_interval_s = flush_interval_s
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            # "w-": fail if the file appeared meanwhile (never overwrite, atomically)
            self._h5 = h5py.File(self.path, "w-", libver="latest", locking=False)
        except OSError as exc:
            if exc.errno in _STORAGE_ERRNOS:
                raise StorageError(
                    f"{self.path}: cannot create the session file ({_why(exc)})"
                ) from None
            raise SessionFileError(f"{self.path}: cannot create the session file ({exc})") from None
        self.failure: StorageError | None = None
        self.marked = False
        self.closed = False
        self._hard_failed = False  # HDF5 itself failed: the descriptor was re-pointed
        self._last_flush = time.monotonic()
        self._pending: list[tuple[np.ndarray, ...]] = []
        self._pending_n = 0
        self._track_pending: list[tuple[float | bool, ...]] = []
        self._rows = {"points": 0, "events": 0}  # rows written (a torn append is redone)
        self._last_stop: str | None = None
        self._last_time_s = 0.0
        self.samples = 0
        try:
            self._check_room(RESERVE_BYTES)
            self._create(
                backend, config_text, sample_rate_Hz, actuator_text, plant_actuator_text, t0, track
            )
            info = os.stat(self.path)
        except Exception as exc:  # nothing half-written: the new file goes again
            why = str(self.failure) if self.failure is not None else None
            if why is None:
                self._recover(exc)
            elif self._h5.id.valid:
                with contextlib.suppress(Exception):
                    self._h5.close()
            with contextlib.suppress(OSError):
                self.path.unlink()
            raise StorageError(
                why or f"{self.path}: cannot set up the session file ({_why(exc)})"
            ) from None
        self._identity = (info.st_dev, info.st_ino)

    def _create(
        self,
        backend: str,
        config_text: str,
        sample_rate_Hz: float,
        actuator_text: str,
        plant_actuator_text: str,
        t0: str | None,
        track: bool,
    ) -> None:
        f = self._h5
        created = datetime.now(UTC).isoformat(timespec="seconds")
        for key, value in {
            "format": FORMAT,
            "format_version": FORMAT_VERSION,
            "created": created,
            **provenance(),  # labrig's version and revision, nidaqmx/numpy/scipy/h5py's
            "backend": backend,
            "config": config_text,
            "actuator": actuator_text,
            "plant_actuator": plant_actuator_text,
            "complete": False,
            "exit_status": "",
            "reason": "",
        }.items():
            f.attrs[key] = value
        raw = f.create_group("raw")
        for name in RAW_CHANNELS:
            scale = self._scales.get(name)
            ds = raw.create_dataset(
                name,
                shape=(0,),
                maxshape=(None,),
                dtype="i2" if scale else "f8",
                chunks=(_CHUNK,),
                fillvalue=FILL_CODE if scale else np.nan,
                **_FILTERS,
            )
            ds.attrs["sample_rate_Hz"] = sample_rate_Hz
            ds.attrs["t0"] = t0 or created
            if scale:
                ds.attrs["scale_factor"] = scale.step
                ds.attrs["add_offset"] = scale.offset
                ds.attrs["_FillValue"] = np.int16(FILL_CODE)
        points = f.create_dataset(
            "points", shape=(0,), maxshape=(None,), dtype=POINT_DTYPE, chunks=(64,), **_FILTERS
        )
        points.attrs["units"] = ",".join(_unit(name) for name in POINT_FIELDS)
        f.create_dataset(
            "events", shape=(0,), maxshape=(None,), dtype=EVENT_DTYPE, chunks=(64,), **_FILTERS
        )
        if track:
            f.create_dataset(
                "track",
                shape=(0,),
                maxshape=(None,),
                dtype=TRACK_DTYPE,
                chunks=(1024,),
                **_FILTERS,
            )
        f.swmr_mode = True
        self._raw = [raw[name] for name in RAW_CHANNELS]

    # -- appending ---------------------------------------------------------------------------
    def append_raw(
        self,
        drive_V: np.ndarray,
        hv_monitor_V: np.ndarray,
        current_monitor_A: np.ndarray,
        displacement_m: np.ndarray,
    ) -> None:
        """One block of the four raw channels (all the same length).

        Blocks are held in memory and written at the next flush (at least every
        `flush_interval_s`): one HDF5 write per channel per flush instead of per block, and
        the same guarantee, since only flushed data survive a kill anyway.
        """
        self._usable()
        blocks = (drive_V, hv_monitor_V, current_monitor_A, displacement_m)
        n = len(drive_V)
        if any(len(b) != n for b in blocks):
            raise ValueError("raw blocks differ in length")
        self._pending.append(tuple(np.array(b, dtype=float) for b in blocks))
        self._pending_n += n
        self.samples += n
        self._maybe_flush()

    def append_track(self, update: TrackUpdate) -> None:
        """One row of /track (written with the raw data, at the next flush)."""
        self._usable()
        if "track" not in self._h5:
            raise ValueError(f"{self.path}: not created for tracking (SessionWriter(track=True))")
        self._track_pending.append(update.row())
        self._maybe_flush()

    def append_point(self, point: Point) -> None:
        self._append_row("points", np.array(point.row(), dtype=POINT_DTYPE))  # type: ignore[call-overload]

    def append_event(self, time_s: float, kind: str, message: str) -> None:
        row = (time_s, kind.encode()[:16], message.encode("utf-8")[:240])
        self._append_row("events", row)
        self._last_time_s = max(self._last_time_s, float(time_s))
        if kind == "stop":
            self._last_stop = message

    def _append_row(self, name: str, row: object, last: bool = False) -> None:
        """Write one row at the writer's own count and flush: an append cut short after the
        resize leaves a row the next append overwrites (and `close` trims), never a blank
        row between two real ones.

        After a clean stop (a full disk, HDF5 intact) events are still written from half
        the reserve, so the run's `ending` and `stop` reach the file; `last` (close's own
        stop event) may use all of it."""
        if self._hard_failed or self.closed or (self.failure is not None and name != "events"):
            self._usable()
        if not last:
            need = self._raw_bytes_needed() + _row_bytes(self._rows[name], self._h5[name])
            self._check_room(need, RESERVE_BYTES // 2 if self.failure else RESERVE_BYTES)
        n = self._rows[name]

        def write() -> None:
            ds = self._h5[name]
            if ds.shape[0] < n + 1:
                ds.resize((n + 1,))
            ds[n] = row
            self._rows[name] = n + 1
            self._flush_now()

        self._guarded(write)

    def flush(self) -> None:
        self._usable()
        self._check_room(self._raw_bytes_needed())
        self._guarded(self._flush_now)

    def _flush_now(self) -> None:
        self._write_pending()
        self._h5.flush()
        self._last_flush = time.monotonic()

    def _write_pending(self) -> None:
        if self._track_pending:
            ds = self._h5["track"]
            n = ds.shape[0]
            rows = np.array(self._track_pending, dtype=TRACK_DTYPE)
            ds.resize((n + len(rows),))
            ds[n:] = rows
            self._track_pending.clear()
        if not self._pending:
            return
        start = self._raw[0].shape[0]
        columns = [np.concatenate(col) for col in zip(*self._pending, strict=True)]
        for name, ds, data in zip(RAW_CHANNELS, self._raw, columns, strict=True):
            scale = self._scales.get(name)
            if scale is not None:
                data, clipped = scale.encode(data)
                if clipped:
                    self.clipped += clipped
                    log.warning("%s: %d %s values beyond the codes", self.path, clipped, name)
            ds.resize((start + len(data),))
            ds[start:] = data
        self._pending.clear()
        self._pending_n = 0

    def _maybe_flush(self) -> None:
        if time.monotonic() - self._last_flush >= self.flush_interval_s:
            self.flush()

    # -- storage failures ------------------------------------------------------------------
    def _usable(self) -> None:
        if self.failure is not None:
            raise self.failure
        if self.closed:
            raise StorageError(f"{self.path}: the session file is closed")

    def _raw_bytes_needed(self) -> int:
        """Bytes the next flush may take on disk: whole new chunks per raw channel for the
        pending blocks, and for the pending /track rows (a new 1024-row chunk of /track
        is 124 kB, nearly the whole reserve, so it must be counted too)."""
        return self._pending_raw_bytes() + self._pending_track_bytes()

    def _pending_raw_bytes(self) -> int:
        if not self._pending_n:
            return 0
        start = self._raw[0].shape[0]
        chunks = -(-(start + self._pending_n) // _CHUNK) - (-(-start // _CHUNK))
        itemsize = sum(ds.dtype.itemsize for ds in self._raw)  # uncompressed: the worst case
        return max(chunks, 1) * _CHUNK * itemsize

    def _pending_track_bytes(self) -> int:
        if not self._track_pending:
            return 0
        ds = self._h5["track"]
        start, chunk = ds.shape[0], ds.chunks[0]
        chunks = -(-(start + len(self._track_pending)) // chunk) - (-(-start // chunk))
        return max(chunks, 1) * chunk * ds.dtype.itemsize  # the open chunk is rewritten

    def _check_room(self, need_bytes: int, reserve: int = RESERVE_BYTES) -> None:
        """Stop writing (cleanly) when the file was removed, when the disk is about full,
        or when the file would outgrow the process's file-size limit (`ulimit -f`)."""
        size = 0
        if hasattr(self, "_identity"):
            try:
                info = os.stat(self.path)
            except FileNotFoundError:
                self._stop("the file was removed while recording")
            else:
                if (info.st_dev, info.st_ino) != self._identity:
                    self._stop("the file was replaced while recording")
                size = info.st_size
        limit = _file_size_limit()
        if limit is not None and size + need_bytes + reserve > limit:
            self._stop(f"the file would exceed the file-size limit ({limit // 1024} kB, ulimit -f)")
        try:
            fs = os.statvfs(self.path.parent)
        except (OSError, AttributeError):  # no statvfs (Windows): HDF5's own errors remain
            return
        free = fs.f_bavail * fs.f_frsize
        if free < need_bytes + reserve:
            self._stop(
                f"the disk is full ({free // 1024} kB free, about "
                f"{(need_bytes + reserve) // 1024} kB needed to go on)"
            )

    def _stop(self, why: str) -> NoReturn:
        """Stop writing while HDF5 is still intact; the pending data are dropped."""
        self._pending.clear()
        self._track_pending.clear()
        self._pending_n = 0
        if self.failure is None:
            self.failure = StorageError(f"{self.path}: {why}; recording stopped")
        raise self.failure

    def _guarded(self, write: Callable[[], None]) -> None:
        try:
            write()
        except Exception as exc:
            self._recover(exc)
            assert self.failure is not None
            raise self.failure from None

    def _recover(self, exc: BaseException) -> None:
        """After HDF5 failed to write: flush from a re-pointed descriptor.

        A failed flush leaves dirty entries in HDF5's metadata cache; closing normally then
        tries to write them again, fails, and HDF5 crashes the process at exit. Pointing
        the file's descriptor at the file opened afresh lets the flush complete when the
        old descriptor was at fault: the file is then intact and stays open for `close`.
        When the storage itself refuses (a full disk), the descriptor goes to /dev/null and
        the file is closed from there: it stays as it was at its last good flush.
        """
        self._pending = []
        self._pending_n = 0
        self._track_pending = []
        if self.failure is None:
            self.failure = StorageError(f"{self.path}: cannot write the session file ({_why(exc)})")
        log.debug("session write failed", exc_info=exc)
        try:
            fd = self._h5.id.get_vfd_handle()
        except Exception:  # the file is gone from HDF5 already
            self._hard_failed = True
            return
        if self._same_file() and _repoint(fd, str(self.path)) and _retry(self._h5.flush):
            return
        self._hard_failed = True
        if _repoint(fd, os.devnull):
            _retry(self._h5.flush)
        if not _retry(self._h5.close):
            log.debug("%s: HDF5 could not close the file after a write failure", self.path)

    def _same_file(self) -> bool:
        """Whether the path still names the file this writer created."""
        try:
            info = os.stat(self.path)
        except OSError:
            return False
        return (info.st_dev, info.st_ino) == getattr(self, "_identity", (info.st_dev, info.st_ino))

    # -- closing ---------------------------------------------------------------------------
    def close(
        self, exit_status: ExitStatus, reason: str = "", analysis: dict[str, Any] | None = None
    ) -> None:
        """Write what is pending, close the SWMR file, then mark it complete with its exit
        status and analysis.

        The last `stop` event agrees with the status the file is marked with (one is added
        when it does not). After a storage failure the status is "failed" with the failure
        in the reason, the file is marked where it can still be opened (`marked`), and the
        `StorageError` is raised once everything is done. Marking is retried without file
        locking, so a reader following the file does not keep it incomplete.
        """
        if self.closed:
            return
        if self.failure is None:
            with contextlib.suppress(StorageError):  # then `failure` says why
                self._check_room(self._raw_bytes_needed())
                self._guarded(self._write_pending)
        if self.failure is not None:
            exit_status = "failed"
            reason = _with(reason, self.failure)
        intact = not self._hard_failed and self._h5.id.valid
        if intact and (self._last_stop is None or self._last_stop.split(":")[0] != exit_status):
            text = f"{exit_status}: {reason}" if reason else exit_status
            with contextlib.suppress(StorageError):  # within the reserve, even when full
                self._append_row("events", (self._last_time_s, b"stop", text.encode()[:240]), True)
                self._last_stop = text
        if not self._hard_failed and self._h5.id.valid:
            try:
                for name, n in self._rows.items():
                    if self._h5[name].shape[0] > n:  # a torn last append
                        self._h5[name].resize((n,))
                self._h5.close()
            except Exception as exc:
                self._recover(exc)
                exit_status = "failed"
                reason = _with(reason, self.failure)
        self.closed = True
        self.marked = self._mark(exit_status, reason, analysis)
        if self.failure is not None:
            raise self.failure

    def _mark(self, exit_status: str, reason: str, analysis: dict[str, Any] | None) -> bool:
        last: Exception | None = None
        for _ in range(20):
            try:
                with h5py.File(self.path, "r+", locking=False) as f:
                    if analysis:
                        group = f.require_group("analysis")
                        for key, value in analysis.items():
                            group.attrs[key] = value if value is not None else "none"
                    if self.failure is None:
                        _write_plot_group(f)
                    f.attrs["exit_status"] = exit_status
                    f.attrs["reason"] = reason
                    f.attrs["complete"] = True
                return True
            except FileNotFoundError as exc:
                last = exc
                break
            except Exception as exc:  # a reader holding it briefly, or a broken file
                last = exc
                if self.failure is not None:  # no reader to wait for: it cannot be marked
                    break
                time.sleep(0.05)
        message = f"{self.path}: could not mark the session {exit_status} ({_why(last)})"
        if self.failure is None:
            self.failure = StorageError(message)
        else:
            log.debug("%s", message)
        return False

    def __enter__(self) -> SessionWriter:
        return self

    def __exit__(self, exc_type: type | None, exc: BaseException | None, tb: object) -> None:
        if exc is None:
            self.close("success")
        elif isinstance(exc, KeyboardInterrupt):
            self.close("aborted", "interrupted")
        else:
            self.close("failed", f"{type(exc).__name__}: {exc}")


#: The NeXus NXdata group a cleanly closed session carries, so that a generic viewer plots
#: the points (amplitude against frequency) without knowing the layout.
PLOT_GROUP = "points_plot"
_PLOT_COLUMNS = ("frequency_Hz", "amplitude_m", "phase_rad", "ac_measured_V", "hv_lag_rad")


def _write_plot_group(f: h5py.File) -> None:
    """`/points_plot` (NX_class NXdata: signal amplitude_m, axes frequency_Hz, the
    standard errors as amplitude_m_errors), copied from /points at close, and the root's
    `default` naming it. Points are few, so the copy is small; a file without points
    gets none."""
    points = f["points"][()]
    if len(points) == 0 or PLOT_GROUP in f:
        return
    group = f.create_group(PLOT_GROUP)
    group.attrs["NX_class"] = "NXdata"
    group.attrs["signal"] = "amplitude_m"
    group.attrs["axes"] = "frequency_Hz"
    group.attrs["auxiliary_signals"] = np.array(["phase_rad"], dtype=h5py.string_dtype())
    group.attrs["title"] = "displacement amplitude against drive frequency"
    for name in _PLOT_COLUMNS:
        if name in (points.dtype.names or ()):
            ds = group.create_dataset(name, data=points[name], **_FILTERS)
            ds.attrs["units"] = _unit(name)
            ds.attrs["long_name"] = f"{name.rpartition('_')[0]} ({_unit(name)})"
    group.create_dataset("amplitude_m_errors", data=points["stderr_m"], **_FILTERS)
    f.attrs["default"] = PLOT_GROUP


#: errno values that mean the storage, not the path, is at fault
_STORAGE_ERRNOS = frozenset({errno.ENOSPC, errno.EDQUOT, errno.EIO, errno.EROFS, errno.EFBIG})


def _why(exc: BaseException | None) -> str:
    """One line for an h5py/OS error (HDF5's messages span lines and name the errno)."""
    if exc is None:
        return "unknown error"
    text = str(exc)
    found = re.search(r"errno = (\d+)", text)
    if found:
        return f"{os.strerror(int(found.group(1)))} [errno {found.group(1)}]"
    first = next((ln.strip() for ln in text.splitlines() if ln.strip()), type(exc).__name__)
    return first[:200]


def _file_size_limit() -> int | None:
    """The soft RLIMIT_FSIZE in bytes, or None (unlimited, or no such limit here)."""
    try:
        import resource
    except ImportError:  # Windows
        return None
    soft, _ = resource.getrlimit(resource.RLIMIT_FSIZE)
    return None if soft == resource.RLIM_INFINITY else int(soft)


def _with(reason: str, failure: StorageError | None) -> str:
    """The reason, with the storage failure added unless it says so already."""
    if failure is None or str(failure) in reason:
        return reason
    return f"{reason}; {failure}" if reason else str(failure)


def _repoint(fd: int, target: str) -> bool:
    """Make descriptor `fd` refer to `target` opened read-write (HDF5 keeps using `fd`)."""
    try:
        replacement = os.open(target, os.O_RDWR)
    except OSError:
        return False
    try:
        os.dup2(replacement, fd)
    except OSError:
        return False
    finally:
        os.close(replacement)
    return True


def _retry(call: Callable[[], object], attempts: int = 3) -> bool:
    """True once `call` succeeds (HDF5 often needs a second go after a failed flush)."""
    for _ in range(attempts):
        try:
            call()
            return True
        except Exception:
            continue
    return False


def _row_bytes(n: int, ds: h5py.Dataset) -> int:
    """Bytes a row appended at index n may take: a whole new chunk at a chunk boundary."""
    chunk = ds.chunks[0] if ds.chunks else 1
    return chunk * ds.dtype.itemsize if n % chunk == 0 else 0


@dataclass(frozen=True)
class Session:
    """A session read back: attributes, raw channels, points, events, analysis."""

    path: Path
    attrs: dict[str, Any]
    raw: dict[str, np.ndarray]
    sample_rate_Hz: float
    points: np.ndarray  # structured, POINT_DTYPE
    events: list[tuple[float, str, str]]
    analysis: dict[str, Any]
    track: np.ndarray | None = None  # structured, TRACK_DTYPE; None when not a tracking run
    #: the code step of each raw channel stored as 16-bit codes (format 2), in its unit
    raw_steps: dict[str, float] | None = None

    @property
    def complete(self) -> bool:
        return bool(self.attrs.get("complete", False))

    def point_records(self) -> list[Point]:
        return [point_from_row(row) for row in self.points]

    @property
    def ending(self) -> Ending | None:
        """How the drive ended (the last `ending` event), or None (an older or killed run)."""
        for _, kind, message in reversed(self.events):
            if kind == "ending":
                return Ending.parse(message)
        return None

    @property
    def stop_message(self) -> str | None:
        """The last `stop` event's message ("status: reason"), or None."""
        return next((m for _, k, m in reversed(self.events) if k == "stop"), None)


def open_session(path: str | Path) -> Session:
    """Read a session file (also one still being written, or left by a killed process).

    A file that is not one — missing, empty, truncated, corrupt, not HDF5, an HDF5 file of
    something else, a session without its datasets — is refused at once with one line
    naming the file and what is wrong (`SessionFileError`), never a hang or a traceback.
    """
    path = Path(path)
    _check_bytes(path)
    f = _open_hdf5(path)
    try:
        with f:
            return _read_session(path, f)
    except SessionFileError:
        raise
    except Exception as exc:  # a corrupt dataset or attribute: HDF5 says so when read
        raise SessionFileError(f"{path}: not a readable session ({_why(exc)})") from None


_SIGNATURE = b"\x89HDF\r\n\x1a\n"


def _check_bytes(path: Path) -> None:
    """What HDF5 must not be given: no file, an empty one, no HDF5 signature, or fewer
    bytes than the superblock's end-of-file address (a truncated copy). A reader in SWMR
    mode skips HDF5's own end-of-file check and retries its reads for minutes instead."""
    try:
        info = path.stat()
    except FileNotFoundError:
        raise SessionFileError(f"{path}: no such file") from None
    except OSError as exc:
        raise SessionFileError(f"{path}: cannot read it ({_why(exc)})") from None
    if not stat.S_ISREG(info.st_mode):
        raise SessionFileError(f"{path}: not a regular file")
    size = info.st_size
    if size == 0:
        raise SessionFileError(f"{path}: the file is empty")
    try:
        with open(path, "rb") as fh:
            base = 0  # the superblock sits at 0 or after a user block of 512·2^k bytes
            while base < size:
                fh.seek(base)
                head = fh.read(96)
                if head[:8] == _SIGNATURE:
                    break
                base = 512 if base == 0 else 2 * base
            else:
                raise SessionFileError(f"{path}: not a readable HDF5 file (no HDF5 signature)")
    except OSError as exc:
        raise SessionFileError(f"{path}: cannot read it ({_why(exc)})") from None
    end = _superblock_end(head)
    if end is not None and size < end:
        raise SessionFileError(
            f"{path}: truncated: {size} of the {end} bytes its HDF5 superblock declares"
        )


def _superblock_end(head: bytes) -> int | None:
    """The byte at which the file should end, or None. The HDF5 format specification
    (superblock, "End of File Address"): the *absolute* address of the first byte past the
    HDF5 data, so a user block before the superblock is already counted in it (the other
    addresses are relative to the base address; this one is not)."""
    if len(head) < 14:  # byte 13: version 0/1's size of offsets (2/3: byte 9)
        return None
    version, offsets = head[8], head[13] if head[8] < 2 else head[9]
    if offsets not in (4, 8):
        return None
    fmt = "<I" if offsets == 4 else "<Q"
    if version >= 2:  # sig, version, offsets, lengths, flags, base, extension, eof, root
        at = 12
        fields = [at, at + offsets, at + 2 * offsets]
    else:  # v0/v1: 24 (v1: 28) bytes of versions, sizes and K values, then 4 addresses
        at = 24 if version == 0 else 28
        fields = [at, at + offsets, at + 2 * offsets]
    if len(head) < fields[2] + offsets:
        return None
    eof = struct.unpack_from(fmt, head, fields[2])[0]
    if eof == (1 << (8 * offsets)) - 1:  # the undefined address
        return None
    return int(eof)


def _open_hdf5(path: Path) -> h5py.File:
    """A closed file opens normally (HDF5 checks its end and its checksums once); only a
    file still open for writing, or left so by a kill, is opened in SWMR mode."""
    try:
        return h5py.File(path, "r", locking=False)
    except (OSError, ValueError) as exc:
        if "already open for write" not in str(exc):
            raise SessionFileError(f"{path}: not a readable HDF5 file ({_why(exc)})") from None
    try:
        # read-only SWMR without file locking: never blocks the writer's final marking
        return h5py.File(path, "r", libver="latest", swmr=True, locking=False)
    except (OSError, ValueError) as exc:
        raise SessionFileError(f"{path}: not a readable HDF5 file ({_why(exc)})") from None


def _read_session(path: Path, f: h5py.File) -> Session:
    attrs = {k: _plain(v) for k, v in f.attrs.items()}
    if attrs.get("format") != FORMAT:
        raise SessionFileError(
            f"{path}: format = {attrs.get('format')!r}, expected {FORMAT!r}: not a labrig session"
        )
    if attrs.get("format_version") not in READABLE_VERSIONS:
        raise SessionFileError(
            f"{path}: format_version = {attrs.get('format_version')!r}; this labrig reads "
            f"versions {', '.join(map(str, READABLE_VERSIONS))}"
        )
    raw: dict[str, np.ndarray] = {}
    steps: dict[str, float] = {}
    for name in RAW_CHANNELS:
        ds = _dataset(path, f, f"raw/{name}", None)
        data = _read(path, ds)
        if data.ndim != 1:
            raise SessionFileError(f"{path}: /raw/{name} is not a 1-D dataset")
        if np.issubdtype(data.dtype, np.integer) and "scale_factor" in ds.attrs:
            scale = _raw_scale(path, name, ds)
            raw[name] = scale.decode(data)
            steps[name] = abs(scale.step)
        elif np.issubdtype(data.dtype, np.floating):
            raw[name] = data
        else:
            raise SessionFileError(
                f"{path}: /raw/{name} is neither float nor 16-bit codes with scale_factor"
            )
    lengths = {len(v) for v in raw.values()}
    n = min(lengths)  # a killed writer may have grown one channel before the others
    raw = {k: v[:n] for k, v in raw.items()}
    rate = _plain(f["raw/drive_V"].attrs.get("sample_rate_Hz"))
    if not isinstance(rate, int | float) or not math.isfinite(rate) or rate <= 0:
        raise SessionFileError(
            f"{path}: /raw/drive_V sample_rate_Hz = {rate!r}: must be a finite number > 0"
        )
    required = [k for k in POINT_FIELDS if k not in POINT_FIELDS_V2]
    points = _read(path, _dataset(path, f, "points", required))
    events = [
        (float(t), k.decode(), m.decode("utf-8", "replace"))
        for t, k, m in _read(path, _dataset(path, f, "events", EVENT_DTYPE.names))
    ]
    group = f.get("analysis")
    analysis = {k: _plain(v) for k, v in group.attrs.items()} if group is not None else {}
    track = _read(path, _dataset(path, f, "track", TRACK_FIELDS)) if "track" in f else None
    return Session(path, attrs, raw, float(rate), points, events, analysis, track, steps)


def _read(path: Path, ds: h5py.Dataset) -> np.ndarray:
    """All of a dataset; a chunk whose Fletcher-32 checksum fails (a flipped byte) or
    that will not decompress is refused in one line naming the dataset."""
    try:
        return ds[()]
    except OSError as exc:
        text = str(exc).lower()
        what = (
            "checksum mismatch (the data were altered after they were written)"
            if "fletcher" in text or "checksum" in text or "filter" in text
            else _why(exc)
        )
        raise SessionFileError(f"{path}: {ds.name}: {what}") from None


def _raw_scale(path: Path, name: str, ds: h5py.Dataset) -> RawScale:
    """The scale of a channel stored as codes (refused when not finite and nonzero)."""
    step, offset = _plain(ds.attrs.get("scale_factor")), _plain(ds.attrs.get("add_offset", 0.0))
    try:
        return RawScale(float(step), float(offset))
    except (TypeError, ValueError):
        raise SessionFileError(
            f"{path}: /raw/{name} scale_factor = {step!r}, add_offset = {offset!r}: must be "
            "finite, the step nonzero"
        ) from None


def _unit(name: str) -> str:
    """The unit a column's name ends in (`amplitude_m` → "m"; "" for a count)."""
    tail = name.rpartition("_")[2]
    return {"Hz": "Hz", "V": "V", "m": "m", "rad": "rad", "s": "s", "A": "A"}.get(tail, "")


def _dataset(path: Path, f: h5py.File, name: str, fields: Sequence[str] | None) -> h5py.Dataset:
    """`/name`, a dataset (with these compound fields): else one line saying what is missing."""
    ds = f.get(name)
    if not isinstance(ds, h5py.Dataset):
        raise SessionFileError(f"{path}: no /{name} dataset: not a complete labrig session")
    missing = [k for k in fields or () if k not in (ds.dtype.names or ())]
    if missing:
        raise SessionFileError(f"{path}: /{name} lacks the field(s) {', '.join(missing)}")
    return ds


def _plain(value: Any) -> Any:
    if isinstance(value, bytes):
        return value.decode()
    if isinstance(value, np.generic):
        return value.item()
    return value
