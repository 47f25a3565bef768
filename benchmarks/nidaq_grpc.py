"""Streaming through NI's nidaqmx client and the virtual PXIe-6361 over gRPC.

3 AI channels and 1 AO channel stream continuously through `drivers.nidaq.NidaqDaq` (the
production backend, official client) to `labrig sim-server`'s device in a separate process
(as on the bench: client and server do not share a GIL). The virtual card is paced by wall
time, so a client that falls behind gets an overrun (or underrun), not a slower clock.

Figures: the aggregate AI rate sustained at the card's maximum (1 MS/s over 3 channels),
as a ratio to that maximum (target ≥ 1, no overrun); and the capacity, the highest
aggregate rate sustained with the card's limit lifted, as a ratio to 1 MS/s. The signal
source is a wire (AI = AO), so the figure is the transport, not the plant's physics.

Run: `labrig bench --only nidaq_grpc` or `PYTHONPATH=. python benchmarks/nidaq_grpc.py`.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from labrig.benchmarking import BenchResult

CARD_MAX_AGGREGATE_HZ = 1.0e6
N_AI = 3
ROOT = Path(__file__).resolve().parent.parent


def _wire(ao_V: np.ndarray, ai_pins) -> np.ndarray:
    return np.repeat(ao_V[:1], len(ai_pins), axis=0)


def _serve(max_aggregate_Hz: float) -> None:
    """Server process: a virtual card with a wire source; prints its address."""
    from labrig.drivers.sim.daqmx import CardSpec, VirtualDevice, serve

    spec = CardSpec(ai_max_aggregate_rate_Hz=max_aggregate_Hz)
    if max_aggregate_Hz > CARD_MAX_AGGREGATE_HZ:  # capacity run: lift the AO limits too
        spec = CardSpec(
            ai_max_aggregate_rate_Hz=max_aggregate_Hz,
            ai_max_single_rate_Hz=max_aggregate_Hz,
            ao_max_rate_1ch_Hz=max_aggregate_Hz,
            ao_max_rate_per_ch_Hz=max_aggregate_Hz,
        )
    device = VirtualDevice("PXI1Slot2", _wire, spec=spec, noise_V=0.0)
    server = serve(device, "127.0.0.1", 0)
    print(server.address, flush=True)
    try:
        sys.stdin.read()  # until the parent closes our stdin
    finally:
        server.stop(0)


class _Server:
    def __init__(self, max_aggregate_Hz: float) -> None:
        env = dict(
            os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])
        )
        self.proc = subprocess.Popen(
            [sys.executable, __file__, "--serve", repr(max_aggregate_Hz)],
            cwd=ROOT,
            env=env,
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
        )
        assert self.proc.stdout is not None
        self.address = self.proc.stdout.readline().strip()

    def close(self) -> None:
        assert self.proc.stdin is not None
        self.proc.stdin.close()
        self.proc.wait(timeout=10)


def stream(address: str, aggregate_Hz: float, seconds: float) -> tuple[float, str]:
    """Stream for `seconds`; return (aggregate AI samples/s achieved, '' or the error)."""
    from labrig.drivers.daq import AiChannel, AoChannel, DaqConfig, DaqFault
    from labrig.drivers.nidaq import NidaqDaq

    fs = aggregate_Hz / N_AI
    block = max(1000, round(fs * 0.05))  # 50 ms blocks
    cfg = DaqConfig(
        "PXI1Slot2",
        fs,
        tuple(AiChannel(f"ai{i}", f"PXI1Slot2/ai{i}") for i in range(N_AI)),
        (AoChannel("drive", "PXI1Slot2/ao0", 0.0, 5.0),),
        block,
        input_buffer_s=1.0,
    )
    t = np.arange(block) / fs
    wave = (2.5 + 2.0 * np.sin(2 * np.pi * 1000.0 * t))[None, :]
    out = np.empty((N_AI, block))
    n_blocks = max(4, round(seconds * fs / block))
    daq = NidaqDaq(address)
    error = ""
    t_first = t_last = 0.0
    try:
        daq.configure(cfg)
        for _ in range(8):  # 0.4 s written ahead
            daq.write(wave)
        daq.start()
        for i in range(n_blocks):
            daq.read(out)
            daq.write(wave)
            t_last = time.perf_counter()
            if i == 0:
                t_first = t_last  # steady state from here: start-up latency excluded
        if not np.allclose(out, wave, atol=1e-9):
            error = "data mismatch"
    except DaqFault as exc:
        error = str(exc)
    finally:
        daq.close()
    if error or t_last <= t_first:
        return 0.0, error
    return (n_blocks - 1) * block * N_AI / (t_last - t_first), error


def bench_grpc_streaming() -> list[BenchResult]:
    results = []
    server = _Server(CARD_MAX_AGGREGATE_HZ)
    try:
        rate, error = stream(server.address, CARD_MAX_AGGREGATE_HZ, seconds=5.0)
    finally:
        server.close()
    ratio = rate / CARD_MAX_AGGREGATE_HZ
    results.append(
        BenchResult(
            "gRPC 3 AI + 1 AO at the card max, sustained / 1 MS/s"
            + (f" [{error[:60]}]" if error else ""),
            ratio,
            "x",
            ">= 1x (0.99 allows timing)",
            (not error) and ratio >= 0.99,
        )
    )
    # capacity: lift the card's limit and find the highest rate that still keeps up
    best, stopped = 0.0, ""
    server = _Server(1e9)
    try:
        for aggregate in (2e6, 4e6, 6e6, 8e6, 12e6, 16e6, 24e6):
            rate, error = stream(server.address, aggregate, seconds=2.0)
            if error or rate < 0.99 * aggregate:
                stopped = f" [{aggregate / 1e6:g} MS/s: {(error or 'fell behind')[:40]}]"
                break
            best = rate
    finally:
        server.close()
    results.append(
        BenchResult(
            f"gRPC streaming capacity / 1 MS/s (card limit lifted){stopped}", best / 1e6, "x"
        )
    )
    return results


if __name__ == "__main__":
    if len(sys.argv) >= 3 and sys.argv[1] == "--serve":
        _serve(float(sys.argv[2]))
    else:
        for r in bench_grpc_streaming():
            print(f"{r.name:<60} {r.value:8.3f} {r.unit}  {r.target}  {r.verdict}")
