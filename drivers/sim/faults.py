"""Faults the virtual bench can inject at a given time, from a test or a CLI flag.

Plant faults change what the simulated instruments produce (the laser's alarm output, the
amplifier's interlock, a breakdown current spike, a drifted monitor, a dimmed laser signal)
or the actuator itself (a sudden jump of its resonance); DAQ faults are raised
by the simulated DAQ or the virtual device server as the matching `drivers.daq` error. A
fault is active from `at_s` for `duration_s` (default: for ever) on the plant's clock.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from labrig.models.config_reader import decimal

PLANT_FAULTS = (
    "laser-alarm",  # the laser controller in alarm (no light, no target)
    "laser-out-of-range",  # the target beyond the measuring range: the output saturates
    "interlock-open",  # the amplifier's output disabled: it drives 0 V
    "overcurrent",  # a breakdown: the film shorts, the current spikes to the limit
    "monitor-offset",  # the HV monitor reads with an offset
    "laser-dim",  # the laser's signal scaled down (PlantConfig.laser_dim_factor: halved)
    "resonance-jump",  # the actuator's stiffness steps: f_r jumps (PlantConfig.jump_fault_Hz)
)
DAQ_FAULTS = (
    "buffer-overrun",  # the reader fell behind: input overwritten (once)
    "output-underrun",  # the output ran dry (once)
    "device-missing",  # the device is gone (from then on)
    "driver-missing",  # the vendor driver is not installed (from then on)
)
FAULTS = PLANT_FAULTS + DAQ_FAULTS
#: DAQ faults reported once, then cleared; the others persist while active.
ONE_SHOT = ("buffer-overrun", "output-underrun")


@dataclass(frozen=True)
class ScheduledFault:
    """One injected fault: its name, start and duration on the plant's clock."""

    name: str
    at_s: float
    duration_s: float = math.inf

    @property
    def end_s(self) -> float:
        return self.at_s + self.duration_s


def check_fault_name(name: str) -> str:
    if name not in FAULTS:
        raise ValueError(f"unknown fault {name!r}: choose one of {', '.join(FAULTS)}")
    return name


def parse_fault(text: str) -> tuple[str, float]:
    """`NAME@SECONDS` (the CLI flag's form; `NAME` alone means at 0 s)."""
    name, _, when = text.partition("@")
    check_fault_name(name.strip())
    try:
        at_s = decimal(when.strip()) if when.strip() else 0.0
    except ValueError:
        raise ValueError(
            f"fault {text!r}: the time after @ must be seconds, e.g. {name}@1.5"
        ) from None
    if not (math.isfinite(at_s) and at_s >= 0):
        raise ValueError(f"fault {text!r}: the time must be >= 0 s")
    return name.strip(), at_s


class FaultSchedule:
    """The faults injected into one plant, and which of them are active when."""

    def __init__(self) -> None:
        self._faults: list[ScheduledFault] = []
        self._fired: set[int] = set()

    @property
    def faults(self) -> tuple[ScheduledFault, ...]:
        return tuple(self._faults)

    def add(self, name: str, at_s: float, duration_s: float = math.inf) -> ScheduledFault:
        check_fault_name(name)
        if not (math.isfinite(at_s) and at_s >= 0):
            raise ValueError(f"fault {name}: start time {at_s!r} s must be >= 0")
        if not duration_s > 0:
            raise ValueError(f"fault {name}: duration {duration_s!r} s must be > 0")
        fault = ScheduledFault(name, float(at_s), float(duration_s))
        self._faults.append(fault)
        return fault

    def clear(self) -> None:
        self._faults.clear()
        self._fired.clear()

    def any_plant_fault_between(self, t0_s: float, t1_s: float) -> bool:
        """Whether a plant fault is active anywhere in [t0, t1] (a cheap pre-check)."""
        return any(
            f.name in PLANT_FAULTS and f.at_s <= t1_s and f.end_s > t0_s for f in self._faults
        )

    def active(self, name: str, t_s: np.ndarray) -> np.ndarray:
        """Boolean mask: where fault `name` is active at the sample times `t_s`."""
        mask = np.zeros(np.shape(t_s), dtype=bool)
        for f in self._faults:
            if f.name == name:
                mask |= (t_s >= f.at_s) & (t_s < f.end_s)
        return mask

    def pending_daq_fault(self, t_s: float, kinds: tuple[str, ...] = DAQ_FAULTS) -> str | None:
        """The earliest DAQ fault of `kinds` due at `t_s`; a one-shot fault is then cleared."""
        due = [
            (f.at_s, i, f)
            for i, f in enumerate(self._faults)
            if f.name in kinds and i not in self._fired and f.at_s <= t_s < f.end_s
        ]
        if not due:
            return None
        _, index, fault = min(due)
        if fault.name in ONE_SHOT:
            self._fired.add(index)
        return fault.name
