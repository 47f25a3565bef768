"""Tracking runs on the virtual bench: lock, accuracy against the plant's truth, loss of lock,
exits and replay. The truth is the plant's (drivers.sim.plant), not the tracker's.

The bench is the shipped sim.toml at 5 kS/s (tests/labrig/fast_bench.py): the same plant,
limits, faults and 0.1 s blocks, a quarter of the cost per virtual second, so the module's
mutation run (tools/mutate.py) can afford these sessions for every mutant. The resonance
(≈ 250 Hz) is far below the 5 kS/s Nyquist margin, and every oracle is the plant's truth
at that rate."""

from __future__ import annotations

import re

import numpy as np
import pytest

from labrig.bench.safety import GuardViolation
from labrig.measure.programme import steps
from labrig.measure.track_run import run_track
from labrig.measure.tracking import TrackSettings
from labrig.models.errors import ConfigError
from labrig.replay import replay_track
from labrig.session.store import open_session
from tests.labrig.fast_bench import fast_config, write_fast_config


@pytest.fixture(scope="module")
def sim_config(tmp_path_factory):
    """This module's `sim_bench` (tests/labrig/conftest.py) opens the 5 kS/s bench."""
    return fast_config(tmp_path_factory.mktemp("bench"))


def quick(**kw: object) -> TrackSettings:
    base: dict[str, object] = dict(ac_V=150.0, programme=steps([2000.0], 4.0, 2000.0))
    base.update(kw)
    return TrackSettings(**base)  # type: ignore[arg-type]


def test_a_hold_locks_and_follows_the_plant(sim_bench, session_path) -> None:
    bench = sim_bench()
    outcome = run_track(bench, quick(), session_path)
    assert outcome.result.exit_status == "success"
    assert bench.daq.last_ao_V == 0.0
    rows = outcome.rows
    locked = rows["locked"]
    assert locked.sum() > 0.9 * 4.0 / outcome.window_s
    err = rows["freq_Hz"][locked] - outcome.truth_Hz[locked]
    assert np.sqrt(np.mean(err**2)) < 0.03  # the plant's phase resonance, 20 V/s-free hold
    # the creep is visible: the tracked f_r rises during the hold, as the plant's does
    assert rows["freq_Hz"][locked][-1] - rows["freq_Hz"][locked][0] > 0.05
    # Q from the dither against the plant's damping ratio 0.05 (Q = 10)
    assert rows["q"][locked][-1] == pytest.approx(10.0, rel=0.05)
    (rep,) = outcome.resonance_at
    assert rep["dc_V"] == 2000.0 and abs(rep["resonance_Hz"] - outcome.truth_Hz[-1]) < 0.03
    session = open_session(session_path)
    assert session.complete and session.attrs["exit_status"] == "success"
    assert session.track is not None and len(session.track) == rows.size
    kinds = [k for _, k, _ in session.events]
    assert "lock" in kinds and kinds[-1] == "stop"


def test_determinism_replay_reproduces_the_track_table_exactly(sim_bench, session_path) -> None:
    """Determinism: the replay re-runs the same plan code on the recorded blocks, so equality
    shows only that it is deterministic; the correctness oracle is the plant's truth, which
    the replayed frequencies must follow as closely as the run's did."""
    bench = sim_bench()
    outcome = run_track(
        bench, quick(programme=steps([1500.0, 1800.0], 1.5, 2000.0)), session_path
    )
    session = open_session(session_path)
    replayed = replay_track(session)
    assert len(replayed) == len(session.track)
    for name in session.track.dtype.names:
        again = np.array([getattr(r, name) for r in replayed])
        np.testing.assert_array_equal(again, session.track[name], err_msg=name)
    locked = np.array([r.locked for r in replayed])
    freq = np.array([r.freq_Hz for r in replayed])
    assert locked.sum() > 20
    err = freq[locked] - outcome.truth_Hz[locked]
    assert np.sqrt(np.mean(err**2)) < 0.05  # the plant's phase resonance


