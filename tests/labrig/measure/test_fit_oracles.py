"""The fit's pieces held to closed forms and textbook rules, and its boundaries held to
what the data allow.

Oracles from outside `labrig.measure.fit`: the SDOF transfer function's values at f = 0,
f = f_r and f = 2f_r (H = A·e^{iφ0}, −iQ·A·e^{iφ0}, A·e^{iφ0}/(−3 + 2i/Q)); the measuring
chain's documented form (1 + κ(f/f_ref)²)·e^{−2πifτ}; scipy's F distribution for the F-test;
the runs test's definition (a sequence of one sign has a single run, the most structure
there is); error propagation for k = m(2πf_r)²; the spread of the fitted Q over noise
seeds; the documented selection rules (a term is kept only with p < TERM_P_ADD and
MIN_TERM_DOF residual degrees of freedom left; "a tenth of the largest share or more");
and the messages docs/identification.md shows the user.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.stats import f as f_distribution

from labrig.measure import fit as fitmod
from labrig.measure.fit import (
    CREEP_UNRESOLVED,
    MODEL_MISMATCH,
    OK,
    _added_p,
    _chain,
    _judge,
    _revisited,
    _Stage,
    fit_resonance,
    runs_test_p,
    sdof,
)

FR, Q, A, PHI = 242.0, 10.0, 1.2e-6, 3.0


def _noisy(h: np.ndarray, rel: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    sigma = rel * np.abs(h)
    return h + (rng.normal(size=h.shape) + 1j * rng.normal(size=h.shape)) * sigma, sigma


# -- closed forms ---------------------------------------------------------------------------
def test_the_sdof_is_its_closed_form_at_rest_at_resonance_and_at_twice_it() -> None:
    """H(f) = A·e^{iφ0}/(1 − (f/F)² + i·f/(F·Q)): the static compliance at f = 0, −iQ times
    it at resonance (a 90° lag, Q times the amplitude), A·e^{iφ0}/(−3 + 2i/Q) at 2F."""
    q, a, phi = 25.0, 1e-7, 0.2
    static = a * complex(math.cos(phi), math.sin(phi))
    got = sdof(np.array([0.0, FR, 2 * FR]), FR, q, a, phi)
    want = [static, -1j * q * static, static / (-3 + 2j / q)]
    np.testing.assert_allclose(got, want, rtol=1e-12)


def test_the_measuring_chain_is_a_phase_free_roll_off_times_a_pure_delay() -> None:
    """(1 + κ(f/f_ref)²)·e^{−2πifτ} at half the reference frequency: magnitude 1 + κ/4,
    phase −2πfτ (a lag growing with f)."""
    kappa, tau, f_ref = -0.05, 100e-6, 400.0
    got = _chain(np.array([200.0, 400.0]), kappa, tau, f_ref)
    np.testing.assert_allclose(np.abs(got), [1 + kappa / 4, 1 + kappa], rtol=1e-12)
    np.testing.assert_allclose(
        np.angle(got), [-2 * math.pi * 200 * tau, -2 * math.pi * 400 * tau], rtol=1e-12
    )


# -- the F-test and the runs test -----------------------------------------------------------
def _s(chi2: float, dof: int, terms: tuple[str, ...] = ()) -> _Stage:
    empty = np.zeros(0)
    return _Stage(terms, empty, chi2, dof, empty, empty)


def test_the_f_test_of_a_small_gain_and_of_no_gain() -> None:
    """A gain of χ² below one is still tested (p from the F distribution, not 1); a term that
    does not lower χ², or that adds no degree of freedom (both stages at the one degree of
    freedom a fit keeps), has p = 1: it is never added."""
    assert _added_p(_s(80.5, 78), _s(80.0, 77, ("delay",))) == pytest.approx(
        f_distribution.sf((0.5 / 1) / (80.0 / 77), 1, 77), rel=1e-12
    )
    assert _added_p(_s(80.0, 78), _s(80.0, 77, ("delay",))) == 1.0
    assert _added_p(_s(80.0, 78), _s(81.0, 77, ("delay",))) == 1.0
    assert _added_p(_s(3.0, 1), _s(1.0, 1, ("delay",))) == 1.0
    assert _added_p(_s(3.0, 1), _s(1.0, 2, ("delay",))) == 1.0


def test_a_sequence_of_one_sign_has_a_single_run_the_most_structure_there_is() -> None:
    """Residuals all of one sign along f (one run) are the clearest pattern a model can
    leave: p = 0, a mismatch. The conditional runs test has no variance there, so the value
    is the documented limit, not the normal approximation."""
    assert runs_test_p(np.ones(12)) == 0.0
    assert runs_test_p(-np.linspace(1.0, 2.0, 15)) == 0.0


def test_the_runs_test_is_symmetric_in_the_two_signs() -> None:
    """One negative among nine positives is the textbook case of one positive among nine
    negatives (n₊ and n₋ enter the mean and variance symmetrically): 3 runs, mean 2.8,
    variance 0.16. Zeros carry no sign and are left out."""
    mean = 2 * 1 * 9 / 10 + 1
    z = (3 - mean) / math.sqrt((mean - 1) * (mean - 2) / 9)
    want = 0.5 * math.erfc(-z / math.sqrt(2))
    seq = np.r_[np.ones(4), -1.0, np.ones(5)]
    assert runs_test_p(seq) == pytest.approx(want, rel=1e-12)
    assert runs_test_p(np.r_[seq[:2], 0.0, seq[2:], 0.0]) == pytest.approx(want, rel=1e-12)


# -- the judgement and its messages ---------------------------------------------------------
def test_the_mismatch_message_names_the_model_with_every_term() -> None:
    """The reason a user reads: χ²_red, how many standard errors the residuals are, and the
    model as fitted (the SDOF plus its terms, comma separated)."""
    calm = np.tile([1.0, -1.0], 10) * (1 + 1j)  # alternating: no pattern
    status, reason, _ = _judge(6.25, calm, ("creep", "delay"))
    assert status == MODEL_MISMATCH
    assert reason == (
        "χ²_red = 6.25 (> 3): the residuals are 2.5× the points' standard errors; "
        "SDOF + creep, delay does not describe the data"
    )
    _, plain, _ = _judge(6.25, calm, ())
    assert plain.endswith("standard errors; SDOF does not describe the data")


def test_chi2_at_the_threshold_is_not_a_mismatch() -> None:
    """Reduced χ² *above* CHI2_MISMATCH is a model mismatch: at it, the fit is ok."""
    calm = np.tile([1.0, -1.0], 10) * (1 + 1j)
    assert _judge(fitmod.CHI2_MISMATCH, calm, ())[:2] == (OK, "")


def test_the_runs_p_is_bonferroni_over_the_two_components_and_at_most_one() -> None:
    """min(1, 2·min(p_re, p_im)): alternating signs in both components (p near 1) give 1,
    a pattern in one component is doubled; and a p equal to the threshold is not below it."""
    calm = np.tile([1.0, -1.0], 10)
    _, _, p = _judge(1.0, calm * (1 + 1j), ())
    assert p == 1.0
    halves = np.r_[np.ones(10), -np.ones(10)]  # 2 runs of 20: a pattern
    p_re = runs_test_p(halves)
    status, reason, p = _judge(1.0, halves + 1j * calm, ("delay",))
    assert p == pytest.approx(2 * p_re, rel=1e-12)
    assert status == MODEL_MISMATCH
    assert reason == (
        f"the residuals follow a pattern along the frequency axis (runs test p = {p:.2g}); "
        "SDOF + delay does not describe the data"
    )


def test_a_runs_p_equal_to_the_threshold_is_not_a_mismatch(monkeypatch) -> None:
    halves = np.r_[np.ones(10), -np.ones(10)]
    calm = np.tile([1.0, -1.0], 10)
    p = 2 * runs_test_p(halves)
    monkeypatch.setattr(fitmod, "RUNS_P_MISMATCH", p)
    assert _judge(1.0, halves + 1j * calm, ())[0] == OK
    monkeypatch.setattr(fitmod, "RUNS_P_MISMATCH", p * (1 + 1e-9))
    assert _judge(1.0, halves + 1j * calm, ())[0] == MODEL_MISMATCH


def test_creep_unresolved_needs_both_a_single_pass_and_the_creep_term() -> None:
    calm = np.tile([1.0, -1.0], 10) * (1 + 1j)
    assert _judge(1.0, calm, ("creep",), single_pass=True)[0] == CREEP_UNRESOLVED
    assert _judge(1.0, calm, ("delay",), single_pass=True)[:2] == (OK, "")
    assert _judge(1.0, calm, ("creep",), single_pass=False)[:2] == (OK, "")
    assert _judge(1.0, calm, ())[:2] == (OK, "")  # the default: not a single pass


def test_too_few_residuals_for_the_runs_test_give_no_runs_p() -> None:
    assert _judge(1.0, np.ones(9) * (1 + 1j), ())[2] is None


# -- what counts as a second pass -----------------------------------------------------------
def test_a_point_with_exactly_a_tenth_of_the_largest_information_counts() -> None:
    """A tenth of the largest share *or more* counts: the third point, at exactly a tenth,
    is kept, and its frequency falls after the second's: a second pass."""
    f = np.array([240.0, 250.0, 245.0])
    t = np.array([0.0, 1.0, 2.0])
    assert _revisited(f, t, np.array([1.0, 1.0, 0.1]))
    assert not _revisited(f, t, np.array([1.0, 1.0, 0.0999]))


