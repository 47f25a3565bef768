"""Keyence LK-G400 head on an LK-G3001 controller: the analog path and the RS-232 path.

The analog output (OUT1 into DAQ AI0) carries the kHz displacement signal; its scaling is
set on the controller, so mm per volt, the offset and the alarm and range levels come from
configuration (hardware.md §4, all [R]). A sample in alarm or out of range is flagged and
becomes NaN, never a displacement.

The RS-232 path (through pyvisa; this is the only module that imports it) is for zeroing,
settings and slow polling: CR-terminated ASCII commands, one reply awaited per command,
8-character value fields with the special over-range, alarm and no-value fields, and
`ER,<cmd>,<code>` error replies mapped to typed errors.
"""

from __future__ import annotations

import math
import re
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from enum import Enum
from pathlib import Path
from typing import Protocol

import numpy as np

# -- analog path ---------------------------------------------------------------------------
#: Sample classes returned by `LaserAnalog.classify`.
VALID, OUT_OF_RANGE, ALARM, NOT_A_NUMBER = 0, 1, 2, 3


@dataclass(frozen=True)
class LaserAnalog:
    """Scaling of the controller's analog output, from configuration.

    displacement = (V − offset_V) × mm_per_V. A reading at or above `alarm_V` is the
    controller's alarm level (insufficient light, no target); |V| at or beyond
    `out_of_range_V` is the saturated output of a target beyond the measuring range. The
    defaults are the factory scaling of an LK-G400 (±100 mm ↔ ±10 V, alarm output about
    +10.8 V): all [R], verify on the bench. In "hold last value" alarm mode the controller
    freezes the output instead, which no analog reading can reveal: use the alarm level mode.
    """

    mm_per_V: float = 10.0
    offset_V: float = 0.0
    out_of_range_V: float = 9.95
    alarm_V: float = 10.5

    def __post_init__(self) -> None:
        if not (np.isfinite(self.mm_per_V) and self.mm_per_V != 0):
            raise ValueError(f"laser scaling {self.mm_per_V!r} mm/V must be finite and non-zero")
        if not 0 < self.out_of_range_V < self.alarm_V:
            raise ValueError(
                f"laser levels: need 0 < out_of_range_V ({self.out_of_range_V!r}) < alarm_V "
                f"({self.alarm_V!r})"
            )
        if not abs(self.offset_V) < self.out_of_range_V:
            raise ValueError(
                f"laser offset {self.offset_V!r} V must lie inside ±{self.out_of_range_V} V"
            )

    @property
    def m_per_V(self) -> float:
        return self.mm_per_V * 1e-3

    def classify(self, volts: np.ndarray) -> np.ndarray:
        """Per sample: VALID, OUT_OF_RANGE, ALARM or NOT_A_NUMBER (int8 array)."""
        v = np.asarray(volts, dtype=float)
        out = np.full(v.shape, VALID, dtype=np.int8)
        with np.errstate(invalid="ignore"):
            out[np.abs(v) >= self.out_of_range_V] = OUT_OF_RANGE
            out[v >= self.alarm_V] = ALARM
        out[~np.isfinite(v)] = NOT_A_NUMBER
        return out

    def to_displacement_m(self, volts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(displacement in m with NaN where invalid, boolean valid mask)."""
        v = np.asarray(volts, dtype=float)
        valid = self.classify(v) == VALID
        disp = np.where(valid, (v - self.offset_V) * self.m_per_V, np.nan)
        return disp, valid

    def volts_for_displacement(self, displacement_m: np.ndarray | float) -> np.ndarray:
        """The ideal (unsaturated) output voltage for a displacement: the inverse scaling."""
        return np.asarray(displacement_m, dtype=float) / self.m_per_V + self.offset_V

    @property
    def measuring_range_m(self) -> tuple[float, float]:
        """Displacements that map inside ±out_of_range_V."""
        ends = sorted(
            (
                float(self.to_m(-self.out_of_range_V)),
                float(self.to_m(self.out_of_range_V)),
            )
        )
        return ends[0], ends[1]

    def to_m(self, volts: float) -> float:
        """Scaling only, no validity check (for ranges and documentation)."""
        return (volts - self.offset_V) * self.m_per_V


# -- RS-232 path: value fields -------------------------------------------------------------
class ReadingStatus(Enum):
    """What an 8-character measured-value field holds."""

    VALUE = "value"
    OVER_RANGE_POSITIVE = "+FFFFFFF"
    OVER_RANGE_NEGATIVE = "-FFFFFFF"
    ALARM = "XXXXXXXX"  # alarm / invalid, e.g. insufficient light
    NO_VALUE = "--------"  # no value yet, e.g. hold not decided


_SPECIAL = {s.value: s for s in ReadingStatus if s is not ReadingStatus.VALUE}
_NUMBER = re.compile(r"[+-] *[0-9]*\.?[0-9]*")


@dataclass(frozen=True)
class Reading:
    """One measured value in the controller's display unit (mm for the LK-G400), or a status.

    `value_mm` is NaN unless `status` is VALUE: a special field is never a number.
    """

    status: ReadingStatus
    value_mm: float = math.nan
    field: str = ""

    @property
    def valid(self) -> bool:
        return self.status is ReadingStatus.VALUE

    @property
    def value_m(self) -> float:
        return self.value_mm * 1e-3


def parse_value_field(text: str) -> Reading:
    """Parse one 8-character value field: `±ddd.dddd` (any decimal position) or a special field.

    Raises `KeyenceProtocolError` for anything else (wrong length, stray characters).
    """
    if not isinstance(text, str) or len(text) != 8:
        raise KeyenceProtocolError(
            f"LK-G3001 value field {text!r}: expected 8 characters (sign and 7 digits with a "
            "decimal point, or +FFFFFFF, -FFFFFFF, XXXXXXXX, --------)"
        )
    special = _SPECIAL.get(text)
    if special is not None:
        return Reading(special, math.nan, text)
    if not _NUMBER.fullmatch(text) or not any(c.isdigit() for c in text):
        raise KeyenceProtocolError(
            f"LK-G3001 value field {text!r} is neither a number like +012.3456 nor a special field"
        )
    return Reading(ReadingStatus.VALUE, float(text.replace(" ", "")), text)


# -- RS-232 path: errors -------------------------------------------------------------------
class KeyenceError(Exception):
    """A problem talking to the LK-G3001."""


class KeyenceCommandError(KeyenceError):
    """The controller answered `ER,<command>,<code>`."""

    def __init__(self, command: str, code: str, message: str) -> None:
        super().__init__(message)
        self.command = command
        self.code = code
        self.meaning = ERROR_CODES.get(code, "unknown error code")


class KeyenceTimeoutError(KeyenceError):
    """No reply within the timeout."""


class KeyenceProtocolError(KeyenceError):
    """A reply that does not follow the protocol (malformed, wrong header, wrong fields)."""


#: `ER` codes of the LK-G3000 series (hardware.md §4.2, [V]) and what to do about each.
ERROR_CODES = {
    "00": "command error",
    "01": "status error",
    "20": "command length error",
    "21": "parameter count error",
    "22": "invalid parameter error",
    "88": "timeout error",
    "99": "other error",
}
_ERROR_HINTS = {
    "00": "the controller does not know this command (check the command letters)",
    "01": "not allowed in the present mode (settings need settings mode, Q0; "
    "measurements need normal mode, R0)",
    "20": "the command is too long or too short",
    "21": "wrong number of parameters",
    "22": "a parameter is out of range",
    "88": "the controller timed out internally; retry",
    "99": "the controller reported an unspecified error; check its display",
}


# -- RS-232 path: the client ------------------------------------------------------------------
#: Sampling cycles of the LK-G3001 in setting order (hardware.md §4.1, [R]).
SAMPLING_CYCLES_S = (20e-6, 50e-6, 100e-6, 200e-6, 500e-6, 1e-3)


@dataclass(frozen=True)
class Lkg3001Commands:
    """Command letters. All [R] (hardware.md §4.2): verify against the LK-G manual §5 and
    override from configuration if they differ."""

    measure_both: str = "M0"
    measure_output: str = "M{output}"
    zero_on: str = "V{output}"
    zero_off: str = "W{output}"
    settings_mode: str = "Q0"
    normal_mode: str = "R0"
    write_sampling_cycle: str = "SW,CA,{value}"
    read_sampling_cycle: str = "SR,CA"


class VisaLike(Protocol):
    """What `Lkg3001` needs of its transport (a pyvisa resource, or a test's fake)."""

    def write(self, message: str) -> object: ...

    def read(self) -> str: ...

    def close(self) -> None: ...


class Lkg3001:
    """LK-G3001 controller on RS-232: one command, then wait for its reply, CR-terminated."""

    def __init__(
        self,
        resource: VisaLike,
        name: str = "LK-G3001",
        timeout_s: float = 1.0,
        commands: Lkg3001Commands | None = None,
    ) -> None:
        self._resource = resource
        self.name = name
        self.timeout_s = timeout_s
        self.commands = commands or Lkg3001Commands()
        self._lock = threading.Lock()

    @classmethod
    def open_simulated(cls, resource_name: str = "ASRL1::INSTR", timeout_s: float = 1.0) -> Lkg3001:
        """The virtual bench's controller: pyvisa-sim on the shipped `drivers/sim/lkg3001.yaml`
        (its resources are ASRL1::INSTR and, with special values, ASRL2::INSTR)."""
        import pyvisa

        yaml = Path(__file__).resolve().parent / "sim" / "lkg3001.yaml"
        return cls.open(resource_name, pyvisa.ResourceManager(f"{yaml}@sim"), timeout_s)

    @classmethod
    def open(
        cls,
        resource_name: str,
        resource_manager: object | None = None,
        timeout_s: float = 1.0,
        baud_rate: int = 9600,
        commands: Lkg3001Commands | None = None,
    ) -> Lkg3001:
        """Open the serial port: 8 data bits, no parity, 1 stop bit, CR both ways.

        `baud_rate` must match the controller's setting ([R] factory default 9600).
        """
        import pyvisa
        from pyvisa.constants import Parity, StopBits

        rm = resource_manager if resource_manager is not None else pyvisa.ResourceManager()
        try:
            resource = rm.open_resource(  # type: ignore[attr-defined]
                resource_name,
                read_termination="\r",
                write_termination="\r",
                baud_rate=baud_rate,
                data_bits=8,
                parity=Parity.none,
                stop_bits=StopBits.one,
                timeout=round(timeout_s * 1000),
            )
        except pyvisa.errors.VisaIOError as exc:
            raise KeyenceError(
                f"LK-G3001: cannot open {resource_name!r} ({exc.description}); check the port "
                "name (e.g. ASRL1::INSTR) and that no other program holds it"
            ) from None
        return cls(
            resource, name=f"LK-G3001 on {resource_name}", timeout_s=timeout_s, commands=commands
        )

    def close(self) -> None:
        self._resource.close()

    def __enter__(self) -> Lkg3001:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- the exchange ------------------------------------------------------------------
    def query(self, command: str) -> list[str]:
        """Send one command, wait for its reply; return the reply's fields after the header.

        `ER,<cmd>,<code>` becomes `KeyenceCommandError`; a reply whose header does not echo
        the command, or that is not ASCII, is a `KeyenceProtocolError`.
        """
        with self._lock:
            try:
                self._resource.write(command)
                reply = self._resource.read()
            except Exception as exc:
                if _is_timeout(exc):
                    raise KeyenceTimeoutError(
                        f"{self.name}: no reply to {command!r} within {self.timeout_s:g} s; "
                        "check the cable, the baud rate and that the controller is on"
                    ) from None
                raise KeyenceError(f"{self.name}: {command!r} failed: {exc}") from None
        return self._check_reply(command, reply)

    def _check_reply(self, command: str, reply: str) -> list[str]:
        reply = reply.rstrip("\r\n")
        if not reply or not reply.isascii() or not reply.isprintable():
            raise KeyenceProtocolError(f"{self.name}: reply {reply!r} to {command!r} is not text")
        fields = reply.split(",")
        if fields[0].upper() == "ER":
            if len(fields) != 3 or not re.fullmatch(r"\d\d", fields[2]):
                raise KeyenceProtocolError(
                    f"{self.name}: malformed error reply {reply!r} to {command!r} "
                    "(expected ER,<command>,<2-digit code>)"
                )
            code = fields[2]
            meaning = ERROR_CODES.get(code, "unknown error code")
            hint = _ERROR_HINTS.get(code, "see the LK-G manual, chapter 5")
            raise KeyenceCommandError(
                fields[1], code, f"{self.name}: {command!r} refused: {meaning} ({code}): {hint}"
            )
        header = command.split(",")
        echo = min(len(header), 2)
        if [f.upper() for f in fields[:echo]] != [h.upper() for h in header[:echo]]:
            raise KeyenceProtocolError(
                f"{self.name}: reply {reply!r} does not echo the command {command!r}"
            )
        return fields[echo:]

    # -- commands ----------------------------------------------------------------------
    def measure(self) -> tuple[Reading, Reading]:
        """OUT1 and OUT2 (M0)."""
        fields = self.query(self.commands.measure_both)
        if len(fields) != 2:
            raise KeyenceProtocolError(
                f"{self.name}: M0 reply has {len(fields)} value(s), expected 2: {fields!r}"
            )
        return parse_value_field(fields[0]), parse_value_field(fields[1])

    def measure_output(self, output: int) -> Reading:
        """One output (M1 or M2)."""
        _check_output(output)
        fields = self.query(self.commands.measure_output.format(output=output))
        if len(fields) != 1:
            raise KeyenceProtocolError(
                f"{self.name}: M{output} reply has {len(fields)} values, expected 1: {fields!r}"
            )
        return parse_value_field(fields[0])

    def set_zero(self, output: int, on: bool = True) -> None:
        """Auto-zero of one output on (the present value becomes 0) or off."""
        _check_output(output)
        template = self.commands.zero_on if on else self.commands.zero_off
        self._expect_no_fields(template.format(output=output))

    def enter_settings_mode(self) -> None:
        self._expect_no_fields(self.commands.settings_mode)

    def leave_settings_mode(self) -> None:
        self._expect_no_fields(self.commands.normal_mode)

    @contextmanager
    def settings_mode(self) -> Iterator[Lkg3001]:
        """Settings mode for the duration of the block; back to normal mode even on error."""
        self.enter_settings_mode()
        try:
            yield self
        finally:
            self.leave_settings_mode()

    def set_sampling_cycle(self, cycle_s: float) -> None:
        """Set the sampling cycle (one of SAMPLING_CYCLES_S); needs settings mode."""
        matches = [i for i, c in enumerate(SAMPLING_CYCLES_S) if math.isclose(c, cycle_s)]
        if not matches:
            allowed = ", ".join(f"{c * 1e6:g} µs" for c in SAMPLING_CYCLES_S)
            raise ValueError(f"sampling cycle {cycle_s * 1e6:g} µs not available: choose {allowed}")
        value = f"{matches[0]:+07d}"
        self._expect_no_fields(self.commands.write_sampling_cycle.format(value=value))

    def sampling_cycle_s(self) -> float:
        """Read the sampling cycle; needs settings mode."""
        fields = self.query(self.commands.read_sampling_cycle)
        if len(fields) != 1:
            raise KeyenceProtocolError(f"{self.name}: sampling cycle reply {fields!r}")
        try:
            index = float(fields[0])
        except ValueError:
            raise KeyenceProtocolError(
                f"{self.name}: sampling cycle {fields[0]!r} is not a number"
            ) from None
        if not (index.is_integer() and 0 <= index < len(SAMPLING_CYCLES_S)):
            raise KeyenceProtocolError(
                f"{self.name}: sampling cycle code {fields[0]!r} is not one of 0..5"
            )
        return SAMPLING_CYCLES_S[int(index)]

    def _expect_no_fields(self, command: str) -> None:
        fields = self.query(command)
        if fields:
            raise KeyenceProtocolError(
                f"{self.name}: unexpected values {fields!r} in the reply to {command!r}"
            )


def _check_output(output: int) -> None:
    if output not in (1, 2):
        raise ValueError(f"LK-G3001 output {output!r}: choose 1 (OUT1) or 2 (OUT2)")


def _is_timeout(exc: BaseException) -> bool:
    """A pyvisa timeout (VI_ERROR_TMO), or a transport's own TimeoutError."""
    if isinstance(exc, TimeoutError):
        return True
    try:
        from pyvisa.constants import StatusCode
        from pyvisa.errors import VisaIOError
    except ImportError:  # pragma: no cover - pyvisa missing: a fake transport
        return False
    return isinstance(exc, VisaIOError) and exc.error_code == StatusCode.error_timeout
