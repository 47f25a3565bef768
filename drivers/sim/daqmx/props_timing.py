"""Timing, trigger and exported-signal properties of the virtual PXIe-6361."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from nidaqmx.constants import (
    AcquisitionType,
    Coupling,
    Edge,
    ExportAction,
    OverflowBehavior,
    Polarity,
    Slope,
    WindowTriggerCondition1,
)

from labrig.drivers.sim.daqmx.errors import bad_value, unsupported
from labrig.drivers.sim.daqmx.property_model import (
    ADC_TIMING,
    NO_GLITCH,
    Prop,
    Table,
    Target,
    at_least,
    computed,
    const,
    field_prop,
    kept,
    one_of,
    ref_trigger_of,
    register,
    start_trigger_of,
    timing_of,
)
from labrig.drivers.sim.daqmx.timing import (
    FINITE,
    ON_DEMAND,
    SAMPLE_CLOCK,
    TRIG_ANLG_EDGE,
    TRIG_ANLG_WIN,
    TRIG_DIG_EDGE,
    TRIG_NONE,
    Trigger,
)

PROPS: Table = {}


# Timing ----------------------------------------------------------------------------------------
def _kind(t: Target) -> str:
    return t.t.kind or "ai"


def _clk_src(t: Target) -> str:
    timing = t.t.timing
    if timing.onboard:
        return f"/{t.device.name}/{_kind(t)}/SampleClockTimebase"
    return t.device.terminals.qualify(timing.source, t.t.name)


def _set_rate(t: Target, value: Any) -> float:
    t.t.timing.set_rate(float(value), t.device.spec, t.t.name)
    return t.t.timing.rate_Hz


def _samps_per_chan(t: Target) -> int:
    timing = t.t.timing
    if timing.sample_mode == FINITE and timing.samps_per_chan < 2 and timing.hw_timed:
        raise bad_value(
            "DAQmx_SampQuant_SampPerChan",
            timing.samps_per_chan,
            "a finite task needs at least 2 samples per channel",
            t.t.name,
        )
    return timing.samps_per_chan


def _set_div(t: Target, value: Any) -> None:
    div = int(value)
    if not 1 <= div <= 2**32:
        raise bad_value("DAQmx_SampClk_TimebaseDiv", value, "1 .. 2**32", t.t.name)
    t.t.timing.rate_Hz = t.device.spec.timebase_Hz / div
    t.t.changed()


def _max_rate(t: Target) -> float:
    n = len(t.t.channels)
    kind = _kind(t)
    spec = t.device.spec
    if kind == "ai":
        return spec.ai_max_rate_Hz(n)
    if kind == "ao":
        return spec.ao_max_rate_Hz(n)
    return spec.do_max_rate_Hz


def _ao_only(fn: Prop) -> Prop:
    def guard(t: Target) -> None:
        if t.t.kind != "ao":
            raise unsupported("simultaneous_ao_enable applies to AO tasks", t.t.name)

    return Prop(
        get=lambda t: (guard(t), fn.get(t))[1],
        set=lambda t, v: (guard(t), fn.set(t, v))[1] if fn.set else None,
        reset=lambda t: (guard(t), fn.reset(t))[1] if fn.reset else None,
    )


def _ai_only(fn: Prop) -> Prop:
    def guard(t: Target) -> None:
        if t.t.kind != "ai":
            raise unsupported("this timing property applies to AI tasks", t.t.name)

    return Prop(
        get=lambda t: (guard(t), fn.get(t))[1],
        set=lambda t, v: (guard(t), fn.set(t, v))[1] if fn.set else None,
        reset=lambda t: (guard(t), fn.reset(t))[1] if fn.reset else None,
    )


register(
    PROPS,
    "Timing",
    samp_timing_type=field_prop(
        timing_of,
        "timing_type",
        check=lambda t, v: one_of([ON_DEMAND, SAMPLE_CLOCK], "DAQmx_SampTimingType")(v),
    ),
    samp_clk_rate=field_prop(timing_of, "rate_Hz", check=_set_rate, default=1000.0),
    samp_clk_src=field_prop(
        timing_of, "source", get=_clk_src, check=lambda t, v: str(v), default=""
    ),
    samp_clk_active_edge=field_prop(
        timing_of, "active_edge", check=lambda t, v: one_of([e.value for e in Edge], "edge")(v)
    ),
    samp_clk_timebase_div=Prop(
        get=lambda t: t.t.timing.divisor(t.device.spec),
        set=_set_div,
        reset=lambda t: (setattr(t.t.timing, "rate_Hz", 1000.0), t.t.changed()),
    ),
    samp_clk_timebase_rate=computed(lambda t: t.device.spec.timebase_Hz),
    samp_clk_timebase_src=computed(lambda t: f"/{t.device.name}/100MHzTimebase"),
    samp_clk_timebase_active_edge=const(Edge.RISING.value),
    samp_clk_timebase_master_timebase_div=const(1),
    samp_clk_term=computed(lambda t: f"/{t.device.name}/{_kind(t)}/SampleClock"),
    samp_clk_timebase_term=computed(lambda t: f"/{t.device.name}/{_kind(t)}/SampleClockTimebase"),
    samp_clk_max_rate=computed(_max_rate),
    samp_quant_samp_mode=field_prop(
        timing_of,
        "sample_mode",
        check=lambda t, v: one_of(
            [AcquisitionType.FINITE.value, AcquisitionType.CONTINUOUS.value],
            "DAQmx_SampQuant_SampMode",
        )(v),
    ),
    samp_quant_samp_per_chan=field_prop(
        timing_of, "samps_per_chan", get=_samps_per_chan, check=lambda t, v: int(v)
    ),
    master_timebase_rate=computed(lambda t: t.device.spec.timebase_Hz),
    master_timebase_src=computed(lambda t: f"/{t.device.name}/100MHzTimebase"),
    ref_clk_src=kept("Timing", "ref_clk_src", "", "the virtual card's timebase is exact"),
    ref_clk_rate=kept("Timing", "ref_clk_rate", 10e6, "the virtual card's timebase is exact"),
    simultaneous_ao_enable=_ao_only(
        kept(
            "Timing",
            "simultaneous_ao_enable",
            False,
            "the virtual card updates every AO channel at the same clock edge anyway",
        )
    ),
    samp_clk_dig_fltr_enable=kept("Timing", "samp_clk_dig_fltr_enable", False, NO_GLITCH),
    samp_clk_dig_sync_enable=kept("Timing", "samp_clk_dig_sync_enable", False, NO_GLITCH),
    samp_clk_overrun_behavior=kept(
        "Timing",
        "samp_clk_overrun_behavior",
        OverflowBehavior.STOP_TASK_AND_ERROR.value,
        "the virtual card stops an overrun task with -200279, the only behaviour it has",
        one_of([OverflowBehavior.STOP_TASK_AND_ERROR.value], "DAQmx_SampClk_OverrunBehavior"),
    ),
    ai_conv_max_rate=_ai_only(computed(lambda t: t.device.spec.ai_max_aggregate_rate_Hz)),
    ai_conv_rate=_ai_only(
        kept(
            "Timing",
            "ai_conv_rate",
            lambda t: t.device.spec.ai_max_aggregate_rate_Hz,
            ADC_TIMING,
            at_least(1.0, "DAQmx_AIConv_Rate"),
        )
    ),
    ai_conv_src=_ai_only(kept("Timing", "ai_conv_src", "", ADC_TIMING)),
    ai_conv_active_edge=_ai_only(
        kept("Timing", "ai_conv_active_edge", Edge.RISING.value, ADC_TIMING)
    ),
    delay_from_samp_clk_delay=_ai_only(
        kept("Timing", "delay_from_samp_clk_delay", 0.0, ADC_TIMING)
    ),
)


# Triggers -------------------------------------------------------------------------------------
def _term(t: Target, value: str) -> str:
    if not value:
        return ""
    src = value.strip()
    local = src.strip("/").split("/", 1)[-1] if "/" in src.strip("/") else src
    if t.task is not None:
        row = t.device.trigger_source_channel(t.t, src)
        if row is not None and local.lower().startswith("ai"):
            return t.t.analog[row].physical if "/" in src else local
    return t.device.terminals.qualify(src, t.t.name if t.task else "")


def _set_type(allowed: list[int]) -> Callable[[Target, Any], Any]:
    def check(t: Target, value: Any) -> Any:
        v = int(value)
        if v not in allowed:
            raise bad_value("DAQmx_Trig_Type", value, f"the virtual card triggers on: {allowed}")
        return v

    return check


_TRIG_TYPES = [TRIG_NONE, TRIG_DIG_EDGE, TRIG_ANLG_EDGE, TRIG_ANLG_WIN]


def _trigger_props(obj: Callable[[Target], Trigger], owner: str) -> dict[str, Prop]:
    return dict(
        trig_type=field_prop(obj, "trig_type", check=_set_type(_TRIG_TYPES)),
        dig_edge_src=field_prop(
            obj,
            "dig_src",
            get=lambda t: _term(t, obj(t).dig_src),
            check=lambda t, v: str(v),
            default="",
        ),
        dig_edge_edge=field_prop(
            obj, "dig_edge", check=lambda t, v: one_of([e.value for e in Edge], "edge")(v)
        ),
        anlg_edge_src=field_prop(
            obj,
            "anlg_src",
            get=lambda t: _term(t, obj(t).anlg_src),
            check=lambda t, v: str(v),
            default="",
        ),
        anlg_edge_slope=field_prop(
            obj, "anlg_slope", check=lambda t, v: one_of([s.value for s in Slope], "slope")(v)
        ),
        anlg_edge_lvl=field_prop(obj, "anlg_level_V", check=lambda t, v: float(v)),
        anlg_edge_hyst=field_prop(
            obj, "anlg_hyst_V", check=lambda t, v: float(at_least(0.0, "hysteresis")(v))
        ),
        anlg_edge_coupling=kept(
            owner,
            "anlg_edge_coupling",
            Coupling.DC.value,
            "",
            one_of([Coupling.DC.value], "coupling"),
        ),
        anlg_win_src=field_prop(
            obj,
            "win_src",
            get=lambda t: _term(t, obj(t).win_src),
            check=lambda t, v: str(v),
            default="",
        ),
        anlg_win_top=field_prop(obj, "win_top_V", check=lambda t, v: float(v)),
        anlg_win_btm=field_prop(obj, "win_btm_V", check=lambda t, v: float(v)),
        anlg_win_trig_when=field_prop(
            obj,
            "win_when",
            check=lambda t, v: one_of([w.value for w in WindowTriggerCondition1], "window")(v),
        ),
        anlg_win_coupling=kept(
            owner,
            "anlg_win_coupling",
            Coupling.DC.value,
            "",
            one_of([Coupling.DC.value], "coupling"),
        ),
        retriggerable=field_prop(obj, "retriggerable", check=lambda t, v: bool(v)),
        dig_edge_dig_fltr_enable=kept(owner, "dig_edge_dig_fltr_enable", False, NO_GLITCH),
        dig_edge_dig_fltr_min_pulse_width=kept(
            owner, "dig_edge_dig_fltr_min_pulse_width", 0.0, NO_GLITCH
        ),
        dig_edge_dig_sync_enable=kept(owner, "dig_edge_dig_sync_enable", False, NO_GLITCH),
        dig_edge_dig_fltr_timebase_rate=kept(
            owner, "dig_edge_dig_fltr_timebase_rate", 0.0, NO_GLITCH
        ),
        dig_edge_dig_fltr_timebase_src=kept(owner, "dig_edge_dig_fltr_timebase_src", "", NO_GLITCH),
        anlg_edge_dig_fltr_enable=kept(owner, "anlg_edge_dig_fltr_enable", False, NO_GLITCH),
        anlg_win_dig_fltr_enable=kept(owner, "anlg_win_dig_fltr_enable", False, NO_GLITCH),
    )


register(
    PROPS,
    "StartTrigger",
    **_trigger_props(start_trigger_of, "StartTrigger"),
    term=computed(lambda t: f"/{t.device.name}/{_kind(t)}/StartTrigger"),
)
register(
    PROPS,
    "ReferenceTrigger",
    **_trigger_props(ref_trigger_of, "ReferenceTrigger"),
    pretrig_samples=field_prop(ref_trigger_of, "pretrig_samples", check=lambda t, v: int(v)),
    term=computed(lambda t: f"/{t.device.name}/{_kind(t)}/ReferenceTrigger"),
)


# Export signals ----------------------------------------------------------------------------
def _export(name: str) -> Prop:
    """An exported-signal route: kept, and checked when the task is verified (DAQmx too)."""
    return kept("ExportSignals", name, "", "routes a signal to a terminal nothing observes", str)


register(
    PROPS,
    "ExportSignals",
    samp_clk_output_behavior=kept(
        "ExportSignals",
        "samp_clk_output_behavior",
        ExportAction.PULSE.value,
        "exported pulse shape",
        one_of(
            [ExportAction.PULSE.value, ExportAction.LEVEL.value],
            "DAQmx_Exported_SampClk_OutputBehavior",
        ),
    ),
    samp_clk_output_term=_export("samp_clk_output_term"),
    start_trig_output_term=_export("start_trig_output_term"),
    ref_trig_output_term=_export("ref_trig_output_term"),
    ai_conv_clk_output_term=_export("ai_conv_clk_output_term"),
    samp_clk_pulse_polarity=kept(
        "ExportSignals",
        "samp_clk_pulse_polarity",
        Polarity.ACTIVE_HIGH.value,
        "exported pulse shape",
    ),
    start_trig_pulse_polarity=kept(
        "ExportSignals",
        "start_trig_pulse_polarity",
        Polarity.ACTIVE_HIGH.value,
        "exported pulse shape",
    ),
    ref_trig_pulse_polarity=kept(
        "ExportSignals",
        "ref_trig_pulse_polarity",
        Polarity.ACTIVE_HIGH.value,
        "exported pulse shape",
    ),
)
