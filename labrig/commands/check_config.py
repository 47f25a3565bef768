"""`labrig check-config FILE…`: validate bench, campaign and actuator files."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING

from labrig.cli_support import EXIT_BAD_INPUT, print_json, renamed, say_error
from labrig.models import ConfigError
from labrig.models.config_reader import ConfigReader

if TYPE_CHECKING:
    from labrig.campaign import Campaign


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("check-config", help="validate bench, campaign or actuator TOML files")
    p.add_argument("files", type=Path, nargs="+", metavar="FILE")
    p.add_argument(
        "--config",
        dest="bench",
        type=Path,
        default=None,
        metavar="FILE",
        help="bench TOML: check campaign files against this bench too, as their dry run "
        "does (limits, the AC floor, the estimated time)",
    )
    p.add_argument(
        "--json",
        action="store_true",
        help="print a JSON list, one {file, ok, kind, summary | error} per file",
    )
    renamed(p, "--bench", "--config")  # the spelling before decision 0043
    p.set_defaults(handler=run)


def kind_of(path: Path) -> str:
    """ "bench", "campaign" or "actuator", from the tables the file has."""
    doc = ConfigReader.open(path)
    if doc.has("daq"):
        return "bench"
    if doc.has("sweep"):
        return "campaign"
    if doc.has("geometry"):
        return "actuator"
    raise ConfigError(
        f"{path}: neither a bench ([daq]), a campaign ([[sweep]]) nor an actuator ([geometry]) file"
    )


def check(path: Path, bench: Path | None = None) -> str:
    """Validate one file; returns a one-line description of what it holds.

    A campaign is checked against `bench` too, when given, exactly as its dry run checks it.
    """
    from labrig.bench.config import load_bench
    from labrig.campaign import load_campaign
    from labrig.models import load_actuator

    kind = kind_of(path)
    if kind == "bench":
        b = load_bench(path)
        return (
            f"bench, backend {b.backend}, {b.daq.device} at {b.daq.sample_rate_Hz:g} S/s, "
            f"max {b.limits.max_hv_V:g} V, actuator {b.actuator.name!r}"
        )
    if kind == "campaign":
        c = load_campaign(path)
        if bench is None:
            return f"campaign {c.name!r}, {len(c.sweeps)} sweeps"
        return f"campaign {c.name!r}, {len(c.sweeps)} sweeps, {_against(c, bench)}"
    a = load_actuator(path)
    return f"actuator {a.name!r}"


def _against(campaign: Campaign, bench_path: Path) -> str:
    """The campaign's dry run on the bench, without running it: its time, or the refusal."""
    from labrig.bench.config import load_bench
    from labrig.bench.instruments import plan_bench
    from labrig.campaign import dry_run
    from labrig.measure.sweep_checks import duration_text, too_long

    config = load_bench(bench_path)
    planning = plan_bench(config)
    try:
        planned = dry_run(campaign, planning)
    finally:
        planning.close()
    for p in planned:
        if p.problem:
            raise ConfigError(f"{campaign.source}: {p.problem}")
    total = sum(p.estimated_s for p in planned)
    long = too_long(total)
    if long:
        raise ConfigError(f"{campaign.source}: on {bench_path}: {long}")
    return f"about {duration_text(total)} on {bench_path}"


def run(args: argparse.Namespace) -> int:
    status = 0
    results: list[dict[str, object]] = []
    for path in args.files:
        try:
            summary = check(path, args.bench)
        except ConfigError as exc:
            say_error(args, exc)
            results.append({"file": str(path), "ok": False, "error": str(exc)})
            status = EXIT_BAD_INPUT
            continue
        results.append(
            {"file": str(path), "ok": True, "kind": summary.split(",")[0].split()[0],
             "summary": summary}
        )
        if not args.json:
            print(f"{path}: ok ({summary})")
    if args.json:
        print_json(results)
    return status
