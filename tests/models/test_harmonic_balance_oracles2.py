"""More of harmonic balance's documented rules, each against its docstring or a closed form.

Written for the survivors of the mutation samples at seeds 13 and 14 (2483 mutants):

- the band warning of a peak past 1.8 f_n in full, for a model without a stretch limit;
- the monodromy's sub-intervals at least 4 N (`HBSettings.floquet_steps`), checked against
  a scipy-integrated monodromy where the setting asks for fewer;
- `_reconverged` leaving a node that the largest H cannot bring within the tolerance;
- `_refine_peak`'s half-searches where the chord's search settles below node i;
- `find_peak` searching again with every node at the peak's tolerance where the looser
  nodes misled it;
- `_shrink`'s two gates: the truncated estimate at the smaller size below
  SHRINK_MARGIN × tol, and the solution there meeting the tolerance (≤, as everywhere);
- `_refine_fold`'s turning node: next to the stability change, a flat step not a turn.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

import labrig.models.harmonic_balance as hbm
from labrig.models import load_actuator
from labrig.models.cubic import CubicModel
from labrig.models.floquet import Multipliers
from labrig.models.harmonic_balance import (
    SEARCH_LIMITS,
    HarmonicBalance,
    HBPoint,
    HBSettings,
    find_peak,
    response_curve,
)
from tests.models.test_harmonic_balance_oracles import _integrated_multipliers

DC_V, AC_V, ZETA_D = 2150.0, 150.0, 0.02


@pytest.fixture(scope="module")
def peak(cubic):
    return find_peak(cubic, DC_V, AC_V, ZETA_D)


# -- the band warning ---------------------------------------------------------------------
F_N_HZ, DUFF_DC_V, DUFF_AC_V, DUFF_ZETA = 100.0, 1000.0, 100.0, 0.1


def _duffing() -> CubicModel:
    """test_peak_band.py's constructed hardening cubic: a peak near 2 f_n (the Duffing
    backbone ω ≈ ω0 √(1 + ¾ β A²/ω0²) at A ≈ F/(2 ζ ω0 ω) = 0.5)."""
    params = load_actuator()
    lam0, w0, amp = params.lambda1_pre, 2.0 * math.pi * F_N_HZ, 0.5
    force = 2.0 * DUFF_ZETA * w0 * (2.0 * w0) * amp
    beta = 4.0 * w0**2 / amp**2
    c = -force / (2.0 * DUFF_DC_V * DUFF_AC_V * lam0)
    return CubicModel(
        params,
        C1=-(w0**2) * lam0 - beta * lam0**3,
        C2=w0**2 - c * DUFF_DC_V**2 + 3.0 * beta * lam0**2,
        C2_voltage=c,
        C3=-3.0 * beta * lam0,
        C4=beta,
        expansion_stretch=lam0,
        origin="constructed",
    )


def test_a_peak_past_the_band_is_warned_of_in_full_without_a_stretch_limit():
    """The cubic has no stretch limit (its run limit is +inf): the warning names the peak
    in multiples of f_n, the band's end, the largest stretch of the three nodes around the
    peak, and says the model has none (not "the run's limit inf")."""
    model = _duffing()
    found = find_peak(model, DUFF_DC_V, DUFF_AC_V, DUFF_ZETA)
    f_n = found.curve.omega_n_rad_s / (2.0 * math.pi)
    assert found.freq_hz > SEARCH_LIMITS[1] * f_n
    i = int(np.argmax(found.curve.amplitude))
    top = max(p.max_stretch for p in found.curve.points[max(0, i - 1) : i + 2])
    want = (
        f"the peak lies at {found.freq_hz / f_n:.3g} f_n, beyond the usual search band's end "
        f"1.8 f_n (a strongly hardening curve); stretch up to {top:.4g} there, the model has "
        "no stretch limit"
    )
    assert want in found.curve.warnings


# -- the monodromy's sub-intervals --------------------------------------------------------
def test_the_monodromy_uses_at_least_four_n_sub_intervals_whatever_the_setting(cubic):
    """`floquet_steps` is documented as at least 4 N: asked for 8 at 12 harmonics (N = 128)
    the monodromy still takes 512 sub-intervals, so the multipliers agree with scipy's to
    the midpoint rule's second-order error (8 sub-intervals would be off by far more)."""
    hb = HarmonicBalance(cubic, DC_V, AC_V, ZETA_D, HBSettings(floquet_steps=8), harmonics=12)
    assert hb.N == 128
    x = hb.initial(0.95)
    (fl,) = hb.floquet(x, np.array([0.95]))
    want = sorted(_integrated_multipliers(hb, x, 0.95), key=lambda z: (z.real, z.imag))
    got = sorted(fl.mu, key=lambda z: (z.real, z.imag))
    np.testing.assert_allclose(got, want, rtol=0, atol=2e-5)


