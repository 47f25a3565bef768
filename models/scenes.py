"""Scenes: each use of the model states a time and an error budget; the cheapest fit wins.

"Model no more than a scene needs" (architecture.md). A scene names what it is for, how
long one answer may take, how far off it may be, and whether an answer from outside the
model's valid range is acceptable. `choose` takes measured rows (`models.comparison`:
each method and model's error against the reference and its compute time at operating
points) and returns the cheapest method whose measured error at the nearest measured
operating point is within the budget, and why. The error estimates are therefore
measurements, never guesses; `measurements_for` runs the comparison at an operating point
when no table is given.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from labrig.models.comparison import CompareSettings, MethodRow, measure
from labrig.models.errors import ModelError
from labrig.models.methods import OperatingPoint
from labrig.models.parameters import ActuatorParams

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Scene:
    """A use of the model and its budgets."""

    name: str
    purpose: str
    time_budget_s: float
    error_budget_Hz: float
    allow_outside_valid_range: bool = False
    methods: tuple[str, ...] | None = None  # None: any resonance method


SCENES: dict[str, Scene] = {
    s.name: s
    for s in (
        Scene("live-overlay", "predicted resonance drawn on the live spectrum at the GUI's "
              "30 Hz refresh; the spectrum's bins are 1 Hz wide", 1e-3, 1.0),
        Scene("sweep-planning", "centre and span of a stepped sweep before it runs; the fine "
              "region is ±5 Hz wide", 1.0, 1.0),
        Scene("virtual-bench", "the simulated plant's resonance must match the model it "
              "stands for; time integration only (a plant needs a time response)", 60.0, 0.5,
              methods=("ode-sweep",)),
        Scene("offline-analysis", "the model value a measured resonance is compared with in a "
              "report", 600.0, 0.05),
        Scene("safety-limits", "keep the drive away from a resonance that would reach the "
              "stretch limit; must not extrapolate", 0.1, 5.0),
    )
}


@dataclass(frozen=True)
class Candidate:
    """One measured method and model, judged against a scene's budgets."""

    method: str
    model: str
    error_Hz: float | None
    elapsed_s: float
    status: str
    verdict: str  # "fits", or why not


@dataclass(frozen=True)
class Choice:
    """The method a scene should use at an operating point, and why."""

    scene: str
    method: str | None
    model: str | None
    within_budget: bool
    estimated_error_Hz: float | None
    estimated_time_s: float | None
    measured_at: tuple[float, float, float]  # (dc_V, ac_V, damping) of the measurements used
    reason: str
    candidates: tuple[Candidate, ...]

    def as_dict(self) -> dict[str, object]:
        """JSON-ready form (no NaN or inf: absent values are null)."""
        return {
            "scene": self.scene, "method": self.method, "model": self.model,
            "within_budget": self.within_budget,
            "estimated_error_Hz": self.estimated_error_Hz,
            "estimated_time_s": self.estimated_time_s,
            "measured_at": {"dc_V": self.measured_at[0], "ac_V": self.measured_at[1],
                            "damping": self.measured_at[2]},
            "reason": self.reason,
            "candidates": [c.__dict__ for c in self.candidates],
        }


def scene(name: str) -> Scene:
    try:
        return SCENES[name]
    except KeyError:
        raise ModelError(f"unknown scene {name!r} (known: {', '.join(SCENES)})") from None


def nearest_rows(rows: Sequence[MethodRow], op: OperatingPoint) -> list[MethodRow]:
    """The rows measured at the operating point nearest `op`.

    First the measured damping nearest `op.damping` (each method's error changes with
    damping: at the bench's ζ_d = 0.05 the rows measured at 0.05 count, not those at 0.02);
    then, among those, |ΔΦ_DC|/1 kV + |ΔΦ_AC|/100 V (the resonance moves about 1 Hz per kV
    at these voltages, the amplitude with Φ_AC).
    """
    if not rows:
        raise ModelError("no measurements to choose from: run `labrig model compare` first")
    nearest = min(abs(r.damping - op.damping) for r in rows)
    same = [r for r in rows if math.isclose(abs(r.damping - op.damping), nearest, abs_tol=1e-12)]
    damping = min(r.damping for r in same)  # equally near above and below: the lighter
    same = [r for r in same if r.damping == damping]

    def distance(r: MethodRow) -> float:
        return abs(r.dc_V - op.dc_V) / 1000.0 + abs(r.ac_V - op.ac_V) / 100.0

    best = min(distance(r) for r in same)
    at = next(r for r in same if distance(r) == best)
    return [r for r in same if (r.dc_V, r.ac_V, r.damping) == (at.dc_V, at.ac_V, at.damping)]


