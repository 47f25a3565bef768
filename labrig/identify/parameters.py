"""What a film fit may vary: each parameter's name, where it lives, and its scaling.

The fit works on x = ln(value / start) for every free parameter, so that a modulus in
pascals and a permittivity in F/m are steps of the same size, a value can never change
sign, and the Fisher information is in relative terms (a σ of 0.05 in x is 5 %). Bounds
are the actuator file's plausible ranges (`models.actuator_bounds.RANGES`).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

from labrig.models import ActuatorParams, ConfigError
from labrig.models.actuator_bounds import RANGES


@dataclass(frozen=True)
class Parameter:
    """One fittable value: its name, the `ActuatorParams` field and the file's key."""

    name: str
    field: str | None  # None: not an actuator value (the damping ratio)
    table: str | None  # actuator-file table
    key: str
    unit: str
    lo: float
    hi: float


def _from_file(name: str, field: str, table: str, key: str, unit: str) -> Parameter:
    r = RANGES[f"{table}.{key}"]
    return Parameter(name, field, table, key, unit, r.lo, r.hi)


#: Every parameter `labrig model fit --free` accepts, by name.
PARAMETERS: dict[str, Parameter] = {
    p.name: p
    for p in (
        _from_file("mu_alpha_Pa", "mu_alpha_Pa", "material", "mu_alpha_Pa", "Pa"),
        _from_file("J_alpha", "J_alpha", "material", "J_alpha", ""),
        _from_file("mu_beta_Pa", "mu_beta_Pa", "material", "mu_beta_Pa", "Pa"),
        _from_file("J_beta", "J_beta", "material", "J_beta", ""),
        _from_file("tau_v_s", "tau_v_s", "material", "tau_v_s", "s"),
        _from_file(
            "permittivity_F_per_m", "permittivity_F_per_m", "material", "permittivity_F_per_m",
            "F/m",
        ),
        _from_file("density_kg_per_m3", "density_kg_per_m3", "material", "density_kg_per_m3",
                   "kg/m³"),
        _from_file("L1_m", "L1_m", "geometry", "L1_m", "m"),
        _from_file("L3_m", "L3_m", "geometry", "L3_m", "m"),
        _from_file("spring_radius_m", "spring_radius_m", "geometry", "spring_radius_m", "m"),
        Parameter("lambda1", "lambda1_pre", "prestretch", "lambda1", "", 1.0 + 1e-6, 20.0),
        Parameter("lambda2", "lambda2_pre", "prestretch", "lambda2", "", 1.0 + 1e-6, 20.0),
        _from_file("stiffness_N_per_m", "spring_stiffness_N_per_m", "spring",
                   "stiffness_N_per_m", "N/m"),
        Parameter("free_length_m", "spring_free_length_m", "spring", "free_length_m", "m",
                  1e-4, 10.0),
        _from_file("actuator_kg", "actuator_mass_kg", "mass", "actuator_kg", "kg"),
        # the added viscous damping ratio ζ_d (Q = 1/2ζ_d): not in the actuator file
        Parameter("damping_ratio", None, "fit", "damping_ratio", "", 1e-4, 0.9),
    )
}

#: The film's material: what a lab cannot measure with calipers and a scale.
MATERIAL = (
    "mu_alpha_Pa",
    "J_alpha",
    "mu_beta_Pa",
    "J_beta",
    "tau_v_s",
    "permittivity_F_per_m",
)
#: What `labrig model fit` frees by default: the material and the damping. Geometry,
#: pre-stretch, spring and mass are measured with calipers and a scale.
DEFAULT_FREE = (*MATERIAL, "damping_ratio")


def parse_free(text: str | None) -> tuple[str, ...]:
    """`--free a,b,c` (None: the default); an unknown or repeated name is one line."""
    if text is None:
        return DEFAULT_FREE
    names = tuple(n.strip() for n in text.split(",") if n.strip())
    if not names:
        raise ConfigError("labrig model fit: --free names no parameter")
    for n in names:
        if n not in PARAMETERS:
            raise ConfigError(
                f"labrig model fit: --free {n!r}: no such parameter (allowed: "
                f"{', '.join(PARAMETERS)})"
            )
    if len(set(names)) != len(names):
        raise ConfigError(f"labrig model fit: --free {text!r}: a parameter is named twice")
    return names


@dataclass(frozen=True)
class Film:
    """An actuator and its added damping ratio: what the model needs to predict a session."""

    params: ActuatorParams
    damping_ratio: float

    def value(self, name: str) -> float:
        p = PARAMETERS[name]
        return self.damping_ratio if p.field is None else float(getattr(self.params, p.field))

    def with_values(self, values: dict[str, float]) -> Film:
        fields = {PARAMETERS[n].field: v for n, v in values.items() if PARAMETERS[n].field}
        damping = values.get("damping_ratio", self.damping_ratio)
        return Film(dataclasses.replace(self.params, **fields), damping)  # type: ignore[arg-type]


@dataclass(frozen=True)
class Scaling:
    """x = ln(value/start) for the free parameters of a start film."""

    names: tuple[str, ...]
    start: Film

    def x0(self) -> list[float]:
        return [0.0] * len(self.names)

    def values(self, x: list[float] | tuple[float, ...]) -> dict[str, float]:
        return {n: self.start.value(n) * math.exp(xi) for n, xi in zip(self.names, x, strict=True)}

    def film(self, x: list[float] | tuple[float, ...]) -> Film:
        return self.start.with_values(self.values(x))

    def bounds(self) -> tuple[list[float], list[float]]:
        lo, hi = [], []
        for n in self.names:
            p, v = PARAMETERS[n], self.start.value(n)
            lo.append(math.log(p.lo / v))
            hi.append(math.log(p.hi / v))
        return lo, hi
