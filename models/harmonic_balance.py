"""Harmonic balance: the steady periodic response as a truncated Fourier series (model.md §4.5).

In the drive phase τ = ωt the equation of motion reads

    Ω² λ'' + 2 ζ_d Ω λ' + g(λ, Φ_DC + Φ_AC sin τ, ζ0)/ω_n² = 0,     Ω = ω/ω_n,

and λ(τ) = a0 + Σ_{k=1..H} (a_k cos kτ + b_k sin kτ). The Φ² forcing acts at 0, f and 2f;
the nonlinearity feeds every harmonic, and near the Gent lock it feeds them strongly.

**Discretisation.** Alternating frequency/time by FFT: coefficients → N samples (N a power
of two ≥ 4(2H + 1)) → g → coefficients. The Jacobian P·diag(∂g/∂λ)·Γ is assembled from the
Fourier coefficients of ∂g/∂λ (a Toeplitz-plus-Hankel matrix in the real basis, read by
one compiled loop, `models.hb_compiled`), O(H²) rather than O(H²N), written straight into
the bordered matrix with the linear part on its 2 × 2 blocks; Newton solves R = 0, one LU
factorisation (single precision: it only steers the steps) giving the step and the curve's
tangent, and keeps the factors once the steps are small (chord steps at the cost of a
residual). Up to COMPILED_NEWTON_MAX_H harmonics (the full and the cubic model) the
corrector runs as one compiled call instead (`hb_compiled.newton`: matrix products for the
transforms, LAPACK's double-precision factors), as do the tangent, the error estimate and
the extrema: there the per-call overhead of the numpy path was most of the cost
(decision 0058).

**Number of harmonics from an error estimate.** After every converged solution the
residual of the *time-domain* equation is evaluated on a grid twice as fine as the
one the balance was solved on; relative to the solution's amplitude it measures what the
truncation (and aliasing) leaves out. Above `residual_tol` the number of harmonics grows by
a quarter (HARMONIC_FACTOR) and the point is solved again; where the solution truncated to
H/1.25 harmonics is below a quarter of the tolerance, H is lowered again (past a peak).
So H follows the Gent stiffening along the curve both ways (8 at small drive, a hundred
and more near the lock). The peak search (`find_peak`) fits H from RMS_FROM_HARMONICS on to
the estimate's RMS norm instead of its max norm (NODE_RMS_RATIO, PEAK_RMS_RATIO) wherever
a bound on the waveform's largest stretch stays below RMS_BELOW_FRACTION of the film's
stretch limit: the max norm is set by the Gent lock's spike once a period, which the
peak's frequency hardly feels but the largest stretch, and so where the film ends, does;
near the limit and beyond it the max norm decides as before, so the film's verdicts stay
its (decision 0063).

**Continuation** in frequency is pseudo-arclength: the unknowns are (X, Ω), the tangent
comes from the bordered Jacobian, the predictor is of second order (the bend from the last
two tangents), the corrector stays on the hyperplane normal to the tangent, so the curve is
followed through folds. A curve starts below the resonance (0.85 f_n, else 0.6 f_n), where
the response is usually small: Newton from the equilibrium, else the same pseudo-arclength
continuation at fixed Ω with the drive fraction d (Φ_AC·d) as the curve's parameter, from
d = 0 (the equilibrium, exact) to d = 1, H grown to the error estimate on the way. It goes
on through a fold in d, where the response at Ω jumps to a large branch as the drive grows
(near the Gent lock at 15 and 20 kV + 2 kV AC; plain steps in Φ_AC stalled there).

**Stability** of every solution from its Floquet multipliers (`models.floquet`, the
monodromy matrix of the variational equation, its product taken by the compiled loop of
`models.hb_compiled`); branches are labelled stable/unstable, and
a real multiplier leaving the unit circle names the bifurcation: through +1 a fold, through
−1 period doubling (the period-1 branch then loses stability to an f/2 response, which
this method does not follow). A fold is then located at the extremum of Ω along the
arclength around the node where the frequency turns (not between two nodes), so its
frequency does not depend on the node spacing.

The resonance is the largest amplitude (½(max − min) of λ, as in the sweep) along the
curve, refined between nodes by maximising along the arclength; its search takes
arclength steps up to `peak_step_max` (0.3, the curve's own 0.05), since the nodes only
have to bracket the maximum and the folds (docs/decisions/0020), and holds the error
estimate to `peak_residual_tol` (1e-3, the curve's own 1e-6): the peak's frequency needs
far fewer harmonics than the waveform (measured: ≤ 0.34 mHz over the map). Its nodes are
held only to `peak_node_residual_tol` (3e-2); the three around the peak are solved again
to 1e-3 before the refinement (decision 0057). A curve through a fold stops on the
unstable branch just past the fold where the peak's branch ends (the top a bench sweeping
up reaches); a curve without one stops once it has come down to half the peak on a stable
branch above it. The search band is
0.6–1.8 f_n; a curve still climbing at its end is followed on up to 3 f_n
(`HBSettings.peak_band_max`), every solution inside the stretch limits as everywhere, and
a peak found there says so in a warning. The dashpot is frozen at
ζ0 (the relaxed state a run starts from): over the milliseconds of a period it creeps by
~1e-5 and its own damping (ratio ≈ 6.5e-7) is negligible beside ζ_d. A failed Newton or
continuation is a `NoConvergenceError` (or a status on the curve), a solution reaching the
stretch limit a `StretchLimitError`; no silent values.
"""

from __future__ import annotations

import functools
import itertools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace

import numpy as np
from scipy.linalg import get_lapack_funcs
from scipy.optimize import minimize_scalar

from labrig.models import hb_compiled
from labrig.models.actuator_bounds import STRETCH_LIMIT_FRACTION
from labrig.models.cubic import CubicModel
from labrig.models.dynamics import StartState, beyond_film, check_damping, start_state
from labrig.models.errors import ModelError, NoConvergenceError, StretchLimitError
from labrig.models.floquet import Multipliers, multipliers
from labrig.models.full import FullModel
from labrig.models.hb_compiled import (
    CONVERGED,
    KIND_CUBIC,
    KIND_FULL,
    LEFT_DOMAIN,
    NOT_CONVERGED,
    assemble,
    full_accel,
    full_accel_daccel,
    full_daccel,
    newton,
    tangent_at,
)
from labrig.models.hb_compiled import estimate as estimate_compiled
from labrig.models.hb_compiled import extrema as compiled_extrema
from labrig.models.hb_compiled import monodromy as compiled_monodromy
from labrig.models.methods import OperatingPoint, register_method
from labrig.models.protocol import ActuatorModel
from labrig.models.resonance import Resonance
from labrig.models.statics import film_stretch_limit

#: The resonance search starts its curve at the lower limit (multiples of the small-signal
#: frequency) and follows it past the peak; the usual band ends at the upper limit. A curve
#: still climbing there (hardening towards the Gent lock) is followed on, up to
#: `HBSettings.peak_band_max` (docs/investigations/2026-12-24-harmonic-balance-grid.md, "the band's
#: upper end").
SEARCH_LIMITS = (0.6, 1.8)
#: The furthest the peak search follows a climbing curve (× f_n): see `HBSettings`.
PEAK_BAND_MAX = 3.0
#: Where the curve starts (× f_n): near the peak first; lower if it starts too close to it.
SEARCH_STARTS = (0.85, SEARCH_LIMITS[0])
#: Largest Ω step while searching the peak: the nodes only have to bracket it, the
#: refinement along the arclength does the rest.
PEAK_SEARCH_DFREQ = 0.05
#: Past the peak, the curve is followed until the amplitude is below this fraction of it.
PAST_PEAK_FRACTION = 0.5
#: Largest change of the drive fraction per step of the start-up's continuation in Φ_AC.
DRIVE_STEP_MAX = 0.25
#: Relative step ε of the central difference for ∂R/∂d (exact for quadratic forcing).
DRIVE_DIFFERENCE = 1e-3
#: A refined peak more than this fraction below its best node has missed the maximum
#: (one found to `peak_xtol` lies ≈ 3e-9 below at most; the miss at 20 kV + 1 kV: 4e-4).
BELOW_NODE_RTOL = 1e-7
#: Fine-grid factor of the residual estimate.
ESTIMATE_REFINEMENT = 2
#: Newton keeps its factorisation once a step's max-norm is below this.
REUSE_BELOW = 1e-4
#: Arclength tolerance of a fold's refinement: Ω is stationary there, so its error is
#: quadratic in this (≈ ½|Ω''|·1e-6 ≈ 1e-6 Ω, 3e-4 Hz at 300 Hz).
FOLD_XTOL = 1e-3
#: H grows (and is lowered) by this factor at a time: the factorisations cost H³, and H
#: overshoots what the estimate needs by up to this factor. 1.25 against 1.5: 1.25–1.33×
#: at the cells needing 100–200 harmonics, the small ones unchanged; 1.15 cost more in
#: resizes than it saved (decision 0053).
HARMONIC_FACTOR = 1.25
#: The peak search's nodes' error-estimate tolerance (`HBSettings.peak_node_residual_tol`),
#: applied where the peak's own tolerance is at least PEAK_NODE_LOOSE_FROM.
PEAK_NODE_RESIDUAL_TOL = 3e-2
PEAK_NODE_LOOSE_FROM = 1e-4
#: H is lowered (by HARMONIC_FACTOR) only where the truncated solution's estimate is below this
#: fraction of the tolerance: a margin against growing and shrinking on alternate nodes.
SHRINK_MARGIN = 0.25
#: The peak search's harmonic count (decision 0063): from RMS_FROM_HARMONICS on, and where
#: the bound on the waveform's largest stretch (`HarmonicBalance.rms_estimate`) stays below
#: RMS_BELOW_FRACTION of the film's stretch limit, H follows the error estimate's RMS norm
#: counted at 1/NODE_RMS_RATIO of its value (so the nodes' RMS within 2 × 3e-2), and the
#: peak's and the folds' re-solved nodes are held to PEAK_RMS_RATIO × the peak's tolerance
#: in that measure (their RMS within 2e-2); elsewhere the max norm as before. Below 55
#: harmonics the count is cheap and the RMS norm a poor guide to the peak's frequency
#: (applied from 8 harmonics on, peaks moved by up to 1.9 mHz where 17–28 harmonics became
#: 8–13); over the map these values keep every peak within 5.9e-4 Hz of the max norm's.
RMS_BELOW_FRACTION = 0.99
RMS_FROM_HARMONICS = 55
PEAK_RMS_RATIO = 10.0
NODE_RMS_RATIO = 2.0
#: A curve asked to end at a frequency ends at a node this close below it (relative): a
#: node's own frequency given back as the end (Hz → Ω, a few roundings) reaches it.
STOP_RTOL = 1e-12
#: Up to this many harmonics Newton (`HarmonicBalance.correct` on the response curve,
#: `solve_at`) runs as one compiled call, `hb_compiled.newton`, for the full and the cubic
#: model: there the Python round trips of each iteration (FFTs, the model's terms, the
#: assembly, the factorisation, each a call) cost more than their arithmetic
#: (decision 0058).
COMPILED_NEWTON_MAX_H = 48


