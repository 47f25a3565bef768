"""In-session custom scales: DAQmx's software scaling (linear, map ranges, polynomial, table).

What `nidaqmx.Scale.create_lin_scale` and its kind make: a named scale that lives as long
as the server (DAQmx keeps them for the process; saving one to NI MAX is not emulated),
with its properties, and `scaled(volts)` to turn pre-scaled values into scaled ones as
DAQmx defines each type (DAQmx Help, "Custom Scales"):

- linear: y = slope·x + y_intercept;
- map ranges: x in [pre_min, pre_max] maps linearly onto [scaled_min, scaled_max];
- polynomial: y = Σ forward[i]·xⁱ; the reverse coefficients (x from y) are the least-squares
  fit DAQmx's Calculate Reverse Polynomial Coefficients makes, when not given;
- table: piecewise linear between the (pre-scaled, scaled) pairs, extrapolated from the end
  segments.

A property of another scale type is −200601; an unknown scale −200378.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field

import numpy as np
from nidaqmx.constants import ScaleType, UnitsPreScaled

from labrig.drivers.sim.daqmx.errors import DaqmxError, E, bad_value

LINEAR, MAP, POLY, TABLE = (
    ScaleType.LINEAR.value,
    ScaleType.MAP_RANGES.value,
    ScaleType.POLYNOMIAL.value,
    ScaleType.TABLE.value,
)
VOLTS = UnitsPreScaled.VOLTS.value
_PRE_SCALED_UNITS = frozenset(u.value for u in UnitsPreScaled)

# Scale attribute IDs (nidaqmx/scale.py)
DESCRIPTION, SCALED_UNITS, PRE_SCALED_UNITS, SCALE_TYPE = 0x1226, 0x191B, 0x18F7, 0x1929
LIN_SLOPE, LIN_Y_INTERCEPT = 0x1227, 0x1228
MAP_PRE_MAX, MAP_PRE_MIN, MAP_SCALED_MAX, MAP_SCALED_MIN = 0x1231, 0x1232, 0x1229, 0x1230
POLY_FORWARD, POLY_REVERSE = 0x1234, 0x1235
TABLE_PRE, TABLE_SCALED = 0x1237, 0x1236

#: Which scale type owns each type-specific attribute.
_OWNER = {
    LIN_SLOPE: LINEAR,
    LIN_Y_INTERCEPT: LINEAR,
    MAP_PRE_MAX: MAP,
    MAP_PRE_MIN: MAP,
    MAP_SCALED_MAX: MAP,
    MAP_SCALED_MIN: MAP,
    POLY_FORWARD: POLY,
    POLY_REVERSE: POLY,
    TABLE_PRE: TABLE,
    TABLE_SCALED: TABLE,
}


@dataclass
class Scale:
    """One custom scale: its type and the values of its attributes by ID."""

    name: str
    scale_type: int
    values: dict[int, object] = field(default_factory=dict)

    def scaled(self, x: np.ndarray) -> np.ndarray:
        """Pre-scaled values (volts, …) → scaled values, as DAQmx scales them."""
        v = self.values
        x = np.asarray(x, dtype=float)
        if self.scale_type == LINEAR:
            return float(v[LIN_SLOPE]) * x + float(v[LIN_Y_INTERCEPT])  # type: ignore[arg-type]
        if self.scale_type == MAP:
            p0, p1 = float(v[MAP_PRE_MIN]), float(v[MAP_PRE_MAX])  # type: ignore[arg-type]
            s0, s1 = float(v[MAP_SCALED_MIN]), float(v[MAP_SCALED_MAX])  # type: ignore[arg-type]
            return s0 + (x - p0) * (s1 - s0) / (p1 - p0)
        if self.scale_type == POLY:
            return np.polynomial.polynomial.polyval(x, list(v[POLY_FORWARD]))  # type: ignore[call-overload]
        pre = np.asarray(v[TABLE_PRE], dtype=float)
        out = np.asarray(v[TABLE_SCALED], dtype=float)
        y = np.interp(x, pre, out)
        lo, hi = x < pre[0], x > pre[-1]  # extrapolate from the end segments
        y[lo] = out[0] + (x[lo] - pre[0]) * (out[1] - out[0]) / (pre[1] - pre[0])
        y[hi] = out[-1] + (x[hi] - pre[-1]) * (out[-1] - out[-2]) / (pre[-1] - pre[-2])
        return y


def unscaled(scale: Scale, y: float) -> float:
    """The pre-scaled value of scaled value `y` (to choose a channel's voltage range)."""
    v = scale.values
    if scale.scale_type == LINEAR:
        return (y - float(v[LIN_Y_INTERCEPT])) / float(v[LIN_SLOPE])  # type: ignore[arg-type]
    if scale.scale_type == MAP:
        p0, p1 = float(v[MAP_PRE_MIN]), float(v[MAP_PRE_MAX])  # type: ignore[arg-type]
        s0, s1 = float(v[MAP_SCALED_MIN]), float(v[MAP_SCALED_MAX])  # type: ignore[arg-type]
        return p0 + (y - s0) * (p1 - p0) / (s1 - s0)
    if scale.scale_type == POLY:
        return float(np.polynomial.polynomial.polyval(y, list(v[POLY_REVERSE])))  # type: ignore[call-overload]
    pre = np.asarray(v[TABLE_PRE], dtype=float)
    out = np.asarray(v[TABLE_SCALED], dtype=float)
    order = np.argsort(out)
    return float(np.interp(y, out[order], pre[order]))


def reverse_poly_coeff(
    forward: list[float], min_x: float, max_x: float, n_points: int, order: int
) -> list[float]:
    """DAQmx Calculate Reverse Polynomial Coefficients: x as a polynomial of y, fitted by
    least squares over `n_points` values of x in [min_x, max_x]; order −1: the forward's."""
    if not forward:
        raise bad_value("forward_coeffs", "[]", "at least one coefficient")
    if not (math.isfinite(min_x) and math.isfinite(max_x) and min_x < max_x):
        raise bad_value("min_val_x", f"{min_x} .. {max_x}", "min < max")
    if n_points < 2:
        raise bad_value("num_points_to_compute", n_points, "at least 2")
    if order < 0:
        order = max(1, len(forward) - 1)
    x = np.linspace(min_x, max_x, int(n_points))
    y = np.polynomial.polynomial.polyval(x, forward)
    return [float(c) for c in np.polynomial.polynomial.polyfit(y, x, order)]


class Scales:
    """The server's in-session scales, by name (case-insensitive, as DAQmx names are)."""

    def __init__(self) -> None:
        self._by_name: dict[str, Scale] = {}

    def __contains__(self, name: str) -> bool:
        return name.lower() in self._by_name

    def get(self, name: str) -> Scale:
        scale = self._by_name.get(name.lower())
        if scale is None:
            raise DaqmxError(E.CUSTOM_SCALE_DOES_NOT_EXIST, f"Custom Scale Name: {name}")
        return scale

    def create(
        self, name: str, scale_type: int, pre_units: int, units: str, **values: object
    ) -> Scale:
        """A new scale (a name already used is replaced, as DAQmx replaces in-session
        scales of the same name)."""
        if not name.strip():
            raise bad_value("name", repr(name), "a custom scale needs a name")
        if pre_units not in _PRE_SCALED_UNITS:
            raise bad_value("DAQmx_Scale_PreScaledUnits", pre_units, "a UnitsPreScaled value")
        scale = Scale(name, scale_type)
        scale.values = {DESCRIPTION: "", SCALED_UNITS: units, PRE_SCALED_UNITS: pre_units}
        ids = {
            "slope": LIN_SLOPE,
            "y_intercept": LIN_Y_INTERCEPT,
            "pre_min": MAP_PRE_MIN,
            "pre_max": MAP_PRE_MAX,
            "scaled_min": MAP_SCALED_MIN,
            "scaled_max": MAP_SCALED_MAX,
            "forward": POLY_FORWARD,
            "reverse": POLY_REVERSE,
            "pre_vals": TABLE_PRE,
            "scaled_vals": TABLE_SCALED,
        }
        for key, value in values.items():
            scale.values[ids[key]] = value
        _check(scale)
        self._by_name[name.lower()] = scale
        return scale

    def get_attribute(self, name: str, attr: int) -> object:
        scale = self.get(name)
        if attr == SCALE_TYPE:
            return scale.scale_type
        self._owned(scale, attr)
        if attr not in scale.values:
            raise DaqmxError(
                E.ATTRIBUTE_NOT_SUPPORTED_IN_TASK_CONTEXT, f"Property: 0x{attr:X} (scales)"
            )
        return scale.values[attr]

    def set_attribute(self, name: str, attr: int, value: object) -> None:
        scale = self.get(name)
        if attr == SCALE_TYPE:
            raise DaqmxError(
                E.ATTRIBUTE_NOT_SUPPORTED_IN_TASK_CONTEXT, "Property: scale_type (read-only)"
            )
        self._owned(scale, attr)
        if attr not in scale.values:
            raise DaqmxError(
                E.ATTRIBUTE_NOT_SUPPORTED_IN_TASK_CONTEXT, f"Property: 0x{attr:X} (scales)"
            )
        if attr == PRE_SCALED_UNITS and value not in _PRE_SCALED_UNITS:
            raise bad_value("DAQmx_Scale_PreScaledUnits", value, "a UnitsPreScaled value")
        old = scale.values[attr]
        scale.values[attr] = value
        try:
            _check(scale)
        except DaqmxError:
            scale.values[attr] = old
            raise

    @staticmethod
    def _owned(scale: Scale, attr: int) -> None:
        owner = _OWNER.get(attr)
        if owner is not None and owner != scale.scale_type:
            raise DaqmxError(
                E.PROPERTY_NOT_SUPPORTED_FOR_SCALE_TYPE,
                f"Property: 0x{attr:X}\n\nScale Type: {ScaleType(scale.scale_type).name}",
            )


def _check(scale: Scale) -> None:
    """What DAQmx refuses when a scale is made or changed."""
    v = scale.values
    if scale.scale_type == MAP and v[MAP_PRE_MIN] == v[MAP_PRE_MAX]:
        raise bad_value("DAQmx_Scale_Map_PreScaledMax", v[MAP_PRE_MAX], "must differ from min")
    if scale.scale_type == TABLE:
        pre, out = list(v[TABLE_PRE]), list(v[TABLE_SCALED])  # type: ignore[call-overload]
        if len(pre) != len(out) or len(pre) < 2:
            raise bad_value(
                "DAQmx_Scale_Table_PreScaledVals", len(pre), "as many as the scaled values, ≥ 2"
            )
        if any(b <= a for a, b in itertools.pairwise(pre)):
            raise bad_value("DAQmx_Scale_Table_PreScaledVals", pre, "strictly increasing")
    if scale.scale_type == POLY and not list(v[POLY_FORWARD]):  # type: ignore[call-overload]
        raise bad_value("DAQmx_Scale_Poly_ForwardCoeff", "[]", "at least one coefficient")


__all__ = ["Scale", "Scales", "reverse_poly_coeff", "unscaled"]
