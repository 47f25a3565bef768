"""`labrig campaign FILE`: run a list of sweeps unattended (or check them with --dry-run)."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from labrig.cli_support import (
    EXIT_BAD_INPUT,
    EXIT_FAILED,
    add_bench_arguments,
    bench_choice,
    load_chosen_bench,
    output_problem,
    print_json,
)
from labrig.models import ConfigError


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("campaign", help="run the sweeps of a campaign file unattended")
    p.add_argument("file", type=Path, help="campaign TOML (e.g. configs/campaigns/li2021.toml)")
    add_bench_arguments(p)
    p.add_argument(
        "--dry-run",
        action="store_true",
        help="check every sweep against the bench's limits and estimate the time",
    )
    p.add_argument(
        "--out",
        type=Path,
        default=None,
        metavar="DIR",
        help="the DIR in which the campaign's folder (sessions and summary) is made "
        "(default: the lab folder's recordings/)",
    )
    p.add_argument(
        "--yes",
        action="store_true",
        help="run even when the estimated time exceeds a day (otherwise refused)",
    )
    p.add_argument(
        "--json",
        action="store_true",
        help="print the plan (with --dry-run) or the summary rows as JSON on stdout; the "
        "readable text goes to stderr",
    )
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from labrig.bench.instruments import plan_bench
    from labrig.campaign import (
        campaign_folder,
        dry_run,
        dry_run_tracks,
        load_campaign,
        run_campaign,
        summary_rows,
    )
    from labrig.identify.learning import LearnStep
    from labrig.measure.sweep_checks import duration_text, fault_problem, too_long
    from labrig.progress import ProgressBar

    config = load_chosen_bench(args)
    if args.out is None:
        args.out = bench_choice(args).recordings
    campaign = load_campaign(args.file, config.limits.dc_ramp_V_per_s)
    problem = output_problem(args.out, folder=True)
    if problem:
        raise ConfigError(f"labrig campaign: --out {args.out}: {problem}")
    if config.backend != "sim" and args.fault:
        raise ConfigError(f"{config.source}: faults can only be injected on the virtual bench")
    bench = plan_bench(config)  # planning touches no hardware
    try:
        planned = dry_run(campaign, bench)
        planned_tracks = dry_run_tracks(campaign, bench)
    finally:
        bench.close()
    track_s = [t.programme.duration_s + 5 for t, _ in planned_tracks]
    total = sum(p.estimated_s for p in planned) + sum(track_s)
    text = sys.stderr if args.json else sys.stdout  # with --json, stdout holds the JSON only
    print(
        f"campaign {campaign.name}: {len(planned)} sweeps and {len(planned_tracks)} tracking "
        f"runs on {config.source} ({config.backend}), about {duration_text(total)} of "
        "measurement",
        file=text,
    )
    if campaign.fit.after_each:
        print(f"  the film is refitted after each run ({', '.join(campaign.fit.free)}) and the "
              "next run planned from it", file=text)
    for i, p in enumerate(planned, 1):
        s = p.settings
        verdict = "ok" if p.problem is None else f"REFUSED: {p.problem}"
        print(
            f"  {i}. {s.dc_V:g} V DC + {s.ac_V:g} V AC, {s.start_hz:g}–{s.stop_hz:g} Hz, "
            f"{s.mode}: ~{duration_text(p.estimated_s)}  {verdict}",
            file=text,
        )
    for i, ((t, problem), seconds) in enumerate(zip(planned_tracks, track_s, strict=True), 1):
        verdict = "ok" if problem is None else f"REFUSED: {problem}"
        print(
            f"  track {i}. {t.programme.kind} {t.programme.text} + {t.ac_V:g} V AC, loop "
            f"{t.bandwidth_Hz:g} Hz: ~{duration_text(seconds)}  {verdict}",
            file=text,
        )
    refused = [p.problem for p in planned if p.problem]
    refused += [problem for _, problem in planned_tracks if problem]
    if refused:
        print(
            f"labrig campaign: error: {args.file}: {refused[0]}; {len(refused)} run(s) "
            "exceed the bench's limits; nothing was run",
            file=sys.stderr,
        )
        return EXIT_BAD_INPUT
    longest = max([p.longest_s for p in planned] + [t + 5 for t in track_s], default=0.0)
    fault = fault_problem(args.fault, longest)  # each run starts its bench's clock at 0
    if fault:
        raise ConfigError(f"labrig campaign: {fault.replace('the run', 'its longest run')}")
    long = too_long(total)
    if long and not args.yes:
        raise ConfigError(f"labrig campaign: {args.file}: {long}")
    if args.dry_run:
        if args.json:
            print_json(_plan_json(campaign.name, config.source, planned, planned_tracks, track_s))
        return 0
    folder = campaign_folder(args.out, campaign)
    progress = ProgressBar()

    def announce(i: int, s: object) -> None:
        if i:
            progress.close()
        if i < len(planned):
            print(
                f"sweep {i + 1}/{len(planned)}: {planned[i].settings.dc_V:g} V DC",
                file=sys.stderr,
            )

    # each sweep runs under its own exit guard, with its own bench's safe state
    def learned(step: LearnStep) -> None:  # [fit] after_each: one line per refit
        progress.close()
        warning = "warning: " if step.warning else ""
        print(f"labrig campaign: {warning}{step.text()}", file=sys.stderr)

    result = run_campaign(
        campaign, config, folder, faults=args.fault, record_sinks=[progress], on_sweep=announce,
        on_learn=learned,
    )
    progress.close()
    print((folder / "summary.md").read_text(encoding="utf-8"), file=text)
    print(f"sessions and summary in {folder}", file=text)
    if args.json:
        print_json(
            {
                "folder": str(folder),
                "stopped_early": result.stopped_early,
                "sweeps": [_jsonable(r) for r in summary_rows(result)],
            }
        )
    if result.stopped_early:
        print(f"labrig campaign: error: stopped early: {result.stopped_early}",
              file=sys.stderr)
        return EXIT_FAILED
    return 0


def _jsonable(row: dict[str, object]) -> dict[str, object]:
    """A summary row for JSON: NaN (a value the fit did not give) becomes null."""
    return {
        k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in row.items()
    }


def _plan_json(
    name: str, source: object, planned: list, tracks: list, track_s: list[float]
) -> dict[str, object]:
    """The dry run as JSON: each run's settings, estimated measurement time and verdict."""
    return {
        "campaign": name,
        "bench": str(source),
        "estimated_s": sum(p.estimated_s for p in planned) + sum(track_s),
        "sweeps": [
            {
                "dc_V": p.settings.dc_V,
                "ac_V": p.settings.ac_V,
                "start_Hz": p.settings.start_hz,
                "stop_Hz": p.settings.stop_hz,
                "mode": p.settings.mode,
                "estimated_s": p.estimated_s,
                "refused": p.problem,
            }
            for p in planned
        ],
        "tracks": [
            {"programme": f"{t.programme.kind} {t.programme.text}", "ac_V": t.ac_V,
             "estimated_s": seconds, "refused": problem}
            for (t, problem), seconds in zip(tracks, track_s, strict=True)
        ],
    }