@dataclass(frozen=True)
class HBSettings:
    """Truncation, Newton and continuation settings."""

    harmonics: int = 8  # at the start of a curve; grows with the error estimate
    max_harmonics: int = 320
    residual_tol: float = 1e-6  # fine-grid residual relative to the amplitude
    tol: float = 1e-10  # on the max-norm of the scaled residual and of the Newton step
    max_iter: int = 20
    step: float = 0.02  # initial arclength step (Ω and stretch units)
    step_min: float = 1e-7
    step_max: float = 0.05
    # Largest arclength step while searching the peak: the search follows the curve past
    # its peak and through the folds on the way, and only needs nodes that bracket the maximum
    # and the folds, both refined along the arclength afterwards (measured at the grid
    # cells: the same peaks to 1e-6 Hz as at 0.05, with a quarter of the nodes).
    peak_step_max: float = 0.3
    # Where the peak search gives up on a curve still climbing (× f_n). Past 1.8 f_n only a
    # curve that has not yet turned over goes on; below the stretch limit (the Gent lock,
    # checked at every solution) a hardening resonance can lie there. 3 f_n is a stated
    # bound, not a physical one: it keeps the search finite where the lock is far.
    peak_band_max: float = PEAK_BAND_MAX
    # The error estimate's tolerance while searching the peak (`residual_tol` is the
    # curve's): the peak's frequency and amplitude need far less than the waveform. Over
    # the 9 × 6 map at ζ_d = 0.02, 0.05 and 0.1, both models (187 peaks), 1e-3 moved no peak
    # by more than 0.34 mHz (5e-5 Hz at 0.02) or its amplitude by 1.4e-5 relative against
    # 1e-6, with a third to a half of the harmonics
    # (docs/investigations/2026-12-24-harmonic-balance-grid.md, "The peak search's
    # tolerance"); 1e-2 moved them by up to 1e-4 Hz at 0.02.
    peak_residual_tol: float = 1e-3
    # The error estimate's tolerance of the peak search's nodes (decision 0057): they only
    # bracket the peak and the folds. The three around the peak and around each fold are
    # solved again to `peak_residual_tol` before their refinements, so the peak and the
    # folds are held to that: over the film's cells the same peaks within 1e-6 Hz as
    # nodes at 1e-3, with up to a third fewer harmonics on the way. None: every node at
    # `peak_residual_tol`; so too where `peak_residual_tol` is below
    # PEAK_NODE_LOOSE_FROM (a search asked for a tight peak uses its curve's nodes
    # themselves: the start states of integrated orbits, `models.orbit_vertex`).
    peak_node_residual_tol: float | None = PEAK_NODE_RESIDUAL_TOL
    max_dfreq: float = 0.002  # largest Ω change per step (output resolution, ≈ 0.5 Hz)
    max_points: int = 5000
    peak_xtol: float = 1e-6  # arclength (Ω units): ≈ 2e-4 Hz
    shrink: bool = True  # lower H again where the error estimate allows
    refine_folds: bool = True  # a fold at the extremum of Ω, not between two nodes
    floquet_steps: int = 256  # sub-intervals of the period for the monodromy (≥ 4 N)

    def __post_init__(self) -> None:
        if not 1 <= self.harmonics <= self.max_harmonics:
            raise ModelError(f"harmonic balance: need 1 <= harmonics <= max_harmonics (got "
                             f"{self.harmonics}, {self.max_harmonics})")
        if not (self.residual_tol > 0 and self.peak_residual_tol > 0 and self.tol > 0
                and self.max_iter >= 1
                and (self.peak_node_residual_tol is None or self.peak_node_residual_tol > 0)):
            raise ModelError("harmonic balance: tolerances must be > 0 and max_iter >= 1")
        if not (math.isfinite(self.peak_band_max) and self.peak_band_max >= SEARCH_LIMITS[1]):
            raise ModelError(f"harmonic balance: peak_band_max {self.peak_band_max!r} (× f_n) "
                             f"must be a finite number >= {SEARCH_LIMITS[1]:g}")


@dataclass(frozen=True)
class HBPoint:
    """One periodic solution on the curve."""

    freq_hz: float
    amplitude: float  # ½(max − min) of λ over a period
    harmonic_f: float
    harmonic_2f: float
    mean_stretch: float
    min_stretch: float
    max_stretch: float
    stable: bool  # from the Floquet multipliers
    floquet: Multipliers = field(compare=False)
    harmonics: int = 0
    residual: float = 0.0  # the fine-grid estimate H was fitted to (`error`), relative
    coefficients: np.ndarray = field(default_factory=lambda: np.zeros(1), repr=False,
                                     compare=False)

    @property
    def stability(self) -> str:
        return "stable" if self.stable else "unstable"

    def state_at_phase_zero(self) -> tuple[float, float]:
        """(λ, dλ/dt in 1/s) where the drive's phase ωt is 0: a time integration's start."""
        x = self.coefficients
        k = np.arange(1, (x.size - 1) // 2 + 1)
        return (float(x[0] + x[1::2].sum()),
                float(2.0 * math.pi * self.freq_hz * (k * x[2::2]).sum()))


@dataclass(frozen=True)
class Bifurcation:
    """Where a branch changes stability: a fold or a period doubling."""

    kind: str  # "fold" or "period-doubling"
    freq_hz: float
    amplitude: float


@dataclass(frozen=True)
class HBCurve:
    """A continued response curve; `status` is "ok" or why it stopped early."""

    model: str
    dc_V: float
    ac_V: float
    damping: float
    points: tuple[HBPoint, ...]
    bifurcations: tuple[Bifurcation, ...]
    status: str  # "ok", "no-convergence", "stretch-limit"
    message: str
    omega_n_rad_s: float
    settings: HBSettings
    warnings: tuple[str, ...] = ()

    @property
    def folds_hz(self) -> tuple[float, ...]:
        return tuple(b.freq_hz for b in self.bifurcations if b.kind == "fold")

    @property
    def freq_hz(self) -> np.ndarray:
        return np.array([p.freq_hz for p in self.points])

    @property
    def amplitude(self) -> np.ndarray:
        return np.array([p.amplitude for p in self.points])

    @property
    def max_harmonics_used(self) -> int:
        return max((p.harmonics for p in self.points), default=0)


@dataclass(frozen=True)
class HBPeak:
    """The refined resonance and the curve it was found on."""

    freq_hz: float
    amplitude: float
    mean_stretch: float
    curve: HBCurve


@dataclass(frozen=True)
class _Node:
    """A converged solution on a curve, before its stability is computed."""

    y: np.ndarray  # (X, Ω) at its own size
    harmonics: int
    amplitude: float
    residual: float
    freq_hz: float
    min_stretch: float
    max_stretch: float


@dataclass(frozen=True)
class _System:
    """The equations a continuation follows, with the curve's parameter as the last
    unknown: the bordered Jacobian (residual and matrix) and the residual alone."""

    bordered: Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]
    residual: Callable[[np.ndarray], np.ndarray]


class _Failed(Exception):
    """A Newton solve that did not converge (or left the domain): the step is retried."""

    def __init__(self, reason: str, domain: bool = False) -> None:
        super().__init__(reason)
        self.domain = domain


def _size_for(h: int) -> int:
    """FFT length for H harmonics: a power of two ≥ 4(2H + 1), at least 64."""
    return max(64, 1 << math.ceil(math.log2(4 * (2 * h + 1))))


def _tables_for(h: int) -> dict[str, object]:
    """The size-dependent attributes of `HarmonicBalance` at H = h harmonics."""
    n = 2 * h + 1
    N = _size_for(h)
    tau = 2.0 * math.pi * np.arange(N) / N
    k = np.arange(1, h + 1, dtype=float)
    return {
        "h": h, "n": n, "N": N, "tau": tau, "_sin": np.sin(tau),
        "_k": k, "_k2": -k * k,  # d/dτ and d²/dτ² of harmonic k
    }


