"""`labrig doctor`: check the bench before any high voltage."""

from __future__ import annotations

import argparse

from labrig.cli_support import (
    EXIT_FAILED,
    add_bench_arguments,
    load_chosen_bench,
    print_json,
)
from labrig.measure.doctor import run_doctor


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("doctor", help="check each instrument and the drive → laser loop")
    add_bench_arguments(p)
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    config = load_chosen_bench(args)
    checks = run_doctor(config, faults=args.fault)
    ok = all(c.ok for c in checks)
    if args.json:
        print_json({"ok": ok, "checks": [c.as_dict() for c in checks]})
    else:
        rows = [("check", "result", "value", "limit")] + [
            (c.name, "ok" if c.ok else "FAIL", c.value, c.limit) for c in checks
        ]
        widths = [max(len(r[i]) for r in rows) for i in range(4)]
        for row in rows:
            print("  ".join(cell.ljust(w) for cell, w in zip(row, widths, strict=True)).rstrip())
        for c in checks:
            if not c.ok and c.message:
                print(f"{c.name}: {c.message}")
        print(f"bench {config.source}: {'ready' if ok else 'NOT ready'}; output at 0 V")
    return 0 if ok else EXIT_FAILED
