"""GUI tests run offscreen, on the virtual bench, with settings kept in a temporary file."""

from __future__ import annotations

import gc
import os

os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")

from collections.abc import Callable, Iterator
from dataclasses import replace
from pathlib import Path

import pytest

from labrig.bench.config import BenchConfig, load_bench, shipped_config
from labrig.measure.sweep import IntegrateRules, SettleRules, SweepSettings

#: A short sweep across the resonance (≈ 242 Hz at 1000 V): 7 points, ≈ 3 s on the bench.
SHORT = SweepSettings(
    dc_V=1000.0,
    ac_V=100.0,
    start_hz=225.0,
    stop_hz=260.0,
    points=7,
    settle=SettleRules(min_s=0.05, max_s=1.0),
    integrate=IntegrateRules(min_s=0.1, max_s=0.3),
)


#: A modal dialog left open this long in a test is closed by the watchdog below.
MODAL_LIMIT_S = 60.0


@pytest.fixture(scope="package", autouse=True)
def qt_thread_gc() -> Iterator[None]:
    """The GUI tests run as the application does: cyclic garbage is collected in the Qt
    thread only (labrig.gui.app.main_thread_gc). Automatic collection returns after them."""
    import gc

    from labrig.gui.app import application, main_thread_gc

    application()
    yield
    gc.collect()  # in this, the Qt thread: the windows the tests left go here
    main_thread_gc().timer.stop()
    gc.enable()


@pytest.fixture(autouse=True)
def modal_watchdog(qapp) -> Iterator[None]:
    """Reject any modal dialog a test leaves open for MODAL_LIMIT_S.

    A modal dialog runs its own event loop in C++: when the timer that was meant to close it
    misfires (the dialog appears late on a loaded machine), no Python timeout can interrupt it
    and the run hangs. Rejected, the dialog returns and the test fails on its own assertions.
    """
    import time

    from PySide6.QtCore import QTimer
    from PySide6.QtWidgets import QApplication

    opened: dict[int, float] = {}

    def check() -> None:
        dialog = QApplication.activeModalWidget()
        if dialog is None:
            opened.clear()
            return
        since = opened.setdefault(id(dialog), time.monotonic())
        if time.monotonic() - since > MODAL_LIMIT_S and hasattr(dialog, "reject"):
            dialog.reject()

    timer = QTimer()
    timer.setInterval(500)
    timer.timeout.connect(check)
    timer.start()
    yield
    timer.stop()


@pytest.fixture
def sim_config() -> BenchConfig:
    config = load_bench(shipped_config("sim.toml"))
    return replace(config, plant=replace(config.plant, seed=1))


@pytest.fixture
def settings_file(tmp_path: Path) -> Path:
    return tmp_path / "gui.ini"


@pytest.fixture
def make_window(
    qtbot, sim_config: BenchConfig, tmp_path: Path, settings_file: Path
) -> Iterator[Callable[..., object]]:
    """A main window on a fresh virtual bench: make_window(speed=None | 1.0 | …)."""
    from PySide6.QtCore import QSettings

    from labrig.gui.app import application
    from labrig.gui.main_window import MainWindow
    from labrig.gui.worker import LiveRunner, open_gui_bench

    application()
    windows = []

    def make(speed: float | None = None, replay=None, live: bool = True) -> MainWindow:
        runner = None
        if live:
            bench = open_gui_bench(sim_config, speed=speed)
            runner = LiveRunner(bench, tmp_path / "recordings", speed=speed)
        store = QSettings(str(settings_file), QSettings.Format.IniFormat)
        window = MainWindow(runner, store, replay)
        qtbot.addWidget(window)
        window.show()
        windows.append(window)
        return window

    yield make
    for w in windows:
        if w.live is not None and w.live.busy:
            w.live.emergency_stop()
            w.live.join(10)
        w.close()
        if w.live is not None:
            w.live.close()
    windows.clear()
    gc.collect()  # the closed windows are destroyed here, in the Qt thread


def set_controls(window, s: SweepSettings) -> None:
    window.controls.set_settings(s)


