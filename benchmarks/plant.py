"""Speed of the virtual bench: the plant must run >= 20x faster than real time at 20 kS/s.

The scene is the demanding one: full model, at resonance with a large drive (2150 V DC,
150 V AC at 242 Hz, the paper's Fig. 5 levels), dashpot creep and all noise on, in blocks
of 1000 samples as the acquisition loop reads them. A second figure runs the same drive
through the simulated DAQ (the plant plus the DAQ's bookkeeping).
"""

from __future__ import annotations

import math

import numpy as np

from labrig.benchmarking import BenchResult, quick, wall_seconds
from labrig.drivers.daq import AiChannel, AoChannel, DaqConfig
from labrig.drivers.sim.daq import SimDaq
from labrig.drivers.sim.plant import Plant, PlantConfig
from labrig.models import load_actuator

_FS = 20_000.0
_BLOCK = 1000
_SECONDS = 3.0
_TARGET = 20.0
#: Timed runs per figure; the fastest counts (another job's load only slows a run, and a
#: short run often finds the cores free on a shared machine).
_REPEATS = 9


def _drive() -> np.ndarray:
    t = np.arange(round(_SECONDS * _FS)) / _FS
    hv = 2150.0 * np.minimum(t / 0.2, 1.0) + 150.0 * np.sin(2 * math.pi * 242.0 * t) * (t > 0.2)
    return hv / 2000.0


def _speed(name: str, seconds_wall: float) -> BenchResult:
    ratio = _SECONDS / seconds_wall
    return BenchResult(name, ratio, "x real", f">= {_TARGET:g}x real time", ratio >= _TARGET)


@quick
def bench_plant_full_model() -> list[BenchResult]:
    params = load_actuator()
    ao = _drive()

    def run() -> None:
        plant = Plant(PlantConfig(), params, _FS)
        for i in range(0, ao.size, _BLOCK):
            plant.process(ao[i : i + _BLOCK])

    run()  # warm up (imports, caches)
    best = min(wall_seconds(run)[0] for _ in range(_REPEATS))
    return [_speed("plant, full model, 20 kS/s, resonant drive", best)]


@quick
def bench_sim_daq() -> list[BenchResult]:
    params = load_actuator()
    ao = _drive()
    config = DaqConfig(
        device="Sim1",
        sample_rate_Hz=_FS,
        ai=(
            AiChannel("laser", "Sim1/ai0"),
            AiChannel("hv_monitor", "Sim1/ai1"),
            AiChannel("current_monitor", "Sim1/ai2"),
        ),
        ao=(AoChannel("drive", "Sim1/ao0", 0.0, 5.0),),
        block_size=_BLOCK,
    )
    buf = np.empty((3, _BLOCK))

    def run() -> None:
        with SimDaq(Plant(PlantConfig(), params, _FS)) as daq:
            daq.configure(config)
            daq.write(ao[None, : 2 * _BLOCK])
            daq.start()
            for i in range(2 * _BLOCK, ao.size + 1, _BLOCK):
                if i < ao.size:
                    daq.write(ao[None, i : i + _BLOCK])
                daq.read(buf)
            daq.write_now([0.0])

    run()
    best = min(wall_seconds(run)[0] for _ in range(_REPEATS))
    return [_speed("sim DAQ + plant, 20 kS/s, 3 AI", best)]
