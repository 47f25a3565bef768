"""Sweep plans: generators of point requests, stepped (uniform grid) or adaptive.

A plan yields `PointRequest`s and is sent back each measured `Point` (bluesky-style), so
an adaptive plan can decide where to measure next from what it has seen. Per point:

- settle for max(min time, min cycles, k·Q/(πf_r)) — the resonator's amplitude envelope
  decays with τ = Q/(πf_r) (anchors.md §2.1) — then the engine continues until successive
  lock-in estimates agree (a data-driven check, R&S/SR1 style), up to a maximum;
- integrate whole cycles until the relative standard error meets a target, between a
  minimum and a maximum time (SR785 / ZI rules).

The adaptive plan: an SR785-style coarse pass whose step grows where the response is flat
and shrinks where it changes, a dense cluster around the model-predicted resonance, then
rounds of points around the fitted peak until the fit locates it to the requested
resolution.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Generator, Iterable
from dataclasses import dataclass, field

import numpy as np

from labrig.measure.fit import FitError, ResonanceFit, fit_points
from labrig.session.records import Point


@dataclass(frozen=True)
class SettleRules:
    min_s: float = 0.1
    min_cycles: float = 10.0
    ring_constants: float = 5.0  # k in k·Q/(πf_r): residual e^{-k} of a transient
    converge_tol: float = 0.02  # successive amplitude estimates agree within this fraction
    max_s: float = 5.0


@dataclass(frozen=True)
class IntegrateRules:
    min_s: float = 0.1
    min_cycles: float = 10.0
    target_rel_stderr: float = 0.01
    max_s: float = 2.0


@dataclass(frozen=True)
class SweepSettings:
    dc_V: float
    ac_V: float
    start_hz: float
    stop_hz: float
    points: int = 50
    spacing: str = "linear"  # or "log"
    mode: str = "uniform"  # or "adaptive"
    settle: SettleRules = field(default_factory=SettleRules)
    integrate: IntegrateRules = field(default_factory=IntegrateRules)
    resolution_hz: float = 0.05  # adaptive: stop refining when f_r is known this well
    max_points: int = 120  # adaptive: never more than this
    #: adaptive: where the plan expects the resonance (e.g. a tracking run's f_r or a
    #: refitted model's prediction) instead of the model's prediction; None: the model's
    start_resonance_hz: float | None = None
    #: adaptive: a first pass that sees no peak inside [start_hz, stop_hz] (its largest
    #: response at an edge) searches this far beyond that edge (Hz; 0: never). Cut to
    #: what the bench allows at the sweep's drive before the run, and recorded so.
    search_span_hz: float = 100.0
    #: adaptive: the low edge's own span (Hz; None: `search_span_hz`, as a session
    #: recorded before the two spans were separate searched). Each edge's span is cut by
    #: its own limit before the run (labrig.measure.sweep_limits) and both are recorded, so
    #: a window whose top is at the bench's limit still searches below its bottom.
    search_span_low_hz: float | None = None

    def span_beyond(self, side: str) -> float:
        """How far the search may step beyond the window's `side` ("high", "low") edge."""
        if side == "low" and self.search_span_low_hz is not None:
            return self.search_span_low_hz
        return self.search_span_hz


@dataclass(frozen=True)
class PointRequest:
    """What the engine should measure next and how long it may take."""

    freq_hz: float
    dc_V: float
    ac_V: float
    settle_s: float
    max_settle_s: float
    converge_tol: float
    min_integrate_s: float
    max_integrate_s: float
    target_rel_stderr: float
    reason: str = "grid"  # grid, coarse, model, search, refine


Plan = Generator[PointRequest, Point | None, None]


@dataclass(frozen=True)
class Resonator:
    """What the plan assumes of the actuator: resonance and Q (from the model or a fit)."""

    resonance_hz: float
    q: float

    @property
    def linewidth_hz(self) -> float:
        return self.resonance_hz / self.q


