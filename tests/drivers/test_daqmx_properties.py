"""The property table: DAQmx's IDs and types as nidaqmx itself uses them.

The oracle is nidaqmx at run time, not the table's own parser: each nidaqmx property object
is given a recording interpreter, each getter is called, and the interpreter method and ID
the client would send must be the ones `attribute_table()` read from the source.
"""

from __future__ import annotations

import contextlib
from typing import Any

import pytest
from nidaqmx.system.device import Device
from nidaqmx.task import InStream, OutStream
from nidaqmx.task._timing import Timing
from nidaqmx.task.channels import AIChannel, AOChannel, DIChannel, DOChannel
from nidaqmx.task.triggering import ReferenceTrigger, StartTrigger

from labrig.drivers.sim.daqmx.nidaqmx_attributes import attribute_table, by_name
from labrig.drivers.sim.daqmx.properties import TABLE, kept_reasons


class _Sent(Exception):
    pass


class _Recorder:
    """Stands in for nidaqmx's interpreter: records the first call and stops the getter."""

    def __init__(self) -> None:
        self.calls: list[tuple[str, int]] = []

    def __getattr__(self, method: str) -> Any:
        def call(*args: Any) -> Any:
            ids = [a for a in args if isinstance(a, int) and not isinstance(a, bool)]
            self.calls.append((method, ids[0] if ids else -1))
            raise _Sent

        return call


class _Task:
    """What a stream needs of its task: a handle, and the name a string getter sizes for."""

    _handle = object()
    name = "task"


def _instance(cls: type, recorder: _Recorder) -> Any:
    obj = object.__new__(cls)
    fields = {
        "_handle": _Task._handle,
        "_name": "Dev1/ai0",
        "_interpreter": recorder,
        "_active_devs": None,
        "_task": _Task(),
    }
    for attr, value in fields.items():
        with contextlib.suppress(AttributeError):
            object.__setattr__(obj, attr, value)
    return obj


CLASSES = [AIChannel, AOChannel, DIChannel, DOChannel, Timing, StartTrigger, ReferenceTrigger,
           InStream, OutStream, Device]  # fmt: skip


@pytest.mark.parametrize("cls", CLASSES, ids=lambda c: c.__name__)
def test_table_ids_are_the_ones_nidaqmx_sends(cls: type) -> None:
    specs = [s for s in by_name().values() if s.owner == cls.__name__]
    assert len(specs) > 10, cls
    checked = 0
    for spec in specs:
        recorder = _Recorder()
        obj = _instance(cls, recorder)
        try:
            getattr(obj, spec.name)
        except _Sent:
            pass
        except Exception:  # a getter that needs more context than a recorder gives
            continue
        method, attr = recorder.calls[0]
        if "_attribute" not in method:
            continue  # the getter asks something else first (a buffer size)
        group = "timing_ex" if "timing_attribute_ex" in method else spec.group
        assert method.startswith(f"get_{group}_attribute"), (spec, method)
        assert method.endswith(spec.value_type) or spec.value_type == "string", (spec, method)
        assert attr == spec.attr_id, (spec, hex(attr))
        checked += 1
    assert checked >= 0.6 * len(specs)  # the rest size a string buffer first


def test_the_ids_the_issue_names_are_daqmxs() -> None:
    """The old server answered 0x1199/0x119A, 0x1915/0x1916 and 0x1119 for these."""
    assert by_name()[("AIChannel", "ai_rng_high")].attr_id == 0x1815
    assert by_name()[("AIChannel", "ai_rng_low")].attr_id == 0x1816
    assert by_name()[("AOChannel", "ao_dac_rng_high")].attr_id == 0x182E
    assert by_name()[("AOChannel", "ao_dac_rng_low")].attr_id == 0x182D
    assert by_name()[("AOChannel", "ao_voltage_units")].attr_id == 0x1184
    assert attribute_table()[("read", 0x1823)][0].name == "channels_to_read"


def test_every_emulated_property_is_one_nidaqmx_defines() -> None:
    known = set(by_name())
    unknown = [key for key in TABLE if key not in known]
    assert unknown == []


def test_every_kept_property_says_why_it_changes_nothing_simulated() -> None:
    reasons = kept_reasons()
    assert reasons and all(len(r) > 10 for r in reasons.values())
