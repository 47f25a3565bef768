"""Harmonic balance on the stability grid, and the up/down ODE sweeps at the two-fold case.

Issue 14's must-shows, measured in one run:

- **Convergence** (`bench_hb_grid_convergence`). On the map's grid
  (`models.comparison.STABILITY_DC_V × STABILITY_AC_V`, full model, ζ_d = 0.02) at every
  cell with AC drive: the sweep from rest (`comparison.reference` at
  `GRID_REFERENCE_SETTINGS`), the ODE sweep (`find_resonance` at the default
  `SweepSettings`, the `ode-sweep` method) and harmonic balance (`find_peak`), the cells
  sorted by the map's reference there (`convergence_sort`). Where the response is
  single-valued the sweep from rest is the oracle: target within 0.05 Hz and ≥ 100× faster
  at ≥ 90 % of those cells. Where it folds the sweep from rest measures the edge of the
  equilibrium's basin, so harmonic balance's distance to it is reported beside its
  distance to the map's reference (orbits' vertex or branch peak), with no target. The
  map's must-show figures are the share tables' (below), not these.
- **Against a branch-following sweep** (`bench_hb_grid_branch_reference`). At the same 12
  cells, harmonic balance's peak against the peak a stepped ODE sweep reaches by following
  its branch to its end (`models.hysteresis.branch_peak`: each step from the last one's
  state, jumps bisected to 0.01 Hz, dashpot frozen as harmonic balance has it), the
  like-with-like oracle at folded cells, where the from-rest reference measures a basin
  boundary instead. Same targets: within 0.05 Hz and ≥ 100× faster.
- **Orbit check** (`bench_hb_grid_orbit_check`). At the same cells, harmonic balance's
  stable orbits at its peak ±0.15 Hz integrated by scipy from their own states: they hold,
  and the integrated amplitudes' vertex is the oracle for the peak (a flat top resolved
  where the branch sweep's settling cannot resolve it). Target: within 0.05 Hz.
- **The tally** (`bench_hb_grid_tally`). The orbit check and the ODE sweep's time at
  each of the 12 cells in one process, so both halves of the target (within 0.05 Hz
  of the vertex, ≥ 100× faster than the ODE sweep) are measured under one load.
- **Speed of the peak search** (`bench_hb_grid_peak_speed`). At the four cells measured
  against the branch-following sweep, `find_peak` against a baseline in one process,
  alternately (best of two each): by default the same code with the fine search of before
  (steps of 0.05, no lowering of H, folds at node midpoints); with
  `LABRIG_HB_BASELINE=<git revision>` that revision's `models/harmonic_balance.py`.
  Target: the same peak within 0.005 Hz.
- **Stability.** 2150 V DC + 800 V AC: the folds harmonic balance predicts (Floquet
  multiplier through +1) against stepped ODE sweeps up and down at 0.05 Hz steps through
  the fold band (dashpot frozen, as harmonic balance has it). Target: each sweep jumps
  within 0.2 Hz of its fold.

- **The share** (`bench_hb_grid_share_{full,cubic}_{002,005}`, issue 28). At the map's
  cells a unipolar bench drives (0 < Φ_AC ≤ Φ_DC), each model against its own
  `comparison.grid_reference`: harmonic balance within 0.05 Hz at ≥ 90 % of the cells
  inside the film, and the compiled ODE sweep's time over harmonic balance's (both in one
  process) at each of those cells: where the sweep from rest raises (at a folded cell its
  finest level can sit on the basin's edge and not settle), the branch-following sweep is
  timed instead and the row says so; a counted cell with no ratio is counted as such, and
  the worst cell's verdict fails while there is one. A cell whose equilibrium is past the
  film's breakdown field needs no reference (not counted). The four tables share one pool
  of `LABRIG_BENCH_PROCESSES` processes (default 2); each cell's row is printed as it
  arrives. Each cell's reference is kept in the user's result cache, keyed by the cell, the
  settings and every models/*.py but harmonic_balance.py, so a rerun after harmonic
  balance changes computes harmonic balance and the ODE sweep (the ratio's two times) only
  (`LABRIG_HB_SHARE_CACHE=off`: all again).

The grid costs as much as the stability grid of `labrig model compare` (tens of minutes on
a shared 2-core machine): run it alone, `labrig bench --only hb_grid`.
"""

from __future__ import annotations

import atexit
import functools
import hashlib
import importlib.util
import math
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from concurrent.futures import Future, ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from types import ModuleType

import numpy as np

from labrig.benchmarking import BenchResult, per_call_seconds, record_details, wall_seconds
from labrig.models import FullModel, load_actuator
from labrig.models.comparison import (
    GRID_REFERENCE_SETTINGS,
    STABILITY_AC_V,
    STABILITY_DC_V,
    Reference,
    reference,
)
from labrig.models.errors import ModelError
from labrig.models.frequency_sweep import SweepSettings, find_resonance
from labrig.models.harmonic_balance import HBPeak, HBSettings, find_peak, response_at
from labrig.models.hysteresis import BranchPeak, branch_peak, updown_sweep
from labrig.models.methods import OperatingPoint
from labrig.models.orbit_vertex import orbit_vertex
from labrig.models.statics import is_physical
from labrig.result_cache import ResultCache

_PARAMS = load_actuator()
_FULL = FullModel(_PARAMS)
_DAMPING = 0.02
_WITHIN_HZ = 0.05
_SPEED_RATIO = 100.0
_NEEDED = 11


def _hb(dc_V: float, ac_V: float) -> tuple[HBPeak | None, str, float]:
    """(peak or None, why not, seconds per answer)."""
    start = time.perf_counter()
    try:
        seconds, peak = wall_seconds(lambda: find_peak(_FULL, dc_V, ac_V, _DAMPING))
    except ModelError as exc:
        return None, f"{str(exc)[:400]} (after {time.perf_counter() - start:.3g} s)", math.nan
    if seconds < 1.0:  # cheap enough to time as the best of repeated calls
        seconds = per_call_seconds(lambda: find_peak(_FULL, dc_V, ac_V, _DAMPING), repeat=3)
    return peak, "", seconds  # type: ignore[return-value]


def _ode(dc_V: float, ac_V: float, ref_hz: float, model: object = _FULL) -> tuple[float, str]:
    """(seconds, what the ODE sweep answered) at one cell: `find_resonance` at the default
    `SweepSettings` (two worker processes, the `ode-sweep` method as a user runs it; not the
    share's one-process timing, the must-show's)."""
    try:
        seconds, found = wall_seconds(lambda: find_resonance(model, dc_V, ac_V, _DAMPING,
                                                             SweepSettings()))
    except ModelError as exc:
        return math.nan, f"ODE sweep (default settings) failed ({str(exc)[:60]})"
    return seconds, (f"ODE sweep (default settings) {found.freq_hz - ref_hz:+.3f} Hz in "  # type: ignore[attr-defined]
                     f"{seconds:.1f} s")


