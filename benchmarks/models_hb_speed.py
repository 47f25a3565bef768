"""Harmonic balance's peak search: its speed against a baseline and the compiled ODE sweep.

At the cells of the map inside the film with AC drive (0 < Φ_AC ≤ Φ_DC; full model,
ζ_d = 0.02; decision 0053):

- **Candidates** (`bench_hb_speed_candidate`). `find_peak` of the checkout against a
  baseline revision's (`LABRIG_HB_BASELINE`, default `main`), alternately in one process,
  the least CPU time of five runs each; the same peak within 1 mHz at every cell.
- **Against the ODE sweep** (`bench_hb_speed_ode_ratio`). The compiled ODE sweep's time
  (at the default `SweepSettings`: two worker processes) over harmonic balance's at each
  cell, in wall and in CPU time; target: the median and the worst ≥ 100×. A speed
  helper's figure: the map's must-show is the share tables'
  (`models_hb_grid.bench_hb_grid_share_*`, both sweeps in one process each, every cell
  inside the film with a ratio or counted without one).

Per-cell figures go to the results file's details (the page keeps the summary).
"""

from __future__ import annotations

import math
import os
import resource
import time
from collections.abc import Callable

import numpy as np

from benchmarks.models_hb_grid import _baseline_module
from labrig.benchmarking import BenchResult, record_details, wall_seconds
from labrig.models import FullModel, load_actuator
from labrig.models.comparison import STABILITY_AC_V, STABILITY_DC_V
from labrig.models.dynamics import start_state
from labrig.models.errors import ModelError
from labrig.models.frequency_sweep import SweepSettings, find_resonance
from labrig.models.harmonic_balance import HBPeak, find_peak
from labrig.models.statics import is_physical

_FULL = FullModel(load_actuator())
_DAMPING = 0.02
_SPEED_RATIO = 100.0
#: The share's cells (0 < Φ_AC ≤ Φ_DC) inside the film where harmonic balance answers:
#: from 10 kV up the field at rest is already past the film's, and 5 kV + 1.6 kV, 5 kV +
#: 2 kV and 7.5 kV + 1.2 kV to 2 kV give no peak below the film's stretch limit (or none at
#: the harmonic cap).
FILM_CELLS: tuple[tuple[float, float], ...] = (
    (2500.0, 400.0),
    (2500.0, 800.0),
    (2500.0, 1200.0),
    (2500.0, 1600.0),
    (2500.0, 2000.0),
    (5000.0, 400.0),
    (5000.0, 800.0),
    (5000.0, 1200.0),
    (7500.0, 400.0),
    (7500.0, 800.0),
)
#: Each candidate's peak within this of the baseline's at every cell.
_SAME_PEAK_HZ = 1e-3
#: Runs of each side per cell (the least CPU time is kept; the machine is shared).
_REPEAT = 5


def _case(dc_V: float, ac_V: float) -> str:
    return f"{dc_V / 1000:g} kV + {ac_V / 1000:g} kV"


def _best_of(
    repeat: int, fns: tuple[Callable[[], HBPeak], ...]
) -> list[tuple[float, float, HBPeak]]:
    """(wall seconds, CPU seconds, peak) of the run of each function with the least CPU
    time, of `repeat` runs each, alternating so the load falls on all of them alike.

    CPU time (this process's, one BLAS thread) is the measure on a shared machine: under a
    load of 10–18 on 2 cores the wall time of the same call varied by 0.6–1.5× between
    runs, its CPU time by 0.94–1.03×."""
    runs: list[list[tuple[float, float, HBPeak]]] = [[] for _ in fns]
    for _ in range(repeat):
        for runs_of, fn in zip(runs, fns, strict=True):
            wall, cpu = time.perf_counter(), time.process_time()
            peak = fn()
            runs_of.append((time.perf_counter() - wall, time.process_time() - cpu, peak))
    return [min(r, key=lambda run: run[1]) for r in runs]


