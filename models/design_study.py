"""One actuator design at one DC voltage, and what a design's voltage sweep tells.

A design is the base actuator with some parameters replaced (pre-stretch, spring stiffness,
number of films, material). `design_point` computes its equilibrium and resonance at one
voltage and says whether the film survives there: the true field against the breakdown
field, the stretch against the Gent locking stretch, and pull-in (no stable equilibrium).
`summarise` turns a design's points into its tuning figures over the voltages where it is
valid: the stiffness tuning range Δk/k = (k_max − k_min)/k_max of k_end, and the range of f_r.

Each `design_point` is independent of the others (the tasks of `labrig model study`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace

from labrig.models.actuator_bounds import MIN_PRECOMPRESSION
from labrig.models.errors import ModelError, StretchLimitError
from labrig.models.full import FullModel
from labrig.models.methods import OperatingPoint, resonance
from labrig.models.parameters import ActuatorParams
from labrig.models.statics import NOT_PHYSICAL, equilibrium

#: Design parameters a study may vary: study key → ActuatorParams field.
DESIGN_FIELDS = {
    "prestretch_lambda1": "lambda1_pre",
    "prestretch_lambda2": "lambda2_pre",
    "spring_stiffness_N_per_m": "spring_stiffness_N_per_m",
    "films": "films",
}
#: Material parameters a study's material table may give: key → ActuatorParams field.
MATERIAL_FIELDS = {
    "density_kg_per_m3": "density_kg_per_m3",
    "mu_alpha_Pa": "mu_alpha_Pa",
    "J_alpha": "J_alpha",
    "mu_beta_Pa": "mu_beta_Pa",
    "J_beta": "J_beta",
    "tau_v_s": "tau_v_s",
    "permittivity_F_per_m": "permittivity_F_per_m",
    "breakdown_field_V_per_m": "breakdown_field_V_per_m",
}
#: Statuses of a design point; "ok": the film survives there. "no-answer": it survives but
#: the resonance method gave no answer (harmonic balance at 0 V has no drive at f): not a
#: limit of the design, so the valid range goes on past it.
POINT_STATUSES = ("ok", "no-answer", "breakdown", "stretch-limit", "pull-in", "spring-slack",
                  "model-error")


@dataclass(frozen=True)
class DesignPoint:
    """A design at one DC voltage: equilibrium, resonance, stiffness and validity."""

    design: int
    dc_V: float
    stretch: float | None
    true_field_V_per_m: float | None
    frequency_Hz: float | None
    stiffness_N_per_m: float | None  # k_end = (ρΩ/3)·ω², the free end's
    status: str
    reason: str = ""


@dataclass(frozen=True)
class DesignSummary:
    """A design's tuning over the voltages where it is valid."""

    design: int
    valid_points: int
    max_valid_dc_V: float | None
    stiffness_tuning: float | None  # Δk/k = (k_max − k_min)/k_max
    k_max_N_per_m: float | None
    k_min_N_per_m: float | None
    f_min_Hz: float | None
    f_max_Hz: float | None
    limit: str  # the first status that is not ok along increasing voltage ("" if none)
    limit_dc_V: float | None
    limit_reason: str


def design_params(base: ActuatorParams, values: Mapping[str, float | int],
                  material: Mapping[str, float] | None = None,
                  name: str = "") -> ActuatorParams:
    """`base` with the study's design and material values replaced.

    The published cubic belongs to the base actuator only, so a design has none.
    """
    changes: dict[str, object] = {DESIGN_FIELDS[k]: v for k, v in values.items()}
    changes |= {MATERIAL_FIELDS[k]: v for k, v in (material or {}).items()}
    return replace(base, **changes, published_cubic=None, name=name or base.name)


def design_point(design: int, params: ActuatorParams, dc_V: float, method: str = "small-signal",
                 ac_V: float = 0.0, damping: float = 0.0) -> DesignPoint:
    """The design at `dc_V` (never raises on a model failure: a status)."""
    slack = spring_slack(params)
    if slack:
        return DesignPoint(design, dc_V, None, None, None, None, "spring-slack", slack)
    model = FullModel(params)
    try:
        eq = equilibrium(model, dc_V)
    except StretchLimitError as exc:
        return DesignPoint(design, dc_V, None, None, None, None, "stretch-limit", str(exc))
    except ModelError as exc:
        status = "pull-in" if "pull-in" in str(exc) else "model-error"
        return DesignPoint(design, dc_V, None, None, None, None, status, str(exc))
    limits = [w for w in eq.warnings if w.startswith(NOT_PHYSICAL)]
    limit = ("breakdown" if "breakdown" in limits[0] else "stretch-limit") if limits else ""
    op = OperatingPoint(dc_V=dc_V, ac_V=ac_V, damping=damping)
    try:
        if method == "harmonic-balance":  # called, not looked up: a Dask worker may not
            from labrig.models.harmonic_balance import hb_resonance  # have registered it

            res = hb_resonance(model, op)
        else:
            res = resonance(method, model, op)
    except ModelError as exc:
        return DesignPoint(design, dc_V, eq.stretch, eq.true_field_V_per_m, None, None,
                           limit or "no-answer", limits[0] if limits else str(exc))
    status, reason = (limit, limits[0]) if limits else ("ok", "")
    return DesignPoint(design, dc_V, eq.stretch, eq.true_field_V_per_m, res.frequency_hz,
                       res.stiffness_N_per_m, status, reason)


def design_sweep(design: int, params: ActuatorParams, voltages_V: Sequence[float],
                 method: str = "small-signal", ac_V: float = 0.0,
                 damping: float = 0.0) -> list[DesignPoint]:
    """`design_point` at each voltage (one task of a study)."""
    return [design_point(design, params, float(v), method, ac_V, damping) for v in voltages_V]


def spring_slack(params: ActuatorParams) -> str:
    """Why the spring cannot hold this pre-stretch, or "" (λc = λ1p·L1/L0 in [0.1, 1))."""
    lam_c = params.spring_precompression
    if lam_c >= 1.0:
        return (f"the spring (free length {params.spring_free_length_m:g} m) is slack at "
                f"pre-stretch {params.lambda1_pre:g}: λc = λ1p·L1/L0 = {lam_c:.3g} ≥ 1")
    if lam_c < MIN_PRECOMPRESSION:
        return (f"the spring would be compressed to λc = {lam_c:.3g} of its free length, "
                f"below {MIN_PRECOMPRESSION:g}: its coils touch first")
    return ""


def summarise(design: int, points: Sequence[DesignPoint]) -> DesignSummary:
    """Tuning range over the valid voltages from the lowest up to the first limit (points
    where only the method failed neither count nor end the range)."""
    ordered = sorted(points, key=lambda p: p.dc_V)
    valid: list[DesignPoint] = []
    limit = None
    for p in ordered:
        if p.status == "no-answer":
            continue
        if p.status != "ok":
            limit = p
            break
        valid.append(p)
    ks = [p.stiffness_N_per_m for p in valid if p.stiffness_N_per_m is not None]
    fs = [p.frequency_Hz for p in valid if p.frequency_Hz is not None]
    k_max, k_min = (max(ks), min(ks)) if ks else (None, None)
    tuning = ((k_max - k_min) / k_max if k_max is not None and k_min is not None
              and math.isfinite(k_max) and k_max > 0 else None)
    return DesignSummary(
        design, len(valid), valid[-1].dc_V if valid else None, tuning, k_max, k_min,
        min(fs) if fs else None, max(fs) if fs else None,
        "" if limit is None else limit.status, None if limit is None else limit.dc_V,
        "" if limit is None else limit.reason)
