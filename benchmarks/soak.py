"""Memory over a long run: an hour of virtual-bench time of continuous sweeping.

(Quick set: `bench_soak_short`, five minutes of bench time.)

The production path without the window: the GUI's worker (`LiveRunner`, with its ring
buffer, record queue and HV-history queue, drained here as the window's timer would, the
history into the film's creep state) runs sweeps back to
back on the virtual bench, each into its own session file, as a campaign would. The sweep
is issue 10's: 2150 V DC, 150 V AC, 200–300 Hz, 40 points, default settle and integrate
rules (about 26 s of bench time each). Each file is deleted once closed, so the disk does
not fill.

Two clocks. By default the virtual clock: the bench's time runs as fast as the pipeline
reads (an hour in minutes, the same on any machine); no overrun or underrun can come from
timing there, so their count only shows that none was raised. With
`LABRIG_SOAK_SPEED=N` the clock is paced at N times real time, so a reader that falls
behind overruns the input buffer and a writer that falls behind underruns the output, as
on the card: that run also holds the pipeline to keeping the pace for the whole hour (on
a machine with the headroom for N).

- RSS slope: least-squares slope of the process's resident memory (sampled after every
  sweep) against virtual time, after a warm-up of the first sixth of the run (the
  fixed-size buffers fill: the simulator's recent AO history, HDF5's caches, the
  allocator's pools). Target: ≤ 5 MB per virtual hour.
- Overruns and underruns: sweeps that ended with either. Target: 0.

`LABRIG_SOAK_VIRTUAL_S` sets the length (default 3600 s of bench time).
"""

from __future__ import annotations

import os
import queue
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

from labrig.bench.config import load_bench, shipped_config
from labrig.benchmarking import BenchResult, quick, resident_bytes, slope
from labrig.gui.film import FilmHistory
from labrig.gui.worker import LiveRunner, RunFinished, open_gui_bench
from labrig.measure.sweep import SweepSettings

SETTINGS = SweepSettings(dc_V=2150.0, ac_V=150.0, start_hz=200.0, stop_hz=300.0, points=40)
TARGET_MB_PER_H = 5.0
#: Sweeps failing in a row after which the soak stops (the machine cannot keep the pace).
MAX_FAILURES_IN_A_ROW = 3


def soak(virtual_s: float, speed: float | None) -> dict[str, object]:
    """Sweep until the bench's clock has run `virtual_s` (paced at `speed` × real time, or
    on the virtual clock for None); RSS after each sweep."""
    bench = open_gui_bench(load_bench(shipped_config("sim.toml")), speed=speed)
    assert bench.plant is not None
    samples: list[tuple[float, float]] = [(0.0, resident_bytes())]
    endings: Counter[str] = Counter()
    worst_lag = 0.0
    failures_in_a_row = 0
    start = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="labrig-soak-") as tmp:
        runner = LiveRunner(bench, Path(tmp), speed=speed)
        film = FilmHistory(bench.model)
        try:
            while bench.plant.time_s < virtual_s:
                path = runner.start_sweep(SETTINGS)
                finished = _wait_finished(runner, film)
                runner.join()  # the worker ends with the safe state, after its last word
                worst_lag = max(worst_lag, runner.max_lag_samples / runner.input_buffer_samples)
                outcome = finished.outcome
                reason = finished.error or (outcome.result.reason if outcome else "")
                status = outcome.result.exit_status if outcome else "failed"
                for fault in ("overrun", "underrun"):
                    endings[fault] += fault in reason
                endings[status] += 1
                path.unlink(missing_ok=True)
                samples.append((bench.plant.time_s, resident_bytes()))
                print(
                    f"soak: sweep {sum(endings[s] for s in ('success', 'failed', 'aborted'))} "
                    f"{status}, {bench.plant.time_s / 60:.1f} of {virtual_s / 60:.0f} min, "
                    f"RSS {samples[-1][1] / 1e6:.1f} MB" + (f" ({reason[:80]})" if reason else ""),
                    file=sys.stderr,
                    flush=True,
                )
                failures_in_a_row = 0 if status == "success" else failures_in_a_row + 1
                if failures_in_a_row >= MAX_FAILURES_IN_A_ROW:
                    print("soak: stopped, the machine cannot keep this pace", file=sys.stderr)
                    break
        finally:
            runner.close()
    return {
        "samples": samples,
        "endings": endings,
        "worst_lag": worst_lag,
        "wall_s": time.perf_counter() - start,
    }


