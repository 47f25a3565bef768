"""The one small protocol every actuator model satisfies.

A model gives the normalised restoring acceleration g(λ, Φ, ζ) (s⁻²) of the equation of
motion λ̈ + g = 0 and its analytic λ-derivative; the statics, resonance and dynamics methods
take any model through this protocol, so the full model and the cubic are interchangeable.

Optional: `sine_batch_rhs(dc_V, ac_V, omega_rad_s, phase_rad, damping_rate)`, the whole
right-hand side of a batch under sine drives, which time integration calls where the
model's class defines it (`models.dynamics`, the full model's compiled loop). A wrapper that
hands attributes on to a wrapped model gets `accel` and `dashpot_rate` called instead.
Forcing quadratic in Φ (the Maxwell stress) makes harmonic balance's drive column exact.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol, runtime_checkable

import numpy as np

from labrig.models.errors import ModelError
from labrig.models.parameters import ActuatorParams

Float = float | np.ndarray
#: A compiled sine-batch kernel: (t, y, constants, Φ_DC, Φ_AC, ω (n), φ (n), damping) → dy/dt.
SineKernel = Callable[..., np.ndarray]


def bind_sine_kernel(kernel: SineKernel, constants: np.ndarray, model_name: str, dc_V: float,
                     ac_V: float, omega_rad_s: np.ndarray, phase_rad: np.ndarray | float,
                     damping_rate: float) -> Callable[[float, np.ndarray], np.ndarray]:
    """A model's `sine_batch_rhs` from its compiled kernel: rhs(t, y) with the drive bound.

    A scalar phase is given to every trajectory, as numpy would broadcast it; a compiled
    loop checks no lengths, so they are checked here."""
    omega = np.ascontiguousarray(np.ravel(omega_rad_s), dtype=float)
    try:
        phase = np.ascontiguousarray(np.broadcast_to(np.asarray(phase_rad, dtype=float),
                                                     omega.shape))
    except ValueError:
        raise ModelError(f"{model_name} model: {np.size(phase_rad)} drive phases for "
                         f"{omega.size} trajectories") from None
    dc, ac, rate = float(dc_V), float(ac_V), float(damping_rate)

    def rhs(t: float, y: np.ndarray) -> np.ndarray:
        return kernel(t, y, constants, dc, ac, omega, phase, rate)

    return rhs


@runtime_checkable
class ActuatorModel(Protocol):
    """What every method needs from a model."""

    #: "full" or "cubic": the label results carry.
    name: str
    params: ActuatorParams
    #: ζ used when the caller gives none (the relaxed dashpot at the pre-stretch).
    zeta_default: float

    def accel(self, lam: Float, phi_V: Float, zeta: Float | None = None) -> Float:
        """g(λ, Φ, ζ): restoring acceleration divided by the generalised mass, s⁻²."""
        ...

    def daccel(self, lam: Float, phi_V: Float, zeta: Float | None = None) -> Float:
        """∂g/∂λ (analytic), s⁻²."""
        ...

    def dashpot_rate(self, lam: Float, zeta: Float) -> Float:
        """dζ/dt of the viscous branch, s⁻¹ (zero for models without one)."""
        ...

    def stretch_domain(self, zeta: float | None = None) -> tuple[float, float]:
        """Open interval of λ where the model can be evaluated at all (for a given ζ)."""
        ...

    def valid_range(self) -> tuple[float, float]:
        """Interval of λ where the model is trusted; outside it results carry a warning."""
        ...


class ModelWrapper:
    """A model seen through another: what the wrapper's class does not define comes from
    the wrapped model (`__getattr__`).

    Time integration takes a model's compiled right-hand side only where the model's own
    class defines it, so a wrapper that changes a term (the frozen dashpot of
    models.hysteresis) is never bypassed by the wrapped model's faster path. The wrapper
    survives pickling (a sweep's process pool sends it): before unpickling has set
    `_model`, looking it up fails instead of recursing.
    """

    def __init__(self, model: ActuatorModel) -> None:
        self._model = model

    def __getattr__(self, name: str) -> object:
        if name == "_model":
            raise AttributeError(name)
        return getattr(self._model, name)

