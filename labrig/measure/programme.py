"""DC voltage programmes for tracking runs: ramps, steps with holds, lists with dwells.

A programme is a piecewise-linear Φ_DC(t) from its first voltage (t = 0 is when the loop
first locked at that voltage; the ramp up to it from 0 V belongs to the run, not to the
programme). Steps and list entries move at the bench's DC ramp rate, ramps at their own
rate. `report_voltages` are where a tracking run reports the resonance: each step's or
list entry's voltage (at the end of its hold, after its creep), or every 250 V on a ramp,
on each leg (up, down).

Text forms (the CLI's): ramp `1000:4000@20` (V:V@V/s; `updown` or `down` choose the
shape), steps `1000,2000,3000` with a hold, list `1000@30,2000@60` (V@seconds).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from labrig.models.config_reader import decimal
from labrig.models.errors import ConfigError

RAMP_SHAPES = ("up", "down", "updown")
#: A ramp reports the resonance at every multiple of this voltage it passes.
RAMP_REPORT_STEP_V = 250.0


@dataclass(frozen=True)
class Segment:
    """Φ_DC moves linearly from `from_V` to `to_V` over `duration_s`, starting at `start_s`."""

    start_s: float
    duration_s: float
    from_V: float
    to_V: float
    kind: str  # "ramp", "step" (a move at the bench rate) or "hold"

    @property
    def end_s(self) -> float:
        return self.start_s + self.duration_s

    @property
    def direction(self) -> str:
        return "up" if self.to_V > self.from_V else "down" if self.to_V < self.from_V else "hold"


@dataclass(frozen=True)
class ReportPoint:
    """Where the run reports the resonance: a voltage, the programme time and the leg."""

    dc_V: float
    time_s: float
    direction: str  # "up", "down" or "hold"


@dataclass(frozen=True)
class Programme:
    kind: str  # "ramp", "steps" or "list"
    segments: tuple[Segment, ...]
    text: str  # the form it was given in (stored with the session)
    reports: tuple[ReportPoint, ...]

    @property
    def duration_s(self) -> float:
        return self.segments[-1].end_s

    @property
    def start_V(self) -> float:
        return self.segments[0].from_V

    @property
    def max_V(self) -> float:
        return max(max(s.from_V, s.to_V) for s in self.segments)

    @property
    def min_V(self) -> float:
        return min(min(s.from_V, s.to_V) for s in self.segments)

    def dc_at(self, t_s: float) -> float:
        """Φ_DC at programme time t (held at the ends)."""
        if t_s <= 0.0:
            return self.start_V
        for seg in self.segments:
            if t_s < seg.end_s:
                w = (t_s - seg.start_s) / seg.duration_s if seg.duration_s > 0 else 1.0
                return seg.from_V + w * (seg.to_V - seg.from_V)
        return self.segments[-1].to_V

    def segment_at(self, t_s: float) -> Segment:
        for seg in self.segments:
            if t_s < seg.end_s:
                return seg
        return self.segments[-1]


def _check_levels(levels: Sequence[float], what: str) -> None:
    for v in levels:
        if not (math.isfinite(v) and v >= 0):
            raise ConfigError(f"{what}: voltage {v!r} must be a finite number >= 0 V")


def ramp(start_V: float, stop_V: float, rate_V_per_s: float, shape: str = "up") -> Programme:
    """A linear ramp between two voltages at `rate_V_per_s`; `shape` "up" goes from the lower
    to the higher, "down" the other way, "updown" there and back (hysteresis)."""
    _check_levels((start_V, stop_V), "ramp")
    if shape not in RAMP_SHAPES:
        raise ConfigError(f"ramp shape {shape!r}: choose one of {', '.join(RAMP_SHAPES)}")
    if not (math.isfinite(rate_V_per_s) and rate_V_per_s > 0):
        raise ConfigError(f"ramp rate {rate_V_per_s!r} V/s must be > 0")
    if start_V == stop_V:
        raise ConfigError(f"ramp {start_V:g}:{stop_V:g}: the two voltages must differ")
    lo, hi = min(start_V, stop_V), max(start_V, stop_V)
    legs = {"up": [(lo, hi)], "down": [(hi, lo)], "updown": [(lo, hi), (hi, lo)]}[shape]
    segments, reports, t = [], [], 0.0
    for a, b in legs:
        duration = abs(b - a) / rate_V_per_s
        segments.append(Segment(t, duration, a, b, "ramp"))
        first, last = math.ceil(lo / RAMP_REPORT_STEP_V), math.floor(hi / RAMP_REPORT_STEP_V)
        volts = np.arange(first, last + 1) * RAMP_REPORT_STEP_V
        direction = "up" if b > a else "down"
        for v in sorted(volts, reverse=direction == "down"):
            reports.append(ReportPoint(float(v), t + abs(v - a) / rate_V_per_s, direction))
        t += duration
    text = f"{start_V:g}:{stop_V:g}@{rate_V_per_s:g}" + ("" if shape == "up" else f" {shape}")
    return Programme("ramp", tuple(segments), text, tuple(reports))


def _moves(
    entries: Sequence[tuple[float, float]], ramp_V_per_s: float, kind: str, text: str
) -> Programme:
    """Each entry (V, hold s): move there at the bench rate, hold; report at the hold's end."""
    if not entries:
        raise ConfigError(f"{kind}: give at least one voltage")
    _check_levels([v for v, _ in entries], kind)
    for v, hold in entries:
        if not (math.isfinite(hold) and hold > 0):
            raise ConfigError(f"{kind}: hold {hold!r} s at {v:g} V must be > 0 s")
    segments, reports, t = [], [], 0.0
    previous = entries[0][0]
    for v, hold in entries:
        if v != previous:
            move = abs(v - previous) / ramp_V_per_s
            segments.append(Segment(t, move, previous, v, "step"))
            t += move
        segments.append(Segment(t, hold, v, v, "hold"))
        t += hold
        direction = "up" if v > previous else "down" if v < previous else "hold"
        reports.append(ReportPoint(float(v), t, direction))
        previous = v
    return Programme(kind, tuple(segments), text, tuple(reports))


