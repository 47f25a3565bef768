"""The hardware dead-man under `kill -9` (docs/decisions/0028-hardware-dead-man.md).

`labrig sweep` at 2.2 kV DC on the production nidaqmx backend, against the virtual card
served as `labrig sim-server --interlock-line port0/line0` serves it (the same
`VirtualDevice` and plant, here in this process, so that the HV is read at the plant);
the bench file is configs/sim-grpc.toml with `[safety] watchdog_line = "port0/line0"`.
Once the plant's HV monitor reads the 2.2 kV, the sweep's process is killed with SIGKILL:
no handler runs, nothing writes 0 V, the DAC keeps 1.1 V (hardware.md §1.4). The figure is
the time from the kill to the first sample of the plant's HV below 50 V, held to the
watchdog's timeout plus the discharge of the load at the amplifier's current limit.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from labrig.bench.config import load_bench, shipped_config
from labrig.benchmarking import BenchResult
from labrig.commands import sim_server
from labrig.drivers.sim.daqmx import VirtualDevice, serve
from labrig.drivers.sim.daqmx.tasks import ring_get

DC_V = 2200.0
TIMEOUT_S = 0.3  # three blocks of the shipped 0.1 s
SAFE_V = 50.0


@dataclass(frozen=True)
class KillOutcome:
    """What the plant saw around the kill (seconds relative to the kill)."""

    hv_at_kill_V: float
    last_refresh_s: float  # the watchdog's last refresh (< 0: before the kill)
    expired_s: float  # the watchdog's expiry
    below_safe_s: float  # the first plant HV sample below SAFE_V
    timeout_s: float
    discharge_s: float  # C·V/I at the amplifier's current limit

    @property
    def bound_s(self) -> float:
        return self.timeout_s + self.discharge_s


def _bench_file(folder: Path, address: str) -> Path:
    text = shipped_config("sim-grpc.toml").read_text(encoding="utf-8")
    actuator = (shipped_config("sim-grpc.toml").parent / "actuators" / "li2021.toml").resolve()
    text, n = re.subn(r'^grpc = "[^"]*"', f'grpc = "{address}"', text, count=1, flags=re.M)
    if n != 1:
        raise RuntimeError("configs/sim-grpc.toml no longer has a [daq] grpc line")
    text = text.replace('file = "actuators/li2021.toml"', f'file = "{actuator.as_posix()}"')
    text += f'\n[safety]\nwatchdog_line = "port0/line0"\nwatchdog_timeout_s = {TIMEOUT_S}\n'
    path = folder / "bench.toml"
    path.write_text(text, encoding="utf-8")
    load_bench(path)  # refuse a broken file here, not in the child
    return path


def _ai_task(device: VirtualDevice) -> object | None:
    for name in device.task_names:
        task = device.task(name)
        if task.kind == "ai" and task.running and task.hw_timed:
            return task
    return None


def kill_mid_sweep(folder: Path, dc_V: float = DC_V) -> KillOutcome:
    """Run the experiment in `folder` (the bench file and the killed sweep's session)."""
    sim = load_bench(shipped_config("sim.toml"))
    device = VirtualDevice(sim.daq.device, sim_server.bench_source(sim, (0, 0)))
    hv_row = sim.daq.ai_index("hv_monitor")
    per_V = sim.amplifier.hv_monitor_V_per_V
    labrig = Path(sys.executable).with_name("labrig")
    with serve(device, "127.0.0.1", 0) as server:
        bench = _bench_file(folder, server.address)
        config = load_bench(bench)
        cmd = [str(labrig), "sweep", "--config", str(bench), "--dc-V", f"{dc_V:g}", "--ac-V", "50"]
        cmd += ["--start-Hz", "50", "--stop-Hz", "60", "--points", "5", "--yes"]
        cmd += ["--out", str(folder / "killed.h5")]
        child = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        try:
            deadline = time.monotonic() + 300.0
            while True:  # until the plant's HV monitor reads the DC level
                with device.lock:
                    device.advance()
                    ai = _ai_task(device)
                    hv = (
                        float(ring_get(ai.buf, ai.acquired - 1, 1)[hv_row, 0]) / per_V
                        if ai is not None and ai.acquired
                        else 0.0
                    )
                if hv >= 0.98 * dc_V:
                    break
                if child.poll() is not None or time.monotonic() > deadline:
                    err = child.stderr.read().decode() if child.stderr else ""
                    raise RuntimeError(f"the sweep ended before reaching {dc_V:g} V: {err}")
                time.sleep(0.01)
            t_kill = time.monotonic()
            os.kill(child.pid, signal.SIGKILL)
        finally:
            if child.poll() is None:
                child.kill()
            child.wait()
        time.sleep(TIMEOUT_S + 0.3)  # nothing calls the card: it notices on the next call
        with device.lock:
            device.advance()  # converts up to now; the expiry is taken at its own time
            assert ai is not None and ai.error is None, "the killed sweep's AI task failed"
            rate = ai.timing.rate_Hz
            k_kill = int((t_kill - ai.t0) * rate)
            trace = ring_get(ai.buf, k_kill, ai.acquired - k_kill)[hv_row] / per_V
            (wd,) = [w for _t, w in device.watchdogs()]
            fed_at, expired_at = wd.fed_at, wd.expired_at
    below = np.flatnonzero(trace < SAFE_V)
    if not below.size or expired_at is None:
        raise RuntimeError("the plant's HV never fell: the dead-man did not trip")
    discharge_s = config.limits.load_capacitance_F * dc_V / config.amplifier.spec.current_peak_A
    return KillOutcome(
        hv_at_kill_V=float(trace[0]),
        last_refresh_s=fed_at - t_kill,
        expired_s=expired_at - t_kill,
        below_safe_s=(k_kill + int(below[0])) / rate + ai.t0 - t_kill,
        timeout_s=config.daq.watchdog_timeout_s,
        discharge_s=discharge_s,
    )


def bench_kill_9_at_2_2_kV() -> BenchResult:
    with tempfile.TemporaryDirectory() as tmp:
        out = kill_mid_sweep(Path(tmp))
    return BenchResult(
        f"kill -9 of a sweep at {out.hv_at_kill_V:.0f} V: plant HV below {SAFE_V:g} V after "
        f"(expiry {out.expired_s * 1e3:.0f} ms, last refresh {out.last_refresh_s * 1e3:.0f} ms)",
        out.below_safe_s * 1e3,
        "ms",
        f"<= {out.bound_s * 1e3:.1f} ms (timeout {out.timeout_s * 1e3:.0f} ms + discharge "
        f"{out.discharge_s * 1e3:.2f} ms)",
        out.below_safe_s <= out.bound_s,
    )
