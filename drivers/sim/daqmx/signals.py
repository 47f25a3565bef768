"""What the card's AI pins see: the virtual bench's plant, or nothing.

A `SignalSource` maps the AO pin voltages of a block of AI clock edges to the AI pin voltages
(`source(ao_V, ai_pins) -> (len(ai_pins), n)`). `PlantSource` wires the shared physics model
(drivers/sim/plant.py, the same plant SimDaq uses) to AI pins by name. A source tells which
pins it drives (`wired(pin)`); the others are unwired and read what the device's
`unwired_ai` mode says: "ground" (0 V plus the card's noise) or "simulated" — the signal an
NI-DAQmx simulated device returns (a noisy sine inside the channel's min..max, digital
lines counting in binary), which is what NI's own tests expect of a simulated X Series.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Mapping, Sequence
from typing import Protocol

import numpy as np

UNWIRED_MODES = ("ground", "simulated")


class SignalSource(Protocol):
    """AO pin volts (n_ao, n) → AI volts (len(ai_pins), n), one column per AI clock edge."""

    def __call__(self, ao_V: np.ndarray, ai_pins: Sequence[int]) -> np.ndarray: ...


class PlantLike(Protocol):
    outputs: Sequence[str]

    def process(self, ao_V: np.ndarray) -> np.ndarray: ...


def pin_index(name: str, kind: str) -> int:
    m = re.fullmatch(rf"(?:.*/)?{kind}(\d+)", name.strip(), flags=re.IGNORECASE)
    if not m:
        raise ValueError(f"{name!r} is not an {kind.upper()} channel name like '{kind}0'")
    return int(m.group(1))


class PlantSource:
    """Wires a plant (`process(ao0 volts) -> (n_outputs, n)`) to AI pins by name.

    `plant` is a plant, or a factory `rate_Hz -> plant` that is called when an AI task
    starts at a rate the present plant was not built for (a `Plant` steps at a fixed rate).
    `ai_map` maps physical AI names ("ai0" or "PXI1Slot2/ai0") to plant outputs ("laser").
    The plant is advanced on every AI clock edge, whichever pins are scanned, so its time
    stays continuous. DAQ faults the plant has scheduled (`pending_daq_fault`) are raised by
    the device as DAQmx errors. On-demand reads step the plant by one sample each at the
    rate it was last built for (`default_rate_Hz` before any).
    """

    def __init__(
        self,
        plant: PlantLike | Callable[[float], PlantLike],
        ai_map: Mapping[str, str],
        ao_pin: int = 0,
        default_rate_Hz: float = 20_000.0,
        interlock_line: tuple[int, int] | None = None,
    ) -> None:
        #: (port, line) wired to the amplifier's interlock / HV-enable input, or None
        #: (unwired: always enabled). Wired, HV is enabled only while the line is driven high.
        self.interlock_line = interlock_line
        self._factory: Callable[[float], PlantLike] | None = None
        if hasattr(plant, "process"):
            self.plant: PlantLike | None = plant  # type: ignore[assignment]
        else:
            self._factory = plant  # type: ignore[assignment]
            self.plant = None
        self.ai_map = dict(ai_map)
        self.ao_pin = ao_pin
        self.default_rate_Hz = default_rate_Hz
        self._pins = {pin_index(phys, "ai"): out for phys, out in ai_map.items()}
        if self.plant is not None:
            self._check_outputs(self.plant)

    def wired(self, pin: int) -> bool:
        return pin in self._pins

    def _check_outputs(self, plant: PlantLike) -> None:
        outputs = list(plant.outputs)
        for pin, out in self._pins.items():
            if out not in outputs:
                raise ValueError(f"ai_map: ai{pin} → {out!r} is not a plant output {outputs}")
        self._row = {pin: outputs.index(out) for pin, out in self._pins.items()}

    def on_start(self, rate_Hz: float) -> None:
        """An AI task starts at `rate_Hz`: build a plant for that rate if needed."""
        if self._factory is None:
            return
        current = getattr(self.plant, "sample_rate_Hz", None)
        if self.plant is None or current is None or abs(current - rate_Hz) > 1e-9 * rate_Hz:
            self.plant = self._factory(rate_Hz)
            self._check_outputs(self.plant)

    def on_demand(self) -> None:
        """An on-demand conversion: make sure a plant exists to step."""
        if self.plant is None:
            self.on_start(self.default_rate_Hz)

    def set_lines(self, levels: np.ndarray) -> None:
        """What the card's DIO lines drive now (ports × 8, 0/1; undriven lines read 0)."""
        if self.interlock_line is None or self.plant is None:
            return
        set_enable = getattr(self.plant, "set_hv_enable", None)
        if callable(set_enable):
            port, line = self.interlock_line
            set_enable(bool(levels[port, line]))

    def pending_daq_fault(self, t_s: float, kinds: tuple[str, ...] | None = None) -> str | None:
        """The DAQ fault due now on the plant's own clock (`t_s` if it has none), of `kinds`."""
        fn = getattr(self.plant, "pending_daq_fault", None)
        if not callable(fn):
            return None
        t = float(getattr(self.plant, "time_s", t_s))
        return fn(t) if kinds is None else fn(t, kinds)

    def __call__(self, ao_V: np.ndarray, ai_pins: Sequence[int]) -> np.ndarray:
        if self.plant is None:
            raise RuntimeError("PlantSource: no plant yet (on_start was not called)")
        y = np.asarray(self.plant.process(ao_V[self.ao_pin]), dtype=float)
        out = np.zeros((len(ai_pins), ao_V.shape[1]))
        for i, pin in enumerate(ai_pins):
            row = self._row.get(pin)
            if row is not None:
                out[i] = y[row]
        return out


class Unwired:
    """Nothing connected: every AI pin is unwired."""

    def wired(self, pin: int) -> bool:
        return False

    def __call__(self, ao_V: np.ndarray, ai_pins: Sequence[int]) -> np.ndarray:
        return np.zeros((len(ai_pins), ao_V.shape[1]))


zero_source = Unwired()


def is_wired(source: object, pin: int) -> bool:
    """Whether `source` drives AI pin `pin` (a source without `wired` drives every pin)."""
    fn = getattr(source, "wired", None)
    return True if fn is None else bool(fn(pin))


#: The simulated-device sine: its frequency in cycles per sample and its share of min..max.
SIM_CYCLES_PER_SAMPLE = 1 / 100
SIM_FILL = 0.9


def simulated_ai(
    lo_V: float, hi_V: float, samples: np.ndarray, rng: np.random.Generator
) -> np.ndarray:
    """NI's simulated AI signal: a noisy sine filling 90 % of lo..hi, for sample numbers."""
    mid, half = 0.5 * (lo_V + hi_V), 0.5 * (hi_V - lo_V)
    wave = np.sin(2 * np.pi * SIM_CYCLES_PER_SAMPLE * samples)
    noise = rng.uniform(-0.05, 0.05, samples.shape)
    return mid + half * np.clip(SIM_FILL * wave + noise, -0.98, 0.98)


def simulated_lines(lines: Sequence[int], samples: np.ndarray) -> np.ndarray:
    """NI's simulated DI signal: line k of each port is bit k of the sample number."""
    bits = np.array([ln % 8 for ln in lines], dtype=np.int64)
    return ((samples.astype(np.int64)[None, :] >> bits[:, None]) & 1).astype(np.uint8)


__all__ = [
    "UNWIRED_MODES",
    "PlantLike",
    "PlantSource",
    "SignalSource",
    "Unwired",
    "is_wired",
    "pin_index",
    "simulated_ai",
    "simulated_lines",
    "zero_source",
]
