"""Refits between a tracking run's voltage steps, with and without a session given, timed.

A refit between the steps (`refit_each_step`), and a session measured before given to it
(`--refit-from`), against the same run without.

The plant's film is a seeded hidden draw made `STIFFER` in μ_α (benchmarks/learning.py's
`far_bench`, seeds `SEEDS`): its resonance ≈ 34 Hz above the start model's at every
voltage, beyond the ±20 Hz band about the model. One tracking run, DC steps `LEVELS_V`
each held `HOLD_S`, 100 V AC, on a fresh virtual bench at 5 kS/s, three ways: (a) without
refits; (b) with a refit after each step's hold; (c) as (b), given a
session measured before on the same film (one step at `GIVEN_V`, not counted).

The oracle is the plant's own truth, never the tracker's numbers: its phase resonance at
each row's state and drive (`Plant.true_resonance_series`). A step "knows f_r within
±0.2 Hz" from the first row after which every row of the step is locked and within ±0.2 Hz
of the truth; the time to there is counted from the step's start (the run's start for the
first step: ramp, search and acquisition included; the start of the move to it for the
others). Also: how many acquisitions needed the coarse search, the time the programme
waited for refits, the refits' wall time and failures, and each run's DAQ time.

The virtual bench runs unpaced, faster than real time (≈ 5× here): the programme's wait
for a refit, in DAQ seconds, is then several times the refit's wall time; on a bench it is
the refit's wall time less the `REFIT_LEAD_S` it was asked ahead. (Paced, at a load of 25
on 2 cores, the acquisition underran beside the refit; the worker now runs niced.)
"""

from __future__ import annotations

import math
import tempfile
from dataclasses import dataclass, replace
from functools import partial
from pathlib import Path

import numpy as np

from benchmarks.learning import SEEDS, far_bench
from labrig.bench.config import load_bench
from labrig.bench.instruments import open_bench
from labrig.benchmarking import BenchResult, record_details, wall_seconds
from labrig.identify.step_learning import StepLearning
from labrig.measure.programme import steps
from labrig.measure.track_run import TrackOutcome, run_track
from labrig.measure.tracking import TrackSettings

LEVELS_V = (1000.0, 2000.0, 3000.0, 4000.0)
HOLD_S = 15.0
AC_V = 100.0
MAX_AMPLITUDE_M = 2.0e-3
#: the session given in (c): one step here, measured before on the same film
GIVEN_V = 2500.0
GIVEN_HOLD_S = 8.0
TOLERANCE_HZ = 0.2
#: (c) against (a): the sum over the steps of the time to know f_r
TARGET_GIVEN_RATIO = 0.6
LEVEL_V = 2.0  # a row within this of a step's voltage is at it


@dataclass(frozen=True)
class StepTiming:
    dc_V: float
    to_tolerance_s: float  # from the step's start; the step's whole length if never
    reached: bool
    length_s: float


def step_timings(outcome: TrackOutcome) -> list[StepTiming]:
    """Per step: when f_r is known within the tolerance, against the plant's truth."""
    rows, truth = outcome.rows, outcome.truth_Hz
    assert truth is not None
    dc = rows["dc_V"]
    # each row belongs to the step it is at or moving to (the levels rise)
    which = np.searchsorted(np.asarray(LEVELS_V) + LEVEL_V, dc)
    good = rows["locked"] & (np.abs(rows["freq_Hz"] - truth) <= TOLERANCE_HZ)
    out = []
    for k, level in enumerate(LEVELS_V):
        idx = np.flatnonzero(which == k)
        if idx.size == 0:
            out.append(StepTiming(level, math.nan, False, 0.0))
            continue
        start = 0.0 if k == 0 else float(rows["time_s"][idx[0]])
        end = float(rows["time_s"][idx[-1]])
        ok = good[idx]
        bad = np.flatnonzero(~ok)
        reached = bool(ok[-1])
        first = idx[bad[-1] + 1] if bad.size else idx[0]
        t = float(rows["time_s"][first]) - start if reached else end - start
        out.append(StepTiming(level, t, reached, end - start))
    return out


def searches(outcome: TrackOutcome) -> int:
    return sum("searching" in e.message for e in outcome.events if e.kind == "info")


def _track(
    config: Path,
    path: Path,
    levels: tuple[float, ...],
    hold_s: float,
    learning: StepLearning | None,
    refit: bool,
) -> TrackOutcome:
    cfg = load_bench(config)
    settings = TrackSettings(
        ac_V=AC_V,
        programme=steps(list(levels), hold_s, cfg.limits.dc_ramp_V_per_s),
        max_amplitude_m=MAX_AMPLITUDE_M,
        refit_each_step=refit,
    )
    if learning is not None:
        start_hz = learning.start_hz(levels[0])
        if start_hz is not None:
            settings = replace(settings, start_hz=start_hz)
    bench = open_bench(cfg)
    try:
        out = run_track(
            bench, settings, path, refits_for=learning.refits_for if learning and refit else None
        )
    finally:
        bench.close()
    if out.result.exit_status != "success":
        raise RuntimeError(f"learning_track: {path.name} {out.result.reason}")
    return out


def _row(
    label: str, out: TrackOutcome, wall_s: float, learning: StepLearning | None
) -> dict[str, object]:
    return {
        "run": label,
        "steps": [vars(s) for s in step_timings(out)],
        "searches": searches(out),
        "acquisitions": sum("acquired f_r" in e.message for e in out.events),
        "daq_s": out.duration_s,
        "wall_s": wall_s,
        "lock_fraction": out.lock_fraction,
        "refit_wait_s": out.refit_wait_s,
        "refits": [
            {"message": r.message, "failed": r.failed, "seconds": r.seconds} for r in out.refits
        ],
        "before": learning.before if learning is not None else None,
        "error_rms_Hz": out.tracking_error_rms_Hz(),
    }


