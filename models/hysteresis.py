"""Stepped-sine ODE sweeps up and down: where the response jumps (hysteresis).

A bench sweeps the drive frequency in steps, each step starting from the state the last one
left; inside a fold of the response curve the sweep then stays on the branch it came from
until that branch ends, and jumps there. Up and down sweeps jump at different frequencies:
the up sweep where the upper branch ends (a hardening curve's upper fold), the down sweep
where the lower branch ends. This is the time-integrated oracle of the folds harmonic
balance predicts (`models.harmonic_balance`), computed by an independent method (scipy's
DOP853 through `models.frequency_sweep.settle`).

Both directions are integrated together as one batch of two trajectories. At each step the
trajectory keeps its state and the drive its phase (Φ_DC + Φ_AC sin(2πft + φ), φ carried
over), so a step changes only the frequency, as a phase-continuous generator does. A step
has settled when the amplitude has converged as in the sweep (`SweepSettings`); the dwell
is at most `MAX_DECAY_TIMES` decay times.

The dashpot is live by default (the physics). `dashpot="frozen"` holds it at the relaxed
state the run starts from, as harmonic balance does: a sweep of many steps lasts seconds,
over which the creep (≈ 0.01 s⁻¹ in ζ near 2 kV) shifts the curve by a few tenths of a Hz.

`branch_peak` is the resonance peak such a sweep reaches (harmonic balance's `find_peak`
answered by time integration): coarse steps up from rest below the resonance, a jump down
bisected to 0.01 Hz by restarting from the last stable state at half the step, and, where
the largest amplitude lies at the start or just after a jump up (a softening curve), a
sweep down from there along the branch it is on. The peak is the largest amplitude of the
branch: the last stable step before a fold, or an interior maximum zoomed to 0.01 Hz. The
dashpot is always frozen there, so that it compares like with like with harmonic balance.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

import numpy as np

from labrig.models.dynamics import check_damping, start_state
from labrig.models.errors import ModelError, StretchLimitError
from labrig.models.frequency_sweep import SweepSettings, settle
from labrig.models.protocol import ActuatorModel, ModelWrapper

#: A step is a jump when the amplitude changes by more than this fraction of the larger one.
JUMP_FRACTION = 0.15
DASHPOTS = ("live", "frozen")


class _FrozenDashpot(ModelWrapper):
    """The same model with the dashpot held where it starts (dζ/dt = 0)."""

    def dashpot_rate(self, lam: np.ndarray, zeta: np.ndarray) -> np.ndarray:
        return np.zeros_like(np.asarray(zeta, dtype=float))


@dataclass(frozen=True)
class Jump:
    """A jump of a stepped sweep between two neighbouring frequencies."""

    direction: str  # "up" or "down"
    from_hz: float
    to_hz: float
    amplitude_before: float
    amplitude_after: float

    @property
    def freq_hz(self) -> float:
        """The jump's frequency: the middle of the step it happened in (± half a step)."""
        return 0.5 * (self.from_hz + self.to_hz)


@dataclass(frozen=True)
class SteppedSweep:
    """One direction of a stepped sweep, in the order it was run."""

    direction: str
    freq_hz: np.ndarray
    amplitude: np.ndarray
    converged: np.ndarray
    jumps: tuple[Jump, ...]


def updown_sweep(
    model: ActuatorModel,
    dc_V: float,
    ac_V: float,
    freqs_hz: Sequence[float],
    damping: float,
    settings: SweepSettings | None = None,
    dashpot: str = "live",
    start_states: tuple[tuple[float, float], tuple[float, float]] | None = None,
) -> tuple[SteppedSweep, SteppedSweep]:
    """Sweep `freqs_hz` up and down, each from the equilibrium at its first frequency.

    `start_states` ((λ, λ̇) of the up sweep, of the down sweep, at drive phase 0) may start
    them on a periodic state instead, to skip the transient from rest; where the first
    frequency has a single attractor this changes nothing but the time (a wrong state
    settles onto the attractor like the rest state does).
    """
    freqs = np.sort(np.asarray(freqs_hz, dtype=float))
    if freqs.size < 2 or np.any(np.diff(freqs) <= 0):
        raise ModelError("up/down sweep: need at least two different frequencies")
    up, down = stepped_sweeps(model, dc_V, ac_V, damping, (freqs, freqs[::-1]), settings,
                              dashpot, start_states)
    return up, down


