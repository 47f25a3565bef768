"""A virtual PXIe-6361 on a clock the test moves, served on loopback to NI's own client.

The trigger tests make the signal tell each sample's index and move the card's time
themselves (no sleeps); this is the harness they share: the clock, the server, the
channel and the tasks, all closed together.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import grpc
import nidaqmx
import numpy as np

from labrig.drivers.sim.daqmx import VirtualDevice, serve

DEVICE = "PXI1Slot2"

#: A signal source: the AO block written and the AI pins read → one row per pin.
Source = Callable[[np.ndarray, Sequence[int]], np.ndarray]


class ManualClock:
    """The card's time, moved only by the test."""

    def __init__(self, now_s: float) -> None:
        self.now_s = now_s

    def __call__(self) -> float:
        return self.now_s


class ServedCard:
    """The virtual card with `source` and a `ManualClock`, on a loopback gRPC server."""

    def __init__(self, source: Source, start_s: float, **device: object) -> None:
        self.clock = ManualClock(start_s)
        self.device = VirtualDevice(DEVICE, source, noise_V=0.0, clock=self.clock, **device)
        self.server = serve(self.device, "127.0.0.1", 0)
        self.channel = grpc.insecure_channel(self.server.address)
        self.tasks: list[nidaqmx.Task] = []

    def task(self) -> nidaqmx.Task:
        name = f"t{len(self.tasks)}"
        t = nidaqmx.Task(name, grpc_options=nidaqmx.GrpcSessionOptions(self.channel, name))
        self.tasks.append(t)
        return t

    def close(self) -> None:
        for t in self.tasks:
            t.close()
        self.channel.close()
        self.server.stop(0)
