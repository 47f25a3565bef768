"""The window on the virtual bench: sweeps, the model line, emergency stop, closing, replay."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from PySide6.QtCore import QSettings, Qt

from labrig.models import small_signal
from labrig.session.store import open_session
from tests.gui.conftest import SHORT

#: Long enough that a run is still going when the test acts on it, on any clock.
LONG = replace(SHORT, points=60, settle=replace(SHORT.settle, min_s=1.0, max_s=2.0))


def _wait_finished(qtbot, window, timeout_ms: int = 180_000) -> None:
    qtbot.waitUntil(lambda: not window.live.busy, timeout=timeout_ms)
    window.tick()  # handle the last records


def test_a_sweep_started_from_the_controls_shows_its_points_and_fit(qtbot, make_window) -> None:
    window = make_window(speed=None)
    window.controls.set_settings(SHORT)
    qtbot.mouseClick(window.controls.start_button, Qt.MouseButton.LeftButton)
    assert window.live.busy
    _wait_finished(qtbot, window)
    assert len(window.sweep.points) == SHORT.points
    x, y = window.sweep.amp_pts.getData()
    assert len(x) == SHORT.points and np.all(y > 0)
    # the window shows the fit the file records; its verdict is the fit's own business (a
    # short sweep's χ²_red crosses the model-mismatch line now and then, by its noise)
    session = open_session(window.live.path)
    assert window.sweep.final is not None
    assert window.sweep.final["fit_status"] == session.analysis["fit_status"]
    assert window.sweep.final["fit_status"] in ("ok", "model-mismatch")  # a fit, not refused
    fr, err = window.sweep.measured()
    assert SHORT.start_hz < fr < SHORT.stop_hz and err > 0
    assert "measured f<sub>r</sub>" in window.sweep.readout.text()
    assert "difference" in window.sweep.readout.text()
    assert [m.source for m in window.drift.measured] == ["session"]
    assert session.complete and session.attrs["exit_status"] == "success"
    assert window.live.bench.daq.last_ao_V == 0.0


def test_the_model_line_sits_at_the_model_resonance_and_follows_the_dc(make_window) -> None:
    window = make_window(speed=None)
    model = window.model
    for dc in (500.0, 3000.0):
        window.controls.dc.set_value(dc)
        window.tick()
        zeta = window.film.state().zeta
        expected = small_signal(model, dc, zeta=zeta).frequency_hz
        assert window.spectrum.model_frequency_Hz == pytest.approx(expected, abs=0.1)
        assert "small-signal + film history" in window.spectrum.header.text()
        assert f"{expected:.2f} Hz" in window.spectrum.header.text()
    assert small_signal(model, 500.0).frequency_hz - small_signal(model, 3000.0).frequency_hz > 1
    window.spectrum.set_log(True, True)  # on log axes the line is still at the same frequency
    assert window.spectrum.model_frequency_Hz == pytest.approx(expected, abs=0.1)


def test_the_emergency_stop_acts_on_the_press_and_latches_until_acknowledged(
    qtbot, make_window
) -> None:
    window = make_window(speed=None)  # a virtual clock: no real-time margin to lose
    window.controls.set_settings(LONG)
    window.start_sweep()
    daq = window.live.bench.daq
    qtbot.waitUntil(lambda: daq.last_ao_V * 2000 > 500, timeout=60_000)  # the DC is ramping up
    qtbot.waitUntil(lambda: window.hv_label.text().startswith("HV ON"), timeout=60_000)
    qtbot.mousePress(window.estop_button, Qt.MouseButton.LeftButton)
    # the press itself wrote 0 V (in this thread, before the release or any event)
    assert daq.last_ao_V == 0.0 and daq.ao_history[-1] == 0.0
    qtbot.mouseRelease(window.estop_button, Qt.MouseButton.LeftButton)
    _wait_finished(qtbot, window)
    session = open_session(window.live.path)
    assert session.complete and session.attrs["exit_status"] == "aborted"
    assert window.latch.isVisible() and "EMERGENCY STOP" in window.latch.text.text()
    assert window.run_state == "emergency stop"
    assert not window.controls.start_button.isEnabled()
    window.start_sweep()  # refused, in words
    assert not window.live.busy and "acknowledge" in window.error_label.text()
    qtbot.mouseClick(window.latch.button, Qt.MouseButton.LeftButton)
    assert not window.latch.isVisible() and window.run_state != "emergency stop"


def test_the_escape_key_is_an_emergency_stop(qtbot, make_window) -> None:
    window = make_window(speed=None)
    window.controls.set_settings(LONG)
    window.start_sweep()
    daq = window.live.bench.daq
    qtbot.waitUntil(lambda: daq.last_ao_V > 0.05, timeout=60_000)
    qtbot.keyClick(window.controls.dc.edit, Qt.Key.Key_Escape)
    assert daq.last_ao_V == 0.0
    _wait_finished(qtbot, window)
    assert open_session(window.live.path).attrs["exit_status"] == "aborted"


def test_closing_the_window_mid_sweep_leaves_a_complete_aborted_file(qtbot, make_window) -> None:
    window = make_window(speed=None)
    window.controls.set_settings(LONG)
    window.start_sweep()
    qtbot.waitUntil(lambda: len(window.sweep.points) >= 2 or not window.live.busy, timeout=120_000)
    assert len(window.sweep.points) >= 2, window.log_view.toPlainText()
    path, daq = window.live.path, window.live.bench.daq
    window.close()
    qtbot.waitUntil(lambda: not window.isVisible(), timeout=120_000)
    session = open_session(path)
    assert session.complete
    assert session.attrs["exit_status"] == "aborted"
    assert "closed" in session.attrs["reason"]
    assert 2 <= len(session.points) < LONG.points
    assert daq.last_ao_V == 0.0


def test_settings_and_layout_persist(qtbot, make_window, settings_file: Path) -> None:
    window = make_window(speed=None)
    window.controls.dc.set_value(1234.0)
    window.controls.mode.setCurrentText("adaptive")
    window.spectrum.set_log(True, False)
    window.main_split.setSizes([300, 700])
    track = window.controls.track
    track.fields["hold"].set_value(42.0)
    track.programme.setCurrentText("list of V@s")
    track.lock_loss.setCurrentText("stop")
    track.dwells.set_text("1500@20, 2500@40")
    window.close()
    again = make_window(speed=None)
    track = again.controls.track
    assert track.fields["hold"].value() == 42.0
    assert (track.programme.currentText(), track.lock_loss.currentText()) == (
        "list of V@s", "stop"
    )
    assert track.dwells.text() == "1500@20, 2500@40"
    assert again.controls.dc.value() == 1234.0
    assert again.controls.dc.text() == "1234 V"
    assert again.controls.mode.currentText() == "adaptive"
    assert (again.spectrum.log_x, again.spectrum.log_y) == (True, False)
    assert QSettings(str(settings_file), QSettings.Format.IniFormat).contains("window/geometry")


def test_a_refused_setpoint_is_shown_in_plain_words(make_window) -> None:
    window = make_window(speed=None)
    window.controls.dc.set_value(100.0)
    window.controls.ac.set_value(500.0)  # below 0 V on a unipolar amplifier
    assert "unipolar" in window.controls.problem_label.text()
    assert not window.controls.start_button.isEnabled()
    window.start_sweep()
    assert not window.live.busy
    assert window.error_label.isVisible()
    assert "unipolar" in window.error_label.text()
    assert "Traceback" not in window.error_label.text()


def test_replay_of_a_session_shows_its_points(qtbot, make_window, tmp_path: Path) -> None:
    from labrig.gui.worker import ReplayRunner

    window = make_window(speed=None)
    window.controls.set_settings(SHORT)
    window.start_sweep()
    _wait_finished(qtbot, window)
    recorded = open_session(window.live.path)
    replay = ReplayRunner(window.live.path, speed=20.0)
    shown = make_window(live=False, replay=replay)
    assert shown.replay_bar.isVisible() and not shown.controls.start_button.isEnabled()
    qtbot.waitUntil(lambda: len(shown.sweep.points) == len(recorded.points), timeout=120_000)
    x, _ = shown.sweep.amp_pts.getData()
    np.testing.assert_allclose(np.sort(x), np.sort(recorded.points["frequency_Hz"]))
    shown.tick()
    assert shown.sweep.final is not None
    assert shown.sweep.measured()[0] == pytest.approx(recorded.analysis["resonance_Hz"])
    freq, level = shown.spectrum.curve.getData()  # the spectrum is fed by the replay
    assert freq is not None and len(freq) > 10 and np.all(np.isfinite(level))
    assert np.ptp(level) > 0.1 * np.max(np.abs(level))  # the recorded signal, not a flat line
    shown.replay.pause()
    shown.replay_bar.seek_requested.emit(0)  # seek back: the points go again
    assert shown.sweep.points == []
    assert [m.source for m in shown.drift.measured] == ["loaded"]
