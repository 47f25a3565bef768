"""The one stream of records a run emits: session start, points, events, session stop.

Every consumer (the HDF5 writer, the GUI, the console, replay) takes the same records,
bluesky-style; nothing reaches a consumer by a side channel.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

ExitStatus = Literal["success", "aborted", "failed"]

#: Columns of /points, in order (units in the names).
POINT_FIELDS = (
    "frequency_Hz",
    "dc_V",
    "ac_V",
    "amplitude_m",
    "phase_rad",
    "amplitude_2f_m",
    "amplitude_half_f_m",
    "stderr_m",
    "settle_s",
    "integrate_s",
    "start_index",
    "stop_index",
    "ac_measured_V",  # the HV monitor's amplitude at f: the AC the actuator really had
    "hv_lag_rad",  # the HV monitor's phase lag behind the command at f (format 2)
)
#: Columns a version-1 file does not have (read as NaN).
POINT_FIELDS_V2 = ("ac_measured_V", "hv_lag_rad")


@dataclass(frozen=True)
class SessionStart:
    backend: str
    sample_rate_Hz: float
    config_text: str
    planned_points: int
    estimated_s: float
    model_resonance_Hz: float | None = None
    model_method: str | None = None


@dataclass(frozen=True)
class Point:
    """One measured stepped-sine point (lock-in of the measured HV and displacement)."""

    frequency_Hz: float
    dc_V: float
    ac_V: float
    amplitude_m: float
    phase_rad: float
    amplitude_2f_m: float
    amplitude_half_f_m: float
    stderr_m: float
    settle_s: float
    integrate_s: float
    start_index: int
    stop_index: int
    ac_measured_V: float = math.nan  # the HV monitor's amplitude at f (NaN: not recorded)
    hv_lag_rad: float = math.nan  # phase of the command minus that of the HV monitor, at f

    def row(self) -> tuple[float | int, ...]:
        return tuple(getattr(self, name) for name in POINT_FIELDS)


def point_from_row(row: np.void) -> Point:
    """A point from a row of /points (a version-1 row lacks `POINT_FIELDS_V2`: NaN)."""
    names = row.dtype.names or ()
    return Point(*(row[name].item() if name in names else math.nan for name in POINT_FIELDS))


#: Columns of /track, in order: one row per update of a tracking loop (units in the names).
TRACK_FIELDS = (
    "time_s",  # centre of the demodulated window, seconds from the start of /raw
    "dc_V",  # measured DC of the HV monitor over the window
    "ac_V",  # measured amplitude of the HV monitor at the drive frequency
    "drive_freq_Hz",  # the frequency the drive had in the window
    "freq_Hz",  # the tracked resonance (natural frequency) after this update
    "freq_stderr_Hz",
    "phase_error_rad",  # measured phase minus the setpoint, in the window
    "amplitude_m",  # displacement amplitude at the drive frequency
    "q",
    "q_stderr",
    "q_compliance",  # Q from the amplitude at lock over the model's static compliance
    "stiffness_N_per_m",  # k_end = m_end·(2π f_r)²
    "stiffness_stderr_N_per_m",
    "stiffness_paper_N_per_m",  # the paper's m·ω²
    "locked",
    "model_freq_Hz",  # the model along the same voltage history (creep integrated)
)


@dataclass(frozen=True)
class TrackUpdate:
    """One update of a tracking loop (a row of /track)."""

    time_s: float
    dc_V: float
    ac_V: float
    drive_freq_Hz: float
    freq_Hz: float
    freq_stderr_Hz: float
    phase_error_rad: float
    amplitude_m: float
    q: float
    q_stderr: float
    q_compliance: float
    stiffness_N_per_m: float
    stiffness_stderr_N_per_m: float
    stiffness_paper_N_per_m: float
    locked: bool
    model_freq_Hz: float

    def row(self) -> tuple[float | bool, ...]:
        return tuple(getattr(self, name) for name in TRACK_FIELDS)


@dataclass(frozen=True)
class Event:
    time_s: float
    kind: str  # "info", "warning", "fault", "pause", "resume", "lock", "unlock", "ending", "stop"
    message: str


#: How a run's drive reached 0 V (the `ending` event); only "ramped" is not a drop.
ENDING_HOWS = (
    "ramped",
    "dropped: overcurrent",
    "dropped: emergency stop",
    "dropped: DAQ unavailable",
)
#: How a ramp was made: streamed on the sample clock, or software-timed on-demand steps.
ENDING_VIAS = ("stream", "on-demand", "none")
_ENDING_NUMBERS = ("from_hv_V", "ramp_s", "commanded_hv_V", "monitor_hv_V")


@dataclass(frozen=True)
class Ending:
    """How the drive ended: the `ending` event every run writes just before its `stop`.

    `from_hv_V` is the drive's peak level when the shutdown began and `ramp_s` how long the
    ramp took (0 for a drop); `commanded_hv_V` and `monitor_hv_V` are the command and the HV
    monitor at the 0 V write (the last sample read before it; NaN when unreadable).
    """

    how: str
    via: str
    from_hv_V: float
    ramp_s: float
    commanded_hv_V: float
    monitor_hv_V: float

    def __post_init__(self) -> None:
        if self.how not in ENDING_HOWS or self.via not in ENDING_VIAS:
            raise ValueError(f"ending {self.how!r} via {self.via!r}: not a known ending")

    @property
    def dropped(self) -> bool:
        return self.how != "ramped"

    @property
    def rate_V_per_s(self) -> float:
        """The ramp's mean rate (0 when nothing was ramped)."""
        return self.from_hv_V / self.ramp_s if self.ramp_s > 0 else 0.0

    def message(self) -> str:
        """The event text, a sentence a user reads (the GUI's messages, `export --events`):
        `ramped from 2300 V to 0 V in 1.15 s (streamed on the sample clock); at the 0 V
        write: command 0 V, HV monitor 0.61 V` ("unreadable" for a NaN). `parse` reads it
        back."""
        return (
            f"{self.how} from {self.from_hv_V:.6g} V to 0 V in {self.ramp_s:.6g} s "
            f"({_VIA_TEXT[self.via]}); at the 0 V write: command "
            f"{_reading(self.commanded_hv_V)}, HV monitor {_reading(self.monitor_hv_V)}"
        )

    @classmethod
    def parse(cls, message: str) -> Ending:
        """The ending an `ending` event's message describes (`ValueError` if it is not one);
        also the `how (via): from_hv_V=… ramp_s=… …` form of files recorded before."""
        found = _ENDING_SENTENCE.fullmatch(message)
        if found is not None:
            via = {text: via for via, text in _VIA_TEXT.items()}[found["via"]]
            numbers = (found[k] for k in ("from_hv", "ramp", "commanded", "monitor"))
            return cls(found["how"], via, *(_volts(x) for x in numbers))
        head, sep, tail = message.partition("): ")
        how, _, via = head.rpartition(" (")
        values = dict(item.split("=", 1) for item in tail.split() if "=" in item)
        if not sep or set(values) != set(_ENDING_NUMBERS):
            raise ValueError(f"not an ending: {message!r}")
        return cls(how, via, **{k: float(values[k]) for k in _ENDING_NUMBERS})