@pytest.fixture
def parts(qtbot, sim_config: BenchConfig, tmp_path: Path) -> Iterator[Callable[..., object]]:
    """The window's parts without the window: parts() → a namespace with the live runner
    (virtual clock), the controls, the model provider, the messages, the views, the track
    display, a RunController and a ReplayController."""
    from types import SimpleNamespace

    from labrig.gui.app import application
    from labrig.gui.controls import ControlPanel, sweep_specs
    from labrig.gui.drift_view import DriftView
    from labrig.gui.messages import Messages
    from labrig.gui.model_provider import ModelProvider
    from labrig.gui.overlay import drift_curves
    from labrig.gui.replay_bar import ReplayBar
    from labrig.gui.replay_control import ReplayController
    from labrig.gui.run_control import RunController, check_sweep_on, check_track_on
    from labrig.gui.track_controls import TrackForm, loop_update_s, track_specs
    from labrig.gui.track_display import TrackDisplay
    from labrig.gui.window_layout import WindowLayout
    from labrig.gui.worker import LiveRunner, open_gui_bench

    application()
    made = []

    def make(live: bool = True) -> SimpleNamespace:
        bench = open_gui_bench(sim_config, speed=None)
        runner = LiveRunner(bench, tmp_path / "recordings", speed=None) if live else None
        guard, limits, fs = bench.guard, bench.config.limits, bench.sample_rate_Hz
        form = TrackForm(
            track_specs(guard.max_hv_V, "the limit", limits.dc_ramp_V_per_s,
                        loop_update_s(bench.block_size, fs)),
            check=lambda s: check_track_on(bench, s),
            dc_ramp_V_per_s=limits.dc_ramp_V_per_s,
        )
        controls = ControlPanel(
            sweep_specs(guard.max_hv_V, "the limit", fs / 8, fs),
            dc_ramp_V_per_s=limits.dc_ramp_V_per_s,
            check_sweep=lambda s: check_sweep_on(bench, s),
            track=form,
        )
        models = ModelProvider(lambda: bench, lambda: (225.0, 260.0))
        messages = Messages()
        drift = DriftView(drift_curves(models.model, limits.max_hv_V), [], paper_per_end=1.0)
        views = WindowLayout(fs, drift)
        tracks = TrackDisplay(views.track_view, drift, lambda: bench.config.actuator.end_mass_kg)
        modes: list[str] = []
        bar = ReplayBar()
        runs = RunController(
            runner, controls, models, messages, sweep=views.sweep, tracks=tracks, drift=drift,
            spectrum=views.spectrum, show_mode=modes.append,
        )
        replays = ReplayController(
            runner, controls, models, messages, bar=bar, sweep=views.sweep,
            trace=views.trace, spectrum=views.spectrum, tracks=tracks, show_mode=modes.append,
        )
        # every top-level widget is closed after the test (a shown one, the replay bar say,
        # would keep a later test's application from quitting on its last window)
        for widget in (controls, views.main_split, messages.view, messages.error_label, bar,
                       tracks.label):
            qtbot.addWidget(widget)
        p = SimpleNamespace(
            bench=bench, live=runner, controls=controls, models=models, messages=messages,
            views=views, drift=drift, tracks=tracks, runs=runs, replays=replays, modes=modes,
        )
        made.append(p)
        return p

    yield make
    for p in made:
        if p.replays.runner is not None:
            p.replays.runner.close()
        if p.live is not None:
            if p.live.busy:
                p.live.emergency_stop()
                p.live.join(10)
            p.live.close()
        else:
            p.bench.close()
    gc.collect()


#: The seed of the hidden film the fit tests measure (its values are stated nowhere in code).
HIDDEN_SEED = 11


@pytest.fixture(scope="package")
def hidden_run(tmp_path_factory: pytest.TempPathFactory):
    """A film the model does not know, measured on a 5 kS/s virtual bench by one tracking
    run through DC steps and one sweep (labrig.identify.virtual_experiment)."""
    from labrig.identify.virtual_experiment import measure_hidden_film

    folder = tmp_path_factory.mktemp("hidden")
    return measure_hidden_film(folder, HIDDEN_SEED, hold_s=15.0, sample_rate_Hz=5000,
                               sweep_points=21)


@pytest.fixture(scope="package")
def hidden_fit(hidden_run):
    """The window's fit of the hidden run, run in this process (`film_fit.run_fit`)."""
    from labrig.gui.film_fit import FilmFit, FitRequest, run_fit

    fit = run_fit(FitRequest(hidden_run.start, (hidden_run.track, hidden_run.sweep), 5000.0))
    assert isinstance(fit, FilmFit), fit
    return fit


def plant_resonance_Hz(config_path: Path, dc_V: float) -> float:
    """The virtual plant's own natural frequency at `dc_V` (its hidden film: the oracle)."""
    from labrig.bench.instruments import plan_bench

    bench = plan_bench(load_bench(config_path))
    try:
        assert bench.plant is not None
        return float(bench.plant.natural_frequency_Hz(dc_V))
    finally:
        bench.close()
