"""`labrig model response | compare | scene`: the actuator's dynamic response.

Importing this module registers the `ode-sweep` and `harmonic-balance` resonance methods,
so `labrig model resonance --method` offers them.
"""

from __future__ import annotations

import argparse
import csv
import logging
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

import labrig.models.frequency_sweep as frequency_sweep
import labrig.models.harmonic_balance as harmonic_balance
from labrig.cli_support import (
    EXIT_FAILED,
    finite_float,
    float_list,
    positive_float,
    print_json,
    print_table,
    renamed,
    whole_number,
)
from labrig.commands.engine_options import (
    add_engine_arguments,
    describe,
    print_notes,
    runner_of,
)
from labrig.commands.model import add_model_arguments, build_model
from labrig.models import load_actuator
from labrig.models.dynamics import beyond_film, start_state
from labrig.models.errors import ModelError
from labrig.models.methods import OperatingPoint
from labrig.models.protocol import ActuatorModel
from labrig.models.scenes import SCENES, choose, measurements_for

log = logging.getLogger(__name__)


def register(msub: argparse._SubParsersAction) -> None:
    resp = msub.add_parser("response", help="steady response over a frequency range (ODE or HB)")
    add_model_arguments(resp)
    resp.add_argument("--ac-V", dest="ac", type=positive_float, required=True,
                      metavar="VOLTS", help="AC amplitude, V")
    resp.add_argument("--start-Hz", dest="start", type=positive_float, required=True,
                      metavar="HZ", help="first drive frequency, Hz")
    resp.add_argument("--stop-Hz", dest="stop", type=positive_float, required=True,
                      metavar="HZ", help="last drive frequency, Hz")
    resp.add_argument("--points", type=_points, default=51, help="frequencies (default 51)")
    resp.add_argument("--method", choices=("ode", "hb"), default="hb",
                      help="ode: numerical stepped sweep; hb: harmonic balance (default)")
    resp.add_argument("--damping", type=_damping, default=0.02,
                      help="added viscous damping ratio ζ_d (default 0.02)")
    resp.add_argument("--out", dest="csv", type=Path, default=None, metavar="FILE",
                      help="write the response as a CSV FILE (default: a table on standard "
                      "output)")
    for old, new in {"--ac": "--ac-V", "--start": "--start-Hz", "--stop": "--stop-Hz",
                     "--csv": "--out"}.items():
        renamed(resp, old, new)  # the spellings before decision 0043
    resp.set_defaults(handler=run_response)

    cmp_ = msub.add_parser("compare", help="every resonance method against the reference")
    cmp_.add_argument("--actuator", default=None, metavar="FILE",
                      help="actuator TOML (default: the shipped li2021 preset)")
    cmp_.add_argument("--dc-V", dest="dc", type=_voltages, default=(1150.0, 2150.0, 3150.0),
                      metavar="LIST", help="DC voltages, V (default 1150,2150,3150)")
    cmp_.add_argument("--ac-V", dest="ac", type=positive_float, default=150.0, metavar="VOLTS",
                      help="AC amplitude, V (default 150)")
    cmp_.add_argument("--damping", type=_dampings, default=(0.02,), metavar="LIST",
                      help="damping ratios ζ_d, e.g. 0.02,0.05,0.1: the comparison runs at "
                           "each and damping.png charts each method's error against ζ_d "
                           "(default 0.02)")
    cmp_.add_argument("--grid-damping", type=_damping, default=None, metavar="RATIO",
                      help="damping ratio of the stability grid (default: the first --damping)")
    cmp_.add_argument("--grid-dc-V", dest="grid_dc", type=_voltages, default=None,
                      metavar="LIST",
                      help="stability map DC voltages, V (default 0 to 20000 in steps of 2500)")
    cmp_.add_argument("--grid-ac-V", dest="grid_ac", type=_voltages, default=None,
                      metavar="LIST",
                      help="stability map AC amplitudes, V (default 0 to 2000 in steps of 400)")
    cmp_.add_argument("--no-grid", action="store_true",
                      help="skip the stability grid (only compare.csv, the charts, summary.md)")
    cmp_.add_argument("--out", type=Path, required=True, metavar="DIR",
                      help="the DIR to write compare.csv, the charts and summary.md into")
    cmp_.add_argument("--json", action="store_true",
                      help="print the files written, the times and compare.csv's rows as JSON")
    add_engine_arguments(cmp_)
    for old, new in {"--dc": "--dc-V", "--ac": "--ac-V", "--grid-dc": "--grid-dc-V",
                     "--grid-ac": "--grid-ac-V"}.items():
        renamed(cmp_, old, new)  # the spellings before decision 0043
    cmp_.set_defaults(handler=run_compare)

    sc = msub.add_parser("scene", help="the cheapest method within a scene's budgets")
    sc.add_argument("--scene", choices=sorted(SCENES), required=True,
                    help="the task and its budgets of time and error (docs/response-methods.md)")
    sc.add_argument("--actuator", default=None, metavar="FILE",
                    help="actuator TOML (default: the shipped li2021 preset)")
    sc.add_argument("--dc-V", dest="dc", type=finite_float, required=True, metavar="VOLTS",
                    help="DC voltage, V")
    sc.add_argument("--ac-V", dest="ac", type=finite_float, default=150.0, metavar="VOLTS",
                    help="AC amplitude, V (default 150)")
    sc.add_argument("--damping", type=_damping, default=0.02,
                    help="added viscous damping ratio ζ_d (default 0.02)")
    sc.add_argument("--measurements", type=Path, default=None, metavar="DIR",
                    help="a `model compare` output folder (default: measure now)")
    sc.add_argument("--json", action="store_true", help="print the result as JSON")
    for old, new in {"--dc": "--dc-V", "--ac": "--ac-V"}.items():
        renamed(sc, old, new)  # the spellings before decision 0043
    sc.set_defaults(handler=run_scene)


