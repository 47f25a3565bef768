"""Viscoelastic creep under a held DC voltage: the dashpot state ζ(t) and the drifting resonance.

The dashpot's time scale (≈ 55 s) is five orders of magnitude slower than the vibration
(4 ms), so the creep is quasi-static: at every instant the actuator sits at the equilibrium
for the present ζ, and ζ̇ = dashpot_rate(λ_eq(ζ), ζ). Integrating that one ODE (scipy's
solve_ivp) gives ζ(t), hence the equilibrium and the small-signal resonance at any time
after the voltage was applied — the drift the bench measures.
"""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp

from labrig.models.errors import ModelError
from labrig.models.protocol import ActuatorModel
from labrig.models.resonance import Resonance, small_signal
from labrig.models.statics import equilibrium


def zeta_after(
    model: ActuatorModel, dc_V: float, t_s: float | np.ndarray, zeta0: float | None = None
) -> np.ndarray:
    """ζ at times `t_s` (s) after `dc_V` was applied to an actuator whose dashpot was at ζ0."""
    t = np.atleast_1d(np.asarray(t_s, dtype=float))
    if np.any(t < 0):
        raise ModelError("creep times must be >= 0 s")
    z0 = model.zeta_default if zeta0 is None else float(zeta0)
    t_end = float(t.max())
    if t_end == 0.0:
        return np.full(t.shape, z0)

    def rate(_t: float, y: np.ndarray) -> list[float]:
        lam = equilibrium(model, dc_V, zeta=float(y[0])).stretch
        return [float(model.dashpot_rate(lam, float(y[0])))]

    sol = solve_ivp(rate, (0.0, t_end), [z0], t_eval=np.sort(t), rtol=1e-8, atol=1e-10)
    if not sol.success:
        raise ModelError(f"creep integration failed: {sol.message}")
    out = np.empty(t.shape)
    out[np.argsort(t)] = sol.y[0]
    return out


def resonance_after(
    model: ActuatorModel, dc_V: float, t_s: float, zeta0: float | None = None
) -> Resonance:
    """Small-signal resonance `t_s` seconds after the DC voltage was applied."""
    zeta = float(zeta_after(model, dc_V, t_s, zeta0)[0])
    return small_signal(model, dc_V, zeta=zeta)
