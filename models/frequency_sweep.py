"""Numerical stepped-sine sweep (the paper's Fig. 4, model.md §4 item 4).

For each drive frequency the equation of motion is integrated from the static equilibrium
(`models.dynamics`) under Φ_DC + Φ_AC sin 2πft, window after window, until the amplitude has
converged; then the amplitude is half of (max − min) of λ over one period of the sub-harmonic
(two drive periods, the paper's definition) and the harmonic amplitudes at f/2, f and 2f are
read from the same samples.

Measurement. Each window's last two drive periods are sampled at exactly `2·S` points; the
extrema are refined by a local quartic through five samples, so the amplitude is measured
to about 1e-8 relative, below the tightest convergence tolerance; the harmonic amplitudes
come from the FFT of the same samples.

Convergence. The window is one decay time 1/(ζ_d ω_n), but at least the four drive periods
(at the batch's lowest frequency) a measurement needs (`window_s`, `sample_times`).
With the full model the dashpot creeps (time constant ≈ 55 s), so the steady amplitude
itself drifts slowly at a near-constant rate; the decaying transient is therefore judged by
the second difference of the window amplitudes, which removes a constant drift. A frequency
has converged when the last two second differences are below `amplitude_rtol`·amplitude.
All frequencies of a batch are measured in the same final window, so the dashpot has crept
equally for all of them and the response curve stays smooth. Without damping the transient
never decays: that is reported (`converged = False`, or `NoConvergenceError` for the
resonance), never hidden.

Resonance: a coarse grid around the small-signal frequency, then zoomed grids around the
largest amplitude until the spacing is below `freq_tol_hz`, then the vertex of the parabola
through the top three points. Each level's frequencies are split between `workers`
processes (two cores); if a process pool cannot be started the sweep runs serially.
"""

from __future__ import annotations

import logging
import math
import os
from collections.abc import Sequence
from concurrent.futures import Executor, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, replace

import numpy as np

from labrig.models.dynamics import (
    SineBatch,
    StartState,
    beyond_film,
    check_damping,
    integrate_batch,
    start_state,
)
from labrig.models.errors import ModelError, NoConvergenceError
from labrig.models.methods import OperatingPoint, register_method
from labrig.models.protocol import ActuatorModel
from labrig.models.resonance import Resonance

log = logging.getLogger(__name__)

#: Longest run per frequency without damping (the transient never decays; this only bounds
#: how long the sweep tries before it says so).
UNDAMPED_DURATION_S = 2.0
#: Longest run with damping, in decay times 1/(ζ_d ω_n): e⁻⁴⁰ is beyond any tolerance.
MAX_DECAY_TIMES = 40.0
#: Fewest windows before a frequency may count as converged (two second differences).
MIN_WINDOWS = 4
#: The resonance search: the first grid spans ±this fraction of the small-signal frequency,
#: and the peak may move at most to these multiples of it before the search gives up.
SEARCH_HALF_SPAN = 0.12
SEARCH_BOUNDS = (0.6, 1.8)
#: Convergence tolerance of the coarse levels, which only have to locate the peak to within
#: a grid spacing (the next level spans ±2 spacings).
COARSE_AMPLITUDE_RTOL = 1e-3
#: A smooth top has drops to its two neighbours within 1:9 of each other (vertex within
#: ±half a spacing); far more lopsided, the amplitude jumps there (a fold of the response).
JUMP_DROP_RATIO = 0.02


