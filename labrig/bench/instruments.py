"""Opening a bench: the configured backend, the guard, the model, and SI scaling.

`open_bench(config)` is the one place that turns a `BenchConfig` into live objects; the
hardware-free mode is the same code with `backend = "sim"` (the virtual bench) instead of
`"nidaqmx"`. The caller owns the returned bench and closes it (`close()` ends at 0 V).

Through `nidaqmx` the card is identified before anything is configured or written
(`Bench.identity`); a file with `[daq] virtual_card = true` is refused unless the card is
labrig's virtual card, so a virtual-bench file can never drive a real one.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from labrig.bench.config import BenchConfig
from labrig.bench.safety import Guard, SafeState
from labrig.drivers.daq import Daq, DaqState
from labrig.drivers.sim.daq import SimDaq
from labrig.drivers.sim.plant import Plant
from labrig.models import ActuatorModel, ConfigError, FullModel, max_dc_for_field

if TYPE_CHECKING:
    from labrig.drivers.nidaq import DeviceIdentity


@dataclass(frozen=True)
class Scaled:
    """One block of AI samples in SI units."""

    displacement_m: np.ndarray  # NaN where the laser reading is invalid
    laser_valid: np.ndarray  # bool per sample
    hv_V: np.ndarray
    current_A: np.ndarray


class Bench:
    """A configured DAQ with its guard and model; one owner thread uses it at a time."""

    def __init__(self, config: BenchConfig, daq: Daq, plant: Plant | None) -> None:
        self.config = config
        self.daq = daq
        self.plant = plant
        self.model: ActuatorModel = FullModel(config.actuator)
        field_limit = None
        if config.limits.max_field_V_per_m is not None:
            field_limit, _ = max_dc_for_field(self.model, config.limits.max_field_V_per_m)
        self.guard = Guard(
            config.limits,
            config.amplifier.spec.gain_V_per_V,
            config.daq.sample_rate_Hz,
            field_limit_hv_V=field_limit,
        )
        self.safe_state = SafeState(daq, self.guard)
        #: what the NI driver or server says the card is (`open_bench`; None on the sim backend)
        self.identity: DeviceIdentity | None = None
        self._rows = [
            config.daq.ai_index(name) for name in ("laser", "hv_monitor", "current_monitor")
        ]

    @property
    def sample_rate_Hz(self) -> float:
        return self.config.daq.sample_rate_Hz

    @property
    def block_size(self) -> int:
        return self.config.daq.block_size

    def scale(self, raw: np.ndarray) -> Scaled:
        """AI volts (n_ai, n) → displacement, validity, HV and current."""
        laser, hv, current = (raw[i] for i in self._rows)
        displacement, valid = self.config.laser.to_displacement_m(laser)
        amp = self.config.amplifier
        return Scaled(
            displacement, valid, amp.hv_from_monitor(hv), amp.current_from_monitor(current)
        )

    def ready_for_stream(self) -> None:
        """Set the DAQ up for a new stream: a run that ended (stopped, or on demand after
        a failed stream) needs `configure` again. Releases an emergency stop's latch."""
        if self.daq.state in (DaqState.STOPPED, DaqState.UNCONFIGURED):
            self.daq.configure(self.config.daq)
        self.safe_state.rearm()

    def close(self) -> None:
        """0 V at the amplifier input, then release the DAQ."""
        try:
            self.safe_state()
        finally:
            self.daq.close()


def open_bench(
    config: BenchConfig,
    *,
    faults: Sequence[tuple[str, float]] = (),
    paced: bool | None = None,
    speed: float = 1.0,
) -> Bench:
    """Build and configure the backend the file names. DAQ faults propagate as raised.

    On the virtual bench, `paced` runs the clock in real time (default: the file's
    `[sim] paced`), and `speed` makes paced time run that many times faster (screenshots,
    tests); hardware ignores both.
    """
    bench = plan_bench(config, faults=faults, paced=paced, speed=speed)
    try:
        bench.identity = _identify(config, bench.daq)
        bench.daq.configure(config.daq)
    except BaseException:
        bench.close()
        raise
    return bench


def _identify(config: BenchConfig, daq: Daq) -> DeviceIdentity | None:
    """The card behind a nidaqmx backend, read before any task or write; refuses a
    `virtual_card` file whose card is anything but labrig's virtual card (ConfigError)."""
    identify = getattr(daq, "identify", None)
    if config.backend != "nidaqmx" or identify is None:
        return None
    identity: DeviceIdentity = identify(config.daq.device)
    if config.virtual_card and not identity.labrig_virtual:
        where = f"the server at {config.grpc}" if config.grpc else "the local NI-DAQmx driver"
        raise ConfigError(
            f"{config.source}: [daq] virtual_card = true, but {where} reports "
            f"{config.daq.device} as {identity.describe()}, not labrig's virtual card: refused "
            "before any write (start labrig sim-server, or point [daq] grpc at it)"
        )
    return identity


def plan_bench(
    config: BenchConfig,
    *,
    faults: Sequence[tuple[str, float]] = (),
    paced: bool | None = None,
    speed: float = 1.0,
) -> Bench:
    """The bench with its backend built but not configured: no hardware is touched.

    Enough for planning (guard, model, limits, estimates), e.g. a campaign's dry run on a
    machine without the NI driver; `open_bench` configures it for a run.
    """
    plant: Plant | None = None
    if config.backend == "sim":
        assert config.plant is not None
        if not (speed > 0 and math.isfinite(speed)):
            raise ConfigError(f"virtual bench speed {speed!r}: must be > 0")
        plant = Plant(config.plant, config.actuator, config.daq.sample_rate_Hz)
        for name, at_s in faults:
            plant.inject(name, at_s)
        daq: Daq = _sim_daq(plant, config.paced if paced is None else paced, speed)
    elif faults:
        raise ConfigError(f"{config.source}: faults can only be injected on the virtual bench")
    elif config.backend == "nidaqmx":
        from labrig.drivers.nidaq import NidaqDaq  # nidaqmx is imported only there

        daq = NidaqDaq(grpc_address=config.grpc, tls=config.grpc_tls)
    else:
        raise ConfigError(
            f"{config.source}: daq.backend = 'replay' is opened by `labrig replay FILE`"
        )
    return Bench(config, daq, plant)


def _sim_daq(plant: Plant, paced: bool, speed: float) -> SimDaq:
    """The simulated DAQ, its paced clock running `speed` times real time."""
    if not paced or speed == 1.0:
        return SimDaq(plant, paced=paced)
    origin = time.monotonic()

    def clock() -> float:
        return origin + (time.monotonic() - origin) * speed

    def sleep(seconds: float) -> None:
        time.sleep(seconds / speed)

    return SimDaq(plant, paced=True, clock=clock, sleep=sleep)
