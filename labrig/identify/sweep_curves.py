"""A sweep's whole response curve and its capacitance, read as data sets for the film fit.

**The response curve** (`curve`): each point's displacement per volt of the measured HV
at its frequency, X = amplitude·e^{i·phase}/ac_measured, as its in-phase and quadrature
parts (all the in-phase parts first, then the quadrature parts, each in time order). Its
σ per part is the sweep's noise model at the point (`pooled_sigma`), fitted to the points'
own `stderr_m` (the lock-in's: the spread of the sub-blocks' ratios, so the HV monitor's
noise counts) over the measured AC: one point's own σ, from four sub-blocks, is a variance
of 6 degrees of freedom, too noisy to weigh the point by. Common errors: a scale
(the laser's calibration, `LASER_SCALE_SYSTEMATIC`, and the drive's AC as the film has it
over the HV monitor's reading, `DRIVE_AC_SCALE`) and the laser's delay behind the HV
monitor (`LASER_DELAY_S`, a rotation e^{−iωτ}, linear in τ about 0).

**The capacitance** (`capacitance`): the amplifier's current monitor carries
I = d(C·V)/dt. At each point the current's and the HV monitor's fundamentals over the
point's own span (the same lock-in, `labrig.measure.lockin`) give C̃ = I/(iωV): with the
film vibrating, C̃ = C(λ) + Φ_DC·C′(λ)·λ_f/V_f, the capacitance plus a motional part that
near resonance is larger than it. σ per part: the sweep's noise model at the point
(`pooled_sigma`), fitted to the spread of the sub-blocks' ratios I/V (the lock-in's
`transfer_stderr`) over ωV. A point is resolved where |I| is at least
`RESOLVED` times that σ; a sweep with no resolved point gives one line instead of a set.
The current's delay behind the HV monitor (on the virtual bench half a sample: the plant
differentiates the charge backwards; on a card, its channels' skew and the monitor's
bandwidth) turns the large motional part into the quadrature; it is estimated from the
sweep itself, model-free, and taken out: C̃·e^{iωτ} = a + b·X with a and b real (the
capacitance, and Φ_DC·C′/L1 times the laser's scale; each a line in time, the film
creeping) fixes τ (`current_delay`). What is left of it, the current monitor's calibration
(`CURRENT_SCALE_SYSTEMATIC`), the cable's capacitance (`PARASITIC_SIGMA_F`) and the drive's
AC scale on the motional part are the set's common errors.

**Which model** (`adequate_model`): the linear (small-signal) response at the point's
effective voltage, where the vibration's backbone shift at the measured amplitude moves
no point by more than `LINEAR_SIGMA` of its σ; else the linear response about the backbone
at each point's measured amplitude, where the next order (that shift's effect times its
relative size) stays below `LINEAR_SIGMA`; else the drive is large, only harmonic balance
would predict the curve, and the set is not used (one line says so: a harmonic-balance
solve per point and per film is more than a fit of hundreds of evaluations affords).
The choice is made once, with the film the session recorded and the sweep's own Q.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares, nnls

from labrig.identify.datasets import (
    LASER_SCALE_SYSTEMATIC,
    Common,
    DataSet,
    History,
    SessionData,
    _finite,
)
from labrig.identify.history import FilmAlongHistory
from labrig.identify.linear_curves import (
    MODEL_LINEAR,
    MODEL_QUASI,
    film_capacitance_F,
    stretch_per_volt,
)
from labrig.identify.parameters import Film
from labrig.measure.lockin import LockinError, analyse_many, transfer_stderr
from labrig.models import ActuatorParams, FullModel, equilibrium
from labrig.session.store import Session, open_session

#: σ of the laser's delay behind the HV monitor (s): the LK-G's sampling cycle at its
#: fastest (20 µs) doubled for its analog output ([R]: verify on the bench).
LASER_DELAY_S = 40e-6
#: The drive's AC as the actuator has it over the HV monitor's reading of it at f
#: (relative): the monitor's gain at f against its gain at DC ([R]: its bandwidth). On the
#: virtual bench the plant drives the film with the samples' linear interpolation, whose
#: fundamental is (ω·dt)²/12 below the samples' (0.76 % at 240 Hz and 5 kS/s, 0.05 % at
#: 20 kS/s).
DRIVE_AC_SCALE = 0.01
#: How that gain changes with frequency, d ln g/d ln f (a one-pole monitor at f_c: −(f/f_c)²,
#: −1.4 % at 240 Hz for 2 kHz; the virtual bench's interpolation: −(ω·dt)²/6, −1.5 % at
#: 240 Hz and 5 kS/s). Without it that tilt across the sweep moves the fitted resonance by
#: about 0.01 Hz.
DRIVE_AC_SLOPE = 0.02
#: The current monitor's calibration (relative), unverified ([R]: 2 mA/V nominal).
CURRENT_SCALE_SYSTEMATIC = 0.01
#: The cable's and the amplifier output's capacitance in parallel with the film (F): a
#: metre or two of HV cable, not measured by the bench.
PARASITIC_SIGMA_F = 300e-12
#: A current point is resolved where |I| ≥ this × its σ (a capacitance to 10 %).
RESOLVED = 10.0
#: The linear model is adequate where what it neglects moves no point by more than this
#: many of its σ.
LINEAR_SIGMA = 0.3
#: The prior of the residual current delay, in units of its estimate's σ (weak: the fit
#: determines it again from the same data).
DELAY_PRIOR_FACTOR = 3.0


@dataclass(frozen=True)
class SweepPoints:
    """A sweep's points in time order, with what each one's own span of /raw says."""

    t: np.ndarray
    freq: np.ndarray
    dc: np.ndarray  # the HV monitor's mean over the span
    phi: np.ndarray  # its rms: the effective static voltage
    x: np.ndarray  # displacement per volt (complex, m/V)
    sx: np.ndarray  # σ of each part (m/V)
    amp: np.ndarray  # displacement amplitude (m)
    start: np.ndarray
    stop: np.ndarray


def with_curves(data: SessionData) -> SessionData:
    """A sweep's data sets with its curve and capacitance added (and a line for each that
    is not): read only where the sweep's own fit gave its f_r (a session without that is
    one the fit skips or refuses as before)."""
    if data.kind != "sweep" or not any(d.kind == "f_sweep" for d in data.datasets):
        return data
    sets, notes = curve_sets(open_session(data.path), data.history, data.actuator)
    return dataclasses.replace(
        data,
        datasets=data.datasets + tuple(d for d in sets if len(d)),
        notes=data.notes + tuple(notes),
    )


def curve_sets(
    session: Session, history: History, actuator: ActuatorParams
) -> tuple[list[DataSet], list[str]]:
    """The sweep's response curve and capacitance (those it resolves and a model the fit
    evaluates predicts), and one line for each that is not given to the fit."""
    name = str(session.path)
    short = session.path.name
    pts = sweep_points(session)
    if pts is None:
        return [], [
            f"curve ({short}): absent: no point with a measured AC and a finite "
            "amplitude, phase and σ (a format-1 file records no measured AC)"
        ]
    q = session.analysis.get("q")
    damping = 0.5 / float(q) if _finite(q) and float(q) > 0.5 else 0.05
    model, why = adequate_model(Film(actuator, damping), history, pts)
    if model is None:
        return [], [f"curve ({short}): not used: {why}", f"capacitance ({short}): not used: {why}"]
    out = [_curve_set(name, pts, actuator.L1_m, model)]
    notes: list[str] = []
    cap, note = _capacitance_set(session, name, pts, actuator, model)
    if cap is not None:
        out.append(cap)
    if note:
        notes.append(f"capacitance ({short}): {note}")
    return out, notes


def sweep_points(session: Session) -> SweepPoints | None:
    p = session.points
    if p.size == 0 or "ac_measured_V" not in (p.dtype.names or ()):
        return None
    ok = (
        np.isfinite(p["amplitude_m"])
        & np.isfinite(p["phase_rad"])
        & np.isfinite(p["stderr_m"])
        & (p["stderr_m"] > 0)
        & np.isfinite(p["ac_measured_V"])
        & (p["ac_measured_V"] > 0)
        & (p["stop_index"] > p["start_index"])
    )
    p = p[ok]
    if p.size < 3:
        return None
    p = p[np.argsort(p["start_index"], kind="stable")]
    fs = session.sample_rate_Hz
    hv = session.raw["hv_monitor_V"]
    dc = np.array(
        [float(np.mean(hv[a:b])) for a, b in zip(p["start_index"], p["stop_index"], strict=True)]
    )
    phi = np.array(
        [
            float(np.sqrt(np.mean(hv[a:b] ** 2)))
            for a, b in zip(p["start_index"], p["stop_index"], strict=True)
        ]
    )
    v = p["ac_measured_V"]
    x = p["amplitude_m"] * np.exp(1j * p["phase_rad"]) / v
    samples = np.asarray(p["stop_index"] - p["start_index"], float)
    return SweepPoints(
        t=0.5 * (p["start_index"] + p["stop_index"]) / fs,
        freq=np.asarray(p["frequency_Hz"], float),
        dc=dc,
        phi=phi,
        x=x,
        # the response's noise (the laser's, m/V at the measured AC) and the HV monitor's
        # (relative)
        sx=pooled_sigma(
            p["stderr_m"] / v, np.column_stack([np.ones(x.size), np.abs(x) ** 2]), samples
        ),
        amp=np.asarray(p["amplitude_m"], float),
        start=np.asarray(p["start_index"], int),
        stop=np.asarray(p["stop_index"], int),
    )


def pooled_sigma(own: np.ndarray, components: np.ndarray, samples: np.ndarray) -> np.ndarray:
    """Each point's σ from the sweep's noise model, σ² = Σ_k θ_k·components[:, k]/samples,
    θ ≥ 0 at its maximum likelihood given every point's own σ (`own`: the lock-in's four
    sub-blocks in both parts, a variance of 6 degrees of freedom, σ̂² ~ σ²·χ²₆/6).

    A point's own σ from four sub-blocks is 0.45-1.55 times the truth (95 %); weighing each
    point by it gives the points whose σ happens to read low a weight several times their
    due, so the fit's values scatter more than their Fisher σ say (a resonance's width from
    21 points: 1.2 times, after a fitted noise scale; tests/labrig/identify/
    test_sweep_curves.py). The noise's sources are few and smooth
    across a sweep (a sensor's additive noise, a reference's relative noise: `components`,
    one column each), so they are fitted once from all the points and each point weighed by
    the model's σ. The likelihood is a gamma regression with an identity link, maximised by
    iteratively reweighted non-negative least squares (Fisher scoring)."""
    s2 = np.asarray(own, float) ** 2
    a = np.asarray(components, float) / np.asarray(samples, float)[:, None]
    norm = np.maximum(np.median(a, axis=0), 1e-300)
    a = a / norm
    v = np.full_like(s2, float(np.mean(s2)))
    for _ in range(50):
        theta, _ = nnls(a / v[:, None], s2 / v)
        new = a @ theta
        if not np.all(new > 0):
            return np.sqrt(s2)  # the model cannot describe them: each point's own σ
        done = float(np.max(np.abs(new / v - 1))) < 1e-6
        v = new
        if done:
            break
    return np.sqrt(v)


def adequate_model(film: Film, history: History, pts: SweepPoints) -> tuple[str | None, str]:
    """(the cheapest model adequate for the curve, why not) at `film`: `MODEL_LINEAR`,
    `MODEL_QUASI`, or None with the reason."""
    along = FilmAlongHistory(FullModel(film.params), history)
    a = pts.amp / film.params.L1_m
    lin = stretch_per_volt(film, along, pts.t, pts.phi, pts.dc, pts.freq, None)
    quasi = stretch_per_volt(film, along, pts.t, pts.phi, pts.dc, pts.freq, a)
    if not (np.all(np.isfinite(lin)) and np.all(np.isfinite(quasi))):
        return None, "the recorded film has no equilibrium at the sweep's voltage"
    shift = film.params.L1_m * np.abs(quasi - lin)
    first = float(np.max(shift / pts.sx))
    if first <= LINEAR_SIGMA:
        return MODEL_LINEAR, ""
    second = float(np.max(shift / pts.sx * np.abs(quasi - lin) / np.abs(lin)))
    if second <= LINEAR_SIGMA:
        return MODEL_QUASI, ""
    return None, (
        f"the drive is large (the vibration's backbone moves the response by up to "
        f"{first:.3g} σ, the next order by {second:.3g} σ > {LINEAR_SIGMA:g}): only harmonic "
        "balance would predict it, which the fit does not evaluate (one solve per point and "
        "per film evaluation)"
    )


def _curve_set(name: str, pts: SweepPoints, L1_m: float, model: str) -> DataSet:
    w = 2 * math.pi * pts.freq
    x = pts.x
    delay = np.concatenate([w * x.imag, -w * x.real])  # ∂(X e^{−iωτ})/∂τ at τ = 0
    return DataSet(
        "curve",
        name,
        _twice(pts.t),
        _twice(pts.phi),
        _twice(pts.dc),
        np.concatenate([x.real, x.imag]),
        _twice(pts.sx),
        _twice(pts.amp / L1_m),
        systematic=math.hypot(LASER_SCALE_SYSTEMATIC, DRIVE_AC_SCALE),
        relative=True,
        noise_scale=True,
        freq_Hz=_twice(pts.freq),
        commons=(
            Common("laser delay", LASER_DELAY_S, delay),
            Common("drive AC slope", DRIVE_AC_SLOPE, _tilt(pts.freq, x)),
        ),
        model=model,
    )


@dataclass(frozen=True)
class CurrentPoints:
    """The current monitor's reading at each point: C̃ = I/(iωV), its σ per part, |I| and
    the σ of I (A)."""

    c: np.ndarray
    sc: np.ndarray
    current_A: np.ndarray
    noise_A: np.ndarray


def current_points(session: Session, pts: SweepPoints) -> CurrentPoints | None:
    """The lock-in of the current and the HV monitors over each point's span."""
    cur, hv = session.raw["current_monitor_A"], session.raw["hv_monitor_V"]
    fs = session.sample_rate_Hz
    c, sc, amp, noise = [], [], [], []
    for a, b, f in zip(pts.start, pts.stop, pts.freq, strict=True):
        seg = cur[a:b]
        if not np.all(np.isfinite(seg)):
            return None
        try:
            hc, hh = analyse_many([seg, hv[a:b]], fs, float(f), int(a))
        except LockinError:
            return None
        w = 2 * math.pi * float(f)
        s_i = transfer_stderr(hc, hh)  # A, per part, counting the HV monitor's noise
        c.append(hc.fundamental / hh.fundamental / (1j * w))
        sc.append(s_i / hh.amplitude / w)
        amp.append(hc.amplitude)
        noise.append(s_i)
    return CurrentPoints(np.asarray(c), np.asarray(sc), np.asarray(amp), np.asarray(noise))


