"""What a sweep may ask of a bench, checked before any voltage.

Beyond the sweep's own sense (`sweep_config.sweep_problem`) and the guard's limits
(`Guard.check_setpoint`): its top frequency against the sample rate and the amplifier's
bandwidth, its AC amplitude against the smallest response the laser can resolve, and its
estimated duration against a stated maximum. One function for `labrig sweep`, a campaign's
dry run and `check-config --config`, so all refuse alike (decision 0009).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from labrig.bench.instruments import Bench
from labrig.bench.safety import GuardViolation
from labrig.measure.measurement import (
    estimate_for,
    longest_for,
    planning_damping,
    planning_resonator,
    predict,
)
from labrig.measure.sweep import SweepSettings
from labrig.measure.sweep_config import Refusal, sweep_problem
from labrig.models import ModelError
from labrig.models.linear_response import displacement_per_volt

#: A run expected to take longer than this is refused unless the user confirms (`--yes`):
#: longer than a day is more likely a slip (a settle time in ms written as s, a point count
#: with an extra zero) than a plan, and outlasts the film's creep and an unattended night.
MAX_RUN_S = 24 * 3600.0
#: The expected peak response must be this many times the lock-in's noise floor: a fit of
#: the resonance needs its half-power points well above the noise, not only the peak.
MIN_SIGNAL_TO_NOISE = 10.0
#: Frequencies the largest response is searched over, between start and stop.
_RESPONSE_GRID = 400


@dataclass(frozen=True)
class SweepCheck:
    settings: SweepSettings
    estimated_s: float
    refusal: Refusal | None
    longest_s: float = math.inf  # an upper bound on the DAQ time (`longest_duration`)


def check_sweep(bench: Bench, settings: SweepSettings) -> SweepCheck:
    """The sweep against this bench: the first reason to refuse it, and its estimated time."""
    prediction = predict(bench, settings.dc_V, settings.ac_V)
    resonator = planning_resonator(settings, prediction)
    estimated = estimate_for(bench, settings, resonator)
    longest = longest_for(bench, settings, resonator)
    return SweepCheck(settings, estimated, _refusal(bench, settings), longest)


def fault_problem(faults: Sequence[tuple[str, float]], longest_s: float) -> str | None:
    """Why a `--fault KIND@T` cannot be what the user asks for: a T after the run's longest
    possible DAQ time would never fire, and the run would report a clean success."""
    for kind, at_s in faults:
        if at_s > longest_s:
            return (
                f"--fault {kind}@{at_s:g}: the run takes at most {longest_s:.1f} s of "
                f"measurement time (DAQ), so a fault at {at_s:g} s would never fire; "
                "choose a time within the run"
            )
    return None


def late_fault_warnings(
    faults: Sequence[tuple[str, float]], expected_s: float, unless: str
) -> list[str]:
    """One line for each `--fault KIND@T` after the run's expected DAQ time: it fires only
    if the run takes longer than expected (`unless` says what would make it longer)."""
    return [
        f"--fault {kind}@{at_s:g} is after the run's expected {expected_s:.1f} s of "
        f"measurement time (DAQ); it fires only if {unless}"
        for kind, at_s in faults
        if at_s > expected_s
    ]


def _refusal(bench: Bench, s: SweepSettings) -> Refusal | None:
    problem = sweep_problem(s)
    if problem is not None:
        return Refusal(*problem)
    rate = bench.sample_rate_Hz
    if s.stop_hz > rate / 8:
        return Refusal(
            "stop_hz",
            s.stop_hz,
            f"must be <= {rate / 8:g} Hz (2f well below Nyquist at {rate:g} S/s)",
        )
    spec = bench.config.amplifier.spec
    if s.stop_hz > spec.bandwidth_hz:
        return Refusal(
            "stop_hz",
            s.stop_hz,
            f"must be <= {spec.bandwidth_hz:g} Hz, the TREK {spec.model}'s large-signal "
            f"bandwidth ({spec.bandwidth_note}): above it the drive is not what is commanded",
        )
    try:
        bench.guard.check_setpoint(s.dc_V, s.ac_V, s.stop_hz)
    except GuardViolation as exc:
        return Refusal(None, None, str(exc))
    floor = ac_floor(bench, s)
    if floor is not None and s.ac_V < floor[0]:
        return Refusal("ac_V", s.ac_V, f"must be >= {floor[0]:.3g} V ({floor[1]})")
    return None


def displacement_floor_m(bench: Bench, integrate_s: float) -> tuple[float, str]:
    """The smallest displacement amplitude the lock-in resolves in `integrate_s`, and how.

    The laser's noise per sample (the bench file's `[laser] noise_m`, else the virtual
    laser's, else none) and the ADC's quantisation (one step of the card's largest range,
    uniform: step/√12 rms) add in quadrature; a least-squares lock-in over N samples
    estimates an amplitude with standard error σ·√(2/N).
    """
    config = bench.config
    noise = config.laser_noise_m
    if noise is None and config.plant is not None:
        noise = config.plant.laser_noise_m
    step_m = config.card.ai_lsb_V * abs(config.laser.m_per_V)
    sigma = math.hypot(noise or 0.0, step_m / math.sqrt(12.0))
    n = max(1.0, bench.sample_rate_Hz * integrate_s)
    floor = MIN_SIGNAL_TO_NOISE * sigma * math.sqrt(2.0 / n)
    how = (
        f"{MIN_SIGNAL_TO_NOISE:g} × the lock-in's noise {sigma * math.sqrt(2.0 / n):.3g} m: "
        f"{sigma:.3g} m rms per sample (laser noise and the ADC step) over "
        f"{integrate_s:g} s at {bench.sample_rate_Hz:g} S/s"
    )
    return floor, how


def ac_floor(bench: Bench, s: SweepSettings) -> tuple[float, str] | None:
    """The smallest AC amplitude whose expected peak response the lock-in resolves.

    The model's small-signal compliance |x/Φ_AC| (m/V, at the sweep's DC and the planning
    damping) is searched over the sweep's range and the predicted resonance; None when the
    model cannot answer at this DC (the guard and the run then decide).
    """
    resonator = planning_resonator(s, predict(bench, s.dc_V, s.ac_V))
    freqs = np.linspace(s.start_hz, s.stop_hz, _RESPONSE_GRID)
    if s.start_hz <= resonator.resonance_hz <= s.stop_hz:
        freqs = np.append(freqs, resonator.resonance_hz)
    try:
        compliance = np.abs(
            displacement_per_volt(bench.model, s.dc_V, freqs, planning_damping(bench))
        )
    except ModelError:
        return None
    if not np.all(np.isfinite(compliance)):
        return None
    peak = float(np.max(compliance))
    floor_m, how = displacement_floor_m(bench, s.integrate.max_s)
    if peak <= 0:
        return math.inf, f"at {s.dc_V:g} V DC the response at f vanishes (it is ∝ Φ_DC·Φ_AC)"
    at = float(freqs[int(np.argmax(compliance))])
    laser_V = floor_m / peak
    monitor_V, monitor_how = monitor_floor_V(bench, s.integrate.max_s)
    # a point is the ratio displacement / HV monitor: the two relative errors add in
    # quadrature, so each floor at MIN_SIGNAL_TO_NOISE combines as a hypotenuse
    return math.hypot(laser_V, monitor_V), (
        f"the model's largest response in {s.start_hz:g}–{s.stop_hz:g} Hz at {s.dc_V:g} V DC "
        f"is {peak:.3g} m/V (at {at:.4g} Hz); the lock-in resolves {floor_m:.3g} m = {how}, "
        f"i.e. {laser_V:.3g} V of AC; combined with the HV monitor's {monitor_V:.3g} V "
        f"({monitor_how})"
    )


def monitor_floor_V(bench: Bench, integrate_s: float) -> tuple[float, str]:
    """The smallest AC amplitude (output volts) whose HV-monitor reading the lock-in
    resolves at `MIN_SIGNAL_TO_NOISE` in `integrate_s`, and how: the monitor's noise (the
    virtual bench's; a real bench file states none, so only the ADC step counts there)
    and one ADC step, in output volts through the monitor's scale."""
    config = bench.config
    noise_V = config.plant.monitor_noise_V if config.plant is not None else 0.0
    sigma_ai = math.hypot(noise_V, config.card.ai_lsb_V / math.sqrt(12.0))
    sigma_hv = sigma_ai / config.amplifier.hv_monitor_V_per_V
    n = max(1.0, bench.sample_rate_Hz * integrate_s)
    floor = MIN_SIGNAL_TO_NOISE * sigma_hv * math.sqrt(2.0 / n)
    return floor, f"{sigma_hv:.3g} V rms per sample at the output, over {integrate_s:g} s"


def too_long(estimated_s: float) -> str | None:
    """Why a run of `estimated_s` needs confirmation, or None."""
    if estimated_s <= MAX_RUN_S:
        return None
    return (
        f"the estimated time {duration_text(estimated_s)} exceeds {duration_text(MAX_RUN_S)} "
        "(more likely a slip than a plan); pass --yes to run it anyway"
    )


def duration_text(seconds: float) -> str:
    """Seconds as the largest sensible unit: '95 s', '12.8 min', '26.4 h', '4280 years'."""
    if seconds < 120:
        return f"{seconds:.0f} s"
    if seconds < 7200:
        return f"{seconds / 60:.1f} min"
    if seconds < 3 * 86400:
        return f"{seconds / 3600:.1f} h"
    if seconds < 365.25 * 86400:
        return f"{seconds / 86400:.1f} days"
    return f"{seconds / (365.25 * 86400):.3g} years"
