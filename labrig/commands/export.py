"""`labrig export SESSION`: a session's points, raw samples or events as CSV or JSON.

The CSV is the one `labrig.session.export` writes for the GUI too: the session's own column
names, each ending in its unit (`frequency_Hz`, `amplitude_m`, `time_s`). A file given with
`--out` appears only when complete (written beside it and renamed); without `--out` or
`--json` the CSV goes to standard output.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

from labrig.cli_support import nonnegative_float, print_json, renamed


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "export",
        help="write a session's points, raw samples or events as CSV (units in the header) or JSON",
    )
    p.add_argument(
        "session",
        type=Path,
        help="session file (.h5), or a campaign folder: its sessions' points or events in "
        "one table, with a first column naming the session",
    )
    what = p.add_mutually_exclusive_group()
    what.add_argument(
        "--points",
        dest="what",
        action="store_const",
        const="points",
        help="one row per measured point (the default)",
    )
    what.add_argument(
        "--raw",
        dest="what",
        action="store_const",
        const="raw",
        help="the raw channels, one row per sample",
    )
    what.add_argument(
        "--events",
        dest="what",
        action="store_const",
        const="events",
        help="the session's events (warnings, faults, the ending)",
    )
    p.add_argument(
        "--from-s",
        dest="from_s",
        type=nonnegative_float,
        default=None,
        metavar="SECONDS",
        help="from this many seconds after the start of /raw (points: by their first "
        "sample; default: the start)",
    )
    p.add_argument(
        "--to-s",
        dest="to_s",
        type=nonnegative_float,
        default=None,
        metavar="SECONDS",
        help="up to this many seconds after the start of /raw, excluded (default: the end)",
    )
    out = p.add_mutually_exclusive_group()
    out.add_argument(
        "--out",
        dest="csv",
        type=Path,
        default=None,
        metavar="FILE",
        help="write the CSV to this FILE (default: CSV on standard output)",
    )
    out.add_argument("--json", action="store_true", help="print JSON instead of CSV")
    for old, new in RENAMED.items():
        renamed(p, old, new)
    p.set_defaults(handler=run, what="points")


#: The flags' spellings before decision 0043, accepted for one release.
RENAMED = {"--from": "--from-s", "--to": "--to-s", "--csv": "--out"}


def run(args: argparse.Namespace) -> int:
    from labrig.session.export import (
        events_csv,
        points_csv,
        raw_csv,
        raw_slice,
        write_events,
        write_points,
        write_raw,
    )
    from labrig.session.store import SessionFileError, open_session

    if args.from_s is not None and args.to_s is not None and args.from_s >= args.to_s:
        raise SessionFileError(
            f"{args.session}: --from-s {args.from_s:g} --to-s {args.to_s:g}: from must be "
            "below to"
        )
    lo = -math.inf if args.from_s is None else args.from_s
    hi = math.inf if args.to_s is None else args.to_s
    if args.session.is_dir():
        return _export_folder(args, lo, hi)
    session = open_session(args.session)
    fs = session.sample_rate_Hz
    if args.what == "raw":
        if args.csv is not None:  # read and written a chunk at a time, with progress
            from labrig.progress import TaskProgress
            from labrig.session.export import RAW_CHUNK_ROWS, raw_bounds

            lo_i, hi_i = raw_bounds(session, args.from_s, args.to_s)
            progress = TaskProgress(
                -(-(hi_i - lo_i) // RAW_CHUNK_ROWS), f"blocks of {RAW_CHUNK_ROWS} rows"
            )
            try:
                write_raw(session, args.csv, args.from_s, args.to_s,
                          on_progress=lambda done, n: progress.step(f"{done}/{n} rows"))
            finally:
                progress.close()
        else:
            columns = raw_slice(session, args.from_s, args.to_s)
            if args.json:
                print_json({k: _json_list(v) for k, v in columns.items()})
            else:
                raw_csv(columns, sys.stdout)
    elif args.what == "events":
        events = [e for e in session.events if lo <= e[0] < hi]
        if args.json:
            print_json([{"time_s": t, "kind": k, "message": m} for t, k, m in events])
        elif args.csv is not None:
            write_events(events, args.csv)
        else:
            events_csv(events, sys.stdout)
    else:
        points = [p for p in session.point_records() if lo <= p.start_index / fs < hi]
        if args.json:
            print_json([{k: _json_value(v) for k, v in vars(p).items()} for p in points])
        elif args.csv is not None:
            write_points(points, args.csv)
        else:
            points_csv(points, sys.stdout)
    if args.csv is not None:
        print(f"wrote {args.csv}", file=sys.stderr)
    return 0


def _export_folder(args: argparse.Namespace, lo: float, hi: float) -> int:
    """A campaign folder: every session's points (or events) in one table, each row naming
    its session file; the raw samples stay per session."""
    from labrig.session.export import events_csv, points_csv, write_events, write_points
    from labrig.session.store import SessionFileError, open_session

    folder: Path = args.session
    paths = sorted(folder.glob("*.h5"))
    if not paths:
        raise SessionFileError(f"{folder}: holds no session files (.h5) to export")
    if args.what == "raw":
        raise SessionFileError(
            f"{folder}: --raw exports one session; this folder holds {len(paths)}: "
            "give one of its .h5 files"
        )
    names: list[str] = []
    rows: list[Any] = []
    for path in paths:
        session = open_session(path)
        fs = session.sample_rate_Hz
        if args.what == "events":
            found = [e for e in session.events if lo <= e[0] < hi]
        else:
            found = [p for p in session.point_records() if lo <= p.start_index / fs < hi]
        names += [path.name] * len(found)
        rows += found
    if args.json:
        if args.what == "events":
            print_json([{"session": n, "time_s": t, "kind": k, "message": m}
                        for n, (t, k, m) in zip(names, rows, strict=True)])
        else:
            print_json([{"session": n} | {k: _json_value(v) for k, v in vars(p).items()}
                        for n, p in zip(names, rows, strict=True)])
    elif args.csv is not None:
        (write_events if args.what == "events" else write_points)(rows, args.csv, names)
        print(f"wrote {args.csv} ({len(rows)} rows from {len(paths)} sessions)", file=sys.stderr)
    else:
        (events_csv if args.what == "events" else points_csv)(rows, sys.stdout, names)
    return 0


def _json_value(value: Any) -> Any:
    """A number JSON can carry (NaN and inf become null)."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _json_list(values: np.ndarray) -> list[float | None]:
    return [None if not math.isfinite(v) else v for v in values.tolist()]
