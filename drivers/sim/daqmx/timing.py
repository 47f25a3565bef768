"""Timing and triggers of a task: what `cfg_samp_clk_timing` and the trigger calls set.

The fields are the engine's; properties.py maps nidaqmx's property names onto them (and
keeps the rest in `extra`). Terminal names are stored as the client gave them and qualified
(and checked) when read back or when the task is verified, as DAQmx does: a bad source
terminal is accepted by `cfg_samp_clk_timing` and reported by the next get or start.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from nidaqmx.constants import (
    AcquisitionType,
    Edge,
    SampleTimingType,
    Slope,
    TriggerType,
    WindowTriggerCondition1,
)

from labrig.drivers.sim.daqmx.card import CardSpec
from labrig.drivers.sim.daqmx.errors import bad_value

ON_DEMAND = SampleTimingType.ON_DEMAND.value
SAMPLE_CLOCK = SampleTimingType.SAMPLE_CLOCK.value
FINITE = AcquisitionType.FINITE.value
CONTINUOUS = AcquisitionType.CONTINUOUS.value
TRIG_NONE = TriggerType.NONE.value
TRIG_DIG_EDGE = TriggerType.DIGITAL_EDGE.value
TRIG_ANLG_EDGE = TriggerType.ANALOG_EDGE.value
TRIG_ANLG_WIN = TriggerType.ANALOG_WINDOW.value
RISING = Edge.RISING.value
FALLING = Edge.FALLING.value
SLOPE_RISING = Slope.RISING.value
ENTERING_WINDOW = WindowTriggerCondition1.ENTERING_WINDOW.value


@dataclass
class Timing:
    """Sample timing: type, clock (rate, source, edge) and sample quantity."""

    timing_type: int = ON_DEMAND
    rate_Hz: float = 1000.0  # as coerced to the timebase
    source: str = ""  # "" / "OnboardClock": the task's own clock
    active_edge: int = RISING
    sample_mode: int = CONTINUOUS
    samps_per_chan: int = 1000
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def hw_timed(self) -> bool:
        return self.timing_type == SAMPLE_CLOCK

    @property
    def onboard(self) -> bool:
        return self.source.strip().lower() in ("", "onboardclock")

    def set_rate(self, rate_Hz: float, card: CardSpec, task: str = "") -> None:
        if not (isinstance(rate_Hz, int | float) and math.isfinite(rate_Hz) and rate_Hz > 0):
            raise bad_value("samp_clk_rate", rate_Hz, "the rate must be > 0 and finite", task)
        self.rate_Hz = card.coerce_rate(float(rate_Hz))[0]

    def divisor(self, card: CardSpec) -> int:
        return card.coerce_rate(self.rate_Hz)[1]


@dataclass
class Trigger:
    """A start or reference trigger: digital edge, analog edge or analog window."""

    trig_type: int = TRIG_NONE
    dig_src: str = ""
    dig_edge: int = RISING
    anlg_src: str = ""
    anlg_slope: int = SLOPE_RISING
    anlg_level_V: float = 0.0
    anlg_hyst_V: float = 0.0
    win_src: str = ""
    win_top_V: float = 0.0
    win_btm_V: float = 0.0
    win_when: int = ENTERING_WINDOW
    pretrig_samples: int = 2
    retriggerable: bool = False
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def enabled(self) -> bool:
        return self.trig_type != TRIG_NONE

    def disable(self) -> None:
        self.trig_type = TRIG_NONE


__all__ = [
    "CONTINUOUS",
    "FALLING",
    "FINITE",
    "ON_DEMAND",
    "RISING",
    "SAMPLE_CLOCK",
    "TRIG_ANLG_EDGE",
    "TRIG_ANLG_WIN",
    "TRIG_DIG_EDGE",
    "TRIG_NONE",
    "Timing",
    "Trigger",
]
