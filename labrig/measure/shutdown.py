"""The one way a run's drive ends: ramped to 0 V wherever possible, dropped only by design.

Everything that drives the output (the run engine, the doctor's loop check, a tracking
loop) calls `shut_down` on every way out and records the `Ending` it returns:

1. A drop by design — an overcurrent (the film may be breaking down) or an emergency stop —
   writes 0 V at once.
2. While the stream works, the drive ramps to 0 V at the bench's `dc_ramp_V_per_s` on the
   sample clock (the AC amplitude first, then the DC, so the peak level falls at the ramp
   rate), every block going to `on_block` (the session's `/raw`) and the current monitor
   watched: an overcurrent on the way drops at once. Then 0 V is written and the DAQ
   stopped.
3. When the stream has failed (an overrun, an underrun, before or during the ramp), the
   DAQ is re-opened on demand and the ramp goes on in software-timed steps of
   `ON_DEMAND_STEP_S`, none faster than the ramp rate, from the HV the monitor reads (else
   the last command), reading the monitors at every step where the card can.
4. When nothing answers, 0 V is written at once: "dropped: DAQ unavailable".

A second signal or an emergency stop during 2 or 3 arrives from another thread through
`SafeState.emergency` (0 V, latched): the ramp's next DAQ call fails, or its next on-demand
step is refused, and the ending is "dropped: emergency stop".
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from labrig.bench.instruments import Bench
from labrig.bench.safety import GuardViolation, MonitorMismatch, film_discharging
from labrig.drivers.daq import DaqFault, DaqStateError
from labrig.measure.acquisition import Acquisition, Block
from labrig.session.records import Ending

log = logging.getLogger(__name__)

#: Interval of the on-demand ramp's steps; each step is `dc_ramp_V_per_s` × this.
ON_DEMAND_STEP_S = 0.01

_DAQ_ERRORS = (DaqFault, DaqStateError)


class _EmergencyStop(Exception):
    """Internal: an emergency stop came during the streamed ramp."""


@dataclass(frozen=True)
class Shutdown:
    """How the drive ended, and what went wrong on the way down (None: nothing)."""

    ending: Ending
    problem: str | None = None


def shut_down(
    bench: Bench,
    acq: Acquisition,
    *,
    drop: str | None = None,
    emergency: Callable[[], bool] = lambda: False,
    on_block: Callable[[Block], None] | None = None,
) -> Shutdown:
    """Bring the output to 0 V the one way (module docstring); never raises a DAQ error.

    `drop` is "overcurrent" or "emergency stop" for a drop by design; `emergency` tells
    whether an emergency stop has come meanwhile (from another thread).
    """
    level = acq.drive.dc_V + acq.drive.ac_V  # the drive's peak level, generation side
    if emergency():
        drop = "emergency stop"
    if drop is not None:
        return _drop(bench, acq, f"dropped: {drop}", level)
    if not acq.running and not acq.stream_failed and acq.last_block is None:
        return _never_driven(bench, acq)
    problem = None
    if acq.running and not acq.stream_failed:

        def forward(block: Block) -> None:
            if on_block is not None:
                on_block(block)
            if emergency():  # 0 V was written from another thread: the ramp is over
                raise _EmergencyStop

        try:
            ramp_samples = acq.ramp_to_zero(forward)
        except _EmergencyStop:
            return _drop(bench, acq, "dropped: emergency stop", level)
        except MonitorMismatch as exc:  # an overcurrent on the way down: drop at once
            return _drop(
                bench,
                acq,
                "dropped: overcurrent",
                level,
                f"overcurrent during the ramp-down: {exc}",
            )
        except (*_DAQ_ERRORS, GuardViolation) as exc:
            if emergency():
                return _drop(bench, acq, "dropped: emergency stop", level)
            problem = f"the stream failed during the ramp-down ({exc})"
            log.info("%s; ramping on demand", problem)
        else:
            last = acq.last_block
            zero_problem = _write_zero(bench, acq)
            ending = Ending(
                "dropped: DAQ unavailable" if zero_problem else "ramped",
                "stream",
                level,
                ramp_samples / bench.sample_rate_Hz,
                float(last.drive_V[-1]) if last is not None else 0.0,
                float(last.hv_V[-1]) if last is not None else math.nan,
            )
            return Shutdown(ending, zero_problem)
    return _ramp_on_demand(bench, acq, level, emergency, problem)


def _last_seen(acq: Acquisition) -> tuple[float, float]:
    """Command and HV monitor at the newest sample read (0 V and NaN before any)."""
    last = acq.last_block
    if last is None:
        return 0.0, math.nan
    return float(last.drive_V[-1]), float(last.hv_V[-1])


def _write_zero(bench: Bench, acq: Acquisition) -> str | None:
    """The safe state's 0 V write and stop; what went wrong, or None."""
    acq.running = False
    try:
        bench.safe_state()
    except _DAQ_ERRORS as exc:
        log.info("the 0 V write failed: %s", exc)
        return f"0 V could not be written ({exc})"
    return None


