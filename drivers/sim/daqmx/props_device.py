"""The system, device, physical-channel and task properties of the virtual PXIe-6361: the
data sheet, and what a task holds.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from nidaqmx.constants import (
    AcquisitionType,
    BusType,
    Coupling,
    ProductCategory,
    TerminalConfiguration,
    UsageTypeAI,
    UsageTypeAO,
)

from labrig.drivers.sim.daqmx.channels import flatten
from labrig.drivers.sim.daqmx.errors import bad_value, unsupported
from labrig.drivers.sim.daqmx.property_model import (
    DRIVER_VERSION,
    Getter,
    Prop,
    Table,
    Target,
    computed,
    const,
    register,
)

PROPS: Table = {}

# System and the device collection ------------------------------------------------------------
register(
    PROPS,
    "System",
    _major_version=const(DRIVER_VERSION[0]),
    _minor_version=const(DRIVER_VERSION[1]),
    _update_version=const(DRIVER_VERSION[2]),
)
register(PROPS, "DeviceCollection", device_names=computed(lambda t: t.device.name))
for _owner, _name in (
    ("PersistedChannelCollection", "global_channel_names"),
    ("PersistedScaleCollection", "scale_names"),
    ("PersistedTaskCollection", "task_names"),
):
    register(PROPS, _owner, **{_name: const("")})  # no NI MAX database on the virtual server


# Device --------------------------------------------------------------------------------------
def _ranges(values: tuple[float, ...]) -> list[float]:
    return [v for r in sorted(values) for v in (-r, r)]


def _spec(fn: Callable[[Any], Any]) -> Prop:
    return computed(lambda t: fn(t.device.spec))


register(
    PROPS,
    "Device",
    product_type=_spec(lambda s: s.product_type),
    product_num=_spec(lambda s: s.product_num),
    serial_num=_spec(lambda s: s.serial_number),
    product_category=const(ProductCategory.X_SERIES_DAQ.value),
    bus_type=const(BusType.PXIE.value),
    is_simulated=const(True),
    pxi_chassis_num=const(1),
    pxi_slot_num=computed(lambda t: _slot(t.device.name)),
    terminals=computed(lambda t: t.device.terminals.all),
    ai_max_single_chan_rate=_spec(lambda s: s.ai_max_single_rate_Hz),
    ai_max_multi_chan_rate=_spec(lambda s: s.ai_max_aggregate_rate_Hz),
    ai_min_rate=_spec(lambda s: s.min_rate_Hz),
    ai_voltage_rngs=_spec(lambda s: _ranges(s.ai_ranges_V)),
    ai_simultaneous_sampling_supported=const(False),
    ai_meas_types=const([UsageTypeAI.VOLTAGE.value]),
    ai_couplings=const(Coupling.DC.value),
    ai_samp_modes=const([AcquisitionType.FINITE.value, AcquisitionType.CONTINUOUS.value]),
    ai_num_samp_timing_engines=const(1),
    ai_trig_usage=const(0b1110 | 0b10000),  # start, reference, pause, advance? see docs
    ai_gains=const([]),
    ao_max_rate=_spec(lambda s: s.ao_max_rate_1ch_Hz),
    ao_min_rate=_spec(lambda s: s.min_rate_Hz),
    ao_voltage_rngs=_spec(lambda s: _ranges(s.ao_ranges_V)),
    ao_output_types=const([UsageTypeAO.VOLTAGE.value]),
    ao_samp_clk_supported=const(True),
    ao_samp_modes=const([AcquisitionType.FINITE.value, AcquisitionType.CONTINUOUS.value]),
    ao_num_samp_timing_engines=const(1),
    ao_trig_usage=const(0b1010),
    ao_gains=const([]),
    di_max_rate=_spec(lambda s: s.do_max_rate_Hz),
    do_max_rate=_spec(lambda s: s.do_max_rate_Hz),
    di_num_samp_timing_engines=const(1),
    do_num_samp_timing_engines=const(1),
    di_trig_usage=const(0b1110),
    do_trig_usage=const(0b1010),
    anlg_trig_supported=const(True),
    dig_trig_supported=const(True),
    time_trig_supported=const(False),
    num_dma_chans=const(8),
    num_time_trigs=const(0),
    num_timestamp_engines=const(0),
    hwteds_supported=const(False),
    accessory_product_types=const([]),
    accessory_product_nums=const([]),
    accessory_serial_nums=const([]),
    chassis_module_devices=const(""),
    self_cal_supported=const(True),
    self_cal_last_temp=const(0.0),  # a simulated device reads no temperature
    ext_cal_last_temp=const(0.0),
    ext_cal_recommended_interval=_spec(lambda s: s.ext_cal_recommended_interval_months),
    cal_dev_temp=const(0.0),
    cal_user_defined_info_max_size=const(0),  # the virtual card has no EEPROM to write
    cal_user_defined_info=Prop(get=lambda t: "", set=lambda t, v: _no_eeprom(v)),
)


def _no_eeprom(value: Any) -> None:
    if str(value):
        raise bad_value("cal_user_defined_info", value, "Maximum Size: 0 characters")


def _slot(name: str) -> int:
    digits = "".join(ch if ch.isdigit() else " " for ch in name).split()
    return int(digits[-1]) if digits else 0


for _coll, _fn in (
    ("AIPhysicalChannelCollection", lambda d: d.ai_physical),
    ("AOPhysicalChannelCollection", lambda d: d.ao_physical),
    ("DILinesCollection", lambda d: d.dio_lines),
    ("DOLinesCollection", lambda d: d.dio_lines),
    ("DIPortsCollection", lambda d: d.dio_ports),
    ("DOPortsCollection", lambda d: d.dio_ports),
    ("CIPhysicalChannelCollection", lambda d: d.counters),
    ("COPhysicalChannelCollection", lambda d: d.counters),
):
    register(PROPS, _coll, channel_names=computed(lambda t, f=_fn: ", ".join(f(t.device))))


# Physical channels -------------------------------------------------------------------------
def _phys_kind(t: Target) -> str:
    local = t.physical.split("/", 1)[-1].lower()
    for kind in ("ai", "ao", "port", "ctr"):
        if local.startswith(kind):
            return kind
    return ""


def _phys(kind: str, fn: Getter) -> Prop:
    def get(t: Target) -> Any:
        if _phys_kind(t) != kind:
            raise unsupported(f"{t.physical}: this property applies to {kind} channels")
        return fn(t)

    return computed(get)


def _port_of(t: Target) -> int:
    local = t.physical.split("/", 1)[-1].lower()
    return int(local[4:].split("/")[0])


def _port_width(t: Target) -> int:
    local = t.physical.split("/", 1)[-1].lower()
    return 1 if "/line" in local else t.device.spec.dio_port_lines[_port_of(t)]


_TERM_BITS = {  # DAQmx's bit field of terminal configurations (ai_term_cfgs)
    TerminalConfiguration.RSE: 1,
    TerminalConfiguration.NRSE: 2,
    TerminalConfiguration.DIFF: 4,
}
register(
    PROPS,
    "PhysicalChannel",
    ai_term_cfgs=_phys(
        "ai",
        lambda t: (
            sum(_TERM_BITS.values())
            if int(t.physical.rsplit("ai", 1)[1]) < t.device.spec.n_ai // 2
            else _TERM_BITS[TerminalConfiguration.RSE] | _TERM_BITS[TerminalConfiguration.NRSE]
        ),
    ),
    ai_meas_types=_phys("ai", lambda t: [UsageTypeAI.VOLTAGE.value]),
    ai_input_srcs=_phys("ai", lambda t: ""),
    ao_output_types=_phys("ao", lambda t: [UsageTypeAO.VOLTAGE.value]),
    ao_term_cfgs=_phys("ao", lambda t: _TERM_BITS[TerminalConfiguration.RSE]),
    di_port_width=_phys("port", _port_width),
    do_port_width=_phys("port", _port_width),
    di_samp_clk_supported=_phys("port", lambda t: _port_of(t) == 0),
    do_samp_clk_supported=_phys("port", lambda t: _port_of(t) == 0),
    di_change_detect_supported=_phys("port", lambda t: _port_of(t) == 0),
    di_samp_modes=_phys(
        "port",
        lambda t: (
            [AcquisitionType.FINITE.value, AcquisitionType.CONTINUOUS.value]
            if _port_of(t) == 0
            else []
        ),
    ),
    do_samp_modes=_phys(
        "port",
        lambda t: (
            [AcquisitionType.FINITE.value, AcquisitionType.CONTINUOUS.value]
            if _port_of(t) == 0
            else []
        ),
    ),
)


# Task ----------------------------------------------------------------------------------------
register(
    PROPS,
    "Task",
    name=computed(lambda t: t.t.name),
    channel_names=computed(lambda t: flatten([c.name for c in t.t.channels])),
    number_of_channels=computed(lambda t: len(t.t.channels)),
    devices=computed(lambda t: t.device.name if t.t.channels else ""),
    number_of_devices=computed(lambda t: 1 if t.t.channels else 0),
    default_number_of_samples_to_read=computed(lambda t: t.device.samples_to_read(t.t)),
)
