"""Harmonic balance: the steady periodic response as a truncated Fourier series (model.md §4.5).

In the drive phase τ = ωt the equation of motion reads

    Ω² λ'' + 2 ζ_d Ω λ' + g(λ, Φ_DC + Φ_AC sin τ, ζ0)/ω_n² = 0,     Ω = ω/ω_n,

and λ(τ) = a0 + Σ_{k=1..H} (a_k cos kτ + b_k sin kτ). The Φ² forcing acts at 0, f and 2f;
the nonlinearity feeds every harmonic, so H is a setting (default 10, checked: the highest
harmonic kept must be negligible, else the result carries a warning).

Residual by alternating frequency/time (AFT): coefficients → N time samples (N ≥ 4H) → g →
projection back onto the harmonics. The Jacobian is exact: ∂R/∂X = Ω²D² + 2ζ_dΩD +
P·diag(∂g/∂λ)·Γ with the model's analytic `daccel` in the time domain (Γ: harmonics → samples,
P its projection, D the τ-derivative). Newton solves R = 0.

Continuation in frequency is pseudo-arclength: the unknowns are (X, Ω), the tangent comes
from the bordered Jacobian, the corrector stays on the hyperplane normal to it, so the curve
is followed through folds (jumps, hysteresis at large Φ_AC). Between two folds the branch is
unstable (saddle-node rule; other instabilities, e.g. period doubling, are not detected).
The resonance is the largest amplitude (½(max − min) of λ, as in the sweep) along the curve,
refined between nodes by maximising along the arclength.

The dashpot is frozen at ζ0 (the relaxed state a run starts from): over the milliseconds of
a period it creeps by ~1e-5 and its own damping (ratio ≈ 6.5e-7) is negligible beside ζ_d.
Only period-1 solutions are sought (no f/2 sub-harmonic). A failed Newton or continuation
is a `NoConvergenceError` (or a status on the curve), a solution reaching the stretch limit a
`StretchLimitError`; no silent values.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np
from scipy.optimize import minimize_scalar

from models.dynamics import StartState, check_damping, start_state
from models.errors import ModelError, NoConvergenceError, StretchLimitError
from models.methods import OperatingPoint, register_method
from models.protocol import ActuatorModel
from models.resonance import Resonance

#: Relative size of the highest harmonic (to the first) above which H is too small.
TRUNCATION_WARNING = 1e-6
#: The resonance search spans these multiples of the small-signal frequency at first.
SEARCH_SPAN = (0.95, 1.05)
SEARCH_LIMITS = (0.6, 1.8)
#: Largest Ω step while searching the peak: the nodes only have to bracket it, the
#: refinement along the arclength does the rest.
PEAK_SEARCH_DFREQ = 0.01


@dataclass(frozen=True)
class HBSettings:
    """Truncation, Newton and continuation settings."""

    harmonics: int = 10
    samples: int = 64  # time samples per period for AFT, >= 4·harmonics
    tol: float = 1e-10  # on the max-norm of the scaled residual and of the Newton step
    max_iter: int = 20
    step: float = 0.02  # initial arclength step (Ω and stretch units)
    step_min: float = 1e-7
    step_max: float = 0.05
    max_dfreq: float = 0.002  # largest Ω change per step (output resolution, ≈ 0.5 Hz)
    max_points: int = 5000
    peak_xtol: float = 1e-6  # arclength (Ω units): ≈ 2e-4 Hz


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
    stable: bool  # by fold parity
    coefficients: np.ndarray = field(repr=False, compare=False)


@dataclass(frozen=True)
class HBCurve:
    """A continued response curve; `status` is "ok" or why it stopped early."""

    model: str
    dc_V: float
    ac_V: float
    damping: float
    points: tuple[HBPoint, ...]
    folds_hz: tuple[float, ...]
    status: str  # "ok", "no-convergence", "stretch-limit"
    message: str
    omega_n_rad_s: float
    settings: HBSettings
    warnings: tuple[str, ...] = ()

    @property
    def freq_hz(self) -> np.ndarray:
        return np.array([p.freq_hz for p in self.points])

    @property
    def amplitude(self) -> np.ndarray:
        return np.array([p.amplitude for p in self.points])


@dataclass(frozen=True)
class HBPeak:
    """The refined resonance and the curve it was found on."""

    freq_hz: float
    amplitude: float
    mean_stretch: float
    curve: HBCurve


class _Failed(Exception):
    """A Newton solve that did not converge (or left the domain): the step is retried."""

    def __init__(self, reason: str, domain: bool = False) -> None:
        super().__init__(reason)
        self.domain = domain


class HarmonicBalance:
    """The discretised periodic problem of one model at one drive and damping."""

    def __init__(self, model: ActuatorModel, dc_V: float, ac_V: float, damping: float,
                 settings: HBSettings | None = None, start: StartState | None = None) -> None:
        self.model, self.dc_V, self.ac_V = model, float(dc_V), float(ac_V)
        self.damping = check_damping(damping)
        self.settings = s = settings or HBSettings()
        h = s.harmonics
        if h < 1 or s.samples < 4 * h:
            raise ModelError(f"harmonic balance: need harmonics >= 1 and samples >= 4·harmonics "
                             f"(got {h}, {s.samples})")
        self.start = start_state(model, dc_V) if start is None else start
        self.omega_n = self.start.omega_n_rad_s
        self.n = 2 * h + 1
        tau = 2.0 * math.pi * np.arange(s.samples) / s.samples
        self.gamma = _basis(tau, h)  # (N, n)
        weights = np.full(self.n, 2.0 / s.samples)
        weights[0] = 1.0 / s.samples
        self.proj = weights[:, None] * self.gamma.T  # (n, N)
        d = np.zeros((self.n, self.n))
        for k in range(1, h + 1):
            d[2 * k - 1, 2 * k] = k  # (a_k cos + b_k sin)' = k b_k cos − k a_k sin
            d[2 * k, 2 * k - 1] = -k
        self.d1, self.d2 = d, d @ d
        self.phi = self.dc_V + self.ac_V * np.sin(tau)
        self.zeta = self.start.zeta
        self.scale = 1.0 / self.omega_n**2
        fine = 2.0 * math.pi * np.arange(1024) / 1024
        self.fine = _basis(fine, h)

    # -- residual and Jacobian ------------------------------------------------------------
    def samples(self, x: np.ndarray) -> np.ndarray:
        lam = self.gamma @ x
        low, high = self.start.limits
        if not (np.all(np.isfinite(lam)) and lam.min() > low and lam.max() < high):
            raise _Failed("the stretch left the model's domain", domain=True)
        return lam

    def residual(self, x: np.ndarray, om: float) -> np.ndarray:
        g = self.model.accel(self.samples(x), self.phi, self.zeta) * self.scale
        return (om * om) * (self.d2 @ x) + 2.0 * self.damping * om * (self.d1 @ x) + self.proj @ g

    def jacobian(self, x: np.ndarray, om: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(R, ∂R/∂X, ∂R/∂Ω)."""
        lam = self.samples(x)
        g = self.model.accel(lam, self.phi, self.zeta) * self.scale
        dg = self.model.daccel(lam, self.phi, self.zeta) * self.scale
        lin = (om * om) * self.d2 + (2.0 * self.damping * om) * self.d1
        r = lin @ x + self.proj @ g
        jx = lin + self.proj @ (dg[:, None] * self.gamma)
        jo = 2.0 * om * (self.d2 @ x) + 2.0 * self.damping * (self.d1 @ x)
        return r, jx, jo

    # -- Newton solves ----------------------------------------------------------------------
    def solve_at(self, om: float, x0: np.ndarray) -> np.ndarray:
        """Newton at fixed Ω (natural parameter)."""
        x = x0.copy()
        for _ in range(self.settings.max_iter):
            r, jx, _ = self.jacobian(x, om)
            dx = _solve(jx, -r)
            x += dx
            if np.abs(dx).max() < self.settings.tol and np.abs(r).max() < 1e3 * self.settings.tol:
                self.samples(x)
                return x
        raise _Failed(f"Newton did not converge at Ω = {om:.6g}")

    def correct(self, y_pred: np.ndarray, tangent: np.ndarray
                ) -> tuple[np.ndarray, int, np.ndarray]:
        """Newton on R = 0 within the hyperplane through y_pred normal to the tangent.

        Returns the solution, the iterations and the last bordered Jacobian (which also
        gives the new tangent, see `tangent_from`).
        """
        y = y_pred.copy()
        n = self.n
        for it in range(1, self.settings.max_iter + 1):
            r, jx, jo = self.jacobian(y[:n], y[n])
            big = np.empty((n + 1, n + 1))
            big[:n, :n], big[:n, n], big[n] = jx, jo, tangent
            rhs = np.concatenate([-r, [-(tangent @ (y - y_pred))]])
            dy = _solve(big, rhs)
            y += dy
            if np.abs(dy).max() < self.settings.tol:
                self.samples(y[:n])
                return y, it, big
        raise _Failed("Newton did not converge on the arclength step")

    @staticmethod
    def tangent_from(big: np.ndarray, previous: np.ndarray) -> np.ndarray:
        """Unit tangent from a bordered Jacobian [[J_X, J_Ω], [tᵀ]] at (nearly) the point."""
        rhs = np.zeros(big.shape[0])
        rhs[-1] = 1.0
        t = _solve(big, rhs)
        t /= np.linalg.norm(t)
        return t if t @ previous >= 0 else -t

    def tangent(self, y: np.ndarray, previous: np.ndarray) -> np.ndarray:
        """Unit tangent of the curve at y, oriented along `previous`."""
        n = self.n
        _, jx, jo = self.jacobian(y[:n], y[n])
        big = np.empty((n + 1, n + 1))
        big[:n, :n], big[:n, n], big[n] = jx, jo, previous
        rhs = np.zeros(n + 1)
        rhs[n] = 1.0
        t = _solve(big, rhs)
        t /= np.linalg.norm(t)
        return t if t @ previous >= 0 else -t

    # -- measures -------------------------------------------------------------------------
    def point(self, y: np.ndarray, stable: bool) -> HBPoint:
        x = y[: self.n]
        wave = self.fine @ x
        hi, lo = _extremum(wave, True), _extremum(wave, False)
        return HBPoint(
            freq_hz=float(y[self.n] * self.omega_n / (2.0 * math.pi)),
            amplitude=0.5 * (hi - lo), harmonic_f=float(math.hypot(x[1], x[2])),
            harmonic_2f=float(math.hypot(x[3], x[4])) if self.n > 3 else 0.0,
            mean_stretch=float(x[0]), min_stretch=lo, max_stretch=hi, stable=stable,
            coefficients=x.copy(),
        )

    def amplitude(self, x: np.ndarray) -> float:
        wave = self.fine @ x
        return 0.5 * (_extremum(wave, True) - _extremum(wave, False))

    def initial(self, om: float) -> np.ndarray:
        """The periodic solution at Ω: Newton from the equilibrium, else a homotopy in Φ_AC.

        A large drive defeats Newton from rest; the drive is then raised from zero in steps
        (halved on failure), each solve starting from the previous one.
        """
        x0 = np.zeros(self.n)
        x0[0] = self.start.stretch
        try:
            return self.solve_at(om, x0)
        except _Failed as exc:
            first = exc
        tau = 2.0 * math.pi * np.arange(self.settings.samples) / self.settings.samples
        x, done, step = x0, 0.0, 0.125
        try:
            while done < 1.0:
                trial = min(1.0, done + step)
                self.phi = self.dc_V + trial * self.ac_V * np.sin(tau)
                try:
                    x = self.solve_at(om, x)
                    done, step = trial, min(0.25, step * 1.5)
                except _Failed as exc:
                    step /= 2.0
                    if step < 1e-3:
                        raise NoConvergenceError(
                            f"harmonic balance ({self.model.name}): no periodic solution at "
                            f"{om * self.omega_n / (2 * math.pi):.4g} Hz, neither from the "
                            f"equilibrium ({first}) nor by raising Φ_AC ({exc}, at "
                            f"{done * self.ac_V:.4g} V)"
                        ) from None
        finally:
            self.phi = self.dc_V + self.ac_V * np.sin(tau)
        return x