def settle_time(
    freq_hz: float, rules: SettleRules, resonator: Resonator, check_s: float = 0.0
) -> float:
    """The fixed wait before the data-driven check: the largest rule, capped so that the
    check (`check_s`: its two lock-in windows) still fits within `rules.max_s` (never below
    `rules.min_s`; `sweep_config` refuses rules where min_s and the check do not fit).

    Without that room the check could never compare two estimates and every such point
    would warn "not settled" whatever the data: at 1 Hz ten cycles (10 s) is capped to the
    5 s maximum, and the first 2 s window already ends past it. The cap costs nothing
    physically: the resonator's transient decays with τ = Q/(πf_r) (13 ms on the virtual
    bench), the creeping level is the lock-in's trend column, and the check itself says
    whether the amplitude has settled.
    """
    ring = rules.ring_constants * resonator.q / (math.pi * resonator.resonance_hz)
    cap = max(rules.min_s, rules.max_s - check_s)  # an explicit minimum is kept
    return min(cap, max(rules.min_s, rules.min_cycles / freq_hz, ring))


def integrate_time(freq_hz: float, rules: IntegrateRules) -> float:
    return min(rules.max_s, max(rules.min_s, rules.min_cycles / freq_hz))


def request(
    settings: SweepSettings, freq_hz: float, resonator: Resonator, reason: str
) -> PointRequest:
    s, i = settings.settle, settings.integrate
    window_s = integrate_time(freq_hz, i)
    return PointRequest(
        freq_hz=float(freq_hz),
        dc_V=settings.dc_V,
        ac_V=settings.ac_V,
        settle_s=settle_time(freq_hz, s, resonator, check_s=2 * window_s),
        max_settle_s=s.max_s,
        converge_tol=s.converge_tol,
        min_integrate_s=window_s,
        max_integrate_s=i.max_s,
        target_rel_stderr=i.target_rel_stderr,
        reason=reason,
    )


def grid(settings: SweepSettings) -> np.ndarray:
    if settings.spacing == "log":
        return np.geomspace(settings.start_hz, settings.stop_hz, settings.points)
    return np.linspace(settings.start_hz, settings.stop_hz, settings.points)


def uniform_plan(settings: SweepSettings, resonator: Resonator) -> Plan:
    """Every grid frequency in order."""
    for f in grid(settings):
        yield request(settings, f, resonator, "grid")


def adaptive_plan(settings: SweepSettings, resonator: Resonator) -> Plan:
    """Coarse SR785-style pass, model cluster, then refinement around the fitted peak.

    The cluster is measured from low to high about the model's prediction, or from the
    centre outwards about a given start (`start_resonance_hz`: a tracking run's f_r, a
    refitted film's prediction), where the peak's own points matter first."""
    measured: list[Point] = []
    lo, hi = settings.start_hz, settings.stop_hz
    width = resonator.linewidth_hz
    offsets = (-3, -2, -1.5, -1, -0.5, -0.25, 0, 0.25, 0.5, 1, 1.5, 2, 3)
    if settings.start_resonance_hz is not None:  # a given start is trusted: centre first
        offsets = tuple(sorted(offsets, key=lambda k: (abs(k), k)))
    cluster = _cluster(resonator.resonance_hz, width, offsets, lo, hi)
    guard_lo, guard_hi = resonator.resonance_hz - 4 * width, resonator.resonance_hz + 4 * width

    def measure(f: float, reason: str) -> Generator[PointRequest, Point | None, None]:
        if len(measured) >= settings.max_points or _near(f, measured, width / 40):
            return
        point = yield request(settings, f, resonator, reason)
        if point is not None:
            measured.append(point)

    # 1. coarse pass, step adapted to how fast the response changes
    step = (hi - lo) / 24
    f = lo
    while f <= hi + 1e-9:
        if not guard_lo <= f <= guard_hi:
            yield from measure(f, "coarse")
            if len(measured) >= 2:
                a, b = measured[-2].amplitude_m, measured[-1].amplitude_m
                change = abs(b - a) / max(a, b, 1e-30)
                if change < 0.1:
                    step = min(step * 1.6, (hi - lo) / 8)
                elif change > 0.3:
                    step = max(step / 2, width / 2)
        f += step
    # 2. dense cluster around the model's prediction
    for f in cluster:
        yield from measure(f, "model")
    # a range beside the prediction (inside its guard band, outside the cluster) has had no
    # point yet: give it a plain coarse grid, so the refinement has something to start from
    if not measured:
        for f in np.linspace(lo, hi, 12):
            yield from measure(float(f), "coarse")
    # 3. a first pass whose largest response is at an edge of the window has not seen the
    #    peak (a film the model does not know): search beyond that edge
    side = _edge(measured, lo, hi, settings.ac_V)
    if side is not None and settings.span_beyond(side) > 0:
        reached = yield from _search(
            side, lo, hi, settings, resonator, measured, lambda f: measure(f, "search")
        )
        lo, hi = (lo, max(hi, reached)) if side == "high" else (min(lo, reached), hi)
    # 4. refine around the fitted peak until it is located well enough
    #    (the first round always runs: real data need not follow the SDOF shape)
    #    A peak more than a linewidth from where the cluster was planned has been crossed
    #    densely only once (by the first round): a second round crosses it again, so the
    #    fit can tell the film's creep from the response's shape.
    for round_ in range(4):
        fit = _try_fit(measured, settings.ac_V)
        if fit is None:
            peak = max(measured, key=lambda p: p.amplitude_m).frequency_Hz
            targets = _cluster(peak, width, (-1, -0.5, -0.25, 0.25, 0.5, 1), lo, hi)
        else:
            crossed = abs(fit.resonance_Hz - resonator.resonance_hz) <= width
            located = fit.resonance_stderr_Hz <= settings.resolution_hz
            if located and round_ >= (1 if crossed else 2):
                return
            fit_width = fit.resonance_Hz / fit.q
            targets = _cluster(fit.resonance_Hz, fit_width, REFINE_OFFSETS[round_ % 2], lo, hi)
        before = len(measured)
        for f in targets:
            yield from measure(f, "refine")
        if len(measured) == before:
            return