@dataclass(frozen=True)
class CurrentDelay:
    """C̃·e^{iωτ} = a + b·X fitted: the delay τ (s) and its σ, the capacitance a (F) and
    the motional part per displacement per volt b (F·V/m)."""

    delay_s: float
    delay_stderr_s: float
    capacitance_F: float
    motional: float


def current_delay(
    c: np.ndarray, sc: np.ndarray, x: np.ndarray, freq: np.ndarray, t_s: np.ndarray | None = None
) -> CurrentDelay:
    """The current's delay behind the HV monitor, from C̃·e^{iωτ} = a + b·X with a, b real,
    each a line in the points' time `t_s` (the film creeps during a sweep after its DC step:
    its capacitance rose 1.1 % over the virtual bench's 20 s sweep, and a constant a reads
    that drift, which runs with the frequency, as a delay: +0.8 µs at 5 kS/s, +1.2 µs, 3 σ,
    at 20 kS/s), by weighted least squares; σ scaled by √χ²_red where above 1. `capacitance_F`
    is a at the points' mean time."""
    w = 2 * math.pi * freq
    t = np.zeros(c.size) if t_s is None else np.asarray(t_s, float) - float(np.mean(t_s))
    span = float(np.ptp(t)) or 1.0
    t = t / span
    sigma = np.concatenate([sc, sc])

    def model(z: np.ndarray) -> np.ndarray:
        return z[0] + z[3] * t + (z[1] + z[4] * t) * x

    def fun(z: np.ndarray) -> np.ndarray:
        r = c * np.exp(1j * w * z[2]) - model(z)
        return np.concatenate([r.real, r.imag]) / sigma

    columns = np.column_stack([np.ones_like(x), x, t + 0j, t * x])
    design = np.vstack([columns.real, columns.imag]) / sigma[:, None]
    a, b, a1, b1 = np.linalg.lstsq(design, np.concatenate([c.real, c.imag]) / sigma, rcond=None)[0]
    z0 = np.array([a, b, 0.0, a1, b1])
    scale = np.array([abs(a) or 1e-9, abs(b) or 1.0, 1e-5, abs(a) or 1e-9, abs(b) or 1.0])
    sol = least_squares(fun, z0, x_scale=scale)
    cov = np.linalg.pinv(sol.jac.T @ sol.jac)
    chi2 = float(np.sum(sol.fun**2)) / max(1, sol.fun.size - z0.size)
    return CurrentDelay(
        float(sol.x[2]),
        float(math.sqrt(cov[2, 2] * max(1.0, chi2))),
        float(sol.x[0]),
        float(sol.x[1]),
    )