#: How each way of ramping reads in an `ending` sentence.
_VIA_TEXT = {
    "stream": "streamed on the sample clock",
    "on-demand": "software-timed steps",
    "none": "no ramp",
}
_NUMBER = r"(?:[-+]?(?:\d+(?:\.\d*)?(?:e[-+]?\d+)?|inf))"
_READING = rf"(?:{_NUMBER} V|unreadable)"
_ENDING_SENTENCE = re.compile(
    rf"(?P<how>{'|'.join(map(re.escape, ENDING_HOWS))}) from (?P<from_hv>{_NUMBER}) V to 0 V "
    rf"in (?P<ramp>{_NUMBER}) s \((?P<via>{'|'.join(map(re.escape, _VIA_TEXT.values()))})\); "
    rf"at the 0 V write: command (?P<commanded>{_READING}), HV monitor (?P<monitor>{_READING})"
)


def _volts(text: str) -> float:
    return math.nan if text == "unreadable" else float(text.removesuffix(" V"))


def _reading(volts: float) -> str:
    """A reading at the 0 V write: `0.61 V`, or `unreadable` (NaN: the card was not read)."""
    return "unreadable" if math.isnan(volts) else f"{volts:.6g} V"


@dataclass(frozen=True)
class SessionStop:
    exit_status: ExitStatus
    reason: str
    analysis: dict[str, Any] = field(default_factory=dict)


Record = SessionStart | Point | TrackUpdate | Event | SessionStop
