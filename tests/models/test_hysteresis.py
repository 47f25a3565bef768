"""Harmonic balance's folds and Floquet labels against stepped ODE sweeps up and down.

The two-fold case of issue 14: full model, 2150 V DC + 800 V AC, ζ_d = 0.02. The oracle is
time integration (scipy's DOP853 through `models.frequency_sweep.settle`), a method
independent of harmonic balance: swept up, the response must stay on the upper branch
0.15 Hz below the predicted upper fold and have jumped down 0.15 Hz above it; swept down,
likewise at the lower fold. The dashpot is frozen in both methods (harmonic balance freezes
it; a live one creeps the curve by tenths of a Hz over a sweep of seconds).
"""

from __future__ import annotations

import numpy as np
import pytest

from labrig.models import ModelError
from labrig.models.frequency_sweep import SweepSettings
from labrig.models.harmonic_balance import response_at
from labrig.models.hysteresis import Jump, _stepped, stepped_sweeps, updown_sweep

DC_V, AC_V, ZETA = 2150.0, 800.0, 0.02
#: The sweeps' probes lie this far on either side of each predicted fold.
OFFSET_HZ = 0.15
BELOW_HZ, ABOVE_HZ = 249.9, 252.0  # outside the fold band: a single periodic solution


def test_ode_sweeps_up_and_down_jump_within_0p2_hz_of_the_floquet_folds(full) -> None:
    curve, samples = response_at(full, DC_V, AC_V, [BELOW_HZ, ABOVE_HZ], ZETA)
    assert curve.status == "ok"
    kinds = [b.kind for b in curve.bifurcations]
    assert kinds == ["fold", "fold"]  # named from the Floquet multiplier crossing +1
    lo, hi = sorted(curve.folds_hz)
    # Floquet labels: the middle branch (between the folds, amplitude between the outer
    # two) is the unstable one; outside the band the single solution is stable.
    assert all(len(s.points) == 1 and s.points[0].stability == "stable" for s in samples)
    inside = [p for p in curve.points if lo < p.freq_hz < hi]
    assert {p.stability for p in inside} == {"stable", "unstable"}
    # the ODE sweeps start on the (only) periodic state outside the band: no transient
    starts = [s.points[0].state_at_phase_zero() for s in samples]
    paths = [[BELOW_HZ, 250.6, hi - OFFSET_HZ, hi + OFFSET_HZ],
             [ABOVE_HZ, 251.5, lo + OFFSET_HZ, lo - OFFSET_HZ]]
    up, down = stepped_sweeps(full, DC_V, AC_V, ZETA, paths,
                              SweepSettings(rtol=1e-5, atol=1e-7, amplitude_rtol=1e-3),
                              dashpot="frozen", start_states=starts)
    assert up.converged.all() and down.converged.all()
    # (samples come in increasing frequency)
    _, at = response_at(full, DC_V, AC_V, [lo - OFFSET_HZ, lo + OFFSET_HZ,
                                          hi - OFFSET_HZ, hi + OFFSET_HZ], ZETA)
    only_below_lo = max(p.amplitude for p in at[0].points)
    lower_above_lo = min(p.amplitude for p in at[1].points)
    upper_below_hi = max(p.amplitude for p in at[2].points)
    only_above_hi = min(p.amplitude for p in at[3].points)
    # up: on the upper branch just below the upper fold, on the lower one just above it
    assert up.amplitude[2] == pytest.approx(upper_below_hi, rel=2e-3)
    assert up.amplitude[3] == pytest.approx(only_above_hi, rel=2e-3)
    # down: on the lower branch just above the lower fold, jumped up just below it
    assert down.amplitude[2] == pytest.approx(lower_above_lo, rel=2e-3)
    assert down.amplitude[3] == pytest.approx(only_below_lo, rel=2e-3)
    assert any(abs(j.freq_hz - hi) < 0.2 and j.amplitude_after < j.amplitude_before
               for j in up.jumps)
    assert any(abs(j.freq_hz - lo) < 0.2 and j.amplitude_after > j.amplitude_before
               for j in down.jumps)


def test_jumps_are_the_steps_with_a_large_relative_change() -> None:
    """Wiring only: the jump rule on made-up amplitudes (no physics)."""
    sweep = _stepped("up", np.array([1.0, 2.0, 3.0, 4.0]), np.array([1.0, 1.05, 0.5, 0.48]),
                     np.ones(4, dtype=bool))
    assert sweep.jumps == (Jump("up", 2.0, 3.0, 1.05, 0.5),)
    assert sweep.jumps[0].freq_hz == 2.5


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"damping": 0.0}, "without damping"),
    ({"dashpot": "sticky"}, "dashpot"),
    ({"ac_V": 0.0}, "Φ_AC"),
    ({"paths_hz": [[250.0, 251.0], [251.0, 250.0, 249.0]]}, "same number"),
    ({"paths_hz": [[250.0, 251.0, 250.5]]}, "monotonic"),
])
def test_bad_sweeps_are_refused_with_the_reason(full, kwargs, match) -> None:
    args = {"dc_V": DC_V, "ac_V": AC_V, "damping": ZETA, "paths_hz": [[250.0, 251.0]]}
    with pytest.raises(ModelError, match=match):
        stepped_sweeps(full, **(args | kwargs))
    with pytest.raises(ModelError, match="two different"):
        updown_sweep(full, DC_V, AC_V, [250.0, 250.0], ZETA)


