"""Harmonic balance's continuation, refinements and failures against oracles outside them.

Each test states what the module documents or what the physics fixes, at a cell cheap
enough for the mutation run (models/harmonic_balance.py's mirrored tests):

- Newton from a point already on the curve converges in one step, and the tangent it
  returns is the curve's own (the residual along it is of second order in the step).
- A shrink that cannot be solved at the smaller size leaves the point and its size as
  they were (`_shrink`'s docstring).
- A peak node that sits on the maximum is returned, not refused as a miss: an answer a
  rounding's worth below the node is not below it by more than BELOW_NODE_RTOL.
- A fold at the curve's second-to-last node is still refined to the extremum of Ω.
- A peak search stopped past the film's stretch limit names the limit, where the curve
  passed it and its largest amplitude (`_raise_past_film`), and stays silent where the
  curve had turned over before the limit.
"""

from __future__ import annotations

import math
import re
import warnings
from dataclasses import replace

import numpy as np
import pytest
from scipy.optimize import OptimizeWarning

import labrig.models.harmonic_balance as hbm
from labrig.models import StretchLimitError, load_actuator
from labrig.models.floquet import Multipliers
from labrig.models.harmonic_balance import (
    HarmonicBalance,
    HBCurve,
    HBPoint,
    HBSettings,
    find_peak,
    response_at,
    response_curve,
)
from labrig.models.statics import film_stretch_limit

DC_V, AC_V, ZETA_D = 2150.0, 150.0, 0.02


def _solution(
    model, om: float, dc_V: float = DC_V, ac_V: float = AC_V, harmonics: int | None = None
) -> tuple[HarmonicBalance, np.ndarray]:
    """A converged periodic solution X at Ω (default settings) and its object."""
    hb = HarmonicBalance(model, dc_V, ac_V, ZETA_D, harmonics=harmonics)
    return hb, hb.initial(om)


def test_a_point_on_the_curve_is_corrected_in_one_newton_step_along_its_tangent(cubic):
    """From a solution itself, one Newton step (the least `max_iter` allows) converges on
    the arclength step and at fixed Ω; the returned tangent is the curve's: the residual
    at y ± h·t is O(h²) (checked against the O(h) of a direction off the curve)."""
    hb, x = _solution(cubic, 0.95)
    one = HarmonicBalance(cubic, DC_V, AC_V, ZETA_D, HBSettings(max_iter=1), harmonics=hb.h)
    y = np.concatenate([x, [0.95]])
    e = np.zeros(one.n + 1)
    e[-1] = 1.0
    t = one.tangent(y, e)
    y_new, iterations, t_new = one.correct(y.copy(), t)
    assert iterations == 1
    assert np.abs(y_new - y).max() < 1e-9
    assert t_new @ t > 0.999999 and abs(np.linalg.norm(t_new) - 1.0) < 1e-12
    np.testing.assert_allclose(one.solve_at(0.95, x), x, atol=1e-9)
    h = 1e-4
    on_curve = np.abs(one.residual(x + h * t_new[:-1], 0.95 + h * t_new[-1])).max()
    off = np.abs(one.residual(x, 0.95 + h)).max()
    assert on_curve < 1e-3 * off


def test_a_shrink_that_cannot_be_solved_leaves_the_point_and_its_size(cubic):
    """1 V AC: the solution at 12 harmonics truncated to 9 meets the tolerance by far, so
    the shrink is tried; Newton at 9 cannot meet a tolerance of 1e-300 in one step, so the
    point comes back unchanged at its own size."""
    hb, x = _solution(cubic, 0.95, ac_V=1.0, harmonics=12)
    om = 0.95
    y = np.concatenate([x, [om]])
    err = hb.estimate(x, om)
    assert hb.estimate(x, om, 9) < hbm.SHRINK_MARGIN * hb.settings.residual_tol
    stuck = HarmonicBalance(
        cubic, DC_V, 1.0, ZETA_D, HBSettings(max_iter=1, tol=1e-300), harmonics=12
    )
    y_back, err_back = stuck._shrink(y, err)
    assert stuck.h == 12 and stuck.n == 25 and y_back.size == 26
    np.testing.assert_array_equal(y_back, y)
    assert err_back == err
    # the same shrink with a Newton that can converge goes down one size, to 9 harmonics
    y_small, err_small = hb._shrink(y, err)
    assert hb.h == 9 and y_small.size == 2 * 9 + 2
    assert err_small <= hb.settings.residual_tol


def test_a_peak_node_that_sits_on_the_maximum_is_returned_not_refused(cubic):
    """The curve's node i replaced by the solution at the refined peak itself: the search
    finds the same maximum (to `peak_xtol`, an option scipy takes without a warning), at
    most a rounding's worth below the node, and returns it instead of calling it a miss."""
    peak = find_peak(cubic, DC_V, AC_V, ZETA_D)
    pts = peak.curve.points
    i = int(np.argmax([p.amplitude for p in pts]))
    _, samples = response_at(cubic, DC_V, AC_V, [peak.freq_hz - 1.0, peak.freq_hz], ZETA_D)
    on_top = max(samples[-1].points, key=lambda p: p.amplitude)
    assert on_top.amplitude >= pts[i].amplitude
    curve = replace(peak.curve, points=(*pts[:i], on_top, *pts[i + 1 :]))
    hb = HarmonicBalance(cubic, DC_V, AC_V, ZETA_D)
    with warnings.catch_warnings():  # scipy warns of an option it does not know
        warnings.simplefilter("error", OptimizeWarning)
        freq, amplitude, mean = hbm._refine_peak(hb, curve, i)
    assert amplitude >= on_top.amplitude * (1.0 - hbm.BELOW_NODE_RTOL)
    assert freq == pytest.approx(on_top.freq_hz, abs=1e-3)
    assert mean == pytest.approx(on_top.mean_stretch, abs=1e-6)


def test_a_fold_at_the_curve_s_second_to_last_node_is_refined(full):
    """800 V AC on 2150 V, followed down from 250.45 Hz for six nodes: the curve turns at
    the lower fold on its fifth node and stops on the sixth. The fold is still placed at the
    minimum of Ω along the arclength: below every node's frequency (the midpoint between
    the two nodes around the stability change is not), by less than the nodes' spacing."""
    curve = response_curve(full, DC_V, 800.0, 250.45, 250.2, ZETA_D, HBSettings(max_points=6))
    f = [p.freq_hz for p in curve.points]
    assert curve.status == "no-convergence" and len(f) == 6
    j = int(np.argmin(f))
    assert j == len(f) - 2  # the turning node: the second-to-last
    (fold,) = curve.bifurcations
    assert fold.kind == "fold"
    assert fold.freq_hz < min(f) and min(f) - fold.freq_hz < f[j + 1] - f[j]
    low, high = sorted((curve.points[j - 1].amplitude, curve.points[j + 1].amplitude))
    assert low < fold.amplitude < high


def _point(freq_hz: float, amplitude: float, max_stretch: float) -> HBPoint:
    return HBPoint(
        freq_hz=freq_hz,
        amplitude=amplitude,
        harmonic_f=amplitude,
        harmonic_2f=0.0,
        mean_stretch=max_stretch - amplitude,
        min_stretch=max_stretch - 2 * amplitude,
        max_stretch=max_stretch,
        stable=True,
        floquet=Multipliers((0.5 + 0j, 0.5 + 0j)),
    )


def _curve_of(cubic, points, status="ok", message="") -> HBCurve:
    return HBCurve(
        cubic.name,
        20000.0,
        1000.0,
        ZETA_D,
        tuple(points),
        (),
        status,
        message,
        2 * math.pi * 300.0,
        HBSettings(),
    )


