"""The window at the bench: typed values never rewritten, the E-stop through a dialog, the
measured HV, export, the session browser, replay, and the dwell-following spectrum."""

from __future__ import annotations

import csv
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from PySide6.QtCore import Qt, QTimer
from PySide6.QtTest import QTest
from PySide6.QtWidgets import QApplication, QFileDialog

from labrig.gui.ring_buffer import RingBuffer
from labrig.gui.worker import CHANNELS
from labrig.session.store import open_session
from tests.gui.conftest import SHORT

LONG_WAIT_MS = 300_000  # a generous bound: each wait returns as soon as its condition holds


def _type(qtbot, field, text: str) -> None:
    """Type into a field as a person does: select all, type, Enter."""
    edit = field.edit
    edit.setFocus()
    QTest.keyClick(edit, Qt.Key.Key_A, Qt.KeyboardModifier.ControlModifier)
    QTest.keyClicks(edit, text)
    QTest.keyClick(edit, Qt.Key.Key_Return)


def _run(qtbot, window, settings=SHORT) -> None:
    window.controls.set_settings(settings)
    window.start_sweep()
    assert window.live.busy, window.error_label.text()
    qtbot.waitUntil(lambda: not window.live.busy, timeout=LONG_WAIT_MS)
    window.tick()


def test_typing_6000_into_the_dc_box_shows_it_invalid_with_the_limit_and_start_stays_refused(
    qtbot, make_window
) -> None:
    window = make_window(speed=None)
    dc = window.controls.dc
    _type(qtbot, dc, "6000")
    assert dc.text() == "6000"  # never rewritten
    assert dc.value() is None
    assert "6000 V" in dc.problem() and "5000 V" in dc.problem()
    assert dc.message.isVisible() and "5000 V" in dc.message.text()
    assert not window.controls.start_button.isEnabled()
    assert "6000 V" in window.controls.problem_label.text()
    window.start_sweep()  # as F5 or the Run menu would
    assert not window.live.busy
    assert "6000 V" in window.error_label.text()


def test_units_and_inconsistent_settings(qtbot, make_window) -> None:
    window = make_window(speed=None)
    c = window.controls
    _type(qtbot, c.dc, "1.5 kV")
    assert c.dc.value() == 1500.0 and c.dc.problem() is None
    _type(qtbot, c.stop, "3000 Hz")  # above fs/8 at 20 kS/s
    assert c.stop.value() is None and "2500 Hz" in c.stop.problem()
    _type(qtbot, c.stop, "1.5 kV")
    assert "kV is a voltage" in c.stop.problem()
    _type(qtbot, c.stop, "290")
    _type(qtbot, c.ac, "0")
    assert "nothing to measure" in c.ac.problem()
    _type(qtbot, c.ac, "150 V")
    _type(qtbot, c.fields["settle_min"], "10 s")
    _type(qtbot, c.fields["settle_max"], "0.5 s")
    assert any("settle at least 10 s is more than settle at most 0.5 s" in p for p in c.problems())
    assert not c.start_button.isEnabled()
    _type(qtbot, c.fields["settle_min"], "100 ms")
    assert c.problems() == [] and c.start_button.isEnabled()


def test_the_emergency_stop_reaches_the_engine_while_a_file_dialog_is_open(
    qtbot, make_window, tmp_path: Path
) -> None:
    window = make_window(speed=None)
    long = replace(SHORT, points=60, settle=replace(SHORT.settle, min_s=1.0, max_s=2.0))
    window.controls.set_settings(long)
    window.start_sweep()
    daq = window.live.bench.daq
    qtbot.waitUntil(
        lambda: window.live.engine is not None and daq.last_ao_V > 0.1, timeout=LONG_WAIT_MS
    )
    seen: dict[str, object] = {}

    def inside_the_dialog() -> None:
        dialog = QApplication.activeModalWidget()
        seen["dialog"] = type(dialog).__name__
        target = dialog.focusWidget() or dialog
        QTest.keyClick(target, Qt.Key.Key_F12)
        seen["ao_after_f12"] = daq.last_ao_V
        seen["open_after_f12"] = dialog.isVisible()
        QTest.keyClick(target, Qt.Key.Key_Escape)  # the stop key, not "cancel"
        seen["open_after_esc"] = dialog.isVisible()
        dialog.reject()

    def when_the_dialog_is_up() -> None:  # it can take a while to appear on a loaded machine
        if isinstance(QApplication.activeModalWidget(), QFileDialog):
            inside_the_dialog()
        else:
            QTimer.singleShot(50, when_the_dialog_is_up)

    QTimer.singleShot(50, when_the_dialog_is_up)
    window._ask_screenshot()  # File → Save a screenshot…: a modal file dialog
    assert seen["dialog"] == QFileDialog.__name__
    assert seen["ao_after_f12"] == 0.0
    assert seen["open_after_f12"] and seen["open_after_esc"]
    assert window.estop_keys.presses == 2
    qtbot.waitUntil(lambda: not window.live.busy, timeout=LONG_WAIT_MS)
    session = open_session(window.live.path)
    assert session.attrs["exit_status"] == "aborted"
    assert "emergency stop" in session.attrs["reason"]
    assert window.estop_latched


