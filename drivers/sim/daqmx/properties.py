"""The property table: every DAQmx property the virtual PXIe-6361 answers, by nidaqmx name.

IDs and value types come from nidaqmx itself (nidaqmx_attributes.py); this module says what
each property *means* on the virtual card, keyed by nidaqmx's (class, property) name:

- card facts (`const`): product type, channel lists, ranges, rates — the data sheet;
- bound properties: read and change the model the engine runs on (timing, triggers,
  ranges, buffers, read position, regeneration, line states);
- kept properties (`kept`): settings a PXIe-6361 has that change nothing the virtual card
  simulates — digital filters on lines that never glitch, data-transfer mechanisms, the
  read wait mode — kept and returned so that a program configuring them runs, each listed
  with that reason in docs/virtual-device.md.

Anything else answers DAQmx's -200452 ("not supported by the device"), naming the property:
nothing is accepted silently. TDMS logging is refused on purpose: it would make the server
write files where a remote client says.
"""

from __future__ import annotations

from typing import Any

from labrig.drivers.sim.daqmx import props_channels, props_device, props_streams, props_timing
from labrig.drivers.sim.daqmx.errors import DaqmxError, E, unsupported
from labrig.drivers.sim.daqmx.nidaqmx_attributes import AttributeSpec, attribute_table
from labrig.drivers.sim.daqmx.property_model import DRIVER_VERSION, Prop, Target

#: Every property the virtual card answers: (nidaqmx class, nidaqmx property name) → binding.
TABLE: dict[tuple[str, str], Prop] = {
    **props_device.PROPS,
    **props_channels.PROPS,
    **props_timing.PROPS,
    **props_streams.PROPS,
}

# -- dispatch --------------------------------------------------------------------------------------
_CHANNEL_OWNERS = {
    "ai": ("AIChannel", "Channel"),
    "ao": ("AOChannel", "Channel"),
    "di": ("DIChannel", "Channel"),
    "do": ("DOChannel", "Channel"),
    "ci": ("CIChannel", "Channel"),
    "co": ("COChannel", "Channel"),
}


def resolve(group: str, attr: int, target: Target) -> tuple[AttributeSpec, Prop]:
    """The nidaqmx spec and our binding of property `attr` in `group` for `target`."""
    specs = attribute_table().get((group, attr), [])
    if not specs:
        raise unsupported(f"0x{attr:X} (no such {group} property in nidaqmx)")
    if group == "chan" and target.channels:
        owners = _CHANNEL_OWNERS.get(target.channels[0].kind, ())
        fitting = [s for s in specs if s.owner in owners]
        if not fitting:
            raise unsupported(
                f"{specs[0].label} does not apply to {target.channels[0].kind.upper()} channels",
                target.t.name,
            )
        specs = fitting
    for spec in specs:
        prop = TABLE.get((spec.owner, spec.name))
        if prop is not None:
            return spec, prop
    task = target.task.name if target.task is not None else ""
    if group in ("device", "physical_chan", "cal_info", "system_info"):
        raise DaqmxError(
            E.ATTR_NOT_SUPPORTED,
            f"Property: {specs[0].label} is not supported by the virtual "
            f"{target.device.spec.product_type}",
        )
    if specs[0].name.startswith("logging_"):
        raise unsupported(
            f"{specs[0].label}: TDMS logging is refused (it would write files on the server)",
            task,
        )
    raise unsupported(
        f"{specs[0].label} is not emulated by the virtual {target.device.spec.product_type}", task
    )


def get(group: str, attr: int, target: Target) -> tuple[AttributeSpec, Any]:
    spec, prop = resolve(group, attr, target)
    return spec, prop.get(target)


def set_(group: str, attr: int, target: Target, value: Any) -> None:
    spec, prop = resolve(group, attr, target)
    if prop.set is None:
        raise DaqmxError(
            E.ATTRIBUTE_NOT_SETTABLE_WHEN_TASK_IS_RUNNING if False else E.ATTR_NOT_SUPPORTED,
            f"Property: {spec.label} is read-only",
        )
    task = target.task
    if task is not None and task.running and not prop.while_running:
        raise DaqmxError(
            E.ATTRIBUTE_NOT_SETTABLE_WHEN_TASK_IS_RUNNING, f"Property: {spec.label}", task=task.name
        )
    prop.set(target, value)


def reset(group: str, attr: int, target: Target) -> None:
    spec, prop = resolve(group, attr, target)
    if prop.reset is None:
        raise DaqmxError(E.ATTR_NOT_SUPPORTED, f"Property: {spec.label} cannot be reset")
    task = target.task
    if task is not None and task.running and not prop.while_running:
        raise DaqmxError(
            E.ATTRIBUTE_NOT_SETTABLE_WHEN_TASK_IS_RUNNING, f"Property: {spec.label}", task=task.name
        )
    prop.reset(target)


def kept_reasons() -> dict[str, str]:
    """Every kept property with the reason it changes nothing simulated (for the docs)."""
    return {f"{o}.{n}": p.reason for (o, n), p in sorted(TABLE.items()) if p.reason}


__all__ = [
    "DRIVER_VERSION",
    "TABLE",
    "Prop",
    "Target",
    "get",
    "kept_reasons",
    "reset",
    "resolve",
    "set_",
]
