"""The orbit check: a resonance peak from time-integrated periodic orbits (a flat top's oracle).

Harmonic balance's stable solutions on the peak's branch, at the peak ± 0.15 Hz (walked
there in 0.01 Hz steps from the stable node nearest the peak), are each integrated by
scipy (DOP853, rtol 1e-12) for `ORBIT_PERIODS` drive periods from their own state at drive
phase 0, the dashpot frozen as harmonic balance has it. A periodic orbit of the equation
of motion holds (its drift is far below the amplitude differences), and the integrated
amplitudes peak where the equation of motion's own branch peaks: the oracle is the vertex
of the parabola through the largest integrated amplitude and its two neighbours.

Harmonic balance only supplies the starting states; the amplitudes are the integration's.
Unlike a stepped sweep (each step settled from its neighbour's state to 1e-3 or 1e-6),
nothing here waits for a transient, so a flat top, where neighbouring amplitudes differ by
less than a stepped sweep's settling, is resolved. A peak at a fold (the branch's end) has
no vertex; `OrbitVertex.vertex_hz` is None there and `note` says why.
(Moved here from benchmarks/models_hb_grid.py, where it was measured first:
docs/investigations/2026-12-24-harmonic-balance-grid.md, "The orbit check of the peak".)
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp

from labrig.models.errors import ModelError
from labrig.models.harmonic_balance import HarmonicBalance, HBPeak, HBSettings, _Failed, find_peak
from labrig.models.protocol import ActuatorModel

#: Frequencies of the orbit check, as offsets from harmonic balance's peak (Hz).
ORBIT_OFFSETS_HZ = (-0.15, -0.1, -0.05, 0.0, 0.05, 0.1, 0.15)
#: Drive periods each orbit is integrated for; its amplitude is read over the last one,
#: and its drift against the period half-way.
ORBIT_PERIODS = 80
#: Orbits start from the curve solved to the curve's own tolerance, not the peak search's
#: 1e-3: an oracle's starting state must be a periodic orbit to integration accuracy.
ORBIT_RESIDUAL_TOL = 1e-6


@dataclass(frozen=True)
class OrbitVertex:
    """The integrated orbits' vertex (None where there is none; `note` says why)."""

    vertex_hz: float | None
    note: str
    orbits: int  # orbits integrated
    max_stretch: float  # the largest stretch of the integrated orbits (nan: none)


