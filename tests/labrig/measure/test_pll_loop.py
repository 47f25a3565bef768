"""The PI loop with its proportional path, and Q's standard error, against outside oracles.

- The loop u ← u + Kp(ε − ε_prev) + g·ε, ε = f̂_r − u, is a discrete PI controller; its
  closed loop from f̂_r to u has the z-transfer ((Kp + g)z − Kp) / (z² + (Kp + g − 1)z − Kp)
  (derived by hand in the docstring of the test); its step response is computed here by
  scipy.signal, an independent implementation, with the gains the tracker uses (τ_r > 0,
  so Kp > 0: the proportional path is exercised).
- Q's standard error from the dither regression is checked against the real scatter of Q
  over noise seeds (from both sides: neither optimistic nor pessimistic).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import signal

from labrig.measure.pll import (
    LoopGains,
    PiLoop,
    QFromDither,
    allan_deviation,
    drive_ratio,
    phase_slope_rad_per_Hz,
    ring_time_s,
    transient_weight,
    wrap,
)
from tests.labrig.measure.test_pll import sdof_phase


@pytest.mark.parametrize(("bandwidth_Hz", "q"), [(1.0, 10.0), (0.3, 10.0), (2.0, 50.0)])
def test_the_pi_loop_step_response_is_its_z_transfer_function(bandwidth_Hz, q) -> None:
    """z-transform of u_{k+1} − u_k = Kp(ε_k − ε_{k−1}) + g ε_k with E = F − U:
    (z − 1)U = (Kp(1 − z⁻¹) + g)(F − U), so U/F = ((Kp + g)z − Kp)/(z² + (Kp + g − 1)z − Kp).
    The gains are those of a 242 Hz resonator (τ_r = Q/(πf_r)) updated every 50 ms."""
    update_s = 0.05
    tau_s = ring_time_s(242.0, q)
    gains = LoopGains.for_bandwidth(bandwidth_Hz, update_s, tau_s)
    assert gains.kp == pytest.approx(gains.ki_per_s * tau_s) and gains.kp > 0
    g, kp = gains.integral_step, gains.kp
    assert g == pytest.approx(1.0 - math.exp(-2 * math.pi * bandwidth_Hz * update_s))
    loop = PiLoop(gains, 0.0)
    got = np.array([loop.update(1.0) for _ in range(400)])
    system = signal.dlti([kp + g, -kp], [1.0, kp + g - 1.0, -kp], dt=update_s)
    _, (want,) = signal.dstep(system, n=401)
    # the loop's k-th update is u_{k+1}: the response one sample on
    np.testing.assert_allclose(got, want[1:, 0], atol=1e-12)
    assert got[0] == pytest.approx(kp + g)  # the proportional kick on the first update
    assert got[-1] == pytest.approx(1.0, abs=1e-6)  # integral action: no steady error


def test_a_retuned_loop_continues_from_where_it_was() -> None:
    """`retune` keeps the frequency and the previous error (a bumpless change of gains):
    the next update uses the new gains on the same state."""
    slow = LoopGains.for_bandwidth(0.3, 0.05, 0.013)
    fast = LoopGains.for_bandwidth(2.0, 0.05, 0.013)
    loop = PiLoop(slow, 100.0)
    for _ in range(4):
        loop.update(101.0)
    previous = 101.0 - loop.freq_hz  # the error the next update sees, then remembers
    loop.update(101.0)
    u = loop.freq_hz
    loop.retune(fast)
    error = 101.0 - u
    want = u + fast.kp * (error - previous) + fast.integral_step * error
    assert loop.update(101.0) == pytest.approx(want, rel=1e-12)
    assert loop.gains is fast


def test_q_stderr_matches_the_scatter_of_q_over_noise_seeds() -> None:
    """40 windows of a dithered phase record with 2 mrad white phase noise, 80 seeds: the
    mean reported standard error of Q equals the standard deviation of the estimates (to
    the Monte-Carlo precision of 80 seeds, ±25 %), and the estimates centre on Q = 10."""
    estimates, errors = [], []
    for seed in range(80):
        rng = np.random.default_rng(seed)
        est = QFromDither(40)
        for k in range(40):
            fr = 242.0 + 0.01 * k
            f = fr + (1.2 if (k // 2) % 2 == 0 else -1.2)
            est.add(0.05 * k, f, sdof_phase(f, fr, 10.0) + rng.normal(0, 2e-3))
        q = est.estimate()
        assert q is not None and q.windows == 40
        estimates.append(q.q)
        errors.append(q.stderr)
    spread = float(np.std(estimates, ddof=1))
    assert np.mean(errors) == pytest.approx(spread, rel=0.25)
    assert np.mean(estimates) == pytest.approx(10.0, abs=3 * spread / math.sqrt(80) + 0.02)


def test_wrap_puts_an_angle_in_minus_pi_to_pi() -> None:
    assert wrap(math.pi) == pytest.approx(-math.pi)
    assert wrap(-math.pi) == pytest.approx(-math.pi)
    assert wrap(1.5 * math.pi) == pytest.approx(-0.5 * math.pi)
    assert wrap(-1.5 * math.pi) == pytest.approx(0.5 * math.pi)
    assert wrap(0.25) == pytest.approx(0.25)


def test_the_phase_slope_and_ring_time_of_an_sdof_resonator() -> None:
    """|dθ/df| at f_r from a numerical derivative of the SDOF phase; τ_r = 1/(ζω_n) with
    ζ = 1/(2Q), the envelope's decay time."""
    fr, q, h = 242.0, 10.0, 1e-4
    slope = (sdof_phase(fr - h, fr, q) - sdof_phase(fr + h, fr, q)) / (2 * h)
    assert phase_slope_rad_per_Hz(fr, q) == pytest.approx(slope, rel=1e-6)
    zeta = 1.0 / (2.0 * q)
    assert ring_time_s(fr, q) == pytest.approx(1.0 / (zeta * 2 * math.pi * fr))


