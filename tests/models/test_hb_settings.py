"""Harmonic balance's settings and its ways of stopping: what the documentation states.

- `HBSettings` refuses what it documents as meaningless (at the edges: 1 harmonic is
  allowed, 0 is not; `peak_band_max` from the usual band's end 1.8 f_n on, finite).
- The FFT length is the module's stated rule: a power of two ≥ 4(2H + 1), at least 64.
- A curve that reaches `max_points` stops with status "no-convergence" and says so; a
  requested frequency the curve never reached gets no point and the curve's reason.
"""

from __future__ import annotations

import math

import pytest

from labrig.models import ModelError, load_actuator, published_cubic
from labrig.models.harmonic_balance import (
    HarmonicBalance,
    HBSettings,
    response_at,
    response_curve,
)


@pytest.fixture(scope="module")
def cubic():
    return published_cubic(load_actuator())


@pytest.mark.parametrize(
    "kw",
    [
        dict(harmonics=1),
        dict(harmonics=5, max_harmonics=5),
        dict(max_iter=1),
        dict(peak_band_max=1.8),
    ],
)
def test_settings_at_their_edges_are_accepted(kw) -> None:
    settings = HBSettings(**kw)
    for key, value in kw.items():
        assert getattr(settings, key) == value


@pytest.mark.parametrize(
    ("kw", "message"),
    [
        (dict(harmonics=0), "1 <= harmonics <= max_harmonics"),
        (dict(harmonics=6, max_harmonics=5), "1 <= harmonics <= max_harmonics"),
        (dict(max_iter=0), "max_iter >= 1"),
        (dict(residual_tol=0.0), "tolerances must be > 0"),
        (dict(peak_residual_tol=0.0), "tolerances must be > 0"),
        (dict(tol=0.0), "tolerances must be > 0"),
        (dict(peak_band_max=1.79), "must be a finite number >= 1.8"),
        (dict(peak_band_max=math.inf), "must be a finite number >= 1.8"),
    ],
)
def test_meaningless_settings_are_refused(kw, message) -> None:
    with pytest.raises(ModelError, match=message.replace("(", r"\(")):
        HBSettings(**kw)


@pytest.mark.parametrize("h", [1, 7, 8, 15, 16, 31, 32, 100, 320])
def test_the_fft_length_is_the_smallest_power_of_two_of_the_stated_rule(cubic, h) -> None:
    hb = HarmonicBalance(cubic, 2150.0, 150.0, 0.02, harmonics=h)
    need = 4 * (2 * h + 1)
    assert hb.N & (hb.N - 1) == 0  # a power of two
    assert max(64, need) <= hb.N
    assert hb.N == 64 or need > hb.N // 2  # the smallest such


def test_a_curve_that_reaches_max_points_stops_and_says_so(cubic) -> None:
    curve = response_curve(cubic, 2150.0, 150.0, 200.0, 300.0, 0.02, HBSettings(max_points=5))
    assert curve.status == "no-convergence"
    assert curve.message == "stopped after 5 points"
    assert (curve.dc_V, curve.ac_V, curve.damping) == (2150.0, 150.0, 0.02)  # as asked
    assert len(curve.points) == 5 and curve.points[-1].freq_hz < 300.0


def test_a_frequency_the_curve_never_reached_has_no_point_and_the_curve_s_reason(cubic):
    """Five points from 200 Hz: 300 Hz is never reached; its sample is empty and carries
    the curve's status and message, while 200 Hz (the curve's start) has its point."""
    curve, samples = response_at(
        cubic, 2150.0, 150.0, [200.0, 300.0], 0.02, HBSettings(max_points=5)
    )
    first, last = samples
    assert first.status == "ok" and len(first.points) == 1
    assert first.points[0].freq_hz == pytest.approx(200.0, rel=1e-9)
    assert last.freq_hz == 300.0 and last.points == ()
    assert (last.status, last.message) == (curve.status, curve.message)