def _wait_finished(runner: LiveRunner, film: FilmHistory) -> RunFinished:
    """Drain the worker's records until its last word on the run, and its per-block HV
    history into the film's creep state: what the window's timer does with both queues
    (left undrained, the history queue alone grew by ≈ 50 kB a sweep, a leak of the
    benchmark, not of the program)."""
    while True:
        try:
            msg = runner.messages.get(timeout=600.0)
        except queue.Empty:
            raise RuntimeError("soak: a sweep gave no word for 10 minutes") from None
        while True:
            try:
                seconds, hv = runner.history.get_nowait()
            except queue.Empty:
                break
            film.add(seconds, hv)
        if isinstance(msg, RunFinished):
            return msg


#: The quick set's soak: bench time, and its slope target (a short run's slope is noisier:
#: the allocator's pools still settle; a leak of 1 MB per sweep, 140 MB/h, is far past it).
SHORT_S = 300.0
SHORT_TARGET_MB_PER_H = 30.0


@quick
def bench_soak_short() -> list[BenchResult]:
    """Five minutes of bench time (≈ 8 sweeps) on the virtual clock: the RSS slope, the
    faults and the sweeps, held to a looser slope than the hour."""
    return _figures(soak(SHORT_S, None), None, SHORT_TARGET_MB_PER_H)[:3]


def bench_soak() -> list[BenchResult]:
    virtual_s = float(os.environ.get("LABRIG_SOAK_VIRTUAL_S", "3600"))
    pace = os.environ.get("LABRIG_SOAK_SPEED", "")
    speed = float(pace) if pace else None
    return _figures(soak(virtual_s, speed), speed, TARGET_MB_PER_H)


def _figures(run: dict[str, object], speed: float | None, target: float) -> list[BenchResult]:
    clock = f"paced at {speed:g}×" if speed else "virtual clock"
    samples: list[tuple[float, float]] = run["samples"]  # type: ignore[assignment]
    endings: Counter[str] = run["endings"]  # type: ignore[assignment]
    t_end = samples[-1][0]
    warm = [(t, rss) for t, rss in samples if t >= t_end / 6]
    mb_per_h = slope([t / 3600 for t, _ in warm], [rss / 1e6 for _, rss in warm])
    faults = endings["overrun"] + endings["underrun"]
    sweeps = sum(endings[s] for s in ("success", "failed", "aborted"))
    return [
        BenchResult(
            f"soak: RSS slope after warm-up, {t_end / 3600:.2f} h of bench time, {clock}",
            mb_per_h,
            "MB/h",
            f"<= {target:g}",
            abs(mb_per_h) <= target,
        ),
        BenchResult("soak: overruns + underruns", faults, "count", "0", faults == 0),
        BenchResult(
            f"soak: sweeps that succeeded, of {sweeps}",
            endings["success"],
            "count",
            "all",
            endings["success"] == sweeps,
        ),
        BenchResult("soak: RSS at the end", samples[-1][1] / 1e6, "MB", "reference"),
        BenchResult(
            "soak: RSS change over the warm-up",
            (warm[0][1] - samples[0][1]) / 1e6,
            "MB",
            "reference",
        ),
        BenchResult(
            "soak: worst input-buffer fill",
            100 * float(run["worst_lag"]),
            "%",
            "reference",  # type: ignore[arg-type]
        ),
        BenchResult("soak: wall time", float(run["wall_s"]), "s", "reference"),  # type: ignore[arg-type]
    ]
