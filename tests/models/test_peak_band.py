"""The peak searches past the usual band's end (1.8 f_n): harmonic balance and the branch sweep.

A curve still climbing at 1.8 f_n is followed on (up to 3 f_n); a peak inside the old band
gives the same answer as before. The case past the band is a constructed Duffing-like cubic
(f_n = 100 Hz, strongly hardening), whose peak lies near 2 f_n; it is checked against time
integration (scipy DOP853 through `settle`), independent of harmonic balance.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import pytest

from labrig.models import FullModel, load_actuator
from labrig.models.cubic import CubicModel, published_cubic
from labrig.models.errors import ModelError, NoConvergenceError
from labrig.models.frequency_sweep import SweepSettings, settle
from labrig.models.harmonic_balance import SEARCH_LIMITS, HBSettings, find_peak
from labrig.models.hysteresis import BRANCH_BAND, _leg, _peak_of, _Point

F_N_HZ = 100.0
DC_V, AC_V, ZETA = 1000.0, 100.0, 0.1


@pytest.fixture(scope="module")
def params():
    return load_actuator()


@pytest.fixture(scope="module")
def duffing(params) -> CubicModel:
    """λ̈ + ω0² x + β x³ = forcing, x = λ − λ0, forced through the cubic's C2ᵥΦ²λ term.

    Sized by the Duffing backbone ω ≈ ω0 √(1 + ¾ β A²/ω0²) and the peak amplitude
    A ≈ F/(2 ζ ω0 ω): a peak of about A = 0.5 at ω ≈ 2 ω0.
    """
    lam0, w0, amp = params.lambda1_pre, 2.0 * math.pi * F_N_HZ, 0.5
    force = 2.0 * ZETA * w0 * (2.0 * w0) * amp
    beta = 4.0 * w0**2 / amp**2
    c = -force / (2.0 * DC_V * AC_V * lam0)  # c Φ² λ: 2 c Φ_DC Φ_AC λ0 sin τ drives it
    return CubicModel(params, C1=-w0**2 * lam0 - beta * lam0**3,
                      C2=w0**2 - c * DC_V**2 + 3.0 * beta * lam0**2, C2_voltage=c,
                      C3=-3.0 * beta * lam0, C4=beta, expansion_stretch=lam0,
                      origin="constructed")


def _integrated(model, freq_hz: float, state: tuple[float, float]) -> float:
    """The amplitude time integration settles to from `state` at `freq_hz` (drive phase 0)."""
    out = settle(model, DC_V, AC_V, ZETA, [freq_hz],
                 SweepSettings(rtol=1e-8, atol=1e-10, amplitude_rtol=1e-6),
                 y0=np.array([state[0], state[1], model.zeta_default]), creep=False)
    assert out.points[0].converged
    return out.points[0].amplitude


def test_peak_past_the_old_band_is_found_and_is_a_periodic_solution(duffing) -> None:
    """Old band: 'no peak', still climbing at its end; now the peak near 2 f_n, and time
    integration at that frequency, from harmonic balance's state, keeps its amplitude."""
    with pytest.raises(NoConvergenceError, match="still climbing") as refused:
        find_peak(duffing, DC_V, AC_V, ZETA, HBSettings(peak_band_max=SEARCH_LIMITS[1]))
    assert "(0.6–1.8 f_n)" in str(refused.value)  # the band searched, as multiples of f_n
    peak = find_peak(duffing, DC_V, AC_V, ZETA)
    assert 1.9 * F_N_HZ < peak.freq_hz < 2.1 * F_N_HZ
    assert any("beyond the usual search band" in w for w in peak.curve.warnings)
    nodes = peak.curve.points
    i = int(np.argmax(peak.curve.amplitude))
    top = nodes[i]  # the curve's node next to the refined peak
    assert top.stable and abs(top.freq_hz - peak.freq_hz) < 2.0
    assert top.amplitude == pytest.approx(peak.amplitude, rel=5e-3)
    assert _integrated(duffing, top.freq_hz, top.state_at_phase_zero()) == pytest.approx(
        top.amplitude, rel=1e-4)
    # past the old band's end, below the peak, the same branch is lower: still climbing
    climbing = next(p for p in nodes[:i] if p.freq_hz > SEARCH_LIMITS[1] * F_N_HZ)
    assert climbing.stable and climbing.amplitude < top.amplitude
    assert _integrated(duffing, climbing.freq_hz, climbing.state_at_phase_zero()) == (
        pytest.approx(climbing.amplitude, rel=1e-4))


