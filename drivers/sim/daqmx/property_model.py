"""The pieces the property table is made of: targets, bindings, and their helpers.

A property call addresses a `Target` (the device, and a task with some of its channels);
a `Prop` binds a getter, a setter and a reset to it. `const`/`computed` are facts, `kept` a
setting kept per task or channel that changes nothing simulated (with its reason), and
`field_prop` a field of the engine's timing or trigger model. The tables are the `props_*`
modules; properties.py merges them and dispatches.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from labrig.drivers.sim.daqmx.channels import Channel
from labrig.drivers.sim.daqmx.errors import DaqmxError, E, bad_value
from labrig.drivers.sim.daqmx.tasks import VirtualTask
from labrig.drivers.sim.daqmx.timing import (
    Trigger,
)

DRIVER_VERSION = (25, 5, 0)


@dataclass
class Target:
    """What a property call addresses: the device and, for task properties, task/channels."""

    device: Any  # VirtualDevice (not imported: device.py imports this module's users)
    task: VirtualTask | None = None
    channels: list[Channel] = field(default_factory=list)
    device_name: str = ""
    physical: str = ""

    @property
    def t(self) -> VirtualTask:
        assert self.task is not None
        return self.task

    @property
    def ch(self) -> Channel:
        return self.channels[0]


Getter = Callable[[Target], Any]
Setter = Callable[[Target, Any], None]


@dataclass(frozen=True)
class Prop:
    get: Getter
    set: Setter | None = None
    reset: Callable[[Target], None] | None = None
    while_running: bool = False  # settable while the task runs
    reason: str = ""  # for kept properties: why the value changes nothing simulated


def const(value: Any) -> Prop:
    return Prop(get=lambda t: value() if callable(value) else value)


def computed(fn: Getter) -> Prop:
    return Prop(get=fn)


# -- kept settings -----------------------------------------------------------------------------
def _store(t: Target, owner: str) -> list[dict[str, Any]]:
    if owner.endswith("Channel"):
        return [c.props for c in t.channels]
    task = t.t
    if owner == "Timing":
        return [task.timing.extra]
    if owner == "StartTrigger":
        return [task.start_trigger.extra]
    if owner == "ReferenceTrigger":
        return [task.ref_trigger.extra]
    if owner == "InStream":
        return [task.read_props]
    if owner == "OutStream":
        return [task.write_props]
    if owner == "ExportSignals":
        return [task.export_props]
    raise KeyError(owner)


def kept(
    owner: str,
    name: str,
    default: Any,
    reason: str,
    check: Callable[[Any], Any] | None = None,
    while_running: bool = False,
) -> Prop:
    """A setting kept per task or channel; `default` may be a function of the target."""

    def get(t: Target) -> Any:
        stores = _store(t, owner)
        if name in stores[0]:
            return stores[0][name]
        return default(t) if callable(default) else default

    def set_(t: Target, value: Any) -> None:
        value = check(value) if check is not None else value
        for s in _store(t, owner):
            s[name] = value

    def reset(t: Target) -> None:
        for s in _store(t, owner):
            s.pop(name, None)

    return Prop(get, set_, reset, while_running=while_running, reason=reason)


def one_of(allowed: list[int], prop: str) -> Callable[[Any], Any]:
    def check(value: Any) -> Any:
        if int(value) not in allowed:
            raise bad_value(prop, value, f"allowed: {allowed}")
        return int(value)

    return check


def at_least(lo: float, prop: str) -> Callable[[Any], Any]:
    def check(value: Any) -> Any:
        if not (math.isfinite(float(value)) and float(value) >= lo):
            raise bad_value(prop, value, f"Minimum Value: {lo:g}")
        return value

    return check


# -- fields of the engine's model ----------------------------------------------------------------
def field_prop(
    obj: Callable[[Target], Any],
    attr: str,
    check: Callable[[Target, Any], Any] | None = None,
    get: Getter | None = None,
    default: Any = None,
    changes: bool = True,
    while_running: bool = False,
) -> Prop:
    """A property bound to `attr` of the object `obj(target)` returns (Timing, Trigger, …)."""
    initial: dict[str, Any] = {}

    def getter(t: Target) -> Any:
        return get(t) if get is not None else getattr(obj(t), attr)

    def setter(t: Target, value: Any) -> None:
        if t.task is not None and t.task.running and not while_running:
            raise DaqmxError(E.ATTRIBUTE_NOT_SETTABLE_WHEN_TASK_IS_RUNNING, attr, task=t.task.name)
        value = check(t, value) if check is not None else value
        setattr(obj(t), attr, value)
        if changes and t.task is not None:
            t.task.changed()

    def reset(t: Target) -> None:
        target = obj(t)
        if default is not None:
            value = default(t) if callable(default) else default
        else:
            value = type(target)().__dict__[attr] if "attr" not in initial else initial[attr]
        setattr(target, attr, value)
        if changes and t.task is not None:
            t.task.changed()

    return Prop(getter, setter, reset, while_running=while_running)


def timing_of(t: Target) -> Any:
    return t.t.timing


def start_trigger_of(t: Target) -> Trigger:
    return t.t.start_trigger


def ref_trigger_of(t: Target) -> Trigger:
    return t.t.ref_trigger


# -- building the table ------------------------------------------------------------------------
Table = dict[tuple[str, str], Prop]

NO_GLITCH = "the virtual card's lines and clocks never glitch, so filtering changes nothing"
TRANSFER = "how samples move between card and host memory; the virtual card has no bus"
WAIT = "how a read waits; the virtual server always sleeps between polls"
ADC_TIMING = "the virtual card converts each sample at its clock edge"


def register(table: Table, owner: str, **props: Prop) -> None:
    """Add `owner`'s properties (by nidaqmx name) to a table."""
    for name, prop in props.items():
        table[(owner, name)] = prop