@pytest.mark.parametrize(
    ("status", "message", "tail"),
    [
        ("ok", "", "found no turning point"),
        (
            "no-convergence",
            "continuation stopped at 905.1 Hz: singular Jacobian",
            "continuation stopped at 905.1 Hz: singular Jacobian",
        ),
    ],
)
def test_a_search_stopped_past_the_film_names_where_and_its_largest_amplitude(
    cubic, status, message, tail
):
    """Stretches 0.8, 1.01, 1.05, 1.02 of the film's limit with amplitudes 0.5, 0.9, 1.2,
    1.1: the curve passed the limit at its second point, still rising, and peaked at the
    third (not the last): the error says so, and then why the curve stopped."""
    limit = film_stretch_limit(cubic.params)
    pts = [
        _point(f, a, s * limit)
        for f, a, s in (
            (880.0, 0.5, 0.8),
            (890.0, 0.9, 1.01),
            (900.0, 1.2, 1.05),
            (905.0, 1.1, 1.02),
        )
    ]
    with pytest.raises(StretchLimitError) as caught:
        hbm._raise_past_film(_curve_of(cubic, pts, status, message), cubic)
    text = str(caught.value)
    assert text.startswith(
        f"harmonic balance ({cubic.name}) at 20000 V DC, 1000 V AC: no "
        "peak below the film's stretch limit: the response curve passed "
        f"stretch {limit:.4g} ("
    )
    assert (
        "of the Gent lock; real films tear before it) at 890 Hz, still rising (its "
        "largest amplitude, 1.2 at 900 Hz, lies past it), then " + tail in text
    )
    assert text.endswith(tail)
    assert re.search(r"\((\d+)% of the Gent lock", text)


def test_a_curve_that_turned_over_before_the_film_s_limit_is_not_blamed_on_it(cubic):
    """The largest amplitude comes before the first point past the limit (or no point
    passes it): another failure, whose own message stands; nothing is raised here."""
    limit = film_stretch_limit(cubic.params)
    turned = [
        _point(880.0, 0.5, 0.8 * limit),
        _point(890.0, 1.3, 0.99 * limit),
        _point(900.0, 1.2, 1.01 * limit),
        _point(905.0, 1.25, 1.02 * limit),
    ]
    hbm._raise_past_film(_curve_of(cubic, turned), cubic)
    below = [_point(880.0, 0.5, 0.8 * limit), _point(890.0, 0.9, 0.99 * limit)]
    hbm._raise_past_film(_curve_of(cubic, below), cubic)


def _stated_grid(h: int) -> int:
    """The FFT length the module documents: the smallest power of two ≥ 4(2H + 1), ≥ 64."""
    n = 64
    while n < 4 * (2 * h + 1):
        n *= 2
    return n


def _time_domain_residual(hb: HarmonicBalance, x: np.ndarray, om: float, h: int) -> float:
    """max |Ω²λ'' + 2ζ_dΩλ' + g(λ, Φ)/ω_n²| / (½(max − min) λ) on the grid twice the
    stated FFT length for h harmonics, with λ summed here from its cosines and sines."""
    m = 2 * _stated_grid(h)
    tau = 2.0 * math.pi * np.arange(m) / m
    k = np.arange(1, h + 1)[:, None]
    a, b = x[1 : 2 * h + 1 : 2, None], x[2 : 2 * h + 1 : 2, None]
    c, s = np.cos(k * tau), np.sin(k * tau)
    lam = x[0] + (a * c + b * s).sum(axis=0)
    d1 = (k * (b * c - a * s)).sum(axis=0)
    d2 = (-k * k * (a * c + b * s)).sum(axis=0)
    phi = hb.dc_V + hb.drive * hb.ac_V * np.sin(tau)
    g = np.asarray(hb.model.accel(lam, phi, hb.zeta)) / hb.omega_n**2
    r = om * om * d2 + 2.0 * hb.damping * om * d1 + g
    return float(np.abs(r).max() / (0.5 * (lam.max() - lam.min())))


@pytest.mark.parametrize("which", ["full", "cubic"])
def test_the_error_estimate_is_the_time_domain_residual_relative_to_the_amplitude(which, request):
    """The estimate against the equation of motion evaluated here, sample by sample: for
    a converged solution, for it truncated to fewer harmonics (on that size's grid), at a
    lowered drive fraction, and off the solution; outside the stretch domain it is inf."""
    model = request.getfixturevalue(which)
    om = 0.97
    hb, x = _solution(model, om, harmonics=16)
    assert hb.h == 16
    rng = np.random.default_rng(3)
    off = x + 1e-4 * rng.standard_normal(x.size)
    for drive in (1.0, 0.6):
        hb.drive = drive
        for y in (x, off):
            want = _time_domain_residual(hb, y, om, 16)
            assert hb.estimate(y, om) == pytest.approx(want, rel=1e-9)
            for h in (3, 7):
                assert hb.estimate(y, om, h) == pytest.approx(
                    _time_domain_residual(hb, y, om, h), rel=1e-9
                )
    hb.drive = 1.0
    assert hb.estimate(x, om, 3) > 1e3 * hb.estimate(x, om)  # truncation shows
    low, high = hb.start.limits
    for edge in (low, high):
        if math.isfinite(edge):
            outside = x.copy()
            outside[0] += edge - x[0] + (0.1 if edge == high else -0.1)
            assert hb.estimate(outside, om) == math.inf


class _ScriptedIterations:
    """`correct` as it is, reporting a scripted number of Newton iterations (None: a failed
    correction instead, `_Failed`, of the domain or not), and recording each call's
    predicted point and tangent and the solution it returned (None for a failure)."""

    def __init__(self, hb: HarmonicBalance, script: list, domain: bool = False) -> None:
        self.real, self.script, self.calls, self.domain = hb.correct, script, [], domain

    def __call__(self, y_pred, tangent, system=None):
        entry = self.script[len(self.calls) % len(self.script)]
        if entry is None:
            self.calls.append((y_pred.copy(), tangent.copy(), None))
            raise hbm._Failed("scripted failure", self.domain)
        y, _, t = self.real(y_pred, tangent, system)
        self.calls.append((y_pred.copy(), tangent.copy(), y.copy()))
        return y, entry, t


def _factor(iterations: int) -> float:
    """The documented step control: half again after an easy correction (≤ 3 Newton
    iterations), 0.7 after a hard one (> 6), unchanged between."""
    return 1.5 if iterations <= 3 else 0.7 if iterations > 6 else 1.0


SCRIPT = [3, 4, 6, 7, 2, 7, 5, 3, 6]


def test_the_frequency_continuation_s_step_follows_the_newton_iterations(cubic):
    """1 V AC (no resizes, max_dfreq lifted so only the step control sets the step): each
    predictor's arclength step is the last one times 1.5 (≤ 3 iterations), 1.0 (4–6) or
    0.7 (> 6), capped at step_max."""
    settings = HBSettings(max_dfreq=10.0, step=0.001, step_max=0.004, shrink=False)
    hb = HarmonicBalance(cubic, DC_V, 1.0, ZETA_D, settings)
    spy = _ScriptedIterations(hb, SCRIPT)
    hb.correct = spy
    to_hz = hb.omega_n / (2.0 * math.pi)
    curve = hbm._continue(hb, 0.9 * to_hz, 0.95 * to_hz)
    assert curve.status == "ok" and len(spy.calls) > len(SCRIPT)
    steps = []
    for i, (y_pred, t, _) in enumerate(spy.calls):
        y_prev = curve.points[0] if i == 0 else None
        base = (
            np.concatenate([y_prev.coefficients, [0.9]])
            if y_prev is not None
            else spy.calls[i - 1][2]
        )
        steps.append(float(t @ (y_pred - base)))
    assert steps[0] == pytest.approx(0.001, rel=1e-6)
    for i in range(1, len(steps)):
        want = min(settings.step_max, steps[i - 1] * _factor(SCRIPT[(i - 1) % len(SCRIPT)]))
        assert steps[i] == pytest.approx(want, rel=1e-6), i


