"""A session's points, fit, events or raw samples as CSV, with the unit in every header.

One module for every front end: the GUI's File → Export and the `labrig export` command
write through these functions. Each file is written to a temporary name beside the target
and renamed when complete, so an error never leaves half a file; only a regular file or a
new name is written to (labrig/output_file.py: a device, FIFO or folder is refused, a
symbolic link is followed). Column names are the
session's own (`frequency_Hz`, `amplitude_m`, …: the unit is the suffix); the fit table
has one row per quantity with its value, standard error and unit.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from labrig.output_file import write_atomic
from labrig.session.records import POINT_FIELDS, Point
from labrig.session.store import RAW_CHANNELS, Session, SessionFileError

#: Fit quantities in the order they are written: (analysis key, unit, stderr key or None).
FIT_ROWS: tuple[tuple[str, str, str | None], ...] = (
    ("resonance_Hz", "Hz", "resonance_stderr_Hz"),
    ("q", "", "q_stderr"),
    ("stiffness_N_per_m", "N/m", "stiffness_stderr_N_per_m"),
    ("stiffness_paper_N_per_m", "N/m", None),
    ("peak_Hz", "Hz", None),
    ("chi2_reduced", "", None),
    ("model_resonance_Hz", "Hz", None),
    ("model_resonance_fresh_Hz", "Hz", None),
    ("model_creep_time_s", "s", None),
    ("model_peak_Hz", "Hz", None),
    ("model_q", "", None),
)


def points_csv(points: Sequence[Point], fh: TextIO, sessions: Sequence[str] = ()) -> None:
    """One row per point; the columns of /points (units in the names). With `sessions` (a
    campaign folder's export: the file each point comes from, one per point) a first
    column `session` says which."""
    w = csv.writer(fh)
    w.writerow((("session",) if sessions else ()) + POINT_FIELDS)
    for i, p in enumerate(points):
        w.writerow(([sessions[i]] if sessions else []) + [_cell(v) for v in p.row()])


def write_points(points: Sequence[Point], path: Path, sessions: Sequence[str] = ()) -> Path:
    """`points_csv` into a new file at `path`."""
    return write_atomic(path, lambda fh: points_csv(points, fh, sessions))


def fit_rows(analysis: Mapping[str, Any]) -> list[tuple[str, str, str, str]]:
    """(quantity, value, stderr, unit) for each fitted or model quantity present."""
    rows = [("fit_status", str(analysis.get("fit_status", "")), "", "")]
    for key, unit, err in FIT_ROWS:
        value = analysis.get(key)
        if not isinstance(value, (int, float)):
            continue
        stderr = analysis.get(err) if err else None
        rows.append(
            (key, _cell(value), _cell(stderr) if isinstance(stderr, (int, float)) else "", unit)
        )
    for key in ("model_method", "model_peak_method"):
        if isinstance(analysis.get(key), str):
            rows.append((key, str(analysis[key]), "", ""))
    return rows


def write_fit(analysis: Mapping[str, Any], path: Path) -> Path:
    """The session's fit and the model values it was compared with, one row each."""
    if not analysis:
        raise SessionFileError(f"{path}: no analysis to export (the session has no fit)")

    def write(fh: TextIO) -> None:
        w = csv.writer(fh)
        w.writerow(("quantity", "value", "stderr", "unit"))
        w.writerows(fit_rows(analysis))

    return write_atomic(path, write)


def events_csv(
    events: Iterable[tuple[float, str, str]], fh: TextIO, sessions: Sequence[str] = ()
) -> None:
    """One row per event; with `sessions` (one per event) a first column `session`."""
    w = csv.writer(fh)
    w.writerow((("session",) if sessions else ()) + ("time_s", "kind", "message"))
    for i, (t, kind, message) in enumerate(events):
        w.writerow(([sessions[i]] if sessions else []) + [_cell(t), kind, message])


def write_events(
    events: Iterable[tuple[float, str, str]], path: Path, sessions: Sequence[str] = ()
) -> Path:
    events = list(events)
    return write_atomic(path, lambda fh: events_csv(events, fh, sessions))


def raw_slice(
    session: Session, from_s: float | None = None, to_s: float | None = None
) -> dict[str, np.ndarray]:
    """`time_s` and the raw channels between `from_s` and `to_s` (seconds from the start of
    /raw, sample k at k / sample_rate_Hz; `to_s` excluded); a slice outside the recording
    is refused in one line."""
    lo, hi = raw_bounds(session, from_s, to_s)
    return _raw_rows(session, lo, hi)


def raw_bounds(session: Session, from_s: float | None, to_s: float | None) -> tuple[int, int]:
    """The sample indices [lo, hi) of a raw slice, refused in one line when outside."""
    fs = session.sample_rate_Hz
    n = len(session.raw[RAW_CHANNELS[0]])
    lo = 0 if from_s is None else round(from_s * fs)
    hi = n if to_s is None else round(to_s * fs)
    if not 0 <= lo < hi <= n:
        raise SessionFileError(
            f"{session.path}: raw slice --from-s {from_s} --to-s {to_s} is outside the "
            f"recording (0–{n / fs:g} s; from must be below to)"
        )
    return lo, hi


def _raw_rows(session: Session, lo: int, hi: int) -> dict[str, np.ndarray]:
    fs = session.sample_rate_Hz
    return {"time_s": np.arange(lo, hi) / fs} | {
        name: session.raw[name][lo:hi] for name in RAW_CHANNELS
    }


#: Raw rows read and written between two calls of the progress callback.
RAW_CHUNK_ROWS = 50_000


def raw_csv(columns: Mapping[str, np.ndarray], fh: TextIO) -> None:
    """One row per sample, for a slice already in memory."""
    w = csv.writer(fh)
    w.writerow(tuple(columns))
    _raw_lines(w, columns)


def _raw_lines(w: Any, columns: Mapping[str, np.ndarray]) -> None:
    for row in zip(*columns.values(), strict=True):
        w.writerow([_cell(v) for v in row])


def write_raw(
    session: Session,
    path: Path,
    from_s: float | None = None,
    to_s: float | None = None,
    on_progress: Callable[[int, int], None] | None = None,
) -> Path:
    """The raw channels between `from_s` and `to_s` (seconds from the start of /raw), read
    and written RAW_CHUNK_ROWS at a time, so memory stays flat however long the slice (an
    hour at 20 kS/s is 72 million rows); `on_progress(rows_done, rows)` after each chunk."""
    lo, hi = raw_bounds(session, from_s, to_s)

    def write(fh: TextIO) -> None:
        w = csv.writer(fh)
        w.writerow(("time_s", *RAW_CHANNELS))
        for a in range(lo, hi, RAW_CHUNK_ROWS):
            b = min(a + RAW_CHUNK_ROWS, hi)
            _raw_lines(w, _raw_rows(session, a, b))
            if on_progress is not None:
                on_progress(b - lo, hi - lo)

    return write_atomic(path, write)


def _cell(value: object) -> str:
    """A number as Python writes it back exactly ("" for NaN or inf); anything else as text."""
    if isinstance(value, (float, np.floating)):
        number = float(value)
        return "" if not math.isfinite(number) else repr(number)
    if isinstance(value, np.integer):
        return str(int(value))
    return str(value)
