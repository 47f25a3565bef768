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
tests/models/test_hb_compiled_model.py holds it to the numpy path). At few harmonics
(decision 0058) the whole Newton corrector, the tangent, the error estimate and a node's
extrema are one call each (`newton`, `tangent_at`, `estimate`, `extrema`): there each
iteration's dozen numpy calls cost more than their arithmetic; the monodromy is also taken
in real arithmetic (`monodromy`; tests/models/test_hb_compiled.py).
`cache=True` keeps the machine code where `models.full_compiled` keeps its own.
"""

from __future__ import annotations

import math

import numba.core.config
import numpy as np
from numba import njit, types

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

    In real arithmetic: cos and sin of √(−w²) where the step oscillates (w² < 0, the usual
    case), cosh and sinh of √w² where not, sinh(wh)/w = h where |wh| < 1e-8. The same
    matrices as the complex functions' to rounding at a third of their cost (decisions
    0058 and 0059: the monodromy of 4 N = 8192 steps was 5–9 % of a peak search at 109–172
    harmonics)."""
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
            w = math.sqrt(abs(w2))
            wh = w * h
            if wh < 1e-8:
                ch, sh_over_w = 1.0, h
            elif w2 < 0.0:
                ch, sh_over_w = math.cos(wh), math.sin(wh) / w
            else:
                ch, sh_over_w = math.cosh(wh), math.sinh(wh) / w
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


#: `newton`'s model kinds: the full model (its `kernel_constants`) and the cubic (C1, C2,
#: C2_voltage, C3, C4).
KIND_FULL = 0
KIND_CUBIC = 1
#: `newton`'s outcomes: converged, the stretch left the domain, a singular matrix or a
#: non-finite step, no convergence within the iterations.
CONVERGED = 0
LEFT_DOMAIN = 1
SINGULAR = 2
NOT_CONVERGED = 3


@njit(cache=True, error_model="numpy", inline="always")
def _terms(
    kind: int, lam: float, phi: float, zeta: float, c: np.ndarray
) -> tuple[float, float]:  # pragma: no cover - compiled
    """(g, ∂g/∂λ) of the model `kind` at one sample (`CubicModel.accel`/`daccel`'s
    arithmetic for the cubic)."""
    if kind == KIND_FULL:
        return _full_terms(lam, phi, zeta, c)
    c2 = c[1] + c[2] * phi * phi
    return c[0] + lam * (c2 + lam * (c[3] + lam * c[4])), c2 + lam * (2.0 * c[3] + 3.0 * c[4] * lam)


#: LAPACK's dgetrf as numba's own `np.linalg` calls it (its helper library's symbol, so the
#: machine code stays cacheable; scipy's LAPACK underneath): at 70–110 unknowns 2.7–3.8×
#: faster than a compiled loop (decision 0058).
#: It is numba's internal binding, not a public API: where a numba release has moved or
#: changed it, `LAPACK_IN_NUMBA` is False and harmonic balance takes its numpy path at every
#: harmonic count (the same answers, slower at few harmonics), rather than failing to import.
try:
    from numba.np.linalg import _LAPACK

    _GETRF = _LAPACK().numba_xxgetrf(types.float64)
except (ImportError, AttributeError, TypeError):  # pragma: no cover - numba 0.59-0.68 have it
    _GETRF = None
LAPACK_IN_NUMBA = _GETRF is not None
_KIND_DOUBLE = ord("d")


@njit(cache=True, error_model="numpy")
def _lu(ft: np.ndarray, piv: np.ndarray) -> bool:  # pragma: no cover - compiled
    """LU factors (partial pivoting, double precision) of the matrix A whose transpose the
    C-ordered `ft` holds (A in Fortran order), in place; False if singular."""
    m = ft.shape[0]
    return _GETRF(_KIND_DOUBLE, m, m, ft.ctypes, m, piv.ctypes) == 0


