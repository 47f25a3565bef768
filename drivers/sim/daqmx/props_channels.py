"""Channel properties of the virtual PXIe-6361: AI and AO voltage, DI and DO lines."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from nidaqmx.constants import (
    ActiveOrInactiveEdgeSelection,
    Coupling,
    DataJustification,
    DataTransferActiveTransferMode,
    DigitalDriveType,
    InputDataTransferCondition,
    Level,
    OutputDataTransferCondition,
    ResolutionType,
    TerminalConfiguration,
    UsageTypeAI,
    UsageTypeAO,
    VoltageUnits,
)

from labrig.drivers.sim.daqmx.channels import AnalogChannel, DigitalChannel, flatten
from labrig.drivers.sim.daqmx.counters import SETTINGS as COUNTER_SETTINGS
from labrig.drivers.sim.daqmx.errors import bad_value, unsupported
from labrig.drivers.sim.daqmx.property_model import (
    NO_GLITCH,
    TRANSFER,
    Getter,
    Prop,
    Setter,
    Table,
    Target,
    computed,
    const,
    kept,
    one_of,
    register,
)

PROPS: Table = {}


# Channels --------------------------------------------------------------------------------------
def _names_of(t: Target) -> str:
    return flatten([c.name for c in t.channels])


register(
    PROPS,
    "Channel",
    chan_type=computed(lambda t: t.ch.chan_type),
    physical_channel=computed(lambda t: flatten([c.physical for c in t.channels])),
    description=kept("Channel", "description", "", "a label for the user"),
    is_global=const(False),
    _all_channels_name=computed(_names_of),
)


def _analog(fn: Callable[[AnalogChannel], Any]) -> Getter:
    return lambda t: fn(t.ch)  # type: ignore[arg-type]


def _set_limits(lo: float | None, hi: float | None, output: bool) -> Setter:
    """ai_min/ai_max/ao_min/ao_max: new limits; the range follows (widened to the card's)."""

    def set_(t: Target, value: Any) -> None:
        t.t.require_not_running("Changing channel limits")
        spec = t.device.spec
        for ch in t.channels:
            assert isinstance(ch, AnalogChannel)
            new_lo = float(value) if lo is not None else ch.requested_min_V
            new_hi = float(value) if hi is not None else ch.requested_max_V
            rng = (spec.ao_range_for if output else spec.ai_range_for)(new_lo, new_hi)
            if rng is None or not new_lo < new_hi:
                top = max(spec.ao_ranges_V if output else spec.ai_ranges_V)
                raise bad_value(
                    f"DAQmx_{'AO' if output else 'AI'}_{'Min' if lo is not None else 'Max'}",
                    value,
                    f"Maximum Value: {top:g}\n\nMinimum Value: {-top:g} (and min < max)",
                    t.t.name,
                )
            ch.requested_min_V, ch.requested_max_V, ch.range_V = new_lo, new_hi, rng
        t.t.changed()

    return set_


def _set_range(low: bool, output: bool) -> Setter:
    """ai_rng_high/low, ao_dac_rng_high/low: pick the card range holding the value."""

    def set_(t: Target, value: Any) -> None:
        t.t.require_not_running("Changing the range")
        spec = t.device.spec
        ranges = spec.ao_ranges_V if output else spec.ai_ranges_V
        v = abs(float(value))
        fits = [r for r in sorted(ranges) if r >= v * (1 - 1e-9)]
        if not fits or (low and float(value) > 0) or (not low and float(value) < 0):
            raise bad_value("range", value, f"the card's ranges: ±{', ±'.join(map(str, ranges))} V")
        for ch in t.channels:
            assert isinstance(ch, AnalogChannel)
            ch.range_V = fits[0]
            ch.requested_min_V = max(ch.requested_min_V, -fits[0])
            ch.requested_max_V = min(ch.requested_max_V, fits[0])
        t.t.changed()

    return set_


def _set_terminal(t: Target, value: Any) -> None:
    t.t.require_not_running("Changing the terminal configuration")
    for ch in t.channels:
        assert isinstance(ch, AnalogChannel)
        probe = [(ch.pin, ch.loopback_ao, ch.physical)]
        ch.terminal = t.device._terminal(t.t, "ai", int(value), probe)
    t.t.changed()


def _dev_scaling(ch: AnalogChannel) -> list[float]:
    """Polynomial from 16-bit codes to volts: V = code · range / 32768."""
    return [0.0, ch.range_V / 32768.0, 0.0, 0.0]


def _units_limit(c: AnalogChannel, top: int) -> float:
    """ai_min/ai_max: the widened voltage range, or a sensor channel's limits in its units."""
    if c.sensor is not None:
        return c.sensor.max_units if top else c.sensor.min_units
    if c.scaled_limits is not None:
        return c.scaled_limits[top]
    return c.max_V if top else c.min_V


#: Settings of the other AI measurement types (sensors.py), readable by nidaqmx name.
SENSOR_SETTINGS = (
    "ai_current_units",
    "ai_current_shunt_loc",
    "ai_current_shunt_resistance",
    "ai_resistance_units",
    "ai_resistance_cfg",
    "ai_excit_src",
    "ai_excit_val",
    "ai_excit_voltage_or_current",
    "ai_excit_use_for_scaling",
    "ai_bridge_cfg",
    "ai_temp_units",
    "ai_rtd_type",
    "ai_rtd_r0",
    "ai_rtd_a",
    "ai_rtd_b",
    "ai_rtd_c",
    "ai_thrmstr_a",
    "ai_thrmstr_b",
    "ai_thrmstr_c",
    "ai_thrmstr_r1",
)


def _sensor_prop(name: str) -> Prop:
    """A measurement type's setting: read, set (it changes the scaling: sensors.py) and
    reset to the value the channel was made with."""

    def sensors(t: Target) -> list[Any]:
        out = []
        for ch in t.channels:
            sensor = getattr(ch, "sensor", None)
            if sensor is None or sensor.settings.get(name) is None:
                raise unsupported(f"{name} (not a setting of this channel's measurement type)")
            out.append(sensor)
        return out

    def get(t: Target) -> Any:
        ch = t.ch
        sensor = getattr(ch, "sensor", None)
        if name == "ai_excit_use_for_scaling" and (sensor is None or name not in sensor.settings):
            return False
        return sensors(t)[0].settings[name]

    def set_(t: Target, value: Any) -> None:
        t.t.require_not_running(f"Setting {name}")
        for sensor in sensors(t):
            kind = type(sensor.settings[name])
            sensor.settings[name] = kind(value)

    def reset(t: Target) -> None:
        for sensor in sensors(t):
            sensor.settings[name] = sensor.made_with[name]

    return Prop(get=get, set=set_, reset=reset)


_ONLY_VOLTS = one_of([VoltageUnits.VOLTS.value], "DAQmx_AI_Voltage_Units")
register(
    PROPS,
    "AIChannel",
    ai_max=Prop(_analog(lambda c: _units_limit(c, 1)), _set_limits(None, 1.0, False)),
    ai_min=Prop(_analog(lambda c: _units_limit(c, 0)), _set_limits(1.0, None, False)),
    ai_rng_high=Prop(_analog(lambda c: c.range_V), _set_range(False, False)),
    ai_rng_low=Prop(_analog(lambda c: -c.range_V), _set_range(True, False)),
    ai_term_cfg=Prop(_analog(lambda c: c.terminal), _set_terminal),
    ai_meas_type=computed(
        _analog(lambda c: c.sensor.meas_type if c.sensor else UsageTypeAI.VOLTAGE.value)
    ),
    ai_voltage_units=kept(
        "AIChannel", "ai_voltage_units", VoltageUnits.VOLTS.value, "", _ONLY_VOLTS
    ),
    ai_raw_samp_size=const(16),
    ai_raw_samp_justification=const(DataJustification.RIGHT.value),
    ai_resolution=const(16.0),
    ai_resolution_units=kept(
        "AIChannel",
        "ai_resolution_units",
        ResolutionType.BITS.value,
        "",
        one_of([ResolutionType.BITS.value], "DAQmx_AI_ResolutionUnits"),
    ),
    ai_dev_scaling_coeff=computed(_analog(_dev_scaling)),
    ai_coupling=kept(
        "AIChannel", "ai_coupling", Coupling.DC.value, "", one_of([Coupling.DC.value], "coupling")
    ),
    ai_custom_scale=computed(_analog(lambda c: c.custom_scale.name if c.custom_scale else "")),
    ai_data_xfer_mech=kept(
        "AIChannel",
        "ai_data_xfer_mech",
        DataTransferActiveTransferMode.DMA.value,
        TRANSFER,
        one_of([m.value for m in DataTransferActiveTransferMode], "ai_data_xfer_mech"),
    ),
    ai_data_xfer_req_cond=kept(
        "AIChannel",
        "ai_data_xfer_req_cond",
        InputDataTransferCondition.ON_BOARD_MEMORY_NOT_EMPTY.value,
        TRANSFER,
    ),
    ai_dither_enable=kept(
        "AIChannel",
        "ai_dither_enable",
        False,
        "the card's noise is already in the simulated signal",
    ),
    ai_lowpass_enable=const(False),
    **{name: _sensor_prop(name) for name in SENSOR_SETTINGS},
)


def _counter_prop(name: str) -> Prop:
    """A counter channel's setting (counters.py): read, set, reset to its creation value."""

    def get(t: Target) -> Any:
        settings = t.ch.settings  # type: ignore[attr-defined]
        if name not in settings:
            raise unsupported(f"{name} (not a setting of this counter channel's type)")
        return settings[name]

    def set_(t: Target, value: Any) -> None:
        t.t.require_not_running(f"Setting {name}")
        routed = name.endswith(("_term", "_src")) and "dig_fltr" not in name
        if routed and value and str(value).lower() != "onboardclock":
            value = t.device.terminals.qualify(str(value), t.t.name)
        for ch in t.channels:
            old = ch.settings.get(name)  # type: ignore[attr-defined]
            ch.settings[name] = type(old)(value) if old is not None else value  # type: ignore[attr-defined]

    def reset(t: Target) -> None:
        for ch in t.channels:
            made = ch.props.get("made_with", {})
            if name in made:
                ch.settings[name] = made[name]  # type: ignore[attr-defined]

    return Prop(get=get, set=set_, reset=reset)


register(
    PROPS,
    "CIChannel",
    ci_meas_type=computed(lambda t: t.ch.type_value),  # type: ignore[attr-defined]
    # the in-session scale named at creation ("" none); read only here
    ci_custom_scale=computed(lambda t: t.ch.settings.get("ci_custom_scale", "")),  # type: ignore[attr-defined]
    **{n: _counter_prop(n) for n in COUNTER_SETTINGS["CIChannel"]},
)
register(
    PROPS,
    "COChannel",
    co_output_type=computed(lambda t: t.ch.type_value),  # type: ignore[attr-defined]
    **{n: _counter_prop(n) for n in COUNTER_SETTINGS["COChannel"]},
)

_AO_RANGE = "the DAC range follows from ao_min/ao_max"
register(
    PROPS,
    "AOChannel",
    ao_max=Prop(_analog(lambda c: c.requested_max_V), _set_limits(None, 1.0, True)),
    ao_min=Prop(_analog(lambda c: c.requested_min_V), _set_limits(1.0, None, True)),
    ao_dac_rng_high=Prop(_analog(lambda c: c.range_V), _set_range(False, True)),
    ao_dac_rng_low=Prop(_analog(lambda c: -c.range_V), _set_range(True, True)),
    ao_output_type=const(UsageTypeAO.VOLTAGE.value),
    ao_voltage_units=kept(
        "AOChannel",
        "ao_voltage_units",
        VoltageUnits.VOLTS.value,
        "",
        one_of([VoltageUnits.VOLTS.value], "units"),
    ),
    ao_term_cfg=const(TerminalConfiguration.RSE.value),
    ao_resolution=const(16.0),
    ao_resolution_units=kept(
        "AOChannel",
        "ao_resolution_units",
        ResolutionType.BITS.value,
        "",
        one_of([ResolutionType.BITS.value], "DAQmx_AO_ResolutionUnits"),
    ),
    ao_dac_ref_val=computed(_analog(lambda c: c.range_V)),
    ao_custom_scale=const(""),
    ao_data_xfer_mech=kept(
        "AOChannel",
        "ao_data_xfer_mech",
        DataTransferActiveTransferMode.DMA.value,
        TRANSFER,
        one_of([m.value for m in DataTransferActiveTransferMode], "ao_data_xfer_mech"),
    ),
    ao_data_xfer_req_cond=kept(
        "AOChannel",
        "ao_data_xfer_req_cond",
        OutputDataTransferCondition.ON_BOARD_MEMORY_LESS_THAN_FULL.value,
        TRANSFER,
    ),
    ao_use_only_on_brd_mem=kept("AOChannel", "ao_use_only_on_brd_mem", False, TRANSFER),
)


def _digital(fn: Callable[[DigitalChannel], Any]) -> Getter:
    return lambda t: fn(t.ch)  # type: ignore[arg-type]


def _set_tristate(t: Target, value: Any) -> None:
    for ch in t.channels:
        assert isinstance(ch, DigitalChannel)
        ch.tristate = bool(value)


register(
    PROPS,
    "DIChannel",
    di_num_lines=computed(_digital(lambda c: len(c.lines))),
    di_tristate=Prop(_digital(lambda c: c.tristate), _set_tristate),
    di_invert_lines=kept("DIChannel", "di_invert_lines", False, "applied to the lines read"),
    di_dig_fltr_enable=kept("DIChannel", "di_dig_fltr_enable", False, NO_GLITCH),
    di_dig_fltr_min_pulse_width=kept("DIChannel", "di_dig_fltr_min_pulse_width", 0.0, NO_GLITCH),
    di_dig_fltr_enable_bus_mode=kept("DIChannel", "di_dig_fltr_enable_bus_mode", False, NO_GLITCH),
    di_dig_sync_enable=kept("DIChannel", "di_dig_sync_enable", False, NO_GLITCH),
    di_data_xfer_mech=kept(
        "DIChannel", "di_data_xfer_mech", DataTransferActiveTransferMode.DMA.value, TRANSFER
    ),
    di_data_xfer_req_cond=kept(
        "DIChannel",
        "di_data_xfer_req_cond",
        InputDataTransferCondition.ON_BOARD_MEMORY_NOT_EMPTY.value,
        TRANSFER,
    ),
    di_acquire_on=kept(
        "DIChannel",
        "di_acquire_on",
        ActiveOrInactiveEdgeSelection.ACTIVE.value,
        "lines are sampled at the clock edge either way",
    ),
)
register(
    PROPS,
    "DOChannel",
    do_num_lines=computed(_digital(lambda c: len(c.lines))),
    do_tristate=Prop(_digital(lambda c: c.tristate), _set_tristate),
    do_invert_lines=kept("DOChannel", "do_invert_lines", False, "applied to the lines written"),
    do_output_drive_type=kept(
        "DOChannel",
        "do_output_drive_type",
        DigitalDriveType.ACTIVE_DRIVE.value,
        "the virtual lines have no electrical load",
        one_of([DigitalDriveType.ACTIVE_DRIVE.value], "drive type"),
    ),
    do_line_states_start_state=kept(
        "DOChannel",
        "do_line_states_start_state",
        Level.NO_CHANGE.value,
        "the virtual card leaves the lines as they are between tasks",
        one_of([Level.NO_CHANGE.value], "DAQmx_DO_LineStates_StartState"),
    ),
    do_line_states_done_state=kept(
        "DOChannel",
        "do_line_states_done_state",
        Level.NO_CHANGE.value,
        "the virtual card leaves the lines as they are between tasks",
        one_of([Level.NO_CHANGE.value], "DAQmx_DO_LineStates_DoneState"),
    ),
    do_line_states_paused_state=kept(
        "DOChannel",
        "do_line_states_paused_state",
        Level.NO_CHANGE.value,
        "the virtual card leaves the lines as they are between tasks",
        one_of([Level.NO_CHANGE.value], "DAQmx_DO_LineStates_PausedState"),
    ),
    do_data_xfer_mech=kept(
        "DOChannel", "do_data_xfer_mech", DataTransferActiveTransferMode.DMA.value, TRANSFER
    ),
    do_data_xfer_req_cond=kept(
        "DOChannel",
        "do_data_xfer_req_cond",
        OutputDataTransferCondition.ON_BOARD_MEMORY_LESS_THAN_FULL.value,
        TRANSFER,
    ),
    do_generate_on=kept(
        "DOChannel",
        "do_generate_on",
        ActiveOrInactiveEdgeSelection.ACTIVE.value,
        "lines change at the clock edge either way",
    ),
    do_use_only_on_brd_mem=kept("DOChannel", "do_use_only_on_brd_mem", False, TRANSFER),
)