def settled_amplitude(model: ActuatorModel, dc_V: float, ac_V: float, damping: float,
                      freq_hz: float, lam0: float, rate0: float, zeta: float,
                      omega_n: float) -> tuple[float, float, float]:
    """(½(max − min) of λ over the last period, its relative change since the middle one,
    the largest λ) of the equation of motion integrated by scipy from (λ, λ̇) at drive
    phase 0, the dashpot frozen at ζ."""
    w = 2.0 * math.pi * freq_hz
    period = 2.0 * math.pi / w

    def rhs(t: float, y: np.ndarray) -> list[float]:
        phi = dc_V + ac_V * math.sin(w * t)
        return [y[1], -float(model.accel(y[0], phi, zeta)) - 2.0 * damping * omega_n * y[1]]

    sol = solve_ivp(rhs, (0.0, ORBIT_PERIODS * period), [lam0, rate0], method="DOP853",
                    rtol=1e-12, atol=1e-13, dense_output=True, max_step=period / 32)
    if sol.status != 0:
        raise ModelError(f"orbit check: the integration at {freq_hz:.4f} Hz failed "
                         f"({sol.message})")

    def wave(k: int) -> np.ndarray:
        return sol.sol(np.linspace((k - 1) * period, k * period, 20001))[0]

    last = wave(ORBIT_PERIODS)
    end = 0.5 * (_parabola_extremum(last, True) - _parabola_extremum(last, False))
    middle = wave(ORBIT_PERIODS // 2)
    mid = 0.5 * (_parabola_extremum(middle, True) - _parabola_extremum(middle, False))
    return end, (end - mid) / end, float(last.max())


def _parabola_extremum(wave: np.ndarray, maximum: bool) -> float:
    i = int(np.argmax(wave) if maximum else np.argmin(wave))
    a, b, c = wave[i - 1], wave[i], wave[(i + 1) % len(wave)]
    d = a - 2.0 * b + c
    return float(b - (a - c) ** 2 / (8.0 * d)) if d != 0 else float(b)


def orbit_vertex(model: ActuatorModel, dc_V: float, ac_V: float, damping: float,
                 peak: HBPeak) -> OrbitVertex:
    """The vertex of the integrated amplitudes of harmonic balance's orbits around `peak`
    (its peak at the same cell and damping)."""
    folds = peak.curve.folds_hz  # a node at a fold would start Newton on either branch
    try:
        tight = find_peak(model, dc_V, ac_V, damping,
                          HBSettings(peak_residual_tol=ORBIT_RESIDUAL_TOL))
    except ModelError as exc:
        return OrbitVertex(None, "no curve at the curve's tolerance to take orbits from: "
                           f"{str(exc)[:160]}", 0, math.nan)
    nodes = [p for p in tight.curve.points if p.stable and p.amplitude > 0.9 * peak.amplitude
             and all(abs(p.freq_hz - f) > 0.02 for f in folds)]
    if not nodes:
        return OrbitVertex(None, "no stable node on the peak's branch away from a fold", 0,
                           math.nan)
    node = min(nodes, key=lambda p: abs(p.freq_hz - peak.freq_hz))
    hb = HarmonicBalance(model, dc_V, ac_V, damping, harmonics=node.harmonics)
    to_om = 2.0 * math.pi / hb.omega_n
    rows: list[tuple[float, float, float, float, float]] = []  # f, HB amp, integrated, drift, top
    for side in (-1.0, 1.0):
        x, f = hb.fit(node.coefficients), node.freq_hz
        for off in sorted((o for o in ORBIT_OFFSETS_HZ if o * side >= 0), key=abs):
            target = peak.freq_hz + off
            steps = max(1, math.ceil(abs(target - f) / 0.01))
            try:
                for k in range(1, steps + 1):
                    x = hb.solve_at((f + (target - f) * k / steps) * to_om, x)
            except _Failed:  # the branch ends (a fold) before this frequency
                break
            f = target
            point = hb.point(np.concatenate([x, [target * to_om]]))
            if not point.stable:
                break
            if side > 0 and off == 0.0 and any(r[0] == target for r in rows):
                continue  # the peak itself was measured on the way down
            lam0, rate0 = point.state_at_phase_zero()
            amp, drift, top = settled_amplitude(model, dc_V, ac_V, damping, target, lam0, rate0,
                                                hb.zeta, hb.omega_n)
            rows.append((target, point.amplitude, amp, drift, top))
    rows.sort()
    top = max((r[4] for r in rows), default=math.nan)
    if len(rows) < 3:
        return OrbitVertex(None, f"{len(rows)} stable orbits within ±0.15 Hz of the peak (the "
                           "branch ends at a fold)", len(rows), top)
    freqs = np.array([r[0] for r in rows])
    amps = np.array([r[2] for r in rows])
    worst_rel = max(abs(r[1] - r[2]) / r[2] for r in rows)
    worst_drift = max(abs(r[3]) for r in rows)
    j = int(np.argmax(amps))
    detail = (f"{len(rows)} orbits {freqs[0]:.3f}–{freqs[-1]:.3f} Hz, |HB − integrated| ≤ "
              f"{worst_rel:.1e} of the amplitude, drift ≤ {worst_drift:.1e}")
    if not 0 < j < len(rows) - 1:
        return OrbitVertex(None, "largest integrated amplitude at the end of the checked range "
                           f"({freqs[j]:.3f} Hz; a peak at a fold); {detail}", len(rows), top)
    c = np.polyfit(freqs[j - 1 : j + 2] - freqs[j], amps[j - 1 : j + 2], 2)
    return OrbitVertex(float(freqs[j] - c[1] / (2.0 * c[0])), detail, len(rows), top)