def bench_hb_speed_candidate() -> list[BenchResult]:
    """`find_peak` of this checkout against a baseline revision's, at the film's cells.

    The baseline is `LABRIG_HB_BASELINE` (a git revision; default `main`), its
    `models/harmonic_balance.py` imported beside this one. Target: the same peak within
    1 mHz at every cell; the speed-up over the cells' summed CPU time and per cell (median,
    least) are reported (a candidate is kept when it pays).
    """
    revision = os.environ.get("LABRIG_HB_BASELINE", "main")
    old = _baseline_module(revision)
    cells: list[dict[str, object]] = []
    old_total = new_total = worst_diff = 0.0
    ratios = []
    for dc_V, ac_V in FILM_CELLS:
        (_, old_s, old_peak), (_, new_s, new_peak) = _best_of(
            _REPEAT,
            (
                lambda d=dc_V, a=ac_V: old.find_peak(_FULL, d, a, _DAMPING),
                lambda d=dc_V, a=ac_V: find_peak(_FULL, d, a, _DAMPING),
            ),
        )
        diff = new_peak.freq_hz - old_peak.freq_hz
        old_total, new_total = old_total + old_s, new_total + new_s
        worst_diff = max(worst_diff, abs(diff))
        ratios.append(old_s / new_s)
        cells.append(
            {
                "cell": _case(dc_V, ac_V),
                "baseline_cpu_s": old_s,
                "cpu_s": new_s,
                "speed_up": old_s / new_s,
                "peak_difference_Hz": diff,
                "baseline_nodes": len(old_peak.curve.points),
                "nodes": len(new_peak.curve.points),
                "harmonics": new_peak.curve.max_harmonics_used,
                "load": os.getloadavg()[0],
            }
        )
        print(
            f"{_case(dc_V, ac_V)}: {revision} {old_s:.3f} s, this checkout {new_s:.3f} s "
            f"CPU, {old_s / new_s:.2f}x, peak {diff:+.2e} Hz",
            flush=True,
        )
    record_details("baseline", revision)
    record_details("cells", cells)
    return [
        BenchResult(
            f"speed-up over {revision}, summed CPU time of the {len(FILM_CELLS)} film "
            f"cells ({old_total:.2f} s -> {new_total:.2f} s)",
            old_total / new_total,
            "x",
        ),
        BenchResult(
            f"speed-up over {revision}, median cell (least {min(ratios):.2f}x, most "
            f"{max(ratios):.2f}x)",
            float(np.median(ratios)),
            "x",
        ),
        BenchResult(
            f"largest peak difference from {revision} over the cells",
            worst_diff,
            "Hz",
            f"<= {_SAME_PEAK_HZ:g} Hz",
            worst_diff <= _SAME_PEAK_HZ,
        ),
    ]


