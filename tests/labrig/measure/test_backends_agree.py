"""One sweep, two backends: the in-process simulated DAQ and the production nidaqmx backend
through NI's official client against the virtual PXIe-6361 (nothing mocked below
`nidaqmx.Task`). Both are wired to the same plant, so the points must agree within the
noise, and the output must end at 0 V on both."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from labrig.bench.config import load_bench, shipped_config
from labrig.bench.instruments import open_bench
from labrig.commands.sim_server import bench_source
from labrig.drivers.sim.daqmx import VirtualDevice, serve
from labrig.measure.measurement import run_sweep
from tests.labrig.conftest import quick_sweep


@pytest.fixture
def grpc_bench_config(sim_config):
    device = VirtualDevice(sim_config.daq.device, bench_source(sim_config))
    server = serve(device, "127.0.0.1", 0)
    config = load_bench(shipped_config("sim-grpc.toml"))
    try:
        yield dataclasses.replace(config, grpc=server.address), device
    finally:
        server.stop(0)


def test_the_same_sweep_gives_the_same_points_on_both_backends(
    sim_config, grpc_bench_config, tmp_path
) -> None:
    grpc_config, device = grpc_bench_config
    settings = quick_sweep(ac_V=20.0, points=6)
    results = {}
    for name, config in (("sim", sim_config), ("nidaqmx", grpc_config)):
        bench = open_bench(config)
        try:
            outcome = run_sweep(bench, settings, tmp_path / f"{name}.h5")
        finally:
            bench.close()
        assert outcome.result.exit_status == "success", outcome.result.reason
        results[name] = outcome
    a, b = (results[k].result.points for k in ("sim", "nidaqmx"))
    assert [p.frequency_Hz for p in a] == [p.frequency_Hz for p in b]
    amp_a = np.array([p.amplitude_m for p in a])
    amp_b = np.array([p.amplitude_m for p in b])
    noise = np.array([max(p.stderr_m, q.stderr_m) for p, q in zip(a, b, strict=True)])
    # same plant, same drive: equal within a few standard errors (plus 0.5 % for timing)
    assert np.all(np.abs(amp_a - amp_b) <= 5 * noise + 0.005 * amp_a)
    fa, fb = results["sim"].fit, results["nidaqmx"].fit
    assert fb.resonance_Hz == pytest.approx(fa.resonance_Hz, abs=0.1)
    assert device.ao_pin_V[0] == 0.0  # the virtual card holds what was written last: 0 V