def test_a_fine_monotone_sweep_is_one_pass() -> None:
    """Steps of 0.25 Hz, always upwards: one pass (only a fall in frequency is a return)."""
    f = np.arange(230.0, 254.0, 0.25)
    t = 0.5 * np.arange(f.size)
    assert not _revisited(f, t, np.ones(f.size))
    assert _revisited(f[::-1], t, np.ones(f.size))


# -- the parameters' bounds: the truth is inside them ---------------------------------------
def test_a_negative_phase_offset_is_recovered() -> None:
    """φ0 = −2.5 rad (a chain that lags by more than 90° at low frequency; any φ0 in
    (−2π, 2π) is allowed)."""
    f = np.linspace(150.0, 350.0, 41)
    h, s = _noisy(sdof(f, FR, Q, A, -2.5), 1e-4, seed=21)
    fit = fit_resonance(f, h, s, 1.0, 1.0, terms=())
    assert fit.phase_offset_rad == pytest.approx(-2.5, abs=1e-3)
    assert abs(fit.resonance_Hz - FR) < 4 * fit.resonance_stderr_Hz


@pytest.mark.parametrize(
    ("f", "fr"),
    [
        ([240.0, 250.0, 270.0, 300.0, 330.0, 360.0, 400.0], 247.0),  # between the first two
        ([100.0, 150.0, 180.0, 200.0, 220.0, 240.0, 250.0], 243.0),  # between the last two
    ],
)
def test_a_resonance_between_the_two_end_points_is_found(f, fr) -> None:
    """The resonance may lie anywhere between the lowest and the highest frequency, also
    between an end point and its neighbour (the peak point is then that neighbour)."""
    f = np.array(f)
    h, s = _noisy(sdof(f, fr, Q, A, PHI), 1e-4, seed=3)
    fit = fit_resonance(f, h, s, 1.0, 1.0, terms=())
    assert fit.resonance_Hz == pytest.approx(fr, abs=0.01)
    assert abs(fit.resonance_Hz - fr) < 4 * fit.resonance_stderr_Hz


