"""The shipped method table of an actuator from a `labrig model compare` report folder.

    python tools/method_table.py OUT configs/actuators/li2021-methods.csv \
        --command "labrig model compare --dc-V 1150,2150,3150 ..."

Writes compare.csv's rows and, if present, stability.csv's (the map) into one table with
the map's columns (`reason`, `reference_kind`), under "#" lines naming the revision the
report was computed with (`--revision`, default this checkout's `git describe --always
--dirty`), the command and the date. The scene choice (`labrig.measure.method_choice`)
and `labrig.reports.compare.read_rows` skip the "#" lines. Exit code 2 on a folder without
compare.csv.
"""

from __future__ import annotations

import argparse
import csv
import datetime
import subprocess
import sys
from pathlib import Path

from labrig.models.errors import ConfigError
from labrig.output_file import write_atomic
from labrig.reports.compare import STABILITY_COLUMNS, _cell, read_measurements


def revision() -> str:
    root = Path(__file__).resolve().parent.parent
    done = subprocess.run(["git", "describe", "--always", "--dirty"], cwd=root,
                          capture_output=True, text=True, check=False)
    return done.stdout.strip() or "unknown"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("report", type=Path, help="a `labrig model compare --out` folder")
    parser.add_argument("table", type=Path, help="the table to write")
    parser.add_argument("--command", required=True, help="the command that made the report")
    parser.add_argument("--revision", default=None, help="default: git describe of here")
    args = parser.parse_args(argv)
    try:
        rows = read_measurements(args.report)
    except ConfigError as exc:
        print(f"method_table: {exc}", file=sys.stderr)
        return 2
    header = [f"# measured by: {args.command}",
              f"# at revision {args.revision or revision()}, "
              f"written {datetime.datetime.now(datetime.UTC):%Y-%m-%d %H:%M} UTC; "
              f"{len(rows)} rows (compare.csv, then the map's stability.csv)"]

    def write(fh) -> None:  # type: ignore[no-untyped-def]
        fh.write("\n".join(header) + "\n")
        writer = csv.writer(fh)
        writer.writerow(STABILITY_COLUMNS)
        for r in rows:
            writer.writerow([_cell(getattr(r, c)) for c in STABILITY_COLUMNS])

    write_atomic(args.table, write)
    print(f"{args.table}: {len(rows)} rows")
    return 0


if __name__ == "__main__":
    sys.exit(main())
