"""Counter channels of the virtual PXIe-6361 (ctr0–3): their creation and settings.

What DAQmx's Create CI/CO channel functions make: a channel on one counter with its
measurement (or output) type and the settings the call gives, each readable and settable
by its nidaqmx property name (`CREATE[rpc]` maps the request's fields to them), plus the
terminal and timebase routing every channel has (`ROUTING`, X Series defaults). What the
counters count and generate is counting.py's; what is not emulated (encoders, two-edge
separation, sample-clocked CI) is −200452 naming it.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from typing import Any

from nidaqmx.constants import ChannelType, UsageTypeCI, UsageTypeCO

from labrig.drivers.sim.daqmx.card import CardSpec
from labrig.drivers.sim.daqmx.channels import Channel, expand, split_device
from labrig.drivers.sim.daqmx.errors import DaqmxError, E, unsupported

#: Create RPC → (kind, type property, type, {request field: nidaqmx property}).
CREATE: dict[str, tuple[str, str, int, dict[str, str]]] = {
    "CreateCICountEdgesChan": ("ci", "ci_meas_type", UsageTypeCI.COUNT_EDGES.value, {
        "edge": "ci_count_edges_active_edge", "initial_count": "ci_count_edges_initial_cnt",
        "count_direction": "ci_count_edges_dir"}),
    "CreateCIFreqChan": ("ci", "ci_meas_type", UsageTypeCI.FREQUENCY.value, {
        "min_val": "ci_min", "max_val": "ci_max", "units": "ci_freq_units",
        "edge": "ci_freq_starting_edge", "meas_method": "ci_freq_meas_meth",
        "meas_time": "ci_freq_meas_time", "divisor": "ci_freq_div"}),
    "CreateCIPeriodChan": ("ci", "ci_meas_type", UsageTypeCI.PERIOD.value, {
        "min_val": "ci_min", "max_val": "ci_max", "units": "ci_period_units",
        "edge": "ci_period_starting_edge", "meas_method": "ci_period_meas_meth",
        "meas_time": "ci_period_meas_time", "divisor": "ci_period_div"}),
    "CreateCIDutyCycleChan": ("ci", "ci_meas_type", UsageTypeCI.DUTY_CYCLE.value, {
        "min_freq": "ci_min", "max_freq": "ci_max",
        "edge": "ci_duty_cycle_starting_edge"}),
    "CreateCIPulseWidthChan": ("ci", "ci_meas_type", UsageTypeCI.PULSE_WIDTH_DIGITAL.value, {
        "min_val": "ci_min", "max_val": "ci_max", "units": "ci_pulse_width_units",
        "starting_edge": "ci_pulse_width_starting_edge"}),
    "CreateCISemiPeriodChan": (
        "ci", "ci_meas_type", UsageTypeCI.PULSE_WIDTH_DIGITAL_SEMI_PERIOD.value, {
            "min_val": "ci_min", "max_val": "ci_max", "units": "ci_semi_period_units"}),
    "CreateCITwoEdgeSepChan": (
        "ci", "ci_meas_type", UsageTypeCI.PULSE_WIDTH_DIGITAL_TWO_EDGE_SEPARATION.value, {
            "min_val": "ci_min", "max_val": "ci_max", "units": "ci_two_edge_sep_units",
            "first_edge": "ci_two_edge_sep_first_edge",
            "second_edge": "ci_two_edge_sep_second_edge"}),
    "CreateCIPulseChanFreq": ("ci", "ci_meas_type", UsageTypeCI.PULSE_FREQ.value, {
        "min_val": "ci_min", "max_val": "ci_max", "units": "ci_pulse_freq_units"}),
    "CreateCIPulseChanTime": ("ci", "ci_meas_type", UsageTypeCI.PULSE_TIME.value, {
        "min_val": "ci_min", "max_val": "ci_max", "units": "ci_pulse_time_units"}),
    "CreateCIPulseChanTicks": ("ci", "ci_meas_type", UsageTypeCI.PULSE_TICKS.value, {
        "source_terminal": "ci_ctr_timebase_src", "min_val": "ci_min", "max_val": "ci_max"}),
    "CreateCIAngEncoderChan": ("ci", "ci_meas_type", UsageTypeCI.POSITION_ANGULAR_ENCODER.value, {
        "decoding_type": "ci_encoder_decoding_type", "zidx_enable": "ci_encoder_z_index_enable",
        "zidx_val": "ci_encoder_z_index_val", "zidx_phase": "ci_encoder_z_index_phase",
        "units": "ci_ang_encoder_units", "pulses_per_rev": "ci_ang_encoder_pulses_per_rev",
        "initial_angle": "ci_ang_encoder_initial_angle"}),
    "CreateCILinEncoderChan": ("ci", "ci_meas_type", UsageTypeCI.POSITION_LINEAR_ENCODER.value, {
        "decoding_type": "ci_encoder_decoding_type", "zidx_enable": "ci_encoder_z_index_enable",
        "zidx_val": "ci_encoder_z_index_val", "zidx_phase": "ci_encoder_z_index_phase",
        "units": "ci_lin_encoder_units", "dist_per_pulse": "ci_lin_encoder_dist_per_pulse",
        "initial_pos": "ci_lin_encoder_initial_pos"}),
    "CreateCIAngVelocityChan": ("ci", "ci_meas_type", UsageTypeCI.VELOCITY_ANGULAR_ENCODER.value, {
        "min_val": "ci_min", "max_val": "ci_max",
        "decoding_type": "ci_velocity_encoder_decoding_type",
        "units": "ci_velocity_ang_encoder_units",
        "pulses_per_rev": "ci_velocity_ang_encoder_pulses_per_rev"}),
    "CreateCILinVelocityChan": ("ci", "ci_meas_type", UsageTypeCI.VELOCITY_LINEAR_ENCODER.value, {
        "min_val": "ci_min", "max_val": "ci_max",
        "decoding_type": "ci_velocity_encoder_decoding_type",
        "units": "ci_velocity_lin_encoder_units",
        "dist_per_pulse": "ci_velocity_lin_encoder_dist_per_pulse"}),
    "CreateCOPulseChanFreq": ("co", "co_output_type", UsageTypeCO.PULSE_FREQUENCY.value, {
        "units": "co_pulse_freq_units", "idle_state": "co_pulse_idle_state",
        "initial_delay": "co_pulse_freq_initial_delay", "freq": "co_pulse_freq",
        "duty_cycle": "co_pulse_duty_cyc"}),
    "CreateCOPulseChanTime": ("co", "co_output_type", UsageTypeCO.PULSE_TIME.value, {
        "units": "co_pulse_time_units", "idle_state": "co_pulse_idle_state",
        "initial_delay": "co_pulse_time_initial_delay", "low_time": "co_pulse_low_time",
        "high_time": "co_pulse_high_time"}),
    "CreateCOPulseChanTicks": ("co", "co_output_type", UsageTypeCO.PULSE_TICKS.value, {
        "source_terminal": "co_ctr_timebase_src", "idle_state": "co_pulse_idle_state",
        "initial_delay": "co_pulse_ticks_initial_delay", "low_ticks": "co_pulse_low_ticks",
        "high_ticks": "co_pulse_high_ticks"}),
}  # fmt: skip

#: CI measurement type → the property naming the terminal it measures (counting.py).
TERM_OF_TYPE: dict[int, str] = {
    UsageTypeCI.COUNT_EDGES.value: "ci_count_edges_term",
    UsageTypeCI.FREQUENCY.value: "ci_freq_term",
    UsageTypeCI.PERIOD.value: "ci_period_term",
    UsageTypeCI.DUTY_CYCLE.value: "ci_duty_cycle_term",
    UsageTypeCI.PULSE_WIDTH_DIGITAL.value: "ci_pulse_width_term",
    UsageTypeCI.PULSE_WIDTH_DIGITAL_SEMI_PERIOD.value: "ci_semi_period_term",
    UsageTypeCI.PULSE_FREQ.value: "ci_pulse_freq_term",
    UsageTypeCI.PULSE_TIME.value: "ci_pulse_time_term",
    UsageTypeCI.PULSE_TICKS.value: "ci_pulse_ticks_term",
}

#: Settings every channel of a kind has besides its Create call's: terminals and timebase.
ROUTING: dict[str, tuple[str, ...]] = {
    "ci": (*TERM_OF_TYPE.values(), "ci_ctr_timebase_src", "ci_ctr_timebase_dig_fltr_timebase_src"),
    "co": ("co_ctr_timebase_src",),
}

#: Every setting some Create call gives, by owner class (registered in props_channels).
SETTINGS: dict[str, tuple[str, ...]] = {
    kind_owner: tuple(
        sorted(
            {p for k, _t, _v, m in CREATE.values() if k == kind for p in m.values()}
            | set(ROUTING[kind])
        )
    )
    for kind, kind_owner in (("ci", "CIChannel"), ("co", "COChannel"))
}


def routing_defaults(device: str, counter: int, output: bool, type_value: int) -> dict[str, str]:
    """X Series default routing: the 100 MHz timebase; count edges on the counter's source
    PFI, every other measurement on its gate PFI (counting.DEFAULT_PFI)."""
    from labrig.drivers.sim.daqmx.counting import DEFAULT_PFI

    timebase = f"/{device}/100MHzTimebase"
    if output:
        return {"co_ctr_timebase_src": timebase}
    # the timebase of the timebase input's digital filter: a name, not a route (NI reads
    # it back as given, "100MHzTimebase")
    out = {
        "ci_ctr_timebase_src": timebase,
        "ci_ctr_timebase_dig_fltr_timebase_src": "100MHzTimebase",
    }
    term = TERM_OF_TYPE.get(type_value)
    if term is not None:
        src, gate = DEFAULT_PFI[counter % len(DEFAULT_PFI)]
        out[term] = f"/{device}/PFI{src if term == 'ci_count_edges_term' else gate}"
    return out


@dataclass
class CounterChannel(Channel):
    """A CI or CO channel on counter `counter`: its type and settings by property name."""

    counter: int = 0
    is_output: bool = False
    type_value: int = 0
    settings: dict[str, Any] = field(default_factory=dict)
    t_start: float = 0.0  # when its task started (counting from here)
    output: Any = None  # a CO channel's line over time (counting.Output), once started

    @property
    def kind(self) -> str:  # type: ignore[override]
        return "co" if self.is_output else "ci"

    @property
    def chan_type(self) -> int:
        return (ChannelType.COUNTER_OUTPUT if self.is_output else ChannelType.COUNTER_INPUT).value


def counter_channels(
    spec: str,
    device: str,
    card: CardSpec,
    assign: str,
    output: bool,
    settings: dict[str, Any],
    type_value: int,
) -> list[CounterChannel]:
    """One channel per counter named in `spec` ("Dev/ctr0", "Dev/ctr0:1")."""
    out = []
    items = expand(spec)
    for i, item in enumerate(items):
        local = split_device(item, device)
        m = re.fullmatch(r"ctr(\d+)", local, flags=re.IGNORECASE)
        if m is None or int(m.group(1)) >= card.n_counters:
            raise DaqmxError(
                E.PHYSICAL_CHAN_DOES_NOT_EXIST,
                f"Physical Channel Name: {local}\n\nDevice: {device}\n\nThe {card.product_type} "
                f"has ctr0..ctr{card.n_counters - 1}",
            )
        k = int(m.group(1))
        own = dict(settings)
        for prop, default in routing_defaults(device, k, output, type_value).items():
            if not own.get(prop):
                own[prop] = default
        name = assign if assign and len(items) == 1 else (f"{assign}{i}" if assign else "")
        out.append(
            CounterChannel(
                name or f"{device}/ctr{k}",
                f"{device}/ctr{k}",
                counter=k,
                is_output=output,
                type_value=type_value,
                settings=own,
            )
        )
    return out


def not_emulated(task: str, what: str) -> DaqmxError:
    """−200452 for what the virtual card's counters do not emulate (counting.py)."""
    return unsupported(f"{what} of a counter task (not emulated by the virtual card)", task)


__all__ = [
    "CREATE",
    "ROUTING",
    "SETTINGS",
    "TERM_OF_TYPE",
    "CounterChannel",
    "counter_channels",
    "not_emulated",
    "routing_defaults",
]
