"""Tracking against oracles from outside the tracker: the resonator's phase and the loop design.

- The phase error a tracking row records is the displacement's phase minus the setpoint
  (−π/2). For a single-degree-of-freedom resonator driven at f below its natural frequency
  f_r the displacement lags by θ = atan2(r/Q, 1 − r²) < π/2 (r = f/f_r), so the error
  π/2 − θ is positive; above f_r it is negative. The virtual plant's truth gives f_r at
  every row and its damping ratio 0.05 gives Q = 10.
- A bandwidth B changed during a run retunes the PI loop to the gains its design states
  (labrig.measure.pll): the integral step 1 − e^{−2πBT} per update T, and the proportional
  gain Kp = Ki·τ_r with τ_r = Q/(πf_r) (the PI zero on the resonator's pole).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from labrig.measure.programme import steps
from labrig.measure.track_run import run_track
from labrig.measure.tracking import TrackSettings

PLANT_Q = 10.0  # the virtual plant's damping ratio 0.05: Q = 1/(2ζ)


def _sdof_phase_error(drive_hz: np.ndarray, resonance_hz: np.ndarray, q: float) -> np.ndarray:
    """π/2 − θ for the SDOF lag θ = atan2(r/Q, 1 − r²): the phase error once settled."""
    r = drive_hz / resonance_hz
    return math.pi / 2 - np.arctan2(r / q, 1.0 - r * r)


def test_the_phase_error_after_a_resonance_jump_has_the_resonators_sign(
    sim_bench, session_path
) -> None:
    """The plant's resonance jumps 8 Hz up at 5 s while the loop holds: the drive is then
    below f_r, so the recorded phase error is positive and, in every window whose drive
    frequency did not just change, equals the SDOF closed form at the plant's true f_r;
    before the jump the dither puts the drive either side and the error follows."""
    jump_s = 5.0
    bench = sim_bench(faults=(("resonance-jump", jump_s),))
    settings = TrackSettings(
        ac_V=150.0,
        programme=steps([2000.0], 4.0, 2000.0),
        on_lock_loss="hold",
        hold_timeout_s=3.0,
    )
    outcome = run_track(bench, settings, session_path)
    rows, truth = outcome.rows, outcome.truth_Hz
    t = rows["time_s"]
    # a window whose drive frequency is the previous window's: the resonator has settled
    settled = np.zeros(rows.size, dtype=bool)
    settled[1:] = rows["drive_freq_Hz"][1:] == rows["drive_freq_Hz"][:-1]
    tracking = (t > 3.6) & (t < jump_s + 1.5) & settled
    expected = _sdof_phase_error(rows["drive_freq_Hz"], truth, PLANT_Q)
    assert tracking.sum() > 20
    np.testing.assert_allclose(rows["phase_error_rad"][tracking], expected[tracking], atol=0.03)
    after = (t > jump_s) & (t < jump_s + 1.5)
    assert np.all(rows["phase_error_rad"][after] > 0.1)  # drive below the jumped resonance
    before = (t > 3.6) & (t < jump_s) & settled
    below = rows["drive_freq_Hz"][before] < truth[before]
    assert below.any() and (~below).any()  # the dither crosses f_r
    assert np.all(np.sign(rows["phase_error_rad"][before]) == np.where(below, 1.0, -1.0))
    unlock = [e for e in outcome.events if e.kind == "unlock"]
    assert unlock and "phase error +" in unlock[0].message


def test_a_bandwidth_changed_during_the_run_retunes_the_loop(sim_bench, session_path) -> None:
    """After `set_bandwidth(0.3)` the loop's gains are those of a 0.3 Hz loop: integral step
    1 − e^{−2π·0.3·T} and Kp/Ki = Q/(πf_r) at the plant's Q and resonance. The compliance Q
    estimator is used so that no Q update retunes the loop on the way (only the change can)."""
    bench = sim_bench()
    holder: dict[str, object] = {}

    def on_record(rec: object) -> None:
        if getattr(rec, "kind", None) == "lock":
            holder["plan"].set_bandwidth(0.3)  # type: ignore[attr-defined]

    settings = TrackSettings(
        ac_V=150.0, programme=steps([1500.0], 2.0, 2000.0), q_estimator="compliance"
    )
    outcome = run_track(
        bench,
        settings,
        session_path,
        record_sinks=[on_record],
        plan_hook=lambda p: holder.__setitem__("plan", p),
    )
    assert any(e.kind == "setting" and e.message == "bandwidth_Hz=0.3" for e in outcome.events)
    plan = holder["plan"]
    gains = plan.loop.gains  # type: ignore[attr-defined]
    update_s = outcome.window_s
    assert gains.bandwidth_Hz == 0.3
    assert gains.integral_step == pytest.approx(1.0 - math.exp(-2 * math.pi * 0.3 * update_s))
    ring_s = PLANT_Q / (math.pi * outcome.truth_Hz[-1])
    assert gains.kp / gains.ki_per_s == pytest.approx(ring_s, rel=0.02)
