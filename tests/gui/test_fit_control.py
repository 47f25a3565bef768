"""Fit the film from the window, on the virtual bench with a hidden film: the fit runs off
the Qt thread, its overlay holds the plant's truth within its band, save writes the file
the command line writes, and use switches the bench's model (not the plant's physics).

Oracles: the virtual plant's own natural frequency (its film is a seeded draw the fit
never reads) and `labrig model fit --out` run on the same sessions."""

from __future__ import annotations

import os
import re

import pytest
from PySide6.QtCore import Qt

from labrig.bench.config import load_bench
from labrig.cli import main
from labrig.models import FullModel, load_actuator, small_signal
from labrig.session.store import SessionWriter
from tests.gui.conftest import plant_resonance_Hz


@pytest.fixture
def sim_config(hidden_run):
    """The bench of the hidden-film experiment (make_window opens it)."""
    return load_bench(hidden_run.config)


def _without_date(text: str) -> str:
    return re.sub(r'^date = ".*"$', "", text, flags=re.M)


def test_fit_the_film_in_the_window_shows_saves_and_uses_it(
    qtbot, make_window, hidden_run, tmp_path, capsys
) -> None:
    window = make_window(speed=None)
    window.browser.set_folder(hidden_run.folder)
    window.browser.select([hidden_run.track, hidden_run.sweep])
    window.tick()
    assert "track.h5" in window.fit_panel.source.text()
    assert set(window.fits.sessions()[0]) == {hidden_run.track, hidden_run.sweep}
    qtbot.mouseClick(window.fit_panel.fit_button, Qt.MouseButton.LeftButton)
    job = window.fits.job
    assert job is not None and window.fit_panel.progress.isVisible()
    assert window.fit_panel.cancel_button.isEnabled()
    frames = window.frames
    qtbot.waitUntil(lambda: window.fits.fit is not None, timeout=300_000)
    assert window.frames > frames + 10  # the window kept drawing while the fit ran
    fit = window.fits.fit
    assert fit.pid != os.getpid()  # the fit ran in a process of its own, not the Qt thread
    assert not window.fit_panel.progress.isVisible()

    # the overlay: the fitted f_r at the DC shown, within its band of the plant's truth
    window.tick()
    dc = window.controls.value_of("dc")
    shown = window.views.spectrum.fitted_frequency_Hz
    assert shown is not None and window.views.spectrum.fit is not None
    f, sigma = window.views.spectrum.fit
    assert shown == pytest.approx(f)
    truth = plant_resonance_Hz(hidden_run.config, dc)
    assert abs(f - truth) <= sigma, (dc, f, sigma, truth)
    start_f = small_signal(FullModel(load_actuator(hidden_run.start)), dc).frequency_hz
    assert abs(start_f - truth) > 5 * sigma  # the start model is off: the test is not void
    assert window.drift.fit_curves is fit.curves
    assert "fitted film" in window.drift.legend.text()
    summary = window.fit_panel.summary.text()
    assert f"χ²_red {fit.chi2_red:.3g}" in summary
    for name in fit.not_identified:
        assert name in summary

    # save: the file `labrig model fit --out` writes from the same sessions
    saved = tmp_path / "fitted.toml"
    assert window.fits.save(saved) == saved
    cli = tmp_path / "cli.toml"
    rc = main(["model", "fit", *map(str, fit.request.sessions), "--actuator",
               str(hidden_run.start), "--out", str(cli)])
    capsys.readouterr()
    assert rc == 0
    assert _without_date(saved.read_text()) == _without_date(cli.read_text())
    assert window.fits.save(saved) is None  # never over an existing file
    assert "never overwritten" in window.error_label.text()

    # use: the bench's model becomes the fitted film; the plant keeps its own
    before = window.value.frequency_Hz
    assert window.fits.use()
    window.tick()
    after = window.value.frequency_Hz
    fitted = load_actuator(saved)
    assert window.live.bench.config.actuator == fitted
    assert window.live.bench.config.plant_film == hidden_run.truth
    assert window.models.model.params == fitted
    # the value shown is the fitted film's, at the film's creep state now
    now = small_signal(FullModel(fitted), dc, zeta=window.value.zeta).frequency_hz
    assert after == pytest.approx(now, abs=1e-3)  # ξ rounded to 1e-5 for the cache
    assert before - after > 0.5 * (start_f - f)  # the fitted film is the lower one here
    assert f"{after:.2f} Hz" in window.views.spectrum.header.text()