# -- the uncertainties of Q and of the stiffness --------------------------------------------
def test_the_q_and_stiffness_errors_match_their_scatter_over_noise_seeds() -> None:
    """σ(Q) against the real spread of the fitted Q over 40 seeds; σ(k) is the propagation of
    σ(f_r) through k = m(2πf_r)² (σ_k = 2kσ_f/f_r), and matches the spread of k too."""
    m_end = 5.35e-4
    fits = []
    for seed in range(40):
        f = np.linspace(150.0, 350.0, 41)
        rng = np.random.default_rng(seed)
        sigma = 0.05 * 1e-7
        h = (
            sdof(f, 242.0, 25.0, 1e-7, 0.2)
            + (rng.normal(size=41) + 1j * rng.normal(size=41)) * sigma
        )
        fits.append(fit_resonance(f, h, np.full(41, sigma), m_end, 0.01, terms=()))
    q = np.array([x.q for x in fits])
    assert np.mean([x.q_stderr for x in fits]) == pytest.approx(np.std(q, ddof=1), rel=0.3)
    pulls = (q - 25.0) / np.array([x.q_stderr for x in fits])
    assert 0.6 < np.std(pulls) < 1.5
    for x in fits:
        assert x.stiffness_stderr_N_per_m == pytest.approx(
            2 * x.stiffness_N_per_m * x.resonance_stderr_Hz / x.resonance_Hz, rel=1e-12
        )
    k = np.array([x.stiffness_N_per_m for x in fits])
    assert np.mean([x.stiffness_stderr_N_per_m for x in fits]) == pytest.approx(
        np.std(k, ddof=1), rel=0.35
    )