@njit(cache=True, error_model="numpy")
def _lu_solve(ft: np.ndarray, piv: np.ndarray, b: np.ndarray) -> None:  # pragma: no cover
    """b ← A⁻¹ b (b: (m, r)) from `_lu`'s factors (L below, U on and above the diagonal
    of A's storage, `ft[j, i]` = A's (i, j); LAPACK's pivots, 1-based row swaps)."""
    m, r = b.shape
    for k in range(m):
        p = piv[k] - 1
        if p != k:
            for j in range(r):
                b[k, j], b[p, j] = b[p, j], b[k, j]
    for i in range(m):
        for k in range(i):
            f = ft[k, i]
            for j in range(r):
                b[i, j] -= f * b[k, j]
    for i in range(m - 1, -1, -1):
        for k in range(i + 1, m):
            f = ft[k, i]
            for j in range(r):
                b[i, j] -= f * b[k, j]
        inv = 1.0 / ft[i, i]
        for j in range(r):
            b[i, j] *= inv


@njit(cache=True, error_model="numpy")
def _inside(lam: np.ndarray, low: float, high: float) -> bool:  # pragma: no cover - compiled
    """Every sample strictly inside (low, high) (a NaN is not)."""
    for i in range(lam.size):
        v = lam[i]
        if not (v > low and v < high):
            return False
    return True


@njit(cache=True, error_model="numpy")
def _synthesis(
    x: np.ndarray, ch: np.ndarray, sh: np.ndarray, out: np.ndarray
) -> None:  # pragma: no cover - compiled
    """out ← λ at its M equally spaced phases from the coefficients x (1, cos kτ, sin kτ,
    …) by the half tables `ch`, `sh` (M/2 + 1, H): cos kτ_i and sin kτ_i for i ≤ M/2; the
    other half by symmetry (cos kτ_{M−i} = cos kτ_i, sin kτ_{M−i} = −sin kτ_i), so half
    the products of a full table."""
    h = ch.shape[1]
    a = np.empty(h)
    b = np.empty(h)
    for k in range(h):
        a[k] = x[2 * k + 1]
        b[k] = x[2 * k + 2]
    c = ch @ a
    s = sh @ b
    half = ch.shape[0] - 1
    m = out.size
    out[0] = x[0] + c[0] + s[0]
    for i in range(1, half):
        out[i] = x[0] + c[i] + s[i]
        out[m - i] = x[0] + c[i] - s[i]
    out[half] = x[0] + c[half] + s[half]


@njit(cache=True, error_model="numpy")
def _folded(g: np.ndarray, e: np.ndarray, o: np.ndarray) -> None:  # pragma: no cover
    """e_i ← g_i + g_{M−i} and o_i ← g_i − g_{M−i} for 0 < i < M/2 (e_0 = g_0,
    e_{M/2} = g_{M/2}, o zero there): Σ_i g_i cos mτ_i = Σ_{i ≤ M/2} e_i cos mτ_i and
    Σ_i g_i sin mτ_i = Σ_{i ≤ M/2} o_i sin mτ_i (the half tables' sums)."""
    m = g.size
    half = m // 2
    e[0], o[0] = g[0], 0.0
    for i in range(1, half):
        e[i] = g[i] + g[m - i]
        o[i] = g[i] - g[m - i]
    e[half], o[half] = g[half], 0.0


@njit(cache=True, error_model="numpy")
def _projected(
    g: np.ndarray, ch: np.ndarray, sh: np.ndarray, e: np.ndarray, o: np.ndarray, out: np.ndarray
) -> None:  # pragma: no cover - compiled
    """out ← the Galerkin projection of the samples g on 1, cos kτ, sin kτ (k ≤ H): the
    numpy path's `project` (1/M, 2/M, 2/M, … times the sums), by the half tables."""
    _folded(g, e, o)
    m = g.size
    total = 0.0
    for i in range(e.size):
        total += e[i]
    pc = ch.T @ e
    ps = sh.T @ o
    out[0] = total / m
    for k in range(ch.shape[1]):
        out[2 * k + 1] = 2.0 * pc[k] / m
        out[2 * k + 2] = 2.0 * ps[k] / m