def test_no_transient_without_a_ring_time() -> None:
    assert transient_weight(0.05, 0.0) == 0.0
    assert transient_weight(0.05, -1.0) == 0.0


def test_a_phase_beyond_the_sdof_range_is_held_at_its_edge() -> None:
    """A lead (phase > 0) or a lag beyond π carries no frequency: the ratio is that of the
    nearest phase inside (0, π), 1 mrad in: finite, and on the right side of f_r."""
    assert drive_ratio(-math.pi / 2, 10.0) == pytest.approx(1.0)
    low = drive_ratio(0.3, 10.0)  # a lead: held at θ = 1 mrad, far below f_r
    assert low == pytest.approx(drive_ratio(-1e-3, 10.0)) and 0 < low < 0.01
    assert drive_ratio(-math.pi, 10.0) == pytest.approx(drive_ratio(-(math.pi - 1e-3), 10.0))
    assert drive_ratio(-math.pi, 10.0) > 100.0


def test_the_loops_output_noise_is_the_integrators() -> None:
    """White estimates of σ = 1 through the loop with Kp = 0 (a first-order low pass of
    step g): σ(u) = √(g/(2 − g)), the variance of an AR(1) process with coefficient 1 − g;
    measured over 40 000 updates (±1.5 %)."""
    gains = LoopGains.for_bandwidth(1.0, 0.05, 0.0)
    loop = PiLoop(gains, 0.0)
    rng = np.random.default_rng(3)
    out = np.array([loop.update(x) for x in rng.normal(0.0, 1.0, 40_000)])[1000:]
    g = gains.integral_step
    assert np.std(out) == pytest.approx(math.sqrt(g / (2 - g)), rel=0.015)
    assert gains.noise_factor() == pytest.approx(math.sqrt(g / (2 - g)))


@pytest.mark.parametrize("bad", [0.0, -1.0, math.nan, math.inf])
def test_a_bandwidth_that_is_not_positive_and_finite_is_refused(bad) -> None:
    with pytest.raises(ValueError, match=r"must be > 0$"):
        LoopGains.for_bandwidth(bad, 0.05, 0.0)


def test_the_bandwidth_limit_is_a_quarter_of_the_update_rate() -> None:
    """B·T = 0.25 exactly is allowed; just above it is refused with the limit named."""
    LoopGains.for_bandwidth(5.0, 0.05, 0.0)
    with pytest.raises(ValueError, match=r"5\.001 Hz is too high for updates every 50 ms "
                       r"\(at most 5 Hz\)"):
        LoopGains.for_bandwidth(5.001, 0.05, 0.0)