def stepped_sweeps(
    model: ActuatorModel,
    dc_V: float,
    ac_V: float,
    damping: float,
    paths_hz: Sequence[Sequence[float]],
    settings: SweepSettings | None = None,
    dashpot: str = "live",
    start_states: Sequence[tuple[float, float]] | None = None,
) -> list[SteppedSweep]:
    """Several stepped sweeps of equally many steps, integrated together (one batch).

    Each path is swept in its own order (increasing: "up", decreasing: "down"), each step
    starting from the state and drive phase its previous step ended with.
    """
    settings = settings or SweepSettings()
    check_damping(damping)
    if damping <= 0:
        raise ModelError("stepped sweep: without damping no step settles; give ζ_d > 0")
    if dashpot not in DASHPOTS:
        raise ModelError(f"stepped sweep: dashpot {dashpot!r} must be one of {DASHPOTS}")
    if not (math.isfinite(ac_V) and ac_V > 0):
        raise ModelError(f"stepped sweep: Φ_AC {ac_V!r} V must be > 0 (nothing drives it)")
    try:
        order = np.array([np.asarray(p, dtype=float) for p in paths_hz])
    except ValueError:
        raise ModelError("stepped sweep: every path needs the same number of steps") from None
    if (order.ndim != 2 or order.shape[1] < 2 or not np.all(np.isfinite(order))
            or np.any(order <= 0)):
        raise ModelError("stepped sweep: each path needs two or more finite frequencies > 0")
    steps = np.diff(order, axis=1)
    if not np.all((steps > 0).all(axis=1) | (steps < 0).all(axis=1)):
        raise ModelError("stepped sweep: each path must run up or down (strictly monotonic)")
    n = order.shape[0]
    start = start_state(model, dc_V)
    run_model = _FrozenDashpot(model) if dashpot == "frozen" else model
    y: np.ndarray | None = None
    if start_states is not None:
        if len(start_states) != n:
            raise ModelError(f"stepped sweep: {len(start_states)} start states for {n} paths")
        lam, rate = np.array(start_states, dtype=float).T
        y = np.concatenate([lam, rate, np.full(n, start.zeta)])
    phase = np.zeros(n)
    amps = np.empty_like(order)
    done = np.zeros(order.shape, dtype=bool)
    for k in range(order.shape[1]):
        out = settle(run_model, dc_V, ac_V, damping, order[:, k], settings, start,  # type: ignore[arg-type]
                     y0=y, phase_rad=phase, creep=dashpot == "live")
        y, phase = out.end_state, out.end_phase_rad
        amps[:, k] = [p.amplitude for p in out.points]
        done[:, k] = [p.converged for p in out.points]
    return [_stepped("up" if order[i, 1] > order[i, 0] else "down", order[i], amps[i], done[i])
            for i in range(n)]


def _stepped(direction: str, freqs: np.ndarray, amps: np.ndarray,
             converged: np.ndarray) -> SteppedSweep:
    jumps = tuple(
        Jump(direction, float(freqs[i]), float(freqs[i + 1]), float(amps[i]), float(amps[i + 1]))
        for i in range(len(freqs) - 1)
        if abs(amps[i + 1] - amps[i]) > JUMP_FRACTION * max(amps[i], amps[i + 1])
    )
    return SteppedSweep(direction, freqs, amps, converged, jumps)


# -- the peak a sweep reaches by following its branch ----------------------------------------
#: Defaults of `branch_peak`, as multiples of the small-signal frequency f_n: where the up
#: sweep starts (from rest, below the resonance), the band it may not leave, the coarse step.
BRANCH_START = 0.9
BRANCH_BAND = (0.6, 1.8)
#: An up leg still climbing at the band's upper end goes on, at most to this (× f_n), as
#: harmonic balance's peak search does (`models.harmonic_balance.PEAK_BAND_MAX`); the
#: stretch limit (the Gent lock) stops the integration before it, with an error.
BRANCH_BAND_MAX = 3.0
BRANCH_STEP = 0.01
#: Width the jump interval (or the zoom around an ordinary peak) is bisected down to.
BRANCH_RESOLUTION_HZ = 0.01
#: A leg has passed its peak once the amplitude is below this fraction of its largest.
PAST_PEAK = 0.9
#: The zoom around an ordinary peak tells amplitudes 0.01 Hz apart only if each has settled
#: far below the curvature there ((0.01 Hz / ζ_d f)² ≈ 4e-6 of the amplitude).
PEAK_AMPLITUDE_RTOL = 1e-6
#: Tolerances of the branch sweep: a jump is tens of per cent, the fold's location needs the
#: amplitude only to tell the branch it is on.
BRANCH_SETTINGS = SweepSettings(rtol=1e-6, atol=1e-8, amplitude_rtol=1e-3)