#: Refinement rounds' points about the fitted peak, in its linewidths; alternate rounds
#: interleave, so that a second round measures new frequencies (a point within 1/40 of a
#: linewidth of one already measured is not measured again).
REFINE_OFFSETS = (
    (-0.5, -0.25, -0.1, 0.0, 0.1, 0.25, 0.5),
    (-0.4, -0.18, -0.05, 0.05, 0.18, 0.4),
)
#: The search's step, in linewidths f/Q (the tracker's coarse search's, decision 0039: the
#: grid's best point is at most 0.2 linewidth off the peak, within 8 % of its amplitude).
SEARCH_STEP_LINEWIDTHS = 0.4
#: The search has passed the peak once the response falls below this of its largest.
SEARCH_FALL = 0.7


def lowest_hz(settings: SweepSettings) -> float:
    """The lowest frequency the lock-in resolves: two periods of f in the longest window."""
    return 2.0 / settings.integrate.max_s


def _edge(measured: list[Point], lo: float, hi: float, ac_V: float) -> str | None:
    """ "high" or "low" when the largest response is at that end of what was measured (or
    the fit puts the resonance beyond that end of the window); None when the peak is
    inside."""
    if len(measured) < 2:
        return None
    ordered = sorted(measured, key=lambda p: p.frequency_Hz)
    top = max(range(len(ordered)), key=lambda i: ordered[i].amplitude_m)
    fit = _try_fit(measured, ac_V)
    if top == len(ordered) - 1 or (fit is not None and fit.resonance_Hz > hi):
        return "high"
    if top == 0 or (fit is not None and fit.resonance_Hz < lo):
        return "low"
    return None


def _search(
    side: str,
    lo: float,
    hi: float,
    settings: SweepSettings,
    resonator: Resonator,
    measured: list[Point],
    measure: Callable[[float], Generator[PointRequest, Point | None, None]],
) -> Generator[PointRequest, Point | None, float]:
    """Step beyond the window's `side` edge in `SEARCH_STEP_LINEWIDTHS` (the linewidth
    f/Q at constant Q grows with f) until the response falls below `SEARCH_FALL` of the
    largest seen (the peak is passed) or that edge's span (`span_beyond`) is reached;
    returns the last frequency measured (the window's new edge)."""
    sign = 1.0 if side == "high" else -1.0
    edge = hi if side == "high" else lo
    span = settings.span_beyond(side)
    limit = hi + span if side == "high" else max(lowest_hz(settings), lo - span)
    best = max(p.amplitude_m for p in measured)
    f, reached = edge, edge
    while True:
        f += sign * SEARCH_STEP_LINEWIDTHS * resonator.linewidth_hz * f / resonator.resonance_hz
        if sign * (f - limit) > 1e-9:
            return reached
        before = len(measured)
        yield from measure(f)
        if len(measured) >= settings.max_points:  # the point cap
            return f if len(measured) > before else reached
        reached = f
        if len(measured) == before:  # next to a point already measured
            continue
        amplitude = measured[-1].amplitude_m
        if amplitude > best:
            best = amplitude
        elif amplitude < SEARCH_FALL * best:
            return reached


