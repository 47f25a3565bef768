"""Statics: equilibria of any model, their stability, and the voltage for a field limit.

An equilibrium is a root of g(λ, Φ_DC, ζ) = 0 with ζ frozen (default: the relaxed dashpot
at the pre-stretch, the state right after a voltage is applied; the slow creep towards
ζ = λ is a dynamics question). It is stable where ∂g/∂λ > 0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

from labrig.models.actuator_bounds import (
    MAX_POLYMER_BREAKDOWN_V_PER_M,
    STRETCH_LIMIT_FRACTION,
    gent_lock_stretch,
)
from labrig.models.cubic import CubicModel
from labrig.models.errors import ModelError, StretchLimitError
from labrig.models.parameters import ActuatorParams
from labrig.models.protocol import ActuatorModel


@dataclass(frozen=True)
class Equilibrium:
    """One static equilibrium."""

    dc_V: float
    stretch: float
    stable: bool
    stiffness_per_s2: float  # ∂g/∂λ at the root: ω² of small vibrations
    model: str
    zeta: float
    L3_m: float
    lambda2: float
    warnings: tuple[str, ...] = ()

    @property
    def true_field_V_per_m(self) -> float:
        """E = Φ λ1 λ2 / L3: the voltage over the stretched (thinner) film."""
        return self.dc_V * self.stretch * self.lambda2 / self.L3_m


def _check_voltage(dc_V: float) -> float:
    dc_V = float(dc_V)
    if not np.isfinite(dc_V):
        raise ModelError(f"DC voltage {dc_V!r} is not a finite number")
    return dc_V


def all_equilibria(
    model: ActuatorModel, dc_V: float, zeta: float | None = None
) -> list[Equilibrium]:
    """Every root of g in the model's domain, in increasing stretch."""
    dc_V = _check_voltage(dc_V)
    zeta = model.zeta_default if zeta is None else zeta
    if isinstance(model, CubicModel):
        c1, c2, c3, c4 = model.coefficients(dc_V)
        raw = np.roots([c4, c3, c2, c1])
        roots = sorted(r.real for r in raw if abs(r.imag) <= 1e-9 * abs(r) and r.real > 0)
    else:
        roots = _roots_on_grid(model, dc_V, zeta)
    return [_make(model, dc_V, lam, zeta) for lam in roots]


def equilibrium(model: ActuatorModel, dc_V: float, zeta: float | None = None) -> Equilibrium:
    """The stable equilibrium nearest the pre-stretch.

    Raises `ModelError` when there is no stable one (electromechanical instability) and
    `StretchLimitError` when the model has no equilibrium inside its domain.
    """
    roots = all_equilibria(model, dc_V, zeta)
    if not roots:
        hi = model.stretch_domain(zeta)[1]
        raise StretchLimitError(
            f"{model.name} model: no equilibrium at {dc_V:g} V below the stretch limit "
            f"{hi:.4g} (Gent locking)"
        )
    stable = [r for r in roots if r.stable]
    if not stable:
        raise ModelError(
            f"{model.name} model: no stable equilibrium at {dc_V:g} V "
            "(electromechanical instability, pull-in)"
        )
    pre = model.params.lambda1_pre
    return min(stable, key=lambda r: abs(r.stretch - pre))


def max_dc_for_field(
    model: ActuatorModel, field_limit_V_per_m: float, zeta: float | None = None
) -> tuple[float, Equilibrium]:
    """The largest DC voltage whose equilibrium true field stays at or below the limit.

    The true field Φλ1λ2/L3 grows with Φ both directly and through the stretch, so the
    voltage follows from the equilibrium, not from Φ/L3.
    """
    if not field_limit_V_per_m > 0:
        raise ModelError(f"field limit {field_limit_V_per_m!r} V/m must be > 0")

    def excess(phi: float) -> float:
        return equilibrium(model, phi, zeta).true_field_V_per_m - field_limit_V_per_m

    p = model.params
    hi = field_limit_V_per_m * p.L3_m / (p.lambda1_pre * p.lambda2_pre)  # at the pre-stretch
    try:
        while excess(hi) < 0:
            hi *= 1.5
    except ModelError as exc:
        raise ModelError(
            f"{model.name} model: the field limit {field_limit_V_per_m:.3g} V/m is not reached "
            f"before the model fails near {hi:.0f} V ({exc})"
        ) from None
    phi = brentq(excess, 0.0, hi, xtol=1e-6, rtol=1e-12)
    return phi, equilibrium(model, phi, zeta)


#: Every warning that an answer lies beyond the film's own limits starts with this.
NOT_PHYSICAL = "not physical: "


