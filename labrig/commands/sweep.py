"""`labrig sweep`: measure one frequency response and fit its resonance."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from labrig.cli_support import (
    EXIT_FAILED,
    add_bench_arguments,
    bench_choice,
    clock_note,
    finite_float,
    load_chosen_bench,
    output_problem,
    print_json,
    print_table,
    renamed,
    whole_number,
)
from labrig.commands.bench_run import run_on_bench
from labrig.measure.fit import ResonanceFit
from labrig.measure.sweep import SweepSettings
from labrig.measure.sweep_config import Refusal, sweep_problem
from labrig.models import ConfigError
from labrig.session.naming import free_file, stamp

#: A uniform sweep's grid when --points is not given.
UNIFORM_POINTS = 50


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("sweep", help="measure a stepped-sine frequency response")
    add_bench_arguments(p)
    p.add_argument("--dc-V", dest="dc", type=finite_float, required=True, metavar="VOLTS",
                   help="DC voltage, V")
    p.add_argument("--ac-V", dest="ac", type=finite_float, required=True, metavar="VOLTS",
                   help="AC amplitude, V")
    p.add_argument(
        "--start-Hz",
        dest="start",
        type=finite_float,
        default=1.0,
        metavar="HZ",
        help="first frequency, Hz (default: 1)",
    )
    p.add_argument(
        "--stop-Hz",
        dest="stop",
        type=finite_float,
        default=500.0,
        metavar="HZ",
        help="last frequency, Hz (default: 500)",
    )
    p.add_argument(
        "--points",
        type=whole_number,
        default=None,
        help=f"grid points of a uniform sweep (implies --mode uniform; default: "
        f"{UNIFORM_POINTS}); refused with --mode adaptive, which chooses its own points",
    )
    p.add_argument(
        "--spacing",
        choices=("linear", "log"),
        default=None,
        help="grid spacing of a uniform sweep (implies --mode uniform; default: linear)",
    )
    p.add_argument(
        "--mode",
        choices=("uniform", "adaptive"),
        default=None,
        help="adaptive: a coarse pass, then points clustered where the fit says the "
        "resonance is, measured twice so the film's creep is resolved; uniform: the "
        "--points grid (default: adaptive, or uniform when --points or --spacing is given)",
    )
    p.add_argument(
        "--resonance-Hz",
        dest="resonance_Hz",
        type=finite_float,
        default=None,
        metavar="HZ",
        help="adaptive: plan the dense points around a resonance expected at HZ (e.g. a "
        "tracking run's f_r) instead of the model's prediction",
    )
    p.add_argument(
        "--search-span-Hz",
        type=finite_float,
        default=100.0,
        metavar="HZ",
        help="adaptive: a first pass that sees no peak inside --start-Hz … --stop-Hz searches "
        "this far beyond the edge (cut to what the bench allows; 0: never; default 100)",
    )
    p.add_argument(
        "--out",
        type=Path,
        default=None,
        metavar="FILE",
        help="the session FILE to write (default: recordings/sweep-<time>-<dc>V.h5)",
    )
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.add_argument(
        "--yes",
        action="store_true",
        help="run even when the estimated time exceeds a day (otherwise refused)",
    )
    for old, new in RENAMED.items():
        renamed(p, old, new)
    p.set_defaults(handler=run)


#: The flags' spellings before decision 0043, accepted for one release.
RENAMED = {"--dc": "--dc-V", "--ac": "--ac-V", "--start": "--start-Hz", "--stop": "--stop-Hz"}

#: Sweep-table keys and the flags that set them.
FLAGS = {
    "dc_V": "--dc-V",
    "ac_V": "--ac-V",
    "start_hz": "--start-Hz",
    "stop_hz": "--stop-Hz",
    "points": "--points",
    "start_resonance_hz": "--resonance-Hz",
    "search_span_hz": "--search-span-Hz",
}


def sweep_mode(args: argparse.Namespace) -> str:
    """The sweep's mode: --mode if given, else uniform when a grid flag (--points,
    --spacing) is given, else adaptive (decision 0038). A grid flag with --mode adaptive is
    refused: the adaptive plan places its own points, so the flag would be ignored."""
    grid_flags = [
        flag
        for flag, value in (("--points", args.points), ("--spacing", args.spacing))
        if value is not None
    ]
    if args.mode is None:
        return "uniform" if grid_flags else "adaptive"
    if args.mode == "adaptive" and grid_flags:
        raise ConfigError(
            f"labrig sweep: {grid_flags[0]} sets the grid of a uniform sweep; --mode adaptive "
            "places its own points (leave out the one or the other)"
        )
    return str(args.mode)


def settings_from(args: argparse.Namespace) -> SweepSettings:
    """Sweep settings from the command line; a bad value is a one-line ConfigError."""
    settings = SweepSettings(
        dc_V=args.dc,
        ac_V=args.ac,
        start_hz=args.start,
        stop_hz=args.stop,
        points=UNIFORM_POINTS if args.points is None else args.points,
        spacing=args.spacing or "linear",
        mode=sweep_mode(args),
        start_resonance_hz=args.resonance_Hz,
        search_span_hz=args.search_span_Hz,
    )
    if settings.mode == "uniform" and args.resonance_Hz is not None:
        raise ConfigError(
            "labrig sweep: --resonance-Hz places an adaptive sweep's points; a uniform sweep "
            "measures its grid (leave out the one or the other)"
        )
    problem = sweep_problem(settings, ref=_flag_ref)
    if problem is not None:
        raise refused(Refusal(*problem))
    return settings


def _flag_ref(key: str, value: float) -> str:
    flag = FLAGS.get(key)
    return f"{flag} {value:g}" if flag else f"{key} = {value:g} (the default)"


def refused(refusal: Refusal) -> ConfigError:
    """A refusal as the command line names it (flags, not sweep-table keys)."""
    name = FLAGS.get(refusal.key or "", refusal.key)
    return ConfigError(f"labrig sweep: {refusal.text(name, sep=' ')}")


def default_path(dc_V: float, folder: Path = Path("recordings")) -> Path:
    """<folder>/sweep-<time>-<dc>V.h5 (the lab folder's recordings/), never an existing file."""
    return free_file(folder, f"sweep-{stamp()}-{dc_V:g}V")


def fit_text(fit: ResonanceFit) -> str:
    """The fit's verdict in one line: status, χ²_red, the terms it needed, the reason."""
    terms = "SDOF" + (" + " + ", ".join(fit.terms) if fit.terms else "")
    text = f"{fit.status} (χ²_red = {fit.chi2_reduced:.2f}, {terms})"
    return f"{text}: {fit.status_reason}" if fit.status_reason else text


def run(args: argparse.Namespace) -> int:
    from labrig.bench.instruments import plan_bench
    from labrig.bench.plant_film import plant_film_note
    from labrig.measure.measurement import run_sweep
    from labrig.measure.sweep_checks import (
        check_sweep,
        fault_problem,
        late_fault_warnings,
        too_long,
    )

    config = load_chosen_bench(args)
    settings = settings_from(args)
    path = args.out or default_path(settings.dc_V, bench_choice(args).recordings)
    problem = output_problem(path, folder=False, make_parents=args.out is None)
    if problem:
        raise ConfigError(f"labrig sweep: --out {path}: {problem}")
    planning = plan_bench(config, faults=args.fault)  # no hardware touched, no voltage
    try:
        check = check_sweep(planning, settings)
    finally:
        planning.close()
    if check.refusal is not None:
        raise refused(check.refusal)
    fault = fault_problem(args.fault, check.longest_s)
    if fault:
        raise ConfigError(f"labrig sweep: {fault}")
    for warning in late_fault_warnings(
        args.fault, check.estimated_s, "the points take longer to settle"
    ):
        print(f"labrig sweep: warning: {warning}", file=sys.stderr)
    long = too_long(check.estimated_s)
    if long and not args.yes:
        raise ConfigError(f"labrig sweep: {long}")
    outcome = run_on_bench(
        config,
        args.fault,
        lambda bench, progress: run_sweep(bench, settings, path, record_sinks=[progress]),
    )
    fit, pred, result = outcome.fit, outcome.prediction, outcome.result
    film_note = plant_film_note(config)
    if args.json:
        summary = outcome.summary()
        if film_note:
            summary["plant_film"] = film_note
        print_json(summary)
    else:
        rows = [
            ("file", str(path)),
            ("exit status", result.exit_status + (f" ({result.reason})" if result.reason else "")),
            ("points", str(len(result.points))),
            ("measurement time", f"{result.measurement_s:.1f} s (DAQ)"),
            ("wall time", f"{result.wall_s:.1f} s{clock_note(config)}"),
        ]
        if fit:
            rows += [
                ("resonance", f"{fit.resonance_Hz:.3f} ± {fit.resonance_stderr_Hz:.3f} Hz"),
                ("Q", f"{fit.q:.1f} ± {fit.q_stderr:.1f}"),
                (
                    "stiffness k_end",
                    f"{fit.stiffness_N_per_m:.1f} ± {fit.stiffness_stderr_N_per_m:.1f} N/m",
                ),
                ("fit", fit_text(fit)),
            ]
            if fit.drift_Hz_per_s is not None:
                rows.append(
                    (
                        "resonance drift",
                        f"{fit.drift_Hz_per_s:+.4f} ± {fit.drift_stderr_Hz_per_s:.4f} Hz/s "
                        "(the film creeping)",
                    )
                )
        else:
            rows.append(("fit", f"refused: {outcome.fit_error}"))
        if pred:
            rows.append(("model", f"{pred.resonance_Hz:.3f} Hz ({pred.method})"))
            if fit:
                rows.append(("measured − model", f"{fit.resonance_Hz - pred.resonance_Hz:+.3f} Hz"))
        rows += [("warning", w) for w in outcome.warnings]
        if film_note:
            rows.append(("plant's film", film_note))
        print_table(rows, title="Sweep")
    return 0 if result.exit_status == "success" else EXIT_FAILED
