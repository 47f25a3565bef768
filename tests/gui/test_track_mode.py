"""The window's Track mode on the virtual bench (a virtual clock: no real-time margin to
lose on a loaded machine): a tracking run from the controls, the loop bandwidth changed
while it runs, the emergency stop, and the replay of a tracking session."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from PySide6.QtCore import Qt
from PySide6.QtTest import QTest

from labrig.gui.controls import MODES
from labrig.replay import replay_track
from labrig.session.store import open_session

LONG_WAIT_MS = 300_000  # a generous bound: each wait returns as soon as its condition holds


def _type(field, text: str) -> None:
    """Type into a field as a person does: select all, type, Enter."""
    edit = field.edit
    edit.setFocus()
    QTest.keyClick(edit, Qt.Key.Key_A, Qt.KeyboardModifier.ControlModifier)
    QTest.keyClicks(edit, text)
    QTest.keyClick(edit, Qt.Key.Key_Return)


def _track_tab(qtbot, window) -> None:
    bar = window.controls.modes.tabBar()
    qtbot.mouseClick(bar, Qt.MouseButton.LeftButton, pos=bar.tabRect(MODES.index("track")).center())
    assert window.controls.measurement == "track" and window.view_mode == "track"
    assert window.lock_label.isVisible()


def _ramp(window, low: str, high: str, rate: str) -> None:
    form = window.track_form
    form.programme.setCurrentIndex(form.programme.findData("ramp"))
    _type(form.fields["ramp_low"], low)
    _type(form.fields["ramp_high"], high)
    _type(form.fields["ramp_rate"], rate)


def _hold(window, volts: str, hold: str) -> None:
    form = window.track_form
    form.programme.setCurrentIndex(form.programme.findData("steps"))
    _type(form.steps, volts)
    _type(form.fields["hold"], hold)


def _finish(qtbot, window) -> None:
    qtbot.waitUntil(lambda: not window.live.busy, timeout=LONG_WAIT_MS)
    window.tick()  # the last records


def test_a_tracking_run_from_the_controls_shows_updates_and_locks(qtbot, make_window) -> None:
    window = make_window(speed=None)
    _track_tab(qtbot, window)
    _type(window.track_form.fields["ac"], "150 V")
    _ramp(window, "1000 V", "1.4 kV", "100 V/s")
    assert window.controls.problems() == [], window.controls.problem_label.text()
    qtbot.mouseClick(window.controls.start_button, Qt.MouseButton.LeftButton)
    assert window.live.busy and window.live.mode == "track"
    qtbot.waitUntil(lambda: window.lock.status.state == "locked", timeout=LONG_WAIT_MS)
    window.tick()
    assert window.lock_label.text() == "LOCKED" and window.track_locked is True
    assert window.track_view.badge.text() == "LOCKED"
    assert "locked at" in window.track_view.reason.text()  # the loop's own event says why
    assert not window.controls.modes.isTabEnabled(MODES.index("sweep"))  # one mode runs
    _finish(qtbot, window)

    outcome = window.last_track
    assert outcome is not None and outcome.result.exit_status == "success"
    rows = window.track_series.rows
    session = open_session(window.live.path)
    assert session.track is not None and rows.size == len(session.track) > 50
    for name in ("time_s", "freq_Hz", "model_freq_Hz", "locked", "dc_V"):
        np.testing.assert_array_equal(rows[name], session.track[name], err_msg=name)
    locked = rows["locked"]
    assert locked.mean() > 0.8
    # what the view draws follows the plant: its true resonance at every locked update
    error = rows["freq_Hz"][locked] - outcome.truth_Hz[locked]
    assert np.sqrt(np.mean(error**2)) < 0.05
    t, f = window.track_view.tracked_curve.getData()
    np.testing.assert_array_equal(t, rows["time_s"])
    assert np.count_nonzero(np.isfinite(f)) == np.count_nonzero(locked)
    _, model = window.track_view.model_curve.getData()
    np.testing.assert_array_equal(model, rows["model_freq_Hz"])
    dc, _ = window.track_view.map_tracked.getData()
    assert dc.min() < 1050.0 and dc.max() > 1350.0  # f_r(Φ_DC) across the ramp
    fig3_dc, _ = window.drift._track[0].getData()  # Fig. 3 has the run's curve too
    np.testing.assert_array_equal(fig3_dc, rows["dc_V"])
    assert window.lock_fraction == outcome.lock_fraction  # as `labrig track` counts it
    assert window.lock.status.state == "ended" and "locked" in window.track_view.reason.text()
    assert window.track_locked is None  # no tracking run goes
    assert window.live.bench.daq.last_ao_V == 0.0


def test_the_bandwidth_control_reaches_the_running_loop(qtbot, make_window) -> None:
    window = make_window(speed=None)
    _track_tab(qtbot, window)
    _hold(window, "1500 V", "6 s")
    window.start_run()
    assert window.live.busy, window.error_label.text()
    qtbot.waitUntil(lambda: window.lock.status.state == "locked", timeout=LONG_WAIT_MS)
    field = window.track_form.fields["bandwidth"]
    assert field.isEnabled() and not window.track_form.fields["ac"].isEnabled()
    assert window.track_form.apply_button.isEnabled()
    _type(field, "50 Hz")  # beyond what the update rate can carry: shown, never sent
    assert field.value() is None and "at most 5 Hz" in field.problem()
    assert window.live.plan.bandwidth_Hz == 1.0
    _type(field, "2 Hz")  # Enter applies it
    qtbot.waitUntil(lambda: window.live.plan.bandwidth_Hz == 2.0, timeout=LONG_WAIT_MS)
    qtbot.waitUntil(lambda: window.bandwidth_Hz == 2.0, timeout=LONG_WAIT_MS)  # recorded
    window.tick()
    assert "loop bandwidth 2 Hz" in window.track_view.readout.text()
    _finish(qtbot, window)
    session = open_session(window.live.path)
    changes = [m for _, kind, m in session.events if kind == "setting"]
    assert changes == ["bandwidth_Hz=2.0"]
    # recorded where the loop took it: the replay of the loop reproduces the run exactly
    replayed = replay_track(session)
    np.testing.assert_array_equal([r.freq_Hz for r in replayed], session.track["freq_Hz"])


def test_the_emergency_stop_from_track_mode_drops_the_hv_and_latches(qtbot, make_window) -> None:
    window = make_window(speed=None)
    _track_tab(qtbot, window)
    _ramp(window, "1000 V", "4000 V", "20 V/s")  # 150 s: still going when the test acts
    window.start_run()
    daq = window.live.bench.daq
    qtbot.waitUntil(lambda: window.hv_label.text().startswith("HV ON"), timeout=LONG_WAIT_MS)
    qtbot.waitUntil(lambda: window.lock.status.state == "locked", timeout=LONG_WAIT_MS)
    qtbot.mousePress(window.estop_button, Qt.MouseButton.LeftButton)
    # the press itself wrote 0 V (in this thread, before the release or any event)
    assert daq.last_ao_V == 0.0 and daq.ao_history[-1] == 0.0
    qtbot.mouseRelease(window.estop_button, Qt.MouseButton.LeftButton)
    _finish(qtbot, window)
    session = open_session(window.live.path)
    assert session.complete and session.attrs["exit_status"] == "aborted"
    assert "emergency stop" in session.attrs["reason"]
    assert session.track is not None and len(session.track) > 0
    assert window.latch.isVisible() and window.run_state == "emergency stop"
    assert not window.controls.start_button.isEnabled()
    assert window.lock.status.state == "ended" and window.lock_label.text() != "LOCKED"
    window.start_run()  # refused, in words
    assert not window.live.busy and "acknowledge" in window.error_label.text()
    qtbot.mouseClick(window.latch.button, Qt.MouseButton.LeftButton)
    assert not window.latch.isVisible()


def test_replay_of_a_tracking_session_draws_its_track(qtbot, make_window) -> None:
    from labrig.gui.worker import ReplayRunner

    window = make_window(speed=None)
    _track_tab(qtbot, window)
    _hold(window, "1500 V", "2 s")
    window.start_run()
    _finish(qtbot, window)
    recorded = open_session(window.live.path)
    assert recorded.track is not None and len(recorded.track) > 10
    shown = make_window(live=False, replay=ReplayRunner(window.live.path, speed=20.0))
    assert shown.view_mode == "track" and shown.replay_bar.isVisible()
    assert not shown.controls.start_button.isEnabled()
    qtbot.waitUntil(lambda: shown.replay.ended, timeout=LONG_WAIT_MS)
    shown.tick()
    rows = shown.track_series.rows
    for name in recorded.track.dtype.names:
        np.testing.assert_array_equal(rows[name], recorded.track[name], err_msg=name)
    t, _ = shown.track_view.tracked_curve.getData()
    np.testing.assert_array_equal(t, recorded.track["time_s"])
    assert shown.lock.status.state == "ended"  # its events were replayed to the end
    assert shown.lock_fraction == pytest.approx(recorded.analysis["lock_fraction"])
    assert shown.value is not None and shown.value.frequency_Hz == pytest.approx(
        float(recorded.track["model_freq_Hz"][recorded.track["locked"]][-1])
    )
    # seek back into the lock: the rows after it go, the indicator says what it said then
    lock_t = next(t for t, kind, _ in recorded.events if kind == "lock")
    shown.replay.pause()
    index = round((lock_t + 0.5) * shown.replay.sample_rate_Hz)
    shown.replay_bar.seek_requested.emit(index)
    assert 0 < shown.track_series.n < len(recorded.track)
    assert shown.lock.status.state == "locked" and shown.track_locked is True
    shown.replay_bar.seek_requested.emit(0)
    assert shown.track_series.n == 0 and shown.lock.status.state == "off"


def test_the_track_settings_are_checked_as_typed_and_against_the_bench(
    qtbot, make_window
) -> None:
    window = make_window(speed=None)
    _track_tab(qtbot, window)
    form, c = window.track_form, window.controls
    _ramp(window, "2000 V", "1000 V", "20 V/s")
    assert any("must be below the highest" in p for p in c.problems())
    _ramp(window, "1000 V", "2000 V", "5 kV/s")  # faster than the bench's DC ramp
    assert "2000 V/s" in form.fields["ramp_rate"].problem()
    _ramp(window, "100 V", "2000 V", "20 V/s")  # 150 V AC above 100 V DC: not unipolar
    assert any("unipolar" in p for p in c.problems())
    assert not c.start_button.isEnabled()
    _hold(window, "1000, 6 kV", "10 s")
    assert "entry 2" in form.steps.problem() and "5000 V" in form.steps.problem()
    form.programme.setCurrentIndex(form.programme.findData("list"))
    _type(form.dwells, "1000@30, 2000")
    assert "entry 2" in form.dwells.problem()
    _type(form.dwells, "1000 V @ 10 s, 1.5 kV @ 0.5 min")
    assert form.dwells.value() == ((1000.0, 10.0), (1500.0, 30.0))
    assert c.problems() == [] and c.start_button.isEnabled()
    assert "≈" in c.estimate.text()


def test_the_sweep_controls_refuse_what_the_command_line_refuses(
    qtbot, make_window, tmp_path: Path, capsys
) -> None:
    from labrig.cli import main

    window = make_window(speed=None)
    c = window.controls
    c.mode.setCurrentText("uniform")  # as the command line's default plan
    for key, text in (("dc", "2000 V"), ("ac", "0.001 V"), ("start", "200 Hz"),
                      ("stop", "290 Hz"), ("points", "25")):
        _type(c.fields[key], text)
    assert main(["sweep", "--sim", "--dc-V", "2000", "--ac-V", "0.001", "--start-Hz", "200",
                 "--stop-Hz", "290", "--points", "25", "--out", str(tmp_path / "s.h5")]) == 2
    cli = capsys.readouterr().err.strip().splitlines()[-1]
    reason = cli.split("--ac-V 0.001: ", 1)[1]  # the AC floor the lock-in resolves
    assert "lock-in resolves" in reason
    assert c.problems() == [f"AC amplitude Φ_AC = 0.001: {reason}"]
    assert not c.start_button.isEnabled()
    _type(c.fields["ac"], "100 V")
    assert c.problems() == []
    # a rule the sweep checks refuse though the field's own range allows it
    _type(c.fields["settle_tol"], "0.7")
    assert c.problems() == [
        "settled when within = 0.7: must be > 0 and <= 0.5 (above half, any two estimates agree)"
    ]
    _type(c.fields["settle_tol"], "0.01")
    # the run-time limit: refused unless its box (the command line's --yes) is ticked
    _type(c.fields["points"], "100000")
    _type(c.fields["settle_min"], "1 s")
    (line,) = c.problems()
    assert "exceeds 24.0 h" in line and c.allow_long.isVisible()
    qtbot.mouseClick(c.allow_long, Qt.MouseButton.LeftButton)
    assert c.problems() == [] and c.start_button.isEnabled()


def test_pause_resume_and_abort_from_track_mode_ramp_to_0V(qtbot, make_window) -> None:
    """Pause ramps to 0 V and the loop re-acquires on resume; Abort ramps to 0 V and keeps
    the file. Held to the session file and to the plant's own resonance."""
    window = make_window(speed=None)
    _track_tab(qtbot, window)
    _ramp(window, "1000 V", "4000 V", "20 V/s")  # 150 s: still going when the test acts
    c = window.controls
    window.start_run()
    assert window.live.busy, window.error_label.text()
    qtbot.waitUntil(lambda: window.lock.status.state == "locked", timeout=LONG_WAIT_MS)
    window.tick()
    assert c.pause_button.isEnabled() and c.abort_button.isEnabled()
    qtbot.mouseClick(c.pause_button, Qt.MouseButton.LeftButton)
    qtbot.waitUntil(lambda: window.live.state == "paused", timeout=LONG_WAIT_MS)
    window.tick()
    assert window.lock.status.state == "paused" and window.track_locked is False
    # paused at 0 V: the ramp written before the pause event plays out on the card's clock
    # (on a loaded machine the window can see the event before the last samples are out)
    daq = window.live.bench.daq
    qtbot.waitUntil(lambda: daq.last_ao_V == 0.0, timeout=LONG_WAIT_MS)
    assert c.resume_button.isEnabled()
    qtbot.mouseClick(c.resume_button, Qt.MouseButton.LeftButton)
    locks = window.lock  # the loop ramps in again and locks anew
    qtbot.waitUntil(lambda: locks.status.state == "locked", timeout=LONG_WAIT_MS)
    qtbot.mouseClick(c.abort_button, Qt.MouseButton.LeftButton)
    _finish(qtbot, window)

    session = open_session(window.live.path)
    assert session.complete and session.attrs["exit_status"] == "aborted"
    kinds = [kind for _, kind, _ in session.events]
    assert "pause" in kinds and "resume" in kinds and kinds.count("lock") >= 2
    assert window.live.bench.daq.last_ao_V == 0.0
    assert window.lock.status.state == "ended" and "aborted" in window.track_view.reason.text()
    rows = window.track_series.rows
    assert session.track is not None and rows.size == len(session.track) > 0
    np.testing.assert_array_equal(rows["freq_Hz"], session.track["freq_Hz"])
    outcome = window.last_track
    assert outcome is not None and outcome.truth_Hz is not None
    locked = rows["locked"]
    error = rows["freq_Hz"][locked] - outcome.truth_Hz[locked]  # the plant's f_r per row
    assert locked.any() and np.sqrt(np.mean(error**2)) < 0.1


