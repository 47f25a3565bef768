"""The full first-principles model (2-9) with the viscoelastic dashpot (2-10), model.md §2.

Coordinates: λ = λ1 (axial stretch) and the dashpot stretch ζ = ζ1; λ2 = ζ2 = λ2p is held by
the spring, λ3 = 1/(λ1 λ2). The equation of motion divided by the generalised mass reads
λ̈ + g(λ, Φ, ζ) = 0 with

g = 3/(ρL1²)·[f_α(λ) + f_β(λ, ζ) − ε(Φ/L3)² λ λ2²] + 3K/(ρΩ)·(λ − L0/L1) − 3P1/(ρΩL1)

where f_α, f_β are the nominal stresses of the two Gent branches. Everything is written in
plain arithmetic so that floats, numpy arrays and `models.taylor.Taylor` series all pass.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from labrig.models.parameters import ActuatorParams
from labrig.models.protocol import Float, bind_sine_kernel


class FullModel:
    """Two-branch Gent model with a Newtonian dashpot (the paper's equation 2-9)."""

    name = "full"

    def __init__(self, params: ActuatorParams) -> None:
        self.params = params
        p = params
        self.zeta_default = p.lambda1_pre
        # s⁻² per Pa of film stress (film_stress_scale: docs/models.md, the paper's numbers)
        self._membrane = 3.0 * p.film_stress_scale / (p.density_kg_per_m3 * p.L1_m**2)
        self._electric = p.permittivity_F_per_m * p.lambda2_pre**2 / p.L3_m**2  # Pa per V²
        self._spring = 3.0 * p.spring_stiffness_N_per_m / (p.density_kg_per_m3 * p.volume_m3)
        self._spring_rest = p.spring_free_length_m / p.L1_m
        self._preload = 3.0 * p.prestretch_force_N / (p.density_kg_per_m3 * p.volume_m3 * p.L1_m)
        self._b = 1.0 / p.lambda2_pre**2
        self._l2sq = p.lambda2_pre**2
        # Gent locking of branch α: λ² + λ2² + λ⁻²λ2⁻² − 3 = Jα, a quadratic in u = λ².
        s = p.J_alpha + 3.0 - self._l2sq
        disc = math.sqrt(s * s - 4.0 * self._b)
        self._domain = (math.sqrt((s - disc) / 2.0), math.sqrt((s + disc) / 2.0))
        # Gent locking of branch β: r² + r⁻² − 2 = Jβ with r = λ/ζ, a quadratic in r².
        sb = p.J_beta + 2.0
        disc_b = math.sqrt(sb * sb - 4.0)
        self._ratio_domain = (math.sqrt((sb - disc_b) / 2.0), math.sqrt((sb + disc_b) / 2.0))

    # -- the restoring acceleration and its derivative ----------------------------------
    def _alpha(self, lam: Float) -> tuple[Float, Float]:
        """(N, D) of branch α: stress μα·N/D."""
        p = self.params
        numerator = lam - self._b * lam**-3
        invariant = lam * lam + self._l2sq + self._b * lam**-2
        return numerator, 1.0 - (invariant - 3.0) / p.J_alpha

    def _beta(self, lam: Float, zeta: Float) -> tuple[Float, Float]:
        """(N, D) of branch β (λ2 = ζ2, so its in-plane term is 1)."""
        p = self.params
        r = lam / zeta
        numerator = lam / (zeta * zeta) - zeta * zeta * lam**-3
        invariant = r * r + 1.0 + 1.0 / (r * r)
        return numerator, 1.0 - (invariant - 3.0) / p.J_beta

    def accel(self, lam: Float, phi_V: Float, zeta: Float | None = None) -> Float:
        p = self.params
        if zeta is None:
            zeta = self.zeta_default
        na, da = self._alpha(lam)
        nb, db = self._beta(lam, zeta)
        stress = p.mu_alpha_Pa * na / da + p.mu_beta_Pa * nb / db
        stress = stress - self._electric * phi_V * phi_V * lam
        return self._membrane * stress + self._spring * (lam - self._spring_rest) - self._preload

    def daccel(self, lam: Float, phi_V: Float, zeta: Float | None = None) -> Float:
        """∂g/∂λ in closed form: for each branch d(μN/D)/dλ = μ(N'/D + 2N²/(J D²)).

        Both branches have dI/dλ = 2N, which gives the compact second term.
        """
        p = self.params
        if zeta is None:
            zeta = self.zeta_default
        na, da = self._alpha(lam)
        nb, db = self._beta(lam, zeta)
        dna = 1.0 + 3.0 * self._b * lam**-4
        dnb = 1.0 / (zeta * zeta) + 3.0 * zeta * zeta * lam**-4
        dstress = p.mu_alpha_Pa * (dna / da + 2.0 * na * na / (p.J_alpha * da * da))
        dstress = dstress + p.mu_beta_Pa * (dnb / db + 2.0 * nb * nb / (p.J_beta * db * db))
        dstress = dstress - self._electric * phi_V * phi_V
        return self._membrane * dstress + self._spring

    def accel_daccel(self, lam: Float, phi_V: Float, zeta: Float | None = None
                     ) -> tuple[Float, Float]:
        """(g, ∂g/∂λ) in one pass, sharing the branch terms (harmonic balance needs both)."""
        p = self.params
        if zeta is None:
            zeta = self.zeta_default
        inv2 = 1.0 / (lam * lam)
        inv3 = inv2 / lam
        inv4 = inv2 * inv2
        na = lam - self._b * inv3
        da = 1.0 - (lam * lam + self._l2sq + self._b * inv2 - 3.0) / p.J_alpha
        r2 = (lam / zeta) ** 2
        z2 = zeta * zeta
        nb = lam / z2 - z2 * inv3
        db = 1.0 - (r2 + 1.0 + 1.0 / r2 - 3.0) / p.J_beta
        field = self._electric * phi_V * phi_V
        sa, sb = na / da, nb / db
        stress = p.mu_alpha_Pa * sa + p.mu_beta_Pa * sb - field * lam
        dstress = (p.mu_alpha_Pa * ((1.0 + 3.0 * self._b * inv4) / da
                                    + 2.0 * sa * sa / p.J_alpha)
                   + p.mu_beta_Pa * ((1.0 / z2 + 3.0 * z2 * inv4) / db
                                     + 2.0 * sb * sb / p.J_beta)
                   - field)
        g = self._membrane * stress + self._spring * (lam - self._spring_rest) - self._preload
        return g, self._membrane * dstress + self._spring

    def sine_batch_rhs(self, dc_V: float, ac_V: float, omega_rad_s: np.ndarray,
                       phase_rad: np.ndarray, damping_rate: float
                       ) -> Callable[[float, np.ndarray], np.ndarray]:
        """dy/dt of a batch under Φ_i = Φ_DC + Φ_AC sin(ω_i t + φ_i), compiled.

        The drive, g, the damping and dζ/dt in one numba loop (`models.full_compiled`): ≈ 2–4 µs a
        call on the sweep's batches of 32 against ≈ 50–80 µs in numpy, which makes whole
        sweeps 3–4× faster (docs/investigations/2026-12-17-dynamic-methods.md, "The compiled
        equation of motion"). Imported here, on first use, so that commands which never
        integrate do not load numba. A scalar phase is given to every trajectory, as numpy
        would broadcast it; the compiled loop itself checks no lengths, so they are checked
        here.
        """
        from labrig.models.full_compiled import sine_batch_rhs

        return bind_sine_kernel(sine_batch_rhs, self.kernel_constants, self.name, dc_V, ac_V,
                                omega_rad_s, phase_rad, damping_rate)

    @property
    def kernel_constants(self) -> np.ndarray:
        """The model's constants, by name in the order of `models.full_compiled.CONSTANTS`."""
        from labrig.models.full_compiled import CONSTANTS

        p = self.params
        named = {"mu_alpha_Pa": p.mu_alpha_Pa, "mu_beta_Pa": p.mu_beta_Pa, "b": self._b,
                 "lambda2_pre_sq": self._l2sq, "J_alpha": p.J_alpha, "J_beta": p.J_beta,
                 "electric_Pa_per_V2": self._electric, "membrane": self._membrane,
                 "spring": self._spring, "spring_rest": self._spring_rest,
                 "preload": self._preload, "tau_v_s": p.tau_v_s}
        return np.array([named[k] for k in CONSTANTS])

    def dashpot_rate(self, lam: Float, zeta: Float) -> Float:
        """dζ/dt = ζ/(6τv) · Jβ(2λ²/ζ² − 1 − ζ²/λ²) / (Jβ − (λ²/ζ² + ζ²/λ² − 2))."""
        p = self.params
        r2 = (lam / zeta) ** 2
        return (
            zeta
            / (6.0 * p.tau_v_s)
            * p.J_beta
            * (2.0 * r2 - 1.0 - 1.0 / r2)
            / (p.J_beta - (r2 + 1.0 / r2 - 2.0))
        )

    @property
    def electric_coefficient(self) -> float:
        """−∂²g/∂λ∂(Φ²): the voltage term of g is −this·Φ²·λ (s⁻² V⁻²)."""
        return self._membrane * self._electric

    def stretch_domain(self, zeta: float | None = None) -> tuple[float, float]:
        """Where both Gent denominators are positive (λ_hi ≈ 8.246 for the paper).

        Branch α locks at fixed stretches; branch β at fixed ratios λ/ζ, so its bounds
        move with the dashpot.
        """
        zeta = self.zeta_default if zeta is None else zeta
        lo = max(self._domain[0], self._ratio_domain[0] * zeta)
        hi = min(self._domain[1], self._ratio_domain[1] * zeta)
        return (lo, hi)

    def valid_range(self) -> tuple[float, float]:
        return self.stretch_domain()

    @property
    def stretch_limit(self) -> float:
        """The upper locking stretch at the default ζ."""
        return self.stretch_domain()[1]

    def __repr__(self) -> str:
        return f"FullModel({self.params.name!r})"