#: Points an adaptive plan is planned with: its coarse pass and the clusters near f_r.
ADAPTIVE_COARSE_POINTS = 25
ADAPTIVE_CLUSTER_POINTS = 20


def planned_points(settings: SweepSettings) -> int:
    """How many points the plan is expected to measure (exact for a uniform grid)."""
    if settings.mode == "uniform":
        return settings.points
    return ADAPTIVE_COARSE_POINTS + ADAPTIVE_CLUSTER_POINTS


def estimate_duration(
    settings: SweepSettings,
    resonator: Resonator,
    block_s: float = 0.1,
    latency_s: float = 0.3,
    ramp_V_per_s: float | None = None,
) -> float:
    """Seconds of DAQ time the plan is expected to take, as the engine measures a point.

    Per point: the write-ahead latency before the new drive reaches the read side, the
    settle time, then at least two integration windows (the data-driven settling check
    compares two estimates; the second starts the integration), each rounded up to whole
    blocks; plus the DC ramp up and down. A minimum: points that do not settle at once, or
    need longer to meet the uncertainty target, take more.
    """
    if settings.mode == "uniform":
        freqs: Iterable[float] = grid(settings)
    else:
        coarse = np.linspace(settings.start_hz, settings.stop_hz, ADAPTIVE_COARSE_POINTS)
        freqs = list(coarse) + [resonator.resonance_hz] * ADAPTIVE_CLUSTER_POINTS
    total = 0.0
    for f in freqs:
        r = request(settings, f, resonator, "estimate")
        total += latency_s + _blocks(r.settle_s, block_s) + 2 * _blocks(r.min_integrate_s, block_s)
    if ramp_V_per_s:
        total += 2 * settings.dc_V / ramp_V_per_s
    return total


def longest_duration(
    settings: SweepSettings,
    resonator: Resonator,
    block_s: float = 0.1,
    latency_s: float = 0.3,
    ramp_V_per_s: float | None = None,
) -> float:
    """An upper bound on the plan's DAQ time: every point settles and integrates for its
    longest allowed time (plus one window of the settling check), as many points as the
    plan may take (the grid, or an adaptive plan's `max_points`), and the DC ramps."""
    n = settings.points if settings.mode == "uniform" else settings.max_points
    freqs = grid(settings) if settings.mode == "uniform" else [settings.start_hz]
    worst = 0.0
    for f in freqs:
        r = request(settings, f, resonator, "estimate")
        worst = max(
            worst,
            latency_s
            + _blocks(r.max_settle_s, block_s)
            + _blocks(r.max_integrate_s, block_s)
            + _blocks(r.min_integrate_s, block_s),
        )
    total = n * worst
    if ramp_V_per_s:
        total += 2 * settings.dc_V / ramp_V_per_s
    return total


def _blocks(seconds: float, block_s: float) -> float:
    return math.ceil(seconds / block_s - 1e-9) * block_s


def _cluster(
    center: float, width: float, offsets: Iterable[float], lo: float, hi: float
) -> list[float]:
    return [center + k * width for k in offsets if lo <= center + k * width <= hi]


def _near(f: float, points: list[Point], tol: float) -> bool:
    return any(abs(p.frequency_Hz - f) < tol for p in points)


def _try_fit(points: list[Point], ac_V: float) -> ResonanceFit | None:
    try:
        return fit_points(points, ac_V, end_mass_kg=1.0, paper_mass_kg=1.0)
    except FitError:
        return None
