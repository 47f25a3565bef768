"""Fixtures for the virtual NI-DAQmx device server: an in-process server on 127.0.0.1.

Imported by test_nidaq.py and test_daqmx_server.py (`from tests.drivers.conftest_grpc
import ...`). Each `virtual_card` gets a fresh `VirtualDevice` on an ephemeral port, torn
down afterwards. The default signal source is a loopback: every scanned AI pin reads
`LOOP_GAIN` × AO0 (exactly, noise off), so AO/AI alignment can be checked sample by sample.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
import pytest

from labrig.drivers.daq import AiChannel, AoChannel, DaqConfig
from labrig.drivers.sim.daqmx import SignalSource, SimServer, VirtualDevice, serve

DEVICE = "PXI1Slot2"
LOOP_GAIN = 0.5
FS_HZ = 20_000.0
BLOCK = 500


def loopback(ao_V: np.ndarray, ai_pins: tuple[int, ...]) -> np.ndarray:
    """AI pin k reads LOOP_GAIN·AO0 + k mV: alignment and channel order both visible."""
    return np.vstack([LOOP_GAIN * ao_V[0] + 1e-3 * pin for pin in ai_pins])


@dataclass
class VirtualCard:
    device: VirtualDevice
    server: SimServer

    @property
    def address(self) -> str:
        return self.server.address


def start_card(source: SignalSource = loopback, noise_V: float = 0.0) -> VirtualCard:
    device = VirtualDevice(DEVICE, source, noise_V=noise_V)
    return VirtualCard(device, serve(device, "127.0.0.1", 0))


@pytest.fixture
def virtual_card() -> Iterator[VirtualCard]:
    card = start_card()
    try:
        yield card
    finally:
        card.server.stop(0)


def bench_config(
    *,
    device: str = DEVICE,
    n_ai: int = 3,
    rate_Hz: float = FS_HZ,
    block: int = BLOCK,
    input_buffer_s: float = 1.0,
    ai_physical: str | None = None,
) -> DaqConfig:
    """The bench's wiring: ai0 laser, ai1 HV monitor, ai2 current monitor; ao0 drive."""
    names = ("laser", "hv_monitor", "current_monitor", "spare3", "spare4", "spare5")
    ai = tuple(
        AiChannel(names[i], ai_physical if (ai_physical and i == 0) else f"{device}/ai{i}")
        for i in range(n_ai)
    )
    ao = (AoChannel("drive", f"{device}/ao0", 0.0, 5.0),)
    return DaqConfig(device, rate_Hz, ai, ao, block, input_buffer_s)
