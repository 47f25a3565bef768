"""Measuring a hidden film on the virtual bench: the experiment the recovery test and the
identification benchmark share.

A bench file like the shipped `configs/sim.toml` (optionally at a lower sample rate, so
the plant costs less per virtual second) whose `[sim] actuator` is a film drawn by
`labrig.identify.hidden_film`; one tracking run through DC steps (the creep is seen in
each hold) and one stepped sweep across the resonance. The bench's `[actuator]` stays the
start film: the experiment is what a user with an unknown film would run.

The virtual laser is exact unless told otherwise; `measure_hidden_film` gives it a
calibration error drawn with the film's seed (`laser_scale_error`, spread
`LASER_CALIBRATION`: a real laser's analog scaling is known only to its calibration), so
that the fit's prior on the laser's scale is exercised, not merely assumed. The drawn
error is part of the plant's truth (`HiddenFilmRun.laser_scale_error`, `[sim]
laser_scale_error` in the bench file) and, like the film, never read by the fit.

Each session's noise (the laser's, the monitors') is its own draw (`noise_seed`: the film's
seed and the session's index, the tracking run's in the bench file's `[sim] seed`): with
the shipped file's `seed = 0` for every film, every seed of the coverage and both sessions
of a seed had the same noise, and the coverage measured one noise realisation twenty
times (docs/decisions/0055).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from labrig.bench.config import load_bench, shipped_config
from labrig.bench.instruments import open_bench
from labrig.identify.hidden_film import write_hidden_film
from labrig.measure.measurement import run_sweep
from labrig.measure.programme import steps
from labrig.measure.sweep import SweepSettings
from labrig.measure.track_run import run_track
from labrig.measure.tracking import TrackSettings
from labrig.models import ActuatorParams

#: The tracking run's DC steps (V), its AC (V) and the sweep's drive.
LEVELS_V = (500.0, 1500.0, 2500.0, 3500.0, 4500.0)
TRACK_AC_V = 100.0  # 150 V at 4.5 kV draws more than the 18 mA current limit
#: the tracker lowers the AC to keep the vibration below this: a soft film's static
#: stretch at 4.5 kV plus its resonant vibration would leave the laser's ±10 mm range.
#: 2 mm was too much once the limit held the AC at it (it had lowered the AC to 12-25 V
#: before): the softest of the coverage's films (seed 112, 7.1 mm static at 4.5 kV) left
#: the range on the ramp to 4.5 kV, where the vibration overshoots the limit by up to 16 %
MAX_AMPLITUDE_M = 1.5e-3
SWEEP_DC_V = 3000.0
SWEEP_AC_V = 50.0
#: The relative σ of the virtual laser's drawn calibration error (its mm/V scaling known to
#: 0.1 %, the calibration docs/identification.md assumes of a real laser).
LASER_CALIBRATION = 1e-3


@dataclass(frozen=True)
class HiddenFilmRun:
    folder: Path
    config: Path  # the bench file ([sim] actuator = the hidden film)
    start: Path  # the film the bench believes (the fit's start file)
    hidden: Path  # the plant's film: the truth, for comparison only
    truth: ActuatorParams
    track: Path
    sweep: Path
    measurement_s: float  # DAQ time of both runs
    wall_s: float
    #: the virtual laser's calibration error (truth: it reads displacement × (1 + this))
    laser_scale_error: float = 0.0


def laser_scale_error(seed: int, spread: float) -> float:
    """The virtual laser's calibration error for a seed: N(0, spread), drawn from its own
    stream (the film's draw, `hidden_film`, is unchanged by it)."""
    if spread == 0:
        return 0.0
    return float(np.random.default_rng([seed, 1]).normal(0.0, spread))


def noise_seed(seed: int, session: int) -> int:
    """The virtual plant's noise seed (`[sim] seed`) of a hidden film's session (0: the
    tracking run, 1: the sweep), from its own stream: each film and each session has its
    own noise, as two sessions on a real bench do."""
    return int(np.random.default_rng([seed, 2, session]).integers(2**31))


def hidden_bench(
    folder: Path,
    seed: int,
    sample_rate_Hz: int = 20000,
    spread: float = 0.05,
    laser_calibration: float = 0.0,
) -> tuple[Path, Path, Path, ActuatorParams]:
    """(bench file, start film, hidden film, its values) written into `folder`; with
    `laser_calibration` > 0 the plant's laser carries `laser_scale_error(seed, …)`."""
    shipped = shipped_config("sim.toml")
    (folder / "actuators").mkdir(parents=True, exist_ok=True)
    start = folder / "actuators" / "start.toml"
    start.write_text((shipped.parent / "actuators" / "li2021.toml").read_text(encoding="utf-8"))
    hidden = folder / "actuators" / "hidden.toml"
    truth = write_hidden_film(start, hidden, seed, spread)
    text = shipped.read_text(encoding="utf-8")
    for old, new in (
        ('file = "actuators/li2021.toml"', 'file = "actuators/start.toml"'),
        ("sample_rate_Hz = 20000", f"sample_rate_Hz = {sample_rate_Hz}"),
        ("block_size = 2000", f"block_size = {sample_rate_Hz // 10}"),
        (
            "[sim]\n",
            '[sim]\nactuator = "actuators/hidden.toml"\n'
            f"laser_scale_error = {laser_scale_error(seed, laser_calibration)!r}\n",
        ),
        ("seed = 0\n", f"seed = {noise_seed(seed, 0)}\n"),
    ):
        if old not in text:
            raise RuntimeError(f"configs/sim.toml no longer has {old!r}")
        text = text.replace(old, new, 1)
    config = folder / "bench.toml"
    config.write_text(text, encoding="utf-8")
    return config, start, hidden, truth


def measure_hidden_film(
    folder: Path,
    seed: int,
    hold_s: float = 60.0,
    sample_rate_Hz: int = 20000,
    sweep_points: int = 31,
    laser_calibration: float = LASER_CALIBRATION,
) -> HiddenFilmRun:
    """One tracking run (DC steps `LEVELS_V`, each held `hold_s`) and one sweep."""
    import time

    config_path, start, hidden, truth = hidden_bench(
        folder, seed, sample_rate_Hz, laser_calibration=laser_calibration
    )
    config = load_bench(config_path)
    began = time.perf_counter()
    track, sweep = folder / "track.h5", folder / "sweep.h5"
    bench = open_bench(config)
    try:
        settings = TrackSettings(
            ac_V=TRACK_AC_V,
            programme=steps(list(LEVELS_V), hold_s, config.limits.dc_ramp_V_per_s),
            max_amplitude_m=MAX_AMPLITUDE_M,
        )
        t_out = run_track(bench, settings, track, truth=False)
    finally:
        bench.close()
    if t_out.result.exit_status != "success":
        raise RuntimeError(f"hidden film {seed}: tracking run {t_out.result.reason}")
    # the sweep's own noise: a second session on the bench, not the tracking run's again
    assert config.plant is not None  # hidden_bench writes a [sim] table
    sweep_plant = dataclasses.replace(config.plant, seed=noise_seed(seed, 1))
    bench = open_bench(dataclasses.replace(config, plant=sweep_plant))
    try:
        sw = SweepSettings(
            dc_V=SWEEP_DC_V, ac_V=SWEEP_AC_V, start_hz=200.0, stop_hz=290.0, points=sweep_points
        )
        s_out = run_sweep(bench, sw, sweep)
    finally:
        bench.close()
    if s_out.result.exit_status != "success":
        raise RuntimeError(f"hidden film {seed}: sweep {s_out.result.reason}")
    return HiddenFilmRun(
        folder,
        config_path,
        start,
        hidden,
        truth,
        track,
        sweep,
        t_out.duration_s + s_out.result.measurement_s,
        time.perf_counter() - began,
        laser_scale_error(seed, laser_calibration),
    )
