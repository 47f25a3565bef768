"""The full model's equation of motion for a batch of sine-driven runs, compiled by numba.

Time integration spends most of its time in the right-hand side: on the sweep's batches of
a few dozen trajectories, a numpy expression costs its number of operations (≈ 1 µs each),
not its arithmetic, and g, dζ/dt, the drive and the state layout took ≈ 50 of them per
call. Here `terms` computes g and dζ/dt at one state, and `sine_batch_rhs` is the whole
right-hand side of a batch under the drives Φ_i(t) = Φ_DC + Φ_AC sin(ω_i t + φ_i) in one
compiled loop (docs/decisions/0023-compiled-equation-of-motion.md). Other drives take the
model's numpy `accel` and `dashpot_rate`: called from numpy with small arrays, a compiled
function's argument handling costs more than it saves (measured:
docs/investigations/2026-12-17-dynamic-methods.md).

`error_model="numpy"`: a trial stage outside the model's domain gives inf or NaN as numpy
does (the solver then rejects the step), never a Python ZeroDivisionError. No `fastmath`,
so the operations are not reordered: the results match the numpy path to rounding
(tests/models/test_full_compiled.py). `cache=True` keeps the machine code in the user cache
folder (platformdirs' `labrig/numba`, or `NUMBA_CACHE_DIR` when the user sets it; never
beside this file, read-only in a system-wide install), so a new process (a Dask worker, a
test worker) loads it instead of compiling again.
"""

from __future__ import annotations

import math
import os

import numba.core.config
import numpy as np
import platformdirs
from numba import njit


def numba_cache_folder() -> str:
    """Where numba keeps the compiled kernels: NUMBA_CACHE_DIR if set, else the user cache
    folder's `numba/`. numba reads its setting when a `cache=True` function is defined, so
    it is set (below) before the definitions and put back after them: other libraries'
    numba caches stay where numba would put them."""
    return os.environ.get("NUMBA_CACHE_DIR") or str(
        platformdirs.user_cache_path("labrig", appauthor=False) / "numba"
    )


_NUMBA_CACHE_DIR_BEFORE = numba.core.config.CACHE_DIR
numba.core.config.CACHE_DIR = numba_cache_folder()

#: The order of `constants` (`FullModel.kernel_constants` packs them by these names; the
#: kernel unpacks them by position, in this order).
CONSTANTS = ("mu_alpha_Pa", "mu_beta_Pa", "b", "lambda2_pre_sq", "J_alpha", "J_beta",
             "electric_Pa_per_V2", "membrane", "spring", "spring_rest", "preload", "tau_v_s")


@njit(cache=True, error_model="numpy", inline="always")
def terms(lam: float, phi_V: float, zeta: float,
          constants: np.ndarray) -> tuple[float, float]:  # pragma: no cover - compiled
    """(g, dζ/dt) at one state: the two Gent branches, the Maxwell stress, the spring and
    the pre-load (model.md §2), and the dashpot, sharing λ's inverse powers and r² = λ²/ζ²."""
    mu_a, mu_b, b, l2sq = constants[0], constants[1], constants[2], constants[3]
    j_a, j_b, electric, membrane = constants[4], constants[5], constants[6], constants[7]
    spring, rest, preload, tau_v = constants[8], constants[9], constants[10], constants[11]
    lam2 = lam * lam
    inv2 = 1.0 / lam2
    inv3 = inv2 / lam
    z2 = zeta * zeta
    r2 = lam2 / z2
    ir2 = z2 * inv2
    gent_b = r2 + ir2 - 2.0
    stress = (
        mu_a * (lam - b * inv3) / (1.0 - (lam2 + l2sq + b * inv2 - 3.0) / j_a)
        + mu_b * (lam / z2 - z2 * inv3) / (1.0 - gent_b / j_b)
        - electric * phi_V * phi_V * lam
    )
    g = membrane * stress + spring * (lam - rest) - preload
    return g, zeta * (j_b / (6.0 * tau_v)) * (2.0 * r2 - 1.0 - ir2) / (j_b - gent_b)


@njit(cache=True, error_model="numpy")
def sine_batch_rhs(t: float, y: np.ndarray, constants: np.ndarray, dc_V: float, ac_V: float,
                   omega_rad_s: np.ndarray, phase_rad: np.ndarray,
                   damping_rate: float) -> np.ndarray:  # pragma: no cover - compiled
    """dy/dt for y = [λ (n), λ̇ (n), ζ (n)] under the sine drives (a new array each call:
    the solver keeps the one it was given)."""
    n = omega_rad_s.size
    out = np.empty_like(y)
    for i in range(n):
        rate = y[n + i]
        phi = dc_V + ac_V * math.sin(omega_rad_s[i] * t + phase_rad[i])
        g, out[2 * n + i] = terms(y[i], phi, y[2 * n + i], constants)
        out[i] = rate
        out[n + i] = -g - damping_rate * rate
    return out


numba.core.config.CACHE_DIR = _NUMBA_CACHE_DIR_BEFORE  # the kernels above keep their folder