@dataclass(frozen=True)
class BranchPeak:
    """The resonance peak a stepped sweep reaches by following its branch.

    `jumped`: the peak ends in a jump (a fold; `freq_hz` is the last stable step, the jump
    lies within `resolution_hz` beyond it in the sweep's `direction`). Otherwise an ordinary
    peak: the largest amplitude of the stepped curve, zoomed to ± `resolution_hz`.
    """

    freq_hz: float
    amplitude: float
    direction: str  # "up" or "down": the sweep that reached the peak
    jumped: bool
    resolution_hz: float
    jump_to_hz: float | None  # the first frequency beyond the fold (None: no jump)
    amplitude_after: float | None
    jumps: tuple[Jump, ...]  # every jump both legs made, in the order run
    steps: int  # settled steps integrated (the cost)
    unsettled: int  # steps still drifting at the dwell limit (counted as off the branch)
    max_stretch: float = math.nan  # the largest stretch of the peak's orbit (film limits)


@dataclass
class _Point:
    """An accepted step: its frequency, amplitude and the state it ended in."""

    freq_hz: float
    amplitude: float
    state: np.ndarray  # [λ, λ̇, ζ]
    phase_rad: float
    climbed: bool = False  # reached by a jump to a larger amplitude
    max_stretch: float = math.nan  # the largest stretch of the step's orbit


@dataclass
class _Leg:
    direction: str
    points: list[_Point]
    jumps: list[tuple[int, Jump]]  # (index of the last stable point, the jump)


class _Stepper:
    """One trajectory (or a few from one state) stepped in frequency, dashpot frozen."""

    def __init__(self, model: ActuatorModel, dc_V: float, ac_V: float, damping: float,
                 settings: SweepSettings,
                 progress: Callable[[str], None] | None = None) -> None:
        self.model = _FrozenDashpot(model)
        self.dc_V, self.ac_V, self.damping, self.settings = dc_V, ac_V, damping, settings
        self.start = start_state(model, dc_V)
        self.steps = self.unsettled = 0
        self.progress = progress

    def rest(self) -> np.ndarray:
        return np.array([self.start.stretch, 0.0, self.start.zeta])

    def run(self, freqs_hz: Sequence[float], state: np.ndarray, phase_rad: float,
            settings: SweepSettings | None = None
            ) -> list[tuple[float, bool, np.ndarray, float, float]]:
        """(amplitude, settled, end state, end phase, largest stretch) at each frequency,
        all from `state`."""
        k = len(freqs_hz)
        y0 = np.repeat(np.asarray(state, dtype=float), k)
        out = settle(self.model, self.dc_V, self.ac_V, self.damping, freqs_hz,  # type: ignore[arg-type]
                     settings or self.settings, self.start, y0=y0,
                     phase_rad=np.full(k, phase_rad), creep=False)
        self.steps += k
        self.unsettled += sum(not p.converged for p in out.points)
        end = out.end_state.reshape(3, k)
        if self.progress is not None:
            self.progress(", ".join(
                f"{p.freq_hz:.3f} Hz: amplitude {p.amplitude:.4g}, stretch up to "
                f"{p.max_stretch:.4g}, {p.settle_s:.3g} s simulated"
                + ("" if p.converged else " (unsettled)") for p in out.points))
        return [(p.amplitude, p.converged, end[:, i].copy(), float(out.end_phase_rad[i]),
                 p.max_stretch) for i, p in enumerate(out.points)]