# -- the selection's degrees of freedom -----------------------------------------------------
def _lagged_rolled(n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """n points of an SDOF behind a 100 µs delay and a chain losing 5 % at the top."""
    f = np.linspace(200.0, 290.0, n)
    true = sdof(f, FR, Q, A, PHI) * np.exp(-2j * math.pi * f * 100e-6)
    h, s = _noisy(true * (1 - 0.05 * (f / f[-1]) ** 2), 1e-4, seed=1)
    return f, h, s, 0.75 * np.arange(n)


def test_a_term_is_tried_only_while_ten_degrees_of_freedom_remain() -> None:
    """MIN_TERM_DOF = 10 residual degrees of freedom with the term. Eight points (16
    residuals, dof 12 for the SDOF): the creep term's three parameters would leave 9, so it
    is not tried, but the delay may be (11 left), and then the roll-off (exactly 10 left).
    Seven points (dof 10): no term may be tried, however badly the SDOF fits."""
    f, h, s, t = _lagged_rolled(8)
    fit = fit_resonance(f, h, s, 1.0, 1.0, time_s=t, terms=("creep", "delay", "roll-off"))
    assert fit.terms == ("delay", "roll-off") and fit.dof == fitmod.MIN_TERM_DOF
    assert fit.delay_s == pytest.approx(100e-6, rel=0.05)
    f, h, s, t = _lagged_rolled(7)
    plain = fit_resonance(f, h, s, 1.0, 1.0, time_s=t, terms=("creep", "delay", "roll-off"))
    assert plain.terms == () and plain.dof == 10 and plain.status == MODEL_MISMATCH


# -- the time the resonance refers to -------------------------------------------------------
def test_a_single_pass_with_hardening_and_creep_states_the_drift_law_at_its_time() -> None:
    """A hardening resonator (γ = 0.05, amplitudes solved self-consistently) whose small-
    amplitude resonance drifts as F0(t) = 238 + 0.05·τ − ½·0.002·τ² (τ from the middle of
    the span), swept once upwards: the fit keeps both terms, flags the single pass, and the
    resonance it states is F0 at the time it states (with hardening in the model that
    time is not the middle; the drift and the curvature both count), to 3σ."""
    f = np.linspace(200.0, 300.0, 41)
    t = 0.75 * np.arange(f.size)
    mid = 0.5 * (t[0] + t[-1])
    rate, curvature = 0.05, -0.002

    def truth(time_s: np.ndarray | float) -> np.ndarray | float:
        tau = np.asarray(time_s) - mid
        return 238.0 + rate * tau + 0.5 * curvature * tau**2

    z = np.ones(f.size)
    for _ in range(60):  # the amplitude and the frequency it shifts, made consistent
        big = 238.0 * np.sqrt(1 + 0.05 * z**2) + truth(t) - 238.0
        h = A * math.e ** (1j * PHI) / (1 - (f / big) ** 2 + 1j * f / big / Q)
        z = np.abs(h) / np.abs(h).max()
    noisy, s = _noisy(h, 1e-6, seed=1)
    fit = fit_resonance(
        f, noisy, s, 1.0, 1.0, time_s=t, amplitude_m=150.0 * np.abs(h), terms=("creep", "hardening")
    )
    assert set(fit.terms) == {"creep", "hardening"}
    assert fit.single_pass and not fit.drift_modelled and fit.status == CREEP_UNRESOLVED
    assert abs(fit.reference_time_s - mid) > 0.5  # not the middle: the test means something
    assert abs(fit.resonance_Hz - truth(fit.reference_time_s)) < 3 * fit.resonance_stderr_Hz
    assert fit.resonance_stderr_Hz < 1e-3


def test_without_times_nothing_is_said_about_passes_or_drift() -> None:
    """No times: neither a single pass nor a modelled drift can be known, so both are False
    and no reference time is stated."""
    f = np.linspace(150.0, 350.0, 41)
    h, s = _noisy(sdof(f, FR, Q, A, PHI), 1e-4, seed=22)
    fit = fit_resonance(f, h, s, 1.0, 1.0)
    assert not fit.single_pass and not fit.drift_modelled and fit.reference_time_s is None


def test_two_passes_without_the_creep_term_do_not_model_a_drift() -> None:
    """Two interleaved passes of a steady resonance, plain SDOF: more than one pass, but no
    drift in the model, so the drift is not "modelled" and the resonance refers to the
    time its estimate does (within the span)."""
    up = np.linspace(200.0, 290.0, 21)
    f = np.r_[up, up[::-1] + 1.5]
    t = np.linspace(0.0, 40.0, f.size)
    h, s = _noisy(sdof(f, FR, Q, A, PHI), 1e-4, seed=23)
    fit = fit_resonance(f, h, s, 1.0, 1.0, time_s=t, terms=())
    assert not fit.single_pass and not fit.drift_modelled
    assert 0.0 < fit.reference_time_s < 40.0
    assert abs(fit.resonance_Hz - FR) < 4 * fit.resonance_stderr_Hz


def test_wiring_a_normal_matrix_numpy_cannot_invert_is_the_degenerate_fit_error(
    monkeypatch,
) -> None:
    """Wiring only (numpy made to refuse the inversion): the user reads one FitError that
    says the points do not constrain f_r and Q."""
    f = np.linspace(150.0, 350.0, 41)
    h, s = _noisy(sdof(f, FR, Q, A, PHI), 1e-4, seed=24)

    def singular(matrix):
        raise np.linalg.LinAlgError("Singular matrix")

    monkeypatch.setattr(fitmod.np.linalg, "inv", singular)
    with pytest.raises(fitmod.FitError) as caught:
        fit_resonance(f, h, s, 1.0, 1.0, terms=())
    assert str(caught.value) == "the fit is degenerate (the points do not constrain f_r and Q)"


@pytest.mark.parametrize("half_span_hz", [0.1, 0.5])
def test_a_sharp_resonance_swept_over_a_few_linewidths_is_fitted(half_span_hz) -> None:
    """Q = 10⁴ at 242 Hz (a linewidth of 0.024 Hz), swept over ±0.1 Hz and ±0.5 Hz, with
    the start of Q from the peak over the first point far below it: the fit, kept inside
    its bounds (f_r within the sweep, Q ≥ 0.05), converges to the truth."""
    f = np.linspace(FR - half_span_hz, FR + half_span_hz, 41)
    h, s = _noisy(sdof(f, FR, 1e4, 1e-9, 1.0), 1e-4, seed=5)
    fit = fit_resonance(f, h, s, 1.0, 1.0, terms=())
    assert fit.q == pytest.approx(1e4, rel=1e-3)
    assert abs(fit.resonance_Hz - FR) < 4 * fit.resonance_stderr_Hz < 1e-5


@pytest.mark.parametrize("unit", [1e-9, 1e6])
def test_the_fit_does_not_depend_on_the_unit_of_the_transfer_function(unit) -> None:
    """The same measurement in another unit (transfer and stderr both × unit: nm per kV,
    km per V …) is the same resonance: f_r, Q, φ0 and χ² unchanged, the compliance scaled."""
    f = np.linspace(150.0, 350.0, 41)
    h, s = _noisy(sdof(f, FR, Q, 1e-6, 1.0), 1e-4, seed=32)
    ref = fit_resonance(f, h, s, 1.0, 1.0, terms=())
    other = fit_resonance(f, h * unit, s * unit, 1.0, 1.0, terms=())
    assert other.resonance_Hz == pytest.approx(ref.resonance_Hz, abs=1e-3 * ref.resonance_stderr_Hz)
    assert other.q == pytest.approx(ref.q, rel=1e-6)
    assert other.phase_offset_rad == pytest.approx(ref.phase_offset_rad, abs=1e-6)
    assert other.compliance == pytest.approx(ref.compliance * unit, rel=1e-6)
    assert other.chi2_reduced == pytest.approx(ref.chi2_reduced, rel=1e-6)


def test_a_term_whose_p_equals_the_threshold_is_not_added(monkeypatch) -> None:
    """A term is kept only if its F-test p is *below* TERM_P_ADD: with every trial's p made
    exactly TERM_P_ADD, data that want the delay term get none; just below, they get it."""
    f = np.linspace(150.0, 350.0, 41)
    lagged = sdof(f, FR, Q, A, PHI) * np.exp(-2j * math.pi * f * 100e-6)
    h, s = _noisy(lagged, 2e-4, seed=25)
    monkeypatch.setattr(fitmod, "_added_p", lambda before, after: fitmod.TERM_P_ADD)
    assert fit_resonance(f, h, s, 1.0, 1.0, terms=("delay",)).terms == ()
    monkeypatch.setattr(fitmod, "_added_p", lambda before, after: 0.999 * fitmod.TERM_P_ADD)
    assert fit_resonance(f, h, s, 1.0, 1.0, terms=("delay",)).terms == ("delay",)


# -- what the fit is given ------------------------------------------------------------------
def test_unusable_points_are_left_out_and_the_rest_is_fitted() -> None:
    """A point is usable with a finite frequency, transfer, stderr > 0, time, and an
    amplitude that is finite and ≥ 0 (zero is a measured amplitude). Seven points each
    break one rule (NaN transfer, infinite stderr, zero and negative stderr, NaN time, NaN
    and negative amplitude) and are left out; the 41 good ones (one with amplitude 0) give
    the truth the data were made from."""
    f = np.linspace(150.0, 350.0, 48)
    h, s = _noisy(sdof(f, FR, Q, A, PHI), 1e-4, seed=26)
    t = 0.75 * np.arange(f.size)
    amp = 150.0 * np.abs(h)
    bad = {0: "h", 7: "s-inf", 14: "s-zero", 21: "s-negative", 28: "t", 35: "amp-nan", 42: "amp"}
    h[0] = np.nan
    s[7], s[14], s[21] = np.inf, 0.0, -s[21]
    t[28] = np.nan
    amp[35], amp[42] = np.nan, -1e-6
    amp[3] = 0.0  # a measured zero: kept
    fit = fit_resonance(f, h, s, 1.0, 1.0, time_s=t, amplitude_m=amp, terms=())
    assert fit.n_points == f.size - len(bad) == 41
    assert abs(fit.resonance_Hz - FR) < 4 * fit.resonance_stderr_Hz
    assert fit.q == pytest.approx(Q, rel=1e-2)
    assert 0.5 < fit.chi2_reduced < 1.6


def test_points_at_the_ends_of_the_stated_span_are_inside_it() -> None:
    """The span holds the points' times when span[0] ≤ every time ≤ span[1]: the first and
    the last point may lie exactly at its ends."""
    f = np.linspace(150.0, 350.0, 41)
    h, s = _noisy(sdof(f, FR, Q, A, PHI), 1e-4, seed=27)
    t = 0.75 * np.arange(f.size)
    fit = fit_resonance(f, h, s, 1.0, 1.0, time_s=t, terms=(), time_span_s=(t[0], t[-1]))
    assert fit.time_span_s == (t[0], t[-1])
    same = fit_resonance(
        f, h, s, 1.0, 1.0, time_s=np.full(f.size, 3.0), terms=(), time_span_s=(3.0, 3.0)
    )
    assert same.time_span_s == (3.0, 3.0)


def test_amplitudes_all_zero_allow_no_hardening_term() -> None:
    """Amplitudes all zero say nothing about how F depends on the amplitude: the hardening
    term is not a candidate, and the fit is the plain SDOF's."""
    f = np.linspace(150.0, 350.0, 41)
    h, s = _noisy(sdof(f, FR, Q, A, PHI), 1e-4, seed=28)
    fit = fit_resonance(f, h, s, 1.0, 1.0, amplitude_m=np.zeros(f.size), terms=("hardening",))
    assert fit.terms == () and abs(fit.resonance_Hz - FR) < 4 * fit.resonance_stderr_Hz


def test_a_term_name_the_fit_does_not_know_is_no_candidate() -> None:
    """Only the names of TERMS are candidates; another name (a typo, a term of a later
    version) is passed over, and the known ones are still tried."""
    f = np.linspace(150.0, 350.0, 41)
    lagged = sdof(f, FR, Q, A, PHI) * np.exp(-2j * math.pi * f * 100e-6)
    h, s = _noisy(lagged, 2e-4, seed=29)
    fit = fit_resonance(f, h, s, 1.0, 1.0, amplitude_m=np.abs(h), terms=("bogus", "delay"))
    assert fit.terms == ("delay",)


@pytest.mark.parametrize("phi", [0.0, 1.6, 3.0, -1.6])
def test_a_return_through_the_resonance_is_a_second_pass_at_any_phase_offset(phi) -> None:
    """An upward pass 200 → 290 Hz, then three points back down through the resonance
    (246, 243, 240 Hz): the points that tell most about f_r were measured twice, whatever
    the chain's phase offset turns the response into (the information on f_r is the
    squared sensitivity of both components, real and imaginary)."""
    f = np.r_[np.linspace(200.0, 290.0, 31), [246.0, 243.0, 240.0]]
    t = 0.75 * np.arange(f.size)
    h, s = _noisy(sdof(f, 242.0, Q, A, phi), 1e-4, seed=30)
    fit = fit_resonance(f, h, s, 1.0, 1.0, time_s=t, terms=())
    assert not fit.single_pass


def test_wiring_a_term_whose_fit_fails_is_passed_over_and_the_others_are_tried(monkeypatch) -> None:
    """Wiring of the selection (the creep trial made to fail as a non-converging fit does):
    the delay the data want is still tried and added."""
    f = np.linspace(150.0, 350.0, 41)
    lagged = sdof(f, FR, Q, A, PHI) * np.exp(-2j * math.pi * f * 100e-6)
    h, s = _noisy(lagged, 2e-4, seed=31)
    real = fitmod._stage

    def failing_creep(d, terms, start):
        if terms and terms[-1] == "creep":
            raise fitmod.FitError("the fit did not converge: (made to fail)")
        return real(d, terms, start)

    monkeypatch.setattr(fitmod, "_stage", failing_creep)
    fit = fit_resonance(
        f, h, s, 1.0, 1.0, time_s=0.75 * np.arange(f.size), terms=("creep", "delay")
    )
    assert fit.terms == ("delay",)


def test_a_return_over_points_with_much_information_on_f_r_is_a_second_pass() -> None:
    """Upwards 200 → 290 Hz, then back to 260 and 255 Hz. Their information on f_r, from the
    closed-form sensitivity |∂H/∂F|²/σ² of the SDOF (both components), is 38 % and 53 % of
    the largest: well above a tenth, so the resonance was measured in two passes."""
    f = np.r_[np.linspace(200.0, 290.0, 31), [260.0, 255.0]]
    r = f / FR
    denominator = 1 - r * r + 1j * r / Q
    sensitivity = A * (-2 * r + 1j / Q) / denominator**2 * r / FR  # ∂H/∂F at φ0 = 0
    information = np.abs(sensitivity) ** 2 / (1e-4 * np.abs(A / denominator)) ** 2
    assert np.all(information[-2:] > 0.3 * information.max())
    h, s = _noisy(sdof(f, FR, Q, A, 0.0), 1e-4, seed=30)
    fit = fit_resonance(f, h, s, 1.0, 1.0, time_s=0.75 * np.arange(f.size), terms=())
    assert not fit.single_pass


def test_a_softening_resonator_is_fitted_with_a_negative_hardening_term() -> None:
    """F² = F0²(1 + γ(a/a_max)²) with γ = −0.03 (the film softens at large amplitude; the
    term allows −0.9 … 10), the amplitudes solved self-consistently: γ and F0 come back."""
    f = np.linspace(200.0, 290.0, 37)
    a_v = 1.2e-8  # metres per volt
    z = np.abs(sdof(f, FR, Q, a_v, PHI))
    for _ in range(40):
        z = z / z.max()
        h = sdof(f, FR * np.sqrt(1.0 - 0.03 * z**2), Q, a_v, PHI)
        z = np.abs(h)
    noisy, s = _noisy(h, 2e-5, seed=7)
    fit = fit_resonance(f, noisy, s, 1.0, 1.0, amplitude_m=150.0 * np.abs(h), terms=("hardening",))
    assert fit.terms == ("hardening",)
    assert fit.term_values["hardening"] == pytest.approx(-0.03, rel=0.02)
    assert abs(fit.resonance_Hz - FR) < 4 * fit.resonance_stderr_Hz < 1e-3


def test_a_drifting_compliance_is_recovered_with_the_creep_term() -> None:
    """|H| scaled by (1 + c·t) with c = 2·10⁻³ /s (t from the middle of the span), the
    resonance steady, two interleaved passes: the creep term's compliance drift is c, the
    compliance the one at the middle, and the resonance unbiased."""
    up = np.linspace(200.0, 290.0, 31)
    f = np.r_[up, up[::-1] + 1.5]
    t = np.linspace(-20.0, 20.0, f.size)
    a_v = 1.2e-8
    h, s = _noisy(sdof(f, FR, Q, a_v, PHI) * (1 + 2e-3 * t), 1e-4, seed=8)
    fit = fit_resonance(f, h, s, 1.0, 1.0, time_s=t, terms=("creep",))
    assert fit.terms == ("creep",)
    assert fit.term_values["compliance-drift"] == pytest.approx(2e-3, rel=0.01)
    assert fit.compliance == pytest.approx(a_v, rel=1e-3)
    assert abs(fit.resonance_Hz - FR) < 4 * fit.resonance_stderr_Hz


def test_an_overdamped_response_is_refused_naming_the_fitted_q() -> None:
    """Q = 0.3 (overdamped: no resonance peak at all), one outlier making the largest
    response fall inside the sweep: the fit finds the true Q, below 0.5, and refuses with
    the values it found, so the user sees why."""
    f = np.linspace(100.0, 400.0, 21)
    h = sdof(f, 242.0, 0.3, 1e-6, 0.0)
    h[10] *= 3.0
    with pytest.raises(fitmod.FitError) as caught:
        fit_resonance(f, h, 1e-3 * np.abs(h), 1.0, 1.0, terms=())
    message = str(caught.value)
    assert message.startswith("the data show no resonance peak: fitted f_r = ")
    assert float(message.rsplit("Q = ", 1)[1]) == pytest.approx(0.3, abs=0.01)
