"""The film's prediction of a sweep's response curve and capacitance: the linear response.

About the equilibrium λ_eq at the effective static voltage √(Φ_DC² + Φ_AC²/2) and the
dashpot state of the point's time (the creep model along the session's history,
`labrig.identify.history`), the stretch per volt of AC at ω is

    h(ω) = −(∂g/∂Φ at Φ_DC) / (ω_n² − ω² + 2i ζ_d ω₀ ω),   ω₀² = ∂g/∂λ,

(models.linear_response, with the creep), where ω_n = ω₀ (`MODEL_LINEAR`), or the
backbone's natural frequency at the point's measured stretch amplitude (`MODEL_QUASI`:
the vibration hardens the film, Lindstedt's ω(a) as for the tracked f_r). The dashpot
(τ ≈ 50 s) does not follow a vibration of some hundred hertz, so ζ is held.

The curve is L1·h (metres per volt). The film's capacitance is C = ε·films·L1·L2·(λ1λ2)²/L3
(stretched area over stretched thickness, the films in parallel), and the charge
Q = C(λ)·V has at the drive frequency Q_f = (C + Φ_DC·C′(λ)·h)·V_f, so the current
monitor's C̃ = I_f/(iωV_f) = C + Φ_DC·(2C/λ)·h (C′ = 2C/λ for C ∝ λ²).
"""

from __future__ import annotations

import math

import numpy as np

from labrig.identify.datasets import DataSet
from labrig.identify.history import FilmAlongHistory
from labrig.identify.parameters import Film
from labrig.models import ActuatorParams

MODEL_LINEAR = "small-signal linear response along the voltage history"
MODEL_QUASI = (
    "linear response about the backbone at each point's measured amplitude, "
    "along the voltage history"
)
_DPHI_V = 1.0  # step of the central difference in Φ (g is quadratic in Φ: exact)


def film_capacitance_F(params: ActuatorParams, stretch: np.ndarray) -> np.ndarray:
    """ε·films·L1·L2·(λ1·λ2p)²/L3: the films' capacitance at axial stretch λ1."""
    lam12 = np.asarray(stretch, dtype=float) * params.lambda2_pre
    return (
        params.permittivity_F_per_m
        * params.films
        * params.L1_m
        * params.L2_m
        * lam12**2
        / params.L3_m
    )


def stretch_per_volt(
    film: Film,
    along: FilmAlongHistory,
    t_s: np.ndarray,
    phi_V: np.ndarray,
    dc_V: np.ndarray,
    freq_Hz: np.ndarray,
    amplitude: np.ndarray | None,
) -> np.ndarray:
    """h(ω) per point (complex, 1/V); `amplitude` (stretch) given: about the backbone."""
    h, _ = _response(film, along, t_s, phi_V, dc_V, freq_Hz, amplitude)
    return h


def _response(
    film: Film,
    along: FilmAlongHistory,
    t_s: np.ndarray,
    phi_V: np.ndarray,
    dc_V: np.ndarray,
    freq_Hz: np.ndarray,
    amplitude: np.ndarray | None,
) -> tuple[np.ndarray, np.ndarray]:
    """(h per point, λ_eq per point)."""
    ex = along.expansion(t_s, phi_V)
    zeta = along.zeta_at(np.asarray(t_s, dtype=float))
    m = along.model
    lam = ex.stretch
    dg = (
        np.asarray(m.accel(lam, dc_V + _DPHI_V, zeta), float)
        - np.asarray(m.accel(lam, dc_V - _DPHI_V, zeta), float)
    ) / (2 * _DPHI_V)
    w0 = np.sqrt(ex.g1)
    wn = w0 if amplitude is None else 2 * math.pi * ex.backbone_Hz(amplitude)
    w = 2 * math.pi * np.asarray(freq_Hz, dtype=float)
    h = -dg / (wn**2 - w**2 + 2j * film.damping_ratio * w0 * w)
    return h, lam


def _half(d: DataSet) -> tuple[np.ndarray, ...]:
    n = len(d) // 2
    amp = d.amplitude[:n] if d.model.startswith(MODEL_QUASI) else None
    return d.time_s[:n], d.phi_rms_V[:n], d.dc_V[:n], d.freq_Hz[:n], amp  # type: ignore[return-value]


def predict_curve(film: Film, along: FilmAlongHistory, d: DataSet) -> np.ndarray:
    """The displacement per volt, in-phase parts then quadrature parts (m/V)."""
    h, _ = _response(film, along, *_half(d))
    x = film.params.L1_m * h
    return np.concatenate([x.real, x.imag])


def predict_capacitance(film: Film, along: FilmAlongHistory, d: DataSet) -> np.ndarray:
    """C̃ = C + Φ_DC·C′·h, in-phase parts then quadrature parts (F); the cable's
    capacitance is the set's nuisance, not here."""
    t, phi, dc, f, amp = _half(d)
    h, lam = _response(film, along, t, phi, dc, f, amp)
    c = film_capacitance_F(film.params, lam)
    total = c + dc * (2 * c / lam) * h
    return np.concatenate([total.real, total.imag])