def _leg(stepper: _Stepper, first: _Point, sign: float, step_hz: float,
         band_hz: tuple[float, float], resolution_hz: float,
         beyond_hz: float | None = None, stop_stretch: float | None = None) -> _Leg:
    """Step from `first` in one direction until the amplitude has fallen past its peak.

    A step that jumps to a smaller amplitude, or does not settle, is retried from the last
    stable state at half the step until the step is at most `resolution_hz`; then the jump
    is recorded and the sweep goes on from where it landed. A jump to a larger amplitude is
    a step like any other (the peak lies further along the branch it lands on). An up leg
    whose largest amplitude is its last step when it reaches the band's upper end (still
    climbing) goes on up to `beyond_hz`. A step whose orbit reaches `stop_stretch` ends the
    sweep with a `StretchLimitError`: a film following the branch tears there.
    """
    direction = "up" if sign > 0 else "down"
    points, jumps = [first], []
    h = step_hz
    top_hz = band_hz[1]
    while points[-1].amplitude >= PAST_PEAK * max(p.amplitude for p in points):
        cur = points[-1]
        f = cur.freq_hz + sign * h
        if (f > top_hz and beyond_hz is not None and top_hz < beyond_hz and sign > 0
                and cur.amplitude >= max(p.amplitude for p in points)):
            top_hz = beyond_hz  # still climbing at the band's end: follow it on
        if not band_hz[0] <= f <= top_hz:
            break
        amp, settled, state, phase, top = stepper.run([f], cur.state, cur.phase_rad)[0]
        jump = abs(amp - cur.amplitude) > JUMP_FRACTION * max(amp, cur.amplitude)
        if stop_stretch is not None and top >= stop_stretch:
            raise StretchLimitError(
                f"branch sweep: the {direction} sweep's orbit at {f:.5g} Hz reaches stretch "
                f"{top:.4g}, past the film's limit {stop_stretch:.4g} (amplitude {amp:.4g}, "
                f"the branch's largest so far {max(p.amplitude for p in points):.4g}): a film "
                "following the branch tears there")
        if settled and (not jump or amp > cur.amplitude):
            points.append(_Point(f, amp, state, phase, climbed=jump, max_stretch=top))
            continue
        if h > resolution_hz:
            h /= 2.0
            continue
        if jump:  # else a step still drifting at the dwell limit: taken as it is
            jumps.append((len(points) - 1, Jump(direction, cur.freq_hz, f, cur.amplitude, amp)))
        points.append(_Point(f, amp, state, phase, max_stretch=top))
        h = step_hz
    return _Leg(direction, points, jumps)


def _zoom(stepper: _Stepper, center: _Point, step_hz: float,
          resolution_hz: float) -> tuple[_Point, float]:
    """An ordinary peak: the best of centre ± h, h halved down to the resolution."""
    tight = replace(stepper.settings,
                    amplitude_rtol=min(stepper.settings.amplitude_rtol, PEAK_AMPLITUDE_RTOL))
    (amp, _, state, phase, top), = stepper.run([center.freq_hz], center.state,
                                              center.phase_rad, tight)
    best, h = _Point(center.freq_hz, amp, state, phase, max_stretch=top), step_hz
    while h > resolution_hz:
        h /= 2.0
        freqs = [best.freq_hz - h, best.freq_hz + h]
        for f, (a, _, s, p, top) in zip(freqs, stepper.run(freqs, best.state, best.phase_rad,
                                                           tight), strict=True):
            if a > best.amplitude:
                best = _Point(f, a, s, p, max_stretch=top)
    return best, h


