"""What the model says, for the views: the live-overlay resonance, response curves, Fig. 3.

The live overlay needs an answer within the GUI's frame (the "live-overlay" scene of
`models.scenes`: under 1 ms, within 1 Hz). `overlay_method` asks the scene choice, fed by
the measured method table shipped beside the actuator file (`labrig.measure.method_choice`); for
the paper's actuator that is small-signal on the full model (≈ 0.1 ms, −0.18 Hz). Every
label shows the method by name.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from labrig.measure.method_choice import scene_method
from labrig.models import ActuatorModel, ModelError, equilibrium, small_signal
from labrig.models.linear_response import displacement_per_volt
from labrig.models.methods import OperatingPoint, resonance

#: The scene this overlay serves (models.scenes.SCENES).
OVERLAY_SCENE = "live-overlay"


def overlay_method(model: ActuatorModel, op: OperatingPoint) -> str:
    """The live-overlay scene's method for `model` at `op` (labrig.measure.method_choice)."""
    return scene_method(OVERLAY_SCENE, model, op)[0]


@dataclass(frozen=True)
class OverlayLine:
    """The model's resonance at one DC voltage, by the named method."""

    dc_V: float
    method: str
    frequency_Hz: float | None  # None: the model has no answer there
    reason: str = ""

    @property
    def label(self) -> str:
        if self.frequency_Hz is None:
            return f"model ({self.method}) at {self.dc_V:.0f} V DC: no answer ({self.reason})"
        return f"model f_r ({self.method}) at {self.dc_V:.0f} V DC: {self.frequency_Hz:.2f} Hz"


def overlay_resonance(model: ActuatorModel, dc_V: float, ac_V: float = 0.0) -> OverlayLine:
    """The live-overlay resonance at this DC voltage (cached per volt and model)."""
    return _cached_line(model, round(float(dc_V), 1), round(float(ac_V), 1))


@lru_cache(maxsize=512)
def _cached_line(model: ActuatorModel, dc_V: float, ac_V: float) -> OverlayLine:
    op = OperatingPoint(dc_V=dc_V, ac_V=ac_V)
    method = overlay_method(model, op)
    try:
        res = resonance(method, model, op)
    except ModelError as exc:
        return OverlayLine(dc_V, method, None, str(exc))
    if not math.isfinite(res.frequency_hz):
        return OverlayLine(dc_V, method, None, "not finite")
    return OverlayLine(dc_V, method, float(res.frequency_hz))


def response_amplitude_m(
    model: ActuatorModel, dc_V: float, ac_V: float, freq_Hz: np.ndarray, damping: float
) -> np.ndarray:
    """|x(f)| in metres for a drive of `ac_V` at each frequency (small-signal response);
    NaN where the model has no equilibrium."""
    try:
        h = displacement_per_volt(model, dc_V, freq_Hz, damping)
    except ModelError:
        return np.full(np.shape(freq_Hz), np.nan)
    return np.abs(h) * ac_V


def response_complex(
    model: ActuatorModel,
    dc_V: float,
    freq_Hz: np.ndarray,
    damping: float,
    zeta: float | None = None,
) -> np.ndarray:
    """Complex displacement per volt (m/V) at each frequency, about the equilibrium with
    the dashpot at `zeta` (None: relaxed); NaN without equilibrium.

    `models.linear_response.displacement_per_volt` is this at the relaxed dashpot; the
    window needs it at the film's present creep state, which that function does not take.
    """
    if zeta is None:
        try:
            return np.asarray(displacement_per_volt(model, dc_V, freq_Hz, damping), complex)
        except ModelError:
            return np.full(np.shape(freq_Hz), np.nan + 0j)
    try:
        eq = equilibrium(model, dc_V, zeta)
    except ModelError:
        return np.full(np.shape(freq_Hz), np.nan + 0j)
    h = max(1.0, 1e-6 * abs(dc_V))
    dg_dphi = (
        model.accel(eq.stretch, dc_V + h, zeta) - model.accel(eq.stretch, dc_V - h, zeta)
    ) / (2 * h)
    wn2 = eq.stiffness_per_s2
    omega = 2.0 * math.pi * np.asarray(freq_Hz, dtype=float)
    return -model.params.L1_m * dg_dphi / (wn2 - omega**2 + 2j * damping * math.sqrt(wn2) * omega)


@dataclass(frozen=True)
class ModelValue:
    """The one model resonance the window shows (readout, spectrum header, Fig. 3): its
    method, and the film's creep state it is for."""

    dc_V: float
    method: str
    frequency_Hz: float | None
    creep: str  # the film state in words (FilmState.text)
    zeta: float
    reason: str = ""

    @property
    def label(self) -> str:
        if self.frequency_Hz is None:
            return f"model ({self.method}) at {self.dc_V:.0f} V DC: no answer ({self.reason})"
        return (
            f"model f_r {self.frequency_Hz:.2f} Hz ({self.method}) at {self.dc_V:.0f} V DC; "
            f"{self.creep}"
        )


def model_value(
    model: ActuatorModel, dc_V: float, zeta: float, creep: str, ac_V: float = 0.0
) -> ModelValue:
    """The live-overlay method's resonance at `dc_V` with the dashpot at `zeta`.

    Small-signal takes ζ directly; another method is shifted by what the creep shifts the
    small-signal frequency (as the session analysis does for its peak)."""
    line = overlay_resonance(model, dc_V, ac_V)
    dc = round(float(dc_V), 1)
    crept = _crept(model, dc, round(float(zeta), 5))
    relaxed = _crept(model, dc, None)
    if line.frequency_Hz is None or crept is None or relaxed is None:
        return ModelValue(dc_V, line.method, None, creep, zeta, line.reason or "no equilibrium")
    if line.method == "small-signal":
        return ModelValue(dc_V, "small-signal + film history", crept, creep, zeta)
    shifted = line.frequency_Hz + (crept - relaxed)
    return ModelValue(dc_V, f"{line.method} + creep shift", shifted, creep, zeta)


@lru_cache(maxsize=4096)
def _crept(model: ActuatorModel, dc_V: float, zeta: float | None) -> float | None:
    """Small-signal f_r with the dashpot at ζ (None: relaxed); None without equilibrium."""
    try:
        return float(small_signal(model, dc_V, zeta=zeta).frequency_hz)
    except ModelError:
        return None


@dataclass(frozen=True)
class DriftCurves:
    """The model's resonance and stiffness against DC voltage (the paper's Fig. 3)."""

    dc_V: np.ndarray
    resonance_Hz: np.ndarray
    stiffness_N_per_m: np.ndarray  # k_end = (ρΩ/3)·ω², the free end
    stiffness_paper_N_per_m: np.ndarray  # m·ω², the paper's convention (3-17)
    method: str


def drift_curves(
    model: ActuatorModel, max_dc_V: float, n: int = 81, zeta: float | None = None
) -> DriftCurves:
    """Small-signal f_r(Φ_DC) and k(Φ_DC) from 0 to `max_dc_V` (NaN where no equilibrium),
    with the dashpot held at `zeta` (None: relaxed, ζ = λ1p)."""
    dc = np.linspace(0.0, max_dc_V, n)
    f = np.full(n, np.nan)
    k = np.full(n, np.nan)
    kp = np.full(n, np.nan)
    for i, v in enumerate(dc):
        try:
            r = small_signal(model, float(v), zeta=zeta)
        except ModelError:
            continue
        f[i], k[i], kp[i] = r.frequency_hz, r.stiffness_N_per_m, r.stiffness_paper_N_per_m
    return DriftCurves(dc, f, k, kp, "small-signal")