def test_the_hv_indicator_is_the_measured_monitor_and_the_trace_keeps_scrolling(
    qtbot, make_window
) -> None:
    window = make_window(speed=None)
    window.controls.set_settings(SHORT)
    window.start_sweep()
    qtbot.waitUntil(lambda: window.hv_label.text().startswith("HV ON"), timeout=LONG_WAIT_MS)
    assert "kV measured" in window.hv_label.text() or "V measured" in window.hv_label.text()
    qtbot.waitUntil(lambda: not window.live.busy, timeout=LONG_WAIT_MS)
    window.tick()
    end = window.live.buffer.end_index
    # after the run the monitor goes on: new samples, at 0 V, measured
    qtbot.waitUntil(lambda: window.live.buffer.end_index > end + 4000, timeout=LONG_WAIT_MS)
    qtbot.waitUntil(lambda: window.hv_label.text().startswith("HV off"), timeout=LONG_WAIT_MS)
    hv = window.measured_hv_V()
    assert hv is not None and hv < 20.0
    assert window.run_state == "idle"
    assert window.status_line.text().startswith("Idle · output at 0 V")


def test_export_the_points_and_the_fit_and_overlay_in_the_browser(
    qtbot, make_window, tmp_path: Path
) -> None:
    window = make_window(speed=None)
    _run(qtbot, window)
    path = window.live.path
    recorded = open_session(path)
    points_csv = window.export(path, "points", tmp_path / "points.csv")
    with open(points_csv, newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == len(recorded.points)
    np.testing.assert_allclose(
        [float(r["frequency_Hz"]) for r in rows], recorded.points["frequency_Hz"]
    )
    fit_csv = window.export(path, "fit", tmp_path / "fit.csv")
    with open(fit_csv, newline="") as fh:
        fit = {r["quantity"]: r for r in csv.DictReader(fh)}
    assert float(fit["resonance_Hz"]["value"]) == pytest.approx(recorded.analysis["resonance_Hz"])
    assert fit["resonance_Hz"]["unit"] == "Hz" and fit["resonance_Hz"]["stderr"]
    # the browser lists the session; ticking it overlays its points on the sweep view
    window.browser.refresh()
    assert path in [r.path for r in window.browser.rows]
    window.browser.set_overlay(path, True)
    assert window.sweep.overlay_names == [path.name]


def test_fig3_labels_each_run_and_keeps_failed_runs_apart(qtbot, make_window) -> None:
    window = make_window(speed=None)
    _run(qtbot, window)
    _run(qtbot, window)
    labels = [m.label for m in window.drift.measured]
    assert labels == ["#1", "#2"]
    assert window.drift.labels.texts == labels  # drawn beside the points, by one item
    assert {m.group for m in window.drift.measured} == {"session"}
    assert window.drift.published  # the paper's values, read from the data file
    assert any(p.resonance_Hz == 246.0 for p in window.drift.published)


def test_fig3_and_the_readout_show_k_end_and_the_papers_m_omega_squared_on_request(
    qtbot, make_window
) -> None:
    """One stiffness on screen, its convention named: k_end = m_end·ω_r² by default (as the
    CLI and the campaign report), the paper's m·ω_r² when asked (Fig. 3's toggle), for the
    axis and the readout alike. The oracle is the session file's own fit values, the
    printed frequencies and the masses of the actuator file."""
    window = make_window(speed=None)
    _run(qtbot, window)
    actuator = window.live.bench.config.actuator
    analysis = open_session(window.live.path).analysis
    _, k_shown = window.drift._items["session"][2].getData()
    assert k_shown[0] == pytest.approx(analysis["stiffness_N_per_m"])
    for p in window.drift.published:
        assert p.stiffness_N_per_m == pytest.approx(
            actuator.end_mass_kg * (2 * np.pi * p.resonance_Hz) ** 2
        )
    axis = window.drift.k_plot.getAxis("left")
    assert "k<sub>end</sub>" in axis.labelText
    assert not window.drift.k_plot.getAxis("right").isVisible()
    readout = window.sweep.readout.text()
    assert "k<sub>end</sub>" in readout and "m·ω" not in readout
    window.drift.paper_k.setChecked(True)
    assert "m·ω" in axis.labelText
    assert axis.scale == pytest.approx(actuator.actuator_mass_kg / actuator.end_mass_kg / 1e3)
    readout = window.sweep.readout.text()
    assert "k<sub>end</sub>" not in readout and "(paper)" in readout
    k_paper = analysis["stiffness_N_per_m"] * actuator.actuator_mass_kg / actuator.end_mass_kg
    assert f"{k_paper / 1e3:.2f} kN/m" in readout


def test_the_readout_header_and_fig3_share_one_model_value(qtbot, make_window) -> None:
    window = make_window(speed=None)
    window.controls.set_settings(SHORT)
    window.tick()
    value = window.value
    assert value is not None and "film history" in value.creep
    assert window.spectrum.header.text() == value.label
    assert window.sweep.model()[0] == pytest.approx(value.frequency_Hz)
    x, y = window.drift.value_f.getData()
    assert x[0] == pytest.approx(value.dc_V) and y[0] == pytest.approx(value.frequency_Hz)


def test_replay_fixes(qtbot, make_window) -> None:
    from labrig.gui.worker import ReplayRunner

    window = make_window(speed=None)
    _run(qtbot, window)
    recorded = window.live.path
    shown = make_window(live=False, replay=ReplayRunner(recorded, speed=20.0))
    assert not shown.replay_bar.close_button.isVisible()  # no bench to go back to
    label = shown.sweep.source_label.text()
    assert "replay" in label and recorded.name in label
    qtbot.waitUntil(lambda: len(shown.sweep.points) == SHORT.points, timeout=LONG_WAIT_MS)
    shown.tick()
    assert shown.controls.progress.value() == SHORT.points
    assert shown.sweep.fit is not None or shown.sweep.final is not None
    shown.replay.pause()
    shown.replay_bar.seek_requested.emit(0)  # seek back: points and fit go
    assert shown.sweep.points == [] and shown.sweep.fit is None
    assert shown.sweep.fit_amp.getData()[0] is None or len(shown.sweep.fit_amp.getData()[0]) == 0
    QTest.keyClick(shown, Qt.Key.Key_Escape)  # no bench: the replay pauses, nothing latches
    assert not shown.estop_latched and not shown.latch.isVisible()
    assert not shown.error_label.isVisible()


def test_the_spectrum_window_follows_the_dwell_and_the_marker_sits_on_the_line(qtbot) -> None:
    from labrig.gui.spectrum_view import SpectrumView

    fs = 20_000.0
    view = SpectrumView(fs)
    qtbot.addWidget(view)
    buffer = RingBuffer(CHANNELS, 40_000)
    # 0.6 s at 230 Hz (amplitude 5 µm), then 0.5 s at 250.5 Hz (amplitude 2 µm): the truth
    t1, t2 = np.arange(12_000) / fs, np.arange(12_000, 22_000) / fs
    first = 5e-6 * np.sin(2 * np.pi * 230.0 * t1)
    second = 2e-6 * np.sin(2 * np.pi * 250.5 * t2)
    for signal, start in ((first, 0), (second, 12_000)):
        z = np.zeros_like(signal)
        buffer.write((z, z, z, 1e-3 + signal), start)
    view.set_dwell(250.5, 12_000)
    assert view.update_from(buffer)
    height = view.marker_height_um("f")
    assert height == pytest.approx(2.0, rel=0.08)  # the line of the present dwell, in full
    assert view.spectrum.used == 10_000
    view.set_dwell(250.5, None)  # the old 1 s window across both dwells: the line is lower
    assert view.update_from(buffer)
    assert view.marker_height_um("f") < 0.8 * height


def test_at_the_end_of_a_sweep_the_badge_says_what_the_monitor_reads_now(
    qtbot, make_window
) -> None:
    """Frame by frame through a sweep's end: whenever the status line says Idle, the badge
    is not "HV ON" unless the monitor's newest samples (read from the ring buffer here,
    independently of the indicator) are at 20 V or more; on its way down it says so."""
    from labrig.gui.status_line import HV_WINDOW_S

    window = make_window(speed=None)
    window.controls.set_settings(SHORT)
    window.start_sweep()
    live = window.live
    n = round(HV_WINDOW_S * live.bench.sample_rate_Hz)
    seen = []
    while live.busy or len(seen) < 5 or not seen[-1][0].startswith("Idle"):
        window.tick()
        buf = np.zeros((1, n))
        _, count = live.buffer.latest(buf, (live.buffer.row("hv_V"),))
        newest = float(np.abs(buf[0, n - count :]).max()) if count else 0.0
        seen.append((window.status_line.text(), window.hv_label.text(), newest))
        qtbot.wait(5)
        if len(seen) > 100_000:
            break
    for status, badge, newest in seen:
        if status.startswith("Idle") and badge.startswith("HV ON"):
            assert newest >= 20.0, (status, badge, newest)
    assert seen[-1][1].startswith("HV off"), seen[-1]