def branch_peak(
    model: ActuatorModel,
    dc_V: float,
    ac_V: float,
    damping: float,
    settings: SweepSettings | None = None,
    start: float = BRANCH_START,
    band: tuple[float, float] = BRANCH_BAND,
    step: float = BRANCH_STEP,
    resolution_hz: float = BRANCH_RESOLUTION_HZ,
    band_max: float = BRANCH_BAND_MAX,
    progress: Callable[[str], None] | None = None,
    stop_stretch: float | None = None,
) -> BranchPeak:
    """The resonance peak a bench sweep reaches, following each branch to its end.

    The like-with-like time-integrated oracle of harmonic balance's peak (the curve's
    maximum, a fold where the response is folded). A sweep up starts from rest at
    `start`·f_n and steps by `step`·f_n, each step from the state and drive phase the last
    one ended in; a jump down is bisected to `resolution_hz` (the peak is the last stable
    step: a hardening fold). If the largest amplitude of that sweep is where it started or
    where it jumped up (a softening curve: its maximum lies down along the branch it landed
    on), a sweep down follows that branch from there in the same way. The larger peak of
    the two wins; a peak without a jump is zoomed to `resolution_hz`. The dashpot is frozen
    at its relaxed state, as harmonic balance has it. `band` (× f_n) bounds both sweeps,
    but an up sweep still climbing at its upper end goes on up to `band_max`·f_n (the
    stretch limit, the Gent lock, stops it earlier with an error). `stop_stretch` (e.g.
    `statics.film_stretch_limit`): a step whose orbit reaches it ends the sweep with a
    `StretchLimitError` (the film tears on the branch; its peak is no actuator's), instead
    of following the branch on to the lock. `progress`, if given, gets one line per
    integrated step (a long sweep's log).
    """
    settings = settings or BRANCH_SETTINGS
    check_damping(damping)
    if damping <= 0:
        raise ModelError("branch sweep: without damping no step settles; give ζ_d > 0")
    if not (math.isfinite(ac_V) and ac_V > 0):
        raise ModelError(f"branch sweep: Φ_AC {ac_V!r} V must be > 0 (nothing drives it)")
    lo, hi = band
    if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo < start < hi):
        raise ModelError(f"branch sweep: need 0 < band low < start < band high (× f_n), got "
                         f"band {band!r}, start {start!r}")
    if not (math.isfinite(band_max) and band_max >= hi):
        raise ModelError(f"branch sweep: band_max {band_max!r} (× f_n) must be a finite "
                         f"number >= the band's upper end {hi!r}")
    if not (math.isfinite(step) and 0 < step <= 0.1):
        raise ModelError(f"branch sweep: step {step!r} (× f_n) must be in (0, 0.1]")
    stepper = _Stepper(model, dc_V, ac_V, damping, settings, progress)
    f_n = stepper.start.omega_n_rad_s / (2.0 * math.pi)
    step_hz = step * f_n
    if not (math.isfinite(resolution_hz) and 0 < resolution_hz < step_hz):
        raise ModelError(f"branch sweep: resolution {resolution_hz!r} Hz must be > 0 and "
                         f"below the coarse step {step_hz:.4g} Hz")
    band_hz = (lo * f_n, hi * f_n)
    f0 = start * f_n
    (amp, _, state, phase, top), = stepper.run([f0], stepper.rest(), 0.0)
    up = _leg(stepper, _Point(f0, amp, state, phase, max_stretch=top), 1.0, step_hz, band_hz,
              resolution_hz, beyond_hz=band_max * f_n, stop_stretch=stop_stretch)
    legs = [up]
    top = up.points[int(np.argmax([p.amplitude for p in up.points]))]
    if top is up.points[0] or top.climbed:
        legs.append(_leg(stepper, top, -1.0, step_hz, band_hz, resolution_hz,
                         stop_stretch=stop_stretch))
    peaks = [_peak_of(stepper, leg, step_hz, resolution_hz) for leg in legs]
    found = [p for p in peaks if p is not None]
    if not found:
        ends = "; ".join(
            f"{leg.direction} leg: largest amplitude {top.amplitude:.4g} at {top.freq_hz:.5g} Hz"
            f", ended at {leg.points[-1].freq_hz:.5g} Hz ({leg.points[-1].freq_hz / f_n:.3g} f_n)"
            for leg in legs for top in [max(leg.points, key=lambda p: p.amplitude)])
        raise ModelError(f"branch sweep ({model.name}): no peak between {band_hz[0]:.4g} and "
                         f"{max(band_hz[1], band_max * f_n):.4g} Hz at {dc_V:g} V DC + "
                         f"{ac_V:g} V AC ({ends})")
    best = max(found, key=lambda p: p[0].amplitude)
    point, direction, res, jump = best
    return BranchPeak(
        freq_hz=point.freq_hz, amplitude=point.amplitude, direction=direction,
        jumped=jump is not None, resolution_hz=res,
        jump_to_hz=None if jump is None else jump.to_hz,
        amplitude_after=None if jump is None else jump.amplitude_after,
        jumps=tuple(j for leg in legs for _, j in leg.jumps), steps=stepper.steps,
        unsettled=stepper.unsettled, max_stretch=point.max_stretch,
    )


def _peak_of(stepper: _Stepper, leg: _Leg, step_hz: float, resolution_hz: float
             ) -> tuple[_Point, str, float, Jump | None] | None:
    """The leg's peak: a fold (largest amplitude right before a jump down), an ordinary
    maximum inside the leg (zoomed), or None (at the leg's start or its band end)."""
    amps = [p.amplitude for p in leg.points]
    i = int(np.argmax(amps))
    for at, jump in leg.jumps:
        if at == i and jump.amplitude_after < jump.amplitude_before:
            return leg.points[i], leg.direction, abs(jump.to_hz - jump.from_hz), jump
    if 0 < i < len(leg.points) - 1:
        point, res = _zoom(stepper, leg.points[i], step_hz, resolution_hz)
        return point, leg.direction, res, None
    return None