@pytest.mark.parametrize(
    ("fault", "answer"), [("laser-dim", "reacquire"), ("resonance-jump", "hold")]
)
def test_loss_of_lock_is_detected_within_a_second_and_answered(
    sim_bench, session_path, fault, answer
) -> None:
    at_s = 5.0
    bench = sim_bench(faults=((fault, at_s),))
    settings = quick(programme=steps([2000.0], 6.0, 2000.0), on_lock_loss=answer,
                     hold_timeout_s=1.0)
    outcome = run_track(bench, settings, session_path)
    assert outcome.result.exit_status == "success"
    unlock = [e for e in outcome.events if e.kind == "unlock"]
    assert unlock and at_s <= unlock[0].time_s < at_s + 1.0
    assert f"answer: {answer}" in unlock[0].message
    # the reason, with its value beyond the stated limit: the dimmed laser's amplitude per
    # volt below 60 % of its reference; the jumped resonance's phase error beyond 0.5 rad
    if fault == "laser-dim":
        why = re.search(
            r": amplitude (\d+)% of its reference \(limit 60%\); answer", unlock[0].message
        )
        assert why and int(why[1]) < 60
    else:
        why = re.search(r": phase error ([+-][\d.]+) rad \(limit ±0\.5\)", unlock[0].message)
        assert why and abs(float(why[1])) > 0.5
    relock = [e for e in outcome.events if e.kind == "lock" and e.time_s > unlock[0].time_s]
    assert relock  # re-acquired (directly, or after the hold timed out)
    rows = outcome.rows
    after = rows["locked"] & (rows["time_s"] > relock[0].time_s)
    err = rows["freq_Hz"][after] - outcome.truth_Hz[after]
    assert np.sqrt(np.mean(err**2)) < 0.05  # following the plant again (jumped or not)


def test_lock_loss_configured_to_stop_ends_the_run_at_zero_volts(sim_bench, session_path):
    bench = sim_bench(faults=(("resonance-jump", 4.0),))
    outcome = run_track(bench, quick(on_lock_loss="stop"), session_path)
    assert outcome.result.exit_status == "failed" and "lock lost" in outcome.result.reason
    assert bench.daq.last_ao_V == 0.0
    session = open_session(session_path)
    assert session.complete and session.attrs["exit_status"] == "failed"
    assert session.raw["drive_V"][-1] == 0.0
    # the replay reproduces what was recorded up to the stop
    replayed = replay_track(session)
    np.testing.assert_array_equal([r.freq_Hz for r in replayed], session.track["freq_Hz"])


def test_abort_and_faults_end_a_tracking_run_like_a_sweep(sim_bench, session_path) -> None:
    bench = sim_bench(faults=(("interlock-open", 3.5),))
    outcome = run_track(bench, quick(), session_path)
    assert outcome.result.exit_status == "failed" and "HV monitor" in outcome.result.reason
    assert bench.daq.last_ao_V == 0.0
    assert open_session(session_path).attrs["exit_status"] == "failed"


def test_a_programme_the_bench_cannot_drive_is_refused_before_any_file(
    sim_bench, session_path
) -> None:
    bench = sim_bench()
    with pytest.raises(GuardViolation, match="unipolar"):
        run_track(bench, quick(ac_V=300.0, programme=steps([200.0], 1.0, 2000.0)), session_path)
    with pytest.raises(GuardViolation, match="exceeds"):
        run_track(bench, quick(programme=steps([6000.0], 1.0, 2000.0)), session_path)
    assert not session_path.exists()


@pytest.mark.parametrize(
    ("kw", "message"),
    [
        (dict(ac_V=0.0), "ac_V"),
        (dict(on_lock_loss="pray"), "on_lock_loss"),
        (dict(phase_setpoint_rad=0.5), "phase_setpoint_rad"),
        (dict(bandwidth_Hz=-1.0), "bandwidth_Hz"),
        (dict(q_estimator="dither", dither_linewidths=0.0), "dither_linewidths"),
        (dict(lock_rad=0.6), "unlock_rad"),
    ],
)
def test_meaningless_settings_are_refused_in_one_line(kw, message) -> None:
    with pytest.raises(ConfigError, match=message):
        quick(**kw)


def test_the_loop_bandwidth_is_bounded_by_the_update_rate(sim_bench, session_path) -> None:
    bench = sim_bench()
    with pytest.raises(ConfigError, match="too high"):
        run_track(bench, quick(bandwidth_Hz=50.0), session_path)
    assert not session_path.exists()


def test_a_bandwidth_changed_during_the_run_is_recorded_and_replayed(
    sim_bench, session_path
) -> None:
    """The event and a deterministic replay (the retuned gains themselves are held to the
    loop design in test_tracking_oracles.py)."""
    bench = sim_bench()
    holder = {}

    def on_record(rec) -> None:
        if getattr(rec, "kind", None) == "lock":
            holder["plan"].set_bandwidth(0.3)

    run_track(bench, quick(programme=steps([1500.0], 2.0, 2000.0)), session_path,
              record_sinks=[on_record], plan_hook=lambda p: holder.__setitem__("plan", p))
    session = open_session(session_path)
    assert any(k == "setting" and m == "bandwidth_Hz=0.3" for _, k, m in session.events)
    replayed = replay_track(session)
    np.testing.assert_array_equal([r.freq_Hz for r in replayed], session.track["freq_Hz"])
    with pytest.raises(ConfigError, match="too high"):
        holder["plan"].set_bandwidth(100.0)