#: How `bench_hb_grid_convergence` sorts a cell, by the map's reference there
#: (`comparison.grid_reference`, decision 0048): the sweep from rest is the oracle only
#: where the response is single-valued.
SINGLE_VALUED = "single-valued"
FOLDED = "folded"
NOT_SORTED = "not sorted"
BEYOND = "beyond the film"


def convergence_sort(dc_V: float, ac_V: float) -> tuple[str, Reference | None, str]:
    """(sort, the map's reference, why) of one convergence cell with AC drive.

    The map's reference is the share's (`cached_share_reference`, the full model at this
    damping; computed and cached where it is not yet): `from-rest` is single-valued,
    `orbit-vertex` and `branch-peak` folded, `not-physical` and `stretch-limit` beyond the
    film. A cell whose equilibrium is already past the film's breakdown field is beyond it
    with no reference computed (as in the share); a cell outside the share's (Φ_AC > Φ_DC,
    the Φ_DC = 0 column) or whose reference failed is not sorted."""
    from labrig.models.dynamics import start_state

    equilibrium = start_state(_FULL, dc_V).film_warnings
    if equilibrium:
        return BEYOND, None, f"at its equilibrium: {equilibrium[0][:120]}"
    if ac_V > dc_V:
        return NOT_SORTED, None, "outside the share's cells (Φ_AC > Φ_DC): no map reference"
    ref, origin = cached_share_reference("full", OperatingPoint(dc_V=dc_V, ac_V=ac_V,
                                                                damping=_DAMPING))
    if ref.status in ("not-physical", "stretch-limit"):
        return BEYOND, ref, f"{ref.kind}, {ref.status} ({origin}): {ref.reason[:120]}"
    if ref.frequency_Hz is None:
        return NOT_SORTED, ref, f"the map's reference failed ({ref.kind}, {ref.status})"
    sort = SINGLE_VALUED if ref.kind == "from-rest" else FOLDED
    return sort, ref, f"{ref.kind} {ref.frequency_Hz:.4f} Hz ({origin})"


def bench_hb_grid_convergence() -> list[BenchResult]:
    """Harmonic balance against the sweep from rest at every cell with AC drive, the cells
    sorted by the map's reference there (`convergence_sort`).

    Single-valued cells: the sweep from rest (`comparison.reference`) is the oracle, and
    the target applies (within 0.05 Hz, and >= 100x faster than the ODE sweep at its
    default settings) at >= 90 % of them. Folded cells: the sweep from rest measures where
    the equilibrium's basin ends, not a peak, so HB - from rest is reported beside HB - the
    map's reference (the orbits' vertex or the branch peak), with no target against the
    sweep from rest. Cells beyond the film are listed, not counted. The must-show figures
    of the map are the share tables' (`bench_hb_grid_share_*`), not these."""
    _warm_worker()  # the first calls compile (numba): not a cell's time
    results: list[BenchResult] = []
    rows: dict[str, list[tuple[bool, bool]]] = {SINGLE_VALUED: [], FOLDED: []}
    listed: dict[str, int] = {BEYOND: 0, NOT_SORTED: 0}
    target = f"|HB - from rest| <= {_WITHIN_HZ} Hz and >= {_SPEED_RATIO:g}x"
    for dc_V in STABILITY_DC_V:
        for ac_V in STABILITY_AC_V:
            if ac_V == 0:
                continue
            case = f"{dc_V:g} V + {ac_V:g} V"
            sort, grid, why = convergence_sort(dc_V, ac_V)
            if sort == BEYOND:
                listed[BEYOND] += 1
                results.append(BenchResult(f"{case}: beyond the film ({why}); not counted",
                                           0.0, "s"))
                continue
            ref = reference(_PARAMS, OperatingPoint(dc_V=dc_V, ac_V=ac_V, damping=_DAMPING),
                            GRID_REFERENCE_SETTINGS)
            if sort == NOT_SORTED or ref.frequency_Hz is None:
                listed[NOT_SORTED] += 1
                results.append(BenchResult(f"{case}: {sort} ({why}); from rest {ref.status}; "
                                           "not counted",
                                           ref.elapsed_s, "s"))
                continue
            ode_s, ode_text = _ode(dc_V, ac_V, ref.frequency_Hz)
            peak, fail, hb_s = _hb(dc_V, ac_V)
            head = f"{case} ({sort}; map reference {why}): from rest {ref.frequency_Hz:.3f} Hz"
            if peak is None:
                rows[sort].append((False, False))
                results.append(BenchResult(f"{head}; {ode_text}; HB failed: {fail}", math.nan,
                                           "Hz", target if sort == SINGLE_VALUED else "",
                                           False if sort == SINGLE_VALUED else None))
                continue
            error = peak.freq_hz - ref.frequency_Hz
            ratio = ode_s / hb_s
            folds = (", ".join(f"{f:.2f}" for f in sorted(peak.curve.folds_hz)) + " Hz"
                     if peak.curve.folds_hz else "none")
            text = (f"{head} ({ref.elapsed_s:.0f} s); {ode_text}; HB {peak.freq_hz:.3f} Hz in "
                    f"{hb_s:.3g} s, {peak.curve.max_harmonics_used} harmonics, folds {folds}; "
                    f"ODE (default settings) / HB {ratio:.0f}x")
            if sort == SINGLE_VALUED:
                ok = abs(error) <= _WITHIN_HZ and ratio >= _SPEED_RATIO
                rows[sort].append((ok, abs(error) <= _WITHIN_HZ))
                results.append(BenchResult(f"{text}; HB - from rest", error, "Hz", target, ok))
                continue
            assert grid is not None and grid.frequency_Hz is not None
            to_grid = peak.freq_hz - grid.frequency_Hz
            rows[sort].append((abs(to_grid) <= _WITHIN_HZ, abs(error) <= _WITHIN_HZ))
            results.append(BenchResult(
                f"{text}; HB - map reference {to_grid:+.4f} Hz; HB - from rest (a basin's "
                "edge here: no target)", error, "Hz"))
    single, folded = rows[SINGLE_VALUED], rows[FOLDED]
    met = sum(ok for ok, _ in single)
    needed = math.ceil(_SHARE_NEEDED * len(single))
    results += [
        BenchResult(f"single-valued cells (the sweep from rest the oracle) within {_WITHIN_HZ} "
                    f"Hz of it and >= {_SPEED_RATIO:g}x faster than the ODE sweep at its "
                    f"default settings, of {len(single)}", met, "cells",
                    f">= {needed} (90 %)", bool(single) and met >= needed),
        BenchResult(f"folded cells where HB is within {_WITHIN_HZ} Hz of the map's reference "
                    f"(orbits' vertex or branch peak), of {len(folded)} (reported; the "
                    "must-show is bench_hb_grid_share_full_002)",
                    sum(ok for ok, _ in folded), "cells"),
        BenchResult(f"folded cells where HB is within {_WITHIN_HZ} Hz of the sweep from rest "
                    f"(a basin's edge there, not a peak: no target), of {len(folded)}",
                    sum(near for _, near in folded), "cells"),
        BenchResult(f"cells with AC drive not counted: {listed[BEYOND]} beyond the film, "
                    f"{listed[NOT_SORTED]} not sorted (no map reference, or no peak from "
                    "rest)", listed[BEYOND] + listed[NOT_SORTED], "cells"),
    ]
    return results


