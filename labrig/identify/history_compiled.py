"""The creep model's loops along a session's history, compiled by numba (decision 0056).

A film fit and, far more, its posterior evaluate the film along every session's history
thousands of times: each evaluation runs Heun's method over some hundreds of merged steps,
two Newton solves of the equilibrium and two dashpot rates a step, then a Newton solve per
data point, each chain of solves started by the statics' bracketing search. In Python
those scalar loops were three quarters of a posterior evaluation (the recovery
benchmark's seed 7); here they are plain compiled loops.

They are the same arithmetic as `FullModel.accel`, `.daccel`, `.dashpot_rate`,
`labrig.identify.history.FilmAlongHistory` and `models.statics.equilibrium` (with scipy's
`brentq` loop) in the same order: λ's powers by `pow`, as Python's `**` computes them, and
no `fastmath`, so nothing is reordered. The results are the Python path's bit for bit
(tests/labrig/identify/test_history.py). Where the Python path would take another branch
(a Newton solve that fails, a bracketing search that would raise), a loop stops and
returns where; the caller does that point in Python, exactly as before, and resumes the
loop after it.

`cache=True` keeps the machine code in labrig's numba cache folder (as
`labrig.models.full_compiled` does), so a new process, such as a posterior's pool worker,
loads it instead of compiling again. The constants are `FullModel.kernel_constants`.
"""

from __future__ import annotations

import math

import numba.core.config
import numpy as np
from numba import njit

from labrig.models.full_compiled import numba_cache_folder

_NUMBA_CACHE_DIR_BEFORE = numba.core.config.CACHE_DIR
numba.core.config.CACHE_DIR = numba_cache_folder()

#: Newton's iterations and its relative tolerance (as `FilmAlongHistory._solve`).
NEWTON_ITERATIONS = 30
NEWTON_TOL = 1e-13
#: The stretch step of the central differences (as `labrig.identify.history._H`).
H = 1e-4


@njit(cache=True, error_model="numpy", inline="always")
def _accel(lam: float, phi: float, zeta: float, c: np.ndarray) -> float:  # pragma: no cover
    """`FullModel.accel` at one state, term by term."""
    mu_a, mu_b, b, l2sq, j_a, j_b = c[0], c[1], c[2], c[3], c[4], c[5]
    electric, membrane, spring, rest, preload = c[6], c[7], c[8], c[9], c[10]
    na = lam - b * lam**-3.0
    da = 1.0 - ((lam * lam + l2sq + b * lam**-2.0) - 3.0) / j_a
    r = lam / zeta
    nb = lam / (zeta * zeta) - zeta * zeta * lam**-3.0
    db = 1.0 - ((r * r + 1.0 + 1.0 / (r * r)) - 3.0) / j_b
    stress = mu_a * na / da + mu_b * nb / db
    stress = stress - electric * phi * phi * lam
    return membrane * stress + spring * (lam - rest) - preload


@njit(cache=True, error_model="numpy", inline="always")
def _daccel(lam: float, phi: float, zeta: float, c: np.ndarray) -> float:  # pragma: no cover
    """`FullModel.daccel` at one state, term by term."""
    mu_a, mu_b, b, l2sq, j_a, j_b = c[0], c[1], c[2], c[3], c[4], c[5]
    electric, membrane, spring = c[6], c[7], c[8]
    na = lam - b * lam**-3.0
    da = 1.0 - ((lam * lam + l2sq + b * lam**-2.0) - 3.0) / j_a
    r = lam / zeta
    nb = lam / (zeta * zeta) - zeta * zeta * lam**-3.0
    db = 1.0 - ((r * r + 1.0 + 1.0 / (r * r)) - 3.0) / j_b
    dna = 1.0 + 3.0 * b * lam**-4.0
    dnb = 1.0 / (zeta * zeta) + 3.0 * zeta * zeta * lam**-4.0
    dstress = mu_a * (dna / da + 2.0 * na * na / (j_a * da * da))
    dstress = dstress + mu_b * (dnb / db + 2.0 * nb * nb / (j_b * db * db))
    dstress = dstress - electric * phi * phi
    return membrane * dstress + spring


