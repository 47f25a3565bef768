"""One hour of back-to-back sweeps from the GUI, at real time, with the window drawing.

The real window (`MainWindow`, offscreen, 1600 × 1000) on the virtual bench at 1× real
time, the default sweep (2000 V DC, 200 V AC, 200–290 Hz, 25 points) started again as soon
as the last one ended, for `LABRIG_SOAK_S` seconds (default 3600). Every block's lag (how
late the acquisition thread read it) is recorded, and the process's resident memory once
a second.

- Underruns: sweeps that ended with an output underrun. Target: 0.
- Output margin: the least write-ahead left when a block was read (the write-ahead less
  the lag; at 0 the output runs dry). Reported with the worst lag and its 99.9th
  percentile: the figures the write-ahead is chosen from (docs/decisions/0014).
- RSS slope: least-squares slope of the resident memory after the first sixth of the run
  (warm-up: caches, the first files). Target: ≤ 5 MB/h.

`LABRIG_SOAK_WRITE_AHEAD_BLOCKS` runs it with another write-ahead (the measurement the
choice was made from used 10 blocks, 1 s, so that nothing underran while the stalls were
measured).
"""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path

import numpy as np

from labrig.benchmarking import BenchResult


def _rss_bytes() -> float:
    """Resident set size of this process (Linux /proc; NaN elsewhere)."""
    try:
        with open("/proc/self/statm", encoding="ascii") as fh:
            return float(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError, IndexError):
        return float("nan")


def _sim_record_bytes(daq: object) -> float:
    """Bytes the virtual DAQ holds in its record of the newest AO samples (`ao_history`,
    bounded by `history_samples`: it fills in the first minute, then stays); 0 without one.

    From the record's public extent (read under the DAQ's lock), not by walking the record,
    which the acquisition thread changes meanwhile."""
    start = getattr(daq, "ao_history_start", None)
    config = getattr(daq, "config", None)
    if start is None or config is None:
        return 0.0
    held = daq.ao_values_produced - start  # type: ignore[attr-defined]
    return float(held * len(config.ao) * np.dtype(float).itemsize)


class _Record:
    """The benchmark's own log, in memory it takes at the start: rows of `width` floats in a
    numpy array written through once (so its pages are resident from the start), that
    does not grow while the hour is measured. Python lists of floats grow by about 32
    bytes an entry: 34 000 block lags and 3600 memory samples an hour added ≈ 1.7 MB/h of
    the benchmark's own to the slope it measures."""

    def __init__(self, rows: int, width: int) -> None:
        self._data = np.full((rows, width), np.nan)
        self.n = 0

    def add(self, *values: float) -> None:
        if self.n == len(self._data):  # more than planned: grow (seen in the slope)
            self._data = np.concatenate([self._data, np.full_like(self._data, np.nan)])
        self._data[self.n] = values
        self.n += 1

    def column(self, i: int) -> np.ndarray:
        return self._data[: self.n, i]


