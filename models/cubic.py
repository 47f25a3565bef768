"""The Taylor-cubic model (3-1): λ̈ + C1 + C2 λ + C3 λ² + C4 λ³ = 0, ζ frozen.

Two sources of coefficients: the paper's published ones (`published_cubic`, read from the
actuator TOML), and the third-order expansion of the full model about any λ0
(`expand_cubic`, exact through Taylor arithmetic). Either way the voltage enters only C2,
as C2 = C2₀ + C2ᵥ Φ². A cubic is only trusted near its expansion point: `valid_range` is the
interval where its stiffness stays within `rel_tol` of the full model's, and results
outside it carry a warning.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from labrig.models.errors import ModelError
from labrig.models.full import FullModel
from labrig.models.parameters import ActuatorParams
from labrig.models.protocol import Float, bind_sine_kernel
from labrig.models.taylor import Taylor

#: Default tolerance on the cubic's stiffness relative to the full model's, for validity.
CUBIC_STIFFNESS_TOLERANCE = 0.10


@dataclass(frozen=True)
class CubicModel:
    """A cubic restoring acceleration in powers of λ (not of λ − λ0), s⁻²."""

    params: ActuatorParams
    C1: float
    C2: float
    C2_voltage: float
    C3: float
    C4: float
    expansion_stretch: float
    origin: str  # "published" or "computed"
    rel_tol: float = CUBIC_STIFFNESS_TOLERANCE
    _valid: tuple[float, float] = field(default=(0.0, np.inf), repr=False)
    name: str = "cubic"

    @property
    def zeta_default(self) -> float:
        return self.params.lambda1_pre

    def coefficients(self, phi_V: float = 0.0) -> tuple[float, float, float, float]:
        """(C1, C2(Φ), C3, C4) at a given voltage."""
        return (self.C1, self.C2 + self.C2_voltage * phi_V * phi_V, self.C3, self.C4)

    def accel(self, lam: Float, phi_V: Float, zeta: Float | None = None) -> Float:
        c2 = self.C2 + self.C2_voltage * phi_V * phi_V
        return self.C1 + lam * (c2 + lam * (self.C3 + lam * self.C4))

    def daccel(self, lam: Float, phi_V: Float, zeta: Float | None = None) -> Float:
        c2 = self.C2 + self.C2_voltage * phi_V * phi_V
        return c2 + lam * (2.0 * self.C3 + 3.0 * self.C4 * lam)

    def accel_daccel(self, lam: Float, phi_V: Float, zeta: Float | None = None
                     ) -> tuple[Float, Float]:
        """(g, ∂g/∂λ) in one pass (harmonic balance needs both)."""
        return self.accel(lam, phi_V, zeta), self.daccel(lam, phi_V, zeta)

    def dashpot_rate(self, lam: Float, zeta: Float) -> Float:
        return 0.0 * lam

    def sine_batch_rhs(self, dc_V: float, ac_V: float, omega_rad_s: np.ndarray,
                       phase_rad: np.ndarray, damping_rate: float
                       ) -> Callable[[float, np.ndarray], np.ndarray]:
        """dy/dt of a batch under Φ_i = Φ_DC + Φ_AC sin(ω_i t + φ_i), compiled
        (`models.cubic_compiled`, as the full model's; imported on first use). A scalar
        phase is given to every trajectory; the lengths are checked here."""
        from labrig.models.cubic_compiled import CONSTANTS, sine_batch_rhs

        constants = np.array([getattr(self, name) for name in CONSTANTS], dtype=float)
        return bind_sine_kernel(sine_batch_rhs, constants, self.name, dc_V, ac_V, omega_rad_s,
                                phase_rad, damping_rate)

    def stretch_domain(self, zeta: float | None = None) -> tuple[float, float]:
        return (0.0, np.inf)

    def valid_range(self) -> tuple[float, float]:
        return self._valid

    def with_validity(self, full: FullModel) -> CubicModel:
        """A copy whose valid range is measured against `full`."""
        return CubicModel(
            self.params,
            self.C1,
            self.C2,
            self.C2_voltage,
            self.C3,
            self.C4,
            self.expansion_stretch,
            self.origin,
            self.rel_tol,
            _validity_range(self, full, self.rel_tol),
        )


def published_cubic(
    params: ActuatorParams, rel_tol: float = CUBIC_STIFFNESS_TOLERANCE
) -> CubicModel:
    """The paper's cubic as given in the actuator TOML's [cubic] table."""
    pub = params.published_cubic
    if pub is None:
        raise ModelError(
            f"{params.source}: no [cubic] table with published coefficients; "
            "use the computed expansion (--cubic computed)"
        )
    cubic = CubicModel(
        params,
        pub.C1_per_s2,
        pub.C2_per_s2,
        pub.C2_voltage_per_V2_s2,
        pub.C3_per_s2,
        pub.C4_per_s2,
        pub.expansion_stretch,
        "published",
        rel_tol,
    )
    return cubic.with_validity(FullModel(params))


def expand_cubic(
    full: FullModel,
    lam0: float | None = None,
    zeta: float | None = None,
    rel_tol: float = CUBIC_STIFFNESS_TOLERANCE,
) -> CubicModel:
    """Third-order Taylor expansion of the full model about λ0 (default λ1p), ζ frozen."""
    lam0 = full.params.lambda1_pre if lam0 is None else float(lam0)
    lo, hi = full.stretch_domain()
    if not lo < lam0 < hi:
        raise ModelError(
            f"expansion stretch {lam0:g} is outside the model's domain ({lo:.4g}, {hi:.4g})"
        )
    series = full.accel(Taylor.variable(lam0, 3), 0.0, zeta)
    powers = _shift_to_powers_of_lambda(series.c, lam0)
    cubic = CubicModel(
        full.params,
        powers[0],
        powers[1],
        -full.electric_coefficient,
        powers[2],
        powers[3],
        lam0,
        "computed",
        rel_tol,
    )
    return cubic.with_validity(full)


def local_expansion(
    model: object, lam0: float, phi_V: float, zeta: float | None = None
) -> np.ndarray:
    """Coefficients k0..k3 of g(λ0 + x) ≈ k0 + k1 x + k2 x² + k3 x³ for any model."""
    if isinstance(model, CubicModel):
        c1, c2, c3, c4 = model.coefficients(phi_V)
        return np.array(
            [
                c1 + lam0 * (c2 + lam0 * (c3 + lam0 * c4)),
                c2 + 2 * c3 * lam0 + 3 * c4 * lam0**2,
                c3 + 3 * c4 * lam0,
                c4,
            ]
        )
    return model.accel(Taylor.variable(lam0, 3), phi_V, zeta).c  # type: ignore[attr-defined]


def _shift_to_powers_of_lambda(coeffs_in_x: np.ndarray, lam0: float) -> np.ndarray:
    """Σ d_k (λ − λ0)^k rewritten as Σ c_k λ^k."""
    poly = np.polynomial.Polynomial(coeffs_in_x)
    shifted = poly(np.polynomial.Polynomial([-lam0, 1.0]))
    out = np.zeros(4)
    out[: len(shifted.coef)] = shifted.coef
    return out


def _validity_range(cubic: CubicModel, full: FullModel, rel_tol: float) -> tuple[float, float]:
    """The interval around the expansion point where |k_cubic/k_full − 1| <= rel_tol."""
    lo, hi = full.stretch_domain()
    lam0 = cubic.expansion_stretch
    zeta = cubic.zeta_default

    def ok(lam: np.ndarray) -> np.ndarray:
        k_full = full.daccel(lam, 0.0, zeta)
        k_cub = cubic.daccel(lam, 0.0)
        return np.abs(k_cub - k_full) <= rel_tol * np.abs(k_full)

    grid_up = np.linspace(lam0, hi, 4001)[:-1]
    grid_dn = np.linspace(lam0, lo, 4001)[:-1]
    up_ok, dn_ok = ok(grid_up), ok(grid_dn)
    if not up_ok[0]:
        return (lam0, lam0)
    upper = grid_up[-1] if up_ok.all() else grid_up[np.argmin(up_ok) - 1]
    lower = grid_dn[-1] if dn_ok.all() else grid_dn[np.argmin(dn_ok) - 1]
    return (float(lower), float(upper))
