"""The fit from measured sweep points, its fitted response, and the time its f_r refers to.

Oracles, all from the synthetic data's own making: the SDOF (times the measuring chain's
delay) the points were computed from, per volt of AC; the sample indices the points were
given (their span in seconds); a resonance drifting linearly in time, f_r(t) = f0 + r·t, so
that "the resonance at the stated time" has a value to compare with; and the documented
meaning of a single pass (the points that tell about f_r measured in one monotone pass).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from labrig.measure.fit import FitError, fit_points, fit_resonance, sdof
from labrig.session.records import Point

FS = 20_000.0
AC_V = 150.0
FR, Q, A, PHI = 242.0, 10.0, 1.2e-8, 3.0  # A: metres per volt of AC


def _points(
    f: np.ndarray, h_per_V: np.ndarray, sigma_per_V: float, seed: int, block: int = 20_000
) -> list[Point]:
    """Points as the engine records them: amplitude and stderr in metres at `AC_V`, phase,
    and consecutive sample spans of `block` samples (after a 0.5 s start)."""
    rng = np.random.default_rng(seed)
    noisy = h_per_V + (rng.normal(size=f.size) + 1j * rng.normal(size=f.size)) * sigma_per_V
    out = []
    for i, (fi, hi) in enumerate(zip(f, noisy, strict=True)):
        start = 10_000 + i * block
        out.append(
            Point(float(fi), 2000.0, AC_V, float(abs(hi) * AC_V), float(np.angle(hi)), 0.0, 0.0,
                  sigma_per_V * AC_V, 0.1, 0.9, start, start + block)
        )
    return out


def test_points_are_fitted_per_volt_of_ac_with_their_times() -> None:
    f = np.linspace(150.0, 350.0, 41)
    sigma = 2e-4 * A * Q
    points = _points(f, sdof(f, FR, Q, A, PHI), sigma, seed=4)
    fit = fit_points(points, AC_V, 1.0, 1.0, sample_rate_Hz=FS, terms=())
    assert fit.compliance == pytest.approx(A, rel=2e-3)  # metres per volt, not per 150 V
    assert fit.phase_offset_rad == pytest.approx(PHI, abs=2e-3)
    assert abs(fit.resonance_Hz - FR) < 4 * fit.resonance_stderr_Hz
    assert fit.q == pytest.approx(Q, rel=1e-2)
    # the stated errors are the noise actually put in, per volt like the transfer function
    assert 0.6 < fit.chi2_reduced < 1.6
    # the span of the points' samples, in seconds of the session
    assert fit.time_span_s == (10_000 / FS, (10_000 + 41 * 20_000) / FS)
    assert fit.reference_time_s is not None
    assert fit.time_span_s[0] < fit.reference_time_s < fit.time_span_s[1]


def test_without_a_sample_rate_the_fit_has_no_times() -> None:
    f = np.linspace(150.0, 350.0, 21)
    points = _points(f, sdof(f, FR, Q, A, PHI), 2e-4 * A * Q, seed=5)
    fit = fit_points(points, AC_V, 1.0, 1.0)
    assert fit.time_span_s is None and fit.reference_time_s is None
    assert "creep" not in fit.terms and abs(fit.resonance_Hz - FR) < 0.1


def test_the_candidate_terms_are_the_callers() -> None:
    """Data lagged by 100 µs want the delay term; `terms=()` keeps the plain SDOF."""
    f = np.linspace(150.0, 350.0, 41)
    lagged = sdof(f, FR, Q, A, PHI) * np.exp(-2j * math.pi * f * 100e-6)
    points = _points(f, lagged, 2e-4 * A * Q, seed=6)
    assert "delay" in fit_points(points, AC_V, 1.0, 1.0, sample_rate_Hz=FS).terms
    assert fit_points(points, AC_V, 1.0, 1.0, sample_rate_Hz=FS, terms=()).terms == ()


def test_the_points_amplitudes_allow_the_hardening_term() -> None:
    """A hardening resonator, F² = F0²(1 + γ(a/a_max)²) with γ = 0.02 (the amplitude a is
    the response's own, solved self-consistently): the fit adds its hardening term from the
    points' amplitudes and returns F0."""
    f = np.linspace(200.0, 290.0, 37)
    z = np.abs(sdof(f, FR, Q, A, PHI))
    for _ in range(30):  # the amplitude and the frequency it shifts, made consistent
        z = z / z.max()
        h = sdof(f, FR * np.sqrt(1.0 + 0.02 * z**2), Q, A, PHI)
        z = np.abs(h)
    points = _points(f, h, 2e-5 * A * Q, seed=7)
    fit = fit_points(points, AC_V, 1.0, 1.0, terms=("hardening",))
    assert fit.terms == ("hardening",)
    assert fit.term_values["hardening"] == pytest.approx(0.02, rel=0.1)  # hardening: > 0
    assert fit.resonance_Hz == pytest.approx(FR, abs=0.01)
    assert fit.amplitude_max_m == pytest.approx(max(p.amplitude_m for p in points))


def test_five_points_are_enough_and_four_are_refused() -> None:
    f = np.array([200.0, 230.0, 242.0, 255.0, 290.0])
    points = _points(f, sdof(f, FR, Q, A, PHI), 1e-5 * A * Q, seed=8)
    assert fit_points(points, AC_V, 1.0, 1.0, terms=()).n_points == 5
    # the default candidates: none has the degrees of freedom to be tried, the plain SDOF
    assert fit_points(points, AC_V, 1.0, 1.0).terms == ()
    with pytest.raises(FitError, match=r"^4 points: a resonance fit needs at least 5$"):
        fit_points(points[:4], AC_V, 1.0, 1.0)


def test_the_fitted_response_is_the_data_s_transfer_function_with_its_chain() -> None:
    """`response` gives back the transfer function the data were made of (SDOF × delay),
    between and beyond the points, to the data's noise."""
    f = np.linspace(150.0, 350.0, 41)
    true = sdof(f, FR, Q, A, PHI) * np.exp(-2j * math.pi * f * 100e-6)
    sigma = 2e-4 * A * Q
    points = _points(f, true, sigma, seed=9)
    fit = fit_points(points, AC_V, 1.0, 1.0, sample_rate_Hz=FS)
    assert "delay" in fit.terms
    grid = np.linspace(160.0, 340.0, 7)
    want = sdof(grid, FR, Q, A, PHI) * np.exp(-2j * math.pi * grid * 100e-6)
    np.testing.assert_allclose(fit.response(grid), want, atol=3 * sigma)
    assert fit.response([242]) == pytest.approx(fit.response(np.array([242.0])))


def _drifting(order: np.ndarray, drift: float, terms: tuple[str, ...]):
    """A resonance drifting as f_r(t) = 238 + drift·t, swept over 200 … 400 Hz in the order
    given (one point every 0.75 s): the fit, and the truth as a function of time."""
    f = np.linspace(200.0, 400.0, 41)[order]
    t = 0.75 * np.arange(f.size)
    fr_t = 238.0 + drift * t
    h = A * np.exp(1j * PHI) / (1 - (f / fr_t) ** 2 + 1j * f / fr_t / Q)
    rng = np.random.default_rng(3)
    s = 1e-4 * np.abs(h)
    h = h + (rng.normal(size=f.size) + 1j * rng.normal(size=f.size)) * s
    fit = fit_resonance(f, h, s, 1.0, 1.0, time_s=t, terms=terms)
    return fit, f, t


def test_a_single_pass_reports_the_resonance_at_the_time_it_passed_it() -> None:
    """A monotone sweep from 200 to 400 Hz passes a 238 Hz resonance (drifting at
    0.05 Hz/s) early, about 6 s into a 30 s sweep. The plain SDOF's f_r is the true f_r
    at the time it reports, and that time is when the sweep passed the resonance, not the
    span's middle (where the truth is 0.45 Hz higher)."""
    drift = 0.05
    fit, f, t = _drifting(np.arange(41), drift, ())
    assert fit.single_pass and not fit.drift_modelled
    assert fit.reference_time_s is not None
    assert fit.resonance_Hz == pytest.approx(238.0 + drift * fit.reference_time_s, abs=0.05)
    passed = float(np.interp(0.0, f - (238.0 + drift * t), t))  # sweep meets the resonance
    linewidth_s = 238.0 / Q / (200.0 / 30.0)  # the time the sweep spends in one linewidth
    assert abs(fit.reference_time_s - passed) < linewidth_s
    assert abs(fit.reference_time_s - 0.5 * (t[0] + t[-1])) > 2 * linewidth_s


def test_a_far_check_point_after_a_monotone_pass_is_still_a_single_pass() -> None:
    """A single pass 200 → 400 Hz and then one check far below the resonance (100 Hz, a
    point that tells almost nothing about f_r): the points that tell about f_r were still
    measured in one pass, so a drift found is flagged, not taken as measured."""
    f = np.r_[np.linspace(200.0, 400.0, 41), 100.0]
    t = 0.75 * np.arange(f.size)
    fr_t = 238.0 + 0.05 * t
    h = A * np.exp(1j * PHI) / (1 - (f / fr_t) ** 2 + 1j * f / fr_t / Q)
    s = 1e-4 * np.abs(h)
    fit = fit_resonance(f, h, s, 1.0, 1.0, time_s=t, terms=("creep",))
    assert fit.single_pass and not fit.drift_modelled


def test_a_point_repeated_at_the_same_frequency_is_not_a_second_pass() -> None:
    """Each frequency measured twice in a row (a repeat, not a return): still one pass."""
    f = np.repeat(np.linspace(200.0, 400.0, 21), 2)
    t = 0.75 * np.arange(f.size)
    fr_t = 238.0 + 0.05 * t
    h = A * np.exp(1j * PHI) / (1 - (f / fr_t) ** 2 + 1j * f / fr_t / Q)
    s = 1e-4 * np.abs(h)
    fit = fit_resonance(f, h, s, 1.0, 1.0, time_s=t, terms=())
    assert fit.single_pass


def test_a_drift_in_one_pass_is_flagged_with_the_advice_to_measure_twice() -> None:
    """The user-facing reason of "creep-unresolved", whole: what happened and what to do."""
    f = np.linspace(200.0, 400.0, 41)
    t = 0.75 * np.arange(f.size)
    fr_t = 238.0 + 0.05 * t
    h = A * np.exp(1j * PHI) / (1 - (f / fr_t) ** 2 + 1j * f / fr_t / Q)
    rng = np.random.default_rng(15)
    s = 1e-4 * np.abs(h)
    h = h + (rng.normal(size=f.size) + 1j * rng.normal(size=f.size)) * s
    fit = fit_resonance(f, h, s, 1.0, 1.0, time_s=t, terms=("creep",))
    assert fit.status == "creep-unresolved"
    assert fit.status_reason == (
        "the resonance drifted (creep) while a single pass crossed it: the drift cannot be "
        "told from the response's shape, and the uncertainty leaves it out; measure the "
        "resonance twice (--mode adaptive) or after the creep"
    )
