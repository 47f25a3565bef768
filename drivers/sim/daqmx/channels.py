"""Virtual channels of a task: AI and AO voltage, DI and DO lines, and their names.

DAQmx's channel-name syntax is the package's own: ranges ("PXI1Slot2/ai0:2") and lists are
expanded and compressed with `nidaqmx.utils.unflatten_channel_string` /
`flatten_channel_string`. A channel created for several physical channels with one name
"MyChannel" becomes MyChannel0, MyChannel1, …; a digital channel of several lines without a
name is called after its first line plus "..." (as DAQmx and nidaqmx do).

Ranges: DAQmx widens the requested min/max to the smallest range of the card that holds
them (±2.5 V → the ±5 V range); `ai_min`/`ai_max` report the widened values, the requested
ones are kept for the device's simulated signal.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from typing import Any

from nidaqmx.constants import ChannelType, LineGrouping, TerminalConfiguration
from nidaqmx.utils import flatten_channel_string, unflatten_channel_string

from labrig.drivers.sim.daqmx.card import CardSpec
from labrig.drivers.sim.daqmx.errors import DaqmxError, E, bad_value

#: Internal channels of X Series cards that read an AO pin back (`_ao0_vs_aognd`).
_INTERNAL_AO = re.compile(r"_ao(\d+)_vs_aognd", re.IGNORECASE)
#: The X Series internal channel of the board's temperature sensor (no pin: pin -1).
BOARD_TEMP = "_boardTempSensor_vs_aignd"


@dataclass
class Channel:
    """One virtual channel; `props` holds property values a client set (by nidaqmx name)."""

    name: str
    physical: str
    props: dict[str, Any] = field(default_factory=dict)

    kind = ""

    @property
    def chan_type(self) -> int:
        return {
            "ai": ChannelType.ANALOG_INPUT,
            "ao": ChannelType.ANALOG_OUTPUT,
            "di": ChannelType.DIGITAL_INPUT,
            "do": ChannelType.DIGITAL_OUTPUT,
        }[self.kind].value


@dataclass
class AnalogChannel(Channel):
    """An AI or AO voltage channel on pin `pin`; `loopback_ao` ≥ 0: reads that AO pin."""

    pin: int = 0
    requested_min_V: float = -10.0
    requested_max_V: float = 10.0
    range_V: float = 10.0
    terminal: int = TerminalConfiguration.DIFF.value
    loopback_ao: int = -1
    is_output: bool = False
    sensor: Any = None  # an AI channel of another measurement type (sensors.Sensor)
    custom_scale: Any = None  # an in-session custom scale (scales.Scale) over the volts
    scaled_limits: tuple[float, float] | None = None  # min/max in the scale's units

    @property
    def kind(self) -> str:  # type: ignore[override]
        return "ao" if self.is_output else "ai"

    @property
    def min_V(self) -> float:
        """The coerced minimum DAQmx reports: the range's bottom (or 0 for 0-based output)."""
        return -self.range_V

    @property
    def max_V(self) -> float:
        return self.range_V


@dataclass
class DigitalChannel(Channel):
    """A DI or DO channel over `lines` (port, line) of the card, least significant first."""

    lines: list[tuple[int, int]] = field(default_factory=list)
    is_output: bool = False
    tristate: bool = True
    #: waveform column order: single lines in order, each whole port most significant first
    columns: list[tuple[int, int]] = field(default_factory=list)

    def __post_init__(self) -> None:
        if not self.columns:
            self.columns = list(self.lines)

    @property
    def kind(self) -> str:  # type: ignore[override]
        return "do" if self.is_output else "di"


def split_device(item: str, device: str) -> str:
    """'PXI1Slot2/ai0' → 'ai0' (the device checked); a name without device is refused."""
    text = item.strip().lstrip("/")
    if "/" not in text:
        raise DaqmxError(
            E.PHYSICAL_CHAN_DOES_NOT_EXIST,
            f"Physical Channel Name: {item}\n\nDevice names a physical channel: {device}/{text}",
        )
    dev, local = text.split("/", 1)
    if dev.lower() != device.lower():
        raise DaqmxError(
            E.INVALID_DEVICE_ID, f"Device Specified: {dev}\n\nSuggested Device(s): {device}"
        )
    return local


def expand(spec: str) -> list[str]:
    """DAQmx list/range syntax → names ('Dev/ai0:2, Dev/ai5' → four names)."""
    try:
        return unflatten_channel_string(spec)
    except Exception as exc:  # nidaqmx raises DaqError(-200498) on bad range syntax
        raise DaqmxError(
            E.INVALID_RANGE_OF_OBJECTS_SYNTAX_IN_STRING, f"Channel Name: {spec} ({exc})"
        ) from None


def flatten(names: list[str]) -> str:
    return flatten_channel_string(names)


