"""`labrig track`: follow the resonance with a phase-locked loop through a voltage programme."""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING

from labrig.cli_support import (
    EXIT_FAILED,
    add_bench_arguments,
    bench_choice,
    clock_note,
    finite_float,
    load_chosen_bench,
    output_problem,
    positive_float,
    print_json,
    print_table,
    renamed,
    whole_number,
)
from labrig.commands.bench_run import run_on_bench
from labrig.models import ConfigError
from labrig.session.naming import free_file, stamp

if TYPE_CHECKING:
    from labrig.measure.tracking import TrackSettings


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "track", help="track the resonance with a phase-locked loop through a DC programme"
    )
    add_bench_arguments(p)
    p.add_argument("--ac-V", dest="ac", type=finite_float, metavar="VOLTS",
                   help="AC amplitude of the drive, V")
    programme = p.add_mutually_exclusive_group()
    programme.add_argument("--ramp", metavar="START:STOP@RATE", help="DC ramp, V:V@V/s")
    programme.add_argument("--steps", metavar="V,V,…", help="DC steps, V (with --hold-s)")
    programme.add_argument("--list", metavar="V@S,…",
                           help="DC voltages, V, each with its dwell time, s")
    p.add_argument(
        "--shape", choices=("up", "down", "updown"), default="up", help="ramp direction(s)"
    )
    p.add_argument("--hold-s", dest="hold", type=positive_float, metavar="SECONDS",
                   help="hold of each step, s")
    p.add_argument(
        "--bandwidth-Hz", type=positive_float, default=1.0, metavar="HZ",
        help="loop bandwidth, Hz (default 1)"
    )
    p.add_argument(
        "--on-lock-loss",
        choices=("hold", "reacquire", "stop"),
        default="reacquire",
        help="what a loss of lock does (default reacquire)",
    )
    p.add_argument("--band-Hz", type=positive_float, default=20.0, metavar="HZ",
                   help="the loop stays within this of the model along the history")
    p.add_argument("--start-Hz", type=positive_float, default=None, metavar="HZ",
                   help="start the acquisition at this frequency (e.g. a sweep's f_r) instead "
                   "of the model's prediction; the band follows the model's course shifted "
                   "to it")
    p.add_argument("--search-span-Hz", type=finite_float, default=100.0, metavar="HZ",
                   help="an acquisition that finds nothing in the band searches this far "
                   "either side (0: fail at once; default 100)")
    p.add_argument("--windows-per-block", type=whole_number, default=2, metavar="N",
                   help="loop updates per DAQ block")
    p.add_argument("--refit-each-step", action="store_true",
                   help="with --steps or --list: refit the film after each step's hold from the "
                   "run so far (and --refit-from) and centre the next step's band on it; the "
                   "programme waits at the hold's end, the DC held, until the refit is in")
    p.add_argument("--refit-from", nargs="+", default=[], metavar="SESSION",
                   help="sessions (or campaign folders) measured before on this film: fitted "
                   "before the run (the acquisition starts at the fitted film's resonance, "
                   "unless --start-Hz) and, with --refit-each-step, in every refit")
    p.add_argument("--out", type=Path, default=None, metavar="FILE",
                   help="the session FILE to write (default: recordings/track-<time>.h5)")
    p.add_argument(
        "--characterise",
        action="store_true",
        help="virtual bench: frequency noise (Allan deviation) and ramp lag against the loop "
        "bandwidth, charted into --chart",
    )
    p.add_argument("--bandwidths-Hz", dest="bandwidths", default="0.1,0.3,1,2,4",
                   metavar="HZ,HZ,…", help="with --characterise: loop bandwidths to measure, Hz")
    p.add_argument("--chart", type=Path, default=Path("docs/images/track-tradeoff.png"),
                   metavar="PNG", help="with --characterise: where the chart goes")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    for old, new in RENAMED.items():
        renamed(p, old, new)
    p.set_defaults(handler=run)


#: The flags' spellings before decision 0043, accepted for one release.
RENAMED = {"--ac": "--ac-V", "--hold": "--hold-s", "--bandwidths": "--bandwidths-Hz"}


def settings_from(args: argparse.Namespace, dc_ramp_V_per_s: float) -> TrackSettings:
    """TrackSettings from the command line; a bad value is a one-line ConfigError."""
    from labrig.measure.programme import (
        dwell_list,
        parse_list,
        parse_ramp,
        parse_steps_text,
        steps,
    )
    from labrig.measure.tracking import TrackSettings

    if args.ac is None:
        raise ConfigError("labrig track: --ac-V VOLTS is required")
    if args.ramp:
        programme = parse_ramp(args.ramp, args.shape)
    elif args.steps:
        if args.hold is None:
            raise ConfigError("labrig track: --steps needs --hold-s SECONDS")
        programme = steps(parse_steps_text(args.steps), args.hold, dc_ramp_V_per_s)
    elif args.list:
        programme = dwell_list(parse_list(args.list), dc_ramp_V_per_s)
    else:
        raise ConfigError(
            "labrig track: give a programme: --ramp, --steps (with --hold-s) or --list")
    if args.hold is not None and not args.steps:
        raise ConfigError("labrig track: --hold-s goes with --steps")
    if getattr(args, "refit_each_step", False) and args.ramp:
        raise ConfigError(
            "labrig track: --refit-each-step goes with --steps or --list (a ramp has no holds "
            "to refit after)"
        )
    return TrackSettings(
        ac_V=args.ac,
        programme=programme,
        bandwidth_Hz=args.bandwidth_Hz,
        on_lock_loss=args.on_lock_loss,
        band_Hz=args.band_Hz,
        windows_per_block=args.windows_per_block,
        start_hz=args.start_Hz,
        search_span_Hz=args.search_span_Hz,
        refit_each_step=getattr(args, "refit_each_step", False),
    )


