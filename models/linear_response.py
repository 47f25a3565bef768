"""Small-signal frequency response about the equilibrium: stretch (and displacement) per volt.

Linearising λ̈ + 2ζ_d ω_n λ̇ + g(λ, Φ) = 0 about (λ_eq, Φ_DC) for Φ = Φ_DC + Φ_AC sin ωt:
the response at f is x = L1·H(ω)·Φ_AC with

    H(ω) = −(∂g/∂Φ) / (ω_n² − ω² + 2iζ_d ω_n ω),   ω_n² = ∂g/∂λ at λ_eq,

(in metres per volt after the factor L1). It neglects what is second order in Φ_AC: the 2f
forcing (Φ_AC²/2) and the mixing back into f. Cheap enough for a GUI overlay curve and for
the doctor's loop check far from resonance.
"""

from __future__ import annotations

import math

import numpy as np

from labrig.models.protocol import ActuatorModel
from labrig.models.statics import equilibrium


def displacement_per_volt(
    model: ActuatorModel, dc_V: float, freq_hz: float | np.ndarray, damping: float = 0.0
) -> complex | np.ndarray:
    """Complex free-end displacement amplitude per volt of AC at `freq_hz` (m/V)."""
    eq = equilibrium(model, dc_V)
    h = max(1.0, 1e-6 * abs(dc_V))
    dg_dphi = (model.accel(eq.stretch, dc_V + h) - model.accel(eq.stretch, dc_V - h)) / (2 * h)
    omega_n_sq = eq.stiffness_per_s2
    omega = 2.0 * math.pi * np.asarray(freq_hz, dtype=float)
    denom = omega_n_sq - omega**2 + 2j * damping * math.sqrt(omega_n_sq) * omega
    out = -model.params.L1_m * dg_dphi / denom
    return complex(out) if np.ndim(out) == 0 else out