@njit(cache=True, error_model="numpy", inline="always")
def _dashpot_rate(
    lam: float, zeta: float, c: np.ndarray, two: float
) -> float:  # pragma: no cover - compiled
    """`FullModel.dashpot_rate` (its square by `pow`, as `**` computes it: see `heun`)."""
    j_b, tau_v = c[5], c[11]
    r2 = (lam / zeta) ** two
    return zeta / (6.0 * tau_v) * j_b * (2.0 * r2 - 1.0 - 1.0 / r2) / (j_b - (r2 + 1.0 / r2 - 2.0))


@njit(cache=True, error_model="numpy", inline="always")
def _newton(
    phi: float, zeta: float, guess: float, c: np.ndarray
) -> tuple[float, bool]:  # pragma: no cover - compiled
    """λ_eq by Newton from `guess`, and whether it converged (where not, the caller's
    Python path takes over: the same Newton, then the bracketing search)."""
    lam = guess
    for _ in range(NEWTON_ITERATIONS):
        g = _accel(lam, phi, zeta, c)
        d = _daccel(lam, phi, zeta, c)
        if not (d > 0 and math.isfinite(g)):
            return lam, False
        step = g / d
        lam -= step
        if abs(step) < NEWTON_TOL * lam:
            return lam, True
    return lam, False


@njit(cache=True, error_model="numpy", inline="always")
def _rate(
    lam: float, phi: float, zeta: float, amp: float, c: np.ndarray, two: float
) -> float:  # pragma: no cover - compiled
    """`FilmAlongHistory._rate`: the dashpot's rate averaged over the vibration."""
    if amp <= 0:
        return _dashpot_rate(lam, zeta, c, two)
    g1 = _daccel(lam, phi, zeta, c)
    g2 = (_daccel(lam + H, phi, zeta, c) - _daccel(lam - H, phi, zeta, c)) / (2 * H)
    mean = lam - (g2 / 2) * amp**two / (2 * g1)
    r0 = _dashpot_rate(mean, zeta, c, two)
    curv = _dashpot_rate(mean + H, zeta, c, two) - 2 * r0 + _dashpot_rate(mean - H, zeta, c, two)
    return r0 + curv / H**two * amp**two / 4


@njit(cache=True, error_model="numpy")
def heun(
    t: np.ndarray,
    v: np.ndarray,
    a: np.ndarray,
    zeta: np.ndarray,
    lam: float,
    start: int,
    c: np.ndarray,
    two: float,
) -> tuple[int, float]:  # pragma: no cover - compiled
    """Heun's steps `start`, `start` + 1, … of `FilmAlongHistory._integrate`, writing
    `zeta[i + 1]`; `lam` is the previous step's λ_eq (the guess). Returns (the step it
    stopped at, λ_eq then): `t.size − 1` when done, else the step whose Newton solve
    failed, not done (`zeta[i + 1]` not written), with the guess it was given.

    `two` is the exponent of the squares, 2, passed at run time so that they are libm's
    `pow(x, 2)`, as Python's `x**2` is: a constant 2 is folded into x·x, which differs
    from `pow` in the last bit for about one input in 10³, and the dashpot rate's second
    difference (step 1e-4) makes one bit a relative 1e-10 of the tracked f_r."""
    for i in range(start, t.size - 1):
        h = t[i + 1] - t[i]
        z = zeta[i]
        lam_a, ok = _newton(v[i], z, lam, c)
        if not ok:
            return i, lam
        k1 = _rate(lam_a, v[i], z, a[i], c, two)
        lam_b, ok = _newton(v[i + 1], z + h * k1, lam_a, c)
        if not ok:
            return i, lam
        k2 = _rate(lam_b, v[i + 1], z + h * k1, a[i + 1], c, two)
        zeta[i + 1] = z + 0.5 * h * (k1 + k2)
        lam = lam_a
    return t.size - 1, lam


@njit(cache=True, error_model="numpy")
def newton_chain(
    phi: np.ndarray, zeta: np.ndarray, out: np.ndarray, start: int, guess: float, c: np.ndarray
) -> int:  # pragma: no cover - compiled
    """λ_eq at points `start`, `start` + 1, … each by Newton from the one before (the first
    from `guess`), into `out`. Returns where it stopped: `phi.size` when done, else the
    point whose solve failed (not written)."""
    for k in range(start, phi.size):
        lam, ok = _newton(phi[k], zeta[k], guess, c)
        if not ok:
            return k
        out[k] = lam
        guess = lam
    return phi.size


