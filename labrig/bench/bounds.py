"""Physical bounds of a bench file: what each bound guards, and why it is the bound.

`labrig.bench.config` reads every value through `ConfigReader` with the bounds computed
here, so a value outside them is one line naming the file, the key, the value, the bound
and its reason (decision 0009). The bounds follow from the card (`drivers.cards`), the
amplifier's ratings (`drivers.trek`), the actuator's own physics (its capacitance, from the
actuator file) and what the software does with the value (the monitors are checked once per
block; every stop ramps down at the DC ramp rate). docs/configuration.md tabulates them.
"""

from __future__ import annotations

import math
from typing import Any

from labrig.drivers.cards import CardSpec
from labrig.drivers.sim.plant import actuator_capacitance_F
from labrig.models import ActuatorParams, FullModel, ModelError, equilibrium, max_dc_for_field
from labrig.models.actuator_bounds import gent_lock_stretch

#: The monitors are compared with the command sample by sample; below this rate a
#: breakdown's current spike (about a millisecond) can fall between two samples.
MIN_SAMPLE_RATE_HZ = 1000.0
#: Every block is a round trip of the host (read, scale, check, write, record); a shorter
#: block asks more of it than a desktop keeps up with while streaming.
MIN_BLOCK_S = 0.01
#: The monitors (overcurrent, HV mismatch) are checked once per block and an emergency
#: stop waits for the block in flight: a longer block leaves a fault undetected that long.
MAX_BLOCK_S = 1.0
#: The host input buffer holds at least this many blocks: one being read, one arriving,
#: and room for the reader to fall behind by two while a figure is drawn.
MIN_BUFFER_BLOCKS = 4
#: Host memory for the input buffer (float64 samples of every AI channel).
MAX_BUFFER_BYTES = 2**30
#: Every stop (the end, Ctrl-C, a fault) ramps the drive down at the DC ramp rate; from the
#: bench's maximum it must reach 0 V within this time.
MAX_RAMP_DOWN_S = 30.0
#: A band wider than this fraction of the command hides a wrong monitor scale factor.
MAX_TOLERANCE_FRACTION = 0.25
#: What besides the film a bench load can hold: HV cable at 100–200 pF/m (TREK application
#: note 6003, hardware.md §3) over some tens of metres, and the amplifier's output.
MAX_CABLE_CAPACITANCE_F = 10e-9


def sample_rate(card: CardSpec, n_ai: int) -> dict[str, Any]:
    """The card's per-channel limit with `n_ai` scanned channels (one multiplexed ADC)."""
    top = min(card.max_ai_rate_Hz(n_ai), card.ao_max_rate_1ch_Hz)
    shared = (
        f"{n_ai} AI channels share the {card.product_type}'s one ADC, "
        f"{card.ai_max_aggregate_rate_Hz:g} S/s in total"
        if n_ai > 1
        else f"the {card.product_type} samples one AI channel at up to {top:g} S/s"
    )
    return {
        "ge": MIN_SAMPLE_RATE_HZ,
        "le": top,
        "why": f"{shared}; below {MIN_SAMPLE_RATE_HZ:g} S/s a breakdown's millisecond current "
        "spike can fall between the monitor's samples",
    }


def block_size(rate_Hz: float) -> dict[str, Any]:
    """Samples per block: MIN_BLOCK_S to MAX_BLOCK_S of the clock."""
    lo = math.ceil(MIN_BLOCK_S * rate_Hz)
    hi = math.floor(MAX_BLOCK_S * rate_Hz)
    return {
        "ge": max(16, lo),
        "le": max(16, hi),
        "why": f"a block of {MIN_BLOCK_S * 1e3:g} ms to {MAX_BLOCK_S:g} s at {rate_Hz:g} S/s: "
        "the monitors are checked once per block, and each block is a round trip of the host",
    }


def input_buffer(block: int, rate_Hz: float, n_ai: int) -> dict[str, Any]:
    """Seconds of host buffer: MIN_BUFFER_BLOCKS blocks, at most MAX_BUFFER_BYTES."""
    lo = MIN_BUFFER_BLOCKS * block / rate_Hz
    hi = MAX_BUFFER_BYTES / (8 * n_ai * rate_Hz)
    return {
        "ge": lo,
        "le": min(600.0, hi),
        "why": f"at least {MIN_BUFFER_BLOCKS} blocks of {block} samples, so the reader may "
        f"fall behind; at most {MAX_BUFFER_BYTES / 2**30:g} GiB of host memory "
        f"({n_ai} channels of float64)",
    }


