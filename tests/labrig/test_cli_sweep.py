"""`labrig sweep` end to end on the virtual bench: JSON, accuracy, bad input, signals, kill."""

from __future__ import annotations

import dataclasses
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from labrig.bench.config import shipped_config
from labrig.bench.instruments import open_bench
from labrig.cli import main
from labrig.measure.measurement import run_sweep
from labrig.session.store import SessionFileError, open_session
from tests.labrig.conftest import quick_sweep

SWEEP = [
    "sweep",
    "--sim",
    "--dc-V",
    "2150",
    "--ac-V",
    "20",
    "--start-Hz",
    "225",
    "--stop-Hz",
    "260",
    "--points",
    "8",
]


def test_json_result_and_the_recorded_file(capsys, tmp_path) -> None:
    out = tmp_path / "s.h5"
    assert main([*SWEEP, "--out", str(out), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    keys = {
        "file",
        "resonance_Hz",
        "resonance_stderr_Hz",
        "q",
        "stiffness_N_per_m",
        "model_resonance_Hz",
        "model_method",
        "points",
        "duration_s",
        "exit_status",
    }
    assert keys <= set(data) and data["exit_status"] == "success" and data["points"] == 8
    # the plant's resonance within 0.5 Hz of the model's prediction for the same damping
    assert data["resonance_Hz"] == pytest.approx(data["model_resonance_Hz"], abs=0.5)
    s = open_session(out)
    assert s.complete and len(s.points) == 8 and "[sweep]" in s.attrs["config"]


@pytest.mark.parametrize(
    ("extra", "needle"),
    [
        (["--start-Hz", "300", "--stop-Hz", "200"], "--stop-Hz 200.0: must be above --start-Hz"),
        (["--dc-V", "4950", "--ac-V", "200"], "exceeds the bench limit"),
        (["--dc-V", "100", "--ac-V", "150"], "would go negative"),
        (["--stop-Hz", "5000"], "must be <= 2500 Hz"),
        (["--ac-V", "0"], "--ac-V 0.0: must be > 0 V"),
        (["--fault", "smoke@1"], "unknown fault 'smoke'"),
        (["--mode", "adaptive"], "--points sets the grid of a uniform sweep"),
    ],
)
def test_bad_input_exits_2_with_one_line_and_writes_nothing(
    capsys, tmp_path, extra, needle
) -> None:
    out = tmp_path / "s.h5"
    argv = [*SWEEP, "--out", str(out)]
    for flag, value in zip(extra[::2], extra[1::2], strict=True):
        if flag in argv:
            argv[argv.index(flag) + 1] = value
        else:
            argv += [flag, value]
    try:
        code = main(argv)
    except SystemExit as exc:
        code = exc.code
    err = capsys.readouterr().err
    assert code == 2, err
    assert len(err.strip().splitlines()) == 1 and needle in err
    assert not out.exists()


def test_the_default_sweep_is_adaptive_and_ends_without_a_warning(capsys, tmp_path) -> None:
    """The first sweep a user runs (only --dc-V and --ac-V): adaptive, no warning event, the
    fit ok, and the resonance within 0.05 Hz of the model's prediction for the plant (the
    plant's own physics as the oracle; the uniform 50-point default was creep-unresolved,
    0.045 Hz off with a ±0.013 Hz error bar)."""
    out = tmp_path / "s.h5"
    assert main(["sweep", "--sim", "--dc-V", "2150", "--ac-V", "150", "--out", str(out),
                 "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["exit_status"] == "success" and data["fit_status"] == "ok"
    assert data["warnings"] == []
    assert data["resonance_Hz"] == pytest.approx(data["model_resonance_Hz"], abs=0.05)
    s = open_session(out)
    assert 'mode = "adaptive"' in s.attrs["config"]
    assert [kind for _, kind, _ in s.events] == ["ending", "stop"]  # no warning event


def test_points_implies_a_uniform_sweep(capsys, tmp_path) -> None:
    """--points without --mode is a uniform grid of that many points (what it asks)."""
    out = tmp_path / "s.h5"
    assert main([*SWEEP, "--out", str(out), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["points"] == 8
    assert 'mode = "uniform"' in open_session(out).attrs["config"]


def test_existing_output_is_never_overwritten(capsys, tmp_path) -> None:
    out = tmp_path / "s.h5"
    out.write_bytes(b"precious")
    assert main([*SWEEP, "--out", str(out)]) == 2
    assert out.read_bytes() == b"precious"


def test_stderr_is_honest_over_noise_seeds(sim_config, tmp_path) -> None:
    fits = []
    for seed in range(6):
        plant = dataclasses.replace(sim_config.plant, seed=seed, laser_noise_m=20e-6)
        bench = open_bench(dataclasses.replace(sim_config, plant=plant))
        try:
            out = run_sweep(bench, quick_sweep(ac_V=10.0, points=9), tmp_path / f"{seed}.h5")
        finally:
            bench.close()
        fits.append(out.fit)
    spread = np.std([f.resonance_Hz for f in fits], ddof=1)
    reported = np.mean([f.resonance_stderr_Hz for f in fits])
    # 6 samples: the spread itself is uncertain by ~30 %; the reported error must be of
    # the same size, neither hiding the scatter nor inflating it
    assert 0.4 < reported / spread < 2.5


def _paced_config(tmp_path: Path) -> Path:
    shipped = shipped_config("sim.toml")
    (tmp_path / "actuators").mkdir()
    (tmp_path / "actuators" / "li2021.toml").write_text(
        (shipped.parent / "actuators" / "li2021.toml").read_text()
    )
    cfg = tmp_path / "paced.toml"
    cfg.write_text(shipped.read_text().replace("paced = false", "paced = true"))
    return cfg


def _start_sweep(tmp_path: Path, out: Path) -> subprocess.Popen:
    cfg = _paced_config(tmp_path)
    cmd = [
        sys.executable,
        "-m",
        "labrig.cli",
        "sweep",
        "--config",
        str(cfg),
        "--dc-V",
        "2150",
        "--ac-V",
        "20",
        "--start-Hz",
        "200",
        "--stop-Hz",
        "280",
        "--points",
        "40",
        "--out",
        str(out),
    ]
    proc = subprocess.Popen(
        cmd,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=Path(__file__).parents[2],
    )
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:
        if out.exists():
            try:
                if len(open_session(out).raw["drive_V"]) > 20_000:  # 1 s recorded
                    return proc
            except (SessionFileError, OSError, KeyError):  # the file may be mid-creation
                pass
        time.sleep(0.1)
    proc.kill()
    raise AssertionError("the sweep did not start recording")


@pytest.mark.parametrize(("sig", "codes"), [(signal.SIGINT, (130,)), (signal.SIGTERM, (143,))])
def test_signals_end_the_sweep_at_0_V_with_an_aborted_file(tmp_path, sig, codes) -> None:
    out = tmp_path / "s.h5"
    proc = _start_sweep(tmp_path, out)
    proc.send_signal(sig)
    assert proc.wait(timeout=30) in codes, proc.stderr.read()
    s = open_session(out)
    assert s.complete and s.attrs["exit_status"] == "aborted"
    assert len(s.raw["drive_V"]) > 20_000
    assert s.raw["drive_V"][-1] < s.raw["drive_V"].max()  # it was heading down, not held


def test_sigkill_leaves_a_readable_file(tmp_path) -> None:
    out = tmp_path / "s.h5"
    proc = _start_sweep(tmp_path, out)
    seen = len(open_session(out).raw["drive_V"])
    time.sleep(1.2)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(timeout=10)
    s = open_session(out)
    assert not s.complete
    assert len(s.raw["drive_V"]) >= seen  # everything up to the last flush (≤ 0.5 s lost)


def test_a_missing_driver_is_one_line_exit_1_and_writes_nothing(capsys, tmp_path) -> None:
    out = tmp_path / "s.h5"
    bench_toml = str(shipped_config("bench.toml"))  # backend nidaqmx; no NI driver here
    code = main(
        [
            "sweep",
            "--config",
            bench_toml,
            "--dc-V",
            "100",
            "--ac-V",
            "50",
            "--start-Hz",
            "10",
            "--stop-Hz",
            "100",
            "--out",
            str(out),
        ]
    )
    err = capsys.readouterr().err
    assert code == 1 and len(err.strip().splitlines()) == 1
    assert "NI-DAQmx driver missing" in err and "labrig sim-server" in err
    assert not out.exists()


def test_a_fault_after_the_longest_run_is_refused(tmp_path) -> None:
    """`--fault KIND@T` with T after the sweep's longest possible time would never fire and
    the run would report success: refused in one line, exit 2, no file."""
    from labrig.cli import main

    out = tmp_path / "s.h5"
    code = main(
        [
            "sweep",
            "--sim",
            "--dc-V",
            "2150",
            "--ac-V",
            "150",
            "--start-Hz",
            "200",
            "--stop-Hz",
            "300",
            "--points",
            "5",
            "--fault",
            "laser-alarm@100000",
            "--out",
            str(out),
        ]
    )
    assert code == 2 and not out.exists()


def test_a_closed_pipe_is_not_a_traceback() -> None:
    """`labrig model … | head`: the reader closes the pipe; one quiet exit, no traceback."""
    import os
    import subprocess
    import sys

    read, write = os.pipe()
    os.close(read)  # the reader has gone before the first byte
    try:
        proc = subprocess.run(
            [sys.executable, "-m", "labrig.cli", "model", "equilibrium", "--dc-V", "2150",
             "--json"],
            stdout=write,
            stderr=subprocess.PIPE,
            text=True,
            timeout=120,
        )
    finally:
        os.close(write)
    assert "Traceback" not in proc.stderr and "BrokenPipeError" not in proc.stderr
    assert proc.returncode == 1