#: scipy's `brentq` as `models.statics` calls it: xtol 1e-13, its default rtol (4 ε) and
#: iterations.
BRENTQ_XTOL = 1e-13
BRENTQ_RTOL = 4.0 * 2.220446049250313e-16
BRENTQ_ITERATIONS = 100


@njit(cache=True, error_model="numpy", inline="always")
def _brentq(
    xa: float, xb: float, phi: float, zeta: float, c: np.ndarray
) -> tuple[float, bool]:  # pragma: no cover - compiled
    """The root of g in [xa, xb] by scipy's `brentq` (its C loop, step for step), and
    whether it converged as scipy's would have returned (False: a NaN, no sign change or
    no convergence, where scipy raises; the caller's Python path then does it)."""
    xpre, xcur = xa, xb
    xblk, fblk, spre, scur = 0.0, 0.0, 0.0, 0.0
    fpre = _accel(xpre, phi, zeta, c)
    fcur = _accel(xcur, phi, zeta, c)
    if math.isnan(fpre) or math.isnan(fcur):
        return 0.0, False
    if fpre == 0:
        return xpre, True
    if fcur == 0:
        return xcur, True
    if (fpre < 0) == (fcur < 0):
        return 0.0, False
    for _ in range(BRENTQ_ITERATIONS):
        if fpre != 0 and fcur != 0 and ((fpre < 0) != (fcur < 0)):
            xblk = xpre
            fblk = fpre
            spre = scur = xcur - xpre
        if abs(fblk) < abs(fcur):
            xpre = xcur
            xcur = xblk
            xblk = xpre
            fpre = fcur
            fcur = fblk
            fblk = fpre
        delta = (BRENTQ_XTOL + BRENTQ_RTOL * abs(xcur)) / 2
        sbis = (xblk - xcur) / 2
        if fcur == 0 or abs(sbis) < delta:
            return xcur, True
        if abs(spre) > delta and abs(fcur) < abs(fpre):
            if xpre == xblk:  # interpolate
                stry = -fcur * (xcur - xpre) / (fcur - fpre)
            else:  # extrapolate
                dpre = (fpre - fcur) / (xpre - xcur)
                dblk = (fblk - fcur) / (xblk - xcur)
                stry = -fcur * (fblk * dblk - fpre * dpre) / (dblk * dpre * (fblk - fpre))
            if 2 * abs(stry) < min(abs(spre), 3 * abs(sbis) - delta):  # good short step
                spre = scur
                scur = stry
            else:  # bisect
                spre = sbis
                scur = sbis
        else:  # bisect
            spre = sbis
            scur = sbis
        xpre = xcur
        fpre = fcur
        if abs(scur) > delta:
            xcur += scur
        else:
            xcur += delta if sbis > 0 else -delta
        fcur = _accel(xcur, phi, zeta, c)
        if math.isnan(fcur):
            return 0.0, False
    return xcur, False


@njit(cache=True, error_model="numpy")
def bracketed_equilibrium(
    grid: np.ndarray, phi: float, zeta: float, pre: float, c: np.ndarray
) -> tuple[float, bool]:  # pragma: no cover - compiled
    """`models.statics.equilibrium(...).stretch` on its own grid (`grid`, the statics'
    geometric grid over the domain): every sign change of g bracketed and refined by
    `_brentq`, the stable roots (∂g/∂λ > 0) kept and the one nearest the pre-stretch `pre`
    returned (the first of equals, as `min` does). False where the statics would raise
    (no root, none stable, a NaN in a refinement): the caller's Python path then does it."""
    best, found = 0.0, False
    g_prev = _accel(grid[0], phi, zeta, c)
    for i in range(grid.size - 1):
        g_next = _accel(grid[i + 1], phi, zeta, c)
        if math.isfinite(g_prev) and math.isfinite(g_next) and np.sign(g_prev) != np.sign(g_next):
            root, ok = _brentq(grid[i], grid[i + 1], phi, zeta, c)
            if not ok:
                return 0.0, False
            if _daccel(root, phi, zeta, c) > 0 and (not found or abs(root - pre) < abs(best - pre)):
                best, found = root, True
        g_prev = g_next
    return best, found


numba.core.config.CACHE_DIR = _NUMBA_CACHE_DIR_BEFORE  # the kernels above keep their folder