def effective_max_hv(actuator: ActuatorParams, max_hv_V: float, max_field: float | None) -> float:
    """The highest |HV| the guard allows: the bench limit, or less where the field limit is."""
    if max_field is None:
        return max_hv_V
    try:
        at_field, _ = max_dc_for_field(FullModel(actuator), max_field)
    except ModelError:
        return max_hv_V
    return min(max_hv_V, at_field)


def load_capacitance(actuator: ActuatorParams, v_max: float) -> dict[str, Any]:
    """From the film's own capacitance at its largest stretch to that plus a cable's worth.

    The guard computes the drive current as C·dV/dt: a C below the film's own capacitance
    hides current (1e-30 F blinds the check). The film's capacitance grows as (λ1λ2)²; at the
    bench's highest voltage it is largest (the Gent locking stretch where the model cannot
    say, e.g. past a pull-in).
    """
    lock = gent_lock_stretch(actuator.lambda2_pre, actuator.J_alpha)
    try:
        stretch = equilibrium(FullModel(actuator), v_max).stretch
        where = f"at its stretch {stretch:.3g} at {v_max:g} V"
    except ModelError:
        stretch = lock
        where = f"at its stretch limit {lock:.3g}"
    lo = float(actuator_capacitance_F(actuator, stretch))
    hi = float(actuator_capacitance_F(actuator, lock)) + MAX_CABLE_CAPACITANCE_F
    return {
        "ge": lo,
        "le": hi,
        "why": f"from the film's own capacitance {lo:.3g} F {where} (the guard's current "
        f"C·dV/dt must not be underestimated) to the film at its stretch limit plus "
        f"{MAX_CABLE_CAPACITANCE_F:g} F of cable",
    }


def dc_ramp(
    v_max: float, max_slew: float, max_current: float, capacitance: float
) -> dict[str, Any]:
    """Fast enough to stop within MAX_RAMP_DOWN_S; slow enough for the slew and current.

    The DC and AC ramps run together (`Guard.check_setpoint`), so each may use half.
    """
    hi = min(max_slew / 2.0, max_current / (2.0 * capacitance))
    return {
        "ge": v_max / MAX_RAMP_DOWN_S,
        "le": hi,
        "why": f"every stop ramps down at this rate, so {v_max:g} V must reach 0 V within "
        f"{MAX_RAMP_DOWN_S:g} s; with the AC ramp beside it, twice the rate must stay within "
        f"max_slew_V_per_s and, into {capacitance:.3g} F, within max_current_A",
    }


def max_field(actuator: ActuatorParams, ceiling: float) -> dict[str, Any]:
    """The bench's field limit: no higher than the film's breakdown field (or `ceiling`)."""
    given = actuator.breakdown_field_V_per_m
    if given is not None:
        return {
            "gt": 0,
            "le": given,
            "why": f"the film's breakdown field in {actuator.source} (a limit may only be lower)",
        }
    return {"gt": 0, "le": ceiling, "why": "no polymer film holds more"}


def hv_tolerance_V(fraction: float, check_V: float) -> dict[str, Any]:
    """Tight enough that the doctor sees a monitor reading half the command, or nothing."""
    return {
        "ge": 0,
        "lt": (0.5 - fraction) * check_V,
        "why": f"at the doctor's {check_V:g} V peak a monitor reading half the command (a wrong "
        "hv_monitor_V_per_V) or 0 V (interlock open) must fall outside the band "
        "hv_tolerance_V + hv_tolerance_fraction·|HV|",
    }


def hv_tolerance_fraction() -> dict[str, Any]:
    """The relative part of the HV band: at most MAX_TOLERANCE_FRACTION."""
    return {
        "ge": 0,
        "le": MAX_TOLERANCE_FRACTION,
        "why": "the amplifier's gain is accurate to about 0.1 % of full scale; a wider band "
        "hides a wrong monitor scale factor",
    }


def current_limit(amplifier_A: float, model: str, max_current_A: float) -> dict[str, Any]:
    """The overcurrent threshold: between the guard's limit and the amplifier's own."""
    return {
        "ge": max_current_A,
        "lt": amplifier_A,
        "why": f"a breakdown drives the TREK {model} into its {amplifier_A * 1e3:g} mA limit, "
        "so a threshold at or above it never trips; below limits.max_current_A the drive the "
        "guard allows would trip it",
    }
