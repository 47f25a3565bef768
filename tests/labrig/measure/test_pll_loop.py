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

from labrig.measure.pll import LoopGains, PiLoop, QFromDither, ring_time_s


def sdof_phase(f: float, fr: float, q: float) -> float:
    h = 1.0 / (1.0 - (f / fr) ** 2 + 1j * (f / fr) / q)
    return float(np.angle(h))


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