@njit(cache=True, error_model="numpy")
def _factored(
    y: np.ndarray,
    border: np.ndarray,
    bordered: bool,
    dg: np.ndarray,
    c2: np.ndarray,
    s2: np.ndarray,
    damping: float,
    big: np.ndarray,
    lu: np.ndarray,
    piv: np.ndarray,
) -> bool:  # pragma: no cover - compiled
    """The Jacobian at y = (X, Ω) from the samples of ∂g/∂λ (`assemble`), bordered by
    ∂R/∂Ω and the row `border` where `bordered`, factored into `lu`, `piv` (`_lu`);
    False if singular."""
    n = y.size - 1
    h = (n - 1) // 2
    om = y[n]
    half = c2.shape[0]
    e = np.empty(half)
    o = np.empty(half)
    _folded(dg, e, o)
    re = (c2.T @ e) / dg.size  # the spectrum of ∂g/∂λ, harmonics 0..2H (rfft / M)
    im = (s2.T @ o) / (-dg.size)
    assemble(re, im, h, om, damping, big)
    m = lu.shape[0]
    if bordered:
        big[0, n] = 0.0
        for k in range(1, h + 1):
            kk = float(k)
            a_k, b_k = y[2 * k - 1], y[2 * k]
            big[2 * k - 1, n] = 2.0 * om * (-kk * kk * a_k) + 2.0 * damping * (kk * b_k)
            big[2 * k, n] = 2.0 * om * (-kk * kk * b_k) + 2.0 * damping * (-kk * a_k)
        for j in range(n + 1):
            big[n, j] = border[j]
    for i in range(m):
        for j in range(m):
            lu[j, i] = big[i, j]  # A's transpose: A in LAPACK's column order
    return _lu(lu, piv)


@njit(cache=True, error_model="numpy")
def _unit_along(t: np.ndarray, previous: np.ndarray, out: np.ndarray) -> None:
    """out ← t normalised, pointing along `previous` (`harmonic_balance._oriented`)."""
    norm = 0.0
    dot = 0.0
    for j in range(t.size):
        norm += t[j] * t[j]
        dot += t[j] * previous[j]
    inv = (1.0 if dot >= 0.0 else -1.0) / math.sqrt(norm)
    for j in range(t.size):
        out[j] = t[j] * inv


