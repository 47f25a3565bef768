"""Tracking against oracles from outside the tracker: the resonator's phase and the loop design.

- The phase error a tracking row records is the displacement's phase minus the setpoint
  (−π/2). For a single-degree-of-freedom resonator driven at f below its natural frequency
  f_r the displacement lags by θ = atan2(r/Q, 1 − r²) < π/2 (r = f/f_r), so the error
  π/2 − θ is positive; above f_r it is negative. The virtual plant's truth gives f_r at
  every row and its damping ratio 0.05 gives Q = 10.
- A bandwidth B changed during a run retunes the PI loop to the gains its design states
  (labrig.measure.pll): the integral step 1 − e^{−2πBT} per update T, and the proportional
  gain Kp = Ki·τ_r with τ_r = Q/(πf_r) (the PI zero on the resonator's pole).
- The rows against the protocol (the dither ±δ, the measured drive, k = m(2πf)²), Q from
  the compliance, four windows per block, and a laser delay the plant does not have, whose
  shift of the lock the SDOF phase predicts.

Every run here is on the shipped sim.toml at 5 kS/s (tests/labrig/fast_bench.py): the same
plant and 0.1 s blocks at a quarter of the cost, so the mutation run can afford them.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from labrig.measure.programme import steps
from labrig.measure.track_run import run_track
from labrig.measure.tracking import TrackSettings
from tests.labrig.fast_bench import fast_config

PLANT_Q = 10.0  # the virtual plant's damping ratio 0.05: Q = 1/(2ζ)


@pytest.fixture(scope="module")
def sim_config(tmp_path_factory):
    """This module's `sim_bench` (tests/labrig/conftest.py) opens the 5 kS/s bench."""
    return fast_config(tmp_path_factory.mktemp("bench"))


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


# -- one hold, read against the protocol --------------------------------------------------------
def _fast_run(tmp_path, **kw: object):
    from labrig.bench.instruments import open_bench

    bench = open_bench(fast_config(tmp_path))
    try:
        base: dict[str, object] = dict(ac_V=150.0, programme=steps([2000.0], 3.0, 2000.0))
        base.update(kw)
        settings = TrackSettings(**base)  # type: ignore[arg-type]
        outcome = run_track(bench, settings, tmp_path / "s.h5")
        masses = (bench.config.actuator.end_mass_kg, bench.config.actuator.actuator_mass_kg)
    finally:
        bench.close()
    assert outcome.result.exit_status == "success", outcome.result.reason
    return outcome, settings, masses


def test_the_rows_carry_the_drive_the_dither_and_the_stiffness_the_design_states(tmp_path):
    """One hold, read against the protocol: the drive carries the dither ±δ, δ = 0.05
    linewidths f/Q, in half-periods of `dither_windows` windows; the measured HV is the
    commanded 2000 V + 150 V; k_end = m_end(2πf)² and m·(2πf)² for the paper's mass, with
    σ(k) = 2kσ(f)/f; Q from the dither and from the compliance both the plant's 10; the
    tracked f_r on the plant's truth."""
    outcome, settings, (m_end, m_paper) = _fast_run(tmp_path)
    rows, truth = outcome.rows, outcome.truth_Hz
    locked = rows["locked"]
    assert locked.sum() > 40
    f = rows["freq_Hz"][locked]
    assert np.sqrt(np.mean((f - truth[locked]) ** 2)) < 0.03
    # the dither: a whole block of windows after the lock, ±δ about the loop's frequency
    last = rows[locked][-24:]
    delta = settings.dither_linewidths * last["freq_Hz"] / last["q"]
    offset = last["drive_freq_Hz"] - last["freq_Hz"]
    np.testing.assert_allclose(np.abs(offset), delta, rtol=0.05)
    signs = np.sign(offset)
    assert np.all(signs[0::2] == signs[1::2])  # two windows each side
    assert np.all(signs[2::4] == -signs[0::4])  # then the other side
    np.testing.assert_allclose(last["dc_V"], 2000.0, atol=1.0)
    np.testing.assert_allclose(last["ac_V"], 150.0, rtol=0.005)
    omega_sq = (2 * math.pi * last["freq_Hz"]) ** 2
    np.testing.assert_allclose(last["stiffness_N_per_m"], m_end * omega_sq, rtol=1e-12)
    np.testing.assert_allclose(last["stiffness_paper_N_per_m"], m_paper * omega_sq, rtol=1e-12)
    np.testing.assert_allclose(
        last["stiffness_stderr_N_per_m"],
        2 * last["stiffness_N_per_m"] * last["freq_stderr_Hz"] / last["freq_Hz"],
        rtol=1e-12,
    )
    assert np.all(np.isfinite(last["freq_stderr_Hz"])) and np.all(last["freq_stderr_Hz"] < 0.03)
    assert last["q"][-1] == pytest.approx(PLANT_Q, rel=0.03)
    assert 0 < last["q_stderr"][-1] < 0.1
    np.testing.assert_allclose(last["q_compliance"], PLANT_Q, rtol=0.05)
    np.testing.assert_allclose(last["model_freq_Hz"], truth[locked][-24:], atol=0.3)