# -- _reconverged --------------------------------------------------------------------------
def test_a_node_the_largest_h_cannot_bring_within_the_tolerance_stays(cubic):
    """With H already at `max_harmonics`, a tolerance of 1e-300 cannot be met: each of the
    three nodes is left as the curve had it (`_reconverged`: "so does one that does not
    converge"), and the call returns."""
    curve = response_curve(cubic, DC_V, AC_V, 220.0, 240.0, ZETA_D, HBSettings(max_points=5))
    pts = curve.points
    h = max(p.harmonics for p in pts)
    hb = HarmonicBalance(cubic, DC_V, AC_V, ZETA_D, HBSettings(max_harmonics=h))
    out = hbm._reconverged(hb, pts, 2, 1e-300)
    assert len(out) == len(pts)
    assert all(a is b for a, b in zip(out, pts, strict=True))


# -- the peak refinement's halves and the search again --------------------------------------
def test_a_chord_search_below_the_node_is_replaced_by_the_halves_best(cubic, peak, monkeypatch):
    """The chord's search scripted to settle on node i − 1 (below node i, as on a curve
    bending sharply at its peak): each half, i − 1 to i and i to i + 1, is searched on its
    own and the best answer is kept, never below node i (BELOW_NODE_RTOL), between the
    nodes i − 1 and i + 1 in frequency, and the same peak as the unscripted search."""
    pts = peak.curve.points
    i = int(np.argmax(peak.curve.amplitude))
    real = hbm._maximise_along
    calls = []

    def scripted(hb, points, j, value, xtol, failed=0.0, ends=None):
        calls.append(ends)
        if ends is None:
            hb.resize(max(p.harmonics for p in points[j - 1 : j + 2]))
            p = points[j - 1]
            return np.concatenate([hb.fit(p.coefficients), [p.freq_hz * 2 * math.pi / hb.omega_n]])
        return real(hb, points, j, value, xtol, failed=failed, ends=ends)

    monkeypatch.setattr(hbm, "_maximise_along", scripted)
    hb = HarmonicBalance(cubic, DC_V, AC_V, ZETA_D)
    freq, amplitude, _ = hbm._refine_peak(hb, peak.curve, i)
    assert calls == [None, (i - 1, i), (i, i + 1)]
    assert amplitude >= pts[i].amplitude * (1.0 - hbm.BELOW_NODE_RTOL)
    assert pts[i - 1].freq_hz < freq < pts[i + 1].freq_hz
    assert freq == pytest.approx(peak.freq_hz, abs=1e-2)
    assert amplitude == pytest.approx(peak.amplitude, rel=1e-6)


def test_nodes_that_no_longer_bracket_the_maximum_are_searched_again_at_the_peak_s_tol(
    cubic, monkeypatch
):
    """`find_peak`: where the three nodes solved again to the peak's tolerance no longer
    bracket a maximum (scripted: node i dropped below its neighbours), the search runs
    again with every node at the peak's tolerance, and answers as that search does."""
    real = hbm._reconverged
    dropped = []

    def misled(hb, points, i, tol):
        out = list(real(hb, points, i, tol))
        low = 0.5 * min(out[i - 1].amplitude, out[i + 1].amplitude)
        out[i] = replace(out[i], amplitude=low)
        dropped.append(i)
        return tuple(out)

    monkeypatch.setattr(hbm, "_reconverged", misled)
    again = find_peak(cubic, DC_V, AC_V, ZETA_D)
    monkeypatch.setattr(hbm, "_reconverged", real)
    tight = find_peak(cubic, DC_V, AC_V, ZETA_D, HBSettings(peak_node_residual_tol=None))
    assert len(dropped) == 1  # the looser search, not the one at the peak's tolerance
    assert (again.freq_hz, again.amplitude, again.mean_stretch) == (
        tight.freq_hz,
        tight.amplitude,
        tight.mean_stretch,
    )