@njit(cache=True, error_model="numpy")
def newton(
    y_pred: np.ndarray,
    tangent: np.ndarray,
    bordered: bool,
    ch: np.ndarray,
    sh: np.ndarray,
    c2: np.ndarray,
    s2: np.ndarray,
    sin: np.ndarray,
    kind: int,
    c: np.ndarray,
    dc_V: float,
    ac_V: float,
    zeta: float,
    scale: float,
    damping: float,
    low: float,
    high: float,
    tol: float,
    max_iter: int,
    reuse_below: float,
) -> tuple[np.ndarray, int, np.ndarray, int]:  # pragma: no cover - compiled
    """Harmonic balance's Newton corrector in one call, for few harmonics: residual,
    Jacobian, factorisation and steps without a Python round trip per iteration.

    `HarmonicBalance.correct`'s iteration (`bordered`: on the hyperplane through y_pred
    normal to `tangent`, y = (X, Ω), the step and the tangent from one factorisation) or
    `solve_at`'s (not `bordered`: X at the fixed Ω = y_pred[n]); the factors kept once a
    step's max-norm is below `reuse_below`, convergence as `_converged`. Synthesis and
    projection by matrix products in place of FFTs (at small N their call overhead
    exceeds their arithmetic), over half the period by symmetry: `ch`, `sh` (N/2 + 1, H)
    hold cos kτ_i and sin kτ_i (k = 1..H, i ≤ N/2; `_synthesis`, `_projected`), `c2`,
    `s2` (N/2 + 1, 2H + 1) cos mτ_i and sin mτ_i (m = 0..2H: the spectrum of ∂g/∂λ that
    `assemble` reads), `sin` sin τ_i at all N samples. Returns (y,
    iterations, the unit tangent oriented along `tangent`, the outcome: CONVERGED,
    LEFT_DOMAIN, SINGULAR or NOT_CONVERGED).
    """
    h = ch.shape[1]
    n = 2 * h + 1
    samples = sin.size
    m = n + 1 if bordered else n
    om = y_pred[n]
    y = y_pred.copy()
    big = np.empty((n + 1, n + 1))
    lu = np.empty((m, m))
    piv = np.empty(m, dtype=np.int32)
    rhs = np.empty((m, 2))
    g = np.empty(samples)
    dg = np.empty(samples)
    r = np.empty(n)
    proj = np.empty(n)
    lam = np.empty(samples)
    e = np.empty(ch.shape[0])
    o = np.empty(ch.shape[0])
    t_new = tangent.copy()
    have = False
    last = math.inf
    for it in range(1, max_iter + 1):
        if bordered:
            om = y[n]
        _synthesis(y, ch, sh, lam)
        if not _inside(lam, low, high):
            return y, it, t_new, LEFT_DOMAIN
        for i in range(samples):
            a, d = _terms(kind, lam[i], dc_V + ac_V * sin[i], zeta, c)
            g[i] = a * scale
            dg[i] = d * scale
        _projected(g, ch, sh, e, o, proj)
        # the residual Ω²D²X + 2ζ_dΩDX + P g
        r[0] = proj[0]
        for k in range(1, h + 1):
            a_k, b_k = y[2 * k - 1], y[2 * k]
            kk = float(k)
            d2a, d2b = -kk * kk * a_k, -kk * kk * b_k
            d1a, d1b = kk * b_k, -kk * a_k
            r[2 * k - 1] = (om * om) * d2a + (2.0 * damping * om) * d1a + proj[2 * k - 1]
            r[2 * k] = (om * om) * d2b + (2.0 * damping * om) * d1b + proj[2 * k]
        if not have:
            if not _factored(y, tangent, bordered, dg, c2, s2, damping, big, lu, piv):
                return y, it, t_new, SINGULAR
            have = True
        for i in range(n):
            rhs[i, 0] = -r[i]
            rhs[i, 1] = 0.0
        if bordered:
            s = 0.0
            for j in range(n + 1):
                s += tangent[j] * (y[j] - y_pred[j])
            rhs[n, 0] = -s
            rhs[n, 1] = 1.0
        _lu_solve(lu, piv, rhs)
        size = 0.0
        for i in range(m):
            v = rhs[i, 0]
            if not (math.isfinite(v) and math.isfinite(rhs[i, 1])):
                return y, it, t_new, SINGULAR
            y[i] += v
            if abs(v) > size:
                size = abs(v)
        if size < tol or (math.isfinite(last) and size < 1e-4 and size * size / last < tol):
            _synthesis(y, ch, sh, lam)
            if not _inside(lam, low, high):
                return y, it, t_new, LEFT_DOMAIN
            if bordered:
                _unit_along(rhs[:, 1].copy(), tangent, t_new)
            return y, it, t_new, CONVERGED
        if size >= reuse_below:
            have = False
        last = size
    return y, max_iter, t_new, NOT_CONVERGED


@njit(cache=True, error_model="numpy")
def tangent_at(
    y: np.ndarray,
    previous: np.ndarray,
    ch: np.ndarray,
    sh: np.ndarray,
    c2: np.ndarray,
    s2: np.ndarray,
    sin: np.ndarray,
    kind: int,
    c: np.ndarray,
    dc_V: float,
    ac_V: float,
    zeta: float,
    scale: float,
    damping: float,
    low: float,
    high: float,
) -> tuple[np.ndarray, int]:  # pragma: no cover - compiled
    """`HarmonicBalance.tangent` on the response curve in one call (tables as `newton`'s):
    the unit tangent at y = (X, Ω), oriented along `previous`, from the Jacobian bordered
    by `previous`; and the outcome (CONVERGED, LEFT_DOMAIN or SINGULAR)."""
    n = 2 * ch.shape[1] + 1
    samples = sin.size
    out = previous.copy()
    lam = np.empty(samples)
    _synthesis(y, ch, sh, lam)
    if not _inside(lam, low, high):
        return out, LEFT_DOMAIN
    dg = np.empty(samples)
    for i in range(samples):
        dg[i] = _terms(kind, lam[i], dc_V + ac_V * sin[i], zeta, c)[1] * scale
    big = np.empty((n + 1, n + 1))
    lu = np.empty((n + 1, n + 1))
    piv = np.empty(n + 1, dtype=np.int32)
    if not _factored(y, previous, True, dg, c2, s2, damping, big, lu, piv):
        return out, SINGULAR
    rhs = np.zeros((n + 1, 1))
    rhs[n, 0] = 1.0
    _lu_solve(lu, piv, rhs)
    for i in range(n + 1):
        if not math.isfinite(rhs[i, 0]):
            return out, SINGULAR
    _unit_along(rhs[:, 0].copy(), previous, out)
    return out, CONVERGED


