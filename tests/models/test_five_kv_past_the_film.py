"""5 kV + 1.6 kV (full model, ζ_d = 0.02): the map says `not-physical`, held to an
independent integration.

The shipped map (configs/actuators/li2021-methods.csv) classifies the cell from the branch
sweep (`models.hysteresis.branch_peak`, stopped at the film's stretch limit): its up sweep's
orbit reaches the limit at 548.78 Hz, so the film tears before the branch's top (a stepped
sweep that does not stop there answers 629.8 Hz, the fold where that branch ends). The
oracle here uses none of the sweep machinery (`frequency_sweep`, `dynamics`,
`hysteresis`): the equilibrium by scipy's brentq on the model's force, the ODE
λ̈ = −g(λ, Φ(t)) − 2ζ_d ω_n λ̇ (dashpot frozen at its default, as the branch sweep has it)
stepped up from rest by scipy's solve_ivp, each step from the last one's state and drive
phase, as a bench sweeps (docs/investigations/2026-12-25-five-kV-and-1-6-kV.md).
"""

from __future__ import annotations

import itertools
import math
import re

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from labrig.measure.method_choice import table_path
from labrig.models import FullModel
from labrig.models.statics import film_stretch_limit, orbit_limit_warnings
from labrig.reports.compare import read_rows

DC_V, AC_V, DAMPING = 5000.0, 1600.0, 0.02
#: The steps (× f_n) and the periods integrated at each: coarse and short, yet the branch
#: holds (a finer run, 0.01 f_n and 40 periods, crosses the limit inside the same bracket,
#: 546.4-551.2 Hz: between 546.37 and 548.78 Hz).
STEP, PERIODS = 0.02, 40
#: A step whose amplitude falls by more than this fraction is a jump off the branch.
JUMP_FRACTION = 0.15


def _equilibrium(model: FullModel, zeta: float) -> float:
    lo = model.params.lambda1_pre * 0.9
    hi = lo
    while model.accel(hi, DC_V, zeta) < 0 or hi == lo:
        hi += 0.05
    return brentq(lambda lam: model.accel(lam, DC_V, zeta), lo, hi, xtol=1e-14)


def _sweep_up_to_the_limit(
    model: FullModel, limit: float
) -> tuple[float, list[tuple[float, float, float]]]:
    """(f_n, then the frequency, amplitude and largest stretch of each step), from 0.9 f_n
    up to the first step whose orbit reaches `limit` (or 3 f_n)."""
    zeta = model.zeta_default
    lam0 = _equilibrium(model, zeta)
    omega_n = math.sqrt(float(model.daccel(lam0, DC_V, zeta)))
    f_n = omega_n / (2.0 * math.pi)
    rate = 2.0 * DAMPING * omega_n
    y, phase = np.array([lam0, 0.0]), 0.0
    steps: list[tuple[float, float, float]] = []
    k = 0
    while (f := (0.9 + STEP * k) * f_n) <= 3.0 * f_n:
        omega = 2.0 * math.pi * f

        def rhs(t: float, s: np.ndarray, omega: float = omega, phase: float = phase) -> list:
            drive = DC_V + AC_V * math.sin(omega * t + phase)
            return [s[1], -model.accel(s[0], drive, zeta) - rate * s[1]]

        end = PERIODS / f
        sol = solve_ivp(
            rhs,
            (0.0, end),
            y,
            method="DOP853",
            rtol=1e-6,
            atol=1e-8,
            t_eval=np.linspace(end - 2.0 / f, end, 257),
        )
        assert sol.success, sol.message
        lam = sol.y[0]
        steps.append((f, 0.5 * float(lam.max() - lam.min()), float(lam.max())))
        if steps[-1][2] >= limit:
            break
        y, phase = sol.y[:, -1], (phase + omega * end) % (2.0 * math.pi)
        k += 1
    return f_n, steps


def test_the_branch_a_bench_follows_up_tears_the_film_before_its_top(full) -> None:
    shipped = [
        r
        for r in read_rows(table_path(full.params))
        if r.reference_kind and (r.dc_V, r.ac_V, r.damping) == (DC_V, AC_V, DAMPING)
    ]
    assert shipped, "the shipped map has the cell"
    told = [r for r in shipped if r.reason.startswith("the reference: not physical")]
    assert told and all(r.reference_Hz is None for r in shipped)
    (where,) = {
        float(m.group(1))
        for r in told
        for m in [re.search(r"up sweep's orbit at ([0-9.]+) Hz reaches stretch", r.reason)]
        if m
    }

    limit = film_stretch_limit(full.params)
    f_n, steps = _sweep_up_to_the_limit(full, limit)
    f_cross, amp_cross, top_cross = steps[-1]
    assert top_cross >= limit, "the branch never reached the film's limit"
    # the step before was inside the film: the crossing is bracketed, not assumed
    assert steps[-2][2] < limit
    assert orbit_limit_warnings(full.params, top_cross)
    assert not orbit_limit_warnings(full.params, steps[-2][2])
    # on one branch all the way from rest: no jump down, and still climbing at the limit
    amps = [a for _, a, _ in steps]
    assert all(b >= (1.0 - JUMP_FRACTION) * a for a, b in itertools.pairwise(amps))
    assert amp_cross >= 0.995 * max(amps)
    assert amp_cross > 2.0 * amps[0]  # far up the branch, not the response from rest
    # where the map's branch sweep (steps of 0.01 f_n) says the film tears: within a step
    assert abs(f_cross - where) <= STEP * f_n, (f_cross, where)