def test_the_start_frequency_and_search_span_reach_the_tracker_as_on_the_command_line(
    qtbot, make_window, settings_file
) -> None:
    """Empty is the model's prediction; a typed one is `labrig track --start-Hz` (the
    command line's own settings are the oracle), checked as typed, kept between starts."""
    import argparse

    from PySide6.QtCore import QSettings

    from labrig.cli import build_parser
    from labrig.commands.track import settings_from

    window = make_window(speed=None)
    _track_tab(qtbot, window)
    form = window.track_form
    assert form.start_freq.text() == "" and form.settings().start_hz is None
    assert form.settings().search_span_Hz == 100.0  # the command line's default
    _type(form.start_freq, "-3 Hz")
    assert form.settings() is None
    assert any("start frequency" in p and "above 0 Hz" in p for p in form.problems())
    _type(form.start_freq, "252 Hz")
    _type(form.fields["search_span"], "40")
    _type(form.fields["ac"], "150 V")
    _hold(window, "1000", "20 s")
    gui = form.settings()
    assert gui is not None
    args = build_parser().parse_args(
        ["track", "--sim", "--ac", "150", "--steps", "1000", "--hold", "20",
         "--start-Hz", "252", "--search-span-Hz", "40"]
    )
    assert isinstance(args, argparse.Namespace)
    cli = settings_from(args, window.live.bench.config.limits.dc_ramp_V_per_s)
    assert (gui.start_hz, gui.search_span_Hz) == (cli.start_hz, cli.search_span_Hz) == (252, 40)

    qtbot.mouseClick(window.controls.start_button, Qt.MouseButton.LeftButton)
    qtbot.waitUntil(lambda: window.live.plan is not None, timeout=LONG_WAIT_MS)
    assert window.live.plan.first_hz == 252.0  # the loop starts where it was asked
    qtbot.waitUntil(lambda: "252.00 Hz as asked" in window.log_view.toPlainText(),
                    timeout=LONG_WAIT_MS)
    window.runs.abort()
    _finish(qtbot, window)

    window.close()  # kept between starts: the typed start, and an empty one as empty
    store = QSettings(str(settings_file), QSettings.Format.IniFormat)
    assert store.value("track/start_freq") == "252 Hz"
    assert float(store.value("track/search_span")) == 40.0
    again = make_window(speed=None)
    assert again.track_form.start_freq.text() == "252 Hz"
    again.track_form.start_freq.edit.clear()
    again.close()
    assert make_window(speed=None).track_form.start_freq.text() == ""