def test_the_cli_tracks_and_replays(tmp_path, capsys) -> None:
    import json

    from labrig.cli import main

    out = tmp_path / "t.h5"
    bench = ["--config", str(write_fast_config(tmp_path / "bench"))]
    # a fault after the programme's expected end: said in one warning line, not silently kept
    code = main(["track", *bench, "--ac-V", "100", "--steps", "1500", "--hold-s", "1.5",
                 "--fault", "overcurrent@5000", "--out", str(out), "--json"])
    printed = capsys.readouterr()
    summary = json.loads(printed.out)
    assert "warning: --fault overcurrent@5000 is after the run's expected" in printed.err
    assert "fires only if the lock is lost" in printed.err
    assert code == 0 and summary["exit_status"] == "success"
    assert {"file", "points", "duration_s", "lock_fraction", "resonance_at",
            "tracking_error_rms_Hz"} <= set(summary)
    assert summary["resonance_at"][0]["dc_V"] == 1500.0
    assert main(["replay", str(out), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["reproduced"] is True
    assert main(["track", *bench, "--ac-V", "100", "--steps", "1500", "--out",
                 str(tmp_path / "u.h5")]) == 2
    assert "--hold-s" in capsys.readouterr().err


def test_abort_ends_a_tracking_run_ramped_to_zero(sim_bench, session_path) -> None:
    bench = sim_bench()
    holder = {}

    def on_record(rec) -> None:
        if getattr(rec, "kind", None) == "lock":
            holder["engine"].abort("operator pressed abort")

    outcome = run_track(bench, quick(), session_path, record_sinks=[on_record],
                        engine_hook=lambda e: holder.__setitem__("engine", e))
    assert outcome.result.exit_status == "aborted"
    session = open_session(session_path)
    assert session.attrs["reason"] == "operator pressed abort"
    drive = session.raw["drive_V"]
    # ramped down, not cut: no step beyond the 150 V sine's own slew and the DC ramp
    sine_slew = 2 * np.pi * 260.0 * 150.0
    assert drive[-1] == 0.0
    assert np.max(np.abs(np.diff(drive))) * bench.sample_rate_Hz < sine_slew + 2 * 2000.0
    assert bench.daq.last_ao_V == 0.0


def test_pause_and_resume_reacquire_and_the_replay_follows(sim_bench, session_path) -> None:
    bench = sim_bench()
    state = {"paused_blocks": 0, "paused": False}

    def on_record(rec) -> None:
        if getattr(rec, "kind", None) == "lock" and not state["paused"]:
            state["paused"] = True
            state["engine"].pause()

    def on_block(block) -> None:
        if state["engine"].state.value == "paused":
            state["paused_blocks"] += 1
            if state["paused_blocks"] == 15:
                state["engine"].resume()

    outcome = run_track(bench, quick(programme=steps([1500.0], 2.0, 2000.0)), session_path,
                        record_sinks=[on_record], block_sinks=[on_block],
                        engine_hook=lambda e: state.__setitem__("engine", e))
    assert outcome.result.exit_status == "success"
    kinds = [e.kind for e in outcome.events]
    assert "pause" in kinds and "resume" in kinds and kinds.count("lock") >= 2
    session = open_session(session_path)
    replayed = replay_track(session)
    assert len(replayed) == len(session.track)
    np.testing.assert_array_equal([r.freq_Hz for r in replayed], session.track["freq_Hz"])


def test_an_exception_in_a_consumer_fails_the_run_at_zero_volts(sim_bench, session_path):
    bench = sim_bench()

    def broken(rec) -> None:
        if getattr(rec, "locked", False):
            raise ZeroDivisionError("display bug")

    with pytest.raises(ZeroDivisionError):
        run_track(bench, quick(), session_path, record_sinks=[broken])
    session = open_session(session_path)
    assert session.complete and session.attrs["exit_status"] == "failed"
    assert bench.daq.last_ao_V == 0.0


def test_the_vibration_limit_and_the_frequency_band_hold(sim_bench, session_path) -> None:
    bench = sim_bench(faults=(("resonance-jump", 4.0),))  # +8 Hz: beyond a 3 Hz band
    # search_span_Hz = 0: the band alone (with a search, the re-acquisition would find the
    # jumped resonance and recentre the band on it: test_tracking_search)
    settings = quick(max_amplitude_m=1.5e-3, band_Hz=3.0, on_lock_loss="hold",
                     hold_timeout_s=6.0, search_span_Hz=0.0)
    outcome = run_track(bench, settings, session_path)
    rows = outcome.rows
    lowered = [e for e in outcome.events if e.kind == "warning" and "AC lowered" in e.message]
    assert lowered and rows["ac_V"][-1] < 150.0 * 0.95
    later = rows["time_s"] > lowered[0].time_s + 1.0
    assert rows["amplitude_m"][later].max() <= 1.5e-3
    # the response is linear in the AC: one lowering by 0.9 × limit / amplitude puts the
    # vibration at 0.9 × the limit (the jump at 4 s moves the drive off the resonance
    # after that); the windows read before the lowered AC arrived must not lower it again
    settled = (rows["time_s"] > lowered[0].time_s + 0.5) & (rows["time_s"] < 4.0)
    assert settled.sum() >= 4
    np.testing.assert_allclose(rows["amplitude_m"][settled], 0.9 * 1.5e-3, rtol=0.06)
    assert len(lowered) == 1
    # the band is about the model's course recentred on the acquired f_r (0.01 Hz above
    # the model's here): within 3 Hz of that, so within 3.05 Hz of the model
    assert np.all(np.abs(rows["freq_Hz"] - rows["model_freq_Hz"]) <= 3.05)
    # the unlock names both reasons, each with its figures: the phase error beyond 0.5 rad
    # and the loop at the edge of the 2 × 3 Hz band
    unlock = [e for e in outcome.events if e.kind == "unlock"]
    assert unlock
    why = re.fullmatch(
        r"lock lost at ([\d.]+) Hz: phase error \+([\d.]+) rad \(limit ±0\.5\); frequency "
        r"outside ([\d.]+) … ([\d.]+) Hz \(band about the model\); answer: hold",
        unlock[0].message,
    )
    assert why, unlock[0].message
    assert float(why[2]) > 0.5
    assert float(why[4]) - float(why[3]) == pytest.approx(6.0, abs=0.011)


def test_the_model_along_the_history_starts_from_the_given_film_state(
    sim_bench, session_path
) -> None:
    """A program that follows the film's history (the GUI) passes the film's state at the
    start; the model along the history then starts there. Oracle: models.creep.zeta_after
    (an adaptive integrator with a global equilibrium search), from that state."""
    from labrig.models import small_signal
    from labrig.models.creep import zeta_after

    bench = sim_bench()
    model = bench.model
    crept = float(zeta_after(model, 3500.0, 60.0)[0])  # a film crept at 3.5 kV for a minute
    outcome = run_track(bench, quick(film_zeta=crept), session_path)
    rows = outcome.rows
    last = rows[-1]
    # the DC ramped in from 0 V (≈ 1 s at 2000 V/s): counted as a step at its middle
    ramp_in_s = 2000.0 / bench.config.limits.dc_ramp_V_per_s
    zeta = float(zeta_after(model, 2000.0, last["time_s"] - ramp_in_s / 2, zeta0=crept)[0])
    expected = small_signal(model, float(last["dc_V"]), zeta=zeta).frequency_hz
    relaxed = float(zeta_after(model, 2000.0, last["time_s"] - ramp_in_s / 2)[0])
    from_relaxed = small_signal(model, float(last["dc_V"]), zeta=relaxed).frequency_hz
    assert abs(expected - from_relaxed) > 0.2  # the film state matters here
    assert last["model_freq_Hz"] == pytest.approx(expected, abs=0.02)
    # recorded with the run, so the replay starts from the same state
    session = open_session(session_path)
    assert f"film_zeta = {crept!r}" in session.attrs["config"]
    replayed = replay_track(session)
    np.testing.assert_array_equal(
        [r.model_freq_Hz for r in replayed], session.track["model_freq_Hz"]
    )


@pytest.mark.parametrize(
    ("fault", "how", "via"),
    [
        ("buffer-overrun", "ramped", "on-demand"),
        ("output-underrun", "ramped", "on-demand"),
        ("device-missing", "dropped: DAQ unavailable", "none"),
        ("laser-alarm", "ramped", "stream"),
        ("monitor-offset", "ramped", "stream"),
        ("overcurrent", "dropped: overcurrent", "none"),
    ],
)
def test_a_tracking_run_ends_as_the_exit_matrix_says(fault, how, via, sim_bench, session_path):
    """Guards issue 10's matrix (docs/measuring.md, "How a run ends") for tracking runs: each
    injected fault ends the run failed, the drive as the matrix says, the file agreeing."""
    bench = sim_bench(faults=((fault, 3.5),))
    outcome = run_track(bench, quick(), session_path)
    assert outcome.result.exit_status == "failed"
    assert bench.daq.last_ao_V == 0.0
    s = open_session(session_path)
    assert s.complete and s.attrs["exit_status"] == "failed"
    assert s.ending is not None and (s.ending.how, s.ending.via) == (how, via)
    kinds = [k for _, k, _ in s.events]
    last_stop = len(kinds) - 1 - kinds[::-1].index("stop")
    assert kinds[last_stop - 1] == "ending" and set(kinds[last_stop + 1 :]) <= {"warning"}
