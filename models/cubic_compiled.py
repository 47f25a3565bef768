"""The cubic model's equation of motion for a batch of sine-driven runs, compiled by numba.

The pattern of `models.full_compiled` (decision 0023) for the published cubic: g(λ, Φ) =
C1 + λ(C2 + C2v Φ² + λ(C3 + λ C4)) and no dashpot (dζ/dt = 0), the drive Φ_i(t) = Φ_DC +
Φ_AC sin(ω_i t + φ_i), the damping and the state layout [λ (n), λ̇ (n), ζ (n)] in one
compiled loop. Its ODE sweeps were a sixth of the cold map's CPU on the numpy path
(docs/investigations/2026-12-24-model-compare-and-studies.md). Same numerics as there: no
`fastmath` (the operations keep their order, so the results match the numpy path to
rounding), `error_model="numpy"`, and the machine code cached in the user cache folder.
"""

from __future__ import annotations

import math

import numba.core.config
import numpy as np
from numba import njit

from labrig.models.full_compiled import numba_cache_folder

_NUMBA_CACHE_DIR_BEFORE = numba.core.config.CACHE_DIR
numba.core.config.CACHE_DIR = numba_cache_folder()

#: The order of `constants` (`CubicModel.kernel_constants` packs them by these names).
CONSTANTS = ("C1", "C2", "C2_voltage", "C3", "C4")


@njit(cache=True, error_model="numpy")
def sine_batch_rhs(t: float, y: np.ndarray, constants: np.ndarray, dc_V: float, ac_V: float,
                   omega_rad_s: np.ndarray, phase_rad: np.ndarray,
                   damping_rate: float) -> np.ndarray:  # pragma: no cover - compiled
    """dy/dt for y = [λ (n), λ̇ (n), ζ (n)] under the sine drives (a new array each call)."""
    c1, c2, c2v, c3, c4 = constants[0], constants[1], constants[2], constants[3], constants[4]
    n = omega_rad_s.size
    out = np.empty_like(y)
    for i in range(n):
        lam = y[i]
        rate = y[n + i]
        phi = dc_V + ac_V * math.sin(omega_rad_s[i] * t + phase_rad[i])
        g = c1 + lam * ((c2 + c2v * phi * phi) + lam * (c3 + lam * c4))
        out[i] = rate
        out[n + i] = -g - damping_rate * rate
        out[2 * n + i] = 0.0 * lam
    return out


numba.core.config.CACHE_DIR = _NUMBA_CACHE_DIR_BEFORE  # the kernel above keeps its folder