def soak(duration_s: float) -> dict[str, object]:
    os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
    from PySide6.QtCore import QEventLoop, QSettings, QTimer

    from labrig.bench.config import load_bench, shipped_config
    from labrig.gui.app import application
    from labrig.gui.main_window import MainWindow
    from labrig.gui.worker import LiveRunner, open_gui_bench
    from labrig.measure.acquisition import Acquisition

    blocks = os.environ.get("LABRIG_SOAK_WRITE_AHEAD_BLOCKS")
    if blocks:
        Acquisition.WRITE_AHEAD_BLOCKS = int(blocks)
    app = application()
    folder = tempfile.TemporaryDirectory(prefix="labrig-soak-")
    config = load_bench(shipped_config("sim.toml"))
    bench = open_gui_bench(config, speed=1.0)
    live = LiveRunner(bench, Path(folder.name) / "recordings", speed=1.0)
    store = QSettings(str(Path(folder.name) / "gui.ini"), QSettings.Format.IniFormat)
    window = MainWindow(live, store)
    window.resize(1600, 1000)
    window.show()

    fs = bench.sample_rate_Hz
    blocks_per_s = fs / bench.block_size
    lags = _Record(round(1.2 * duration_s * blocks_per_s) + 1000, 1)
    on_block = live._on_block

    def recording(block: object) -> None:
        on_block(block)  # type: ignore[arg-type]
        lags.add(live.lag_samples / fs)

    live._on_block = recording  # type: ignore[method-assign]
    samples = _Record(round(1.2 * duration_s) + 100, 4)  # t, RSS, DAQ record, load
    t0 = time.monotonic()
    last_rss = 0.0

    def step() -> None:
        nonlocal last_rss
        now = time.monotonic()
        if now - last_rss >= 1.0:
            last_rss = now
            load = os.getloadavg()[0] if hasattr(os, "getloadavg") else np.nan
            samples.add(now - t0, _rss_bytes(), _sim_record_bytes(live.bench.daq), load)
        if live.busy or window.runs_finished < window.runs_started or now - t0 > duration_s:
            return
        if window.run_reasons and not window.run_reasons[-1].startswith("success"):
            # As a person would: acknowledge (a no-op unless latched) and start again on
            # the same bench; the guard knows a failed run left the output at 0 V.
            window.acknowledge()
        window.start_sweep()
        if not live.busy:  # refused: count it as an ending, and go on
            window.run_reasons.append("refused: " + window.error_label.text())

    timer = QTimer()
    timer.setInterval(100)
    timer.timeout.connect(step)
    timer.start()
    loop = QEventLoop()
    QTimer.singleShot(round(duration_s * 1000), loop.quit)
    loop.exec()
    timer.stop()
    live.join(120)
    window.tick()
    outcomes = list(window.run_reasons)
    underruns = live.underruns
    window.close()
    app.processEvents()
    folder.cleanup()

    t = samples.column(0)
    m = samples.column(1) / 1e6
    sim = samples.column(2) / 1e6
    loads = samples.column(3)
    keep = t >= t[-1] / 6 if t.size else t.astype(bool)
    lag = lags.column(0) if lags.n else np.zeros(1)

    def slope_of(y: np.ndarray) -> float:
        return float(np.polyfit(t[keep] / 3600.0, y[keep], 1)[0]) if keep.sum() > 10 else np.nan

    return {
        "sweeps": len(outcomes),
        "succeeded": sum(o.startswith("success") for o in outcomes),
        "underruns": underruns,
        "other_endings": [o for o in outcomes if not o.startswith("success")],
        "worst_margin_s": live.write_ahead_s - float(lag.max()),
        "write_ahead_s": live.write_ahead_s,
        "max_lag_s": float(lag.max()),
        "p999_lag_s": float(np.percentile(lag, 99.9)),
        "blocks": lags.n,
        "rss_slope_MB_per_h": slope_of(m),
        "rss_less_sim_record_slope_MB_per_h": slope_of(m - sim),
        "rss_end_MB": float(m[-1]) if m.size else np.nan,
        "load_average": float(np.nanmean(loads)) if loads.size else np.nan,
        "load_max": float(np.nanmax(loads)) if loads.size else np.nan,
    }


def bench_gui_soak() -> list[BenchResult]:
    duration = float(os.environ.get("LABRIG_SOAK_S", "3600"))
    r = soak(duration)
    wa = float(r["write_ahead_s"])  # type: ignore[arg-type]
    return [
        BenchResult(
            "GUI soak: the machine's 1-minute load average (mean; 2 cores)",
            float(r["load_average"]),  # type: ignore[arg-type]
            "",
            f"max {float(r['load_max']):.1f}",  # type: ignore[arg-type]
        ),
        BenchResult(
            f"GUI soak: back-to-back sweeps in {duration:g} s at real time",
            float(r["sweeps"]),  # type: ignore[arg-type]
            "sweeps",
            f"{r['succeeded']} succeeded",
        ),
        BenchResult(
            "GUI soak: sweeps ended by an output underrun",
            float(r["underruns"]),  # type: ignore[arg-type]
            "sweeps",
            "0",
            r["underruns"] == 0,
        ),
        BenchResult(
            f"GUI soak: least output margin (write-ahead {wa * 1e3:.0f} ms)",
            float(r["worst_margin_s"]) * 1e3,  # type: ignore[arg-type]
            "ms",
            "> 0 ms",
            float(r["worst_margin_s"]) > 0,  # type: ignore[arg-type]
        ),
        BenchResult("GUI soak: worst block lag", float(r["max_lag_s"]) * 1e3, "ms"),  # type: ignore[arg-type]
        BenchResult(
            f"GUI soak: block lag, 99.9th percentile of {r['blocks']} blocks",
            float(r["p999_lag_s"]) * 1e3,  # type: ignore[arg-type]
            "ms",
        ),
        BenchResult(
            "GUI soak: RSS slope after warm-up",
            float(r["rss_slope_MB_per_h"]),  # type: ignore[arg-type]
            "MB/h",
            "<= 5 MB/h",
            float(r["rss_slope_MB_per_h"]) <= 5.0,  # type: ignore[arg-type]
        ),
        BenchResult(
            "GUI soak: RSS slope less the virtual DAQ's record of the newest AO samples",
            float(r["rss_less_sim_record_slope_MB_per_h"]),  # type: ignore[arg-type]
            "MB/h",
            "<= 5 MB/h",
            float(r["rss_less_sim_record_slope_MB_per_h"]) <= 5.0,  # type: ignore[arg-type]
        ),
    ]