def test_the_drive_continuation_s_step_follows_the_newton_iterations_and_its_cap(cubic):
    """The start-up's path in the drive fraction at 150 V AC and 0.85 f_n, with step_max
    lifted above DRIVE_STEP_MAX: each step is the last one times the documented factor, and
    never moves the drive fraction by more than DRIVE_STEP_MAX (the step is then
    0.25/|t_d|, t_d the tangent's drive component)."""
    settings = HBSettings(step=0.002, step_max=1.0, shrink=False)
    hb = HarmonicBalance(cubic, DC_V, AC_V, ZETA_D, settings)
    script = [4, 6, 7, 2] + [3] * 40
    spy = _ScriptedIterations(hb, script)
    hb.correct = spy
    x0 = np.zeros(hb.n)
    x0[0] = hb.start.stretch
    x = hb._raise_drive(0.85, x0)
    assert hb.estimate(x, 0.85) <= settings.residual_tol
    assert hb.h == 8  # no resize: every recorded point at one size
    capped, last = 0, 0.0
    for i, (y_pred, t, _) in enumerate(spy.calls):
        base = np.concatenate([x0, [0.0]]) if i == 0 else spy.calls[i - 1][2]
        step = float(t @ (y_pred - base))
        free = 0.002 if i == 0 else min(1.0, last * _factor(script[i - 1]))
        cap = hbm.DRIVE_STEP_MAX / abs(t[-1])
        assert step == pytest.approx(min(free, cap), rel=1e-6), i
        assert y_pred[-1] - base[-1] <= hbm.DRIVE_STEP_MAX * (1 + 1e-9)
        capped += cap < free
        last = step
    assert capped >= 1 and abs(spy.calls[-1][1][-1]) < 0.999  # the cap bound, off-axis


@pytest.mark.parametrize("cap", [8, 10])
def test_a_curve_that_needs_more_harmonics_than_allowed_stops_and_says_so(full, cap):
    """At most 8 (or 10) harmonics up the 800 V AC curve's large branch: the error estimate
    rises past the tolerance on the way (the default curve grows H there), the curve stops
    with status "no-convergence" and says how many harmonics left what residual; every
    point it kept meets the tolerance. (With 10 a step first grows H from 8, then fails:
    the curve goes on from its last node at that node's size.)"""
    settings = HBSettings(harmonics=8, max_harmonics=cap)
    curve = response_curve(full, DC_V, 800.0, 238.0, 250.0, ZETA_D, settings)
    assert curve.status == "no-convergence"
    assert re.fullmatch(
        rf"continuation stopped at [\d.]+ Hz: {cap} harmonics leave a residual of "
        r"\S+ \(tolerance 1e-06\) \(step below 1e-07\)",
        curve.message,
    )
    assert curve.points[-1].freq_hz < 250.0
    assert all(p.harmonics <= cap and p.residual <= 1e-6 for p in curve.points)
    assert {p.harmonics for p in curve.points} == ({8} if cap == 8 else {8, 10})


def test_an_unrefined_fold_lies_midway_between_its_two_nodes(full):
    """With `refine_folds` off the fold is the midpoint of the nodes around the stability
    change, in frequency and in amplitude."""
    curve = response_curve(
        full, DC_V, 800.0, 250.45, 250.2, ZETA_D, HBSettings(max_points=6, refine_folds=False)
    )
    (fold,) = curve.bifurcations
    pts = curve.points
    (q,) = [q for q in range(len(pts) - 1) if pts[q].stable != pts[q + 1].stable]
    a, b = pts[q], pts[q + 1]
    assert fold.kind == "fold"
    assert fold.freq_hz == pytest.approx(0.5 * (a.freq_hz + b.freq_hz), rel=1e-12)
    assert fold.amplitude == pytest.approx(0.5 * (a.amplitude + b.amplitude), rel=1e-12)


def test_the_resonance_method_reports_the_peak_its_stiffness_and_its_folds(cubic, monkeypatch):
    """`hb_resonance` on a peak with two folds and a warning (the peak search replaced by
    that answer): the frequency as found, the stiffness m ω² at the end mass and at the
    paper's actuator mass, the amplitude and stretch, the curve's warnings first, then one
    note naming Φ_AC, the damping, the largest H and every fold."""
    curve = replace(
        _curve_of(cubic, [_point(240.0, 0.2, 3.8), _point(242.0, 0.3, 3.9)]),
        bifurcations=(
            hbm.Bifurcation("fold", 241.256, 0.31),
            hbm.Bifurcation("period-doubling", 483.0, 0.05),
        ),
        warnings=("a warning of the curve",),
    )
    curve = replace(
        curve,
        points=tuple(replace(p, harmonics=h) for p, h in zip(curve.points, (12, 30), strict=True)),
    )
    seen = []

    def peak(model, dc_V, ac_V, damping, settings=None):
        seen.append((model, dc_V, ac_V, damping, settings))
        return hbm.HBPeak(241.5, 0.33, 3.61, curve)

    monkeypatch.setattr(hbm, "find_peak", peak)
    settings = HBSettings(max_points=77)
    op = hbm.OperatingPoint(dc_V=2150.0, ac_V=150.0, damping=0.05)
    res = hbm.hb_resonance(cubic, op, settings)
    assert seen == [(cubic, 2150.0, 150.0, 0.05, settings)]
    omega_sq = (2 * math.pi * 241.5) ** 2
    p = cubic.params
    assert (res.dc_V, res.method, res.model) == (2150.0, "harmonic-balance", cubic.name)
    assert res.frequency_hz == 241.5 and res.amplitude == 0.33 and res.stretch == 3.61
    assert res.stiffness_N_per_m == pytest.approx(p.end_mass_kg * omega_sq, rel=1e-12)
    assert res.stiffness_paper_N_per_m == pytest.approx(p.actuator_mass_kg * omega_sq, rel=1e-12)
    assert res.warnings == (
        "a warning of the curve",
        "harmonic balance: Φ_AC = 150 V, damping 0.05, up to 30 harmonics, amplitude 0.33, "
        "fold at 241.26 Hz, period-doubling at 483.00 Hz",
    )
    monkeypatch.setattr(
        hbm,
        "find_peak",
        lambda *a, **k: hbm.HBPeak(241.5, 0.33, 3.61, replace(curve, bifurcations=())),
    )
    assert hbm.hb_resonance(cubic, op).warnings[-1] == (
        "harmonic balance: Φ_AC = 150 V, damping 0.05, up to 30 harmonics, amplitude 0.33"
    )


@pytest.fixture(scope="module")
def peak150(cubic):
    return find_peak(cubic, DC_V, AC_V, ZETA_D)


def test_a_peak_inside_the_usual_band_carries_no_band_warning(cubic, peak150):
    """241 Hz ≈ 1.0 f_n: well inside 0.6–1.8 f_n, so no warning that it lies beyond."""
    assert peak150.freq_hz < 1.1 * hbm.start_state(cubic, DC_V).omega_n_rad_s / (2 * math.pi)
    assert not [w for w in peak150.curve.warnings if "search band" in w]


def _linear_harmonic(model, dc_V: float, ac_V: float, zeta_d: float, freq_hz: float) -> float:
    """|∂g/∂Φ| Φ_AC / |ω_n² − ω² + 2iζ_dω_nω|: the small-signal model's response at f, with
    ω_n² = ∂g/∂λ and ∂g/∂Φ by central differences of `accel` at the equilibrium."""
    from labrig.models import equilibrium

    eq = equilibrium(model, dc_V)
    g_phi = (
        float(model.accel(eq.stretch, dc_V + 1.0)) - float(model.accel(eq.stretch, dc_V - 1.0))
    ) / 2.0
    wn, w = math.sqrt(eq.stiffness_per_s2), 2 * math.pi * freq_hz
    return abs(g_phi) * ac_V / abs(wn * wn - w * w + 2j * zeta_d * wn * w)


