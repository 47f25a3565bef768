"""The sweep fit's prior on its creep term, from the film's creep model.

A single pass across the resonance measures each frequency at one time, so a drift of the
resonance in time and a change of the response's shape with frequency are the same thing
to the data: the creep term's three parameters (drift, its curvature, the compliance's
drift) become a lineshape term, and the F-test took them on noise in 16 of 189 of the
coverage's single-pass sweeps, at drifts 18-78 times the plant's (docs/decisions/0061). What the
film can do is known: the creep model (`models.creep`) predicts the resonance and the
static compliance at every time after the DC was applied. The prior centres each
parameter there, with a σ of the prediction's own size plus the parameter's typical scale
(the believed film's creep is known to a factor of two, and a drift the model does not
predict is still allowed at the scale's size); a sweep that revisits the resonance
measures the drift to ±0.001 Hz/s, well inside that width, so the prior leaves it alone.
"""

from __future__ import annotations

import numpy as np

from labrig.measure.fit import CreepPrior
from labrig.models import ActuatorModel, ModelError
from labrig.models.creep import zeta_after
from labrig.models.resonance import small_signal
from labrig.models.statics import equilibrium

#: the prior's σ: this many times the predicted value, plus the parameter's scale
PRIOR_RELATIVE = 1.0
#: the parameters' scales (units as `CreepPrior`'s): a drift the model does not predict
PRIOR_FLOOR = {"drift": 1e-2, "drift-curvature": 1e-3, "compliance-drift": 1e-4}
#: the DC step (V) of the compliance's finite difference
_DV = 1.0
_TIMES = 7


def creep_prior(
    model: ActuatorModel, dc_V: float, span_s: tuple[float, float]
) -> CreepPrior | None:
    """The prior on the creep term of a sweep at `dc_V` over `span_s` (seconds after the
    DC was applied to a film relaxed at its pre-stretch: a session's DAQ time, as the
    offline prediction has it); None where the model has no equilibrium or creep there."""
    t0, t1 = float(span_s[0]), float(span_s[1])
    if not (0.0 <= t0 < t1 and np.isfinite(t1)):
        return None
    times = np.linspace(t0, t1, _TIMES)
    middle = 0.5 * (t0 + t1)
    try:
        zetas = zeta_after(model, dc_V, times)
        freq = np.array([small_signal(model, dc_V, zeta=float(z)).frequency_hz for z in zetas])
        compliance = np.array(
            [
                equilibrium(model, dc_V + _DV, zeta=float(z)).stretch
                - equilibrium(model, dc_V - _DV, zeta=float(z)).stretch
                for z in zetas
            ]
        )
    except ModelError:
        return None
    if not (np.all(np.isfinite(freq)) and np.all(compliance > 0)):
        return None
    half_curvature, drift, _ = np.polyfit(times - middle, freq, 2)
    compliance_drift = np.polyfit(times - middle, np.log(compliance), 1)[0]
    means = {
        "drift": float(drift),
        "drift-curvature": float(2.0 * half_curvature),
        "compliance-drift": float(compliance_drift),
    }

    def sigma(name: str) -> float:
        return PRIOR_RELATIVE * abs(means[name]) + PRIOR_FLOOR[name]

    return CreepPrior(
        drift_Hz_per_s=means["drift"],
        drift_stderr_Hz_per_s=sigma("drift"),
        curvature_Hz_per_s2=means["drift-curvature"],
        curvature_stderr_Hz_per_s2=sigma("drift-curvature"),
        compliance_drift_per_s=means["compliance-drift"],
        compliance_drift_stderr_per_s=sigma("compliance-drift"),
    )