def _motional_per_displacement(actuator: ActuatorParams, pts: SweepPoints) -> np.ndarray:
    """Φ_DC·C′(λ)/L1 at each point, with the recorded film's static stretch: the motional
    part of C̃ per metre per volt of the measured curve (the shape of the drive's AC
    scale in C̃; a few per cent off it moves that nuisance's direction only)."""
    model = FullModel(actuator)
    out = np.empty(pts.t.size)
    for i, (phi, dc) in enumerate(zip(pts.phi, pts.dc, strict=True)):
        lam = equilibrium(model, float(phi)).stretch
        c = float(film_capacitance_F(actuator, np.array([lam]))[0])
        out[i] = dc * 2 * c / lam / actuator.L1_m
    return out


def _capacitance_set(
    session: Session, name: str, pts: SweepPoints, actuator: ActuatorParams, model: str
) -> tuple[DataSet | None, str]:
    L1_m = actuator.L1_m
    got = current_points(session, pts)
    if got is None:
        return None, "absent: the current monitor has no finite reading over the points"
    resolved = got.current_A > RESOLVED * got.noise_A
    if not resolved.any():
        k = int(np.argmax(got.current_A / got.noise_A))
        return None, (
            f"not resolved: current monitor noise {got.noise_A[k]:.3g} A > signal "
            f"{got.current_A[k]:.3g} A / {RESOLVED:g}"
        )
    if resolved.sum() < 4:
        return None, f"not resolved: {int(resolved.sum())} of {resolved.size} points (4 needed)"
    keep = np.flatnonzero(resolved)
    sub = SweepPoints(*(getattr(pts, f)[keep] for f in SweepPoints.__dataclass_fields__))
    c = got.c[keep]
    # the current monitor's noise (A: over ωV) and the HV monitor's (relative)
    w = 2 * math.pi * sub.freq
    sc = pooled_sigma(
        got.sc[keep],
        np.column_stack([w**-2.0, np.abs(c) ** 2]),
        (sub.stop - sub.start).astype(float),
    )
    found = current_delay(c, sc, sub.x, sub.freq, sub.t)
    tau, s_tau = found.delay_s, found.delay_stderr_s
    c = c * np.exp(1j * w * tau)
    delay = np.concatenate([w * c.imag, -w * c.real])
    parasitic = np.concatenate([np.ones(keep.size), np.zeros(keep.size)])
    motional = _motional_per_displacement(actuator, sub) * sub.x  # Φ_DC·C′·h, from X
    drive = np.concatenate([motional.real, motional.imag])
    dropped = (
        ""
        if resolved.all()
        else (
            f"{int((~resolved).sum())} of {resolved.size} points not resolved (|I| < "
            f"{RESOLVED:g} σ), left out"
        )
    )
    text = (
        f"{model}; the current's delay behind the HV monitor {tau * 1e6:.4g} ± "
        f"{s_tau * 1e6:.2g} µs (estimated from the sweep, taken out)"
    )
    return DataSet(
        "capacitance",
        name,
        _twice(sub.t),
        _twice(sub.phi),
        _twice(sub.dc),
        np.concatenate([c.real, c.imag]),
        _twice(sc),
        _twice(sub.amp / L1_m),
        systematic=CURRENT_SCALE_SYSTEMATIC,
        relative=True,
        noise_scale=True,
        freq_Hz=_twice(sub.freq),
        commons=(
            Common("parasitic capacitance", PARASITIC_SIGMA_F, parasitic),
            Common("current delay", max(DELAY_PRIOR_FACTOR * s_tau, 1e-9), delay),
            Common("drive AC scale", DRIVE_AC_SCALE, drive),
            Common("drive AC slope", DRIVE_AC_SLOPE, _tilt(sub.freq, motional)),
        ),
        model=text,
    ), dropped


def _tilt(freq: np.ndarray, x: np.ndarray) -> np.ndarray:
    """∂/∂s of x·(1 + s·ln(f/f_mid)), parts stacked: the shape of a gain slope."""
    t = x * np.log(freq / np.sqrt(freq.min() * freq.max()))
    return np.concatenate([t.real, t.imag])


def _twice(a: np.ndarray) -> np.ndarray:
    return np.concatenate([a, a])
