"""Harmonic balance's numerics: the analytic Jacobian, the fast peak search, refined folds.

The Jacobian is held to central finite differences of the residual (which uses only the
model's `accel`, not its derivative, nor the Toeplitz-plus-Hankel assembly). The folds,
refined to the extremum of Ω along the curve, are held to the Floquet labels of a dense
continuation (the stability changes between two nodes 10× closer than the default).
The fast peak search (large arclength steps, harmonics lowered again past the peak) is
compared with the fine path at the default step: a self-consistency check of the same
code with other settings, not an independent oracle (that is `test_branch_peak.py`).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from labrig.models.harmonic_balance import (
    HarmonicBalance,
    HBSettings,
    find_peak,
    response_at,
    response_curve,
)

DC_V, AC_V, ZETA = 5000.0, 500.0, 0.02  # a folded cell of the stability grid


def _finite_difference(hb: HarmonicBalance, x: np.ndarray, om: float
                       ) -> tuple[np.ndarray, np.ndarray]:
    """(∂R/∂X, ∂R/∂Ω) by central differences of `residual`."""
    jx = np.empty((hb.n, hb.n))
    for j in range(hb.n):
        h = 1e-6 * max(1.0, abs(x[j]))
        up, down = x.copy(), x.copy()
        up[j] += h
        down[j] -= h
        jx[:, j] = (hb.residual(up, om) - hb.residual(down, om)) / (2.0 * h)
    h = 1e-6
    jo = (hb.residual(x, om + h) - hb.residual(x, om - h)) / (2.0 * h)
    return jx, jo


@pytest.mark.parametrize("which", ["full", "cubic"])
def test_analytic_jacobian_agrees_with_finite_differences(full, cubic, which) -> None:
    """On the upper branch near the peak (strongly nonlinear, 18 harmonics) and off it."""
    model = full if which == "full" else cubic
    dc_V, ac_V, freq = (DC_V, AC_V, 262.0) if which == "full" else (2150.0, 150.0, 241.0)
    _, samples = response_at(model, dc_V, ac_V, [freq - 1.0, freq], ZETA)
    point = max(samples[-1].points, key=lambda p: p.amplitude)
    hb = HarmonicBalance(model, dc_V, ac_V, ZETA, harmonics=point.harmonics)
    om = 2.0 * math.pi * freq / hb.omega_n
    rng = np.random.default_rng(7)
    border = rng.standard_normal(hb.n + 1)
    for x in (point.coefficients, point.coefficients + 1e-3 * rng.standard_normal(hb.n)):
        r, big = hb.bordered(x.copy(), om, border)
        jx_fd, jo_fd = _finite_difference(hb, x, om)
        scale = np.abs(jx_fd).max()
        assert np.abs(r - hb.residual(x, om)).max() < 1e-12 * max(1.0, np.abs(r).max())
        assert np.abs(big[: hb.n, : hb.n] - jx_fd).max() < 1e-6 * scale
        assert np.abs(big[: hb.n, hb.n] - jo_fd).max() < 1e-6 * max(1.0, np.abs(jo_fd).max())
        assert np.array_equal(big[hb.n], border)


def test_fast_peak_search_gives_the_fine_path_s_peak_self_consistency(full) -> None:
    """Same code, other settings: the default search (steps up to 0.3, harmonics lowered
    past the peak, folds refined) against steps of 0.05 with neither."""
    fast = find_peak(full, DC_V, AC_V, ZETA)
    fine = find_peak(full, DC_V, AC_V, ZETA,
                     HBSettings(peak_step_max=0.05, shrink=False, refine_folds=False))
    assert fast.freq_hz == pytest.approx(fine.freq_hz, abs=0.005)
    assert fast.amplitude == pytest.approx(fine.amplitude, rel=1e-6)
    assert len(fast.curve.points) < 0.5 * len(fine.curve.points)
    assert all(p.residual <= fast.curve.settings.residual_tol for p in fast.curve.points)
    # both stop on the unstable branch past the fold where the peak's branch ends (decision
    # 0057); the same fold, the fine path's midpoint within its node spacing
    assert not fast.curve.points[-1].stable and not fine.curve.points[-1].stable
    assert len(fast.curve.folds_hz) == len(fine.curve.folds_hz) == 1
    for a, b in zip(sorted(fast.curve.folds_hz), sorted(fine.curve.folds_hz), strict=True):
        assert a == pytest.approx(b, abs=0.05)


def test_refined_folds_agree_with_a_dense_continuation_s_floquet_labels(full) -> None:
    """2150 V + 800 V AC: the folds at the extremum of Ω (default nodes) against the
    stability changes of Floquet multipliers on nodes 10× denser (midpoints)."""
    dc_V, ac_V = 2150.0, 800.0
    refined = response_curve(full, dc_V, ac_V, 249.9, 251.6, ZETA)
    dense = response_curve(full, dc_V, ac_V, 249.9, 251.6, ZETA,
                           HBSettings(step_max=0.005, refine_folds=False))
    assert [b.kind for b in refined.bifurcations] == ["fold", "fold"]
    assert len(dense.points) > 5 * len(refined.points)
    for a, b in zip(sorted(refined.folds_hz), sorted(dense.folds_hz), strict=True):
        assert a == pytest.approx(b, abs=1e-3)


def test_the_refined_peak_is_never_below_a_node_where_the_curve_bends(full, monkeypatch
                                                                       ) -> None:
    """At 20 kV + 1000 V AC the peak lies 0.3 Hz above a fold. With the factors kept from
    a step of 1e-3 on (not the default), the nodes land 0.8 and 2.2 Hz either side of the
    peak, and the chord between them bends through the fold: the search along it stopped at
    818.65 Hz, below the best node's amplitude. The oracle is the curve's own nodes (no
    point of the curve is above its maximum) and the same search at the default setting."""
    import labrig.models.harmonic_balance as hbm

    default = hbm.find_peak(full, 20000.0, 1000.0, 0.02)
    monkeypatch.setattr(hbm, "REUSE_BELOW", 1e-3)
    other = hbm.find_peak(full, 20000.0, 1000.0, 0.02)
    assert other.amplitude >= max(p.amplitude for p in other.curve.points)
    assert other.freq_hz == pytest.approx(default.freq_hz, abs=0.005)