def test_nothing_to_fit_is_one_line_and_the_window_stays_usable(
    qtbot, make_window, hidden_run, tmp_path
) -> None:
    window = make_window(speed=None)
    window.tick()
    assert not window.fit_panel.fit_button.isEnabled()  # no run, no replay, no selection
    assert window.fits.start() is None
    assert "nothing to fit yet" in window.error_label.text()
    empty = tmp_path / "recordings" / "empty.h5"
    empty.parent.mkdir(exist_ok=True)
    with SessionWriter(empty, backend="sim", config_text="[daq]\n\n[sweep]\ndc_V = 1.0\n",
                       sample_rate_Hz=5000.0,
                       actuator_text=hidden_run.start.read_text(encoding="utf-8")) as w:
        w.append_event(0.0, "info", "nothing measured")
    window.browser.refresh()
    window.browser.select([empty])
    assert window.fits.start() is not None
    qtbot.waitUntil(lambda: window.fits.job.done and "holds no quantity" in
                    window.fit_panel.status.text(), timeout=300_000)
    message = window.error_label.text()
    assert "holds no quantity the model predicts" in message and "\n" not in message
    assert window.fits.fit is None and not window.fit_panel.save_button.isEnabled()
    assert window.start_refusal() is None  # the bench can still be started


def test_what_is_fitted_the_selection_else_the_replay_else_the_last_run(
    qtbot, make_window, hidden_run
) -> None:
    from tests.gui.conftest import SHORT

    window = make_window(speed=None)
    window.controls.set_settings(SHORT)
    window.start_sweep()
    qtbot.waitUntil(lambda: not window.live.busy, timeout=300_000)
    window.tick()
    last = window.live.path
    assert window.fits.sessions() == ([last], "this window's last run")
    assert window.fits.start_file() == hidden_run.start  # the bench's actuator file
    assert last.name in window.fit_panel.source.text()
    assert window.fit_panel.fit_button.isEnabled()
    window.open_replay(hidden_run.sweep)
    assert window.fits.sessions() == ([hidden_run.sweep], "the replayed session")
    window.close_replay()
    window.browser.select([last])
    assert window.fits.sessions() == ([last], "selected in the session browser")


def test_cancel_in_the_window_ends_the_fit_and_shows_nothing(
    qtbot, make_window, hidden_run
) -> None:
    window = make_window(speed=None)
    window.browser.set_folder(hidden_run.folder)
    window.browser.select([hidden_run.track, hidden_run.sweep])
    window.tick()
    qtbot.mouseClick(window.fit_panel.fit_button, Qt.MouseButton.LeftButton)
    job = window.fits.job
    assert job is not None and window.fits.busy
    qtbot.mouseClick(window.fit_panel.cancel_button, Qt.MouseButton.LeftButton)
    assert job.cancelled
    # terminated, not waited for on the Qt thread: it ends moments later
    qtbot.waitUntil(lambda: not job._process.is_alive(), timeout=5000)
    window.tick()
    assert not window.fits.busy and window.fits.fit is None
    assert window.fit_panel.status.text() == "cancelled"
    assert not window.fit_panel.progress.isVisible()
    assert window.fit_panel.fit_button.isEnabled()  # a new fit can start
    assert window.views.spectrum.fitted_frequency_Hz is None