def bench_hb_speed_ode_ratio() -> list[BenchResult]:
    """Compiled ODE sweep time ÷ harmonic balance's at each share cell inside the film.

    Every cell of the map with 0 < Φ_AC ≤ Φ_DC (full model, ζ_d = 0.02). A cell whose
    equilibrium is already beyond the film is not counted; elsewhere harmonic balance's peak
    decides (the run of least CPU time of five): a peak the film survives counts, with the
    ODE sweep (`find_resonance` at its default settings, the `ode-sweep` method, compiled
    right-hand side, its two worker processes) run once in the same process. Target: the
    wall-time ratio's median and worst ≥ 100×. Beside it the CPU-time ratio (the sweep's
    own and its workers' CPU over harmonic balance's): on a shared machine the wall times
    measure the scheduler as much as the code, the CPU times the work.
    """
    cells: list[dict[str, object]] = []
    ratios: list[float] = []
    cpu_ratios: list[float] = []
    beyond: list[str] = []
    not_counted: list[str] = []
    for dc_V in STABILITY_DC_V:
        for ac_V in (a for a in STABILITY_AC_V if 0 < a <= dc_V):
            case = _case(dc_V, ac_V)
            if start_state(_FULL, dc_V).film_warnings:
                beyond.append(case)
                continue
            peak, why, hb_s, hb_cpu = _hb_best(dc_V, ac_V)
            if peak is None or not is_physical(peak.curve.warnings):
                not_counted.append(
                    f"{case} (HB: " + ("beyond the film" if peak is not None else why[:90]) + ")"
                )
                continue
            cpu_before = _cpu_with_children()
            try:
                ode_s, found = wall_seconds(
                    lambda d=dc_V, a=ac_V: find_resonance(_FULL, d, a, _DAMPING, SweepSettings())
                )
            except ModelError as exc:
                not_counted.append(f"{case} (ODE sweep: {str(exc)[:90]})")
                continue
            ode_cpu = _cpu_with_children() - cpu_before
            ratios.append(ode_s / hb_s)
            cpu_ratios.append(ode_cpu / hb_cpu)
            cells.append(
                {
                    "cell": case,
                    "hb_Hz": peak.freq_hz,
                    "hb_s": hb_s,
                    "hb_cpu_s": hb_cpu,
                    "harmonics": peak.curve.max_harmonics_used,
                    "ode_Hz": found.freq_hz,  # type: ignore[attr-defined]
                    "ode_s": ode_s,
                    "ode_cpu_s": ode_cpu,
                    "ratio": ode_s / hb_s,
                    "cpu_ratio": ode_cpu / hb_cpu,
                    "load": os.getloadavg()[0],
                }
            )
            print(
                f"{case}: HB {hb_s:.3g} s ({hb_cpu:.3g} s CPU, H "
                f"{peak.curve.max_harmonics_used}), ODE sweep {ode_s:.3g} s ({ode_cpu:.3g} s "
                f"CPU): {ode_s / hb_s:.1f}x wall, {ode_cpu / hb_cpu:.1f}x CPU",
                flush=True,
            )
    record_details("cells", cells)
    record_details("not_counted", not_counted)
    record_details("beyond_the_film_at_rest", beyond)
    if not ratios:
        return [BenchResult("cells where both answer inside the film", 0, "cells", ">= 1", False)]
    worst = cells[int(np.argmin(ratios))]["cell"]
    return [
        BenchResult(
            f"compiled ODE sweep (default SweepSettings, two workers) / HB wall time, median "
            f"of {len(ratios)} cells inside the film ({len(not_counted)} not counted, "
            f"{len(beyond)} beyond the film at rest; the must-show is bench_hb_grid_share_*)",
            float(np.median(ratios)),
            "x",
            f">= {_SPEED_RATIO:g}x",
            float(np.median(ratios)) >= _SPEED_RATIO,
        ),
        BenchResult(
            f"compiled ODE sweep (default SweepSettings) / HB wall time, worst cell ({worst})",
            min(ratios),
            "x",
            f">= {_SPEED_RATIO:g}x",
            min(ratios) >= _SPEED_RATIO,
        ),
        BenchResult(
            f"the same in CPU time, median (worst {min(cpu_ratios):.1f}x)",
            float(np.median(cpu_ratios)),
            "x",
        ),
    ]


def _hb_best(dc_V: float, ac_V: float) -> tuple[HBPeak | None, str, float, float]:
    """(peak or None, why not, wall and CPU seconds of the run of least CPU time of five)
    at one cell."""
    try:
        ((seconds, cpu, peak),) = _best_of(
            _REPEAT, (lambda: find_peak(_FULL, dc_V, ac_V, _DAMPING),)
        )
    except ModelError as exc:
        return None, str(exc), math.nan, math.nan
    return peak, "", seconds, cpu


def _cpu_with_children() -> float:
    """CPU seconds of this process and of its children that have ended (the sweep's
    worker processes end with its pool)."""
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return time.process_time() + kids.ru_utime + kids.ru_stime
