"""In-stream (read) and out-stream (write) properties of the virtual PXIe-6361."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from nidaqmx.constants import (
    OverwriteMode,
    ReadRelativeTo,
    RegenerationMode,
    WaitMode,
    WriteRelativeTo,
)

from labrig.drivers.sim.daqmx.channels import flatten
from labrig.drivers.sim.daqmx.errors import bad_value, unsupported
from labrig.drivers.sim.daqmx.property_model import (
    WAIT,
    Prop,
    Setter,
    Table,
    Target,
    at_least,
    computed,
    const,
    kept,
    one_of,
    register,
)

PROPS: Table = {}


# Streams ---------------------------------------------------------------------------------------
def _input(t: Target) -> None:
    if not (t.t.is_input or t.t.kind == "ci"):
        raise unsupported("in_stream properties need an input task", t.t.name)


def _output(t: Target) -> None:
    if t.t.is_input or t.t.kind == "ci" or not t.t.channels:
        raise unsupported("out_stream properties need an output task", t.t.name)


def _guarded(check: Callable[[Target], None], prop: Prop) -> Prop:
    return Prop(
        get=lambda t: (check(t), prop.get(t))[1],
        set=(lambda t, v: (check(t), prop.set(t, v))[1]) if prop.set else None,  # type: ignore[misc]
        reset=(lambda t: (check(t), prop.reset(t))[1]) if prop.reset else None,  # type: ignore[misc]
        while_running=prop.while_running,
    )


def _channels_to_read(t: Target) -> str:
    names = t.t.read_props.get("channels_to_read")
    return names if names else flatten([c.name for c in t.t.channels])


def _set_channels_to_read(t: Target, value: Any) -> None:
    chans = t.device.channels(t.t, str(value))
    t.t.read_props["channels_to_read"] = flatten([c.name for c in chans])


def _raw_width(t: Target) -> int:
    return 2 if t.t.kind in ("ai", "ao") else 4


def _set_buffer(attr: str) -> Setter:
    def set_(t: Target, value: Any) -> None:
        t.t.require_not_running("Changing the buffer size")
        size = int(value)
        if size < 0:
            raise bad_value(attr, value, "Minimum Value: 0", t.t.name)
        setattr(t.t, attr, size)
        if attr == "output_buffer":
            t.t.buf, t.t.written = None, 0
        t.t.changed()

    return set_


def _reset_buffer(attr: str) -> Callable[[Target], None]:
    def reset(t: Target) -> None:
        setattr(t.t, attr, None)
        if attr == "output_buffer":
            t.t.buf, t.t.written = None, 0

    return reset


def _output_buffer(t: Target) -> int:
    task = t.t
    if task.output_buffer is not None:
        return task.output_buffer
    return task.buf.shape[1] if task.buf is not None else 0


def _space(t: Target) -> int:
    task = t.t
    cap = _output_buffer(t)
    return max(0, cap - (task.written - task.generated))


_REL = [r.value for r in ReadRelativeTo]
register(
    PROPS,
    "InStream",
    **{
        name: _guarded(_input, prop)
        for name, prop in dict(
            channels_to_read=Prop(
                _channels_to_read,
                _set_channels_to_read,
                lambda t: t.t.read_props.pop("channels_to_read", None),
                while_running=True,
            ),
            auto_start=kept("InStream", "auto_start", True, "", lambda v: bool(v)),
            avail_samp_per_chan=computed(
                lambda t: (
                    max(0, t.t.acquired - t.device.read_start(t.t))
                    if t.t.running and t.t.hw_timed
                    else 0
                )
            ),
            curr_read_pos=computed(lambda t: t.t.read_pos),
            total_samp_per_chan_acquired=computed(lambda t: t.t.acquired - t.t.first_sample),
            num_chans=computed(lambda t: len(t.t.channels)),
            offset=kept("InStream", "offset", 0, "", lambda v: int(v), while_running=True),
            relative_to=kept(
                "InStream",
                "relative_to",
                ReadRelativeTo.CURRENT_READ_POSITION.value,
                "",
                one_of(_REL, "DAQmx_Read_RelativeTo"),
                while_running=True,
            ),
            overwrite=kept(
                "InStream",
                "overwrite",
                OverwriteMode.DO_NOT_OVERWRITE_UNREAD_SAMPLES.value,
                "",
                one_of([m.value for m in OverwriteMode], "DAQmx_Read_OverWrite"),
            ),
            read_all_avail_samp=kept(
                "InStream", "read_all_avail_samp", False, "", lambda v: bool(v), while_running=True
            ),
            sleep_time=kept(
                "InStream",
                "sleep_time",
                0.001,
                "the poll interval of waiting reads",
                at_least(0.0, "DAQmx_Read_SleepTime"),
                while_running=True,
            ),
            wait_mode=kept(
                "InStream",
                "wait_mode",
                WaitMode.WAIT_FOR_INTERRUPT.value,
                WAIT,
                one_of([m.value for m in WaitMode], "DAQmx_Read_WaitMode"),
                while_running=True,
            ),
            input_onbrd_buf_size=computed(lambda t: 2047 if t.t.kind == "ai" else 255),
            raw_data_width=computed(_raw_width),
            di_num_booleans_per_chan=computed(
                lambda t: max((len(c.lines) for c in t.t.digital), default=0)
            ),
            overloaded_chans_exist=const(False),
            open_chans_exist=const(False),
            common_mode_range_error_chans_exist=const(False),
        ).items()
    },
)
register(
    PROPS,
    "OutStream",
    **{
        name: _guarded(_output, prop)
        for name, prop in dict(
            regen_mode=kept(
                "OutStream",
                "regen_mode",
                RegenerationMode.ALLOW_REGENERATION.value,
                "",
                one_of([m.value for m in RegenerationMode], "DAQmx_Write_RegenMode"),
            ),
            space_avail=computed(_space),
            curr_write_pos=computed(lambda t: t.t.written),
            total_samp_per_chan_generated=computed(lambda t: t.t.generated),
            num_chans=computed(lambda t: len(t.t.channels)),
            offset=kept("OutStream", "offset", 0, "", lambda v: int(v)),
            relative_to=kept(
                "OutStream",
                "relative_to",
                WriteRelativeTo.CURRENT_WRITE_POSITION.value,
                "",
                one_of([w.value for w in WriteRelativeTo], "DAQmx_Write_RelativeTo"),
            ),
            sleep_time=kept(
                "OutStream",
                "sleep_time",
                0.001,
                "the poll interval of waiting writes",
                at_least(0.0, "DAQmx_Write_SleepTime"),
                while_running=True,
            ),
            wait_mode=kept(
                "OutStream",
                "wait_mode",
                WaitMode.YIELD.value,
                WAIT,
                one_of([m.value for m in WaitMode], "DAQmx_Write_WaitMode"),
                while_running=True,
            ),
            output_buf_size=Prop(
                _output_buffer, _set_buffer("output_buffer"), _reset_buffer("output_buffer")
            ),
            output_onbrd_buf_size=computed(lambda t: 8191 if t.t.kind == "ao" else 2047),
            raw_data_width=computed(_raw_width),
            do_num_booleans_per_chan=computed(
                lambda t: max((len(c.lines) for c in t.t.digital), default=0)
            ),
        ).items()
    },
)
PROPS[("InStream", "input_buf_size")] = _guarded(
    _input,
    Prop(
        lambda t: t.device.input_buffer_size(t.t),
        _set_buffer("input_buffer"),
        _reset_buffer("input_buffer"),
    ),
)