def _basis(tau: np.ndarray, h: int) -> np.ndarray:
    cols = [np.ones_like(tau)]
    for k in range(1, h + 1):
        cols += [np.cos(k * tau), np.sin(k * tau)]
    return np.stack(cols, axis=1)


def _solve(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    try:
        out = np.linalg.solve(a, b)
    except np.linalg.LinAlgError:
        raise _Failed("singular Jacobian") from None
    if not np.all(np.isfinite(out)):
        raise _Failed("non-finite Newton step")
    return out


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


def _continue(hb: HarmonicBalance, start_hz: float, stop_hz: float) -> HBCurve:
    s = hb.settings
    if not (math.isfinite(start_hz) and math.isfinite(stop_hz) and start_hz > 0 and stop_hz > 0
            and start_hz != stop_hz):
        raise ModelError(f"frequency range {start_hz!r}..{stop_hz!r} Hz must be two different "
                         "positive numbers")
    to_om = 2.0 * math.pi / hb.omega_n
    om0, om1 = start_hz * to_om, stop_hz * to_om
    direction = 1.0 if om1 > om0 else -1.0
    n = hb.n
    y = np.concatenate([hb.initial(om0), [om0]])
    previous = np.zeros(n + 1)
    previous[n] = direction
    t = hb.tangent(y, previous)
    nodes, signs = [y.copy()], [math.copysign(1.0, t[n] * direction)]
    ds = s.step
    status, message = "ok", ""
    while (y[n] - om1) * direction < 0:
        if len(nodes) >= s.max_points:
            status, message = "no-convergence", f"stopped after {s.max_points} points"
            break
        step = min(ds, s.max_dfreq / max(abs(t[n]), 1e-12))
        try:
            y_new, iterations, big = hb.correct(y + step * t, t)
            t_new = hb.tangent_from(big, t)
        except _Failed as exc:
            ds = step / 2.0
            if ds < s.step_min:
                status = "stretch-limit" if exc.domain else "no-convergence"
                message = (f"continuation stopped at {y[n] / to_om:.5g} Hz: {exc} "
                           f"(step below {s.step_min:g})")
                break
            continue
        y, t = y_new, t_new
        nodes.append(y.copy())
        signs.append(math.copysign(1.0, t[n] * direction))
        ds = min(s.step_max, step * (1.5 if iterations <= 3 else 0.7 if iterations > 6 else 1.0))
    return _curve(hb, nodes, signs, status, message)


def _curve(hb: HarmonicBalance, nodes: list[np.ndarray], signs: list[float], status: str,
           message: str) -> HBCurve:
    """Points with fold-parity stability; folds where the Ω-direction reverses."""
    n = hb.n
    folds: list[float] = []
    stable_now = True
    points = []
    for i, (y, sign) in enumerate(zip(nodes, signs, strict=True)):
        if i and sign != signs[i - 1]:
            folds.append(float(0.5 * (y[n] + nodes[i - 1][n]) * hb.omega_n / (2 * math.pi)))
            stable_now = not stable_now
        points.append(hb.point(y, stable_now))
    warnings = []
    if points:
        worst = max(_truncation(p.coefficients) for p in points)
        if worst > TRUNCATION_WARNING:
            warnings.append(f"highest harmonic kept is {worst:.2g} of the first: increase "
                            "harmonics")
        vlo, vhi = hb.model.valid_range()
        lo = min(p.min_stretch for p in points)
        hi = max(p.max_stretch for p in points)
        if lo < vlo or hi > vhi:
            warnings.append(f"{hb.model.name} model: stretch {lo:.4g}..{hi:.4g} leaves its "
                            f"valid range [{vlo:.4g}, {vhi:.4g}]")
    return HBCurve(hb.model.name, hb.dc_V, hb.ac_V, hb.damping, tuple(points), tuple(folds),
                   status, message, hb.omega_n, hb.settings, tuple(warnings))


def _truncation(x: np.ndarray) -> float:
    first = math.hypot(x[1], x[2])
    return math.hypot(x[-2], x[-1]) / first if first > 0 else 0.0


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
            w = 0.0 if b.freq_hz == a.freq_hz else (f - a.freq_hz) / (b.freq_hz - a.freq_hz)
            guess = (1 - w) * a.coefficients + w * b.coefficients
            try:
                x = hb.solve_at(f * to_om, guess)
            except _Failed:
                x = (a if abs(a.freq_hz - f) < abs(b.freq_hz - f) else b).coefficients
                if min(abs(a.freq_hz - f), abs(b.freq_hz - f)) > 1e-9 * f:
                    continue
            found.append(hb.point(np.concatenate([x, [f * to_om]]), a.stable and b.stable))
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
    """The primary resonance: the largest amplitude along the continued curve, refined."""
    _check_drive(model, ac_V)
    settings = settings or HBSettings()
    settings = replace(settings, max_dfreq=max(settings.max_dfreq, PEAK_SEARCH_DFREQ))
    hb = HarmonicBalance(model, dc_V, ac_V, damping, settings)
    f_n = hb.omega_n / (2.0 * math.pi)
    lo, hi = SEARCH_SPAN[0] * f_n, SEARCH_SPAN[1] * f_n
    while True:
        curve = _continue(hb, lo, hi)
        if curve.status != "ok":
            _raise_for(curve)
        amps = curve.amplitude
        i = int(np.argmax(amps))
        if 0 < i < len(amps) - 1:
            break
        lo, hi = (lo * 0.85, hi) if i == 0 else (lo, hi * 1.15)
        if lo < SEARCH_LIMITS[0] * f_n or hi > SEARCH_LIMITS[1] * f_n:
            raise NoConvergenceError(
                f"harmonic balance ({model.name}): no resonance peak between "
                f"{SEARCH_LIMITS[0] * f_n:.4g} and {SEARCH_LIMITS[1] * f_n:.4g} Hz"
            )
    freq, amp, mean = _refine_peak(hb, curve, i)
    return HBPeak(freq, amp, mean, curve)


def _raise_for(curve: HBCurve) -> None:
    text = f"harmonic balance ({curve.model}) at {curve.dc_V:g} V DC, {curve.ac_V:g} V AC: "
    if curve.status == "stretch-limit":
        raise StretchLimitError(text + "the response reaches the stretch limit; " + curve.message)
    raise NoConvergenceError(text + curve.message)


def _refine_peak(hb: HarmonicBalance, curve: HBCurve, i: int) -> tuple[float, float, float]:
    """Maximise the amplitude along the arclength between the nodes around node i."""
    n = hb.n

    def node(j: int) -> np.ndarray:
        p = curve.points[j]
        return np.concatenate([p.coefficients, [p.freq_hz * 2 * math.pi / hb.omega_n]])

    y0, y2 = node(i - 1), node(i + 1)
    chord = y2 - y0
    length = float(np.linalg.norm(chord))
    t = chord / length
    cache: dict[float, np.ndarray] = {}

    def on_curve(s: float) -> np.ndarray:
        if s not in cache:
            guess = y0 + s * t
            near = min(cache, key=lambda k: abs(k - s), default=None)
            if near is not None:
                guess = cache[near] + (s - near) * t
            cache[s] = hb.correct(guess, t)[0]
        return cache[s]

    def negative_amplitude(s: float) -> float:
        try:
            return -hb.amplitude(on_curve(s)[:n])
        except _Failed:
            return 0.0

    best = minimize_scalar(negative_amplitude, bounds=(0.0, length), method="bounded",
                           options={"xatol": hb.settings.peak_xtol})
    try:
        y = on_curve(float(best.x))
    except _Failed as exc:
        raise NoConvergenceError(f"harmonic balance: peak refinement failed ({exc})") from None
    return float(y[n] * hb.omega_n / (2.0 * math.pi)), hb.amplitude(y[:n]), float(y[0])


def hb_resonance(model: ActuatorModel, op: OperatingPoint,
                 settings: HBSettings | None = None) -> Resonance:
    """The `harmonic-balance` resonance method."""
    peak = find_peak(model, op.dc_V, op.ac_V, op.damping, settings)
    omega_sq = (2.0 * math.pi * peak.freq_hz) ** 2
    p = model.params
    note = (f"harmonic balance: Φ_AC = {op.ac_V:g} V, damping {op.damping:g}, "
            f"{peak.curve.settings.harmonics} harmonics, amplitude {peak.amplitude:.4g}")
    if peak.curve.folds_hz:
        note += f", folds at {', '.join(f'{f:.2f}' for f in peak.curve.folds_hz)} Hz"
    return Resonance(
        dc_V=float(op.dc_V), method="harmonic-balance", model=model.name,
        frequency_hz=peak.freq_hz, stiffness_N_per_m=p.end_mass_kg * omega_sq,
        stiffness_paper_N_per_m=p.actuator_mass_kg * omega_sq, amplitude=peak.amplitude,
        stretch=peak.mean_stretch,
        warnings=(*peak.curve.warnings, note),
    )


register_method("harmonic-balance", hb_resonance)