def bench_hb_grid_updown_jumps() -> list[BenchResult]:
    """Stepped ODE sweeps up and down through the fold band of 2150 V + 800 V AC."""
    dc_V, ac_V = 2150.0, 800.0
    freqs = np.round(np.arange(249.8, 251.8 + 1e-9, 0.05), 3)
    hb_s, (curve, samples) = wall_seconds(lambda: response_at(
        _FULL, dc_V, ac_V, [freqs[0], freqs[-1]], _DAMPING))
    lo, hi = sorted(curve.folds_hz)
    starts = (samples[0].points[0].state_at_phase_zero(),
              samples[-1].points[0].state_at_phase_zero())
    ode_s, (up, down) = wall_seconds(lambda: updown_sweep(  # type: ignore[misc]
        _FULL, dc_V, ac_V, freqs, _DAMPING, SweepSettings(rtol=1e-6, atol=1e-8,
                                                         amplitude_rtol=1e-3),
        dashpot="frozen", start_states=starts))
    out = [BenchResult(f"HB curve {freqs[0]:g}..{freqs[-1]:g} Hz with Floquet labels, folds "
                       f"{lo:.3f} and {hi:.3f} Hz", hb_s, "s"),
           BenchResult(f"ODE sweeps up and down, {len(freqs)} steps each", ode_s, "s")]
    for sweep, fold, label in ((up, hi, "up sweep jump - upper fold"),
                               (down, lo, "down sweep jump - lower fold")):
        if not sweep.jumps:
            out.append(BenchResult(f"{label}: no jump", math.nan, "Hz", "|.| < 0.2 Hz", False))
            continue
        jump = max(sweep.jumps, key=lambda j: abs(j.amplitude_after - j.amplitude_before))
        diff = jump.freq_hz - fold
        out.append(BenchResult(f"{label} (jump {jump.from_hz:.2f}->{jump.to_hz:.2f} Hz, "
                               f"amplitude {jump.amplitude_before:.3f}->"
                               f"{jump.amplitude_after:.3f})", diff, "Hz", "|.| < 0.2 Hz",
                               abs(diff) < 0.2))
    return out


#: The 12 cells with AC drive, cheapest first (the order a run short of time measures them).
BRANCH_CELLS: tuple[tuple[float, float], ...] = (
    (5000.0, 500.0), (15000.0, 500.0), (20000.0, 500.0), (10000.0, 500.0),
    (5000.0, 1000.0), (15000.0, 1000.0), (20000.0, 1000.0), (10000.0, 1000.0),
    (5000.0, 2000.0), (10000.0, 2000.0), (15000.0, 2000.0), (20000.0, 2000.0),
)


def branch_reference_cell(dc_V: float, ac_V: float,
                          progress: Callable[[str], None] | None = None) -> BenchResult:
    """One cell: harmonic balance's peak against the branch-following ODE sweep's.

    `progress` gets harmonic balance's answer first, then one line per sweep step (a
    long cell's log, e.g. `print` with flush when run under a time limit)."""
    case = f"{dc_V / 1000:g} kV + {ac_V:g} V"
    target = f"|HB - branch| <= {_WITHIN_HZ} Hz and >= {_SPEED_RATIO:g}x"
    peak, why, hb_s = _hb(dc_V, ac_V)
    if progress is not None:
        progress(f"{case}: HB " + (f"failed: {why}" if peak is None else
                                   f"{peak.freq_hz:.4f} Hz in {hb_s:.3g} s "
                                   f"({peak.curve.max_harmonics_used} harmonics) "
                                   + " ".join(peak.curve.warnings)))
    try:
        ode_s, ref = wall_seconds(lambda: branch_peak(_FULL, dc_V, ac_V, _DAMPING,
                                                      progress=progress))
    except ModelError as exc:
        hb_text = "HB failed: " + why if peak is None else f"HB {peak.freq_hz:.3f} Hz"
        return BenchResult(f"{case}: branch sweep failed: {str(exc)[:100]}; {hb_text}",
                           math.nan, "Hz", target, False)
    assert isinstance(ref, BranchPeak)
    kind = (f"fold, jump to {ref.jump_to_hz:.3f} Hz" if ref.jumped
            else "maximum" + (f" (jumps at {', '.join(f'{j.freq_hz:.2f}' for j in ref.jumps)}"
                              " Hz)" if ref.jumps else ""))
    branch = (f"branch {ref.freq_hz:.3f} ± {ref.resolution_hz:.3f} Hz ({ref.direction}, {kind},"
              f" {ref.steps} steps, {ref.unsettled} unsettled) in {ode_s:.0f} s")
    if peak is None:
        return BenchResult(f"{case}: {branch}; HB failed: {why}", math.nan, "Hz", target, False)
    error = peak.freq_hz - ref.freq_hz
    ratio = ode_s / hb_s
    ok = abs(error) <= _WITHIN_HZ and ratio >= _SPEED_RATIO
    folds = ", ".join(f"{f:.2f}" for f in sorted(peak.curve.folds_hz)) or "none"
    return BenchResult(f"{case}: {branch}; HB {peak.freq_hz:.3f} Hz in {hb_s:.3g} s "
                       f"({peak.curve.max_harmonics_used} harmonics, folds {folds}); "
                       f"branch/HB time {ratio:.0f}x; HB - branch", error, "Hz", target, ok)


def bench_hb_grid_branch_reference() -> list[BenchResult]:
    """The 12 cells with AC drive: HB's peak against the branch-following ODE sweep."""
    results = [branch_reference_cell(dc_V, ac_V) for dc_V, ac_V in BRANCH_CELLS]
    met = sum(bool(r.ok) for r in results)
    results.append(BenchResult(f"cells within {_WITHIN_HZ} Hz of the branch sweep and "
                               f">= {_SPEED_RATIO:g}x faster, of {len(BRANCH_CELLS)}",
                               met, "cells", f">= {_NEEDED}", met >= _NEEDED))
    return results