def steps(levels: Sequence[float], hold_s: float, ramp_V_per_s: float) -> Programme:
    """DC steps (each moved at the bench's ramp rate), each held for `hold_s`."""
    text = ",".join(f"{v:g}" for v in levels) + f" hold {hold_s:g}"
    return _moves([(float(v), float(hold_s)) for v in levels], ramp_V_per_s, "steps", text)


def dwell_list(entries: Sequence[tuple[float, float]], ramp_V_per_s: float) -> Programme:
    """A list of (voltage, dwell seconds), moved between at the bench's ramp rate."""
    text = ",".join(f"{v:g}@{s:g}" for v, s in entries)
    return _moves([(float(v), float(s)) for v, s in entries], ramp_V_per_s, "list", text)


# -- text forms -----------------------------------------------------------------------------
def _number(text: str, what: str) -> float:
    try:
        value = decimal(text.strip())
    except ValueError:
        raise ConfigError(f"{what}: {text!r} is not a number") from None
    if not math.isfinite(value):
        raise ConfigError(f"{what}: {text!r} must be finite")
    return value


def parse_ramp(text: str, shape: str = "up") -> Programme:
    """`START:STOP@RATE`, volts and V/s, e.g. `1000:4000@20`."""
    span, at, rate = text.partition("@")
    a, colon, b = span.partition(":")
    if not (at and colon):
        raise ConfigError(f"--ramp {text!r}: write START:STOP@RATE in V and V/s, e.g. 1000:4000@20")
    return ramp(_number(a, "--ramp"), _number(b, "--ramp"), _number(rate, "--ramp"), shape)


def parse_steps_text(text: str) -> list[float]:
    """`1000,2000,3000`."""
    parts = [p for p in text.split(",") if p.strip()]
    if not parts:
        raise ConfigError(f"--steps {text!r}: give voltages separated by commas")
    return [_number(p, "--steps") for p in parts]


def parse_list(text: str) -> list[tuple[float, float]]:
    """`V@S,V@S,…`, e.g. `1000@30,2000@60`."""
    out = []
    for part in (p for p in text.split(",") if p.strip()):
        volts, at, seconds = part.partition("@")
        if not at:
            raise ConfigError(f"--list {text!r}: each entry is VOLTS@SECONDS, e.g. 1000@30")
        out.append((_number(volts, "--list"), _number(seconds, "--list")))
    if not out:
        raise ConfigError(f"--list {text!r}: give at least one VOLTS@SECONDS")
    return out