def test_the_compliance_estimator_sets_q_from_the_amplitude(tmp_path) -> None:
    """`q_estimator = "compliance"`: once locked, Q is the amplitude over the AC times the
    static compliance (the row's q_compliance), the plant's Q = 10 within 5 %."""
    outcome, _, _ = _fast_run(tmp_path, q_estimator="compliance")
    rows = outcome.rows
    after = rows["locked"] & (rows["time_s"] > rows["time_s"][rows["locked"]][0])
    np.testing.assert_array_equal(rows["q"][after], rows["q_compliance"][after])
    assert np.all(np.isnan(rows["q_stderr"][after]))
    np.testing.assert_allclose(rows["q"][after], PLANT_Q, rtol=0.05)


def test_a_laser_delay_the_plant_does_not_have_moves_the_lock_as_the_sdof_says(tmp_path):
    """The virtual plant's displacement has no delay behind the HV monitor; telling the
    tracker it has τ = 0.2 ms adds 2πfτ to every phase, so the loop holds the *corrected*
    phase at −90°: the true lag there is π/2 + 2πfτ, which the SDOF puts at the f solving
    atan2(r/Q, 1 − r²) = π/2 + 2πfτ (3.9 Hz above the plant's f_r at Q = 10)."""
    from scipy.optimize import brentq

    tau = 2e-4
    outcome, _, _ = _fast_run(tmp_path, laser_delay_s=tau)
    rows, truth = outcome.rows, outcome.truth_Hz
    locked = rows["locked"]
    assert locked.sum() > 40
    fr = float(np.mean(truth[locked]))

    def lag_minus_target(f: float) -> float:
        r = f / fr
        return math.atan2(r / PLANT_Q, 1 - r * r) - (math.pi / 2 + 2 * math.pi * f * tau)

    expected = brentq(lag_minus_target, fr, fr + 30.0)
    assert expected - fr > 3.0
    assert float(np.mean(rows["freq_Hz"][locked])) == pytest.approx(expected, abs=0.15)


def test_four_windows_per_block_track_the_plant_as_well(tmp_path) -> None:
    """Four loop updates per block (each demodulating its own quarter block): the rows come
    four per block, 25 ms apart, and follow the plant's truth."""
    outcome, _, _ = _fast_run(tmp_path, windows_per_block=4)
    rows, truth = outcome.rows, outcome.truth_Hz
    assert outcome.window_s == pytest.approx(0.025)
    np.testing.assert_allclose(np.diff(rows["time_s"][rows["locked"]])[:20], 0.025, atol=1e-9)
    locked = rows["locked"]
    assert locked.sum() > 80
    assert np.sqrt(np.mean((rows["freq_Hz"][locked] - truth[locked]) ** 2)) < 0.03