def _points(text: str) -> int:
    n = whole_number(text)
    if not 2 <= n <= 100000:
        raise argparse.ArgumentTypeError(f"{text!r} must be between 2 and 100000")
    return n


def _damping(text: str) -> float:
    value = finite_float(text)
    if not 0.0 <= value < 1.0:
        raise argparse.ArgumentTypeError(f"{text!r} must be a damping ratio in [0, 1)")
    return value


def _dampings(text: str) -> tuple[float, ...]:
    values = float_list(text)
    if not values or any(not 0.0 <= v < 1.0 for v in values):
        raise argparse.ArgumentTypeError(
            f"{text!r} must be damping ratios in [0, 1) separated by commas")
    if len(set(values)) != len(values):
        raise argparse.ArgumentTypeError(f"{text!r} lists a damping ratio twice")
    return values


def _voltages(text: str) -> tuple[float, ...]:
    values = float_list(text)
    if not values or any(v < 0 for v in values):
        raise argparse.ArgumentTypeError(f"{text!r} must be voltages >= 0 separated by commas")
    return values


# -- response ---------------------------------------------------------------------------------
RESPONSE_COLUMNS = ("freq_Hz", "amplitude", "harmonic_f", "harmonic_2f", "harmonic_half",
                    "mean_stretch", "min_stretch", "max_stretch", "stability", "physical",
                    "status")


def _mark_physical(model: ActuatorModel, dc_V: float, rows: list[dict[str, object]]
                   ) -> list[str]:
    """Each row's `physical`: would the film survive that orbit? And the curve's warnings.

    The rule is the models' own (`models.dynamics.beyond_film`, decision 0024): an orbit is
    only on paper when its equilibrium is, or when its largest stretch passes the film's
    stretch limit."""
    start = start_state(model, dc_V)
    for r in rows:
        top = r.get("max_stretch")
        if top is None:  # no solution at this frequency: only the equilibrium can tell
            r["physical"] = False if start.film_warnings else None
        else:
            r["physical"] = not beyond_film(model, start, float(top))
    beyond = sum(r["physical"] is False for r in rows)
    if not beyond:
        return list(start.film_warnings)
    tops = [float(r["max_stretch"]) for r in rows if r.get("max_stretch") is not None]
    film = beyond_film(model, start, max(tops)) if tops else start.film_warnings
    return [*film, f"{beyond} of {len(rows)} rows are beyond the film's limits "
            "(column physical = False)"]


