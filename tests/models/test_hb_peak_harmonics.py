"""The peak search's harmonic count (decision 0063) held to oracles of its own.

Below the film's stretch limit (less a margin) the peak search fits its harmonic count to
the error estimate's RMS norm, near or beyond the limit to the max norm as before. What
decides between them is a bound on the waveform's largest stretch; what the RMS estimate
measures is the time-domain residual. Both are checked here against computations that do
not use the code under test: the residual by a brute-force cosine sum of the Fourier series
on a dense grid with the model's own acceleration, the largest stretch by scipy's DOP853
integration of the equation of motion over a period from the node's own state.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from labrig.models.harmonic_balance import (
    NODE_RMS_RATIO,
    RMS_BELOW_FRACTION,
    HarmonicBalance,
    HBPoint,
    find_peak,
)
from labrig.models.statics import film_stretch_limit

ZETA_D = 0.02


def _peak_node(full, dc_V: float, ac_V: float) -> tuple[HarmonicBalance, HBPoint, np.ndarray]:
    """find_peak's node at its peak, at the harmonic count the peak search gave it, as
    (the problem at that size, the point, its (X, Ω))."""
    peak = find_peak(full, dc_V, ac_V, ZETA_D)
    pts = peak.curve.points
    p = max(pts, key=lambda q: q.amplitude)
    hb = HarmonicBalance(full, dc_V, ac_V, ZETA_D, harmonics=p.harmonics)
    om = p.freq_hz * 2.0 * math.pi / hb.omega_n
    return hb, p, np.concatenate([hb.fit(p.coefficients), [om]])


def _dense(x: np.ndarray, m: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(τ, λ, dλ/dτ, d²λ/dτ²) at m phases by a direct sum of the cosines and sines."""
    tau = 2.0 * math.pi * np.arange(m) / m
    h = (x.size - 1) // 2
    k = np.arange(1, h + 1)[:, None]
    c, s = np.cos(k * tau), np.sin(k * tau)
    a, b = x[1::2][:, None], x[2::2][:, None]
    lam = x[0] + (a * c + b * s).sum(axis=0)
    d1 = (k * (b * c - a * s)).sum(axis=0)
    d2 = (-k * k * (a * c + b * s)).sum(axis=0)
    return tau, lam, d1, d2


def _integrated_max(hb: HarmonicBalance, freq_hz: float, x: np.ndarray, periods: int) -> float:
    """The largest λ over the last of `periods` periods of DOP853 (dashpot frozen at ζ0, as
    harmonic balance has it) from the state of the series x at its minimum (the smooth part
    of the period, where the truncation's error in the state is least): at its maxima,
    located by the integrator's events. Next to the fold the start's error decays slowly
    (measured at 5 kV + 1.2 kV: 8e-5 below the node after 3 periods, 2e-5 after 40, 1.6e-6
    after 80)."""
    w = 2.0 * math.pi * freq_hz
    period = 2.0 * math.pi / w
    tau, lam, d1, _ = _dense(x, 4096)
    j = int(np.argmin(lam))

    def rhs(t: float, y: np.ndarray) -> list[float]:
        phi = hb.dc_V + hb.ac_V * math.sin(w * t)
        return [y[1], -float(hb.model.accel(y[0], phi, hb.zeta)) - 2.0 * ZETA_D * hb.omega_n * y[1]]

    def turning(t: float, y: np.ndarray) -> float:  # dλ/dt = 0 from above: a maximum
        return float(y[1])

    turning.direction = -1.0  # type: ignore[attr-defined]
    t0 = float(tau[j]) / w
    end = t0 + periods * period
    sol = solve_ivp(
        rhs,
        (t0, end),
        [float(lam[j]), w * float(d1[j])],
        method="DOP853",
        rtol=1e-11,
        atol=1e-12,
        max_step=period / 512,
        events=turning,
    )
    last = sol.t_events[0] > end - period
    return float(sol.y_events[0][last, 0].max())


@pytest.fixture(scope="module")
def worst_cell(full):
    """5 kV + 1.2 kV, ζ_d 0.02: the map's cell that needs the most harmonics inside the film."""
    return _peak_node(full, 5000.0, 1200.0)


def test_rms_estimate_is_the_dense_residuals_rms(worst_cell) -> None:
    hb, _, y = worst_cell
    x, om = y[:-1], float(y[-1])
    rms, _ = hb.rms_estimate(x, om)
    m = 2 * hb.N  # the estimate's grid
    tau, lam, d1, d2 = _dense(x, m)
    phi = hb.dc_V + hb.ac_V * np.sin(tau)
    r = om * om * d2 + 2.0 * ZETA_D * om * d1 + hb.model.accel(lam, phi, hb.zeta) / hb.omega_n**2
    amp = 0.5 * (lam.max() - lam.min())
    assert rms == pytest.approx(math.sqrt(float(np.mean(r * r))) / amp, rel=1e-8)
    # the RMS is below the max norm that the count near the limit keeps following
    assert rms < hb.estimate(x, om)


def test_largest_stretch_bound_holds_against_integration(worst_cell, full) -> None:
    hb, p, y = worst_cell
    _, top = hb.rms_estimate(y[:-1], float(y[-1]))
    integrated = _integrated_max(hb, p.freq_hz, y[:-1], periods=80)
    # the node's own largest stretch is the periodic orbit's to what its truncation leaves
    # (its count held to the RMS estimate: 87 harmonics where the max norm asks for 172)
    assert p.max_stretch == pytest.approx(integrated, abs=2e-5)
    assert top >= integrated  # the bound is one
    assert top - integrated < 1e-3  # and a tight one: 7.61 against the film's 7.83
    # so the cell is judged inside the film, and the integrated orbit agrees
    assert top < RMS_BELOW_FRACTION * film_stretch_limit(full.params)
    assert integrated < film_stretch_limit(full.params)


def test_a_peak_beyond_the_film_is_judged_there_against_integration(full) -> None:
    # 15 kV + 1.2 kV: the peak's orbit reaches 8.16, past the film's limit (7.83): its
    # count follows the max norm there, and the warning says the orbit is beyond the film
    peak = find_peak(full, 15000.0, 1200.0, ZETA_D)
    assert any("largest stretch" in w for w in peak.curve.warnings)
    hb, p, y = _peak_node(full, 15000.0, 1200.0)
    integrated = _integrated_max(hb, p.freq_hz, y[:-1], periods=3)
    assert integrated > film_stretch_limit(full.params)
    assert p.max_stretch == pytest.approx(integrated, abs=2e-4)


def test_count_follows_the_max_norm_near_the_limit_wiring(worst_cell) -> None:
    """Wiring only (the values come from the code under test): which estimate `error`
    hands the harmonic count, on either side of the bound."""
    hb, _, y = worst_cell
    x, om = y[:-1], float(y[-1])
    rms, top = hb.rms_estimate(x, om)
    hb.rms_below = top + 1e-6
    assert hb.error(x, om) == (rms / NODE_RMS_RATIO, True)
    hb.rms_below = top - 1e-6
    assert hb.error(x, om) == (hb.estimate(x, om), False)
    hb.rms_below = None
    assert hb.error(x, om) == (hb.estimate(x, om), False)