# -- _shrink's gates -----------------------------------------------------------------------
def _scripted_estimates(hb: HarmonicBalance, truncated: float, solved: float) -> list:
    """`hb.estimate` answering `truncated` for a truncation to fewer harmonics and `solved`
    at the object's own size; the calls are recorded."""
    calls = []

    def estimate(x, om, harmonics=None):
        calls.append(harmonics)
        return truncated if harmonics is not None else solved

    hb.estimate = estimate
    return calls


@pytest.mark.parametrize(
    ("truncated", "solved", "shrinks"),
    [
        (0.3, 0.0, False),  # the truncation at the smaller size above 0.25 tol: not tried
        (0.1, 1.0, True),  # the solution there exactly at the tolerance: meets it
        (0.1, 1.0000001, False),  # just above it: kept at its size
    ],
)
def test_a_shrink_is_tried_on_the_truncation_and_kept_where_the_solution_meets_tol(
    cubic, truncated, solved, shrinks
):
    """`_shrink`: one size down (12 → 9 harmonics) where the truncated solution's estimate
    at the smaller size is below SHRINK_MARGIN (0.25) × tol and the solution at that size
    meets the tolerance (its estimate ≤ tol); else the point unchanged at its size."""
    tol = 1e-6
    hb = HarmonicBalance(cubic, DC_V, 1.0, ZETA_D, HBSettings(residual_tol=tol), harmonics=12)
    x = hb.initial(0.95)
    y = np.concatenate([x, [0.95]])
    calls = _scripted_estimates(hb, truncated * tol, solved * tol)
    y_out, err = hb._shrink(y, 0.5 * tol)
    assert calls[0] == 9  # the truncation to the smaller size, not the object's own
    if shrinks:
        assert hb.h == 9 and y_out.size == 2 * 9 + 2 and err == solved * tol
    else:
        assert hb.h == 12 and err == 0.5 * tol
        np.testing.assert_array_equal(y_out, y)


# -- _refine_fold's turning node -------------------------------------------------------------
def _at(freq_hz: float, stable: bool) -> HBPoint:
    return HBPoint(
        freq_hz=freq_hz,
        amplitude=0.1,
        harmonic_f=0.1,
        harmonic_2f=0.0,
        mean_stretch=2.0,
        min_stretch=1.9,
        max_stretch=2.1,
        stable=stable,
        floquet=Multipliers((0.5 + 0j, 0.5 + 0j)),
    )


@pytest.mark.parametrize(
    ("freqs", "q", "turning"),
    [
        ([1.0, 2.0, 1.5, 1.0, 1.2], 1, 1),  # nodes 1 and 3 turn: node 1 is next to the change
        ([1.0, 1.5, 2.0, 1.5, 1.0], 1, 2),  # node q + 1 turns
        ([2.0, 1.0, 1.5, 2.0, 2.5], 0, 1),  # a minimum at node 1, next to a change at 0..1
        ([1.0, 1.0, 2.0, 3.0, 4.0], 1, None),  # a flat step is no turn: the midpoint stands
    ],
)
def test_a_fold_is_refined_about_the_turning_node_next_to_the_stability_change(
    cubic, monkeypatch, freqs, q, turning
):
    """`_refine_fold` refines about the node where the frequency turns (its neighbours
    strictly on one side) next to the change between points q and q + 1, as a maximum of Ω
    where the neighbours lie below and a minimum where above; None where there is none."""
    points = [_at(f, k <= q) for k, f in enumerate(freqs)]
    seen = []

    def along(hb, pts, j, value, xtol, failed=0.0, ends=None):
        seen.append(j)
        y = np.zeros(hb.n + 1)
        y[-1] = 1.0
        assert value(y) == (1.0 if freqs[j] > freqs[j - 1] else -1.0)
        assert failed < -10.0 if freqs[j] < freqs[j - 1] else failed == 0.0
        return y

    monkeypatch.setattr(hbm, "_maximise_along", along)
    hb = HarmonicBalance(cubic, DC_V, AC_V, ZETA_D)
    at = hbm._refine_fold(hb, points, q)
    if turning is None:
        assert at is None and seen == []
    else:
        assert seen == [turning] and at is not None