def _seed(folder: Path, seed: int) -> list[dict[str, object]]:
    """The three runs on one hidden film."""
    config, mu = far_bench(folder, seed)
    start_path = load_bench(config).actuator_path
    start = StepLearning.prepare(start_path, [])
    wall, out = wall_seconds(
        partial(_track, config, folder / "without.h5", LEVELS_V, HOLD_S, None, False)
    )
    rows = [_row("without", out, wall, None)]
    wall, out = wall_seconds(
        partial(_track, config, folder / "refits.h5", LEVELS_V, HOLD_S, start, True)
    )
    rows.append(_row("refits", out, wall, start))
    _track(config, folder / "before.h5", (GIVEN_V,), GIVEN_HOLD_S, None, False)
    given = StepLearning.prepare(start_path, [str(folder / "before.h5")])
    wall, out = wall_seconds(
        partial(_track, config, folder / "given.h5", LEVELS_V, HOLD_S, given, True)
    )
    rows.append(_row("given", out, wall, given))
    return [{"seed": seed, "mu_alpha_Pa": mu, **r} for r in rows]


def bench_learning_track() -> list[BenchResult]:
    runs: list[dict[str, object]] = []
    with tempfile.TemporaryDirectory() as tmp:
        for seed in SEEDS:
            folder = Path(tmp) / str(seed)
            folder.mkdir()
            runs += _seed(folder, seed)
    record_details("runs", runs)

    def of(label: str) -> list[dict]:
        return [r for r in runs if r["run"] == label]

    def know(label: str, first: bool | None = None) -> float:
        total = 0.0
        for r in of(label):
            for k, s in enumerate(r["steps"]):  # type: ignore[arg-type]
                if first is None or (k == 0) == first:
                    total += s["to_tolerance_s"]
        return total

    def count(label: str, key: str) -> int:
        return sum(int(r[key]) for r in of(label))  # type: ignore[call-overload]

    n_steps = len(SEEDS) * len(LEVELS_V)
    reached = {
        lab: sum(s["reached"] for r in of(lab) for s in r["steps"])  # type: ignore
        for lab in ("without", "refits", "given")
    }
    refits = [f for lab in ("refits", "given") for r in of(lab) for f in r["refits"]]  # type: ignore
    unused = sum("not used" in f["message"] for f in refits)
    failed = sum(f["failed"] for f in refits) - unused
    seconds = [f["seconds"] for f in refits if math.isfinite(f["seconds"])]
    ratio_refits = know("refits") / know("without")
    ratio_given = know("given") / know("without")
    later_off, later_on = know("without", False), know("refits", False)
    k = len(SEEDS)
    return [
        BenchResult(
            f"time to f_r ± 0.2 Hz, {n_steps} steps ({k} films), without refits",
            know("without"),
            "s",
        ),
        BenchResult("time to f_r ± 0.2 Hz, with refits between steps", know("refits"), "s"),
        BenchResult("time to f_r ± 0.2 Hz, with refits and a session given", know("given"), "s"),
        BenchResult(
            "time to f_r ± 0.2 Hz, refits / without",
            ratio_refits,
            "",
            "<= 1.0",
            ratio_refits <= 1.0,
        ),
        BenchResult(
            "time to f_r ± 0.2 Hz, refits and a session given / without",
            ratio_given,
            "",
            f"<= {TARGET_GIVEN_RATIO}",
            ratio_given <= TARGET_GIVEN_RATIO,
        ),
        BenchResult("time to f_r ± 0.2 Hz, steps after the first, without refits", later_off, "s"),
        BenchResult("time to f_r ± 0.2 Hz, steps after the first, with refits", later_on, "s"),
        BenchResult(
            "acquisitions that needed the coarse search, without refits",
            count("without", "searches"),
            f"of {k} runs",
        ),
        BenchResult(
            "acquisitions that needed the coarse search, with refits",
            count("refits", "searches"),
            f"of {k} runs",
        ),
        BenchResult(
            "acquisitions that needed the coarse search, refits and a session given",
            count("given", "searches"),
            f"of {k} runs",
            "0",
            count("given", "searches") == 0,
        ),
        BenchResult(
            "steps reaching f_r ± 0.2 Hz, without / refits / given",
            min(reached.values()),
            f"of {n_steps} (least of the three)",
            f"{n_steps}",
            min(reached.values()) == n_steps,
        ),
        BenchResult(
            "programme's wait for refits at the holds' ends, all runs with refits",
            sum(
                float(r["refit_wait_s"])
                for lab in ("refits", "given")  # type: ignore
                for r in of(lab)
            ),
            "s",
        ),
        BenchResult(
            "refits that failed (no fit: the film in use stays)",
            failed,
            f"of {len(refits)}",
            "0",
            failed == 0,
        ),
        BenchResult(
            "refits not used: f_r at the locked voltage > 1/4 band off the lock",
            unused,
            f"of {len(refits)}",
        ),
        BenchResult(
            "refits' wall time, median", float(np.median(seconds)) if seconds else math.nan, "s"
        ),
        BenchResult(
            "DAQ time, with refits / without",
            sum(float(r["daq_s"]) for r in of("refits"))  # type: ignore[arg-type]
            / sum(float(r["daq_s"]) for r in of("without")),
            "",
        ),  # type: ignore
    ]