def choose(scene_name: str, op: OperatingPoint, rows: Sequence[MethodRow]) -> Choice:
    """The cheapest measured method within the scene's budgets at (near) `op`, and why."""
    sc = scene(scene_name)
    near = nearest_rows(rows, op)
    at = (near[0].dc_V, near[0].ac_V, near[0].damping)
    candidates = [_judge(sc, r) for r in near if sc.methods is None or r.method in sc.methods]
    candidates.sort(key=lambda c: c.elapsed_s)
    where = (f"measured at {at[0]:g} V DC, {at[1]:g} V AC, damping {at[2]:g}"
             + ("" if at == (op.dc_V, op.ac_V, op.damping) else
                f" (nearest to the requested {op.dc_V:g} V DC, {op.ac_V:g} V AC, damping "
                f"{op.damping:g})"))
    fits = [c for c in candidates if c.verdict == "fits"]
    if fits:
        pick = fits[0]
        slower = [c for c in candidates if c.elapsed_s < pick.elapsed_s]
        reason = (f"{pick.method} ({pick.model}) is the cheapest method within the budget of "
                  f"{sc.name} (< {_fmt_time(sc.time_budget_s)}, |error| <= "
                  f"{sc.error_budget_Hz:g} Hz): error {pick.error_Hz:+.3g} Hz, "
                  f"{_fmt_time(pick.elapsed_s)}; {where}")
        if slower:
            reason += "; cheaper but rejected: " + "; ".join(
                f"{c.method} ({c.model}): {c.verdict}" for c in slower)
        choice = Choice(sc.name, pick.method, pick.model, True, pick.error_Hz, pick.elapsed_s,
                        at, reason, tuple(candidates))
    else:
        timely = [c for c in candidates if c.error_Hz is not None and c.status == "ok"
                  and c.elapsed_s <= sc.time_budget_s]
        if timely:
            pick = min(timely, key=lambda c: abs(c.error_Hz or 0.0))
            reason = (f"no method meets both budgets of {sc.name}; {pick.method} "
                      f"({pick.model}) is the most accurate within the time budget "
                      f"(error {pick.error_Hz:+.3g} Hz > {sc.error_budget_Hz:g} Hz); {where}")
            choice = Choice(sc.name, pick.method, pick.model, False, pick.error_Hz,
                            pick.elapsed_s, at, reason, tuple(candidates))
        else:
            reason = f"no measured method answers within the budgets of {sc.name}; {where}"
            choice = Choice(sc.name, None, None, False, None, None, at, reason,
                            tuple(candidates))
    log.info("scene %s at %g V DC, %g V AC: %s", sc.name, op.dc_V, op.ac_V, choice.reason)
    return choice


def _judge(sc: Scene, row: MethodRow) -> Candidate:
    if row.error_Hz is None:
        verdict = f"no answer to check ({row.status})"
    elif row.status == "outside-valid-range" and not sc.allow_outside_valid_range:
        verdict = "outside the model's valid range"
    elif row.status not in ("ok", "outside-valid-range"):
        verdict = row.status
    elif abs(row.error_Hz) > sc.error_budget_Hz:
        verdict = f"error {row.error_Hz:+.3g} Hz > {sc.error_budget_Hz:g} Hz"
    elif row.elapsed_s > sc.time_budget_s:
        verdict = f"takes {_fmt_time(row.elapsed_s)} > {_fmt_time(sc.time_budget_s)}"
    else:
        verdict = "fits"
    return Candidate(row.method, row.model, row.error_Hz, row.elapsed_s, row.status, verdict)


def _fmt_time(seconds: float) -> str:
    if seconds < 1e-3:
        return f"{seconds * 1e6:.0f} µs"
    if seconds < 1.0:
        return f"{seconds * 1e3:.3g} ms"
    return f"{seconds:.3g} s"


def measurements_for(params: ActuatorParams, op: OperatingPoint,
                     settings: CompareSettings | None = None,
                     on_step: Callable[[str], None] | None = None) -> list[MethodRow]:
    """Measure every method at `op` now (the comparison's code path; `on_step` as there)."""
    return measure(params, op, settings, on_step=on_step)[1]
