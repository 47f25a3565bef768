"""`labrig replay FILE`: re-analyse a recorded session, or re-run its sweep on the recording."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from labrig.cli_support import EXIT_FAILED, positive_float, print_json, print_table


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("replay", help="re-analyse a recorded session and reproduce its points")
    p.add_argument("file", type=Path, help="session file (.h5)")
    p.add_argument(
        "--rerun",
        action="store_true",
        help="re-run the recorded sweep through the engine on the replay backend",
    )
    p.add_argument(
        "--speed",
        type=positive_float,
        default=None,
        metavar="X",
        help="with --rerun: play at X times real time (default: as fast as read)",
    )
    p.add_argument(
        "--points",
        action="store_true",
        help="also print the recorded points as a table (units in the header), with each "
        "point's relative difference from its replay",
    )
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from labrig.replay import check_session, reanalyse, rerun
    from labrig.session.store import open_session

    session = open_session(args.file)
    check_session(session)  # the same checks for a re-analysis and a re-run
    if session.track is not None:
        return _replay_track(args, session)
    recorded = session.point_records()
    points = rerun(args.file, args.speed or 0.0) if args.rerun else reanalyse(session)
    diff = _max_relative_difference(recorded, points)
    fit = session.analysis
    summary = {
        "file": str(args.file),
        "complete": session.complete,
        "exit_status": session.attrs.get("exit_status") or "incomplete (not closed cleanly)",
        "backend": session.attrs.get("backend"),
        "samples": len(session.raw["drive_V"]),
        "points": len(points),
        "recorded_points": len(recorded),
        "max_relative_difference": diff,
        "reproduced": len(points) == len(recorded) and diff <= 1e-9,
        "resonance_Hz": fit.get("resonance_Hz"),
        "resonance_stderr_Hz": fit.get("resonance_stderr_Hz"),
        "model_resonance_Hz": fit.get("model_resonance_Hz"),
        "mode": "rerun" if args.rerun else "reanalyse",
    }
    table = _points_table(recorded, points) if args.points else None
    if args.json:
        print_json(summary | ({"points_table": table} if table is not None else {}))
    else:
        if table is not None:
            _print_points(table)
        rows = [
            (
                k.replace("_", " "),
                "–" if v is None else (f"{v:.6g}" if isinstance(v, float) else str(v)),
            )
            for k, v in summary.items()
        ]
        print_table(rows, title="Replay")
    return 0 if summary["reproduced"] else EXIT_FAILED


#: (column, Point field, format) of `replay --points`
_TABLE = (
    ("frequency_Hz", "frequency_Hz", ".4f"),
    ("dc_V", "dc_V", ".1f"),
    ("ac_V", "ac_V", ".1f"),
    ("amplitude_m", "amplitude_m", ".5e"),
    ("stderr_m", "stderr_m", ".2e"),
    ("phase_rad", "phase_rad", ".5f"),
    ("amplitude_2f_m", "amplitude_2f_m", ".3e"),
    ("settle_s", "settle_s", ".2f"),
    ("integrate_s", "integrate_s", ".2f"),
)


def _points_table(recorded: list, replayed: list) -> list[dict[str, float | None]]:
    """One row per recorded point, and its replay's largest relative difference (None
    where the replay has no such point)."""
    rows = []
    for i, p in enumerate(recorded):
        row: dict[str, float | None] = {}
        for column, name, _ in _TABLE:
            value = float(getattr(p, name))
            row[column] = value if np.isfinite(value) else None
        row["replay_difference"] = (
            _max_relative_difference([p], [replayed[i]]) if i < len(replayed) else None
        )
        rows.append(row)
    return rows


def _print_points(table: list[dict[str, float | None]]) -> None:
    formats = [*(fmt for _, _, fmt in _TABLE), ".1e"]
    header = [*(column for column, _, _ in _TABLE), "replay_difference"]
    cells = [
        ["–" if v is None else format(v, fmt) for v, fmt in zip(row.values(), formats, strict=True)]
        for row in table
    ]
    widths = [
        max(len(h), *(len(c[i]) for c in cells)) if cells else len(h) for i, h in enumerate(header)
    ]
    print("  ".join(h.rjust(w) for h, w in zip(header, widths, strict=True)))
    for c in cells:
        print("  ".join(v.rjust(w) for v, w in zip(c, widths, strict=True)))
    print()


def _max_relative_difference(a: list, b: list) -> float:
    if len(a) != len(b) or not a:
        return float("inf") if len(a) != len(b) else 0.0
    fields = ("frequency_Hz", "amplitude_m", "phase_rad", "amplitude_2f_m", "stderr_m")
    worst = 0.0
    for p, q in zip(a, b, strict=True):
        for f in fields:
            x, y = getattr(p, f), getattr(q, f)
            worst = max(worst, abs(x - y) / max(abs(x), 1e-30))
    return float(np.nan_to_num(worst, nan=np.inf))


def _replay_track(args: argparse.Namespace, session: object) -> int:
    """A tracking session: re-run the loop on the recording and compare with /track."""
    from labrig.replay import replay_track

    track = session.track  # type: ignore[attr-defined]
    rows = replay_track(session)  # type: ignore[arg-type]
    n = len(track)
    same = len(rows) >= n and all(
        np.array_equal(np.array([getattr(r, name) for r in rows[:n]]), track[name], equal_nan=True)
        for name in track.dtype.names
    )
    exact_count = len(rows) == n
    summary = {
        "file": str(args.file),
        "complete": session.complete,  # type: ignore[attr-defined]
        "exit_status": session.attrs.get("exit_status")  # type: ignore[attr-defined]
        or "incomplete (not closed cleanly)",
        "mode": "track",
        "track_rows": n,
        "replayed_rows": len(rows),
        "reproduced": bool(same),
        "same_length": exact_count,
    }
    if args.json:
        print_json(summary)
    else:
        print_table([(k.replace("_", " "), str(v)) for k, v in summary.items()], title="Replay")
    return 0 if same else EXIT_FAILED
