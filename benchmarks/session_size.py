"""How many bytes an hour of raw recording takes, per storage option (session format 2).

The quick-start campaign's 2150 V sweep (150 V AC, adaptive 1–500 Hz, configs/campaigns/
li2021.toml) is recorded once on the virtual bench; its four raw channels are then written
again, as the writer does (chunks of `store._CHUNK` samples, one dataset per channel), in
each candidate encoding, and the bytes HDF5 allocated for them are scaled to one hour of
DAQ time. Version 1 (float64, no filter) is the baseline; the target is ≤ 25 % of it.

"No loss" is checked for each option: the values read back must equal the recorded ones
to within a quarter of the channel's ADC (or, for the drive, DAC) code step. The card
delivers nothing finer than one code, so that is all the information there is.
"""

from __future__ import annotations

import tempfile
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from labrig.bench.config import load_bench, shipped_config
from labrig.bench.instruments import open_bench
from labrig.benchmarking import BenchResult, quick
from labrig.campaign import load_campaign
from labrig.measure.acquisition import raw_scales
from labrig.measure.measurement import run_sweep
from labrig.session import store
from labrig.session.codes import FILL_CODE
from labrig.session.store import RAW_CHANNELS, open_session

DC_V = 2150.0
CAMPAIGN = Path(__file__).resolve().parent.parent / "configs" / "campaigns" / "li2021.toml"

#: (label, dtype, HDF5 filter keywords)
OPTIONS: tuple[tuple[str, str, dict[str, Any]], ...] = (
    ("v1: float64, no filter", "f8", {}),
    ("float64 + shuffle + gzip-4", "f8", {"shuffle": True, "compression": "gzip"}),
    ("float32 + shuffle + gzip-4", "f4", {"shuffle": True, "compression": "gzip"}),
    ("float32 + shuffle + lzf", "f4", {"shuffle": True, "compression": "lzf"}),
    ("int16 codes, no filter", "i2", {}),
    ("int16 codes + gzip-4", "i2", {"compression": "gzip"}),
    ("int16 codes + shuffle + lzf", "i2", {"shuffle": True, "compression": "lzf"}),
    ("int16 codes + shuffle + gzip-4 (format 2)", "i2", {"shuffle": True, "compression": "gzip"}),
)


def _record(folder: Path) -> tuple[dict[str, np.ndarray], float, dict[str, float], int]:
    """The sweep's raw channels, the sample rate, each channel's code step, the file size."""
    settings = next(s for s in load_campaign(CAMPAIGN).sweeps if s.dc_V == DC_V)
    bench = open_bench(load_bench(shipped_config("sim.toml")))
    try:
        steps = {k: abs(v.step) for k, v in raw_scales(bench).items()}
        path = folder / "sweep.h5"
        run_sweep(bench, settings, path)
    finally:
        bench.close()
    session = open_session(path)
    return session.raw, session.sample_rate_Hz, steps, path.stat().st_size


def _write(
    path: Path,
    raw: dict[str, np.ndarray],
    steps: dict[str, float],
    dtype: str,
    filters: dict[str, Any],
) -> tuple[int, float]:
    """Bytes allocated for the four channels, and the worst error in code steps."""
    worst = 0.0
    with h5py.File(path, "w", libver="latest") as f:
        for name in RAW_CHANNELS:
            data, step = raw[name], steps[name]
            if dtype == "i2":
                values = np.where(np.isfinite(data), np.rint(data / step), FILL_CODE).astype("i2")
            else:
                values = data.astype(dtype)
            ds = f.create_dataset(
                name,
                data=values,
                chunks=(store._CHUNK,),
                maxshape=(None,),
                fletcher32=True,
                **filters,
            )
            back = ds[()].astype(float) * (step if dtype == "i2" else 1.0)
            if dtype == "i2":
                back[ds[()] == FILL_CODE] = np.nan
            finite = np.isfinite(data)
            if not np.array_equal(finite, np.isfinite(back)):
                worst = np.inf
            elif finite.any():
                worst = max(worst, float(np.max(np.abs(back[finite] - data[finite]))) / step)
        size = sum(f[name].id.get_storage_size() for name in RAW_CHANNELS)
    return size, worst


@quick
def bench_session_size() -> list[BenchResult]:
    results: list[BenchResult] = []
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        raw, rate, steps, file_bytes = _record(folder)
        seconds = len(raw[RAW_CHANNELS[0]]) / rate
        baseline = None
        for i, (label, dtype, filters) in enumerate(OPTIONS):
            size, worst = _write(folder / f"option-{i}.h5", raw, steps, dtype, filters)
            per_hour = size * 3600.0 / seconds
            baseline = baseline or per_hour
            ratio = per_hour / baseline * 100
            lossless = worst <= 0.25
            shipped = "(format 2)" in label  # the others are the candidates it was chosen from
            results.append(
                BenchResult(
                    f"{label}: MB per hour of raw (worst error {worst:.2g} code steps)",
                    per_hour / 1e6,
                    "MB/h",
                    f"≤ 25 % of v1, lossless: {ratio:.1f} %" if shipped else f"{ratio:.1f} % of v1",
                    (ratio <= 25 and lossless) if shipped else None,
                )
            )
        results.append(
            BenchResult(
                f"the format-2 session file ({seconds:.1f} s of DAQ time)", file_bytes / 1e6, "MB"
            )
        )
    return results
