"""What measurement would determine what the data do not: the Fisher information of a
candidate measurement, simulated with the fitted film, added to the data's own.

Each candidate is a short list of data sets on a voltage history, with the standard errors
the bench achieves (a tracked f_r to 0.03 Hz per 2 s, the laser's mean to 1.3 µm, a
sweep's Q to 2 %); its Jacobian at the fitted film is stacked under the data's, and a
parameter not identified so far is reported with the cheapest candidate that identifies
it. Candidates run from short to long, so the first that works is the one to do.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from labrig.identify.datasets import HISTORY_S, DataSet, History, SessionData
from labrig.identify.fit import FitResult, jacobian
from labrig.identify.identifiability import fisher
from labrig.identify.parameters import Scaling
from labrig.identify.residuals import Residuals
from labrig.models import ActuatorParams

RAMP_V_PER_S = 2000.0
F_SIGMA_HZ = 0.03
STRETCH_SIGMA_M = 1.3e-6
Q_REL_SIGMA = 0.02


@dataclass(frozen=True)
class Candidate:
    text: str
    session: SessionData


def _tracking(levels: list[float], hold_s: float, text: str, film: ActuatorParams) -> Candidate:
    t, v, now, level = [], [], 0.0, 0.0
    points_t, points_v = [], []
    for target in levels:
        ramp = abs(target - level) / RAMP_V_PER_S
        for k in range(max(1, round(ramp / HISTORY_S))):
            now += HISTORY_S
            t.append(now)
            v.append(level + (target - level) * (k + 1) / max(1, round(ramp / HISTORY_S)))
        level = target
        for _ in range(round(hold_s / HISTORY_S)):
            now += HISTORY_S
            t.append(now)
            v.append(level)
        points_t.extend(np.arange(now - hold_s + 1.0, now, 2.0))
        points_v.extend([level] * len(np.arange(now - hold_s + 1.0, now, 2.0)))
    history = History(np.asarray(t), np.asarray(v), None)
    pt, pv = np.asarray(points_t), np.asarray(points_v)
    zeros = np.zeros(pt.size)
    sets = (
        DataSet("f_track", "candidate", pt, pv, pv, zeros, np.full(pt.size, F_SIGMA_HZ), zeros),
        DataSet("stretch", "candidate", pt, pv, pv, zeros, np.full(pt.size, STRETCH_SIGMA_M),
                zeros, ref_time_s=0.0),
    )
    return Candidate(text, SessionData(Path("candidate"), "tracking", film, history, sets))


def _sweep(dc_V: float, q: float, film: ActuatorParams) -> Candidate:
    ramp = dc_V / RAMP_V_PER_S
    t = np.arange(HISTORY_S, ramp + 30.0, HISTORY_S)
    v = np.minimum(t / ramp, 1.0) * dc_V
    one = np.array([ramp + 15.0])
    volts = np.array([dc_V])
    sets = (
        DataSet("f_sweep", "candidate", one, volts, volts, np.zeros(1), np.array([F_SIGMA_HZ])),
        DataSet("q", "candidate", one, volts, volts, np.zeros(1), np.array([Q_REL_SIGMA * q])),
    )
    return Candidate(
        f"a sweep across the resonance at {dc_V:g} V (its f_r and Q)",
        SessionData(Path("candidate"), "sweep", film, History(t, v, None), sets),
    )


def candidates(top_V: float, q: float, film: ActuatorParams) -> list[Candidate]:
    top = float(top_V)
    levels = [500.0 + k * (top - 500.0) / 4 for k in range(5)]
    return [
        _sweep(round(0.6 * top, -2), q, film),
        _tracking([top], 120.0, f"a tracking step to {top:g} V held 120 s", film),
        _tracking(levels, 60.0, "tracking steps at " + ", ".join(f"{x:g}" for x in levels)
                  + " V, each held 60 s", film),
        _tracking([top], 600.0, f"a tracking step to {top:g} V held 600 s", film),
    ]


def suggestions(result: FitResult, sessions: list[SessionData]) -> dict[str, str]:
    """For each free parameter not identified: the measurement that would identify it
    ('' where none of the candidates does)."""
    missing = [n for n in result.free if not result.identified(n)]
    if not missing:
        return {}
    data = Residuals(sessions, result.noise_scales, result.noise_rhos,
                     result.noise_amps)
    scaling = Scaling(result.free, result.film)
    betas = result.betas if result.betas is not None else np.zeros(data.n_nuisance)
    data_jac, _ = jacobian(scaling, data, betas)
    top = max((float(np.max(d.dc_V)) for s in sessions for d in s.datasets if len(d)), default=0)
    top = max(round(top, -2), 1000.0)
    q = 1.0 / (2.0 * result.film.damping_ratio)
    names = result.free + data.nuisance_names()
    out = {n: "" for n in missing}
    for cand in candidates(top, q, result.film.params):
        extra, _ = jacobian(scaling, Residuals([cand.session]), np.zeros(0))
        extra = np.hstack([extra, np.zeros((extra.shape[0], data.n_nuisance))])
        info = fisher(names, np.vstack([data_jac, extra]), scale=max(1.0, result.chi2_red),
                      nuisance=data.n_nuisance)
        for n in missing:
            if not out[n] and info.identified(n):
                out[n] = cand.text
    return out