def default_path(folder: Path = Path("recordings")) -> Path:
    """<folder>/track-<time>.h5 (the lab folder's recordings/), never an existing file."""
    return free_file(folder, f"track-{stamp()}")


def run(args: argparse.Namespace) -> int:
    if args.characterise:
        return _characterise(args)
    from labrig.bench.plant_film import plant_film_note
    from labrig.measure.sweep_checks import late_fault_warnings
    from labrig.measure.track_run import estimated_s, run_track

    config = load_chosen_bench(args)
    settings = settings_from(args, config.limits.dc_ramp_V_per_s)
    path = args.out or default_path(bench_choice(args).recordings)
    problem = output_problem(path, folder=False, make_parents=args.out is None)
    if problem:
        raise ConfigError(f"labrig track: --out {path}: {problem}")
    expected_s = estimated_s(settings, config.limits.dc_ramp_V_per_s)
    for warning in late_fault_warnings(args.fault, expected_s, "the lock is lost and "
                                       "re-acquired, which holds the programme's clock"):
        print(f"labrig track: warning: {warning}", file=sys.stderr)
    learning = None
    if settings.refit_each_step or args.refit_from:
        from labrig.identify.step_learning import StepLearning

        learning = StepLearning.prepare(config.actuator_path, list(args.refit_from))
        if learning.before:
            print(f"labrig track: {learning.before}", file=sys.stderr)
        start_hz = learning.start_hz(settings.programme.start_V)
        if settings.start_hz is None and start_hz is not None:
            settings = replace(settings, start_hz=start_hz)
    refits_for = learning.refits_for if learning and settings.refit_each_step else None
    outcome = run_on_bench(
        config, args.fault,
        lambda bench, progress: run_track(
            bench, settings, path, record_sinks=[progress], refits_for=refits_for
        ),
    )
    summary = outcome.summary()
    film_note = plant_film_note(config)
    if film_note:
        summary["plant_film"] = film_note
    if args.json:
        print_json(summary)
    else:
        rows = [
            ("file", summary["file"]),
            ("exit status", summary["exit_status"]
             + (f" ({summary['reason']})" if summary["reason"] else "")),
            ("updates", str(summary["points"])),
            ("measurement time", f"{summary['duration_s']:.1f} s (DAQ)"),
            ("wall time", f"{summary['wall_s']:.1f} s{clock_note(config)}"),
            ("locked", f"{summary['lock_fraction']:.1%}"),
        ]
        if summary.get("tracking_error_rms_Hz") is not None:
            error = summary["tracking_error_rms_Hz"]
            rows.append(("error vs the plant's truth", f"{error:.4f} Hz rms"))
        for r in summary["resonance_at"]:
            rows.append(
                (
                    f"{r['dc_V']:g} V ({r['direction']})",
                    f"{r['resonance_Hz']:.3f} ± {r['resonance_stderr_Hz']:.3f} Hz, "
                    f"Q {r['q']:.1f}, k_end {r['stiffness_N_per_m']:.0f} N/m, "
                    f"model {r['model_resonance_Hz']:.3f} Hz",
                )
            )
        for line in summary.get("refits", []):
            rows.append(("refit", line))
        if film_note:
            rows.append(("plant's film", film_note))
        print_table(rows, title="Tracking")
    return 0 if outcome.result.exit_status == "success" else EXIT_FAILED


def _characterise(args: argparse.Namespace) -> int:
    from labrig.cli_support import float_list
    from labrig.reports.tracking import characterise, write_tradeoff_chart

    config = load_chosen_bench(args)
    if config.backend != "sim":
        raise ConfigError("labrig track: --characterise runs on the virtual bench only (--sim)")
    try:
        bandwidths = float_list(args.bandwidths)
    except argparse.ArgumentTypeError as exc:
        raise ConfigError(f"labrig track: --bandwidths-Hz: {exc}") from None
    results = characterise(config, bandwidths, ac_V=args.ac or 150.0)
    write_tradeoff_chart(results, args.chart)
    if args.json:
        print_json({"chart": str(args.chart), "results": [r.as_dict() for r in results]})
    else:
        print_table(
            [
                (
                    f"{r.bandwidth_Hz:g} Hz",
                    f"ADEV(1 s) {r.adev_at(1.0) * 1e3:.2f} mHz, ramp lag {r.lag_s:.3f} s, "
                    f"error {r.error_rms_Hz * 1e3:.1f} mHz rms",
                )
                for r in results
            ]
            + [("chart", str(args.chart))],
            title="Tracking: speed against accuracy",
        )
    return 0