def is_physical(warnings: tuple[str, ...] | list[str]) -> bool:
    """False when any warning says the answer is beyond the film's limits."""
    return not any(w.startswith(NOT_PHYSICAL) for w in warnings)


def film_limit_warnings(params: ActuatorParams, dc_V: float, stretch: float) -> tuple[str, ...]:
    """Why an answer at (`dc_V`, `stretch`) is beyond what the film itself survives, if it is.

    Two physical limits the equations do not know: the true field Φλ1λ2/L3 against the
    film's breakdown field (the actuator file's, or the most any polymer film holds), and
    the stretch against the film's Gent locking stretch (chains fully extended; real films
    tear before it). An answer beyond either is mathematics, not an actuator.
    """
    out = []
    field = abs(dc_V) * stretch * params.lambda2_pre / params.L3_m
    given = params.breakdown_field_V_per_m
    limit = given if given is not None else MAX_POLYMER_BREAKDOWN_V_PER_M
    if field > limit:
        source = (
            "the film's breakdown field (actuator file, material.breakdown_field_V_per_m)"
            if given is not None
            else "the most any polymer film withstands"
        )
        out.append(
            f"{NOT_PHYSICAL}the true field {field / 1e6:.4g} MV/m is beyond {source} "
            f"{limit / 1e6:.4g} MV/m; the film would break down first"
        )
    out.extend(_lock_warning(params, stretch, "stretch"))
    return tuple(out)


def film_stretch_limit(params: ActuatorParams) -> float:
    """The largest stretch an answer may reach and still be an actuator's (NaN if none):
    `STRETCH_LIMIT_FRACTION` of the film's Gent locking stretch."""
    return STRETCH_LIMIT_FRACTION * gent_lock_stretch(params.lambda2_pre, params.J_alpha)


def orbit_limit_warnings(params: ActuatorParams, max_stretch: float) -> tuple[str, ...]:
    """Why a periodic response whose stretch peaks at `max_stretch` is beyond the film.

    The same stretch rule as `film_limit_warnings`, applied where a vibration takes the
    film: once per period the orbit reaches its largest stretch, and a film that would tear
    at that stretch statically tears there too. (The field at the equilibrium is checked
    by the statics every dynamic method starts from.)
    """
    return _lock_warning(params, max_stretch, "the orbit's largest stretch")


def _lock_warning(params: ActuatorParams, stretch: float, what: str) -> tuple[str, ...]:
    limit = film_stretch_limit(params)
    if not (math.isfinite(limit) and stretch >= limit):
        return ()
    lock = limit / STRETCH_LIMIT_FRACTION
    return (
        f"{NOT_PHYSICAL}{what} {stretch:.4g} is at {stretch / lock:.1%} of the film's Gent "
        f"locking stretch {lock:.4g} (J_alpha = {params.J_alpha:g}), past the film's "
        f"stretch limit {limit:.4g} ({STRETCH_LIMIT_FRACTION:.0%} of it): real films tear "
        "before the chains lock",
    )


# -- internals ---------------------------------------------------------------------------
def _make(model: ActuatorModel, dc_V: float, lam: float, zeta: float) -> Equilibrium:
    k = float(model.daccel(lam, dc_V, zeta))
    warnings: tuple[str, ...] = ()
    lo, hi = model.valid_range()
    if not lo <= lam <= hi:
        warnings = (
            f"{model.name} model used at stretch {lam:.4g}, outside its valid range "
            f"[{lo:.4g}, {hi:.4g}]: it is extrapolating",
        )
    p = model.params
    warnings += film_limit_warnings(p, dc_V, lam)
    return Equilibrium(
        dc_V=dc_V,
        stretch=float(lam),
        stable=k > 0,
        stiffness_per_s2=k,
        model=model.name,
        zeta=float(zeta),
        L3_m=p.L3_m,
        lambda2=p.lambda2_pre,
        warnings=warnings,
    )


def _roots_on_grid(model: ActuatorModel, dc_V: float, zeta: float, n: int = 600) -> list[float]:
    """Bracket sign changes of g on a geometric grid over the domain, then refine each."""
    lo, hi = model.stretch_domain(zeta)
    grid = np.geomspace(lo * (1 + 1e-9), hi * (1 - 1e-12), n)
    with np.errstate(all="ignore"):
        values = model.accel(grid, dc_V, zeta)
    finite = np.isfinite(values)
    roots = []
    for i in np.flatnonzero(
        finite[:-1] & finite[1:] & (np.sign(values[:-1]) != np.sign(values[1:]))
    ):
        roots.append(
            brentq(lambda x: float(model.accel(x, dc_V, zeta)), grid[i], grid[i + 1], xtol=1e-13)
        )
    return roots