def test_a_grid_cell_s_stable_branches_hold_and_end_at_its_folds(full) -> None:
    """5 kV + 500 V AC, a cell of the stability grid whose curve bends 10 Hz.

    Started on harmonic balance's upper branch 0.15 Hz below the upper fold and on its
    lower branch 0.15 Hz above the lower fold, time integration stays there (both labelled
    stable) and jumps once the step crosses the fold.
    """
    dc_V, ac_V = 5000.0, 500.0
    curve, _ = response_at(full, dc_V, ac_V, [250.0, 266.0], ZETA)
    lo, hi = sorted(curve.folds_hz)
    assert [b.kind for b in curve.bifurcations] == ["fold", "fold"] and hi - lo > 5.0
    _, at = response_at(full, dc_V, ac_V, [250.0, lo - OFFSET_HZ, lo + OFFSET_HZ,
                                          hi - OFFSET_HZ, hi + OFFSET_HZ, 266.0], ZETA)
    at = at[1:-1]  # the curve starts below the band, where the solution is unique
    upper = max(at[2].points, key=lambda p: p.amplitude)
    lower = min(at[1].points, key=lambda p: p.amplitude)
    assert upper.stability == lower.stability == "stable"
    paths = [[hi - OFFSET_HZ, hi + OFFSET_HZ], [lo + OFFSET_HZ, lo - OFFSET_HZ]]
    up, down = stepped_sweeps(full, dc_V, ac_V, ZETA, paths,
                              SweepSettings(rtol=1e-5, atol=1e-7, amplitude_rtol=1e-3),
                              dashpot="frozen", start_states=[upper.state_at_phase_zero(),
                                                              lower.state_at_phase_zero()])
    assert up.amplitude[0] == pytest.approx(upper.amplitude, rel=2e-3)
    assert up.amplitude[1] == pytest.approx(min(p.amplitude for p in at[3].points), rel=2e-3)
    assert down.amplitude[0] == pytest.approx(lower.amplitude, rel=2e-3)
    assert down.amplitude[1] == pytest.approx(max(p.amplitude for p in at[0].points), rel=2e-3)


def test_the_frozen_dashpot_stays_frozen_in_the_equation_of_motion(full) -> None:
    """Time integration calls a model's own faster terms (once a one-pass `accel_dashpot`,
    now the compiled `sine_batch_rhs`) only where the model's class defines them; found
    through the frozen wrapper's delegation they gave the live dashpot's rate, and the
    frozen sweeps moved by 0.1–0.25 Hz. The oracle: dζ/dt = 0, and g is the full model's
    own `accel`."""
    from labrig.models.dynamics import SineBatch, _rhs_factory
    from labrig.models.hysteresis import _FrozenDashpot

    lam = np.array([1.9, 2.2, 2.6])
    zeta = np.array([1.5, 2.0, 2.9])  # away from relaxed: the live dashpot moves here
    rate = np.array([0.3, -0.2, 0.1])
    assert np.all(np.abs(full.dashpot_rate(lam, zeta)) > 0)
    # The sweeps' sine drive too: the compiled right-hand side is the full model's, and the
    # wrapper must not reach it either.
    sine = SineBatch(2150.0, 0.0, np.full(3, 1500.0), np.zeros(3))
    for voltage in (lambda t: np.full(3, 2150.0), sine):
        rhs = _rhs_factory(_FrozenDashpot(full), voltage, 10.0, 3)
        out = rhs(0.0, np.concatenate([lam, rate, zeta]))
        np.testing.assert_array_equal(out[6:], 0.0)
        np.testing.assert_allclose(out[3:6], -full.accel(lam, 2150.0, zeta) - 10.0 * rate,
                                   rtol=1e-12)


def test_the_frozen_dashpot_model_survives_pickling(full) -> None:
    """A sweep with workers > 1 sends its model to other processes. The delegating
    wrapper's `__getattr__` looked up `_model` before unpickling had set it and recursed
    without end; in a process pool's worker that hung the sweep (found when a benchmark
    sent a wrapper of the same kind)."""
    import pickle

    from labrig.models.hysteresis import _FrozenDashpot

    back = pickle.loads(pickle.dumps(_FrozenDashpot(full)))
    assert back.name == full.name
    np.testing.assert_array_equal(back.dashpot_rate(np.ones(2), np.ones(2)), 0.0)