@dataclass(frozen=True)
class SweepSettings:
    """Accuracy and cost knobs of the numerical sweep."""

    rtol: float = 1e-8
    atol: float = 1e-10
    amplitude_rtol: float = 1e-4
    samples_per_period: int = 64
    freq_tol_hz: float = 0.05
    points_per_level: int = 32
    workers: int = 2
    undamped_duration_s: float = UNDAMPED_DURATION_S

    def __post_init__(self) -> None:
        # The measurement needs its padding, the FFT bin at 2f and a Nyquist margin.
        if self.samples_per_period < 8:
            raise ModelError(f"sweep: samples_per_period {self.samples_per_period!r} must be "
                             ">= 8")
        for name in ("rtol", "atol", "amplitude_rtol", "freq_tol_hz", "undamped_duration_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ModelError(f"sweep: {name} {value!r} must be a finite number > 0")
        if self.points_per_level < 5 or self.workers < 1:
            raise ModelError("sweep: points_per_level must be >= 5 and workers >= 1")


#: How a sweep's warning begins where its peak is a jump (the amplitude drops off a branch
#: there, rather than turning over: a basin's edge where the response folds).
JUMP_WARNING = "peak at a jump of the response (hysteresis)"

#: The reference of every comparison: the full model at tight tolerances.
REFERENCE_SETTINGS = SweepSettings(
    rtol=1e-10, atol=1e-12, amplitude_rtol=1e-6, freq_tol_hz=0.005
)


@dataclass(frozen=True)
class SweepPoint:
    """The steady response at one drive frequency."""

    freq_hz: float
    amplitude: float  # ½(max − min) of λ
    harmonic_f: float  # amplitude of the component at f
    harmonic_2f: float
    harmonic_half: float  # at f/2 (sub-harmonic)
    mean_stretch: float
    min_stretch: float
    max_stretch: float
    settle_s: float  # simulated time until convergence (or until the run stopped)
    converged: bool


@dataclass(frozen=True)
class SweepResult:
    """A numerical sweep: the points in increasing frequency and how they were obtained."""

    model: str
    dc_V: float
    ac_V: float
    damping: float
    settings: SweepSettings
    points: tuple[SweepPoint, ...]
    omega_n_rad_s: float
    workers_used: int
    warnings: tuple[str, ...] = ()

    @property
    def freq_hz(self) -> np.ndarray:
        return np.array([p.freq_hz for p in self.points])

    @property
    def amplitude(self) -> np.ndarray:
        return np.array([p.amplitude for p in self.points])


@dataclass(frozen=True)
class SweepResonance:
    """The refined peak of a numerical sweep and every level's points."""

    freq_hz: float
    amplitude: float
    levels: tuple[SweepResult, ...]
    warnings: tuple[str, ...]


# -- one batch: several frequencies integrated together -----------------------------------
def _measure(lam: np.ndarray, drift: float = 0.0
             ) -> tuple[float, float, float, float, float, float, float]:
    """(amplitude, |f/2|, |f|, |2f|, min, max, mean) of one sub-harmonic period of samples.

    `lam` holds one sub-harmonic period (two drive periods, starting at a whole number of
    drive periods) plus `_PAD` samples on either side. `drift` is the slow change of the
    mean per sample (the dashpot creep, measured between windows): it is removed first, so
    that the extrema do not depend on which of the two periods they fall in (with a
    drifting mean, ½(max − min) would jump by the drift over one period wherever the
    extremum changes period, a step in f that misplaces a flat peak). In steady state the
    extrema then sit at fixed phases and the amplitude changes smoothly from window to
    window. The extrema are refined by a quartic through their five neighbouring samples,
    never across the seam of a periodic wrap.
    """
    if drift:
        lam = lam - drift * (np.arange(lam.size) - 0.5 * (lam.size - 1))
    core = lam[_PAD:-_PAD]
    mags = 2.0 * np.abs(np.fft.rfft(core)) / len(core)
    hi = _local_extremum(lam, _PAD + int(np.argmax(core)), maximum=True)
    lo = _local_extremum(lam, _PAD + int(np.argmin(core)), maximum=False)
    return (0.5 * (hi - lo), float(mags[1]), float(mags[2]), float(mags[4]), lo, hi,
            float(core.mean()))


_PAD = 2
_OFFSETS = np.arange(-_PAD, _PAD + 1)
#: Maps five samples at offsets −2..2 to the coefficients of their interpolating quartic.
_QUARTIC = np.linalg.inv(np.vander(_OFFSETS.astype(float), 5, increasing=True))


def _local_extremum(y: np.ndarray, i: int, maximum: bool) -> float:
    """Extremum of the quartic through y[i-2..i+2], searched within ±1 sample of i."""
    c = _QUARTIC @ y[i + _OFFSETS]
    x = 0.0
    for _ in range(8):  # Newton on the slope, from the sample itself
        slope = c[1] + x * (2 * c[2] + x * (3 * c[3] + x * 4 * c[4]))
        curve = 2 * c[2] + x * (6 * c[3] + x * 12 * c[4])
        if curve == 0.0:
            break
        step = slope / curve
        x = min(1.0, max(-1.0, x - step))
        if abs(step) < 1e-12:
            break
    value = c[0] + x * (c[1] + x * (c[2] + x * (c[3] + x * c[4])))
    return float(max(value, y[i]) if maximum else min(value, y[i]))


#: Drive periods a window must hold at its lowest frequency besides the padding samples:
#: the two measured periods, the period left free before the window's end, and the up to
#: one period lost by locking the block to whole periods (see `sample_times`).
WINDOW_PERIODS = 4


def window_s(freqs_hz: np.ndarray, damping: float, omega_n: float,
             samples_per_period: int) -> float:
    """Length of one settling window: one decay time, but never too short to measure in.

    Every frequency's sample block (`sample_times`) must lie inside the window. That needs
    WINDOW_PERIODS + PAD/S drive periods at the lowest frequency; one more PAD/S is kept
    as margin against rounding. At ζ_d >= 0.04 the decay time 1/(ζ_d ω_n) is shorter
    than that, so this floor sets the window.
    """
    f_min = float(np.min(freqs_hz))
    floor = (WINDOW_PERIODS + 2.0 * _PAD / samples_per_period) / f_min
    if damping > 0:
        return max(floor, 1.0 / (damping * omega_n))
    return max(floor, 16.0 / f_min)


def sample_times(t1_s: float, freqs_hz: np.ndarray, samples_per_period: int) -> np.ndarray:
    """Per frequency, the times (n, 2·S + 2·PAD) at which a window ending at `t1_s` is measured.

    Two whole drive periods, S samples each, starting at a whole number K − 2 of periods
    counted from t = 0 (so every window samples the same drive phases), ending at period
    K = floor(t1·f) − 1, about a period before the window's end; PAD more samples on each
    side for the extremum refinement. With a window of `window_s` they all lie inside it.
    """
    f = np.asarray(freqs_hz, dtype=float)[:, None]
    s = samples_per_period
    offsets = (np.arange(-_PAD, 2 * s + _PAD)[None, :] - 2 * s) / (s * f)
    return (np.floor(t1_s * f) - 1.0) / f + offsets


def run_batch(
    model: ActuatorModel,
    dc_V: float,
    ac_V: float,
    damping: float,
    freqs_hz: Sequence[float],
    settings: SweepSettings,
    start: StartState | None = None,
) -> list[SweepPoint]:
    """Integrate every frequency from the equilibrium until all amplitudes have converged."""
    return settle(model, dc_V, ac_V, damping, freqs_hz, settings, start).points


@dataclass(frozen=True)
class Settled:
    """A batch run to its steady state: the points, and where each trajectory ended."""

    points: list[SweepPoint]
    end_state: np.ndarray  # [λ (n), λ̇ (n), ζ (n)]
    end_phase_rad: np.ndarray  # the drive phase ωt + φ0 at the end, mod 2π (n,)


def settle(
    model: ActuatorModel,
    dc_V: float,
    ac_V: float,
    damping: float,
    freqs_hz: Sequence[float],
    settings: SweepSettings,
    start: StartState | None = None,
    y0: np.ndarray | None = None,
    phase_rad: np.ndarray | None = None,
    creep: bool = True,
) -> Settled:
    """Integrate every frequency until all amplitudes have converged.

    Each trajectory starts from the equilibrium, or from `y0` ([λ, λ̇, ζ] of all n) under
    the drive Φ_DC + Φ_AC sin(2πft + φ0) with φ0 = `phase_rad`: a stepped sweep hands the
    end state and phase of one step to the next, so the drive stays continuous.
    With `creep` (a live dashpot) a constant drift of the amplitude is allowed (second
    differences); without, the amplitude itself must stop changing (first differences),
    which also catches the slow drift of a trajectory passing a fold's ghost.
    """
    f = np.asarray(freqs_hz, dtype=float)
    n = len(f)
    start = start_state(model, dc_V) if start is None else start
    omega_n = start.omega_n_rad_s
    s = settings.samples_per_period
    window = window_s(f, damping, omega_n, s)
    max_t = (MAX_DECAY_TIMES / (damping * omega_n) if damping > 0
             else settings.undamped_duration_s)
    m = 2 * s + 2 * _PAD
    if y0 is None:
        y = np.concatenate([np.full(n, start.stretch), np.zeros(n), np.full(n, start.zeta)])
    else:
        y = np.asarray(y0, dtype=float).copy()
        if y.shape != (3 * n,):
            raise ModelError(f"sweep: start state of shape {y.shape}, need ({3 * n},)")
    phase = np.zeros(n) if phase_rad is None else np.asarray(phase_rad, dtype=float)
    omega = 2.0 * math.pi * f

    voltage = SineBatch(float(dc_V), float(ac_V), omega, phase)
    labels = tuple(f"{x:.4g} Hz" for x in f)
    history: list[np.ndarray] = []  # per window, (n, 7) of `_measure`
    stamps: list[np.ndarray] = []  # per window, the time each frequency was measured at
    means: list[np.ndarray] = []  # per window, the raw mean stretch of each frequency
    t0 = 0.0
    converged = np.zeros(n, dtype=bool)
    while True:
        t1 = t0 + window
        times = sample_times(t1, f, s)  # (n, m)
        t_eval, inverse = np.unique(times.ravel(), return_inverse=True)
        seg = integrate_batch(
            model, voltage, y, (t0, t1), t_eval, start.damping_rate_per_s(damping),
            start.limits, settings.rtol, settings.atol, max_step_s=1.0 / (8.0 * f.max()),
            labels=labels,
        )
        lam = seg.y[:n][np.arange(n)[:, None], inverse.reshape(n, m)]
        stamps.append(times[:, _PAD])
        means.append(lam[:, _PAD:-_PAD].mean(axis=1))
        # The slow drift of the mean since the last window, per sample (zero at first).
        drift = (np.zeros(n) if len(means) < 2 else
                 (means[-1] - means[-2]) / ((stamps[-1] - stamps[-2]) * s * f))
        measured = np.array([_measure(lam[i], drift[i]) for i in range(n)])  # (n, 7)
        history.append(measured)
        y, t0 = seg.end_state, t1
        if len(history) >= MIN_WINDOWS:
            amps = np.array([h[:, 0] for h in history[-MIN_WINDOWS:]])  # (4, n)
            change = (_transient(amps, np.array(stamps[-MIN_WINDOWS:]), window) if creep
                      else np.abs(np.diff(amps[1:], axis=0)).max(axis=0))
            converged = change <= settings.amplitude_rtol * amps[-1]
            if converged.all() or t1 >= max_t:
                break
    last = history[-1]
    points = [
        SweepPoint(
            freq_hz=float(f[i]), amplitude=float(last[i, 0]), harmonic_half=float(last[i, 1]),
            harmonic_f=float(last[i, 2]), harmonic_2f=float(last[i, 3]),
            mean_stretch=float(last[i, 6]), min_stretch=float(last[i, 4]),
            max_stretch=float(last[i, 5]), settle_s=t0, converged=bool(converged[i]),
        )
        for i in range(n)
    ]
    return Settled(points, y, np.mod(omega * t0 + phase, 2.0 * math.pi))


def _transient(amps: np.ndarray, stamps: np.ndarray, window: float) -> np.ndarray:
    """Largest change of the amplitude's rate between windows, times the window (n,).

    A constant drift (the dashpot creep) has a constant rate and drops out exactly, even
    though the measurement times, locked to whole drive periods, are not evenly spaced.
    """
    rates = np.diff(amps, axis=0) / np.diff(stamps, axis=0)
    return np.abs(np.diff(rates, axis=0)).max(axis=0) * window


# -- sweeps: batches spread over processes --------------------------------------------------
def _chunks(freqs: np.ndarray, parts: int) -> list[np.ndarray]:
    """Contiguous chunks (similar frequencies share a batch: the window fits them all)."""
    parts = max(1, min(parts, len(freqs)))
    return [c for c in np.array_split(freqs, parts) if len(c)]


def _group(freqs: np.ndarray, max_ratio: float = 1.25, max_size: int = 32) -> list[np.ndarray]:
    """Split sorted frequencies into groups spanning at most `max_ratio` (wide sweeps)."""
    groups: list[list[float]] = [[]]
    for x in freqs:
        g = groups[-1]
        if g and (x > max_ratio * g[0] or len(g) >= max_size):
            groups.append([])
        groups[-1].append(float(x))
    return [np.array(g) for g in groups if g]


class _Runner:
    """Runs batches in a process pool of `workers` (or serially) for one sweep."""

    def __init__(self, workers: int, executor: Executor | None = None) -> None:
        self.workers = max(1, min(int(workers), os.cpu_count() or 1))
        self._own = executor is None and self.workers > 1
        self._executor = executor
        if self._own:
            try:
                self._executor = ProcessPoolExecutor(max_workers=self.workers)
            except (OSError, ValueError, NotImplementedError) as exc:
                log.warning("no process pool (%s): the sweep runs serially", exc)
                self._executor, self.workers, self._own = None, 1, False

    def map(self, model: ActuatorModel, op: tuple[float, float, float],
            batches: list[np.ndarray], settings: SweepSettings,
            start: StartState) -> list[SweepPoint]:
        dc_V, ac_V, damping = op
        if self._executor is not None and len(batches) > 1:
            try:
                futures = [self._executor.submit(run_batch, model, dc_V, ac_V, damping, b,
                                                 settings, start) for b in batches]
                return [p for fut in futures for p in fut.result()]
            except BrokenProcessPool as exc:
                log.warning("process pool broke (%s): continuing serially", exc)
                self.close()
                self._executor, self.workers = None, 1
        return [p for b in batches
                for p in run_batch(model, dc_V, ac_V, damping, b, settings, start)]

    def close(self) -> None:
        if self._own and self._executor is not None:
            self._executor.shutdown(wait=True, cancel_futures=True)
            self._executor = None

    def __enter__(self) -> _Runner:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _check_drive(model: ActuatorModel, ac_V: float, damping: float) -> float:
    check_damping(damping)
    if not math.isfinite(ac_V):
        raise ModelError(f"AC amplitude {ac_V!r} V is not a finite number")
    if ac_V == 0.0:
        raise ModelError(
            f"{model.name} model: Φ_AC = 0 V: nothing drives a response, so a sweep has no "
            "peak to find (the small-signal frequency is the Φ_AC → 0 limit)"
        )
    return float(ac_V)


def sweep(
    model: ActuatorModel,
    dc_V: float,
    ac_V: float,
    freqs_hz: Sequence[float],
    damping: float = 0.0,
    settings: SweepSettings | None = None,
    executor: Executor | None = None,
) -> SweepResult:
    """The steady response at each frequency (each run starts from the equilibrium)."""
    settings = settings or SweepSettings()
    _check_drive(model, ac_V, damping)
    freqs = np.sort(np.asarray(freqs_hz, dtype=float))
    if freqs.size == 0 or not np.all(np.isfinite(freqs)) or freqs[0] <= 0:
        raise ModelError("sweep frequencies must be finite and > 0")
    start = start_state(model, dc_V)
    with _Runner(settings.workers, executor) as runner:
        batches = [c for g in _group(freqs) for c in _chunks(g, runner.workers)]
        points = runner.map(model, (dc_V, ac_V, damping), batches, settings, start)
        used = runner.workers
    return _result_of(model, dc_V, ac_V, damping, settings, points, start, used)


def _result_of(model: ActuatorModel, dc_V: float, ac_V: float, damping: float,
               settings: SweepSettings, points: list[SweepPoint], start: StartState,
               workers: int) -> SweepResult:
    points = sorted(points, key=lambda p: p.freq_hz)
    warnings: list[str] = []
    unconverged = [p.freq_hz for p in points if not p.converged]
    if unconverged:
        warnings.append(
            f"amplitude not converged at {len(unconverged)} of {len(points)} frequencies "
            f"({'no damping: the transient never decays' if damping == 0 else 'run too short'})"
        )
    vlo, vhi = model.valid_range()
    lo = min(p.min_stretch for p in points)
    hi = max(p.max_stretch for p in points)
    if lo < vlo or hi > vhi:
        warnings.append(
            f"{model.name} model: stretch {lo:.4g}..{hi:.4g} leaves its valid range "
            f"[{vlo:.4g}, {vhi:.4g}]"
        )
    return SweepResult(model.name, float(dc_V), float(ac_V), float(damping), settings,
                       tuple(points), start.omega_n_rad_s, workers, tuple(warnings))


def find_resonance(
    model: ActuatorModel,
    dc_V: float,
    ac_V: float,
    damping: float,
    settings: SweepSettings | None = None,
    executor: Executor | None = None,
) -> SweepResonance:
    """The primary resonance: the refined frequency of the largest amplitude."""
    settings = settings or SweepSettings()
    _check_drive(model, ac_V, damping)
    start = start_state(model, dc_V)
    f_n = start.omega_n_rad_s / (2.0 * math.pi)
    lo, hi = (1.0 - SEARCH_HALF_SPAN) * f_n, (1.0 + SEARCH_HALF_SPAN) * f_n
    n = max(5, settings.points_per_level)
    levels: list[SweepResult] = []
    coarse = replace(settings, amplitude_rtol=max(settings.amplitude_rtol, COARSE_AMPLITUDE_RTOL))
    with _Runner(settings.workers, executor) as runner:
        while True:
            freqs = np.linspace(lo, hi, n)
            fine = freqs[1] - freqs[0] <= settings.freq_tol_hz  # the last level
            points = runner.map(model, (dc_V, ac_V, damping), _chunks(freqs, runner.workers),
                                settings if fine else coarse, start)
            level = _result_of(model, dc_V, ac_V, damping, settings, points, start,
                               runner.workers)
            levels.append(level)
            amps = level.amplitude
            i = int(np.argmax(amps))
            spacing = freqs[1] - freqs[0]
            if i in (0, n - 1):  # the peak lies beyond this grid: move the grid
                span = hi - lo
                lo, hi = (lo - 0.75 * span, lo + 0.25 * span) if i == 0 else (
                    hi - 0.25 * span, hi + 0.75 * span)
                if lo < SEARCH_BOUNDS[0] * f_n or hi > SEARCH_BOUNDS[1] * f_n:
                    raise NoConvergenceError(
                        f"{model.name} model: no resonance peak between "
                        f"{SEARCH_BOUNDS[0] * f_n:.4g} and {SEARCH_BOUNDS[1] * f_n:.4g} Hz at "
                        f"{dc_V:g} V DC, {ac_V:g} V AC (the amplitude keeps growing to the edge)"
                    )
                continue
            _require_converged(model, level, i)
            if spacing <= settings.freq_tol_hz:
                break
            lo, hi = freqs[i] - 2.0 * spacing, freqs[i] + 2.0 * spacing
    top = amps[i - 1 : i + 2]
    f_peak, a_peak = _parabola_peak(freqs[i - 1 : i + 2], top)
    warnings = list(dict.fromkeys(w for lev in levels for w in lev.warnings))
    drops = sorted((top[1] - top[0], top[1] - top[2]))
    if drops[0] < JUMP_DROP_RATIO * drops[1]:  # not a smooth top: the amplitude jumps here
        warnings.append(f"{JUMP_WARNING}: located only to ±{freqs[1] - freqs[0]:.2g} Hz")
    # beyond the film: at the equilibrium (its field), or where the orbit at the peak goes
    # (the largest stretch of the points the vertex was fitted to)
    warnings.extend(beyond_film(model, start, max(
        p.max_stretch for p in levels[-1].points[i - 1 : i + 2])))
    return SweepResonance(f_peak, a_peak, tuple(levels), tuple(warnings))


def _require_converged(model: ActuatorModel, level: SweepResult, i: int) -> None:
    near = level.points[max(0, i - 1) : i + 2]
    if not all(p.converged for p in near):
        raise NoConvergenceError(
            f"{model.name} model: the amplitude near {level.points[i].freq_hz:.4g} Hz did not "
            f"converge within {near[0].settle_s:.3g} s ("
            + ("no damping: the transient never decays" if level.damping == 0 else
               f"{MAX_DECAY_TIMES:g} decay times at ζ_d = {level.damping:g}; near a jump of "
               "the response the transient decays more slowly than the damping alone gives")
            + ")"
        )


def _parabola_peak(x: np.ndarray, y: np.ndarray) -> tuple[float, float]:
    """Vertex of the parabola through three points (x equally spaced)."""
    h = x[1] - x[0]
    curvature = y[0] - 2.0 * y[1] + y[2]
    if curvature >= 0:
        return float(x[1]), float(y[1])
    shift = 0.5 * h * (y[0] - y[2]) / curvature
    return float(x[1] + shift), float(y[1] - (y[2] - y[0]) ** 2 / (8.0 * curvature))


def sweep_resonance(
    model: ActuatorModel, op: OperatingPoint, settings: SweepSettings | None = None
) -> Resonance:
    """The `ode-sweep` resonance method: `find_resonance` as a `Resonance`."""
    found = find_resonance(model, op.dc_V, op.ac_V, op.damping, settings)
    top = found.levels[-1]
    note = (f"numerical sweep: Φ_AC = {op.ac_V:g} V, damping {op.damping:g}, settled "
            f"{max(p.settle_s for p in top.points):.3g} s per frequency, amplitude "
            f"{found.amplitude:.4g}")
    return resonance_at(model, op.dc_V, "ode-sweep", found.freq_hz, amplitude=found.amplitude,
                        stretch=float(np.mean([p.mean_stretch for p in top.points])),
                        warnings=(*found.warnings, note))


def resonance_at(model: ActuatorModel, dc_V: float, method: str, freq_hz: float,
                 **extra: object) -> Resonance:
    """A `Resonance` at a measured frequency, with both stiffness conventions."""
    omega_sq = (2.0 * math.pi * freq_hz) ** 2
    p = model.params
    return Resonance(dc_V=float(dc_V), method=method, model=model.name,
                     frequency_hz=float(freq_hz), stiffness_N_per_m=p.end_mass_kg * omega_sq,
                     stiffness_paper_N_per_m=p.actuator_mass_kg * omega_sq,
                     **extra)  # type: ignore[arg-type]


def reference_resonance(model: ActuatorModel, op: OperatingPoint,
                        executor: Executor | None = None) -> SweepResonance:
    """The comparison's reference: the sweep at `REFERENCE_SETTINGS` (use the full model)."""
    return find_resonance(model, op.dc_V, op.ac_V, op.damping, REFERENCE_SETTINGS, executor)


register_method("ode-sweep", sweep_resonance)