def assign_names(assign: str, physical: list[str]) -> list[str]:
    """Virtual names for `physical` from DAQmx's name_to_assign_to_channel rules."""
    names = [n.strip() for n in expand(assign) if n.strip()] if assign.strip() else []
    if not names:
        return list(physical)
    if len(names) == 1 and len(physical) > 1:
        return [f"{names[0]}{i}" for i in range(len(physical))]
    if len(names) != len(physical):
        raise DaqmxError(
            E.INVALID_ATTRIBUTE_VALUE,
            f"Number of virtual channel names ({len(names)}) does not match the number of "
            f"physical channels ({len(physical)}).",
        )
    return names


def analog_pins(spec: str, device: str, card: CardSpec, output: bool) -> list[tuple[int, int, str]]:
    """(pin, loopback_ao, physical name) for each AI/AO physical channel of `spec`."""
    kind = "ao" if output else "ai"
    n_max = card.n_ao if output else card.n_ai
    out = []
    for item in expand(spec):
        local = split_device(item, device)
        m = re.fullmatch(rf"{kind}(\d+)", local, flags=re.IGNORECASE)
        loop = _INTERNAL_AO.fullmatch(local) if not output else None
        if not output and local.lower() == BOARD_TEMP.lower():
            out.append((-1, -1, f"{device}/{BOARD_TEMP}"))
            continue
        if loop is not None and int(loop.group(1)) < card.n_ao:
            out.append((-1, int(loop.group(1)), f"{device}/_ao{int(loop.group(1))}_vs_aognd"))
            continue
        if m is None or int(m.group(1)) >= n_max:
            raise DaqmxError(
                E.PHYSICAL_CHAN_DOES_NOT_EXIST,
                f"Physical Channel Name: {local}\n\nDevice: {device}\n\nThe {card.product_type} "
                f"has {kind}0..{kind}{n_max - 1}",
            )
        out.append((int(m.group(1)), -1, f"{device}/{kind}{int(m.group(1))}"))
    if not out:
        raise DaqmxError(E.PHYSICAL_CHAN_DOES_NOT_EXIST, f"Physical Channel Name: {spec!r}")
    return out


def digital_lines(spec: str, device: str, card: CardSpec) -> list[list[tuple[int, int]]]:
    """Lines per physical item: 'Dev/port1' → all 8 lines of port 1; 'Dev/port0/line3'."""
    groups = []
    for item in expand(spec):
        local = split_device(item, device)
        m = re.fullmatch(r"port(\d+)(?:/line(\d+))?", local, flags=re.IGNORECASE)
        port = int(m.group(1)) if m else -1
        if m is None or port >= len(card.dio_port_lines):
            raise DaqmxError(
                E.PHYSICAL_CHAN_DOES_NOT_EXIST,
                f"Physical Channel Name: {local}\n\nDevice: {device}",
            )
        n_lines = card.dio_port_lines[port]
        if m.group(2) is None:
            groups.append([(port, k) for k in range(n_lines)])
        elif int(m.group(2)) < n_lines:
            groups.append([(port, int(m.group(2)))])
        else:
            raise DaqmxError(
                E.PHYSICAL_CHAN_DOES_NOT_EXIST,
                f"Physical Channel Name: {local}\n\nDevice: {device} (port{port} has "
                f"{n_lines} lines)",
            )
    if not groups:
        raise DaqmxError(E.PHYSICAL_CHAN_DOES_NOT_EXIST, f"Physical Channel Name: {spec!r}")
    return groups


def line_name(device: str, port: int, line: int) -> str:
    return f"{device}/port{port}/line{line}"


def digital_channels(
    spec: str, device: str, card: CardSpec, grouping: int, assign: str, output: bool
) -> list[DigitalChannel]:
    """DAQmx's DI/DO channel creation: one channel per line, or one for all lines."""
    groups = digital_lines(spec, device, card)
    lines = [ln for g in groups for ln in g]
    if len(set(lines)) != len(lines):
        raise DaqmxError(E.CHAN_ALREADY_IN_TASK, f"Physical Channel Name: {spec}")
    if grouping == LineGrouping.CHAN_PER_LINE.value:
        physical = [line_name(device, p, k) for p, k in lines]
        names = assign_names(assign, physical)
        return [
            DigitalChannel(nm, ph, lines=[ln], is_output=output)
            for nm, ph, ln in zip(names, physical, lines, strict=True)
        ]
    if grouping != LineGrouping.CHAN_FOR_ALL_LINES.value:
        raise bad_value("line_grouping", grouping, "one channel per line or for all lines")
    items = expand(spec)
    columns = [ln for g in groups for ln in (reversed(g) if len(g) > 1 else g)]
    if assign.strip():
        name = assign.strip()
    elif (len(items) == 1 and len(lines) == 1) or len(items) == 1:
        name = items[0]
    else:
        name = items[0] + "..."
    return [DigitalChannel(name, flatten(items), lines=lines, is_output=output, columns=columns)]


__all__ = [
    "AnalogChannel",
    "Channel",
    "DigitalChannel",
    "analog_pins",
    "assign_names",
    "digital_channels",
    "digital_lines",
    "expand",
    "flatten",
    "line_name",
    "split_device",
]
