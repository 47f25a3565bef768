"""Time integration of the equation of motion under any drive Φ(t) (model.md §2).

    λ̈ + 2 ζ_d ω_n λ̇ + g(λ, Φ(t), ζ) = 0,      ζ̇ = dashpot_rate(λ, ζ)

ζ_d is the added viscous damping ratio (a parameter: the model's own dashpot gives a damping
ratio of only ≈ 6.5e-7 at 240 Hz, so without it a forced response never settles) and ω_n is
the small-signal angular frequency of the same model at the drive's DC voltage. The run
starts at rest at the static equilibrium with the dashpot relaxed (ζ = λ1p).

Integrator: explicit Dormand–Prince 8(5,3) (`solve_ivp(method="DOP853")`). The time scales
are far apart (dashpot ≈ 55 s, drive period ≈ 4 ms) but the problem is not stiff: the fast
mode is a lightly damped oscillation (eigenvalues ≈ −ζ_d ω_n ± iω_n) whose period the step
must resolve for accuracy anyway, and the slow mode has a small eigenvalue (≈ −1/55 s⁻¹)
that puts no stability limit on an explicit step. An implicit method (Radau, BDF) would pay
for Jacobians and, at its lower order, needs more steps per period for the same phase
error; BDF also damps oscillations numerically. See docs/decisions/0002-integrator.md.

Many drive frequencies are integrated at once as one vectorised system (`integrate_batch`),
so the solver's per-step overhead is shared; the frequency sweep builds on that. Under sine
drives (`SineBatch`) a model whose class defines `sine_batch_rhs` (the full model: a numba
loop, `models.full_compiled`) gives the whole right-hand side in one compiled call; every
other model and drive takes the model's numpy `accel` and `dashpot_rate`.
Reaching the stretch limit (Gent locking, or λ → 0 for a cubic) stops the run with a
`StretchLimitError`; a non-finite state is a `ModelError`, never a NaN in the output.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp

from labrig.models.errors import ModelError, StretchLimitError
from labrig.models.protocol import ActuatorModel
from labrig.models.statics import NOT_PHYSICAL, equilibrium, orbit_limit_warnings

#: A run stops when λ comes within this fraction of the distance from the equilibrium to a
#: limit of the model's domain (the Gent force diverges there; no step can cross it).
STRETCH_MARGIN = 1e-3

INTEGRATOR = "DOP853"


@dataclass(frozen=True)
class SineDrive:
    """Φ(t) = Φ_DC + Φ_AC sin(2πft) (3-18)."""

    dc_V: float
    ac_V: float
    freq_hz: float

    def __call__(self, t_s: float | np.ndarray) -> float | np.ndarray:
        return self.dc_V + self.ac_V * np.sin(2.0 * math.pi * self.freq_hz * t_s)


@dataclass(frozen=True, eq=False)
class SineBatch:
    """Φ_i(t) = Φ_DC + Φ_AC sin(ω_i t + φ_i): one sine drive per trajectory of a batch.

    Callable like any drive (the n voltages at t); a model can also read its terms and
    evaluate the drive inside a compiled right-hand side (`sine_batch_rhs`).
    """

    dc_V: float
    ac_V: float
    omega_rad_s: np.ndarray
    phase_rad: np.ndarray

    def __call__(self, t_s: float) -> np.ndarray:
        return self.dc_V + self.ac_V * np.sin(self.omega_rad_s * t_s + self.phase_rad)


@dataclass(frozen=True)
class TimeResponse:
    """Samples of one run: stretch, its rate and the dashpot stretch."""

    t_s: np.ndarray
    stretch: np.ndarray
    rate_per_s: np.ndarray
    zeta: np.ndarray
    phi_V: np.ndarray
    model: str
    damping: float
    omega_n_rad_s: float
    equilibrium_stretch: float
    warnings: tuple[str, ...] = ()


@dataclass(frozen=True)
class StartState:
    """The equilibrium a run starts from and the damping rate it implies."""

    stretch: float
    zeta: float
    omega_n_rad_s: float
    limits: tuple[float, float]  # (low, high) stretches at which a run stops
    # the equilibrium's "not physical:" warnings (breakdown field, stretch limit): every
    # answer about vibrations about it inherits them
    film_warnings: tuple[str, ...] = ()

    def damping_rate_per_s(self, damping: float) -> float:
        """2 ζ_d ω_n, the coefficient of λ̇."""
        return 2.0 * damping * self.omega_n_rad_s


def start_state(model: ActuatorModel, dc_V: float, zeta: float | None = None) -> StartState:
    """Equilibrium at Φ_DC (dashpot relaxed unless `zeta` is given) and the run limits."""
    eq = equilibrium(model, dc_V, zeta)
    lo, hi = model.stretch_domain(eq.zeta)
    low = lo + STRETCH_MARGIN * (eq.stretch - lo)
    high = hi - STRETCH_MARGIN * (hi - eq.stretch) if math.isfinite(hi) else math.inf
    film = tuple(w for w in eq.warnings if w.startswith(NOT_PHYSICAL))
    return StartState(eq.stretch, eq.zeta, math.sqrt(eq.stiffness_per_s2), (low, high), film)


def beyond_film(model: ActuatorModel, start: StartState, max_stretch: float
                ) -> tuple[str, ...]:
    """Why a vibration about `start` whose stretch peaks at `max_stretch` is beyond the
    film, if it is: its equilibrium's flags, then the orbit's (decision 0024)."""
    return (*start.film_warnings, *orbit_limit_warnings(model.params, max_stretch))


def check_damping(damping: float) -> float:
    damping = float(damping)
    if not (math.isfinite(damping) and damping >= 0.0):
        raise ModelError(f"damping ratio {damping!r} must be a finite number >= 0")
    return damping


def _rhs_factory(
    model: ActuatorModel,
    voltage: Callable[[float], np.ndarray | float],
    damping_rate: float,
    n: int,
) -> Callable[[float, np.ndarray], np.ndarray]:
    """dy/dt for y = [λ (n), λ̇ (n), ζ (n)], every trajectory with its own drive.

    A trial stage outside the domain gives a meaningless (or non-finite) derivative; the
    solver's error estimate then rejects that step, and the limit events stop a trajectory
    that really gets there.
    """

    # The compiled right-hand side only where the model's own class defines it: a wrapper
    # that hands other attributes on (`__getattr__`) must not reach the wrapped model's,
    # whose terms it may change (the frozen dashpot of models.hysteresis).
    # (a subclass opts out with `sine_batch_rhs = None`: the numpy path, for a benchmark)
    if isinstance(voltage, SineBatch) and getattr(type(model), "sine_batch_rhs", None):
        if np.size(voltage.omega_rad_s) != n:  # the compiled loop reads n from the drive
            raise ModelError(f"{model.name} model: {np.size(voltage.omega_rad_s)} sine "
                             f"drives for a batch of {n} trajectories")
        return model.sine_batch_rhs(voltage.dc_V, voltage.ac_V, voltage.omega_rad_s,
                                    voltage.phase_rad, damping_rate)

    def rhs(t: float, y: np.ndarray) -> np.ndarray:
        lam, rate, zeta = y[:n], y[n : 2 * n], y[2 * n :]
        phi = voltage(t)
        out = np.empty_like(y)
        out[:n] = rate
        out[2 * n :] = model.dashpot_rate(lam, zeta)
        out[n : 2 * n] = -model.accel(lam, phi, zeta) - damping_rate * rate
        return out

    return rhs


def _limit_events(
    limits: tuple[float, float], n: int
) -> list[Callable[[float, np.ndarray], float]]:
    low, high = limits

    def upper(t: float, y: np.ndarray) -> float:
        return float(high - y[:n].max()) if math.isfinite(high) else 1.0

    def lower(t: float, y: np.ndarray) -> float:
        return float(y[:n].min() - low)

    for event in (upper, lower):
        event.terminal = True  # type: ignore[attr-defined]
    return [upper, lower]


@dataclass(frozen=True)
class BatchSegment:
    """One integrated stretch of time of a batch: samples and the end state."""

    t_s: np.ndarray
    y: np.ndarray  # (3n, len(t_s))
    end_state: np.ndarray
    steps: int


def integrate_batch(
    model: ActuatorModel,
    voltage: Callable[[float], np.ndarray | float],
    y0: np.ndarray,
    t_span_s: tuple[float, float],
    t_eval_s: np.ndarray,
    damping_rate: float,
    limits: tuple[float, float],
    rtol: float,
    atol: float,
    max_step_s: float,
    labels: tuple[str, ...] | None = None,
) -> BatchSegment:
    """Integrate n trajectories together over `t_span_s`; stop at the stretch limit.

    `voltage(t)` returns the n drive voltages at time t. `max_step_s` (a fraction of the
    shortest period) keeps the first steps from leaping over the drive. `labels` name the
    trajectories in error messages (e.g. their drive frequencies).
    """
    n = len(y0) // 3
    rhs = _rhs_factory(model, voltage, damping_rate, n)
    scale = np.concatenate([np.full(n, 1.0), np.full(n, 1e3), np.full(n, 1.0)])
    t_eval = np.asarray(t_eval_s, dtype=float)
    extra = t_eval.size == 0 or t_eval[-1] < t_span_s[1]  # the end state is always needed
    if extra:
        t_eval = np.append(t_eval, t_span_s[1])
    with np.errstate(all="ignore"):
        sol = solve_ivp(
            rhs, t_span_s, y0, method=INTEGRATOR, t_eval=t_eval, rtol=rtol,
            atol=atol * scale, events=_limit_events(limits, n), max_step=max_step_s,
            first_step=min(max_step_s, (t_span_s[1] - t_span_s[0])) / 4.0,
        )
    if sol.status == 1:  # a terminal event: the limit
        last = sol.y_events[0] if len(sol.t_events[0]) else sol.y_events[1]
        lam = last[-1][:n]
        i = int(np.argmax(np.maximum(lam - limits[1], limits[0] - lam)))
        raise _stretch_error(model, labels, i, float(lam[i]), limits)
    if sol.status != 0:
        raise ModelError(f"{model.name} model: time integration failed: {sol.message}")
    if not np.all(np.isfinite(sol.y)):
        raise ModelError(f"{model.name} model: time integration produced a non-finite state")
    keep = len(sol.t) - 1 if extra else len(sol.t)
    return BatchSegment(sol.t[:keep], sol.y[:, :keep], sol.y[:, -1].copy(), int(sol.nfev))


def _stretch_error(
    model: ActuatorModel,
    labels: tuple[str, ...] | None,
    index: int,
    stretch: float,
    limits: tuple[float, float],
) -> StretchLimitError:
    where = f" ({labels[index]})" if labels else ""
    lo, hi = model.stretch_domain()
    return StretchLimitError(
        f"{model.name} model: the stretch reached {stretch:.4g}{where}, at the limit of the "
        f"model's domain ({lo:.4g}, {hi:.4g}): the run was stopped"
    )


def simulate(
    model: ActuatorModel,
    drive: SineDrive | Callable[[float], float],
    duration_s: float,
    damping: float = 0.0,
    *,
    dc_V: float | None = None,
    samples_per_s: float | None = None,
    rtol: float = 1e-9,
    atol: float = 1e-11,
) -> TimeResponse:
    """Integrate from the equilibrium at the drive's DC voltage for `duration_s`.

    `drive` is a `SineDrive` or any Φ(t) in volts; for the latter give `dc_V` (the voltage
    whose equilibrium the run starts from and whose ω_n scales the damping), else Φ(0).
    `samples_per_s` defaults to 64 samples per period of the sine drive (or 20 kHz).
    """
    damping = check_damping(damping)
    if not (math.isfinite(duration_s) and duration_s > 0):
        raise ModelError(f"duration {duration_s!r} s must be > 0")
    if dc_V is None:
        dc_V = drive.dc_V if isinstance(drive, SineDrive) else float(drive(0.0))
    if samples_per_s is None:
        samples_per_s = 64.0 * drive.freq_hz if isinstance(drive, SineDrive) else 20e3
    start = start_state(model, dc_V)
    n_samples = max(2, round(duration_s * samples_per_s) + 1)
    t_eval = np.linspace(0.0, duration_s, n_samples)
    y0 = np.array([start.stretch, 0.0, start.zeta])

    if isinstance(drive, SineDrive):
        voltage: Callable[[float], np.ndarray | float] = SineBatch(
            drive.dc_V, drive.ac_V, np.array([2.0 * math.pi * drive.freq_hz]), np.zeros(1))
    else:
        def voltage(t: float) -> np.ndarray:
            return np.atleast_1d(drive(t))

    fastest_hz = max(drive.freq_hz if isinstance(drive, SineDrive) else 0.0,
                     start.omega_n_rad_s / (2.0 * math.pi))
    seg = integrate_batch(
        model, voltage, y0, (0.0, duration_s), t_eval, start.damping_rate_per_s(damping),
        start.limits, rtol, atol, max_step_s=1.0 / (8.0 * fastest_hz),
    )
    lam = seg.y[0]
    warnings: list[str] = []
    vlo, vhi = model.valid_range()
    if lam.min() < vlo or lam.max() > vhi:
        warnings.append(
            f"{model.name} model: stretch {lam.min():.4g}..{lam.max():.4g} leaves its valid "
            f"range [{vlo:.4g}, {vhi:.4g}]"
        )
    phi = np.asarray(drive(seg.t_s), dtype=float) * np.ones_like(seg.t_s)
    return TimeResponse(
        t_s=seg.t_s, stretch=lam, rate_per_s=seg.y[1], zeta=seg.y[2], phi_V=phi,
        model=model.name, damping=damping, omega_n_rad_s=start.omega_n_rad_s,
        equilibrium_stretch=start.stretch, warnings=tuple(warnings),
    )