def run_response(args: argparse.Namespace) -> int:
    if args.stop <= args.start:
        raise ModelError(f"--stop-Hz {args.stop:g} must be above --start-Hz {args.start:g}")
    model = build_model(args)
    freqs = np.linspace(args.start, args.stop, args.points)
    t0 = time.perf_counter()
    rows: list[dict[str, object]] = []
    if args.method == "ode":
        result = frequency_sweep.sweep(model, args.dc, args.ac, freqs, args.damping)
        warnings = list(result.warnings)
        for p in result.points:
            rows.append({"freq_Hz": p.freq_hz, "amplitude": p.amplitude,
                         "harmonic_f": p.harmonic_f, "harmonic_2f": p.harmonic_2f,
                         "harmonic_half": p.harmonic_half, "mean_stretch": p.mean_stretch,
                         "min_stretch": p.min_stretch, "max_stretch": p.max_stretch,
                         "stability": None,
                         "status": "ok" if p.converged else "no-convergence"})
        extra = {"settle_s_max": max(p.settle_s for p in result.points),
                 "workers": result.workers_used}
    else:
        curve, samples = harmonic_balance.response_at(model, args.dc, args.ac, freqs,
                                                      args.damping)
        warnings = list(curve.warnings) + ([curve.message] if curve.message else [])
        for s in samples:
            if not s.points:
                rows.append({"freq_Hz": s.freq_hz, "status": s.status} |
                            dict.fromkeys(RESPONSE_COLUMNS[1:-1]))
            for p in s.points:
                rows.append({"freq_Hz": p.freq_hz, "amplitude": p.amplitude,
                             "harmonic_f": p.harmonic_f, "harmonic_2f": p.harmonic_2f,
                             "harmonic_half": None, "mean_stretch": p.mean_stretch,
                             "min_stretch": p.min_stretch, "max_stretch": p.max_stretch,
                             "stability": p.stability, "status": "ok"})
        extra = {"folds_Hz": list(curve.folds_hz), "curve_status": curve.status,
                 "bifurcations": [{"kind": b.kind, "freq_Hz": b.freq_hz,
                                   "amplitude": b.amplitude} for b in curve.bifurcations],
                 "harmonics_max": curve.max_harmonics_used}
    warnings += _mark_physical(model, args.dc, rows)
    elapsed = time.perf_counter() - t0
    meta = {"model": model.name, "method": args.method, "dc_V": args.dc, "ac_V": args.ac,
            "damping": args.damping, "elapsed_s": elapsed, "warnings": warnings} | extra
    if args.csv is not None:
        _write_response_csv(args.csv, rows)
    if args.json:
        print_json(meta | {"points": rows})
    elif args.csv is None:
        print(f"{args.method} response, {model.name} model, {args.dc:g} V DC + {args.ac:g} V "
              f"AC, ζ_d = {args.damping:g}: {len(rows)} rows in {elapsed:.3g} s")
        print(f"{'f [Hz]':>10} {'amplitude':>11} {'|f|':>10} {'|2f|':>10}  status")
        for r in rows:
            amp = "" if r["amplitude"] is None else f"{r['amplitude']:.5f}"
            h1 = "" if r["harmonic_f"] is None else f"{r['harmonic_f']:.5f}"
            h2 = "" if r["harmonic_2f"] is None else f"{r['harmonic_2f']:.5f}"
            note = " (unstable branch)" if r["stability"] == "unstable" else ""
            if r["physical"] is False:
                note += " (beyond the film's limits)"
            print(f"{r['freq_Hz']:>10.3f} {amp:>11} {h1:>10} {h2:>10}  {r['status']}{note}")
        for b in extra.get("bifurcations", []):
            print(f"{b['kind']} at {b['freq_Hz']:.3f} Hz (amplitude {b['amplitude']:.4g}; "
                  "Floquet multiplier leaving the unit circle)")
        for w in warnings:
            print(f"warning: {w}")
    else:
        print(f"wrote {len(rows)} rows to {args.csv} ({elapsed:.3g} s)", file=sys.stderr)
    bad = any(r["status"] != "ok" for r in rows)
    return EXIT_FAILED if bad else 0


