"""Harmonic balance's inner loops, compiled by numba: the Jacobian's assembly, the
Floquet monodromy product and the full model's g and ∂g/∂λ on the samples.

Each is a loop over small arrays that numpy runs as many vectorised operations, each
paying its call overhead: the Galerkin matrix of ∂g/∂λ read from its spectrum by index
tables (twelve fancy-indexed passes over an n × n matrix) and the monodromy's exact
exponentials of thousands of 2 × 2 steps, multiplied by pairwise reduction. Here each is
one pass. The arithmetic is the numpy path's, operation for operation (no `fastmath`):
the assembled matrix is the same to the bit, the monodromy the same product taken in
sequence instead of pairwise, so the same to rounding (tests/models/test_hb_compiled.py;
docs/decisions/0053-harmonic-balance-speed-candidates.md measures what each saves). The
model's terms: `FullModel.accel_daccel` is some sixty numpy operations on arrays of 64–2048
samples, each paying its call overhead (≈ 100 µs a call, more than the FFTs and, below 40
harmonics, the factorisation); here one loop (decision 0057;
tests/models/test_hb_compiled_model.py holds it to the numpy path).
`cache=True` keeps the machine code where `models.full_compiled` keeps its own.
"""

from __future__ import annotations

import math

import numba.core.config
import numpy as np
from numba import njit

from labrig.models.full_compiled import numba_cache_folder

_NUMBA_CACHE_DIR_BEFORE = numba.core.config.CACHE_DIR
numba.core.config.CACHE_DIR = numba_cache_folder()


@njit(cache=True, error_model="numpy")
def assemble(
    re: np.ndarray, im: np.ndarray, h: int, om: float, damping: float, big: np.ndarray
) -> None:  # pragma: no cover - compiled
    """Write the Jacobian ∂R/∂X (n = 2h + 1 rows and columns) into `big[:n, :n]`.

    `re`, `im`: the spectrum of ∂g/∂λ (rfft / N, at least 2h + 1 entries). The Galerkin
    matrix of multiplication by it in the real basis (1, cos τ, sin τ, ..., cos hτ,
    sin hτ): a Toeplitz part (harmonic j − k) plus a Hankel part (j + k); then the
    linear part Ω²D² + 2ζ_dΩD on the 2 × 2 blocks of each harmonic.
    """
    big[0, 0] = re[0]
    for k in range(1, h + 1):
        # row 0 (j = 0): |j − k| = k, sign −1, and j + k = k
        big[0, 2 * k - 1] = 0.5 * (re[k] + re[k])
        big[0, 2 * k] = 0.5 * (-im[k] - im[k])
        big[2 * k - 1, 0] = 2.0 * re[k]
        big[2 * k, 0] = -2.0 * im[k]
    # the Toeplitz index |j − k| and its sign by k below, at and above j: no branch in the
    # inner loops (1.6× faster at 55–172 harmonics than one loop with the sign computed
    # per entry, the same matrix to the bit; decision 0059)
    for j in range(1, h + 1):
        r1, r2 = big[2 * j - 1], big[2 * j]
        for k in range(1, j):  # j − k > 0: sign +1
            a_re, a_im = re[j - k], im[j - k]
            b_re, b_im = re[j + k], im[j + k]
            r1[2 * k - 1] = a_re + b_re
            r1[2 * k] = a_im - b_im
            r2[2 * k - 1] = -(a_im + b_im)
            r2[2 * k] = a_re - b_re
        a_re, a_im = re[0], 0.0 * im[0]  # j = k: sign 0
        b_re, b_im = re[2 * j], im[2 * j]
        r1[2 * j - 1] = a_re + b_re
        r1[2 * j] = a_im - b_im
        r2[2 * j - 1] = -(a_im + b_im)
        r2[2 * j] = a_re - b_re
        for k in range(j + 1, h + 1):  # j − k < 0: sign −1
            a_re, a_im = re[k - j], -im[k - j]
            b_re, b_im = re[j + k], im[j + k]
            r1[2 * k - 1] = a_re + b_re
            r1[2 * k] = a_im - b_im
            r2[2 * k - 1] = -(a_im + b_im)
            r2[2 * k] = a_re - b_re
    for k in range(1, h + 1):
        lin_diag = (om * om) * (-float(k) * k)
        lin_off = (2.0 * damping * om) * float(k)
        big[2 * k - 1, 2 * k - 1] += lin_diag
        big[2 * k, 2 * k] += lin_diag
        big[2 * k - 1, 2 * k] += lin_off
        big[2 * k, 2 * k - 1] -= lin_off