#: The cells of the branch-following table
#: (docs/investigations/2026-12-24-harmonic-balance-grid.md), cheapest first.
SPEED_CELLS: tuple[tuple[float, float], ...] = (
    (5000.0, 500.0), (10000.0, 500.0), (15000.0, 500.0), (5000.0, 1000.0))
#: The peak search before the fast path: small steps, H never lowered, fold midpoints.
FINE_SEARCH = HBSettings(peak_step_max=0.05, shrink=False, refine_folds=False)


def _baseline_module(revision: str) -> ModuleType:
    """`models/harmonic_balance.py` as it was at a git revision, imported under another
    name (it imports the rest of `models` from this checkout)."""
    root = Path(__file__).resolve().parent.parent
    shown = subprocess.run(["git", "show", f"{revision}:models/harmonic_balance.py"], cwd=root,
                           capture_output=True, text=True, check=False)
    if shown.returncode != 0:
        raise ValueError(f"LABRIG_HB_BASELINE={revision!r}: no models/harmonic_balance.py at "
                         f"that revision ({shown.stderr.strip()})")
    text = shown.stdout
    path = Path(tempfile.mkdtemp()) / "harmonic_balance_baseline.py"
    path.write_text(text, encoding="utf-8")
    spec = importlib.util.spec_from_file_location("labrig.models.harmonic_balance_baseline", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


def _best_of_two(baseline: Callable[[], HBPeak], candidate: Callable[[], HBPeak]
                 ) -> tuple[tuple[float, HBPeak], tuple[float, HBPeak]]:
    """(seconds, peak) of the faster of two runs of each, the two calls alternating."""
    runs: tuple[list[tuple[float, HBPeak]], list[tuple[float, HBPeak]]] = ([], [])
    for _ in range(2):
        for runs_of, fn in zip(runs, (baseline, candidate), strict=True):
            start = time.perf_counter()
            peak = fn()
            runs_of.append((time.perf_counter() - start, peak))
    return min(runs[0], key=lambda r: r[0]), min(runs[1], key=lambda r: r[0])


def bench_hb_grid_peak_speed() -> list[BenchResult]:
    """find_peak at the four measured cells against a baseline, in one process."""
    revision = os.environ.get("LABRIG_HB_BASELINE", "")
    if revision:
        old = _baseline_module(revision)
        label = f"revision {revision}"

        def baseline(dc_V: float, ac_V: float) -> HBPeak:
            return old.find_peak(_FULL, dc_V, ac_V, _DAMPING)
    else:
        label = "fine search"

        def baseline(dc_V: float, ac_V: float) -> HBPeak:
            return find_peak(_FULL, dc_V, ac_V, _DAMPING, FINE_SEARCH)
    threads = os.environ.get("OPENBLAS_NUM_THREADS", "unset")
    out = []
    for dc_V, ac_V in SPEED_CELLS:
        (old_s, old_peak), (new_s, new_peak) = _best_of_two(
            lambda d=dc_V, a=ac_V: baseline(d, a),
            lambda d=dc_V, a=ac_V: find_peak(_FULL, d, a, _DAMPING))
        diff = new_peak.freq_hz - old_peak.freq_hz
        out.append(BenchResult(
            f"{dc_V / 1000:g} kV + {ac_V:g} V: {label} {old_peak.freq_hz:.4f} Hz in "
            f"{old_s:.2f} s ({len(old_peak.curve.points)} nodes, H "
            f"{old_peak.curve.max_harmonics_used}), default {new_peak.freq_hz:.4f} Hz in "
            f"{new_s:.2f} s ({len(new_peak.curve.points)} nodes), {old_s / new_s:.1f}x faster "
            f"(OPENBLAS_NUM_THREADS={threads}, load "
            f"{os.getloadavg()[0]:.1f}); peak difference", diff, "Hz", "|.| <= 0.005 Hz",
            abs(diff) <= 0.005))
    return out


@dataclass(frozen=True)
class OrbitCheck:
    """What the orbit check found at one cell: harmonic balance's peak and its time, and
    the integrated orbits' vertex (None where there is none; `note` says why)."""

    case: str
    peak: HBPeak | None
    hb_s: float
    vertex_hz: float | None
    note: str

    @property
    def error_hz(self) -> float:
        """Harmonic balance's peak less the vertex (NaN without both)."""
        if self.peak is None or self.vertex_hz is None:
            return math.nan
        return self.peak.freq_hz - self.vertex_hz


def orbit_check(dc_V: float, ac_V: float) -> OrbitCheck:
    """Harmonic balance's peak against the amplitude time integration keeps on its orbits
    (`models.orbit_vertex`: its stable orbits at the peak ± 0.15 Hz integrated by scipy
    from their own states; the oracle is the vertex of the integrated amplitudes)."""
    case = f"{dc_V / 1000:g} kV + {ac_V:g} V"
    peak, why, hb_s = _hb(dc_V, ac_V)
    if peak is None:
        return OrbitCheck(case, None, hb_s, None, f"HB failed: {why[:120]}")
    found = orbit_vertex(_FULL, dc_V, ac_V, _DAMPING, peak)
    return OrbitCheck(case, peak, hb_s, found.vertex_hz, found.note)


def orbit_check_cell(dc_V: float, ac_V: float) -> list[BenchResult]:
    """The orbit check at one cell, as a benchmark row."""
    check = orbit_check(dc_V, ac_V)
    target = f"|vertex − HB| <= {_WITHIN_HZ} Hz"
    if check.peak is None or check.vertex_hz is None:
        return [BenchResult(f"{check.case}: orbit check: {check.note}", math.nan, "Hz",
                            target, False)]
    error = check.error_hz
    return [BenchResult(f"{check.case}: HB peak {check.peak.freq_hz:.4f} Hz in "
                        f"{check.hb_s:.3g} s; integrated orbits' vertex {check.vertex_hz:.4f} "
                        f"Hz; {check.note}; HB − vertex", error, "Hz", target,
                        abs(error) <= _WITHIN_HZ)]


def bench_hb_grid_orbit_check() -> list[BenchResult]:
    """The 12 cells with AC drive: harmonic balance's peak against its integrated orbits."""
    return [r for dc_V, ac_V in BRANCH_CELLS for r in orbit_check_cell(dc_V, ac_V)]


def bench_hb_grid_tally() -> list[BenchResult]:
    """Issue 14's target with the orbit oracle, both halves timed in one run per cell.

    At each of the 12 cells: the orbit check (harmonic balance's peak and the integrated
    orbits' vertex), then the ODE sweep (`find_resonance` at its default settings, the
    `ode-sweep` method) in the same process, so the speed ratio is measured under one load;
    and the ODE sweep again on the numpy path, as it ran when issue 14 set the target.
    A cell meets the target when harmonic balance is within 0.05 Hz of the vertex and
    ≥ 100× faster than the ODE sweep; a peak at a fold (no vertex) is not counted as met.
    """
    from benchmarks.models_dynamics import NumpySeparateTerms  # loaded first by `labrig bench`

    results: list[BenchResult] = []
    met = met_numpy = 0
    for dc_V, ac_V in BRANCH_CELLS:
        check = orbit_check(dc_V, ac_V)
        if check.peak is None or check.vertex_hz is None:
            results.append(BenchResult(f"{check.case}: {check.note}", math.nan, "x",
                                       f">= {_SPEED_RATIO:g}x and within {_WITHIN_HZ} Hz",
                                       False))
            continue
        ode_s, ode_text = _ode(dc_V, ac_V, check.vertex_hz)
        numpy_s, _ = _ode(dc_V, ac_V, check.vertex_hz, NumpySeparateTerms(_FULL))
        ratio = ode_s / check.hb_s
        ok = abs(check.error_hz) <= _WITHIN_HZ and ratio >= _SPEED_RATIO
        met += ok
        met_numpy += abs(check.error_hz) <= _WITHIN_HZ and numpy_s / check.hb_s >= _SPEED_RATIO
        film = "inside the film" if is_physical(check.peak.curve.warnings) else "beyond the film"
        results.append(BenchResult(
            f"{check.case} ({film}): HB − vertex {check.error_hz:+.4f} Hz, HB {check.hb_s:.3g} s; "
            f"{ode_text} (numpy path {numpy_s:.1f} s, {numpy_s / check.hb_s:.0f}×; load "
            f"{os.getloadavg()[0]:.1f}); ODE sweep / HB", ratio, "x",
            f">= {_SPEED_RATIO:g}x and within {_WITHIN_HZ} Hz", ok))
    results.append(BenchResult(f"cells within {_WITHIN_HZ} Hz of the orbits' vertex and >= "
                               f"{_SPEED_RATIO:g}x faster than the ODE sweep, of "
                               f"{len(BRANCH_CELLS)}", met, "cells", f">= {_NEEDED}",
                               met >= _NEEDED))
    results.append(BenchResult("the same against the ODE sweep on the numpy path (as when "
                               "issue 14 was filed)", met_numpy, "cells", f">= {_NEEDED}",
                               met_numpy >= _NEEDED))
    return results


#: The peak search's tolerance against the curve's, and the budget its answers are held to.
_TIGHT_RESIDUAL = 1e-6
_PEAK_SHIFT_HZ = 1e-3


def bench_hb_peak_tolerance() -> list[BenchResult]:
    """`HBSettings.peak_residual_tol` (1e-3) against the curve's 1e-6 over the whole map.

    Every cell of the 9 × 6 map with AC drive, both models, ζ_d = 0.02, 0.05 and 0.1: the
    peak at both tolerances, alternately in one process. Target: where both answer, no peak
    moves by more than 1 mHz (the grid reference is refined to 20 mHz) and the answers are
    the same cells; the time ratio is over the cells where both answer.
    """
    from labrig.models.cubic import published_cubic

    models = {"full": _FULL, "cubic": published_cubic(_PARAMS)}
    loose = HBSettings()
    tight = HBSettings(peak_residual_tol=_TIGHT_RESIDUAL)
    out: list[BenchResult] = []
    for damping in (0.02, 0.05, 0.1):
        worst_hz = worst_rel = 0.0
        both = differ = 0
        t_tight = t_loose = 0.0
        for model in models.values():
            for dc_V in STABILITY_DC_V:
                for ac_V in (a for a in STABILITY_AC_V if a > 0):
                    got = []
                    for settings in (tight, loose):
                        start = time.perf_counter()
                        try:
                            peak = find_peak(model, dc_V, ac_V, damping, settings)
                        except ModelError:
                            peak = None
                        got.append((peak, time.perf_counter() - start))
                    (a, ta), (b, tb) = got
                    if (a is None) != (b is None):
                        differ += 1
                    if a is None or b is None:
                        continue
                    both += 1
                    t_tight, t_loose = t_tight + ta, t_loose + tb
                    worst_hz = max(worst_hz, abs(b.freq_hz - a.freq_hz))
                    worst_rel = max(worst_rel, abs(b.amplitude - a.amplitude) / a.amplitude)
        out += [
            BenchResult(f"ζ_d {damping:g}: largest peak shift, 1e-3 against 1e-6, at {both} "
                        f"peaks (both models; amplitude {worst_rel:.1e} relative)",
                        worst_hz, "Hz", f"<= {_PEAK_SHIFT_HZ:g} Hz", worst_hz <= _PEAK_SHIFT_HZ),
            BenchResult(f"ζ_d {damping:g}: cells answered by only one of the two (the looser "
                        "one reaches further into the Gent lock)", differ, "cells"),
            BenchResult(f"ζ_d {damping:g}: time at 1e-6 / time at 1e-3 where both answer "
                        f"({t_tight:.2f} s / {t_loose:.2f} s)", t_tight / max(t_loose, 1e-12),
                        "x"),
        ]
    return out


# -- issue 28: the share within 0.05 Hz of the right reference, and the speed ratio --------
#: At least this share of the cells inside the film with AC drive within 0.05 Hz.
_SHARE_NEEDED = 0.9


#: The cache kind of a share cell's reference (and of the ODE sweep's time beside it).
SHARE_REFERENCE_KIND = "hb-share-reference"
#: The physics modules the cached reference's key leaves out: harmonic balance and its
#: compiled assembly, the code under test. The reference calls it only to classify the
#: cell (single-valued or folded) and to give the orbit check its start states; the answer
#: is the sweep's or the integrated orbits' (decision 0048). LABRIG_HB_SHARE_CACHE=off
#: recomputes it.
_CODE_UNDER_TEST = ("harmonic_balance.py", "hb_compiled.py")
#: The sweeps' settings in one process each: the cells are the parallel units (as the
#: map's tasks, `comparison.in_one_process`), so both halves of the speed ratio run on one
#: core each.
_SHARE_REFERENCE_SETTINGS = replace(GRID_REFERENCE_SETTINGS, workers=1)
_SHARE_SWEEP_SETTINGS = SweepSettings(workers=1)


def reference_code_fingerprint(folder: Path | None = None) -> str:
    """SHA-256 of the physics package's source (or `folder`'s) but harmonic balance's
    (every other *.py in name order): the share's cached references stand while only the
    code under test changes. The package's is read once per process (the code it runs)."""
    return _package_fingerprint() if folder is None else _fingerprint_of(folder)


@functools.cache
def _package_fingerprint() -> str:
    import labrig.models as physics

    return _fingerprint_of(Path(physics.__file__).resolve().parent)


def _fingerprint_of(folder: Path) -> str:
    digest = hashlib.sha256()
    for path in sorted(folder.glob("*.py")):
        if path.name not in _CODE_UNDER_TEST:
            digest.update(path.name.encode())
            digest.update(path.read_bytes())
    return digest.hexdigest()


@functools.cache
def _revision() -> str:
    """The checkout's revision, read once per process (with the fingerprint, before the
    workers fork): the code they run, not what the checkout holds when a cell ends."""
    from labrig.benchmark_results import revision

    return revision(Path(__file__).resolve().parent.parent)


def share_cache() -> ResultCache:
    """The user cache folder's result cache, keyed by `reference_code_fingerprint`
    (LABRIG_HB_SHARE_CACHE=off: nothing read or stored)."""
    enabled = os.environ.get("LABRIG_HB_SHARE_CACHE", "").lower() not in ("off", "0", "no")
    return ResultCache(enabled=enabled, code=reference_code_fingerprint())


def share_reference_inputs(model_name: str, op: OperatingPoint) -> dict[str, object]:
    """What a share cell's cached reference is computed from (its cache inputs)."""
    from labrig.reports.compare import physics_of

    return {"model": model_name, "params": physics_of(_PARAMS), "op": op,
            "reference": _SHARE_REFERENCE_SETTINGS, "ode_sweep": _SHARE_SWEEP_SETTINGS}


def share_reference(model_name: str, op: OperatingPoint) -> dict[str, object]:
    """A share cell's reference (`comparison.grid_reference` of the model itself): plain
    JSON values."""
    from labrig.models.comparison import build_models, grid_reference

    model = build_models(_PARAMS, (model_name,))[model_name]
    ref = grid_reference(_PARAMS, op, _SHARE_REFERENCE_SETTINGS, model)
    return {"reference": {k: v for k, v in asdict(ref).items() if k != "settings"},
            "load": round(os.getloadavg()[0], 1),
            "revision": _revision(),
            "date": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}


def cached_share_reference(model_name: str, op: OperatingPoint) -> tuple[Reference, str]:
    """(reference, where it came from): from the cache, else computed and stored."""
    cache = share_cache()
    inputs = share_reference_inputs(model_name, op)
    got = cache.get(SHARE_REFERENCE_KIND, inputs)
    origin = "cached"
    if got is None:
        got = share_reference(model_name, op)
        cache.put(SHARE_REFERENCE_KIND, inputs, got)
        origin = "computed"
    origin += f" at {got['revision']}, load {got['load']}"
    return Reference(**got["reference"], settings=_SHARE_REFERENCE_SETTINGS), origin


#: How a cell's speed ratio was timed: the compiled sweep from rest (the must-show's ODE
#: sweep), or, where that raised, the branch-following sweep (`hysteresis.branch_peak`, the
#: bench's own procedure at a folded cell), or not at all (the row says why).
TIMED_BY_SWEEP = "sweep"
TIMED_BY_BRANCH = "branch"


@dataclass(frozen=True)
class ShareCell:
    """One cell of the share: its row, where it lies ("inside", "beyond" the film, "no
    reference"), whether harmonic balance is within 0.05 Hz (None outside the count), the
    ODE sweep's time over harmonic balance's (NaN without one) and how that time was taken
    (`TIMED_BY_SWEEP`, `TIMED_BY_BRANCH`, else why there is no ratio; "" outside the film)."""

    row: BenchResult
    where: str
    ok: bool | None
    ratio: float
    timed_by: str = ""


def _timed_ode_sweep(model: object, dc_V: float, ac_V: float, damping: float
                     ) -> tuple[float, str, str]:
    """(seconds, how it was timed, what it said) of the ODE sweep at one cell.

    First the compiled sweep from rest (`find_resonance` at `_SHARE_SWEEP_SETTINGS`). At a
    folded cell its finest level can sit on the edge of the equilibrium's basin, where a
    trajectory lingers by the unstable orbit and the amplitude does not settle within the
    40 decay times `frequency_sweep.settle` allows: it raises, and no setting of its own
    (tolerance, points per level) is a cure at all three such cells
    (docs/investigations/2026-12-25-five-kV-and-1-6-kV.md). There the sweep a user runs
    for the peak of a folded response is the branch-following one (`branch_peak`, stopped at
    the film's stretch limit as the map's reference stops it), and that is timed instead."""
    from labrig.models.statics import film_stretch_limit

    start = time.perf_counter()
    try:
        seconds, found = wall_seconds(lambda: find_resonance(model, dc_V, ac_V, damping,
                                                             _SHARE_SWEEP_SETTINGS))
        freq_hz = found.freq_hz  # type: ignore[attr-defined]
        return float(seconds), TIMED_BY_SWEEP, f"ODE sweep {freq_hz:.4f} Hz in {seconds:.3g} s"
    except ModelError as exc:
        failed = (f"compiled ODE sweep from rest raised after "
                  f"{time.perf_counter() - start:.3g} s ({str(exc)[:150]})")
    start = time.perf_counter()
    try:
        seconds, branch = wall_seconds(lambda: branch_peak(
            model, dc_V, ac_V, damping, stop_stretch=film_stretch_limit(model.params)))  # type: ignore[attr-defined]
    except ModelError as exc:
        return math.nan, "none: the sweep from rest and the branch-following sweep raised", (
            f"{failed}; the branch-following sweep raised too after "
            f"{time.perf_counter() - start:.3g} s ({str(exc)[:120]})")
    assert isinstance(branch, BranchPeak)
    return float(seconds), TIMED_BY_BRANCH, (
        f"{failed}; timed instead: the branch-following sweep (branch_peak) {branch.freq_hz:.4f}"
        f" Hz ({branch.direction}, {branch.steps} steps) in {seconds:.3g} s")


def share_cell(model_name: str, dc_V: float, ac_V: float, damping: float) -> ShareCell:
    """One cell of the share: harmonic balance against the model's own grid reference
    (`comparison.grid_reference`: from rest where single-valued, else the branch peak or
    the orbits' vertex), and the ODE sweep's time over harmonic balance's.

    The reference comes from the result cache where this code (but harmonic balance)
    computed it before (`cached_share_reference`); harmonic balance and the ODE sweep
    (the speed ratio's two times, measured in one run) are always run. The ODE sweep is the
    compiled sweep from rest; where it raises, the branch-following sweep
    (`_timed_ode_sweep`), and the row says so."""
    from labrig.models.comparison import build_models
    from labrig.models.dynamics import start_state

    model = build_models(_PARAMS, (model_name,))[model_name]
    case = f"{model_name}, ζ_d {damping:g}, {dc_V / 1000:g} kV + {ac_V:g} V"
    # The equilibrium itself beyond the film (its field past breakdown): every reference
    # there is `not-physical` whatever its frequency (`dynamics.beyond_film` holds the
    # equilibrium's flags first), so none is computed (half the cells, half the time)
    equilibrium = start_state(model, dc_V).film_warnings
    if equilibrium:
        return ShareCell(BenchResult(f"{case}: beyond the film at its equilibrium "
                                     f"({equilibrium[0][:160]}); not counted, no reference "
                                     "computed", 0.0, "s"), "beyond", None, math.nan)
    op = OperatingPoint(dc_V=dc_V, ac_V=ac_V, damping=damping)
    ref, origin = cached_share_reference(model_name, op)
    target = f"|HB - reference| <= {_WITHIN_HZ} Hz"
    # Beyond the film: the reference's response tears it (`not-physical`), or reaches the
    # model's own stretch limit (`stretch-limit`: the cubic's stretch running to 0 at
    # 5-7.5 kV with 0.8-2 kV AC, where harmonic balance stops at that limit too), so no
    # actuator's peak exists there to be within 0.05 Hz of.
    if ref.status in ("not-physical", "stretch-limit"):
        return ShareCell(BenchResult(f"{case}: beyond the film ({ref.kind}, {ref.status}, "
                                     f"{ref.elapsed_s:.0f} s, {origin}: {ref.reason[:160]}); "
                                     "not counted", ref.elapsed_s, "s"),
                         "beyond", None, math.nan)
    if ref.frequency_Hz is None:
        return ShareCell(BenchResult(f"{case}: no reference ({ref.kind}, {ref.status}, "
                                     f"{ref.elapsed_s:.0f} s, {origin}: {ref.reason[:300]})",
                                     math.nan, "Hz", target, False),
                         "no reference", False, math.nan, "none: no reference (not timed)")
    start = time.perf_counter()
    try:
        hb_s, peak = wall_seconds(lambda: find_peak(model, dc_V, ac_V, damping))
    except ModelError as exc:
        return ShareCell(BenchResult(f"{case}: reference {ref.frequency_Hz:.4f} Hz ({ref.kind},"
                                     f" {ref.elapsed_s:.0f} s, {origin}); HB failed after "
                                     f"{time.perf_counter() - start:.3g} s: {str(exc)[:200]}",
                                     math.nan, "Hz", target, False),
                         "inside", False, math.nan, "none: harmonic balance failed")
    assert isinstance(peak, HBPeak)
    if hb_s < 1.0:
        hb_s = per_call_seconds(lambda: find_peak(model, dc_V, ac_V, damping), repeat=3)
    # in every run, beside harmonic balance: the ratio is of one run's two times
    ode_s, timed_by, ode_text = _timed_ode_sweep(model, dc_V, ac_V, damping)
    error = peak.freq_hz - ref.frequency_Hz
    ok = abs(error) <= _WITHIN_HZ
    ratio = ode_s / hb_s
    ratio_text = f"{ratio:.0f}x" if math.isfinite(ratio) else "no ratio"
    return ShareCell(BenchResult(
        f"{case}: reference {ref.frequency_Hz:.4f} Hz ({ref.kind}, {ref.elapsed_s:.0f} s, "
        f"{origin}); HB {peak.freq_hz:.4f} Hz in {hb_s:.3g} s (load "
        f"{os.getloadavg()[0]:.1f}, {peak.curve.max_harmonics_used} harmonics); {ode_text}, "
        f"{ratio_text}; HB - reference", error, "Hz", target, ok),
        "inside", ok, ratio, timed_by)


def share_processes() -> int:
    """How many cells run at once: LABRIG_BENCH_PROCESSES, default min(2, cores)."""
    text = os.environ.get("LABRIG_BENCH_PROCESSES", "")
    if text:
        try:
            count = int(text)
        except ValueError:
            count = 0
        if count < 1:
            raise ModelError(f"LABRIG_BENCH_PROCESSES {text!r}: a whole number >= 1 is allowed")
        return count
    return max(1, min(2, os.cpu_count() or 1))


def _print_row(row: BenchResult) -> None:
    print(f"  {row.name} = {row.value:.4g} {row.unit} {row.verdict}", file=sys.stderr,
          flush=True)


#: The share's four tables, in the order `labrig bench` runs their functions (file order).
SHARE_TABLES: tuple[tuple[str, float], ...] = (
    ("full", 0.02), ("full", 0.05), ("cubic", 0.02), ("cubic", 0.05))


def unipolar_cells() -> tuple[tuple[float, float], ...]:
    """The map's cells a unipolar bench drives: 0 < Φ_AC ≤ Φ_DC."""
    return tuple((dc, ac) for dc in STABILITY_DC_V for ac in STABILITY_AC_V if 0 < ac <= dc)


def _dear_first(cells: tuple[tuple[float, float], ...], damping: float) -> list[int]:
    from labrig.reports.compare import drive_order

    return sorted(range(len(cells)), key=lambda i: -drive_order(
        OperatingPoint(dc_V=cells[i][0], ac_V=cells[i][1], damping=damping)))


def _warm_worker() -> None:
    """Run harmonic balance and the ODE sweep once at a cheap cell in a new worker, both
    models: their first call compiles (numba), and that once-per-process cost would land
    in the first cell's speed ratio (0.6x where the warm ratio is 30x)."""
    from labrig.models.comparison import build_models

    for model in build_models(_PARAMS).values():
        try:
            find_peak(model, 2500.0, 400.0, 0.05)
            find_resonance(model, 2500.0, 400.0, 0.05, _SHARE_SWEEP_SETTINGS)
        except ModelError:
            pass


class _SharePool:
    """One process pool for the share's tables: each table's cells are queued with the
    next table's behind them, so no worker idles while a table's last dear cell runs."""

    def __init__(self, processes: int) -> None:
        self.processes = processes
        self.pool = ProcessPoolExecutor(max_workers=processes, initializer=_warm_worker)
        self.futures: dict[tuple[str, float, float, float], Future] = {}

    def submit(self, model_name: str, damping: float,
               cells: tuple[tuple[float, float], ...]) -> dict[Future, int]:
        """Queue the cells not queued yet (dear first); {future: index in cells}."""
        for i in _dear_first(cells, damping):
            key = (model_name, damping, *cells[i])
            if key not in self.futures:
                self.futures[key] = self.pool.submit(share_cell, model_name, *cells[i],
                                                     damping)
        return {self.futures[(model_name, damping, *c)]: i for i, c in enumerate(cells)}

    def close(self) -> None:
        """Cancel what is queued and end the workers (a run of fewer tables than queued)."""
        self.pool.shutdown(wait=False, cancel_futures=True)
        if any(not f.done() for f in self.futures.values()):
            for process in list(getattr(self.pool, "_processes", {}).values()):
                process.terminate()


_shared: _SharePool | None = None


def _close_shared() -> None:
    global _shared
    if _shared is not None:
        _shared.close()
        _shared = None


atexit.register(_close_shared)


def share_table(model_name: str, damping: float,
                cells: tuple[tuple[float, float], ...] | None = None,
                progress: Callable[[BenchResult], None] | None = _print_row,
                processes: int | None = None) -> list[BenchResult]:
    """The share at the map's cells a unipolar bench drives (0 < Φ_AC ≤ Φ_DC; or `cells`),
    one model and damping; the cells beyond the film are listed, not counted.

    The cells run in `processes` processes at once (default `share_processes()`), the dear
    ones first (`reports.compare.drive_order`); each row goes to `progress` as it arrives
    (default: printed on stderr), the table keeps the grid's order. One of the four
    `SHARE_TABLES` at the default cells queues the next table's cells behind its own in one
    pool kept for the next call (the last table, or the end of the run, closes it).

    The Φ_DC = 0 column is left out: there the force acts at 2f only (Φ² = Φ_AC² sin²), so
    the primary resonance in the drive's frequency lies near f_n/2, below every method's
    band (0.6–3 f_n); the reference finds no peak there either
    (docs/investigations/2026-12-25-the-maps-oracle-at-the-folds.md)."""
    global _shared
    shared = cells is None and (model_name, damping) in SHARE_TABLES
    cells = cells or unipolar_cells()
    processes = processes or share_processes()
    reference_code_fingerprint()  # read once, before the workers fork: the code they run
    _revision()
    got: dict[int, ShareCell] = {}

    def arrived(i: int, cell: ShareCell) -> None:
        got[i] = cell
        if progress is not None:
            progress(replace(cell.row, name=f"[{len(got)}/{len(cells)}] {cell.row.name}"))

    if processes == 1:
        _warm_worker()
        for i in _dear_first(cells, damping):
            arrived(i, share_cell(model_name, *cells[i], damping))
    elif shared:
        if _shared is None or _shared.processes != processes:
            _close_shared()
            _shared = _SharePool(processes)
        futures = _shared.submit(model_name, damping, cells)
        k = SHARE_TABLES.index((model_name, damping))
        if k + 1 < len(SHARE_TABLES):
            _shared.submit(*SHARE_TABLES[k + 1], cells)
        for future in as_completed(futures):
            arrived(futures[future], future.result())
        if k + 1 == len(SHARE_TABLES):
            _close_shared()
    else:
        with ProcessPoolExecutor(max_workers=processes, initializer=_warm_worker) as pool:
            own = {pool.submit(share_cell, model_name, *cells[i], damping): i
                   for i in _dear_first(cells, damping)}
            for future in as_completed(own):
                arrived(own[future], future.result())
    table = [got[i] for i in range(len(cells))]
    return [c.row for c in table] + share_summary(model_name, damping, table)


#: How many summary rows `share_table` ends with: the share, the ratio's median and worst
#: cell, and the cells inside the film without a ratio.
SHARE_SUMMARY_ROWS = 4


def share_summary(model_name: str, damping: float, table: list[ShareCell]) -> list[BenchResult]:
    """The share's summary rows (`SHARE_SUMMARY_ROWS`): the share within 0.05 Hz, the ODE
    sweep / HB time ratio's median and worst cell over the counted cells (those inside the
    film) that have one, and how many counted cells have none, and why.

    The must-show is the ratio at each counted cell, so a cell without one is not dropped
    silently: the worst cell's verdict fails while any counted cell has no ratio, and the
    median's name says how many cells were timed by the compiled sweep from rest and how
    many by the branch-following sweep where that raised."""
    counted = [c for c in table if c.ok is not None]
    met = sum(bool(c.ok) for c in counted)
    share = met / len(counted) if counted else math.nan
    label = f"{model_name}, ζ_d {damping:g}"
    timed = [c for c in counted if math.isfinite(c.ratio)]
    ratios = [c.ratio for c in timed]
    by_branch = sum(c.timed_by == TIMED_BY_BRANCH for c in timed)
    missing = [c for c in counted if not math.isfinite(c.ratio)]
    median = float(np.median(ratios)) if ratios else math.nan
    worst = min(ratios) if ratios else math.nan
    slowest = f" ({min(timed, key=lambda c: c.ratio).row.name.split(':')[0]})" if timed else ""
    how = (f"{len(timed) - by_branch} by the compiled sweep from rest (SweepSettings(workers=1)),"
           f" {by_branch} by the branch-following sweep where that raised")
    why = "; ".join(dict.fromkeys((c.timed_by or "none").removeprefix("none: ")
                                  for c in missing))
    return [
        BenchResult(f"{label}: cells inside the film with AC drive where HB is within "
                    f"{_WITHIN_HZ} Hz of the reference ({met} of {len(counted)})",
                    100.0 * share, "%", f">= {100 * _SHARE_NEEDED:g} %",
                    bool(counted) and share >= _SHARE_NEEDED),
        BenchResult(f"{label}: ODE sweep / HB time (one process each; HB at this revision), "
                    f"median of {len(timed)} of the {len(counted)} cells inside the film "
                    f"({how})", median, "x", f">= {_SPEED_RATIO:g}x", median >= _SPEED_RATIO),
        BenchResult(f"{label}: ODE sweep / HB time, worst of the {len(timed)} cells with a "
                    f"ratio{slowest}", worst, "x", f">= {_SPEED_RATIO:g}x at every cell",
                    bool(timed) and worst >= _SPEED_RATIO and not missing),
        BenchResult(f"{label}: cells inside the film with no speed ratio"
                    + (f" ({why})" if missing else ""), len(missing), "cells", "0",
                    not missing),
    ]


def share_figures(model_name: str, damping: float) -> list[BenchResult]:
    """`share_table` as a benchmark's figures: every cell's row goes to the results file's
    details (`cells`); the figures are the cells that missed, the share, the median speed
    ratio, the worst cell's (a figure of its own with its own verdict: the must-show is the
    ratio at every cell, so a worst cell below it is a missed target on the performance
    page, not a remark in the median's name) and the cells without a ratio."""
    rows = share_table(model_name, damping)
    n = len(rows) - SHARE_SUMMARY_ROWS
    cells, (share, median, worst, missing) = rows[:n], rows[n:]
    record_details("cells", [{"name": r.name, "value": r.value, "unit": r.unit,
                              "verdict": r.verdict} for r in cells])
    return [r for r in cells if r.ok is False] + [share, median, worst, missing]


def bench_hb_grid_share_full_002() -> list[BenchResult]:
    """Issue 28's share, full model, ζ_d = 0.02 (tens of minutes cold on a shared 2-core
    machine, seconds with the references cached)."""
    return share_figures("full", 0.02)


def bench_hb_grid_share_full_005() -> list[BenchResult]:
    return share_figures("full", 0.05)


def bench_hb_grid_share_cubic_002() -> list[BenchResult]:
    return share_figures("cubic", 0.02)


def bench_hb_grid_share_cubic_005() -> list[BenchResult]:
    return share_figures("cubic", 0.05)
