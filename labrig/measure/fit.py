"""Resonance fit of a measured transfer function: resonance, Q, stiffness, and how well the
model describes the data.

The core is the single-degree-of-freedom (SDOF) response
H(f) = A·e^{iφ0} / (1 − (f/F)² + i·f/(F·Q)), fitted to the complex points (magnitude and
phase together), each weighted by its standard error, with scipy's least_squares. Real
sweeps depart from it in ways the data can show, so the fit adds, one at a time and only
while each makes a significant difference (an F-test on χ², p < `TERM_P_ADD`), the terms
of `TERMS` (docs/decisions/0015-honest-fits.md measured why each is there):

- ``creep``: F drifts in time, linearly and quadratically, and A linearly (the film
  creeps after a DC step: F rises ≈ 0.9 Hz over a 28 s sweep on the virtual bench, more
  slowly as it goes, and its static compliance changes with it);
- ``hardening``: F² grows with the measured amplitude a as F²(a) = F²(0)·(1 + γ·(a/a_max)²),
  the first-order harmonic balance of a hardening oscillator; F(0) is reported;
- ``roll-off``: |H| × (1 + κ·(f/f_max)²), a phase-free roll-off of the measuring chain;
- ``delay``: H × e^{−2πi f τ}, a delay between the response and the reference paths.

The reported resonance is the natural frequency at vanishing vibration amplitude at a stated
time, `ResonanceFit.reference_time_s`: with the creep term and a resonance measured in more
than one pass, the fitted drift F(t) at the middle of the sweep's time span (the drift is
modelled, so F is known at every time of the span, and the middle is where the linear and
quadratic terms vanish, so its uncertainty is f_r's own); otherwise at the time the
estimate refers to (`_effective_time`): a monotone sweep knows the resonance only around
when it passed it. The covariance is scaled by the reduced χ² when that exceeds
1, so the uncertainties widen when the model does not describe the data fully. The fit then
judges itself: a reduced χ² above `CHI2_MISMATCH` or residuals with structure (too few runs
of one sign along the frequency axis, `RUNS_P_MISMATCH`) make it a "model-mismatch", with
the reason; a drift the fit found in a sweep that crossed the resonance only once makes it
"creep-unresolved".

A `CreepPrior` (the film's creep model's prediction of the creep term's parameters,
`labrig.measure.creep_prior`) enters as one Gaussian pseudo-observation per parameter: the
F-test then weighs the χ² of the data and the prior together (the prior is not data: it
adds no degrees of freedom), and the covariance is the posterior's. Without it a single
pass across the resonance, where time and frequency go together, lets the three creep
parameters act as a lineshape term the noise can pay for (docs/decisions/0061).

Stiffness follows from the resonance and an effective mass: k = m·(2πf_r)², for the
free-end mass ρΩ/3 and for the paper's m.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import least_squares
from scipy.stats import f as f_distribution
from scipy.stats import norm

from labrig.session.records import Point

MIN_POINTS = 5
#: Terms the fit may add to the plain SDOF, and their parameters.
TERM_PARAMETERS = {
    "creep": ("drift", "drift-curvature", "compliance-drift"),
    "hardening": ("hardening",),
    "roll-off": ("roll-off",),
    "delay": ("delay",),
}
TERMS = tuple(TERM_PARAMETERS)
#: A term is kept only if it lowers χ² this significantly (F-test on its parameters).
TERM_P_ADD = 0.01
#: ... and only if this many residual degrees of freedom remain with it.
MIN_TERM_DOF = 10
#: Reduced χ² above this is a model mismatch. With the lock-in's four sub-blocks a
#: correct model gives ≈ 1–1.5 (the standard errors are themselves estimates).
CHI2_MISMATCH = 3.0
#: A runs test this improbable (too few sign changes along f) is a model mismatch.
RUNS_P_MISMATCH = 1e-4
#: Fewest residuals per component for the runs test to mean anything.
RUNS_MIN_POINTS = 10

#: Status values.
OK = "ok"
MODEL_MISMATCH = "model-mismatch"
CREEP_UNRESOLVED = "creep-unresolved"

_PARAMETER_SCALE = {
    "drift": 1e-2,  # Hz/s
    "drift-curvature": 1e-3,  # Hz/s²
    "compliance-drift": 1e-4,  # 1/s
    "hardening": 1e-3,  # relative change of F² at the largest amplitude
    "roll-off": 1e-3,  # relative change of |H| at the highest frequency
    "delay": 1e-6,  # s
}
_PARAMETER_BOUNDS = {"hardening": (-0.9, 10.0), "roll-off": (-0.9, 10.0)}


class FitError(ValueError):
    """The points do not support a resonance fit (the reason is in the message)."""


@dataclass(frozen=True)
class CreepPrior:
    """A Gaussian prior on the creep term's parameters at the middle of the sweep's span
    (value and σ each; units of `_PARAMETER_SCALE`'s comments)."""

    drift_Hz_per_s: float
    drift_stderr_Hz_per_s: float
    curvature_Hz_per_s2: float
    curvature_stderr_Hz_per_s2: float
    compliance_drift_per_s: float
    compliance_drift_stderr_per_s: float

    def __post_init__(self) -> None:
        values = (
            self.drift_Hz_per_s,
            self.curvature_Hz_per_s2,
            self.compliance_drift_per_s,
        )
        sigmas = (
            self.drift_stderr_Hz_per_s,
            self.curvature_stderr_Hz_per_s2,
            self.compliance_drift_stderr_per_s,
        )
        if not all(np.isfinite(values)) or not all(s > 0 and np.isfinite(s) for s in sigmas):
            raise FitError(f"a creep prior needs finite values and σ > 0: {self}")

    def of(self, name: str) -> tuple[float, float]:
        """(value, σ) of a creep parameter by its name in `TERM_PARAMETERS`."""
        return {
            "drift": (self.drift_Hz_per_s, self.drift_stderr_Hz_per_s),
            "drift-curvature": (self.curvature_Hz_per_s2, self.curvature_stderr_Hz_per_s2),
            "compliance-drift": (self.compliance_drift_per_s, self.compliance_drift_stderr_per_s),
        }[name]


@dataclass(frozen=True)
class ResonanceFit:
    resonance_Hz: float
    resonance_stderr_Hz: float
    q: float
    q_stderr: float
    compliance: float  # |H| at f → 0 (units of the transfer function)
    phase_offset_rad: float
    stiffness_N_per_m: float  # free-end mass × ω_r²
    stiffness_stderr_N_per_m: float
    stiffness_paper_N_per_m: float  # the paper's m × ω_r²
    chi2_reduced: float
    n_points: int
    #: "ok", "model-mismatch" or "creep-unresolved" (`status_reason` says why)
    status: str = OK
    status_reason: str = ""
    #: the terms added to the plain SDOF (see `TERMS`), in the order they were added
    terms: tuple[str, ...] = ()
    #: their parameters' fitted values (units in `_PARAMETER_SCALE`'s comments)
    term_values: dict[str, float] = field(default_factory=dict)
    #: the resonance's drift in time (Hz/s) at the middle of the sweep, if fitted
    drift_Hz_per_s: float | None = None
    drift_stderr_Hz_per_s: float | None = None
    #: the points' time span (DAQ seconds from the session start), if they had times
    time_span_s: tuple[float, float] | None = None
    #: the time the resonance refers to: the span's middle when the fit modelled the drift
    #: (`drift_modelled`), else the points' mean time weighted by how much each tells
    #: about f_r (a monotone sweep: when it passed the resonance)
    reference_time_s: float | None = None
    #: True when the resonance is the fitted drift F(t) at `reference_time_s`: the fit
    #: followed the creep and the points that tell about f_r were measured in more than one
    #: pass (the drift is measured where the resonance is, not extrapolated)
    drift_modelled: bool = False
    #: the points that tell about f_r were measured in one pass (a monotone sweep): a drift
    #: while the sweep crossed the resonance cannot be told from the response's shape
    single_pass: bool = False
    dof: int = 0
    #: one-sided runs test of the residuals' signs along f (None: too few points)
    runs_p: float | None = None
    #: normalised residuals (data − model)/stderr, in frequency order
    residuals: tuple[complex, ...] = ()
    #: the measuring chain's fitted roll-off κ (|H| × (1 + κ(f/f_ref)²)) and delay
    roll_off: float = 0.0
    roll_off_reference_Hz: float = 1.0
    delay_s: float = 0.0
    #: the amplitude the hardening term is relative to (the largest measured)
    amplitude_max_m: float | None = None
    #: the prior the creep term was fitted with, if one was given
    creep_prior: CreepPrior | None = None

    @property
    def peak_Hz(self) -> float | None:
        """Where the fitted amplitude is largest, f_r·√(1 − 1/2Q²) (None for Q ≤ 1/√2):
        what a stepped sweep's amplitude curve, and the paper's numerical sweep, call the
        resonance."""
        x = 1.0 - 1.0 / (2.0 * self.q * self.q)
        return self.resonance_Hz * math.sqrt(x) if x > 0 else None

    def response(self, freq_hz: np.ndarray) -> np.ndarray:
        """The fitted complex transfer function at `freq_hz`: the small-amplitude response
        at the sweep's mean state, with the measuring chain's fitted roll-off and delay."""
        return sdof(
            np.asarray(freq_hz, float),
            self.resonance_Hz,
            self.q,
            self.compliance,
            self.phase_offset_rad,
        ) * _chain(
            np.asarray(freq_hz, float), self.roll_off, self.delay_s, self.roll_off_reference_Hz
        )


def sdof(freq_hz: np.ndarray, fr: float, q: float, a: float, phi0: float) -> np.ndarray:
    r = freq_hz / fr
    return a * np.exp(1j * phi0) / (1.0 - r * r + 1j * r / q)


def _chain(f: np.ndarray, roll_off: float, delay_s: float, f_hi: float) -> np.ndarray:
    return (1.0 + roll_off * (f / f_hi) ** 2) * np.exp(-2j * math.pi * f * delay_s)


@dataclass(frozen=True)
class _Data:
    f: np.ndarray
    h: np.ndarray
    w: np.ndarray  # the standard errors used as weights
    t: np.ndarray | None  # seconds from the middle of the span
    z: np.ndarray | None  # amplitude / largest amplitude
    f_hi: float
    prior: CreepPrior | None = None


@dataclass(frozen=True)
class _Stage:
    terms: tuple[str, ...]
    x: np.ndarray
    chi2: float  # sum of squares of the data's residuals and the prior's
    dof: int  # the data's: 2 × points − parameters (a prior adds none)
    jac: np.ndarray  # rows: the data's real parts, imaginary parts, then the prior's
    fun: np.ndarray
    prior_chi2: float = 0.0  # the prior's share of `chi2`

    @property
    def data_chi2(self) -> float:
        """The data's sum of squares alone."""
        return self.chi2 - self.prior_chi2


def _parameters(terms: Sequence[str]) -> tuple[str, ...]:
    return tuple(name for term in terms for name in TERM_PARAMETERS[term])


def _model(p: np.ndarray, terms: tuple[str, ...], d: _Data) -> np.ndarray:
    fr, q, a, phi = p[:4]
    k = dict(zip(_parameters(terms), p[4:], strict=True))
    if "hardening" in k and d.z is not None:
        big = fr * np.sqrt(np.maximum(1.0 + k["hardening"] * d.z**2, 1e-6))
    else:
        big = np.full(d.f.shape, fr)
    if d.t is not None:
        big = big + k.get("drift", 0.0) * d.t + 0.5 * k.get("drift-curvature", 0.0) * d.t**2
    r = d.f / big
    out = a * np.exp(1j * phi) / (1.0 - r * r + 1j * r / q)
    if "compliance-drift" in k and d.t is not None:
        out = out * (1.0 + k["compliance-drift"] * d.t)
    return out * _chain(d.f, k.get("roll-off", 0.0), k.get("delay", 0.0), d.f_hi)


def _solve(
    d: _Data,
    terms: tuple[str, ...],
    x0: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    scale: np.ndarray,
) -> _Stage:
    names = _parameters(terms)
    priors = [
        (4 + i, *d.prior.of(name))
        for i, name in enumerate(names)
        if d.prior is not None and name in TERM_PARAMETERS["creep"]
    ]

    def residuals(p: np.ndarray) -> np.ndarray:
        r = (d.h - _model(p, terms, d)) / d.w
        pseudo = [(p[i] - value) / sigma for i, value, sigma in priors]
        return np.concatenate([r.real, r.imag, pseudo])

    result = least_squares(
        residuals, x0=np.clip(x0, lo, hi), bounds=(lo, hi), x_scale=scale, method="trf"
    )
    if not result.success:
        raise FitError(f"the fit did not converge: {result.message}")
    n2 = 2 * len(d.f)
    return _Stage(
        terms,
        result.x,
        float(np.sum(result.fun**2)),
        max(n2 - len(result.x), 1),
        result.jac,
        result.fun,
        float(np.sum(result.fun[n2:] ** 2)),
    )


def _stage(d: _Data, terms: tuple[str, ...], start: np.ndarray) -> _Stage:
    fr0, q0, a0 = start[0], start[1], start[2]
    lo = [d.f[0], 0.05, 0.0, -2 * math.pi]
    hi = [d.f[-1], 1e6, np.inf, 2 * math.pi]
    scale = [fr0 * 0.01, q0, max(a0, 1e-300), 0.1]
    names = _parameters(terms)
    for name in names:
        b = _PARAMETER_BOUNDS.get(name, (-np.inf, np.inf))
        lo.append(b[0])
        hi.append(b[1])
        scale.append(_PARAMETER_SCALE[name])
    x0 = np.concatenate([start, np.zeros(len(names) + 4 - len(start))])
    return _solve(d, terms, x0, np.array(lo), np.array(hi), np.array(scale))


def _select(d: _Data, candidates: Sequence[str], first: _Stage) -> _Stage:
    """Forward selection: add the most significant term while the F-test says it matters
    (p < TERM_P_ADD) and enough degrees of freedom remain."""
    current = first
    remaining = list(candidates)
    while remaining:
        trials = []
        for term in remaining:
            if current.dof - len(TERM_PARAMETERS[term]) < MIN_TERM_DOF:
                continue
            try:
                trials.append(_stage(d, (*current.terms, term), current.x))
            except FitError:
                continue
        if not trials:
            break
        # the most significant addition (terms differ in their number of parameters)
        p, i = min((_added_p(current, trial), i) for i, trial in enumerate(trials))
        if p >= TERM_P_ADD:
            break
        current = trials[i]
        remaining.remove(current.terms[-1])
    return current


def _added_p(before: _Stage, after: _Stage) -> float:
    """F-test: how likely the χ² drop from `before` to `after` is by chance alone (the χ²
    with a prior's share in it: a term the prior pins buys little; the noise scale from the
    data's χ² alone)."""
    gain = before.chi2 - after.chi2
    extra = before.dof - after.dof
    if gain <= 0 or extra <= 0:
        return 1.0
    ratio = gain / extra / (after.data_chi2 / after.dof)
    return float(f_distribution.sf(ratio, extra, after.dof))


def runs_test_p(values: np.ndarray) -> float | None:
    """One-sided Wald–Wolfowitz runs test: the probability of this few runs of one sign
    (or fewer) in a random sequence; None for fewer than `RUNS_MIN_POINTS` values."""
    signs = np.sign(np.asarray(values, float))
    signs = signs[signs != 0]
    n = len(signs)
    if n < RUNS_MIN_POINTS:
        return None
    n_pos = int(np.sum(signs > 0))
    n_neg = n - n_pos
    if n_pos == 0 or n_neg == 0:
        return 0.0
    runs = 1 + int(np.sum(signs[1:] != signs[:-1]))
    mean = 2.0 * n_pos * n_neg / n + 1.0
    var = (mean - 1.0) * (mean - 2.0) / (n - 1.0)
    return float(norm.cdf((runs - mean) / math.sqrt(var))) if var > 0 else 1.0


def fit_resonance(
    freq_hz: np.ndarray,
    transfer: np.ndarray,
    stderr: np.ndarray,
    end_mass_kg: float,
    paper_mass_kg: float,
    time_s: np.ndarray | None = None,
    amplitude_m: np.ndarray | None = None,
    terms: Sequence[str] | None = None,
    time_span_s: tuple[float, float] | None = None,
    creep_prior: CreepPrior | None = None,
) -> ResonanceFit:
    """Fit complex `transfer` (one per frequency) with standard errors per component.

    `time_s` (each point's mid-time) allows the drift terms and `time_span_s` (default:
    the first to the last time) is the span whose middle a modelled drift's resonance
    refers to; `amplitude_m`
    (each point's vibration amplitude) allows the hardening term. `terms`: the candidate
    terms (default: all of `TERMS` the inputs allow; `()` for the plain SDOF).
    `creep_prior`: the creep term's prior at the span's middle (`CreepPrior`).
    """
    f = np.asarray(freq_hz, dtype=float)
    h = np.asarray(transfer, dtype=complex)
    s = np.asarray(stderr, dtype=float)
    t = None if time_s is None else np.asarray(time_s, dtype=float)
    amp = None if amplitude_m is None else np.asarray(amplitude_m, dtype=float)
    if (
        not (f.shape == h.shape == s.shape)
        or (t is not None and t.shape != f.shape)
        or (amp is not None and amp.shape != f.shape)
    ):
        raise FitError("frequency, transfer, stderr (and time, amplitude) arrays differ in length")
    good = np.isfinite(f) & np.isfinite(h) & np.isfinite(s) & (s > 0)
    if t is not None:
        good &= np.isfinite(t)
    if amp is not None:
        good &= np.isfinite(amp) & (amp >= 0)
    f, h, s = f[good], h[good], s[good]
    t = None if t is None else t[good]
    amp = None if amp is None else amp[good]
    if len(f) < MIN_POINTS:
        raise FitError(f"{len(f)} usable points: a resonance fit needs at least {MIN_POINTS}")
    order = np.argsort(f)
    f, h, s = f[order], h[order], s[order]
    t = None if t is None else t[order]
    amp = None if amp is None else amp[order]
    mag = np.abs(h)
    peak = int(np.argmax(mag))
    if peak in (0, len(f) - 1):
        raise FitError(
            f"the data show no resonance peak: the largest response is at the edge of the "
            f"sweep ({f[peak]:g} Hz)"
        )
    if t is None:
        span = None
    elif time_span_s is not None:
        span = (float(time_span_s[0]), float(time_span_s[1]))
        if not span[0] <= t.min() <= t.max() <= span[1]:
            raise FitError(f"time span {span} s does not hold the points' times")
    else:
        span = (float(t.min()), float(t.max()))
    d = _Data(
        f=f,
        h=h,
        w=np.maximum(s, 1e-3 * np.median(s)),
        t=None if span is None else t - 0.5 * (span[0] + span[1]),
        z=None if amp is None or amp.max() <= 0 else amp / amp.max(),
        f_hi=float(f[-1]),
        prior=None if span is None else creep_prior,
    )
    candidates = [
        term
        for term in (TERMS if terms is None else terms)
        if term in TERMS
        and not (d.t is None and term == "creep")
        and not (d.z is None and term == "hardening")
    ]
    # Initial guess: peak position, Q from the peak height over the low-frequency level.
    a0 = max(mag[0], 1e-30)
    start = np.array([f[peak], float(np.clip(mag[peak] / a0, 0.6, 1e5)), a0, np.angle(h[0])])
    stage = _select(d, candidates, _stage(d, (), start))
    amplitude_max = None if amp is None else float(amp.max())
    return _result(d, stage, span, end_mass_kg, paper_mass_kg, amplitude_max)


def _result(
    d: _Data,
    stage: _Stage,
    span: tuple[float, float] | None,
    end_mass_kg: float,
    paper_mass_kg: float,
    amplitude_max: float | None,
) -> ResonanceFit:
    fr, q, a, phi = stage.x[:4]
    names = _parameters(stage.terms)
    values = dict(zip(names, (float(v) for v in stage.x[4:]), strict=True))
    chi2 = stage.data_chi2 / stage.dof
    try:
        cov = np.linalg.inv(stage.jac.T @ stage.jac) * max(chi2, 1.0)
    except np.linalg.LinAlgError:
        raise FitError("the fit is degenerate (the points do not constrain f_r and Q)") from None
    if not d.f[0] < fr < d.f[-1] or q < 0.5:
        raise FitError(f"the data show no resonance peak: fitted f_r = {fr:.4g} Hz, Q = {q:.3g}")
    n = len(d.f)
    res = stage.fun[:n] + 1j * stage.fun[n : 2 * n]
    # what the reported resonance is: F(t) = fr + drift·t + ½·curvature·t² (t from the
    # span's middle) at a stated time: the middle (F = fr) when the points that tell about
    # f_r were measured in more than one pass (the drift is then measured, not
    # extrapolated), else the time its estimate refers to (`_effective_time`). Not the
    # average over the span: a decelerating creep's average lies below F at the middle by
    # curvature·T²/24 (−0.02 Hz over the 29 s of an adaptive sweep), at no stated time.
    weights = np.zeros(len(stage.x))
    weights[0] = 1.0
    reference: float | None = None
    modelled = single_pass = False
    if span is not None and d.t is not None:
        middle = 0.5 * (span[0] + span[1])
        information = stage.jac[:n, 0] ** 2 + stage.jac[n : 2 * n, 0] ** 2  # (∂r/∂f_r)²
        single_pass = not _revisited(d.f, d.t, information)
        modelled = "creep" in stage.terms and not single_pass
        if modelled:
            reference = middle
        else:
            at = _effective_time(stage.jac, n, d.t)
            reference = middle + at
            if "drift" in values:
                weights[4 + names.index("drift")] = at
            if "drift-curvature" in values:
                weights[4 + names.index("drift-curvature")] = 0.5 * at * at
    resonance = float(weights @ stage.x)
    fr_err = math.sqrt(max(float(weights @ cov @ weights), 0.0))
    err = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    drift = values.get("drift")
    drift_err = float(err[4 + names.index("drift")]) if drift is not None else None
    status, reason, runs_p = _judge(chi2, res, stage.terms, single_pass)
    omega_sq = (2 * math.pi * resonance) ** 2
    k = end_mass_kg * omega_sq
    return ResonanceFit(
        resonance_Hz=resonance,
        resonance_stderr_Hz=fr_err,
        q=float(q),
        q_stderr=float(err[1]),
        compliance=float(a),
        phase_offset_rad=float(phi),
        stiffness_N_per_m=float(k),
        stiffness_stderr_N_per_m=float(2 * k * fr_err / resonance),
        stiffness_paper_N_per_m=float(paper_mass_kg * omega_sq),
        chi2_reduced=float(chi2),
        n_points=n,
        status=status,
        status_reason=reason,
        terms=stage.terms,
        term_values=values,
        drift_Hz_per_s=drift,
        drift_stderr_Hz_per_s=drift_err,
        time_span_s=span,
        reference_time_s=reference,
        drift_modelled=modelled,
        single_pass=single_pass,
        dof=stage.dof,
        runs_p=runs_p,
        residuals=tuple(complex(r) for r in res),
        roll_off=values.get("roll-off", 0.0),
        roll_off_reference_Hz=d.f_hi,
        delay_s=values.get("delay", 0.0),
        amplitude_max_m=amplitude_max,
        creep_prior=d.prior if "creep" in stage.terms else None,
    )


def _revisited(f: np.ndarray, t: np.ndarray, information: np.ndarray) -> bool:
    """Were the points that carry most of the information on f_r (a tenth of the largest
    share or more) measured in more than one pass, i.e. does their frequency fall at
    least once from one to the next in time? A monotone sweep passes the resonance once:
    its drift over the rest of the span would be an extrapolation."""
    keep = information >= 0.1 * information.max()
    order = np.argsort(t[keep])
    return bool(np.any(np.diff(f[keep][order]) < 0))


def _judge(
    chi2: float, residuals: np.ndarray, terms: tuple[str, ...], single_pass: bool = False
) -> tuple[str, str, float | None]:
    """ "ok", "model-mismatch" or "creep-unresolved" with the reason; and the runs test's
    p-value."""
    model = "SDOF" + (" + " + ", ".join(terms) if terms else "")
    tests = [p for p in (runs_test_p(residuals.real), runs_test_p(residuals.imag)) if p is not None]
    runs_p = min(1.0, len(tests) * min(tests)) if tests else None  # Bonferroni over the two
    if chi2 > CHI2_MISMATCH:
        return (
            MODEL_MISMATCH,
            (
                f"χ²_red = {chi2:.3g} (> {CHI2_MISMATCH:g}): the residuals are "
                f"{math.sqrt(chi2):.2g}× the points' standard errors; {model} does not describe "
                "the data"
            ),
            runs_p,
        )
    if runs_p is not None and runs_p < RUNS_P_MISMATCH:
        return (
            MODEL_MISMATCH,
            (
                f"the residuals follow a pattern along the frequency axis (runs test p = "
                f"{runs_p:.2g}); {model} does not describe the data"
            ),
            runs_p,
        )
    if single_pass and "creep" in terms:
        return (
            CREEP_UNRESOLVED,
            (
                "the resonance drifted (creep) while a single pass crossed it: the drift "
                "cannot be told from the response's shape, and the uncertainty leaves it "
                "out; measure the resonance twice (--mode adaptive) or after the creep"
            ),
            runs_p,
        )
    return OK, "", runs_p


def fit_points(
    points: Sequence[Point],
    ac_V: float,
    end_mass_kg: float,
    paper_mass_kg: float,
    sample_rate_Hz: float | None = None,
    terms: Sequence[str] | None = None,
    creep_prior: CreepPrior | None = None,
) -> ResonanceFit:
    """Fit measured sweep points: their transfer function per volt of AC drive.

    With `sample_rate_Hz` the points' sample indices give their times, so the fit can
    follow a drifting resonance (with `creep_prior`, the creep model's prediction of it:
    `labrig.measure.creep_prior`); their amplitudes always allow the hardening term.
    """
    if len(points) < MIN_POINTS:
        raise FitError(f"{len(points)} points: a resonance fit needs at least {MIN_POINTS}")
    f = np.array([p.frequency_Hz for p in points])
    amp = np.array([p.amplitude_m for p in points])
    h = amp * np.exp(1j * np.array([p.phase_rad for p in points])) / ac_V
    s = np.array([p.stderr_m for p in points]) / ac_V
    if sample_rate_Hz is None:
        t, span = None, None
    else:
        t = np.array([0.5 * (p.start_index + p.stop_index) for p in points]) / sample_rate_Hz
        span = (
            min(p.start_index for p in points) / sample_rate_Hz,
            max(p.stop_index for p in points) / sample_rate_Hz,
        )
    return fit_resonance(
        f,
        h,
        s,
        end_mass_kg,
        paper_mass_kg,
        time_s=t,
        amplitude_m=amp,
        terms=terms,
        time_span_s=span,
        creep_prior=creep_prior,
    )


def _effective_time(jac: np.ndarray, n: int, t: np.ndarray) -> float:
    """The time a fitted f_r refers to when the true resonance drifted during the sweep
    and the model had no drift term: to first order the estimate is Σ c_i f_r(t_i), with
    c = (row f_r of the least-squares solution operator (JᵀJ)⁻¹Jᵀ) × (column f_r of J),
    summed over each point's real and imaginary residual; Σ c_i = 1. Not the information
    (∂r/∂f_r)² alone: Q, the compliance and the phase absorb part of each point's shift,
    which moves the weight towards the points nearest the resonance."""
    solve = np.linalg.pinv(jac)[0]
    c = solve * jac[:, 0]
    c = c[:n] + c[n : 2 * n]  # a prior's rows do not depend on f_r
    total = float(c.sum())
    if not math.isfinite(total) or abs(total) < 1e-12:
        return float(np.mean(t))
    return float(np.dot(c, t) / total)