@pytest.mark.parametrize(("which", "dc_V", "ac_V"), [("cubic", 2150.0, 800.0),
                                                     ("full", 5000.0, 500.0)])
def test_peak_inside_the_old_band_is_unchanged(params, which, dc_V, ac_V) -> None:
    """Where the peak lies inside 0.6–1.8 f_n, the extended search answers bit for bit as
    the old band did (compares two settings of the same code: wiring, not the physics)."""
    model = FullModel(params) if which == "full" else published_cubic(params)
    old = find_peak(model, dc_V, ac_V, 0.02, HBSettings(peak_band_max=SEARCH_LIMITS[1]))
    new = find_peak(model, dc_V, ac_V, 0.02)
    assert (new.freq_hz, new.amplitude) == (old.freq_hz, old.amplitude)
    assert len(new.curve.points) == len(old.curve.points)
    assert new.curve.folds_hz == old.curve.folds_hz


def test_band_max_below_the_usual_band_is_refused() -> None:
    with pytest.raises(ModelError, match="peak_band_max"):
        HBSettings(peak_band_max=1.5)


class _CurveStepper:
    """A stand-in for the ODE stepper: every step settles to a given amplitude curve."""

    def __init__(self, amplitude) -> None:
        self.amplitude = amplitude
        self.settings = SweepSettings()
        self.steps = 0

    def run(self, freqs_hz: Sequence[float], state: np.ndarray, phase_rad: float,
            settings: SweepSettings | None = None
            ) -> list[tuple[float, bool, np.ndarray, float, float]]:
        self.steps += len(freqs_hz)
        return [(self.amplitude(f), True, state, phase_rad, 1.0)  # largest stretch 1.0
                for f in freqs_hz]


def _branch_leg_peak(peak_hz: float, beyond_hz: float | None) -> tuple[object, list[float]]:
    """The up leg of a sweep over a Lorentzian-like curve peaking at `peak_hz`."""
    stepper = _CurveStepper(lambda f: 1.0 / (1.0 + ((f - peak_hz) / 5.0) ** 2))
    band_hz = (BRANCH_BAND[0] * F_N_HZ, BRANCH_BAND[1] * F_N_HZ)
    first = _Point(90.0, stepper.amplitude(90.0), np.zeros(3), 0.0)
    leg = _leg(stepper, first, 1.0, 1.0, band_hz, 0.01, beyond_hz=beyond_hz)  # type: ignore[arg-type]
    found = _peak_of(stepper, leg, 1.0, 0.01)  # type: ignore[arg-type]
    return found, [p.freq_hz for p in leg.points]


def test_branch_leg_follows_a_climbing_curve_past_the_band() -> None:
    """A peak at 2.2 f_n: the old band ends the leg still climbing (no peak); extended, the
    leg goes on and zooms to it."""
    found, _ = _branch_leg_peak(220.0, beyond_hz=None)
    assert found is None
    found, freqs = _branch_leg_peak(220.0, beyond_hz=300.0)
    assert found is not None and found[0].freq_hz == pytest.approx(220.0, abs=0.01)
    assert max(freqs) < 300.0


def test_branch_leg_inside_the_band_is_unchanged() -> None:
    """A peak at 1.79 f_n, the leg reaching the band's end on the way down: the same steps
    and the same peak with and without the extension."""
    old, old_freqs = _branch_leg_peak(179.0, beyond_hz=None)
    new, new_freqs = _branch_leg_peak(179.0, beyond_hz=300.0)
    assert old_freqs == new_freqs and max(new_freqs) <= BRANCH_BAND[1] * F_N_HZ
    assert old is not None and new is not None and old[0].freq_hz == new[0].freq_hz
