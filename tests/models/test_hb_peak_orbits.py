"""Harmonic balance's peak at a flat, folded top, held to time integration of its orbits.

At 15 kV + 500 V AC (a cell of the stability grid; softening, the peak 0.2 Hz above the
fold where the large branch ends) the branch-following sweep put the peak 0.089 Hz above
harmonic balance's, with a third of its steps unsettled at its 1e-3 criterion. Here the
oracle is scipy alone: DOP853 on the equation of motion (dashpot frozen, as harmonic
balance has it) from harmonic balance's own state on the stable branch at three
frequencies. Each orbit holds, so it is a periodic solution of the equation of motion, and
the integrated amplitudes, not harmonic balance's, place the peak.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from labrig.models.harmonic_balance import HarmonicBalance, HBSettings, find_peak

DC_V, AC_V, ZETA_D = 15000.0, 500.0, 0.02
SPACING_HZ = 0.05
PERIODS = 40


def _integrated(hb: HarmonicBalance, freq_hz: float, lam0: float, rate0: float
                ) -> tuple[float, float]:
    """(½(max − min) of λ over the last period, over the period half-way)."""
    w = 2.0 * math.pi * freq_hz
    period = 2.0 * math.pi / w

    def rhs(t: float, y: np.ndarray) -> list[float]:
        phi = DC_V + AC_V * math.sin(w * t)
        return [y[1], -float(hb.model.accel(y[0], phi, hb.zeta))
                - 2.0 * ZETA_D * hb.omega_n * y[1]]

    sol = solve_ivp(rhs, (0.0, PERIODS * period), [lam0, rate0], method="DOP853", rtol=1e-12,
                    atol=1e-13, dense_output=True, max_step=period / 32)

    def amplitude(k: int) -> float:
        lam = sol.sol(np.linspace((k - 1) * period, k * period, 20001))[0]
        return 0.5 * (lam.max() - lam.min())

    return amplitude(PERIODS), amplitude(PERIODS // 2)


def test_flat_top_peak_is_where_the_integrated_orbits_peak(full) -> None:
    peak = find_peak(full, DC_V, AC_V, ZETA_D)
    # the orbits come from a curve solved to the curve's tolerance (1e-6), not the peak
    # search's looser one: an orbit must hold to 1e-9 under integration to be an oracle
    tight = find_peak(full, DC_V, AC_V, ZETA_D, HBSettings(peak_residual_tol=1e-6))
    node = min((p for p in tight.curve.points if p.stable and p.amplitude > 0.9 * peak.amplitude),
               key=lambda p: abs(p.freq_hz - peak.freq_hz))
    hb = HarmonicBalance(full, DC_V, AC_V, ZETA_D, harmonics=node.harmonics)
    to_om = 2.0 * math.pi / hb.omega_n
    x, f = hb.fit(node.coefficients), node.freq_hz
    measured = {}
    # along the branch from the node, nearest first, in 0.01 Hz steps of plain Newton
    targets = [peak.freq_hz + d * SPACING_HZ for d in (-1, 0, 1)]
    for target in sorted(targets, key=lambda t: abs(t - node.freq_hz)):
        steps = max(1, math.ceil(abs(target - f) / 0.01))
        for k in range(1, steps + 1):
            x = hb.solve_at((f + (target - f) * k / steps) * to_om, x)
        f = target
        point = hb.point(np.concatenate([x, [target * to_om]]))
        assert point.stable
        end, middle = _integrated(hb, target, *point.state_at_phase_zero())
        assert end == pytest.approx(middle, rel=1e-9)  # the orbit holds: periodic
        assert point.amplitude == pytest.approx(end, rel=1e-7)
        measured[target] = end
    f3 = np.array(sorted(measured))
    a3 = np.array([measured[t] for t in f3])
    assert a3[1] > a3[0] and a3[1] > a3[2]  # the integrated amplitudes peak in the middle
    c = np.polyfit(f3 - f3[1], a3, 2)
    vertex = f3[1] - c[1] / (2.0 * c[0])
    assert peak.freq_hz == pytest.approx(vertex, abs=0.01)