# -- _past_fold: a turn back, not a flat step -------------------------------------------------
def test_a_curve_falling_in_frequency_from_before_its_peak_and_ending_flat_never_turned():
    """`_past_fold` needs the frequency to turn back at or after the largest amplitude
    (a node with its successor strictly below it): a curve already going down in frequency
    through its peak whose last two nodes share a frequency never turned back."""
    amps = [0.5, 1.0, 0.9, 0.8, 0.7]
    assert not hbm._past_fold(amps, [3.0, 2.0, 1.0, 1.0, 1.0])
    assert hbm._past_fold(amps, [1.0, 2.0, 2.5, 2.0, 1.5])  # a turn at node 2: past it


# -- _reconverged: all three nodes ---------------------------------------------------------------
def test_the_three_nodes_around_the_peak_are_solved_again_to_the_tolerance(cubic):
    """Nodes i − 1, i and i + 1 (and no others) come back with their error estimate
    within the tighter tolerance, each still on the curve (its residual at its own Ω
    within Newton's tolerance, the estimate recomputed independently here)."""
    loose = HBSettings(max_points=6, residual_tol=3e-2, harmonics=2)  # the peak's nodes'
    curve = response_curve(cubic, DC_V, AC_V, 220.0, 240.0, ZETA_D, loose)
    pts = curve.points
    tol = 1e-6
    assert all(p.residual > tol for p in pts[1:4])
    hb = HarmonicBalance(cubic, DC_V, AC_V, ZETA_D)
    out = hbm._reconverged(hb, pts, 2, tol)
    for j in (1, 2, 3):
        check = HarmonicBalance(cubic, DC_V, AC_V, ZETA_D, harmonics=out[j].harmonics)
        om = 2 * math.pi * out[j].freq_hz / check.omega_n
        assert check.estimate(out[j].coefficients, om) <= tol, j
        assert out[j].residual <= tol and out[j] is not pts[j]
    assert all(out[j] is pts[j] for j in (0, 4, 5))


# -- _both's numpy path: the film's own dashpot state -----------------------------------------
def test_the_numpy_path_s_jacobian_is_at_the_start_s_own_dashpot_state():
    """A FullModel subclass takes the numpy path (`accel_daccel`), here at a crept dashpot
    state (ζ after 60 s at 3.5 kV, not the model's default): the bordered system's residual
    is `residual`'s (the model's `accel` at that ζ) and its Jacobian the central
    differences of it."""
    from labrig.models import FullModel
    from labrig.models.creep import zeta_after
    from labrig.models.dynamics import start_state

    class Plain(FullModel):
        pass

    model = Plain(load_actuator())
    crept = float(zeta_after(model, 3500.0, 60.0)[0])
    assert abs(crept - model.zeta_default) > 1e-3 * abs(model.zeta_default)
    hb = HarmonicBalance(model, DC_V, AC_V, ZETA_D, start=start_state(model, DC_V, zeta=crept))
    assert hb._constants is None and hb.zeta == crept
    x = np.zeros(hb.n)
    x[0], x[1], x[4] = hb.start.stretch, 0.01, 0.002
    om = 0.95
    r, big = hb.bordered(x, om, np.zeros(hb.n + 1))
    np.testing.assert_allclose(r, hb.residual(x, om), rtol=0, atol=1e-12)
    h = 1e-7
    for k in (0, 1, 4):
        e = np.zeros(hb.n)
        e[k] = h
        fd = (hb.residual(x + e, om) - hb.residual(x - e, om)) / (2 * h)
        np.testing.assert_allclose(big[: hb.n, k], fd, rtol=0, atol=1e-6 * np.abs(fd).max())


# -- seed 17's survivors ------------------------------------------------------------------------
def test_a_flat_amplitude_step_after_the_peak_is_not_falling():
    """`_past_fold`: "the amplitude falling at every node since" the maximum; two equal
    amplitudes in a row are not a fall, so the curve is not yet past the fold."""
    freqs = [1.0, 2.0, 2.5, 2.0, 1.5]
    assert hbm._past_fold([0.5, 1.0, 0.9, 0.8, 0.7], freqs)
    assert not hbm._past_fold([0.5, 1.0, 0.9, 0.9, 0.8], freqs)