@functools.cache
def _synthesis_table(h: int, size: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(cos kτ_i, sin kτ_i, sin τ): the half tables (size/2 + 1, H) of the compiled
    synthesis at `size` equally spaced phases for H = h (k = 1..h, i ≤ size/2; see
    `hb_compiled._synthesis`), and sin τ at every phase; built once per process and size
    (read only)."""
    return _dft_tables(h, size, spectrum=False)  # type: ignore[return-value]


@functools.cache
def _dft_tables(h: int, size: int, spectrum: bool = True) -> tuple[np.ndarray, ...]:
    """`hb_compiled.newton`'s tables at H = h on N = `size` samples: cos kτ_i and sin kτ_i
    (k = 1..h), with `spectrum` cos mτ_i and sin mτ_i (m = 0..2h), all for i ≤ N/2, and
    sin τ at every sample (see `newton`); built once per process and size (read only)."""
    tau = 2.0 * math.pi * np.arange(size) / size
    half = tau[: size // 2 + 1]
    m = np.arange(2 * h + 1 if spectrum else h + 1)
    c2, s2 = np.cos(np.outer(half, m)), np.sin(np.outer(half, m))
    tables = [np.ascontiguousarray(c2[:, 1 : h + 1]), np.ascontiguousarray(s2[:, 1 : h + 1])]
    if spectrum:
        tables += [c2, s2]
    tables.append(np.sin(tau))
    for table in tables:
        table.flags.writeable = False
    return tuple(tables)


class HarmonicBalance:
    """The discretised periodic problem of one model at one drive and damping."""

    # set by `resize` (see `_tables_for`)
    h: int
    n: int
    N: int
    tau: np.ndarray
    _sin: np.ndarray
    _k: np.ndarray
    _k2: np.ndarray
    #: Below this largest stretch the harmonic count follows `rms_estimate`, not
    #: `estimate` (`find_peak`: the film's stretch limit less a margin, decision 0063).
    rms_below: float | None = None

    def __init__(self, model: ActuatorModel, dc_V: float, ac_V: float, damping: float,
                 settings: HBSettings | None = None, start: StartState | None = None,
                 harmonics: int | None = None) -> None:
        self.model, self.dc_V, self.ac_V = model, float(dc_V), float(ac_V)
        self.damping = check_damping(damping)
        self.settings = settings or HBSettings()
        self.start = start_state(model, dc_V) if start is None else start
        self.omega_n = self.start.omega_n_rad_s
        self.zeta = self.start.zeta
        self.scale = 1.0 / self.omega_n**2
        self.drive = 1.0  # fraction of Φ_AC applied (the start-up homotopy lowers it)
        # the full model's g and ∂g/∂λ by one compiled loop (`models.hb_compiled`; the same
        # arithmetic as its numpy path), any other model's by its own numpy methods
        self._constants = model.kernel_constants if type(model) is FullModel else None
        # the cubic's coefficients for the compiled Newton at few harmonics
        # (`hb_compiled.newton`, which has the full model's terms and the cubic's), exactly
        # that type (a subclass may change them)
        self._cubic_constants = (
            np.array([model.C1, model.C2, model.C2_voltage, model.C3, model.C4], dtype=float)
            if type(model) is CubicModel else None)
        # the error estimate's tolerance of the nodes a fold's refinement starts from, where
        # tighter than the curve's (`find_peak`'s looser nodes, decision 0057)
        self.refine_tol: float | None = None
        self._tables: dict[int, dict[str, object]] = {}  # resize's tables, by H
        self._fine_sin: dict[int, np.ndarray] = {}  # sin τ on the estimate's grids, by size
        self.resize(harmonics or self.settings.harmonics)

    # -- sizes ----------------------------------------------------------------------------
    def resize(self, h: int) -> None:
        """Work with H = h harmonics (FFT length, operators and index tables follow;
        built once per H and kept, since a curve changes H back and forth)."""
        tables = self._tables.get(h)
        if tables is None:
            tables = self._tables[h] = _tables_for(h)
        self.__dict__.update(tables)

    def fit(self, x: np.ndarray) -> np.ndarray:
        """Coefficients `x` of any size, padded with zeros or truncated to this size."""
        if x.size == self.n:
            return x
        out = np.zeros(self.n)
        m = min(x.size, self.n)
        out[:m] = x[:m]
        return out

    @property
    def phi(self) -> np.ndarray:
        return self.dc_V + self.drive * self.ac_V * self._sin

    # -- synthesis and projection ---------------------------------------------------------
    def synth(self, x: np.ndarray, n_samples: int | None = None) -> np.ndarray:
        """λ at `n_samples` (default N) equally spaced phases."""
        n_samples = n_samples or self.N
        c = np.zeros(n_samples // 2 + 1, dtype=complex)
        c[0] = x[0]
        c[1 : self.h + 1] = 0.5 * (x[1::2] - 1j * x[2::2])
        return np.fft.irfft(c * n_samples, n=n_samples)

    def project(self, g: np.ndarray) -> np.ndarray:
        """Coefficients of harmonics 0..H of samples g (the Galerkin projection)."""
        spec = np.fft.rfft(g) / g.size
        out = np.empty(self.n)
        out[0] = spec[0].real
        out[1::2] = 2.0 * spec[1 : self.h + 1].real
        out[2::2] = -2.0 * spec[1 : self.h + 1].imag
        return out

    def samples(self, x: np.ndarray) -> np.ndarray:
        lam = self.synth(x)
        low, high = self.start.limits
        if not (np.all(np.isfinite(lam)) and lam.min() > low and lam.max() < high):
            raise _Failed("the stretch left the model's domain", domain=True)
        return lam

    # -- residual and Jacobian ------------------------------------------------------------
    def _accel(self, lam: np.ndarray, sin: np.ndarray) -> np.ndarray:
        """g/ω_n² at the samples λ with the drive's sin τ there."""
        ac = self.drive * self.ac_V
        if self._constants is not None:
            return full_accel(lam, sin, self.dc_V, ac, self.zeta, self._constants, self.scale)
        return self.model.accel(lam, self.dc_V + ac * sin, self.zeta) * self.scale

    def _both(self, lam: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(g, ∂g/∂λ)/ω_n² at the N samples λ, in one pass where the model offers it."""
        if self._constants is not None:
            return full_accel_daccel(lam, self._sin, self.dc_V, self.drive * self.ac_V,
                                     self.zeta, self._constants, self.scale)
        both, phi = getattr(self.model, "accel_daccel", None), self.phi
        if both is not None:
            g, dg = both(lam, phi, self.zeta)
        else:
            g, dg = self.model.accel(lam, phi, self.zeta), self.model.daccel(lam, phi, self.zeta)
        return g * self.scale, dg * self.scale

    def deriv1(self, x: np.ndarray) -> np.ndarray:
        """Coefficients of dλ/dτ: (a cos kτ + b sin kτ)' = k b cos kτ − k a sin kτ."""
        out = np.empty_like(x)
        out[0] = 0.0
        out[1::2], out[2::2] = self._k * x[2::2], -self._k * x[1::2]
        return out

    def deriv2(self, x: np.ndarray) -> np.ndarray:
        """Coefficients of d²λ/dτ²: −k² times each harmonic."""
        out = np.empty_like(x)
        out[0] = 0.0
        out[1::2], out[2::2] = self._k2 * x[1::2], self._k2 * x[2::2]
        return out

    def residual(self, x: np.ndarray, om: float) -> np.ndarray:
        g = self._accel(self.samples(x), self._sin)
        return ((om * om) * self.deriv2(x) + 2.0 * self.damping * om * self.deriv1(x)
                + self.project(g))

    def bordered(self, x: np.ndarray, om: float, border: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray]:
        """(R, [[∂R/∂X, ∂R/∂Ω], [borderᵀ]]): the residual and the bordered Jacobian.

        The Jacobian is analytic: the linear part Ω²D² + 2ζ_dΩD (2 × 2 blocks per
        harmonic) plus the Galerkin matrix of ∂g/∂λ (from its spectrum c_m: a Toeplitz
        part, index j − k, plus a Hankel part, j + k, in the real basis), written straight
        into the bordered matrix by one compiled loop (`models.hb_compiled.assemble`).
        """
        n = self.n
        lam = self.samples(x)
        g, dg = self._both(lam)
        d1x, d2x = self.deriv1(x), self.deriv2(x)
        r = (om * om) * d2x + (2.0 * self.damping * om) * d1x + self.project(g)
        big = np.empty((n + 1, n + 1))
        spec = np.fft.rfft(dg) / dg.size
        assemble(spec.real, spec.imag, self.h, float(om), self.damping, big)
        big[:n, n] = 2.0 * om * d2x + 2.0 * self.damping * d1x
        big[n] = border
        return r, big

    # -- the curve's parameter: Ω, or the drive ------------------------------------------------
    @property
    def frequency_system(self) -> _System:
        """R(X, Ω) = 0 with Ω the last unknown: the response curve."""
        n = self.n
        return _System(lambda y, border: self.bordered(y[:n], y[n], border),
                       lambda y: self.residual(y[:n], y[n]))

    def drive_system(self, om: float) -> _System:
        """R(X, d) = 0 at fixed Ω with the drive fraction d (Φ_AC·d) the last unknown.

        ∂R/∂d = P[∂g/∂Φ · Φ_AC sin τ]/ω_n², by the central difference
        (g(Φ + εu) − g(Φ − εu))/(2ε) with u = Φ_AC sin τ. Where the forcing is quadratic in
        Φ (the Maxwell stress, every model here) that is the derivative exactly, for any ε;
        a model with other forcing gets it to O(ε²).

        The path's solutions at −d are those at +d half a period on, so a path that comes
        back through d = 0 only retraces itself (`_raise_drive` stops it there).
        """
        n = self.n

        def residual(y: np.ndarray) -> np.ndarray:
            self.drive = float(y[n])
            return self.residual(y[:n], om)

        def bordered(y: np.ndarray, border: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            self.drive = float(y[n])
            r, big = self.bordered(y[:n], om, border)
            lam, phi, u = self.samples(y[:n]), self.phi, self.ac_V * self._sin
            dg = (self.model.accel(lam, phi + DRIVE_DIFFERENCE * u, self.zeta)
                  - self.model.accel(lam, phi - DRIVE_DIFFERENCE * u, self.zeta)
                  ) / (2.0 * DRIVE_DIFFERENCE)
            big[:n, n] = self.project(dg * self.scale)
            return r, big

        return _System(bordered, residual)

    # -- error estimate and stability -------------------------------------------------------
    def estimate(self, x: np.ndarray, om: float, harmonics: int | None = None) -> float:
        """Max of the time-domain residual on a finer grid, relative to the amplitude.

        With `harmonics` < H: the estimate of x truncated to that many harmonics, on the
        grid that size would use (what `resize(harmonics)` and `estimate` would give).
        """
        m = ESTIMATE_REFINEMENT * (self.N if harmonics is None else _size_for(harmonics))
        if self._compiled_newton():  # one compiled call (`hb_compiled.estimate`)
            h = self.h if harmonics is None else min(harmonics, self.h)
            ch, sh, sin = _synthesis_table(h, m)
            kind, constants = self._newton_model  # type: ignore[misc]
            low, high = self.start.limits
            return estimate_compiled(
                np.ascontiguousarray(x[: 2 * h + 1]), float(om), ch, sh, sin, kind, constants,
                self.dc_V, self.drive * self.ac_V, self.zeta, self.scale, self.damping, low,
                high)
        h = self.h if harmonics is None else min(harmonics, self.h)
        got = self._fine_residual(x, om, h, m)
        if got is None:
            return math.inf
        lam, r = got
        amp = 0.5 * (lam.max() - lam.min())
        return float(np.abs(r).max() / max(amp, 1e-12))

    def _fine_residual(self, x: np.ndarray, om: float, h: int, m: int
                       ) -> tuple[np.ndarray, np.ndarray] | None:
        """(λ, the time-domain residual) of x truncated to h harmonics on m samples, the
        error estimates' finer grid; None where λ leaves the stretch limits."""
        if h < self.h:
            x = x.copy()
            x[2 * h + 1 :] = 0.0
        lam = self.synth(x, m)
        low, high = self.start.limits
        if not (lam.min() > low and lam.max() < high):
            return None
        sin = self._fine_sin.get(m)
        if sin is None:
            sin = self._fine_sin[m] = np.sin(2.0 * math.pi * np.arange(m) / m)
        # the linear part Ω²λ'' + 2ζ_dΩλ' synthesised at once (one inverse FFT, not two)
        linear = (om * om) * self.deriv2(x) + (2.0 * self.damping * om) * self.deriv1(x)
        return lam, self.synth(linear, m) + self._accel(lam, sin)

    def error(self, x: np.ndarray, om: float, harmonics: int | None = None
              ) -> tuple[float, bool]:
        """(The estimate the harmonic count is fitted to, whether it is the RMS one):
        `estimate` (max norm), or `rms_estimate` where `rms_below` is set and the
        waveform's largest stretch, with the highest harmonics' share of it counted twice
        over, stays below it (decision 0063)."""
        h = self.h if harmonics is None else min(harmonics, self.h)
        if self.rms_below is not None and h >= RMS_FROM_HARMONICS:
            rms, top = self.rms_estimate(x, om, harmonics)
            if top < self.rms_below:
                return rms / NODE_RMS_RATIO, True
        return self.estimate(x, om, harmonics), False

    def rms_estimate(self, x: np.ndarray, om: float, harmonics: int | None = None
                     ) -> tuple[float, float]:
        """(The time-domain residual's RMS over the period relative to the amplitude, a
        bound on the largest stretch), on the grid of `estimate` (`harmonics` as there).

        The RMS is what the truncation leaves out in the mean square (by Parseval, the
        out-of-band part of the residual); the max norm of `estimate` is set by the Gent
        lock's spike once a period, which the peak's frequency hardly feels but the largest
        stretch does. The bound is the fine grid's largest λ plus twice the part of it the
        top fifth of the harmonics (those above H/HARMONIC_FACTOR) make: what the harmonics
        left out could add, were they to decay no faster than the last ones kept.
        """
        h = self.h if harmonics is None else min(harmonics, self.h)
        m = ESTIMATE_REFINEMENT * _size_for(h)
        got = self._fine_residual(x, om, h, m)
        if got is None:
            return math.inf, math.inf
        lam, r = got
        amp = 0.5 * (lam.max() - lam.min())
        cut = x.copy()
        cut[2 * math.floor(h / HARMONIC_FACTOR) + 1 :] = 0.0
        top = float(lam.max()) + 2.0 * float(np.abs(lam - self.synth(cut, m)).max())
        return float(np.sqrt(np.mean(r * r)) / max(amp, 1e-12)), top

    def floquet(self, xs: np.ndarray, oms: np.ndarray) -> list[Multipliers]:
        """Floquet multipliers of solutions `xs` (P, n) at `oms` (P,), in one batch."""
        xs = np.atleast_2d(xs)
        oms = np.atleast_1d(np.asarray(oms, dtype=float))
        steps = max(self.settings.floquet_steps, 4 * self.N)
        half = math.pi / steps
        # λ at the midpoints 2π(j + ½)/steps: every harmonic shifted by half a step
        k = np.arange(1, self.h + 1)
        c, s = np.cos(k * half), np.sin(k * half)
        spec = np.zeros((xs.shape[0], steps // 2 + 1), dtype=complex)
        spec[:, 0] = xs[:, 0]
        a, b = xs[:, 1::2], xs[:, 2::2]
        spec[:, 1 : self.h + 1] = 0.5 * ((a * c + b * s) - 1j * (b * c - a * s))
        lam = np.fft.irfft(spec * steps, n=steps, axis=-1)
        tau = 2.0 * math.pi * (np.arange(steps) + 0.5) / steps
        phi = self.dc_V + self.drive * self.ac_V * np.sin(tau)
        if self._constants is not None:
            stiffness = full_daccel(lam, phi, self.zeta, self._constants, self.scale)
        else:
            stiffness = self.model.daccel(lam, phi, self.zeta) * self.scale
        mats = compiled_monodromy(np.ascontiguousarray(stiffness), oms, self.damping)
        return [multipliers(m) for m in mats]

    # -- Newton solves ----------------------------------------------------------------------
    def solve_at(self, om: float, x0: np.ndarray) -> np.ndarray:
        """Newton at fixed Ω (natural parameter); see `correct` for the reused factors."""
        if self._compiled_newton():
            y = np.concatenate([self.fit(x0), [om]])
            return self._newton(y, np.zeros(self.n + 1), False,
                                f"Newton did not converge at Ω = {om:.6g}")[0][: self.n]
        x = self.fit(x0).copy()
        last = math.inf
        lu: _Factors | None = None
        for _ in range(self.settings.max_iter):
            if lu is None:
                r, big = self.bordered(x, om, np.zeros(self.n + 1))
                lu = _factor(big[: self.n, : self.n])
            else:
                r = self.residual(x, om)
            dx = _back(lu, -r)
            x += dx
            size = float(np.abs(dx).max())
            if _converged(size, last, self.settings.tol):
                self.samples(x)
                return x
            if size >= REUSE_BELOW:
                lu = None
            last = size
        raise _Failed(f"Newton did not converge at Ω = {om:.6g}")

    def correct(self, y_pred: np.ndarray, tangent: np.ndarray,
                system: _System | None = None) -> tuple[np.ndarray, int, np.ndarray]:
        """Newton on R = 0 within the hyperplane through y_pred normal to the tangent.

        Returns the solution, the iterations and the new unit tangent, oriented along
        `tangent`: each bordered system is solved for the Newton step and for the tangent
        at once (one factorisation, two right-hand sides), and the last factorisation's
        tangent is the curve's at (nearly) the solution. Once a step is below
        REUSE_BELOW the factors are kept for the remaining steps (a chord step then
        shrinks the error by about as much as a full one, for a residual's cost).
        The curve's parameter (the last unknown) is Ω unless `system` says otherwise.
        """
        if system is None and self._compiled_newton():
            y, it, t = self._newton(y_pred, tangent, True,
                                    "Newton did not converge on the arclength step")
            return y, it, t
        system = system or self.frequency_system
        y = y_pred.copy()
        n = self.n
        last = math.inf
        rhs = np.zeros((n + 1, 2))
        rhs[n, 1] = 1.0
        lu: _Factors | None = None
        for it in range(1, self.settings.max_iter + 1):
            if lu is None:
                r, big = system.bordered(y, tangent)
                lu = _factor(big)
            else:
                r = system.residual(y)
            rhs[:n, 0], rhs[n, 0] = -r, -(tangent @ (y - y_pred))
            both = _back(lu, rhs)
            dy = both[:, 0]
            y += dy
            size = float(np.abs(dy).max())
            if _converged(size, last, self.settings.tol):
                self.samples(y[:n])
                return y, it, _oriented(both[:, 1], tangent)
            if size >= REUSE_BELOW:
                lu = None
            last = size
        raise _Failed("Newton did not converge on the arclength step")

    @property
    def _newton_model(self) -> tuple[int, np.ndarray] | None:
        """(kind, constants) of the model's terms in `hb_compiled.newton`; None: the numpy
        path (another model, or `_constants` cleared)."""
        if self._constants is not None:
            return KIND_FULL, self._constants
        if self._cubic_constants is not None:
            return KIND_CUBIC, self._cubic_constants
        return None

    def _compiled_newton(self) -> bool:
        """Newton by `hb_compiled.newton` here: few harmonics and a model it has."""
        return (self.h <= COMPILED_NEWTON_MAX_H and self._newton_model is not None
                and hb_compiled.LAPACK_IN_NUMBA)

    def _newton(self, y_pred: np.ndarray, tangent: np.ndarray, bordered: bool,
                failed: str) -> tuple[np.ndarray, int, np.ndarray]:
        """`hb_compiled.newton` at this size (see `correct`, `solve_at`); `_Failed` as the
        numpy path raises it."""
        tables = _dft_tables(self.h, self.N)
        kind, constants = self._newton_model  # type: ignore[misc]
        low, high = self.start.limits
        s = self.settings
        y, it, t, status = newton(
            np.ascontiguousarray(y_pred, dtype=float), np.ascontiguousarray(tangent, dtype=float),
            bordered, *tables, kind, constants, self.dc_V, self.drive * self.ac_V, self.zeta,
            self.scale, self.damping, low, high, s.tol, s.max_iter, REUSE_BELOW)
        if status == CONVERGED:
            return y, it, t
        if status == LEFT_DOMAIN:
            raise _Failed("the stretch left the model's domain", domain=True)
        if status == NOT_CONVERGED:
            raise _Failed(failed)
        raise _Failed("singular Jacobian or non-finite Newton step")

    def tangent(self, y: np.ndarray, previous: np.ndarray,
                system: _System | None = None) -> np.ndarray:
        """Unit tangent of the curve at y, oriented along `previous`."""
        n = self.n
        if system is None and self._compiled_newton():  # `hb_compiled.tangent_at`
            ch, sh, c2, s2, sin = _dft_tables(self.h, self.N)
            kind, constants = self._newton_model  # type: ignore[misc]
            low, high = self.start.limits
            t, status = tangent_at(
                np.ascontiguousarray(y, dtype=float), np.ascontiguousarray(previous, dtype=float),
                ch, sh, c2, s2, sin, kind, constants, self.dc_V, self.drive * self.ac_V,
                self.zeta, self.scale, self.damping, low, high)
            if status == LEFT_DOMAIN:
                raise _Failed("the stretch left the model's domain", domain=True)
            if status != CONVERGED:
                raise _Failed("singular Jacobian or non-finite tangent")
            return t
        _, big = (system or self.frequency_system).bordered(y, previous)
        rhs = np.zeros(n + 1)
        rhs[n] = 1.0
        return _oriented(_solve(big, rhs), previous)

    def extend(self, y: np.ndarray) -> np.ndarray:
        """(X, Ω) of another size, fitted to this one (Ω stays last)."""
        return np.concatenate([self.fit(y[:-1]), y[-1:]])

    # -- measures -------------------------------------------------------------------------
    def node(self, y: np.ndarray, estimate: float | None = None) -> _Node:
        """A converged solution (X, Ω) at this size, with its amplitude and estimate."""
        x, om = y[: self.n], float(y[self.n])
        lo, hi = self._extrema(x)
        return _Node(y.copy(), self.h, 0.5 * (hi - lo),
                     self.estimate(x, om) if estimate is None else estimate,
                     float(om * self.omega_n / (2.0 * math.pi)), lo, hi)

    def points(self, nodes: Sequence[_Node]) -> list[HBPoint]:
        """HBPoints of nodes, their Floquet multipliers computed in batches of one size."""
        out: list[HBPoint | None] = [None] * len(nodes)
        h_now = self.h
        for h in sorted({nd.harmonics for nd in nodes}):
            idx = [i for i, nd in enumerate(nodes) if nd.harmonics == h]
            self.resize(h)
            ys = np.array([nodes[i].y for i in idx])
            for i, fl in zip(idx, self.floquet(ys[:, : self.n], ys[:, self.n]), strict=True):
                out[i] = self._point(nodes[i], fl)
        self.resize(h_now)
        return out  # type: ignore[return-value]

    def _point(self, nd: _Node, fl: Multipliers) -> HBPoint:
        x = nd.y[:-1]
        lo, hi = nd.min_stretch, nd.max_stretch
        return HBPoint(
            freq_hz=nd.freq_hz, amplitude=0.5 * (hi - lo),
            harmonic_f=float(math.hypot(x[1], x[2])),
            harmonic_2f=float(math.hypot(x[3], x[4])) if x.size > 3 else 0.0,
            mean_stretch=float(x[0]), min_stretch=lo, max_stretch=hi, stable=fl.stable,
            floquet=fl, harmonics=nd.harmonics, residual=nd.residual, coefficients=x.copy(),
        )

    def point(self, y: np.ndarray) -> HBPoint:
        """The HBPoint of one solution (X, Ω) at this size."""
        return self.points([self.node(y)])[0]

    def amplitude(self, x: np.ndarray) -> float:
        lo, hi = self._extrema(x)
        return 0.5 * (hi - lo)

    def _extrema(self, x: np.ndarray) -> tuple[float, float]:
        """(min, max) of λ over a period, from a fine synthesis refined by parabolas."""
        size = max(1024, 2 * self.N)
        if self._compiled_newton():  # one compiled call (`hb_compiled.extrema`)
            ch, sh, _ = _synthesis_table(self.h, size)
            return compiled_extrema(np.ascontiguousarray(x), ch, sh)
        wave = self.synth(x, size)
        return _extremum(wave, False), _extremum(wave, True)

    def initial(self, om: float) -> np.ndarray:
        """The periodic solution at Ω: Newton from the equilibrium, else a continuation in
        the drive.

        A large drive defeats Newton from rest. The drive fraction d is then raised from 0
        (where the equilibrium is the exact solution) to 1 by pseudo-arclength in (X, d),
        so the path goes on through a fold in d, where the response at Ω jumps to another
        branch as the drive grows (raising d in plain steps stalls there). H is grown to
        the error estimate after each step: near the Gent lock the waveform needs far more
        harmonics than the start's. Returns X at the size the object is left at.
        """
        x0 = np.zeros(self.n)
        x0[0] = self.start.stretch
        try:
            return self.solve_at(om, x0)
        except _Failed as exc:
            first = exc
        try:
            return self._raise_drive(om, x0)
        except _Failed as exc:
            raise NoConvergenceError(
                f"harmonic balance ({self.model.name}): no periodic solution at "
                f"{om * self.omega_n / (2 * math.pi):.4g} Hz, neither from the equilibrium "
                f"({first}) nor by continuation in Φ_AC ({exc})"
            ) from None
        finally:
            self.drive = 1.0

    def _raise_drive(self, om: float, x0: np.ndarray) -> np.ndarray:
        """Continue (X, d) from the equilibrium at d = 0 until the path crosses d = 1;
        X there (Newton at the full drive from the path's interpolation)."""
        s = self.settings
        system = self.drive_system(om)
        y = np.concatenate([x0, [0.0]])
        previous = np.zeros(self.n + 1)
        previous[-1] = 1.0
        t = self.tangent(y, previous, system)
        ds, reached = s.step, 0.0
        for _ in range(s.max_points):
            n = self.n
            step = min(ds, DRIVE_STEP_MAX / max(abs(t[n]), 1e-12))
            try:
                y_new, iterations, t_new = self.correct(y + step * t, t, system)
                self.drive = float(y_new[n])
                h_before = self.h
                z = self.converge_harmonics(np.concatenate([y_new[:n], [om]]))[0]
                if self.h != h_before:  # resized: the point and its tangent in the new size
                    system = self.drive_system(om)
                    y_new = np.concatenate([z[:-1], y_new[n:]])
                    t_new = self.tangent(y_new, self.extend(t_new), system)
                if y_new[-1] >= 1.0:  # crossed the full drive: solve there
                    self.drive = 1.0
                    old = self.extend(y)
                    w = (1.0 - old[-1]) / (y_new[-1] - old[-1])
                    return self.solve_at(om, (1.0 - w) * old[:-1] + w * y_new[:-1])
            except _Failed as exc:
                if self.n != y.size - 1:  # a failed resize: back to the last point's size
                    self.resize((y.size - 2) // 2)
                    system = self.drive_system(om)
                ds = step / 2.0
                if ds < s.step_min:
                    raise _Failed(f"{exc}, at {y[-1] * self.ac_V:.4g} V (the furthest: "
                                  f"{reached * self.ac_V:.4g} V)", exc.domain) from None
                continue
            y, t = y_new, t_new
            reached = max(reached, float(y[-1]))
            if y[-1] < 0.0:  # back through zero drive: from here it retraces its past
                raise _Failed(f"the path in Φ_AC turned back to zero drive (the furthest: "
                              f"{reached * self.ac_V:.4g} V)")
            ds = min(s.step_max, step * (1.5 if iterations <= 3 else 0.7 if iterations > 6
                                         else 1.0))
        raise _Failed(f"the path in Φ_AC did not reach the full drive in {s.max_points} "
                      f"steps (the furthest: {reached * self.ac_V:.4g} V)")

    def converge_harmonics(self, y: np.ndarray) -> tuple[np.ndarray, float]:
        """Fit H to this point: grow it until the fine-grid residual is below
        `residual_tol`, or lower it where fewer harmonics meet the tolerance too.

        Returns the point (at the new size) and its estimate; `_Failed` if the largest H
        allowed is not enough.
        """
        s = self.settings
        err = self.error(y[: self.n], float(y[self.n]))[0]
        if err <= s.residual_tol:
            return self._shrink(y, err)
        while err > s.residual_tol:
            if self.h >= s.max_harmonics:
                raise _Failed(f"{s.max_harmonics} harmonics leave a residual of {err:.2g} "
                              f"(tolerance {s.residual_tol:g})")
            om = float(y[self.n])
            self.resize(min(s.max_harmonics, math.ceil(HARMONIC_FACTOR * self.h)))
            y = np.concatenate([self.solve_at(om, y[:-1]), [om]])
            err = self.error(y[: self.n], om)[0]
        return y, err

    def _shrink(self, y: np.ndarray, err: float) -> tuple[np.ndarray, float]:
        """One size down (H/HARMONIC_FACTOR) where the truncated solution's estimate is below
        SHRINK_MARGIN × `residual_tol` and the solution at that size meets the tolerance;
        else the point unchanged. Past a peak the waveform needs far fewer harmonics.
        """
        s = self.settings
        if not s.shrink:
            return y, err
        h = max(s.harmonics, math.floor(self.h / HARMONIC_FACTOR))
        om = float(y[self.n])
        if h >= self.h or self.error(y[: self.n], om, h)[0] > SHRINK_MARGIN * s.residual_tol:
            return y, err
        h_before = self.h
        self.resize(h)
        try:
            x = self.solve_at(om, y[: self.n])
            small = self.error(x, om)[0]
        except _Failed:
            small = math.inf
        if small > s.residual_tol:
            self.resize(h_before)
            return y, err
        return np.concatenate([x, [om]]), small


def _converged(step: float, previous: float, tol: float) -> bool:
    """Newton has converged: the step is below `tol`, or quadratic convergence predicts
    that the next one would be (step²/previous < tol, with the step already small).

    The prediction needs a previous step: a single small first step proves nothing.
    """
    return step < tol or (math.isfinite(previous) and step < 1e-4
                          and step * step / previous < tol)


#: LU factors and pivots of a matrix's transpose (LAPACK getrf on the C-ordered matrix),
#: in single precision: the factors only steer Newton, whose residual (and so its answer)
#: stays in double precision; a step from rounded factors differs by ~1e-7 relative, far
#: below what the next step corrects. Half the cost of a double factorisation; the same
#: iterations and nodes at the film cells, the same peaks to 1e-6 Hz over 40 map cells of
#: both models, failures alike (decision 0053).
_Factors = tuple[np.ndarray, np.ndarray]
_GETRF, _GETRS = get_lapack_funcs(("getrf", "getrs"), (np.zeros(1, dtype=np.float32),))


def _factor(a: np.ndarray) -> _Factors:
    """Single-precision LU factors of a (C-ordered; its transpose is Fortran-ordered)."""
    lu, piv, info = _GETRF(a.T.astype(np.float32, order="F"), overwrite_a=True)
    if info != 0:
        raise _Failed("singular Jacobian")
    return lu, piv


#: From this size on `_back` solves two right-hand sides one column at a time: OpenBLAS's
#: getrs on two columns costs 1.2–2× as much as two one-column calls at n = 175–347
#: (decision 0059); below, the call's overhead dominates and the two-column call stays
#: (so the solves below 75 harmonics are the same to the bit as before).
BACK_BY_COLUMN_FROM = 150


def _back(lu: _Factors, b: np.ndarray) -> np.ndarray:
    """x with a x = b from `_factor(a)` (b rounded to single precision, x returned in
    double); two right-hand sides of a large system column by column."""
    if b.ndim == 1 or b.shape[0] < BACK_BY_COLUMN_FROM:
        out, info = _GETRS(lu[0], lu[1], b.astype(np.float32), trans=1)
        out = out.astype(float)
    else:
        out, info = np.empty(b.shape), 0
        for j in range(b.shape[1]):
            col, info_j = _GETRS(lu[0], lu[1], b[:, j].astype(np.float32), trans=1)
            out[:, j], info = col, info or info_j
    if info != 0 or not np.all(np.isfinite(out)):
        raise _Failed("non-finite Newton step")
    return out


def _solve(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    try:
        out = np.linalg.solve(a, b)
    except np.linalg.LinAlgError:
        raise _Failed("singular Jacobian") from None
    if not np.all(np.isfinite(out)):
        raise _Failed("non-finite Newton step")
    return out


def _oriented(t: np.ndarray, previous: np.ndarray) -> np.ndarray:
    """t normalised and pointing along `previous`."""
    t = t / np.linalg.norm(t)
    return t if t @ previous >= 0 else -t


def _extremum(wave: np.ndarray, maximum: bool) -> float:
    """Extremum of a finely sampled periodic wave, refined by a parabola."""
    i = int(np.argmax(wave) if maximum else np.argmin(wave))
    a, b, c = wave[i - 1], wave[i], wave[(i + 1) % len(wave)]
    curvature = a - 2.0 * b + c
    return float(b if curvature == 0 else b - (c - a) ** 2 / (8.0 * curvature))


# -- continuation ---------------------------------------------------------------------------
def _check_drive(model: ActuatorModel, ac_V: float) -> None:
    if not math.isfinite(ac_V):
        raise ModelError(f"AC amplitude {ac_V!r} V is not a finite number")
    if ac_V == 0.0:
        raise ModelError(
            f"{model.name} model: Φ_AC = 0 V: nothing drives a response, so harmonic balance "
            "has no peak to find (the small-signal frequency is the Φ_AC → 0 limit)"
        )


def response_curve(
    model: ActuatorModel,
    dc_V: float,
    ac_V: float,
    start_hz: float,
    stop_hz: float,
    damping: float = 0.0,
    settings: HBSettings | None = None,
) -> HBCurve:
    """Continue the periodic solution from `start_hz` to `stop_hz` (either direction).

    The curve is followed through folds; if the continuation fails part-way the curve so
    far is returned with `status` saying why (never a silent extrapolation).
    """
    _check_drive(model, ac_V)
    hb = HarmonicBalance(model, dc_V, ac_V, damping, settings)
    return _continue(hb, start_hz, stop_hz)


@dataclass
class _Trace:
    """The nodes of a continuation so far (each node (X, Ω) at its own size)."""

    nodes: list[_Node] = field(default_factory=list)
    status: str = "ok"
    message: str = ""


def _continue(hb: HarmonicBalance, start_hz: float, stop_hz: float,
              past_peak: bool = False, limit: float = SEARCH_LIMITS[1]) -> HBCurve:
    """Arclength continuation from `start_hz` towards `stop_hz`.

    With `past_peak` the curve instead stops once it has passed its amplitude maximum and
    come down below PAST_PEAK_FRACTION of it on a stable branch, or beyond `limit`·f_n
    (the resonance search).
    """
    s = hb.settings
    if not (math.isfinite(start_hz) and math.isfinite(stop_hz) and start_hz > 0 and stop_hz > 0
            and start_hz != stop_hz):
        raise ModelError(f"frequency range {start_hz!r}..{stop_hz!r} Hz must be two different "
                         "positive numbers")
    to_om = 2.0 * math.pi / hb.omega_n
    om0, om1 = start_hz * to_om, stop_hz * to_om
    direction = 1.0 if om1 > om0 else -1.0
    trace = _Trace()
    try:
        y = np.concatenate([hb.initial(om0), [om0]])
        y, err = hb.converge_harmonics(y)
    except _Failed as exc:
        raise NoConvergenceError(f"harmonic balance ({hb.model.name}): no periodic solution "
                                 f"at {start_hz:.4g} Hz ({exc})") from None
    previous = np.zeros(hb.n + 1)
    previous[hb.n] = direction
    t = hb.tangent(y, previous)
    trace.nodes.append(hb.node(y, err))
    ds = s.step
    bend: np.ndarray | None = None  # d²y/ds² from the last two tangents
    while not (_past_peak(hb, trace.nodes) if past_peak
               else (y[hb.n] - om1) * direction >= -STOP_RTOL * om1):
        if len(trace.nodes) >= s.max_points:
            trace.status, trace.message = "no-convergence", f"stopped after {s.max_points} points"
            break
        n = hb.n
        step = min(ds, s.max_dfreq / max(abs(t[n]), 1e-12))
        predicted = y + step * t
        if bend is not None:  # second order: the curve bends on as it did
            predicted += (0.5 * step * step) * bend
        try:
            y_new, iterations, t_new = hb.correct(predicted, t)
            h_before = hb.h
            y_new, err = hb.converge_harmonics(y_new)
            if hb.h != h_before:  # resized: the tangent in the new size
                t_new = hb.tangent(y_new, hb.extend(t_new))
        except _Failed as exc:
            if hb.n != y.size - 1:  # a failed resize: back to the size of the last node
                hb.resize((y.size - 2) // 2)
            ds = step / 2.0
            if ds < s.step_min:
                trace.status = "stretch-limit" if exc.domain else "no-convergence"
                trace.message = (f"continuation stopped at {y[n] / to_om:.5g} Hz: {exc} "
                                 f"(step below {s.step_min:g})")
                break
            continue
        y_old, t_old = hb.extend(y), hb.extend(t)
        chord = float(np.linalg.norm(y_new - y_old))
        bend = (t_new - t_old) / chord if chord > 0 else None
        y, t = y_new, t_new
        trace.nodes.append(hb.node(y, err))
        ds = min(s.step_max, step * (1.5 if iterations <= 3 else 0.7 if iterations > 6 else 1.0))
        if past_peak and y[hb.n] > limit:  # Ω = f/f_n: beyond the search
            break
    return _curve(hb, trace)


def _beyond(amps: Sequence[float], freqs: Sequence[float]) -> bool:
    """The last node lies above the maximum in frequency and far below it in amplitude."""
    i = int(np.argmax(amps))
    return (i < len(amps) - 1 and freqs[-1] > freqs[i]
            and amps[-1] < PAST_PEAK_FRACTION * amps[i])


def _past_peak(hb: HarmonicBalance, nodes: Sequence[_Node]) -> bool:
    """Beyond the peak (`_beyond`), on a stable branch; or past the fold the peak's
    branch ends at (`_past_fold`), on the unstable branch beyond it."""
    amps, freqs = [nd.amplitude for nd in nodes], [nd.freq_hz for nd in nodes]
    if _beyond(amps, freqs):
        return hb.points([nodes[-1]])[0].stable
    return _past_fold(amps, freqs) and not hb.points([nodes[-1]])[0].stable


def _past_fold(amps: Sequence[float], freqs: Sequence[float]) -> bool:
    """The curve turned back in frequency at or after its largest amplitude and has
    come back below the peak's frequency with the amplitude falling at every node since.

    That is the fold where the branch through the peak ends (the top a bench sweeping up
    reaches, decision 0057): beyond it the unstable branch falls away from the peak, and
    following it down to the lower fold and up the small branch again (past the peak's
    frequency, below half its amplitude) costs as many nodes again, most of them at the
    peak's harmonic count. Two nodes past the maximum and the turning point are kept, so
    both refinements have their neighbours."""
    i = int(np.argmax(amps))
    m = len(amps)
    if m - i < 3 or freqs[-1] >= freqs[i]:
        return False
    if any(amps[k + 1] >= amps[k] for k in range(i, m - 1)):
        return False
    return any(freqs[j] >= freqs[j - 1] and freqs[j + 1] < freqs[j]
               for j in range(max(i, 1), m - 1))


def _curve(hb: HarmonicBalance, trace: _Trace) -> HBCurve:
    """The curve, with its bifurcations where a multiplier leaves the unit circle."""
    points = hb.points(trace.nodes)
    bifurcations = []
    for q, (a, b) in enumerate(itertools.pairwise(list(points))):
        if a.stable == b.stable:
            continue
        unstable = b if a.stable else a
        kind = unstable.floquet.crossing() or "fold"
        at = (_refine_fold(hb, points, q) if kind == "fold" and hb.settings.refine_folds
              else None)
        freq, amp = at or (0.5 * (a.freq_hz + b.freq_hz), 0.5 * (a.amplitude + b.amplitude))
        bifurcations.append(Bifurcation(kind, freq, amp))
    warnings = []
    if points:
        vlo, vhi = hb.model.valid_range()
        lo = min(p.min_stretch for p in points)
        hi = max(p.max_stretch for p in points)
        if lo < vlo or hi > vhi:
            warnings.append(f"{hb.model.name} model: stretch {lo:.4g}..{hi:.4g} leaves its "
                            f"valid range [{vlo:.4g}, {vhi:.4g}]")
        if any(b.kind == "period-doubling" for b in bifurcations):
            warnings.append("period doubling: beyond it the steady response has an f/2 "
                            "component that a period-1 harmonic balance does not follow")
    return HBCurve(hb.model.name, hb.dc_V, hb.ac_V, hb.damping, tuple(points),
                   tuple(bifurcations), trace.status, trace.message, hb.omega_n, hb.settings,
                   tuple(warnings))


@dataclass(frozen=True)
class HBSample:
    """The periodic solution(s) at one requested frequency: several inside a fold."""

    freq_hz: float
    points: tuple[HBPoint, ...]
    status: str  # "ok", or why there is no solution here
    message: str = ""


def response_at(
    model: ActuatorModel,
    dc_V: float,
    ac_V: float,
    freqs_hz: Sequence[float],
    damping: float = 0.0,
    settings: HBSettings | None = None,
) -> tuple[HBCurve, list[HBSample]]:
    """The continued curve over the requested frequencies, and every branch at each one.

    Each crossing of a requested frequency by the curve is solved exactly there (Newton at
    fixed frequency from the interpolated neighbours), so a fold gives two or three rows.
    """
    _check_drive(model, ac_V)
    freqs = np.sort(np.asarray(freqs_hz, dtype=float))
    if freqs.size < 2:
        raise ModelError("harmonic balance needs at least two frequencies (a range)")
    hb = HarmonicBalance(model, dc_V, ac_V, damping, settings)
    curve = _continue(hb, float(freqs[0]), float(freqs[-1]))
    to_om = 2.0 * math.pi / hb.omega_n
    nodes = curve.points
    samples = []
    for f in freqs:
        found: list[HBPoint] = []
        for a, b in itertools.pairwise(nodes):
            tol = 1e-9 * f
            at_a, at_b = abs(a.freq_hz - f) <= tol, abs(b.freq_hz - f) <= tol
            crosses = (a.freq_hz - f) * (b.freq_hz - f) < 0 and not (at_a or at_b)
            if not (crosses or at_a or (at_b and b is nodes[-1])):
                continue
            hb.resize(max(a.harmonics, b.harmonics))
            w = 0.0 if b.freq_hz == a.freq_hz else (f - a.freq_hz) / (b.freq_hz - a.freq_hz)
            guess = (1 - w) * hb.fit(a.coefficients) + w * hb.fit(b.coefficients)
            try:
                x = hb.solve_at(f * to_om, guess)
                found.append(hb.point(np.concatenate([x, [f * to_om]])))
            except _Failed:
                if min(abs(a.freq_hz - f), abs(b.freq_hz - f)) <= 1e-9 * f:
                    found.append(a if abs(a.freq_hz - f) < abs(b.freq_hz - f) else b)
        if found:
            samples.append(HBSample(float(f), tuple(found), "ok"))
        else:
            status = curve.status if curve.status != "ok" else "no-convergence"
            samples.append(HBSample(float(f), (), status,
                                    curve.message or "no solution found at this frequency"))
    return curve, samples


# -- resonance ------------------------------------------------------------------------------
def find_peak(
    model: ActuatorModel,
    dc_V: float,
    ac_V: float,
    damping: float,
    settings: HBSettings | None = None,
) -> HBPeak:
    """The primary resonance: the largest amplitude along the continued curve, refined.

    The curve starts below the peak (0.85 f_n, else 0.6 f_n if that is not well below it)
    and is followed up until it has come down well past its maximum (below half of it, on
    a stable branch above it), or until it has turned back through the fold where the
    branch through its maximum ends and is falling away on the unstable branch beyond.
    A curve still climbing at the usual band's end (1.8 f_n) is followed on, at most to
    `settings.peak_band_max`·f_n; the stretch limit (Gent lock) stops it earlier. A peak
    beyond 1.8 f_n carries a warning saying so, with its largest stretch; where none is
    found, the error names the largest amplitude the curve reached and why it stopped.
    """
    _check_drive(model, ac_V)
    settings = given = settings or HBSettings()
    peak_tol = settings.peak_residual_tol
    loose = settings.peak_node_residual_tol if peak_tol >= PEAK_NODE_LOOSE_FROM else None
    node_tol = max(peak_tol, loose or peak_tol)
    settings = replace(settings, max_dfreq=max(settings.max_dfreq, PEAK_SEARCH_DFREQ),
                       step_max=settings.peak_step_max, residual_tol=node_tol)
    hb = HarmonicBalance(model, dc_V, ac_V, damping, settings)
    if node_tol > peak_tol:
        hb.refine_tol = peak_tol  # the folds' refinements at the peak's tolerance too
    if peak_tol >= PEAK_NODE_LOOSE_FROM:  # a search asked for a tight peak keeps the max norm
        hb.rms_below = RMS_BELOW_FRACTION * film_stretch_limit(model.params)
    f_n = hb.omega_n / (2.0 * math.pi)
    for start in SEARCH_STARTS:
        hb.resize(settings.harmonics)
        curve = _continue(hb, start * f_n, SEARCH_LIMITS[1] * f_n, past_peak=True,
                          limit=settings.peak_band_max)
        if curve.status != "ok":
            _raise_past_film(curve, model)
            _raise_for(curve, f_n)
        amps = curve.amplitude
        i = int(np.argmax(amps))
        if amps[0] < PAST_PEAK_FRACTION * amps[i]:  # the curve starts well below the peak
            break
    freqs, last_stable = curve.freq_hz, curve.points[-1].stable
    ended = ((_beyond(amps, freqs) and last_stable)
             or (_past_fold(amps, freqs) and not last_stable))
    if not (0 < i < len(amps) - 1 and ended):
        _raise_past_film(curve, model)
        raise NoConvergenceError(
            f"harmonic balance ({model.name}): no resonance peak between "
            f"{SEARCH_LIMITS[0] * f_n:.4g} and {settings.peak_band_max * f_n:.4g} Hz "
            f"({SEARCH_LIMITS[0]:g}–{settings.peak_band_max:g} f_n); {_so_far(curve, f_n)}"
        )
    if node_tol > peak_tol:
        curve = replace(curve, points=_reconverged(hb, curve.points, i, peak_tol))
        amps = curve.amplitude
        if not amps[i] >= max(amps[i - 1], amps[i + 1]):
            # solved to the peak's tolerance the nodes no longer bracket a maximum: the
            # looser nodes misled the search; search again with every node at the peak's
            return find_peak(model, dc_V, ac_V, damping,
                             replace(given, peak_node_residual_tol=None))
    freq, amp, mean = _refine_peak(hb, curve, i)
    top = max(p.max_stretch for p in curve.points[max(0, i - 1) : i + 2])
    film = beyond_film(model, hb.start, top)
    if film:
        curve = replace(curve, warnings=(*curve.warnings, *film))
    if freq > SEARCH_LIMITS[1] * f_n:
        limit = hb.start.limits[1]
        curve = replace(curve, warnings=(*curve.warnings, (
            f"the peak lies at {freq / f_n:.3g} f_n, beyond the usual search band's end "
            f"{SEARCH_LIMITS[1]:g} f_n (a strongly hardening curve); stretch up to {top:.4g} "
            "there, " + (f"the run's limit {limit:.4g}" if math.isfinite(limit)
                         else "the model has no stretch limit"))))
    return HBPeak(freq, amp, mean, curve)


def _reconverged(hb: HarmonicBalance, points: Sequence[HBPoint], i: int, tol: float
                 ) -> tuple[HBPoint, ...]:
    """The points with nodes i − 1, i, i + 1 solved again with H grown to the error
    estimate's `tol` (node i first; its neighbours start at its size): a refinement (the
    peak's, a fold's) starts from them and works at their size. Where `hb.error` hands the
    RMS measure (`find_peak` below the film's limit, decision 0063) the tolerance is
    PEAK_RMS_RATIO × `tol`.

    Each is corrected within the hyperplane through it normal to the chord between its
    neighbours (pseudo-arclength, as the continuation does), not at its frequency: next to
    a fold Newton at fixed Ω is near singular and may land on the other branch. A node
    already within `tol` stays; so does one that does not converge. Their Floquet labels
    stay the curve's (the stability changes were found on them)."""
    out = list(points)
    to_om = 2.0 * math.pi / hb.omega_n
    size = 0
    for j in (i, i - 1, i + 1):
        p = points[j]
        if p.residual <= tol:
            continue
        hb.resize(max(p.harmonics, size, *(q.harmonics for q in points[max(0, j - 1) : j + 2])))

        def at_size(q: HBPoint) -> np.ndarray:
            return np.concatenate([hb.fit(q.coefficients), [q.freq_hz * to_om]])

        a, b = points[max(0, j - 1)], points[min(len(points) - 1, j + 1)]
        y, t = at_size(p), at_size(b) - at_size(a)
        try:
            while True:
                y = hb.correct(y, t / float(np.linalg.norm(t)))[0]
                err, rms = hb.error(y[: hb.n], float(y[hb.n]))
                if err <= (PEAK_RMS_RATIO * tol if rms else tol):
                    break
                if hb.h >= hb.settings.max_harmonics:
                    raise _Failed(f"{hb.h} harmonics leave a residual of {err:.2g}")
                hb.resize(min(hb.settings.max_harmonics, math.ceil(HARMONIC_FACTOR * hb.h)))
                y, t = hb.extend(y), hb.extend(t)
        except _Failed:
            continue
        size = max(size, hb.h)
        out[j] = hb._point(hb.node(y, err), p.floquet)
    return tuple(out)


def _so_far(curve: HBCurve, f_n: float) -> str:
    """Where the curve got: its largest amplitude, its end, and its largest stretch."""
    if not curve.points:
        return "no solution on the curve"
    i = int(np.argmax(curve.amplitude))
    top, end = curve.points[i], curve.points[-1]
    where = "at the curve's end, still climbing" if i == len(curve.points) - 1 else (
        f"at {top.freq_hz / f_n:.3g} f_n")
    return (f"largest amplitude {top.amplitude:.4g} at {top.freq_hz:.5g} Hz ({where}); the "
            f"curve ends at {end.freq_hz:.5g} Hz ({end.freq_hz / f_n:.3g} f_n) with stretch up "
            f"to {max(p.max_stretch for p in curve.points):.4g}")


def _raise_past_film(curve: HBCurve, model: ActuatorModel) -> None:
    """A peak search that failed after its curve passed the film's stretch limit: say so.

    Whatever stopped it (the harmonic cap near the Gent lock, no turning point within the
    band), the peak it did not reach lies beyond a stretch the film tears at, so the
    failure is the physics' (a `StretchLimitError`), not the numerics'."""
    limit = film_stretch_limit(model.params)
    past = [i for i, p in enumerate(curve.points) if p.max_stretch >= limit]
    if not past:
        return
    top_i = max(range(len(curve.points)), key=lambda i: curve.points[i].amplitude)
    if top_i < past[0]:  # the curve had turned over before it passed the limit: another
        return           # failure, whose own message is the right one
    top = curve.points[top_i]
    raise StretchLimitError(
        f"harmonic balance ({curve.model}) at {curve.dc_V:g} V DC, {curve.ac_V:g} V AC: no "
        f"peak below the film's stretch limit: the response curve passed stretch "
        f"{limit:.4g} ({STRETCH_LIMIT_FRACTION:.0%} of the Gent lock; real films tear "
        f"before it) at {curve.points[past[0]].freq_hz:.5g} Hz, still rising (its largest "
        f"amplitude, {top.amplitude:.4g} at {top.freq_hz:.5g} Hz, lies past it), then "
        + (curve.message if curve.status != "ok" else "found no turning point")
    )


def _raise_for(curve: HBCurve, f_n: float | None = None) -> None:
    text = f"harmonic balance ({curve.model}) at {curve.dc_V:g} V DC, {curve.ac_V:g} V AC: "
    tail = "" if f_n is None else "; " + _so_far(curve, f_n)
    if curve.status == "stretch-limit":
        raise StretchLimitError(text + "the response reaches the stretch limit; " + curve.message
                                + tail)
    raise NoConvergenceError(text + curve.message + tail)


def _refine_peak(hb: HarmonicBalance, curve: HBCurve, i: int) -> tuple[float, float, float]:
    """Maximise the amplitude along the arclength between the nodes around node i.

    The chord from node i − 1 to i + 1 parametrises the curve well where it is nearly
    straight there. Where it bends (a peak just past a fold, with nodes a few Hz apart) the
    search along it can settle below node i itself. Then each half, i − 1 to i and i to
    i + 1, is searched on its own, and the best of the three answers is kept. An answer
    below the best node (by more than BELOW_NODE_RTOL: a maximum found to `peak_xtol` may
    lie a rounding's worth below a node that sits on it) is never returned.
    """
    pts = curve.points

    def amp(y: np.ndarray) -> float:
        return hb.amplitude(y[: hb.n])

    try:
        y = _maximise_along(hb, pts, i, amp, hb.settings.peak_xtol)
        below = pts[i].amplitude * (1.0 - BELOW_NODE_RTOL)
        if amp(y) < below:
            halves = []
            for ends in ((i - 1, i), (i, i + 1)):
                try:
                    halves.append(_maximise_along(hb, pts, i, amp, hb.settings.peak_xtol,
                                                  ends=ends))
                except _Failed:
                    continue
            y = max([y, *halves], key=amp)
        if amp(y) < below:
            raise _Failed(f"the largest amplitude found, {amp(y):.7g}, is below the node's "
                          f"{pts[i].amplitude:.7g} at {pts[i].freq_hz:.6g} Hz")
    except _Failed as exc:
        raise NoConvergenceError(f"harmonic balance: peak refinement failed ({exc})") from None
    n = hb.n
    return float(y[n] * hb.omega_n / (2.0 * math.pi)), hb.amplitude(y[:n]), float(y[0])


def _maximise_along(hb: HarmonicBalance, pts: Sequence[HBPoint], i: int,
                    value: Callable[[np.ndarray], float], xtol: float,
                    failed: float = 0.0, ends: tuple[int, int] | None = None) -> np.ndarray:
    """The solution (X, Ω) maximising `value` on the curve between nodes i − 1 and i + 1
    (or the nodes `ends`).

    Parametrised by the chord between the two nodes: each trial point is corrected onto
    the curve within the hyperplane normal to the chord (Brent's bounded search, to
    `xtol` in arclength units), from the quadratic through the three nearest solutions
    known (the nodes, the trial points before it); a trial that does not converge counts
    as `failed` (below any value).
    `_Failed` if the best one does not converge.
    """
    hb.resize(max(p.harmonics for p in pts[i - 1 : i + 2]))

    def node(j: int) -> np.ndarray:
        p = pts[j]
        return np.concatenate([hb.fit(p.coefficients), [p.freq_hz * 2 * math.pi / hb.omega_n]])

    a, b = ends or (i - 1, i + 1)
    y0, y2 = node(a), node(b)
    chord = y2 - y0
    length = float(np.linalg.norm(chord))
    t = chord / length
    cache: dict[float, np.ndarray] = {}
    # the nodes between the two ends lie on the curve and on their own hyperplanes: with
    # the trial points solved so far they give each new trial its first guess
    known = {float(t @ (y - y0)): y for y in (node(j) for j in range(a, b + 1))}

    def on_curve(s: float) -> np.ndarray:
        if s not in cache:
            cache[s] = hb.correct(_interpolated({**known, **cache}, s), t)[0]
        return cache[s]

    def negative(s: float) -> float:
        try:
            return -value(on_curve(s))
        except _Failed:
            return -failed

    best = minimize_scalar(negative, bounds=(0.0, length), method="bounded",
                           options={"xatol": xtol})
    return on_curve(float(best.x))


def _interpolated(points: dict[float, np.ndarray], s: float) -> np.ndarray:
    """The quadratic through the three solutions nearest s (by their chord parameter),
    at s: a trial point's first guess (the curve is smooth in s between the nodes)."""
    near = sorted(points, key=lambda k: abs(k - s))[:3]
    out = np.zeros_like(points[near[0]])
    for k in near:
        weight = 1.0
        for m in near:
            if m != k:
                weight *= (s - m) / (k - m)
        out += weight * points[k]
    return out


def _refine_fold(hb: HarmonicBalance, points: list[HBPoint], q: int
                 ) -> tuple[float, float] | None:
    """(frequency, amplitude) of the fold between points q and q + 1: the extremum of Ω
    along the curve around the node where the frequency turns; None where no node next
    to the stability change is a turning point of the frequency (then the midpoint
    stands). With `hb.refine_tol` the three nodes around the turning point are first
    solved again to it (`_reconverged`), in `points` itself.
    """
    f = [p.freq_hz for p in points]
    for j in sorted(range(max(1, q - 1), min(len(points) - 1, q + 3)),
                    key=lambda j: abs(j - q - 0.5)):
        if (f[j] - f[j - 1]) * (f[j + 1] - f[j]) < 0:
            sign = 1.0 if f[j] > f[j - 1] else -1.0  # a maximum of Ω, or a minimum
            try:
                if hb.refine_tol is not None and hb.refine_tol < hb.settings.residual_tol:
                    points[:] = _reconverged(hb, points, j, hb.refine_tol)
                y = _maximise_along(hb, points, j, lambda y, sign=sign: sign * float(y[-1]),
                                    FOLD_XTOL, failed=0.0 if sign > 0 else -1e3)  # Ω ~ 1
            except _Failed:
                return None
            return float(y[-1] * hb.omega_n / (2.0 * math.pi)), hb.amplitude(y[: hb.n])
    return None


def hb_resonance(model: ActuatorModel, op: OperatingPoint,
                 settings: HBSettings | None = None) -> Resonance:
    """The `harmonic-balance` resonance method."""
    peak = find_peak(model, op.dc_V, op.ac_V, op.damping, settings)
    omega_sq = (2.0 * math.pi * peak.freq_hz) ** 2
    p = model.params
    curve = peak.curve
    note = (f"harmonic balance: Φ_AC = {op.ac_V:g} V, damping {op.damping:g}, "
            f"up to {curve.max_harmonics_used} harmonics, amplitude {peak.amplitude:.4g}")
    if curve.bifurcations:
        note += ", " + ", ".join(f"{b.kind} at {b.freq_hz:.2f} Hz" for b in curve.bifurcations)
    return Resonance(
        dc_V=float(op.dc_V), method="harmonic-balance", model=model.name,
        frequency_hz=peak.freq_hz, stiffness_N_per_m=p.end_mass_kg * omega_sq,
        stiffness_paper_N_per_m=p.actuator_mass_kg * omega_sq, amplitude=peak.amplitude,
        stretch=peak.mean_stretch,
        warnings=(*curve.warnings, note),
    )


register_method("harmonic-balance", hb_resonance)
