"""The peak a stepped ODE sweep reaches by following its branch, against harmonic balance.

The oracle is time integration (scipy's DOP853 through `models.frequency_sweep.settle`),
independent of harmonic balance: each step starts from the state and drive phase the last
one ended in, a jump is bisected, and the dashpot is frozen as harmonic balance has it. On
a folded curve the sweep up follows the upper branch to its end, so its largest amplitude
is harmonic balance's peak (the curve's maximum, at or just before the upper fold), and its
jump lies at harmonic balance's Floquet-labelled fold.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from labrig.models import ModelError
from labrig.models.dynamics import start_state
from labrig.models.harmonic_balance import find_peak
from labrig.models.hysteresis import _leg, _Point, branch_peak

ZETA = 0.02


def _f_n(model, dc_V: float) -> float:
    return start_state(model, dc_V).omega_n_rad_s / (2.0 * math.pi)


def test_time_integration_s_branch_peak_is_harmonic_balance_s_peak_on_a_folded_curve(full):
    """2150 V + 800 V AC, the two-fold case: the sweep up jumps at the upper fold."""
    dc_V, ac_V = 2150.0, 800.0
    hb = find_peak(full, dc_V, ac_V, ZETA)
    # the peak search stops past the upper fold, where the peak's branch ends (decision 0057)
    assert [b.kind for b in hb.curve.bifurcations] == ["fold"]
    upper_fold = max(hb.curve.folds_hz)
    f_n = _f_n(full, dc_V)
    # start below the band (a single periodic solution there), coarse 0.32 Hz steps
    ref = branch_peak(full, dc_V, ac_V, ZETA, start=249.6 / f_n, band=(0.9, 1.1),
                      step=0.32 / f_n, resolution_hz=0.02)
    assert ref.direction == "up"
    assert ref.freq_hz == pytest.approx(hb.freq_hz, abs=0.05)
    assert ref.amplitude == pytest.approx(hb.amplitude, rel=5e-3)
    down = [j for j in ref.jumps if j.amplitude_after < j.amplitude_before]
    assert down, "the sweep up must fall off the upper branch"
    # bisected to the promised step, and at the Floquet fold
    assert abs(down[0].to_hz - down[0].from_hz) <= 0.02 + 1e-9
    assert down[0].from_hz == pytest.approx(upper_fold, abs=0.2)


def test_time_integration_s_peak_without_a_fold_is_harmonic_balance_s_peak(full):
    """2150 V + 150 V AC: no fold at ζ_d = 0.02, an ordinary peak zoomed to 0.01 Hz."""
    dc_V, ac_V = 2150.0, 150.0
    hb = find_peak(full, dc_V, ac_V, ZETA)
    assert hb.curve.folds_hz == ()
    f_n = _f_n(full, dc_V)
    ref = branch_peak(full, dc_V, ac_V, ZETA, start=(hb.freq_hz - 2.0) / f_n, band=(0.9, 1.1),
                      step=1.0 / f_n)
    assert not ref.jumped and ref.jumps == ()
    assert ref.resolution_hz <= 0.01
    assert ref.freq_hz == pytest.approx(hb.freq_hz, abs=0.05)


class _FakeStepper:
    """Wiring only: a branch whose amplitude is its frequency, ending at 100.123 Hz."""

    END_HZ = 100.123

    def __init__(self) -> None:
        self.calls = 0

    def run(self, freqs_hz, state, phase_rad, settings=None):
        self.calls += 1
        return [(f if f <= self.END_HZ else 1.0, True, np.array([f, 0.0, 0.0]), 0.0, 1.0)
                for f in freqs_hz]  # (amplitude, settled, state, phase, largest stretch)


def test_bisection_ends_one_promised_step_before_the_jump() -> None:
    """Wiring only (no physics): the bisection's bookkeeping on a made-up branch."""
    stepper = _FakeStepper()
    leg = _leg(stepper, _Point(95.0, 95.0, np.zeros(3), 0.0), 1.0, 2.0, (50.0, 200.0),  # type: ignore[arg-type]
               0.01)
    (at, jump), = leg.jumps
    assert leg.points[at].freq_hz == jump.from_hz
    assert 0 < jump.to_hz - jump.from_hz <= 0.01
    assert jump.from_hz <= _FakeStepper.END_HZ < jump.to_hz
    assert stepper.calls < 30  # coarse steps, then about two per halving


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"damping": 0.0}, "without damping"),
    ({"ac_V": 0.0}, "Φ_AC"),
    ({"start": 2.0}, "band"),
    ({"band": (1.2, 0.8)}, "band"),
    ({"step": 0.5}, "step"),
    ({"resolution_hz": 50.0}, "resolution"),
    ({"resolution_hz": -1.0}, "resolution"),
])
def test_nonsense_sweeps_are_refused_with_the_reason(full, kwargs, match) -> None:
    args = {"dc_V": 2150.0, "ac_V": 800.0, "damping": ZETA}
    with pytest.raises(ModelError, match=match):
        branch_peak(full, **(args | kwargs))


class _ClimbingStepper(_FakeStepper):
    """Wiring only: a branch climbing without a top, its orbit's stretch f / 100."""

    def run(self, freqs_hz, state, phase_rad, settings=None):
        self.calls += 1
        return [(f, True, np.array([f, 0.0, 0.0]), 0.0, f / 100.0) for f in freqs_hz]


def test_a_branch_whose_orbit_reaches_the_stop_stretch_ends_with_a_stretch_limit() -> None:
    """Wiring only: the first step whose orbit reaches `stop_stretch` ends the sweep (the
    film tears there); without it the leg climbs on to the band's end."""
    from labrig.models.errors import StretchLimitError

    first = _Point(95.0, 95.0, np.zeros(3), 0.0)
    with pytest.raises(StretchLimitError, match=r"at 105 Hz reaches stretch 1\.05, past "
                                                r"the film's limit 1\.04"):
        _leg(_ClimbingStepper(), first, 1.0, 2.0, (50.0, 200.0), 0.01,  # type: ignore[arg-type]
             stop_stretch=1.04)
    leg = _leg(_ClimbingStepper(), first, 1.0, 2.0, (50.0, 200.0), 0.01)  # type: ignore[arg-type]
    assert leg.points[-1].freq_hz == pytest.approx(199.0)
