"""AI channel types of the X Series besides plain voltage: what DAQmx makes of the volts.

The PXIe-6361 measures a voltage on every one of these; NI-DAQmx turns it into the sensor's
quantity (DAQmx Help, "Measurement types"): current through an external shunt (the card has
no internal one), resistance, RTD and thermistor temperature from an external current or
voltage excitation (the card has no excitation source: the virtual card takes the stated
excitation as applied — simulated excitation), a voltage scaled by its excitation, and the
board's built-in temperature sensor. `volts_needed` is the pin range a channel's limits
need; `to_units` converts converted volts to the channel's units, as DAQmx does:

- current: I = V / R_shunt;
- resistance: R = V / I_excitation;
- RTD: R = V / I_excitation, then T from the Callendar–Van Dusen equation
  R = R0 (1 + A T + B T² + C (T − 100) T³) (C only below 0 °C) with the coefficients of the
  RTD type (NI's table; custom: a, b, c given);
- thermistor, current excitation: R = V / I; voltage excitation: R = R1 V / (Vex − V) (the
  divider with R1); then 1/T = a + b ln R + c (ln R)³ (Steinhart–Hart, T in kelvin);
- voltage with excitation: V, or V / Vex when `use_excit_for_scaling`;
- built-in sensor: the board temperature, 25 °C on the virtual card.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from nidaqmx.constants import (
    CurrentShuntResistorLocation,
    ExcitationSource,
    RTDType,
    TemperatureUnits,
    UsageTypeAI,
)

from labrig.drivers.sim.daqmx.errors import bad_value

CURRENT = UsageTypeAI.CURRENT.value
RESISTANCE = UsageTypeAI.RESISTANCE.value
RTD = UsageTypeAI.TEMPERATURE_RTD.value
THERMISTOR = UsageTypeAI.TEMPERATURE_THERMISTOR.value
WITH_EXCITATION = UsageTypeAI.VOLTAGE_CUSTOM_WITH_EXCITATION.value
BUILT_IN = UsageTypeAI.TEMPERATURE_BUILT_IN_SENSOR.value
EXTERNAL = ExcitationSource.EXTERNAL.value
INTERNAL = ExcitationSource.INTERNAL.value
BOARD_TEMPERATURE_C = 25.0

#: Callendar–Van Dusen A, B, C by RTD type (NI-DAQmx Help, "RTD types").
CVD: dict[int, tuple[float, float, float]] = {
    RTDType.PT_3750.value: (3.81e-3, -6.02e-7, -6.0e-12),
    RTDType.PT_3851.value: (3.9083e-3, -5.775e-7, -4.183e-12),
    RTDType.PT_3911.value: (3.9692e-3, -5.8495e-7, -4.233e-12),
    RTDType.PT_3916.value: (3.9739e-3, -5.870e-7, -4.4e-12),
    RTDType.PT_3920.value: (3.9787e-3, -5.8686e-7, -4.167e-12),
    RTDType.PT_3928.value: (3.9888e-3, -5.915e-7, -3.85e-12),
}


@dataclass
class Sensor:
    """A channel's measurement type and its settings, by nidaqmx property name."""

    meas_type: int
    min_units: float
    max_units: float
    settings: dict[str, Any] = field(default_factory=dict)
    made_with: dict[str, Any] = field(default_factory=dict)  # what a reset returns to

    def __post_init__(self) -> None:
        self.made_with = dict(self.settings)


def _to_kelvin(t: np.ndarray | float, units: int) -> np.ndarray:
    t = np.asarray(t, dtype=float)
    if units == TemperatureUnits.DEG_C.value:
        return t + 273.15
    if units == TemperatureUnits.DEG_F.value:
        return (t - 32.0) * 5.0 / 9.0 + 273.15
    if units == TemperatureUnits.DEG_R.value:
        return t * 5.0 / 9.0
    return t


def from_kelvin(k: np.ndarray, units: int) -> np.ndarray:
    if units == TemperatureUnits.DEG_C.value:
        return k - 273.15
    if units == TemperatureUnits.DEG_F.value:
        return (k - 273.15) * 9.0 / 5.0 + 32.0
    if units == TemperatureUnits.DEG_R.value:
        return k * 9.0 / 5.0
    return k


def _cvd(s: dict[str, Any]) -> tuple[float, float, float]:
    """The channel's A, B, C: its type's at creation, or what the client set since."""
    return s["ai_rtd_a"], s["ai_rtd_b"], s["ai_rtd_c"]


def rtd_resistance(s: dict[str, Any], t_c: np.ndarray) -> np.ndarray:
    a, b, c = _cvd(s)
    t = np.asarray(t_c, dtype=float)
    low = np.where(t < 0.0, c * (t - 100.0) * t**3, 0.0)
    return s["ai_rtd_r0"] * (1.0 + a * t + b * t**2 + low)