def _write_response_csv(path: Path, rows: list[dict[str, object]]) -> None:
    from labrig.output_file import write_atomic

    def write(fh: Any) -> None:
        writer = csv.writer(fh)
        writer.writerow(RESPONSE_COLUMNS)
        for r in rows:
            writer.writerow(["" if r.get(c) is None else r[c] for c in RESPONSE_COLUMNS])

    write_atomic(path, write)


# -- compare ----------------------------------------------------------------------------------
def run_compare(args: argparse.Namespace) -> int:
    from labrig.models.comparison import STABILITY_AC_V, STABILITY_DC_V
    from labrig.reports.compare import write_report

    started = time.perf_counter()
    params = load_actuator(args.actuator)
    from labrig.output_file import make_folder

    make_folder(args.out)
    grid = None if args.no_grid else (args.grid_dc or STABILITY_DC_V,
                                          args.grid_ac or STABILITY_AC_V)
    with runner_of(args) as runner:
        times, written = write_report(params, args.out, args.dc, args.ac, args.damping, grid,
                                      grid_damping=args.grid_damping, runner=runner)
    print_notes(runner.stats)
    wall = time.perf_counter() - started
    text = (f"wrote {', '.join(written)} to {args.out} in {wall:.1f} s (comparison "
            f"{times.compare_s:.1f} s, stability map {times.stability_s:.1f} s, files and "
            f"charts {wall - times.total_s:.1f} s; {describe(runner.stats)})")
    if not args.json:
        print(text)
        return 0
    print(text, file=sys.stderr)
    with (args.out / "compare.csv").open(newline="", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    print_json({
        "out": str(args.out),
        "files": list(written),
        "wall_s": {"total": wall, "comparison": times.compare_s,
                   "stability_grid": times.stability_s,
                   "files_and_charts": wall - times.total_s},
        "tasks": {"computed": runner.stats.computed, "cached": runner.stats.cached,
                  "scheduler": runner.stats.scheduler, "workers": runner.stats.workers},
        "rows": rows,
    })
    return 0


# -- scene ------------------------------------------------------------------------------------
def run_scene(args: argparse.Namespace) -> int:
    from labrig.reports.compare import read_measurements

    op = OperatingPoint(dc_V=args.dc, ac_V=args.ac, damping=args.damping)
    if args.measurements is not None:
        rows = read_measurements(args.measurements)
    else:
        from labrig.models.comparison import measure_steps
        from labrig.progress import TaskProgress

        progress = TaskProgress(measure_steps(), "steps (the ODE reference, then each method)")
        try:
            rows = measurements_for(load_actuator(args.actuator), op, on_step=progress.step)
        finally:
            progress.close()
    choice = choose(args.scene, op, rows)
    log.info("scene choice: %s", choice.reason)
    if args.json:
        print_json(choice.as_dict())
    else:
        print_table([
            ("scene", choice.scene),
            ("method", f"{choice.method} ({choice.model})" if choice.method else "none"),
            ("within budget", "yes" if choice.within_budget else "no"),
            ("estimated error", "–" if choice.estimated_error_Hz is None
             else f"{choice.estimated_error_Hz:+.3g} Hz"),
            ("estimated time", "–" if choice.estimated_time_s is None
             else f"{choice.estimated_time_s * 1e3:.3g} ms"),
            ("why", choice.reason),
        ], title="Scene choice")
    return 0 if choice.method else EXIT_FAILED