@njit(cache=True, error_model="numpy")
def estimate(
    x: np.ndarray,
    om: float,
    ch: np.ndarray,
    sh: np.ndarray,
    sin: np.ndarray,
    kind: int,
    c: np.ndarray,
    dc_V: float,
    ac_V: float,
    zeta: float,
    scale: float,
    damping: float,
    low: float,
    high: float,
) -> float:  # pragma: no cover - compiled
    """`HarmonicBalance.estimate` in one call: max of the time-domain residual
    Ω²λ'' + 2ζ_dΩλ' + g/ω_n² of the coefficients x (n = 2H + 1) at the M samples of
    `sin` (the half tables `ch`, `sh` as `newton`'s, on the finer grid), relative to the
    amplitude ½(max − min) of λ there; inf where λ leaves (low, high)."""
    n = x.size
    h = (n - 1) // 2
    lam = np.empty(sin.size)
    _synthesis(x, ch, sh, lam)
    if not _inside(lam, low, high):
        return math.inf
    linear = np.zeros(n)
    for k in range(1, h + 1):
        kk = float(k)
        a_k, b_k = x[2 * k - 1], x[2 * k]
        linear[2 * k - 1] = (om * om) * (-kk * kk * a_k) + (2.0 * damping * om) * (kk * b_k)
        linear[2 * k] = (om * om) * (-kk * kk * b_k) + (2.0 * damping * om) * (-kk * a_k)
    lin = np.empty(sin.size)
    _synthesis(linear, ch, sh, lin)
    worst = 0.0
    lo, hi = math.inf, -math.inf
    for i in range(lam.size):
        v = lam[i]
        lo, hi = min(lo, v), max(hi, v)
        r = abs(lin[i] + _terms(kind, v, dc_V + ac_V * sin[i], zeta, c)[0] * scale)
        if r > worst:
            worst = r
    return worst / max(0.5 * (hi - lo), 1e-12)


@njit(cache=True, error_model="numpy")
def extrema(
    x: np.ndarray, ch: np.ndarray, sh: np.ndarray
) -> tuple[float, float]:  # pragma: no cover - compiled
    """(min, max) of λ over a period at the 2(len(ch) − 1) samples of the half tables,
    each refined by the parabola through its sample and their neighbours
    (`harmonic_balance._extremum`'s rule, the first extreme sample as numpy's
    argmin/argmax)."""
    wave = np.empty(2 * (ch.shape[0] - 1))
    _synthesis(x, ch, sh, wave)
    size = wave.size
    i_lo = i_hi = 0
    for i in range(1, size):
        if wave[i] < wave[i_lo]:
            i_lo = i
        if wave[i] > wave[i_hi]:
            i_hi = i
    out = np.empty(2)
    for j, i in enumerate((i_lo, i_hi)):
        a, b, c = wave[i - 1 if i > 0 else size - 1], wave[i], wave[(i + 1) % size]
        curvature = a - 2.0 * b + c
        out[j] = b if curvature == 0 else b - (c - a) ** 2 / (8.0 * curvature)
    return out[0], out[1]


numba.core.config.CACHE_DIR = _NUMBA_CACHE_DIR_BEFORE  # the kernels above keep their folder