def rtd_temperature_c(s: dict[str, Any], r: np.ndarray) -> np.ndarray:
    """Invert Callendar–Van Dusen: the quadratic root, refined by Newton below 0 °C."""
    a, b, _c = _cvd(s)
    ratio = np.asarray(r, dtype=float) / s["ai_rtd_r0"]
    t = (-a + np.sqrt(np.maximum(a * a - 4.0 * b * (1.0 - ratio), 0.0))) / (2.0 * b)
    for _ in range(8):
        f = rtd_resistance(s, t) / s["ai_rtd_r0"] - ratio
        h = 1e-3
        df = (rtd_resistance(s, t + h) - rtd_resistance(s, t - h)) / (2 * h * s["ai_rtd_r0"])
        t = t - f / df
    return t


def thermistor_temperature_k(s: dict[str, Any], r: np.ndarray) -> np.ndarray:
    x = np.log(np.maximum(np.asarray(r, dtype=float), 1e-12))
    return 1.0 / (s["ai_thrmstr_a"] + s["ai_thrmstr_b"] * x + s["ai_thrmstr_c"] * x**3)


def thermistor_resistance(s: dict[str, Any], t_k: float) -> float:
    """Steinhart–Hart solved for R at temperature t_k (the real root in ln R)."""
    a, b, c = s["ai_thrmstr_a"], s["ai_thrmstr_b"], s["ai_thrmstr_c"]
    roots = np.roots([c, 0.0, b, a - 1.0 / t_k]) if c else np.array([(1.0 / t_k - a) / b])
    real = roots[np.abs(roots.imag) < 1e-9].real
    return float(math.exp(real[0])) if real.size else math.inf


def _excitation(s: dict[str, Any], key: str, what: str) -> float:
    source, value = s["ai_excit_src"], s[key]
    if source == INTERNAL:
        raise bad_value(
            "DAQmx_AI_Excit_Src", "Internal", "the PXIe-6361 has no excitation source: "
            "supply it externally (ExcitationSource.EXTERNAL) and state its value"
        )  # fmt: skip
    if not (math.isfinite(value) and value > 0):
        raise bad_value("DAQmx_AI_Excit_Val", value, f"the {what} excitation must be > 0")
    return float(value)


def volts_needed(sensor: Sensor) -> float:
    """The largest |V| the pin sees over the channel's limits (to choose the AI range)."""
    s, lo, hi = sensor.settings, sensor.min_units, sensor.max_units
    top = max(abs(lo), abs(hi))
    m = sensor.meas_type
    if m == CURRENT:
        return top * s["ai_current_shunt_resistance"]
    if m == RESISTANCE:
        return top * _excitation(s, "ai_excit_val", "current")
    if m == RTD:
        i = _excitation(s, "ai_excit_val", "current")
        t = from_kelvin(_to_kelvin(np.array([lo, hi]), s["ai_temp_units"]), 10143)
        return float(np.max(rtd_resistance(s, t))) * i
    if m == THERMISTOR:
        r = [thermistor_resistance(s, float(_to_kelvin(v, s["ai_temp_units"]))) for v in (lo, hi)]
        if s.get("ai_thrmstr_r1") is not None:  # voltage excitation: the divider's output
            return _excitation(s, "ai_excit_val", "voltage")
        return min(max(r), 1e9) * _excitation(s, "ai_excit_val", "current")
    if m == WITH_EXCITATION:
        vex = _excitation(s, "ai_excit_val", "voltage")
        return top * vex if s["ai_excit_use_for_scaling"] else top
    return 0.1  # built-in sensor: read on the smallest range


def to_units(sensor: Sensor, volts: np.ndarray) -> np.ndarray:
    """Converted volts → the channel's quantity (see the module docstring)."""
    s, m = sensor.settings, sensor.meas_type
    v = np.asarray(volts, dtype=float)
    if m == CURRENT:
        return v / s["ai_current_shunt_resistance"]
    if m == RESISTANCE:
        return v / s["ai_excit_val"]
    if m == RTD:
        t_c = rtd_temperature_c(s, v / s["ai_excit_val"])
        return from_kelvin(t_c + 273.15, s["ai_temp_units"])
    if m == THERMISTOR:
        if s.get("ai_thrmstr_r1") is not None:
            vex = s["ai_excit_val"]
            r = s["ai_thrmstr_r1"] * v / np.maximum(vex - v, 1e-12)
        else:
            r = v / s["ai_excit_val"]
        return from_kelvin(thermistor_temperature_k(s, r), s["ai_temp_units"])
    if m == WITH_EXCITATION:
        return v / s["ai_excit_val"] if s["ai_excit_use_for_scaling"] else v
    if m == BUILT_IN:
        return from_kelvin(np.full_like(v, BOARD_TEMPERATURE_C + 273.15), s["ai_temp_units"])
    return v


def shunt(location: int, value: float) -> tuple[int, float]:
    """The shunt a current channel uses: external (the PXIe-6361 has no internal shunt)."""
    if location == CurrentShuntResistorLocation.INTERNAL.value:
        raise bad_value(
            "DAQmx_AI_CurrentShunt_Loc", "Internal", "the PXIe-6361 has no internal shunt"
        )
    if not (math.isfinite(value) and value > 0):
        raise bad_value("DAQmx_AI_CurrentShunt_Resistance", value, "must be > 0 ohms")
    return CurrentShuntResistorLocation.EXTERNAL.value, float(value)


__all__ = ["Sensor", "from_kelvin", "to_units", "volts_needed"]