def test_past_the_peak_reads_the_stability_of_the_last_node():
    """`_past_peak`: beyond the peak "on a stable branch" is the last node's stability
    (where the curve is now), whatever the earlier nodes' (the fake object answers each
    node's own label)."""
    from types import SimpleNamespace

    fake = SimpleNamespace(points=lambda nodes: [SimpleNamespace(stable=n.stable) for n in nodes])

    def nodes(last_stable: bool) -> list:
        amps, freqs = [0.1, 1.0, 0.8, 0.4], [1.0, 2.0, 3.0, 4.0]
        stable = [True, True, True, last_stable]
        return [
            SimpleNamespace(amplitude=a, freq_hz=f, stable=s)
            for a, f, s in zip(amps, freqs, stable, strict=True)
        ]

    assert hbm._past_peak(fake, nodes(True))
    assert not hbm._past_peak(fake, nodes(False))


def _film_point(freq_hz: float, amplitude: float, max_stretch: float) -> HBPoint:
    return replace(_at(freq_hz, True), amplitude=amplitude, max_stretch=max_stretch)


def test_a_peak_at_the_first_node_past_the_film_s_limit_is_blamed_on_it(cubic):
    """`_raise_past_film`: the largest amplitude at the first node past the limit (the
    curve had not turned over before it) is the film's failure, even with more nodes past
    it; only a maximum before that first node is another failure."""
    from labrig.models import StretchLimitError
    from labrig.models.harmonic_balance import HBCurve
    from labrig.models.statics import film_stretch_limit

    limit = film_stretch_limit(cubic.params)
    pts = [
        _film_point(880.0, 0.5, 0.8 * limit),
        _film_point(890.0, 1.3, 1.01 * limit),
        _film_point(900.0, 1.2, 1.02 * limit),
        _film_point(905.0, 1.1, 1.03 * limit),
    ]
    curve = HBCurve(
        cubic.name,
        20000.0,
        1000.0,
        ZETA_D,
        tuple(pts),
        (),
        "ok",
        "",
        2 * math.pi * 300.0,
        HBSettings(),
    )
    with pytest.raises(
        StretchLimitError,
        match=r"at 890 Hz, still rising \(its largest "
        r"amplitude, 1\.3 at 890 Hz, lies past it\), then found no turning point",
    ):
        hbm._raise_past_film(curve, cubic)


def test_a_turning_node_two_past_the_stability_change_is_not_refined(cubic, monkeypatch):
    """`_refine_fold` looks at the nodes around the change between q and q + 1 (q − 1 to
    q + 2): a turn at q + 3 is another fold's, so the midpoint stands (None)."""
    freqs = [1.0, 2.0, 3.0, 4.0, 3.0, 2.0]
    points = [_at(f, k == 0) for k, f in enumerate(freqs)]
    seen = []
    monkeypatch.setattr(hbm, "_maximise_along", lambda *a, **k: seen.append(a[2]))
    hb = HarmonicBalance(cubic, DC_V, AC_V, ZETA_D)
    assert hbm._refine_fold(hb, points, 0) is None and seen == []


def test_the_peak_search_s_curve_starts_at_0_85_f_n(cubic):
    """`find_peak`: "The curve starts below the peak (0.85 f_n, …)" (here well below it, so
    the 0.6 f_n start is not needed). Its own search, not the module's fixture: the mutation
    run picks the tests that call `find_peak`."""
    peak = find_peak(cubic, DC_V, AC_V, ZETA_D)
    f_n = peak.curve.omega_n_rad_s / (2.0 * math.pi)
    assert peak.curve.points[0].freq_hz == pytest.approx(0.85 * f_n, rel=1e-12)


def test_a_single_frequency_is_refused_in_full(cubic):
    with pytest.raises(hbm.ModelError) as caught:
        hbm.response_at(cubic, DC_V, AC_V, [230.0], ZETA_D)
    assert str(caught.value) == "harmonic balance needs at least two frequencies (a range)"