def _drop(
    bench: Bench,
    acq: Acquisition,
    how: str,
    level: float,
    problem: str | None = None,
    seen: tuple[float, float] | None = None,
) -> Shutdown:
    """0 V at once; `seen` is the command and monitor just before (default: the last read)."""
    commanded, monitor = seen if seen is not None else _last_seen(acq)
    zero_problem = _write_zero(bench, acq)
    problems = "; ".join(p for p in (problem, zero_problem) if p) or None
    return Shutdown(Ending(how, "none", level, 0.0, commanded, monitor), problems)


def _never_driven(bench: Bench, acq: Acquisition) -> Shutdown:
    """Nothing was ever streamed: the output never left 0 V; the safe state makes sure."""
    zero_problem = _write_zero(bench, acq)
    how = "dropped: DAQ unavailable" if zero_problem else "ramped"
    return Shutdown(Ending(how, "none", 0.0, 0.0, 0.0, math.nan), zero_problem)


def _read_monitors(bench: Bench) -> tuple[float, float] | None:
    """HV and current from one on-demand AI sample; None when the card cannot read."""
    try:
        raw = bench.daq.read_now()
    except _DAQ_ERRORS as exc:
        log.info("no on-demand monitor reading: %s", exc)
        return None
    scaled = bench.scale(raw[:, np.newaxis])
    return float(scaled.hv_V[0]), float(scaled.current_A[0])


def _ramp_on_demand(
    bench: Bench,
    acq: Acquisition,
    level: float,
    emergency: Callable[[], bool],
    problem: str | None,
) -> Shutdown:
    """The failed stream's fallback: software-timed steps down at the ramp rate."""
    acq.running = False
    commanded, _ = _last_seen(acq)
    try:
        bench.daq.open_on_demand()
    except _DAQ_ERRORS as exc:
        log.info("the DAQ does not answer on demand: %s", exc)
        return _drop(bench, acq, "dropped: DAQ unavailable", level, problem)
    reading = _read_monitors(bench)
    start = reading[0] if reading is not None and math.isfinite(reading[0]) else commanded
    start = min(max(start, 0.0), bench.guard.max_hv_V)
    monitor = reading[0] if reading is not None else math.nan
    step_V = bench.config.limits.dc_ramp_V_per_s * ON_DEMAND_STEP_S
    n_other = len(bench.config.daq.ao) - 1
    current_limit = bench.config.monitor_check.current_limit_A
    now, held = start, 0.0
    try:
        while now > 0.0:
            if emergency():
                return _drop(bench, acq, "dropped: emergency stop", start, seen=(now, monitor))
            lower = max(0.0, now - step_V)
            if not bench.safe_state.write_step([lower / bench.guard.gain] + [0.0] * n_other):
                return _drop(bench, acq, "dropped: emergency stop", start, seen=(now, monitor))
            now = lower
            bench.daq.hold(ON_DEMAND_STEP_S)
            held += ON_DEMAND_STEP_S
            if reading is not None:
                reading = _read_monitors(bench)
                if reading is not None:
                    monitor = reading[0]
                    if emergency():  # 0 V came from elsewhere meanwhile: not a breakdown
                        break
                    discharge = film_discharging(now, reading[1])  # an interlock opened
                    if abs(reading[1]) > current_limit and not discharge:
                        why = (
                            f"overcurrent during the ramp-down: {abs(reading[1]) * 1e3:.2f} mA "
                            f"exceeds {current_limit * 1e3:.2f} mA"
                        )
                        return _drop(bench, acq, "dropped: overcurrent", start, why, (now, monitor))
    except _DAQ_ERRORS as exc:
        if emergency():
            return _drop(bench, acq, "dropped: emergency stop", start, seen=(now, monitor))
        log.info("the on-demand ramp failed: %s", exc)
        return _drop(bench, acq, "dropped: DAQ unavailable", start, problem, (now, monitor))
    if emergency():
        return _drop(bench, acq, "dropped: emergency stop", start, seen=(now, monitor))
    zero_problem = _write_zero(bench, acq)
    problems = "; ".join(p for p in (problem, zero_problem) if p) or None
    how = "dropped: DAQ unavailable" if zero_problem else "ramped"
    return Shutdown(Ending(how, "on-demand", start, held, now, monitor), problems)
