"""Harmonic balance's compiled Newton for few harmonics held to oracles of its own.

`hb_compiled.newton`, `tangent_at`, `estimate` and `extrema` (decision 0058) replace the
numpy path's FFTs by products with half-period cosine/sine tables and its per-iteration
calls by one. Held to: numpy's FFTs (the half tables' synthesis, projection and spectrum),
numpy's dense solve (the factors), the equations themselves evaluated by the FFT path (the
converged residual of the compiled solution), the FFT path's estimate and tangent (an
implementation by other means: FFTs, numpy's model terms for the cubic), a brute-force
synthesis on a dense grid (the extrema), then the peak search on both paths (wiring).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import labrig.models.harmonic_balance as hbm
from labrig.models import FullModel, load_actuator
from labrig.models.harmonic_balance import HarmonicBalance, _dft_tables, find_peak
from labrig.models.hb_compiled import (
    LEFT_DOMAIN,
    NOT_CONVERGED,
    _folded,
    _lu,
    _lu_solve,
    _projected,
    _synthesis,
    extrema,
)


@pytest.fixture(scope="module")
def full_model() -> FullModel:
    return FullModel(load_actuator())


def _numpy_path(hb: HarmonicBalance) -> HarmonicBalance:
    """The same problem on the numpy path (FFTs, the model's numpy terms)."""
    other = HarmonicBalance(hb.model, hb.dc_V, hb.ac_V, hb.damping, hb.settings, harmonics=hb.h)
    other._constants = None
    other._cubic_constants = None
    assert not other._compiled_newton()
    return other


def _solution(hb: HarmonicBalance, om: float) -> np.ndarray:
    x0 = np.zeros(hb.n)
    x0[0] = hb.start.stretch
    return np.concatenate([hb.solve_at(om, x0), [om]])


@pytest.mark.parametrize("m", [3, 18, 57, 90])
def test_lu_factors_solve_as_numpy_does(m: int) -> None:
    rng = np.random.default_rng(m)
    a = rng.normal(size=(m, m)) + 0.1 * m * np.eye(m)
    b = rng.normal(size=(m, 2))
    ft = np.ascontiguousarray(a.T)
    piv = np.empty(m, dtype=np.int32)
    assert _lu(ft, piv)
    x = b.copy()
    _lu_solve(ft, piv, x)
    np.testing.assert_allclose(x, np.linalg.solve(a, b), rtol=1e-10, atol=1e-12)


def test_a_singular_matrix_is_reported() -> None:
    a = np.ones((4, 4))
    assert not _lu(np.ascontiguousarray(a.T), np.empty(4, dtype=np.int32))


def test_half_tables_synthesise_and_project_as_the_ffts(full_model) -> None:
    """Synthesis, projection and the spectrum of the samples over half the period by
    symmetry (`hb_compiled._synthesis`, `_projected`, `_folded`) against numpy's FFTs."""
    hb = HarmonicBalance(full_model, 2500.0, 800.0, 0.02, harmonics=13)
    ch, sh, c2, s2, sin = _dft_tables(hb.h, hb.N)
    x = np.random.default_rng(1).normal(size=hb.n) * 0.01
    lam = np.empty(hb.N)
    _synthesis(x, ch, sh, lam)
    np.testing.assert_allclose(lam, hb.synth(x), atol=1e-15)
    g = np.random.default_rng(2).normal(size=hb.N)
    half = ch.shape[0]
    e, o, proj = np.empty(half), np.empty(half), np.empty(hb.n)
    _projected(g, ch, sh, e, o, proj)
    np.testing.assert_allclose(proj, hb.project(g), atol=1e-15)
    spec = np.fft.rfft(g) / g.size
    _folded(g, e, o)
    np.testing.assert_allclose(c2.T @ e / g.size, spec[: 2 * hb.h + 1].real, atol=1e-15)
    np.testing.assert_allclose(-(s2.T @ o) / g.size, spec[: 2 * hb.h + 1].imag, atol=1e-15)
    np.testing.assert_allclose(sin, np.sin(hb.tau), atol=0)


@pytest.mark.parametrize("which", ["full", "cubic"])
@pytest.mark.parametrize("h", [8, 22, 44])
def test_compiled_newton_meets_the_fft_path_s_equations(full_model, cubic, which, h) -> None:
    """The arclength corrector's solution: the FFT path's residual at it is at the solve's
    tolerance; the solution and the tangent are the numpy path's own to rounding."""
    model = full_model if which == "full" else cubic
    hb = HarmonicBalance(model, 2500.0, 400.0, 0.02, harmonics=h)
    assert hb._compiled_newton()
    slow = _numpy_path(hb)
    y = _solution(slow, 0.9)
    previous = np.zeros(hb.n + 1)
    previous[-1] = 1.0
    t = hb.tangent(y, previous)
    np.testing.assert_allclose(t, slow.tangent(y, previous), atol=1e-9)
    predicted = y + 0.02 * t
    fast_y, iterations, fast_t = hb.correct(predicted, t)
    slow_y, _, slow_t = slow.correct(predicted, t)
    scale = np.abs(slow_y).max()
    assert np.abs(slow.residual(fast_y[: hb.n], fast_y[hb.n])).max() < 1e-9 * scale
    assert abs(t @ (fast_y - predicted)) < 1e-12  # on the hyperplane
    np.testing.assert_allclose(fast_y, slow_y, atol=1e-10 * scale)
    np.testing.assert_allclose(fast_t, slow_t, atol=1e-6)
    assert 1 <= iterations <= hb.settings.max_iter
    # Newton at fixed Ω: the same solution as the numpy path's
    x = hb.solve_at(0.9, y[: hb.n] * (1 + 1e-4))
    np.testing.assert_allclose(x, y[: hb.n], atol=1e-10 * scale)


@pytest.mark.parametrize("which", ["full", "cubic"])
def test_compiled_estimate_is_the_fft_path_s(full_model, cubic, which) -> None:
    model = full_model if which == "full" else cubic
    hb = HarmonicBalance(model, 5000.0, 800.0, 0.02, harmonics=22)
    slow = _numpy_path(hb)
    y = _solution(slow, 1.2)
    x, om = y[: hb.n], float(y[hb.n])
    for harmonics in (None, 17, 13, 8, 30):
        fast = hb.estimate(x, om, harmonics)
        reference = slow.estimate(x, om, harmonics)
        assert fast == pytest.approx(reference, rel=1e-6, abs=1e-14)
    far = x.copy()
    far[0] = hb.start.limits[1] + 1.0  # outside the domain: no estimate
    assert hb.estimate(far, om) == math.inf


def test_compiled_extrema_match_a_dense_synthesis(full_model) -> None:
    hb = HarmonicBalance(full_model, 2500.0, 800.0, 0.02, harmonics=17)
    x = np.zeros(hb.n)
    x[0], x[1], x[2], x[5], x[10] = 1.3, 0.02, -0.013, 0.004, -0.002
    tau = np.linspace(0.0, 2.0 * math.pi, 400001)
    k = np.arange(1, hb.h + 1)
    dense = x[0] + np.cos(np.outer(tau, k)) @ x[1::2] + np.sin(np.outer(tau, k)) @ x[2::2]
    lo, hi = hb._extrema(x)
    assert lo == pytest.approx(dense.min(), abs=1e-9)
    assert hi == pytest.approx(dense.max(), abs=1e-9)
    # the first extreme sample of a flat wave, as numpy's argmin/argmax
    flat = np.zeros(hb.n)
    flat[0] = 1.2
    assert extrema(flat, *hbm._synthesis_table(hb.h, 1024)[:2]) == (1.2, 1.2)


def test_compiled_failures_are_the_numpy_path_s_kinds(full_model) -> None:
    hb = HarmonicBalance(full_model, 2500.0, 400.0, 0.02, harmonics=8)
    y = _solution(hb, 0.9)
    t = np.zeros(hb.n + 1)
    t[-1] = 1.0
    far = y.copy()
    far[0] = hb.start.limits[1] + 0.5
    with pytest.raises(hbm._Failed) as left:
        hb.correct(far, t)
    assert left.value.domain
    with pytest.raises(hbm._Failed) as left_at:
        hb.solve_at(0.9, far[: hb.n])
    assert left_at.value.domain
    tables = _dft_tables(hb.h, hb.N)
    kind, constants = hb._newton_model
    out = hbm.newton(
        y + 0.01,
        t,
        True,
        *tables,
        kind,
        constants,
        hb.dc_V,
        hb.ac_V,
        hb.zeta,
        hb.scale,
        hb.damping,
        *hb.start.limits,
        1e-30,
        2,
        hbm.REUSE_BELOW,
    )
    assert out[3] == NOT_CONVERGED and out[1] == 2
    out = hbm.newton(
        far,
        t,
        True,
        *tables,
        kind,
        constants,
        hb.dc_V,
        hb.ac_V,
        hb.zeta,
        hb.scale,
        hb.damping,
        *hb.start.limits,
        1e-10,
        20,
        hbm.REUSE_BELOW,
    )
    assert out[3] == LEFT_DOMAIN


def test_only_the_full_and_the_cubic_model_take_the_compiled_newton(full_model, cubic):
    assert HarmonicBalance(full_model, 2500.0, 400.0, 0.02)._compiled_newton()
    assert HarmonicBalance(cubic, 2500.0, 400.0, 0.02)._compiled_newton()

    class Patched(FullModel):  # a subclass may change accel: the numpy path, its own
        pass

    assert not HarmonicBalance(Patched(full_model.params), 2500.0, 400.0, 0.02)._compiled_newton()
    many = HarmonicBalance(full_model, 2500.0, 400.0, 0.02, harmonics=hbm.COMPILED_NEWTON_MAX_H + 1)
    assert not many._compiled_newton()


@pytest.mark.parametrize("which", ["full", "cubic"])
@pytest.mark.parametrize(
    ("dc_V", "ac_V", "damping"),
    [(2500.0, 800.0, 0.02), (5000.0, 1200.0, 0.05), (2500.0, 1600.0, 0.02)],
)
def test_peak_by_the_compiled_newton_is_the_numpy_path_s_wiring(
    full_model, cubic, which, dc_V, ac_V, damping, monkeypatch
) -> None:
    """The same search on both paths (wiring): the same peak within 1e-6 Hz, the same
    nodes, stability labels and bifurcations."""
    model = full_model if which == "full" else cubic
    fast = find_peak(model, dc_V, ac_V, damping)
    monkeypatch.setattr(hbm, "COMPILED_NEWTON_MAX_H", 0)
    slow = find_peak(model, dc_V, ac_V, damping)
    assert fast.freq_hz == pytest.approx(slow.freq_hz, abs=1e-6)
    assert fast.amplitude == pytest.approx(slow.amplitude, rel=1e-8)
    assert len(fast.curve.points) == len(slow.curve.points)
    assert [p.stable for p in fast.curve.points] == [p.stable for p in slow.curve.points]
    assert [b.kind for b in fast.curve.bifurcations] == [b.kind for b in slow.curve.bifurcations]
    assert fast.curve.folds_hz == pytest.approx(slow.curve.folds_hz, abs=1e-5)


def test_without_numbas_lapack_binding_the_numpy_path_runs(full_model, monkeypatch) -> None:
    """A numba without its internal LAPACK binding (`hb_compiled.LAPACK_IN_NUMBA` False):
    harmonic balance takes the numpy path at few harmonics too, and answers the same peak."""
    import labrig.models.hb_compiled as hbc

    fast = find_peak(full_model, 2500.0, 800.0, 0.05)
    monkeypatch.setattr(hbc, "LAPACK_IN_NUMBA", False)
    hb = HarmonicBalance(full_model, 2500.0, 800.0, 0.05, hbm.HBSettings(), harmonics=8)
    assert not hb._compiled_newton()
    slow = find_peak(full_model, 2500.0, 800.0, 0.05)
    assert slow.freq_hz == pytest.approx(fast.freq_hz, abs=1e-6)