def test_the_q_regression_needs_eight_full_windows_and_a_resolved_dither() -> None:
    with pytest.raises(ValueError, match="at least 8 windows"):
        QFromDither(7)
    est = QFromDither(8)
    for k in range(7):
        est.add(0.05 * k, 243.0 if k % 2 else 241.0, sdof_phase(243.0 if k % 2 else 241.0,
                                                                 242.0, 10.0))
        assert est.estimate() is None  # not full yet
    est.add(0.35, 243.0, sdof_phase(243.0, 242.0, 10.0))
    full = est.estimate()
    assert full is not None and full.windows == 8 and full.q == pytest.approx(10.0, rel=0.01)
    still = QFromDither(8)  # no dither: the frequency never changes
    for k in range(8):
        still.add(0.05 * k, 242.0, sdof_phase(242.0, 242.0, 10.0) + 1e-3 * k)
    assert still.estimate() is None
    rising = QFromDither(8)  # a phase that rises with frequency: no resonator, no Q
    for k in range(8):
        f = 243.0 if k % 2 else 241.0
        rising.add(0.05 * k, f, -math.pi / 2 + 0.01 * (f - 242.0))
    assert rising.estimate() is None


def test_phases_outside_the_sdof_range_are_not_used_for_q() -> None:
    est = QFromDither(8)
    for k in range(8):
        est.add(0.05 * k, 242.0 + k, 0.2)  # a lead: θ < 0
        est.add(0.05 * k, 242.0 + k, -math.pi)  # θ = π: no frequency information
    assert est.estimate() is None  # none of the 16 rows was kept


def _dithered(est: QFromDither, n: int, rng: np.random.Generator, noise: float,
              delta: float = 1.2) -> None:
    for k in range(n):
        fr = 242.0 + 0.01 * k
        f = fr + (delta if (k // 2) % 2 == 0 else -delta)
        est.add(0.05 * k, f, sdof_phase(f, fr, 10.0) + rng.normal(0, noise))


def test_q_variance_matches_the_regressions_stated_variance_on_a_short_window() -> None:
    """Eight windows (5 degrees of freedom), 2000 seeds: the mean stated variance of Q
    equals the variance of the estimates (OLS with σ² = RSS/(n − 3) is unbiased), ±8 %."""
    q, var = [], []
    for seed in range(2000):
        est = QFromDither(8)
        _dithered(est, 8, np.random.default_rng(seed), 2e-3)
        e = est.estimate()
        assert e is not None
        q.append(e.q)
        var.append(e.stderr**2)
    assert np.mean(var) == pytest.approx(np.var(q, ddof=1), rel=0.08)


def test_a_one_hertz_dither_is_resolved() -> None:
    est = QFromDither(8)
    _dithered(est, 8, np.random.default_rng(0), 0.0, delta=0.5)  # ptp of f: 1 Hz
    e = est.estimate()
    assert e is not None and e.q == pytest.approx(10.0, rel=1e-2)


def test_rejected_phases_do_not_displace_the_window() -> None:
    """Phases that carry no frequency (a lead, or θ = π) are dropped, not stored: the
    estimate from the last eight good windows is unchanged by them."""
    est = QFromDither(8)
    _dithered(est, 8, np.random.default_rng(1), 1e-4)
    before = est.estimate()
    for k in range(4):
        est.add(1.0 + k, 250.0, 0.2)
        est.add(1.0 + k, 250.0, -math.pi)
    assert est.estimate() == before


def test_a_reset_loop_starts_afresh() -> None:
    gains = LoopGains.for_bandwidth(1.0, 0.05, 0.013)
    loop = PiLoop(gains, 100.0)
    for _ in range(3):
        loop.update(150.0)
    loop.reset(200.0)
    assert loop.freq_hz == 200.0
    assert loop.update(201.0) == pytest.approx(200.0 + gains.kp + gains.integral_step)


def test_the_gains_keep_their_bandwidth_and_refusals_name_the_update_rate() -> None:
    assert LoopGains.for_bandwidth(0.7, 0.05, 0.0).bandwidth_Hz == 0.7
    with pytest.raises(ValueError, match=r"every 900 ms \(at most 0\.28 Hz\)$"):
        LoopGains.for_bandwidth(1.0, 0.9, 0.0)
    with pytest.raises(ValueError, match=r"^the Q regression needs at least 8 windows$"):
        QFromDither(5)


def test_allan_deviation_of_white_frequency_noise() -> None:
    """White frequency noise σ per sample: the overlapping Allan deviation at τ = m/rate is
    σ/√m (its closed form for white FM), and the τ asked for are the τ returned."""
    rng = np.random.default_rng(7)
    sigma, rate = 1e-3, 20.0
    record = 242.0 + rng.normal(0.0, sigma, 40_000)
    taus = np.array([0.05, 0.2, 1.0, 5.0])
    got_taus, dev = allan_deviation(record, rate, taus)
    np.testing.assert_allclose(got_taus, taus)
    np.testing.assert_allclose(dev, sigma / np.sqrt(taus * rate), rtol=0.08)
