"""Actuator parameters: one frozen dataclass in SI units, loaded from an actuator TOML.

The shipped preset `configs/actuators/li2021.toml` holds the paper's values (model.md §1).
Derived quantities (L2 from the winding, the film volume Ω, the generalised mass M, the
pre-stretch force P1) are properties, so a different actuator is only a different file.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from labrig.configs import shipped_file
from labrig.models.actuator_bounds import MIN_PRECOMPRESSION, RANGES, precompression_range
from labrig.models.config_reader import ConfigReader
from labrig.models.errors import ConfigError


@dataclass(frozen=True)
class PublishedCubic:
    """Published Taylor-cubic coefficients (3-1): λ̈ + C1 + C2 λ + C3 λ² + C4 λ³ = 0.

    C2 = C2_per_s2 + C2_voltage_per_V2_s2 · Φ²; all in s⁻² (Φ in volts).
    """

    C1_per_s2: float
    C2_per_s2: float
    C2_voltage_per_V2_s2: float
    C3_per_s2: float
    C4_per_s2: float
    expansion_stretch: float


@dataclass(frozen=True)
class ActuatorParams:
    """Geometry, pre-stretch, spring and material of one actuator, SI units."""

    name: str
    L1_m: float
    L3_m: float
    spring_radius_m: float
    turns: int
    films: int
    lambda1_pre: float
    lambda2_pre: float
    spring_stiffness_N_per_m: float
    spring_free_length_m: float
    density_kg_per_m3: float
    mu_alpha_Pa: float
    J_alpha: float
    mu_beta_Pa: float
    J_beta: float
    tau_v_s: float
    permittivity_F_per_m: float
    actuator_mass_kg: float
    L2_given_m: float | None = None
    #: Multiplies every stress of the film (both Gent branches and the electrostatic term,
    #: hence also P1) in the equation of motion; 1 = the stated parameters (docs/models.md).
    film_stress_scale: float = 1.0
    published_cubic: PublishedCubic | None = None
    #: the film's dielectric strength, V/m ([material] breakdown_field_V_per_m; optional)
    breakdown_field_V_per_m: float | None = None
    source: str = "<in memory>"

    @property
    def film_thickness_prestretched_m(self) -> float:
        """Thickness of one pre-stretched film, t = L3/(λ1p λ2p)."""
        return self.L3_m / (self.lambda1_pre * self.lambda2_pre)

    @property
    def L2_m(self) -> float:
        """Circumferential reference length: given, or from the winding (model.md §1).

        The double layer is wound over N turns, turn k lying 2k film thicknesses further out:
        L2 = (1/λ2p) Σ_{k=0}^{N-1} 2π (r + 2k t).
        """
        if self.L2_given_m is not None:
            return self.L2_given_m
        t = self.film_thickness_prestretched_m
        n = self.turns
        circumference_sum = 2.0 * math.pi * (n * self.spring_radius_m + 2.0 * t * n * (n - 1) / 2)
        return circumference_sum / self.lambda2_pre

    @property
    def volume_m3(self) -> float:
        """Ω = n_films · L1 · L2 · L3 (reference volume of the elastomer)."""
        return self.films * self.L1_m * self.L2_m * self.L3_m

    @property
    def film_mass_kg(self) -> float:
        return self.density_kg_per_m3 * self.volume_m3

    @property
    def generalised_mass_kg_m2(self) -> float:
        """M = ρ Ω L1² / 3: kinetic energy ½ M λ̇² for uniform axial stretching, one end fixed."""
        return self.density_kg_per_m3 * self.volume_m3 * self.L1_m**2 / 3.0

    @property
    def end_mass_kg(self) -> float:
        """ρΩ/3: the mass seen at the free end in displacement coordinates (k_end = this·ω²)."""
        return self.density_kg_per_m3 * self.volume_m3 / 3.0

    @property
    def spring_precompression(self) -> float:
        """λc = λ1p L1 / L0 (0.6 for the paper's actuator)."""
        return self.lambda1_pre * self.L1_m / self.spring_free_length_m

    @property
    def prestretch_force_N(self) -> float:
        """P1 = Ω ∂W/∂λ1 / L1 at λ1 = ζ1 = λ1p: the force that holds the film pre-stretched.

        At λ = ζ the viscous branch carries no stress, so only the Gent branch α counts.
        """
        lam, l2 = self.lambda1_pre, self.lambda2_pre
        invariant = lam * lam + l2 * l2 + 1.0 / (lam * lam * l2 * l2)
        stress = self.mu_alpha_Pa * (lam - 1.0 / (lam**3 * l2 * l2))
        stress /= 1.0 - (invariant - 3.0) / self.J_alpha
        return self.film_stress_scale * self.volume_m3 * stress / self.L1_m


def preset_path(name: str = "li2021") -> Path:
    """Path of a shipped actuator preset (`configs/actuators/<name>.toml`, installed as
    labrig.configs)."""
    try:
        return shipped_file(f"actuators/{name}.toml")
    except FileNotFoundError as exc:
        raise ConfigError(f"actuator preset {name!r}: {exc}") from None


def load_actuator(path: str | Path | None = None) -> ActuatorParams:
    """Load and validate an actuator TOML (default: the shipped li2021 preset)."""
    path = preset_path() if path is None else Path(path)
    return read_actuator(ConfigReader.open(path))


def read_actuator(doc: ConfigReader) -> ActuatorParams:
    """Validate an already parsed actuator document (also used for embedded tables).

    Every value must lie in its plausible range (`models.actuator_bounds`); the error names
    the range and why it is the range.
    """
    name = doc.string("name")
    geo = doc.table("geometry")
    L1 = _plausible(geo, "L1_m")
    L3 = _plausible(geo, "L3_m")
    radius = _plausible(geo, "spring_radius_m")
    turns = geo.integer("turns", **_integer_bounds("geometry.turns"))
    films = geo.integer("films", **_integer_bounds("geometry.films"))
    L2 = _plausible(geo, "L2_m", default=None)
    geo.done()

    pre = doc.table("prestretch")
    lam1 = pre.number(
        "lambda1", gt=1, le=RANGES["prestretch.lambda1"].hi, why=RANGES["prestretch.lambda1"].why
    )
    lam2 = pre.number(
        "lambda2", gt=1, le=RANGES["prestretch.lambda2"].hi, why=RANGES["prestretch.lambda2"].why
    )
    pre.done()

    mat = doc.table("material")
    rho = _plausible(mat, "density_kg_per_m3")
    mu_a = _plausible(mat, "mu_alpha_Pa")
    J_a = _plausible(mat, "J_alpha")
    mu_b = _plausible(mat, "mu_beta_Pa")
    J_b = _plausible(mat, "J_beta")
    tau = _plausible(mat, "tau_v_s")
    eps = _plausible(mat, "permittivity_F_per_m")
    breakdown = _plausible(mat, "breakdown_field_V_per_m", default=None)
    stress_scale = mat.number("film_stress_scale", ge=0.5, le=1.5, default=1.0)
    mat.done()

    # The pre-stretched state itself must lie inside the Gent locking limit.
    invariant = lam1**2 + lam2**2 + 1.0 / (lam1**2 * lam2**2)
    if invariant - 3.0 >= J_a:
        raise pre.fail(
            "lambda1",
            lam1,
            f"with lambda2 = {lam2:g} the pre-stretch exceeds the Gent limit J_alpha = {J_a:g} "
            f"(need lambda1² + lambda2² + 1/(lambda1 lambda2)² - 3 < J_alpha)",
        )

    spring = doc.table("spring")
    k = _plausible(spring, "stiffness_N_per_m")
    held, longest = precompression_range(lam1, L1)
    free = spring.number(
        "free_length_m",
        gt=held,
        le=longest,
        why=f"the film holds the spring compressed to lambda1·L1 = {held:.4g} m, so the free "
        f"length must be longer (precompression < 1), and no coil spring compresses below "
        f"{MIN_PRECOMPRESSION:g} of its free length",
    )
    spring.done()

    mass = doc.table("mass")
    m = _plausible(mass, "actuator_kg")
    mass.done()

    cubic = None
    if doc.has("cubic"):
        cub = doc.table("cubic")
        cubic = PublishedCubic(
            C1_per_s2=cub.number("C1_per_s2"),
            C2_per_s2=cub.number("C2_per_s2"),
            C2_voltage_per_V2_s2=cub.number("C2_voltage_per_V2_s2"),
            C3_per_s2=cub.number("C3_per_s2"),
            C4_per_s2=cub.number("C4_per_s2"),
            expansion_stretch=cub.number("expansion_stretch", gt=1, default=lam1),
        )
        cub.done()
    doc.done()

    params = ActuatorParams(
        name=name,
        L1_m=L1,
        L3_m=L3,
        spring_radius_m=radius,
        turns=turns,
        films=films,
        lambda1_pre=lam1,
        lambda2_pre=lam2,
        spring_stiffness_N_per_m=k,
        spring_free_length_m=free,
        density_kg_per_m3=rho,
        mu_alpha_Pa=mu_a,
        J_alpha=J_a,
        mu_beta_Pa=mu_b,
        J_beta=J_b,
        tau_v_s=tau,
        permittivity_F_per_m=eps,
        actuator_mass_kg=m,
        L2_given_m=L2,
        film_stress_scale=stress_scale,
        published_cubic=cubic,
        breakdown_field_V_per_m=breakdown,
        source=doc.source,
    )
    if m < params.film_mass_kg:
        raise mass.fail(
            "actuator_kg",
            m,
            f"must be >= the film's own mass {params.film_mass_kg:.4g} kg "
            "(density × volume): the actuator includes its film",
        )
    return params


def _plausible(table: ConfigReader, key: str, **kw: Any) -> float:
    """A number within its plausible range (`models.actuator_bounds.RANGES`)."""
    return table.number(key, **RANGES[table.dotted(key)].bounds(), **kw)


def _integer_bounds(dotted: str) -> dict[str, Any]:
    r = RANGES[dotted]
    return {"ge": int(r.lo), "le": int(r.hi), "why": r.why}