@pytest.mark.parametrize("which", ["full", "cubic"])
def test_each_requested_frequency_is_solved_there_and_is_the_linear_frf(which, request):
    """1 V AC (the linear limit): every requested frequency gets one point, solved at
    exactly that frequency (whether it lies between two nodes, on a node inside the curve,
    or on its first node), satisfying the balance, its harmonic at f the small-signal
    model's frequency response and its mean the equilibrium."""
    from labrig.models import equilibrium

    model = request.getfixturevalue(which)
    lo, hi = 225.0, 255.0
    curve, _ = response_at(model, DC_V, 1.0, [lo, hi], 0.05)
    inner = curve.points[len(curve.points) // 2].freq_hz
    freqs = [lo, 231.7, inner, 241.3, 250.05, hi]
    again, samples = response_at(model, DC_V, 1.0, freqs[::-1], 0.05)
    assert [p.freq_hz for p in again.points] == [p.freq_hz for p in curve.points]
    assert again.bifurcations == () and again.warnings == () and again.status == "ok"
    hb = HarmonicBalance(model, DC_V, 1.0, 0.05)
    eq = equilibrium(model, DC_V)
    assert [s.freq_hz for s in samples] == freqs
    for s in samples:
        assert s.status == "ok" and s.message == ""
        (p,) = s.points
        assert p.freq_hz == pytest.approx(s.freq_hz, rel=1e-12)
        hb.resize(p.harmonics)
        om = 2 * math.pi * p.freq_hz / hb.omega_n
        assert np.abs(hb.residual(p.coefficients, om)).max() < 1e-12
        want = _linear_harmonic(model, DC_V, 1.0, 0.05, s.freq_hz)
        assert p.harmonic_f == pytest.approx(want, rel=2e-3)
        assert p.mean_stretch == pytest.approx(eq.stretch, abs=1e-3 * want)
        assert p.amplitude == pytest.approx(p.harmonic_f, rel=1e-2)
    with pytest.raises(hbm.ModelError, match="at least two frequencies"):
        response_at(model, DC_V, 1.0, [lo], 0.05)


def _integrated_multipliers(hb: HarmonicBalance, x: np.ndarray, om: float) -> np.ndarray:
    """The eigenvalues of the variational system's monodromy from scipy (rtol 1e-11), with
    λ(τ) summed here from the coefficients and k(τ) from the model's ∂g/∂λ at each τ."""
    from scipy.integrate import solve_ivp

    a0, a, b = x[0], x[1::2], x[2::2]
    k = np.arange(1, a.size + 1)

    def rhs(tau: float, y: np.ndarray) -> list[float]:
        lam = a0 + float(np.sum(a * np.cos(k * tau) + b * np.sin(k * tau)))
        phi = hb.dc_V + hb.ac_V * math.sin(tau)
        stiffness = float(hb.model.daccel(lam, phi, hb.zeta)) / hb.omega_n**2
        return [y[1], -(stiffness * y[0] + 2.0 * hb.damping * om * y[1]) / om**2]

    cols = [
        solve_ivp(rhs, (0.0, 2 * math.pi), e, rtol=1e-11, atol=1e-13).y[:, -1] for e in np.eye(2)
    ]
    return np.linalg.eigvals(np.column_stack(cols))


def test_the_multipliers_on_both_sides_of_a_fold_match_an_integrated_monodromy_closely(full):
    """The 800 V AC lower fold, 1024 sub-intervals: the exponential midpoint rule's error
    is second order, ≈ 1e-6 here, so each multiplier of a stable and of an unstable point
    agrees with scipy's to 5e-6 (λ sampled off the midpoints, half a step from Φ, is
    first order: 3e-5)."""
    curve = response_curve(full, DC_V, 800.0, 250.45, 250.2, ZETA_D, HBSettings(max_points=6))
    stable, unstable = curve.points[0], curve.points[-1]
    assert stable.stable and not unstable.stable
    for p in (stable, unstable):
        hb = HarmonicBalance(
            full, DC_V, 800.0, ZETA_D, HBSettings(floquet_steps=1024), harmonics=p.harmonics
        )
        om = 2 * math.pi * p.freq_hz / hb.omega_n
        (fl,) = hb.floquet(p.coefficients, np.array([om]))
        want = sorted(_integrated_multipliers(hb, p.coefficients, om), key=lambda z: z.real)
        got = sorted(fl.mu, key=lambda z: z.real)
        np.testing.assert_allclose(got, want, rtol=0, atol=5e-6, err_msg=f"{p.freq_hz} Hz")


@pytest.mark.parametrize(
    ("start_hz", "stop_hz"),
    [(240.0, 240.0), (-1.0, 240.0), (240.0, 0.0), (math.nan, 240.0), (240.0, math.inf)],
)
def test_a_meaningless_frequency_range_is_refused_with_its_values(cubic, start_hz, stop_hz):
    with pytest.raises(hbm.ModelError) as refused:
        response_curve(cubic, DC_V, AC_V, start_hz, stop_hz, ZETA_D)
    assert str(refused.value) == (
        f"frequency range {start_hz!r}..{stop_hz!r} Hz must be two different positive numbers"
    )


@pytest.mark.parametrize("call", ["curve", "at", "peak"])
def test_no_drive_or_a_drive_that_is_not_a_number_is_refused(cubic, call):
    run = {
        "curve": lambda ac: response_curve(cubic, DC_V, ac, 230.0, 250.0, ZETA_D),
        "at": lambda ac: response_at(cubic, DC_V, ac, [230.0, 250.0], ZETA_D),
        "peak": lambda ac: find_peak(cubic, DC_V, ac, ZETA_D),
    }[call]
    for ac in (math.nan, math.inf, -math.inf):
        with pytest.raises(hbm.ModelError) as refused:
            run(ac)
        assert str(refused.value) == f"AC amplitude {ac!r} V is not a finite number"
    with pytest.raises(hbm.ModelError) as refused:
        run(0.0)
    assert str(refused.value) == (
        "cubic model: Φ_AC = 0 V: nothing drives a response, so harmonic balance has no peak "
        "to find (the small-signal frequency is the Φ_AC → 0 limit)"
    )


@pytest.mark.parametrize(
    ("settings", "first", "steps"),
    [
        (HBSettings(max_points=3), "the stretch left the model's domain", 3),
        (HBSettings(max_iter=1, max_points=5), "Newton did not converge at Ω = 0.85", 5),
    ],
)
def test_a_start_that_fails_both_ways_says_why_each_failed(full, settings, first, steps):
    """15 kV + 2 kV AC at 0.85 f_n: Newton from the equilibrium leaves the domain (or, one
    iteration allowed, does not converge), and a path in Φ_AC allowed a few steps cannot
    reach the full drive; the error names the frequency (0.85 × the small-signal f_n), both
    reasons and the furthest drive reached (none with one Newton iteration per step)."""
    from labrig.models import small_signal

    hb = HarmonicBalance(full, 15000.0, 2000.0, ZETA_D, settings)
    with pytest.raises(hbm.NoConvergenceError) as failed:
        hb.initial(0.85)
    f_hz = 0.85 * small_signal(full, 15000.0).frequency_hz
    m = re.fullmatch(
        rf"harmonic balance \(full\): no periodic solution at {f_hz:.4g} Hz, neither from the "
        rf"equilibrium \({re.escape(first)}\) nor by continuation in Φ_AC "
        rf"\(the path in Φ_AC did not reach the full drive in {steps} steps \(the furthest: "
        r"([\d.]+) V\)\)",
        str(failed.value),
    )
    assert m and 0.0 <= float(m.group(1)) < 2000.0
    assert (float(m.group(1)) == 0.0) == (settings.max_iter == 1)
    assert hb.drive == 1.0


@pytest.mark.parametrize("cap", [8, 10])
def test_a_curve_whose_start_needs_more_harmonics_than_allowed_is_no_solution(full, cap):
    """On the 800 V AC large branch at 250 Hz at most 8 (or 10) harmonics: Newton from rest
    leaves the domain, the path in Φ_AC gets to a drive below 800 V and cannot go on within
    the cap, and the error says both (with 8 the drive where it stopped is the furthest; with
    10, where a step that grew H and then failed went back to its last point's size, the
    path had turned back a little)."""
    with pytest.raises(hbm.NoConvergenceError) as failed:
        response_curve(full, DC_V, 800.0, 250.0, 251.0, ZETA_D, HBSettings(max_harmonics=cap))
    m = re.fullmatch(
        r"harmonic balance \(full\): no periodic solution at 250 Hz, neither from the "
        r"equilibrium \(the stretch left the model's domain\) nor by continuation in Φ_AC "
        rf"\({cap} harmonics leave a residual of \S+ \(tolerance 1e-06\), at ([\d.]+) V \(the "
        r"furthest: ([\d.]+) V\)\)",
        str(failed.value),
    )
    assert m and 0.0 < float(m.group(1)) <= float(m.group(2)) < 800.0
    assert (m.group(1) == m.group(2)) == (cap == 8)  # with 10 the path had turned back a bit


def test_a_curve_leaving_the_model_s_valid_range_says_so_with_its_stretches(cubic):
    """The cubic fit holds on [2.08, 5.65]: 1200 V AC swings the film below it (warned,
    with the curve's own extreme stretches), 800 V AC at 244 Hz stays inside (no warning)."""
    vlo, vhi = cubic.valid_range()
    wide = response_curve(cubic, DC_V, 1200.0, 250.0, 251.0, ZETA_D)
    lo = min(p.min_stretch for p in wide.points)
    hi = max(p.max_stretch for p in wide.points)
    assert lo < vlo and hi < vhi
    assert wide.warnings == (
        f"cubic model: stretch {lo:.4g}..{hi:.4g} leaves its valid range [{vlo:.4g}, {vhi:.4g}]",
    )
    inside = response_curve(cubic, DC_V, 800.0, 244.0, 245.0, ZETA_D)
    assert min(p.min_stretch for p in inside.points) > vlo and inside.warnings == ()


# -- the small pieces, each against its docstring's statement ------------------------------


def test_newton_s_convergence_test_is_the_step_or_its_quadratic_prediction():
    """Converged: the step below `tol`, or (with a previous step, the step below 1e-4) the
    next step predicted below it, step²/previous < tol; every edge strict."""
    tol = 1e-10
    assert hbm._converged(0.9e-10, math.inf, tol)
    assert not hbm._converged(1e-10, math.inf, tol)  # exactly tol: not below it
    assert not hbm._converged(5e-8, math.inf, tol)  # a first step proves nothing
    assert hbm._converged(5e-8, 1e-4, tol)  # 2.5e-15 / 1e-4 = 2.5e-11 < tol
    # step²/previous exactly the tolerance (powers of two: no rounding): not below it
    assert not hbm._converged(2.0**-20, 2.0**-10, 2.0**-30)
    assert hbm._converged(2.0**-20, 2.0**-10 * 1.001, 2.0**-30)
    assert not hbm._converged(1e-4, 1e6, tol)  # not small yet, whatever the ratio
    assert hbm._converged(0.99e-4, 1e6, tol)


def test_the_wave_s_extremum_is_the_vertex_of_the_parabola_through_three_samples():
    """A sampled parabola: its vertex exactly, for a maximum and a minimum, at the array's
    wrap-around too (periodic samples); a flat wave gives the sample itself."""
    t = np.arange(40.0)
    for t0 in (10.3, 17.5, 39.2, 0.4):
        dist = (t - t0 + 20.0) % 40.0 - 20.0  # periodic distance to the vertex
        assert hbm._extremum(2.0 - 0.01 * dist**2, True) == pytest.approx(2.0, abs=1e-12)
        assert hbm._extremum(-3.0 + 0.02 * dist**2, False) == pytest.approx(-3.0, abs=1e-12)
    assert hbm._extremum(np.full(40, 1.5), True) == 1.5
    assert hbm._extremum(np.full(40, -1.5), False) == -1.5


def test_a_trial_point_s_first_guess_is_the_quadratic_through_the_three_nearest():
    """Solutions on a quadratic in the chord parameter: the guess is that quadratic at s,
    from the three known solutions nearest s (a far one, off the quadratic, is not used)."""

    def q(s: float) -> np.ndarray:
        return np.array([1.0 + 2.0 * s - 3.0 * s * s, -s * s, 0.5 * s])

    known = {0.0: q(0.0), 0.3: q(0.3), 0.5: q(0.5), 1.0: q(1.0) + 7.0}
    for s in (0.1, 0.25, 0.4, 0.45):
        np.testing.assert_allclose(hbm._interpolated(known, s), q(s), rtol=0, atol=1e-12)
    near_far = {0.5: q(0.5), 0.8: q(0.8), 1.0: q(1.0), 0.0: q(0.0) + 7.0}
    np.testing.assert_allclose(hbm._interpolated(near_far, 0.9), q(0.9), rtol=0, atol=1e-12)


def test_the_single_precision_factors_solve_a_x_equal_b_not_its_transpose():
    rng = np.random.default_rng(11)
    a = rng.standard_normal((7, 7)) + 7.0 * np.eye(7)
    a[0, 6] = 30.0  # far from symmetric
    b = rng.standard_normal((7, 2))
    lu = hbm._factor(a)
    x = hbm._back(lu, b)
    assert x.dtype == np.float64 and x.shape == (7, 2)
    np.testing.assert_allclose(a @ x, b, atol=1e-5)
    np.testing.assert_allclose(a @ hbm._back(lu, b[:, 0]), b[:, 0], atol=1e-5)
    np.testing.assert_allclose(hbm._solve(a, b[:, 1]), np.linalg.solve(a, b[:, 1]), rtol=1e-12)
    singular = a.copy()
    singular[3] = 0.0
    with pytest.raises(hbm._Failed, match=r"^singular Jacobian$"):
        hbm._factor(singular)
    with pytest.raises(hbm._Failed, match=r"^singular Jacobian$"):
        hbm._solve(singular, b[:, 0])
    with pytest.raises(hbm._Failed, match=r"^non-finite Newton step$"):
        hbm._back(lu, np.full(7, np.inf))
    with pytest.raises(hbm._Failed, match=r"^non-finite Newton step$"):
        hbm._solve(np.diag([1.0, 1e-320]), np.array([1.0, 1e10]))


def test_a_tangent_is_normalised_and_points_along_the_previous_one():
    t = np.array([3.0, -4.0, 0.0])
    np.testing.assert_allclose(hbm._oriented(t, np.array([1.0, 0.0, 0.0])), [0.6, -0.8, 0.0])
    np.testing.assert_allclose(hbm._oriented(t, np.array([-1.0, 0.0, 0.0])), [-0.6, 0.8, 0.0])
    # at right angles to the previous one it is kept as it is
    np.testing.assert_allclose(hbm._oriented(t, np.array([0.0, 0.0, 1.0])), [0.6, -0.8, 0.0])


def test_synthesis_projection_and_derivatives_are_the_fourier_series(cubic):
    """λ(τ) = a0 + Σ a_k cos kτ + b_k sin kτ summed here: `synth` at any sample count,
    `project` back to the coefficients, `deriv1`/`deriv2` the series' derivatives, `fit`
    padding with zeros and truncating, the drive Φ = Φ_DC + d Φ_AC sin τ on the grid."""
    hb = HarmonicBalance(cubic, DC_V, AC_V, ZETA_D, harmonics=5)
    rng = np.random.default_rng(5)
    x = rng.standard_normal(hb.n)
    k = np.arange(1, 6)[:, None]
    for m in (hb.N, 100, 256):
        tau = 2 * math.pi * np.arange(m) / m
        c, s = np.cos(k * tau), np.sin(k * tau)
        a, b = x[1::2, None], x[2::2, None]
        lam = x[0] + (a * c + b * s).sum(axis=0)
        np.testing.assert_allclose(hb.synth(x, m), lam, atol=1e-12)
    tau = hb.tau
    np.testing.assert_allclose(tau, 2 * math.pi * np.arange(hb.N) / hb.N, atol=1e-15)
    c, s = np.cos(k * tau), np.sin(k * tau)
    a, b = x[1::2, None], x[2::2, None]
    lam = x[0] + (a * c + b * s).sum(axis=0)
    np.testing.assert_allclose(hb.project(lam), x, atol=1e-12)
    d1 = (k * (b * c - a * s)).sum(axis=0)
    d2 = (-k * k * (a * c + b * s)).sum(axis=0)
    np.testing.assert_allclose(hb.synth(hb.deriv1(x)), d1, atol=1e-11)
    np.testing.assert_allclose(hb.synth(hb.deriv2(x)), d2, atol=1e-10)
    np.testing.assert_array_equal(hb.fit(x[:5]), np.concatenate([x[:5], np.zeros(6)]))
    np.testing.assert_array_equal(hb.fit(np.arange(15.0)), np.arange(11.0))
    hb.drive = 0.4
    np.testing.assert_allclose(hb.phi, DC_V + 0.4 * AC_V * np.sin(tau), atol=1e-9)


def test_a_point_reports_its_harmonics_mean_and_state_at_phase_zero(cubic):
    """A solution's point: |harmonic| at f and at 2f, the mean a0, ½(max − min) of λ, and
    its state at ωt = 0, λ(0) = a0 + Σ a_k and dλ/dt(0) = ω Σ k b_k; with one harmonic
    there is no 2f."""
    for h in (1, 6):
        hb, x = _solution(cubic, 0.95, harmonics=h)
        assert hb.h == h
        p = hb.point(np.concatenate([x, [0.95]]))
        assert p.harmonic_f == pytest.approx(math.hypot(x[1], x[2]), rel=1e-12)
        assert p.harmonic_2f == (pytest.approx(math.hypot(x[3], x[4]), rel=1e-12) if h > 1 else 0.0)
        assert p.mean_stretch == x[0] and p.harmonics == h
        wave = hb.synth(x, 1 << 16)
        assert p.max_stretch == pytest.approx(wave.max(), abs=1e-9)
        assert p.min_stretch == pytest.approx(wave.min(), abs=1e-9)
        assert p.amplitude == pytest.approx(0.5 * (wave.max() - wave.min()), abs=1e-9)
        assert p.freq_hz == pytest.approx(0.95 * hb.omega_n / (2 * math.pi), rel=1e-12)
        assert p.residual == pytest.approx(hb.estimate(x, 0.95), rel=1e-12)
        k = np.arange(1, h + 1)
        lam0, rate0 = p.state_at_phase_zero()
        assert lam0 == pytest.approx(x[0] + x[1::2].sum(), rel=1e-12)
        assert rate0 == pytest.approx(0.95 * hb.omega_n * (k * x[2::2]).sum(), rel=1e-12)


def test_past_the_peak_means_above_it_in_frequency_and_below_half_its_amplitude():
    assert hbm._beyond([0.1, 1.0, 0.49], [1.0, 2.0, 3.0])
    assert not hbm._beyond([0.1, 1.0, 0.5], [1.0, 2.0, 3.0])  # exactly half: not below
    assert not hbm._beyond([0.1, 1.0, 0.4], [1.0, 2.0, 1.5])  # back below the peak's f
    assert not hbm._beyond([0.1, 0.4, 1.0], [1.0, 2.0, 3.0])  # the maximum is the last
    assert not hbm._beyond([0.1, 1.0, 0.4], [1.0, 2.0, 2.0])  # not above it


def test_a_failed_curve_s_error_says_where_it_got(cubic):
    """`_raise_for`: a stretch-limit curve is a StretchLimitError, any other failure a
    NoConvergenceError; both name the drive and the curve's message, and with f_n the
    largest amplitude (where, in f_n), the curve's end and its largest stretch."""
    pts = [_point(240.0, 0.2, 3.8), _point(480.0, 0.9, 4.4), _point(600.0, 0.5, 4.1)]
    curve = _curve_of(cubic, pts, "stretch-limit", "continuation stopped at 600 Hz: x")
    with pytest.raises(StretchLimitError) as caught:
        hbm._raise_for(curve, 240.0)
    assert str(caught.value) == (
        f"harmonic balance ({cubic.name}) at 20000 V DC, 1000 V AC: the response reaches the "
        "stretch limit; continuation stopped at 600 Hz: x; largest amplitude 0.9 at 480 Hz "
        "(at 2 f_n); the curve ends at 600 Hz (2.5 f_n) with stretch up to 4.4"
    )
    climbing = _curve_of(cubic, pts[:2], "no-convergence", "stopped after 2 points")
    with pytest.raises(hbm.NoConvergenceError) as caught:
        hbm._raise_for(climbing, 240.0)
    assert str(caught.value) == (
        f"harmonic balance ({cubic.name}) at 20000 V DC, 1000 V AC: stopped after 2 points; "
        "largest amplitude 0.9 at 480 Hz (at the curve's end, still climbing); the curve ends "
        "at 480 Hz (2 f_n) with stretch up to 4.4"
    )
    with pytest.raises(hbm.NoConvergenceError) as caught:
        hbm._raise_for(climbing)
    assert str(caught.value).endswith("1000 V AC: stopped after 2 points")
    assert hbm._so_far(_curve_of(cubic, []), 240.0) == "no solution on the curve"


def test_a_period_doubling_lies_midway_between_its_nodes_and_is_warned_of(cubic):
    """1000 V AC at ζ_d = 0.002 across the parametric tongue at 2 f_n (the damped Mathieu
    instability, test_hb_period_doubling.py): two period doublings, each left at the
    midpoint of the nodes around its stability change (only folds are refined), centred on
    2 f_n, and the one warning that the f/2 response is not followed."""
    from labrig.models import small_signal

    f_n = small_signal(cubic, DC_V).frequency_hz
    curve = response_curve(cubic, DC_V, 1000.0, 2 * f_n - 5.0, 2 * f_n + 5.0, 0.002)
    pts = curve.points
    changes = [q for q in range(len(pts) - 1) if pts[q].stable != pts[q + 1].stable]
    assert [b.kind for b in curve.bifurcations] == ["period-doubling"] * 2 and len(changes) == 2
    for b, q in zip(curve.bifurcations, changes, strict=True):
        assert b.freq_hz == pytest.approx(0.5 * (pts[q].freq_hz + pts[q + 1].freq_hz), rel=1e-12)
        assert b.amplitude == pytest.approx(
            0.5 * (pts[q].amplitude + pts[q + 1].amplitude), rel=1e-12
        )
    centre = 0.5 * sum(b.freq_hz for b in curve.bifurcations)
    assert centre == pytest.approx(2 * f_n, rel=2e-3)
    assert curve.warnings == (
        "period doubling: beyond it the steady response has an f/2 component that a period-1 "
        "harmonic balance does not follow",
    )


def test_the_discretised_problem_is_set_up_at_the_drive_s_equilibrium(cubic):
    """ω_n and the dashpot state are the start's (the small-signal model's ω_n at Φ_DC), the
    residual scaled by 1/ω_n², the full drive applied, H the settings' (or the one asked);
    a negative damping ratio is refused."""
    from labrig.models import small_signal

    hb = HarmonicBalance(cubic, 2150, 150, 0.05)
    start = hbm.start_state(cubic, 2150.0)
    assert (hb.dc_V, hb.ac_V, hb.damping, hb.drive) == (2150.0, 150.0, 0.05, 1.0)
    assert isinstance(hb.dc_V, float) and isinstance(hb.ac_V, float)
    assert hb.omega_n == start.omega_n_rad_s and hb.zeta == start.zeta
    assert hb.omega_n == pytest.approx(
        2 * math.pi * small_signal(cubic, 2150.0).frequency_hz, rel=1e-9
    )
    assert hb.scale == pytest.approx(hb.omega_n**-2, rel=1e-15)
    assert hb.settings == HBSettings() and hb.h == 8 and hb.n == 17 and hb.N == 128
    settings = HBSettings(harmonics=5)
    assert HarmonicBalance(cubic, 2150.0, 150.0, 0.05, settings).h == 5
    assert HarmonicBalance(cubic, 2150.0, 150.0, 0.05, settings, harmonics=11).h == 11
    with pytest.raises(hbm.ModelError, match=r"damping ratio -0.01 must be a finite number >= 0"):
        HarmonicBalance(cubic, 2150.0, 150.0, -0.01)


def test_points_of_mixed_sizes_keep_their_order_and_own_multipliers(cubic):
    """Nodes at 6 and 9 harmonics given together: each point is the one it would be alone
    (its size, its Floquet pair), in the order given, and the object keeps its size."""
    hb6, x6 = _solution(cubic, 0.95, harmonics=6)
    hb9, x9 = _solution(cubic, 1.02, harmonics=9)
    alone = [hb6.point(np.concatenate([x6, [0.95]])), hb9.point(np.concatenate([x9, [1.02]]))]
    hb = HarmonicBalance(cubic, DC_V, AC_V, ZETA_D, harmonics=7)
    nodes = []
    for h, y in ((9, np.concatenate([x9, [1.02]])), (6, np.concatenate([x6, [0.95]]))):
        hb.resize(h)
        nodes.append(hb.node(y))
    hb.resize(7)
    together = hb.points(nodes)
    assert hb.h == 7 and hb.n == 15
    for got, want in zip(together, alone[::-1], strict=True):
        assert got.harmonics == want.harmonics and got.freq_hz == want.freq_hz
        np.testing.assert_allclose(got.floquet.mu, want.floquet.mu, rtol=1e-12, atol=1e-14)
        np.testing.assert_array_equal(got.coefficients, want.coefficients)


def _steps_taken(spy: _ScriptedIterations, start: np.ndarray) -> list[float]:
    """Each call's arclength step: its prediction from the last solution, along its tangent."""
    steps, base = [], start
    for y_pred, t, y in spy.calls:
        steps.append(float(t @ (y_pred - base)))
        base = base if y is None else y
    return steps


def _documented_steps(script: list, n: int, step: float, step_max: float) -> list[float]:
    """The steps the documented control takes: after a success the last step times its
    factor (capped at step_max), after a failure half the failed step."""
    out, ds = [], step
    for i in range(n):
        out.append(ds)
        entry = script[i % len(script)]
        ds = ds / 2.0 if entry is None else min(step_max, ds * _factor(entry))
    return out


FAILING = [None, None, 3, 3, 3, 4, 3, 2, 7, 6, None, 3, 3, 3]


def test_a_failed_step_is_retried_at_half_its_length_in_both_continuations(cubic):
    """1 V AC, no resizes, no cap from max_dfreq: a failed correction halves the step and
    retries from the same solution; successes follow the iteration rule."""
    settings = HBSettings(max_dfreq=10.0, step=0.002, step_max=0.004, shrink=False)
    hb = HarmonicBalance(cubic, DC_V, 1.0, ZETA_D, settings)
    hb.correct = spy = _ScriptedIterations(hb, FAILING)
    to_hz = hb.omega_n / (2.0 * math.pi)
    curve = hbm._continue(hb, 0.9 * to_hz, 0.95 * to_hz)
    assert curve.status == "ok" and len(spy.calls) > len(FAILING)
    start = np.concatenate([curve.points[0].coefficients, [0.9]])
    got = _steps_taken(spy, start)
    want = _documented_steps(FAILING, len(got), 0.002, 0.004)
    np.testing.assert_allclose(got, want, rtol=1e-6)
    # the drive's path, at a small drive (its cap 0.25/|t_d| never binds)
    hb = HarmonicBalance(cubic, DC_V, 1.0, ZETA_D, replace(settings, step_max=0.05))
    hb.correct = spy = _ScriptedIterations(hb, FAILING)
    x0 = np.zeros(hb.n)
    x0[0] = hb.start.stretch
    hb._raise_drive(0.9, x0)
    got = _steps_taken(spy, np.concatenate([x0, [0.0]]))
    np.testing.assert_allclose(got, _documented_steps(FAILING, len(got), 0.002, 0.05), rtol=1e-6)


@pytest.mark.parametrize("domain", [False, True])
def test_a_continuation_gives_up_once_the_halved_step_is_below_step_min(cubic, domain):
    """Every correction failing from a step of 2^-9 with step_min 2^-10: the halved step
    2^-10 is not below step_min and is tried; the next, 2^-11, is, and the curve stops with
    the failure's status (the stretch limit for a failure of the domain) and message; the
    drive's path raises it with where it was and the furthest drive (0 V)."""
    settings = HBSettings(step=2.0**-9, step_min=2.0**-10)
    hb = HarmonicBalance(cubic, DC_V, 1.0, ZETA_D, settings)
    hb.correct = spy = _ScriptedIterations(hb, [None], domain)
    to_hz = hb.omega_n / (2.0 * math.pi)
    curve = hbm._continue(hb, 0.9 * to_hz, 0.95 * to_hz)
    assert len(spy.calls) == 2 and len(curve.points) == 1
    assert curve.status == ("stretch-limit" if domain else "no-convergence")
    assert curve.message == (
        f"continuation stopped at {0.9 * to_hz:.5g} Hz: scripted failure (step below 0.000976562)"
    )
    hb = HarmonicBalance(cubic, DC_V, 1.0, ZETA_D, settings)
    hb.correct = spy = _ScriptedIterations(hb, [None], domain)
    x0 = np.zeros(hb.n)
    x0[0] = hb.start.stretch
    with pytest.raises(hbm._Failed) as failed:
        hb._raise_drive(0.9, x0)
    assert len(spy.calls) == 2
    assert str(failed.value) == "scripted failure, at 0 V (the furthest: 0 V)"
    assert failed.value.domain is domain


def test_a_fold_at_the_curve_s_last_node_is_left_at_the_midpoint(full):
    """The curve of the refined-fold test stopped one node earlier, at the turning node
    itself: nothing past the turn brackets the fold, so it stays the midpoint of the nodes
    around the stability change."""
    curve = response_curve(full, DC_V, 800.0, 250.45, 250.2, ZETA_D, HBSettings(max_points=5))
    f = [p.freq_hz for p in curve.points]
    assert int(np.argmin(f)) == len(f) - 1
    (fold,) = curve.bifurcations
    a, b = curve.points[-2], curve.points[-1]
    assert a.stable and not b.stable and fold.kind == "fold"
    assert fold.freq_hz == pytest.approx(0.5 * (a.freq_hz + b.freq_hz), rel=1e-12)
    assert fold.amplitude == pytest.approx(0.5 * (a.amplitude + b.amplitude), rel=1e-12)


def test_a_requested_frequency_whose_solve_fails_falls_back_to_a_node_there(cubic, monkeypatch):
    """Every solve at a requested frequency failing (the point's measures raise): a
    frequency within 1e-9 of a node (on either side of it) gets that node, one between
    nodes gets no point, status "no-convergence" and the reason, the curve being fine."""
    curve, _ = response_at(cubic, DC_V, 1.0, [225.0, 255.0], 0.05)
    nodes = curve.points
    k = len(nodes) // 2

    def fails(self, y):
        raise hbm._Failed("scripted failure")

    monkeypatch.setattr(HarmonicBalance, "point", fails)
    between = 0.5 * (nodes[k].freq_hz + nodes[k + 1].freq_hz)
    freqs = [225.0, nodes[k].freq_hz * (1 + 5e-10), between, nodes[-1].freq_hz]
    again, samples = response_at(cubic, DC_V, 1.0, freqs, 0.05)
    assert again.status == "ok" and len(again.points) == len(nodes)
    first, on_node, off, last = samples
    assert [p.freq_hz for p in first.points] == [nodes[0].freq_hz]
    assert [p.freq_hz for p in on_node.points] == [nodes[k].freq_hz]
    assert [p.freq_hz for p in last.points] == [nodes[-1].freq_hz]
    assert (off.points, off.status, off.message) == (
        (),
        "no-convergence",
        "no solution found at this frequency",
    )


def test_a_model_offering_only_the_protocol_gets_the_analytic_jacobian_too():
    """The Jacobian from `accel` and `daccel` evaluated apart (no one-pass shortcut) at a
    crept dashpot state against central differences of the residual: ∂g/∂λ at the
    start's own ζ and drive."""
    from labrig.models import FullModel
    from labrig.models.creep import zeta_after

    from .test_hb_start import _ProtocolOnly

    full = FullModel(load_actuator())
    crept = float(zeta_after(full, 3500.0, 60.0)[0])
    model = _ProtocolOnly(full)
    start = hbm.start_state(model, 2000.0, zeta=crept)
    hb = HarmonicBalance(model, 2000.0, 600.0, ZETA_D, start=start, harmonics=6)
    rng = np.random.default_rng(2)
    x = np.zeros(hb.n)
    x[0] = start.stretch
    x[1:] = 0.05 * rng.standard_normal(hb.n - 1)
    om = 0.93
    _, big = hb.bordered(x, om, np.zeros(hb.n + 1))
    jx = np.empty((hb.n, hb.n))
    for j in range(hb.n):
        up, down = x.copy(), x.copy()
        up[j] += 1e-6
        down[j] -= 1e-6
        jx[:, j] = (hb.residual(up, om) - hb.residual(down, om)) / 2e-6
    assert np.abs(big[: hb.n, : hb.n] - jx).max() < 1e-6 * np.abs(jx).max()


def test_a_range_starting_below_one_hertz_is_a_range(cubic):
    """Any positive start is allowed: 0.5 Hz (the quasi-static response) is followed."""
    curve = response_curve(cubic, DC_V, AC_V, 0.5, 300.0, ZETA_D, HBSettings(max_points=2))
    assert curve.status == "no-convergence" and len(curve.points) == 2
    assert curve.points[0].freq_hz == pytest.approx(0.5, rel=1e-12)


def test_a_peak_search_stopped_early_says_how_far_its_curve_got(cubic):
    """Five points allowed: the search's curve stops climbing at 0.85 f_n's side of the
    peak; the error names why, and then the largest amplitude, the curve's end in f_n and
    its largest stretch."""
    with pytest.raises(hbm.NoConvergenceError) as failed:
        find_peak(cubic, DC_V, AC_V, ZETA_D, HBSettings(max_points=5))
    text = str(failed.value)
    assert text.startswith(
        f"harmonic balance ({cubic.name}) at 2150 V DC, 150 V AC: stopped after 5 points; "
        "largest amplitude "
    )
    assert re.search(
        r"\(at the curve's end, still climbing\); the curve ends at [\d.]+ Hz "
        r"\(0\.\d+ f_n\) with stretch up to [\d.]+$",
        text,
    )


class _GrowsThenFails:
    """`converge_harmonics` as it is, except that on its `at`-th call it grows H by four
    and then fails (as a solve at the larger size that does not converge would)."""

    def __init__(self, hb: HarmonicBalance, at: int) -> None:
        self.hb, self.real, self.at, self.count = hb, hb.converge_harmonics, at, 0

    def __call__(self, y):
        self.count += 1
        if self.count == self.at:
            self.hb.resize(self.hb.h + 4)
            raise hbm._Failed("scripted failure after a resize")
        return self.real(y)


def test_a_step_that_fails_after_growing_h_resumes_at_the_last_node_s_size(cubic):
    """1 V AC (8 harmonics throughout): the third step grows H, then fails; both
    continuations go back to the size of their last solution, retry at half the step and
    reach their end with every point at 8 harmonics."""
    hb = HarmonicBalance(cubic, DC_V, 1.0, ZETA_D, HBSettings(shrink=False))
    hb.converge_harmonics = spy = _GrowsThenFails(hb, 3)
    to_hz = hb.omega_n / (2.0 * math.pi)
    curve = hbm._continue(hb, 0.9 * to_hz, 0.95 * to_hz)
    assert spy.count > 3 and curve.status == "ok"
    assert {p.harmonics for p in curve.points} == {8} and hb.h == 8
    hb = HarmonicBalance(cubic, DC_V, 1.0, ZETA_D, HBSettings(shrink=False))
    hb.converge_harmonics = spy = _GrowsThenFails(hb, 3)
    x0 = np.zeros(hb.n)
    x0[0] = hb.start.stretch
    x = hb._raise_drive(0.9, x0)
    assert spy.count > 3 and hb.h == 8 and x.size == 17
    assert hb.estimate(x, 0.9) <= hb.settings.residual_tol


def test_a_search_whose_curve_never_turns_over_names_the_band_in_hertz(cubic, monkeypatch):
    """The search's curve (replaced by one still climbing at its end) has no peak: the
    error names the band from 0.6 f_n to `peak_band_max` f_n in hertz and in f_n."""
    f_n = hbm.start_state(cubic, DC_V).omega_n_rad_s / (2 * math.pi)
    climbing = _curve_of(
        cubic, [_point(f * f_n, a, 3.9) for f, a in ((0.85, 0.1), (1.3, 0.2), (1.8, 0.3))]
    )

    def followed(hb, start_hz, stop_hz, past_peak=False, limit=hbm.SEARCH_LIMITS[1]):
        return climbing

    monkeypatch.setattr(hbm, "_continue", followed)
    with pytest.raises(hbm.NoConvergenceError) as refused:
        find_peak(cubic, DC_V, AC_V, ZETA_D, HBSettings(peak_band_max=2.5))
    assert str(refused.value).startswith(
        f"harmonic balance ({cubic.name}): no resonance peak between {0.6 * f_n:.4g} and "
        f"{2.5 * f_n:.4g} Hz (0.6–2.5 f_n); largest amplitude 0.3 at "
    )


def test_an_undamped_response_is_the_default(cubic):
    """Damping defaults to 0 (the undamped resonator) for a curve and for requested
    frequencies: the same points as with 0 given, well below the resonance."""
    curve, samples = response_at(cubic, DC_V, 1.0, [200.0, 205.0])
    _, given = response_at(cubic, DC_V, 1.0, [200.0, 205.0], 0.0)
    assert curve.damping == 0.0
    for a, b in zip(samples, given, strict=True):
        assert a.points[0].harmonic_f == pytest.approx(b.points[0].harmonic_f, rel=1e-12)
    alone = response_curve(cubic, DC_V, 1.0, 200.0, 205.0)
    assert alone.damping == 0.0 and alone.points[-1].harmonic_f == pytest.approx(
        response_curve(cubic, DC_V, 1.0, 200.0, 205.0, 0.0).points[-1].harmonic_f, rel=1e-12
    )


def test_a_stretch_outside_the_domain_is_a_failure_of_the_domain(full):
    """`samples` refuses a waveform leaving the model's stretch domain (or not finite) with
    a failure marked as the domain's: what a curve reports as the stretch limit."""
    hb = HarmonicBalance(full, DC_V, AC_V, ZETA_D)
    low, high = hb.start.limits
    for a0 in (high + 0.01, low - 0.01, math.nan):
        x = np.zeros(hb.n)
        x[0] = a0
        with pytest.raises(hbm._Failed, match=r"^the stretch left the model's domain$") as failed:
            hb.samples(x)
        assert failed.value.domain is True
    x = np.zeros(hb.n)
    x[0] = hb.start.stretch
    np.testing.assert_allclose(hb.samples(x), hb.start.stretch)