@njit(cache=True, error_model="numpy")
def monodromy(
    stiffness: np.ndarray, oms: np.ndarray, damping: float
) -> np.ndarray:  # pragma: no cover - compiled
    """Monodromy matrices (P, 2, 2) of P solutions from k(τ) (P, steps) at the midpoints
    of equal steps and Ω (P,): `models.floquet.monodromy`'s exponential midpoint rule,
    exp(A h) = e^{−βh} [cosh(wh) I + sinh(wh)/w · (A + β I)] with A = [[0, 1], [−q, −2β]],
    w² = β² − q, the steps' exponentials multiplied in order E_{m−1} ··· E_0.

    In real arithmetic: w is real where w² > 0 (cosh, sinh) and imaginary where w² < 0
    (cosh(wh) = cos(|w|h), sinh(wh)/w = sin(|w|h)/|w|), the same values as the complex
    functions' to rounding at a third of their cost (decision 0059: the monodromy of
    4 N = 8192 steps is 5–9 % of a peak search at 109–172 harmonics)."""
    p_count, steps = stiffness.shape
    h = 2.0 * math.pi / steps
    out = np.empty((p_count, 2, 2))
    for p in range(p_count):
        om = oms[p]
        beta = damping / om
        decay = math.exp(-beta * h)
        m00, m01, m10, m11 = 1.0, 0.0, 0.0, 1.0
        for j in range(steps):
            q = stiffness[p, j] / (om * om)
            w2 = beta * beta - q
            if w2 >= 0.0:
                w = math.sqrt(w2)
                wh = w * h
                ch = math.cosh(wh)
                sh_over_w = h if wh < 1e-8 else math.sinh(wh) / w
            else:
                w = math.sqrt(-w2)
                wh = w * h
                ch = math.cos(wh)
                sh_over_w = h if wh < 1e-8 else math.sin(wh) / w
            e00 = decay * (ch + beta * sh_over_w)
            e01 = decay * sh_over_w
            e10 = decay * (-q * sh_over_w)
            e11 = decay * (ch - beta * sh_over_w)
            m00, m01, m10, m11 = (
                e00 * m00 + e01 * m10,
                e00 * m01 + e01 * m11,
                e10 * m00 + e11 * m10,
                e10 * m01 + e11 * m11,
            )
        out[p, 0, 0], out[p, 0, 1], out[p, 1, 0], out[p, 1, 1] = m00, m01, m10, m11
    return out


@njit(cache=True, error_model="numpy", inline="always")
def _full_terms(
    lam: float, phi: float, zeta: float, c: np.ndarray
) -> tuple[float, float]:  # pragma: no cover - compiled
    """(g, ∂g/∂λ) of the full model at one sample: `FullModel.accel_daccel`'s arithmetic,
    operation for operation; `c` is `FullModel.kernel_constants` (the order of
    `models.full_compiled.CONSTANTS`)."""
    mu_a, mu_b, b, l2sq, j_a, j_b = c[0], c[1], c[2], c[3], c[4], c[5]
    electric, membrane, spring, rest, preload = c[6], c[7], c[8], c[9], c[10]
    inv2 = 1.0 / (lam * lam)
    inv3 = inv2 / lam
    inv4 = inv2 * inv2
    na = lam - b * inv3
    da = 1.0 - (lam * lam + l2sq + b * inv2 - 3.0) / j_a
    r = lam / zeta
    r2 = r * r
    z2 = zeta * zeta
    nb = lam / z2 - z2 * inv3
    db = 1.0 - (r2 + 1.0 + 1.0 / r2 - 3.0) / j_b
    field = electric * phi * phi
    sa, sb = na / da, nb / db
    stress = mu_a * sa + mu_b * sb - field * lam
    dstress = (
        mu_a * ((1.0 + 3.0 * b * inv4) / da + 2.0 * sa * sa / j_a)
        + mu_b * ((1.0 / z2 + 3.0 * z2 * inv4) / db + 2.0 * sb * sb / j_b)
        - field
    )
    g = membrane * stress + spring * (lam - rest) - preload
    return g, membrane * dstress + spring


@njit(cache=True, error_model="numpy")
def full_accel(
    lam: np.ndarray,
    sin: np.ndarray,
    dc_V: float,
    ac_V: float,
    zeta: float,
    c: np.ndarray,
    scale: float,
) -> np.ndarray:  # pragma: no cover - compiled
    """scale·g(λ_i, Φ_DC + Φ_AC sin τ_i) of the full model at the samples λ_i."""
    out = np.empty(lam.size)
    for i in range(lam.size):
        out[i] = _full_terms(lam[i], dc_V + ac_V * sin[i], zeta, c)[0] * scale
    return out


@njit(cache=True, error_model="numpy")
def full_accel_daccel(
    lam: np.ndarray,
    sin: np.ndarray,
    dc_V: float,
    ac_V: float,
    zeta: float,
    c: np.ndarray,
    scale: float,
) -> tuple[np.ndarray, np.ndarray]:  # pragma: no cover - compiled
    """scale·(g, ∂g/∂λ) of the full model at the samples λ_i (see `full_accel`)."""
    g = np.empty(lam.size)
    dg = np.empty(lam.size)
    for i in range(lam.size):
        a, d = _full_terms(lam[i], dc_V + ac_V * sin[i], zeta, c)
        g[i], dg[i] = a * scale, d * scale
    return g, dg


@njit(cache=True, error_model="numpy")
def full_daccel(
    lam: np.ndarray, phi: np.ndarray, zeta: float, c: np.ndarray, scale: float
) -> np.ndarray:  # pragma: no cover - compiled
    """scale·∂g/∂λ of the full model at λ (P, m) with the drive Φ (m,) along each row."""
    rows, m = lam.shape
    out = np.empty((rows, m))
    for p in range(rows):
        for j in range(m):
            out[p, j] = _full_terms(lam[p, j], phi[j], zeta, c)[1] * scale
    return out


numba.core.config.CACHE_DIR = _NUMBA_CACHE_DIR_BEFORE  # the kernels above keep their folder
