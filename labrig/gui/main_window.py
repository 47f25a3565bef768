"""The one window: emergency stop and the measured HV on top, the views, controls at the side.

The window composes its parts and does little itself (docs/decisions/0032-window-parts.md):

- `RunController` (run_control.py): sweeps and tracking runs on the live bench, the
  worker's records into the views, the counts and outcomes that outlive one run;
- `ReplayController` (replay_control.py): the replayed session, its play position;
- `ModelProvider` (model_provider.py): the chosen model, the film's creep history, the one
  model value shown;
- `StatusLine` (status_line.py): the HV indicator, the status line, the Status box;
- `EmergencyStop` (estop.py), `TrackDisplay`, `SessionFiles`, `WindowLayout`, `Messages`.

What stays here: building and docking them, the menus, the settings kept between starts,
the frame (a timer in the Qt thread that drains the worker, redraws and refreshes the
status, never waiting on the worker) and closing. The attributes tests and scripts read
(`window.start_sweep`, `window.lock`, `window.hv_label` …) forward to the parts
(`Forward`), as bluesky's RunEngine forwards to its plan session and executor.
"""

from __future__ import annotations

import math
import queue
import time
from pathlib import Path

from PySide6.QtCore import QSettings, Qt, QTimer
from PySide6.QtGui import QCloseEvent
from PySide6.QtWidgets import QMainWindow

from labrig.bench.instruments import Bench

from .bench_choice import BenchChoice
from .bench_panel import BenchPanel
from .controls import ControlPanel, sampled_frequency, sweep_specs
from .drift_view import DriftView
from .estop import EmergencyStop
from .facade import Forward
from .fit_control import FitControl
from .fit_panel import FitPanel
from .frame_pace import FramePacer
from .messages import LIST_HEIGHT_PX, LogLines, Messages
from .model_provider import ModelProvider
from .overlay import drift_curves
from .published import published_values
from .replay_bar import ReplayBar
from .replay_control import ReplayController
from .run_control import RunController, check_sweep_on, check_track_on
from .session_browser import SessionBrowser
from .session_files import SessionFiles
from .status_line import StatusLine, hv_reading, measured_hv_V, run_state
from .track_controls import TrackForm, loop_update_s, track_specs
from .track_display import TrackDisplay
from .window_layout import WindowLayout, dock, side_panel
from .window_menus import build_menus
from .window_settings import restore_settings, save_settings
from .worker import LiveRunner, ReplayRunner

FRAME_MS = 33  # ≈ 30 Hz


class MainWindow(QMainWindow):
    """Live bench (a `LiveRunner`) or a replay (a `ReplayRunner`), in the same views."""

    # the parts' attributes, as the window's (scripts, tests and benchmarks read these)
    runs_started = Forward("runs")
    runs_finished = Forward("runs")
    run_reasons = Forward("runs")
    last_track = Forward("runs")
    track_fraction = Forward("runs")
    apply_bandwidth = Forward("runs")
    model = Forward("models")
    film = Forward("models")
    value = Forward("models")
    track_series = Forward("tracks", "series")
    lock = Forward("tracks")
    bandwidth_Hz = Forward("tracks")
    lock_label = Forward("tracks", "label")
    hv_label = Forward("status", "hv_label")
    status_line = Forward("status", "line")
    estop_button = Forward("estop", "button")
    estop_keys = Forward("estop", "keys")
    latch = Forward("estop")
    estop_latched = Forward("estop", "latched")
    last_estop_s = Forward("estop", "last_s")
    emergency_stop = Forward("estop", "press")
    acknowledge = Forward("estop")
    error_label = Forward("messages")
    log_view = Forward("messages", "view")
    last_message = Forward("messages", "last")
    note = Forward("messages")
    show_error = Forward("messages")
    film_relaxed = Forward("choice")
    choose_model = Forward("choice")
    choose_actuator = Forward("choice")
    export = Forward("files")
    load_session_point = Forward("files")
    replay = Forward("replays", "runner")
    open_replay = Forward("replays", "open")
    close_replay = Forward("replays", "close")
    trace = Forward("views")
    spectrum = Forward("views")
    sweep = Forward("views")
    track_view = Forward("views")
    main_split = Forward("views")
    view_mode = Forward("views", "mode")

    def __init__(
        self,
        live: LiveRunner | None,
        settings: QSettings,
        replay: ReplayRunner | None = None,
        frame_ms: int = FRAME_MS,
        recordings_from_command_line: bool = False,
    ) -> None:
        super().__init__()
        if live is None and replay is None:
            raise ValueError("a window needs a live bench or a replay")
        self.live = live
        self.store = settings
        self._closing = False
        self._close_deadline: float | None = None
        self.frames = 0
        self.log_lines = LogLines()
        bench = (live or replay).bench  # type: ignore[union-attr]
        self._first_bench = bench
        self.setWindowTitle("labrig: DEA resonance bench")
        self.messages = Messages()

        # -- the controls, the model, the views ------------------------------------------------
        limits, guard, fs = bench.config.limits, bench.guard, bench.sample_rate_Hz
        why_max = f"{guard._why_max} of this bench ({bench.config.source.name})"
        self.track_form = TrackForm(
            track_specs(
                guard.max_hv_V, why_max, limits.dc_ramp_V_per_s,
                loop_update_s(bench.block_size, fs), sampled_frequency(fs),
            ),
            check=lambda s: check_track_on(self._bench(), s),
            dc_ramp_V_per_s=limits.dc_ramp_V_per_s,
        )
        self.controls = ControlPanel(
            sweep_specs(guard.max_hv_V, why_max, fs / 8, fs),
            dc_ramp_V_per_s=limits.dc_ramp_V_per_s,
            check_sweep=lambda s: check_sweep_on(self._bench(), s),
            track=self.track_form,
        )
        self.models = ModelProvider(self._bench, self._sweep_band)
        actuator = bench.config.actuator
        self.drift = DriftView(
            drift_curves(self.models.model, limits.max_hv_V),
            published_values(actuator),
            paper_per_end=actuator.actuator_mass_kg / actuator.end_mass_kg,
        )
        self.views = WindowLayout(fs, self.drift)
        self.tracks = TrackDisplay(
            self.views.track_view, self.drift, lambda: self._bench().config.actuator.end_mass_kg
        )
        self.status = StatusLine(self.controls)
        self.estop = EmergencyStop(
            self,
            live,
            self.messages,
            measured_hv_V=self.measured_hv_V,
            pause_replay=lambda: self.replay and self.replay.pause(),
            refuse=self.controls.set_refusal,
            latch_changed=lambda: hasattr(self, "menu_actions") and self.refresh_status(),
        )
        self.browser = SessionBrowser()
        self.files = SessionFiles(
            self, live, self.messages, self.drift, self.browser,
            lambda: self.replay.path if self.replay is not None else None,
        )
        self.replay_bar = ReplayBar()
        self.replays = ReplayController(
            live, self.controls, self.models, self.messages,
            bar=self.replay_bar, sweep=self.views.sweep, trace=self.views.trace,
            spectrum=self.views.spectrum, tracks=self.tracks, show_mode=self.show_mode,
            shown=self._replay_shown, closed=lambda: self.live is None and self.close(),
        )
        self.runs = RunController(
            live, self.controls, self.models, self.messages,
            sweep=self.views.sweep, tracks=self.tracks, drift=self.drift,
            spectrum=self.views.spectrum, show_mode=self.show_mode,
            finished=self.browser.refresh,
        )
        self.bench_panel = BenchPanel()
        self.choice = BenchChoice(
            live, self.models, self.drift, self.bench_panel, self.messages, lambda: self.replay
        )
        self.fit_panel = FitPanel()
        self.fits = FitControl(
            self, self.fit_panel, live, self.messages, drift=self.drift,
            spectrum=self.views.spectrum, browser=self.browser, choice=self.choice,
            bench=self._bench, replayed=lambda: self.replay.path if self.replay else None,
        )
        self._compose()
        self._connect()
        self.menu_actions = build_menus(self)
        restore_settings(self, recordings_from_command_line)
        stop = self.controls.value_of("stop")
        self.views.spectrum.set_max_frequency(2.2 * (stop or 290.0))
        self.choice.show()
        self.views.mode = self.controls.measurement  # the splitters were saved in this mode
        self.show_mode(self.views.mode)

        self.timer = QTimer(self)
        self.timer.setInterval(frame_ms)
        self.timer.timeout.connect(self.tick)
        self.pacer = FramePacer(self.timer, frame_ms)
        self.timer.start()
        if replay is not None:
            self.replays.show(replay)
        self.note(f"bench: {self.choice.text()}")
        if live is not None:
            self.note(
                "the model's creep state follows this program's voltage history, from a film "
                "relaxed at its pre-stretch (dashpot stretch ξ = λ1p) when the bench was opened; "
                "Model → Film "
                "relaxed starts it again"
            )
        self.tick()

    # -- composition ----------------------------------------------------------------------------
    def _compose(self) -> None:
        """The top bar, the banners and the views in the middle; controls, sessions and
        messages in docks."""
        top = (self.estop.button, self.status.hv_label, self.tracks.label, self.status.line)
        banners = (self.messages.error_label, self.replay_bar)
        self.setCentralWidget(self.views.central(top, self.estop.latch, banners))
        c = self.controls
        side = side_panel((c.settings_part, self.bench_panel, self.fit_panel), (c.run_part,))
        self.controls_dock = dock(self, "Controls", "controls", side, left=True)
        self.log_dock = dock(self, "Messages", "messages", self.messages.view)
        self.browser_dock = dock(self, "Sessions", "sessions", self.browser)
        self.tabifyDockWidget(self.log_dock, self.browser_dock)
        self.log_dock.raise_()
        self.resizeDocks([self.log_dock], [LIST_HEIGHT_PX], Qt.Orientation.Vertical)

    def _connect(self) -> None:
        self.track_form.bandwidth_requested.connect(self.runs.apply_bandwidth)
        self.browser.overlays_changed.connect(
            lambda: self.views.sweep.set_overlays(self.browser.overlays())
        )
        self.browser.replay_requested.connect(self.open_replay)
        self.drift.paper_k.toggled.connect(self.views.sweep.set_paper_k)
        c = self.controls
        c.start_requested.connect(self.start_run)
        c.measurement_changed.connect(self._mode_chosen)
        c.pause_requested.connect(self.runs.pause)
        c.resume_requested.connect(self.runs.resume)
        c.abort_requested.connect(self.runs.abort)
        c.settings_changed.connect(self._settings_changed)

    # -- settings kept between starts -------------------------------------------------------------
    def set_colours(self, value: str) -> None:
        self.store.setValue("view/colours", value)
        self.note(f"plot colours: {value} (from the next start)")

    # -- the bench, and what it is doing --------------------------------------------------------
    def _bench(self) -> Bench:
        """The bench the window shows: the live one, else the replay's."""
        replayed = self.replays.runner if hasattr(self, "replays") else None  # once built
        source = self.live or replayed
        return source.bench if source is not None else self._first_bench

    def _sweep_band(self) -> tuple[float, float]:
        return self.controls.value_of("start") or 1.0, self.controls.value_of("stop") or 2.0

    def measured_hv_V(self) -> float | None:
        """The measured HV now (None: not measured, or a replay is shown)."""
        return None if self.replay is not None else measured_hv_V(self.live)

    @property
    def run_state(self) -> str:
        """What the bench is doing, in one or two words (the script report's `run_state`)."""
        if self.replay is not None or self.live is None:
            return "replay"
        return run_state(self.live, self._closing, self.estop.latched, self.measured_hv_V())

    @property
    def track_locked(self) -> bool | None:
        """Whether the tracking loop is locked now (None: no tracking run or replay shown)."""
        shown = self.runs.tracking or (self.replay is not None and self.replay.tracking)
        return self.tracks.lock.status.locked if shown else None

    @property
    def lock_fraction(self) -> float | None:
        """The running (or replayed) tracking run's share of time locked, else the last's."""
        if self.live is not None and self.runs.tracking:
            return self.runs.lock_fraction()
        if self.replay is not None and self.replay.tracking:
            return self.replays.lock_fraction()
        return self.runs.track_fraction

    def start_refusal(self) -> str | None:
        """Why Start would be refused now (one line), or None."""
        if self.live is None or self.replay is not None:
            return "this window is showing a replay: go back to the bench to measure"
        if self.live.busy:
            return "a run is going: abort it first"
        if self.estop.latched:
            return "acknowledge the emergency stop first"
        return self.runs.refusal(self.measured_hv_V())

    def start_run(self) -> None:
        """Start (F5, the button, the Run menu): the mode of the tab shown."""
        self._start(self.controls.measurement)

    def start_sweep(self) -> None:
        self._start("sweep")

    def start_track(self) -> None:
        self._start("track")

    def _start(self, mode: str) -> None:
        if self.live is not None:
            self.runs.drain()
        refusal = self.start_refusal()
        if refusal is not None:
            self.show_error(f"cannot start: {refusal}")
            return
        self.runs.start_track() if mode == "track" else self.runs.start_sweep()

    def show_mode(self, mode: str) -> None:
        """Show the sweep's or the tracking's views (Fig. 3 stays for both)."""
        self.views.show_mode(mode)
        self.tracks.label.setVisible(mode == "track")
        self.tracks.show_lock(self.lock_fraction)

    def _mode_chosen(self, mode: str) -> None:
        """The user chose a tab: its views, unless a run or a replay shows the other."""
        if self.replay is None and not (self.live is not None and self.live.busy):
            self.show_mode(mode)

    def _settings_changed(self) -> None:
        stop = self.controls.value_of("stop")
        if stop and not (self.live and self.live.busy):
            self.views.spectrum.set_max_frequency(2.2 * stop)

    # -- files ----------------------------------------------------------------------------------
    def _ask_replay(self) -> None:
        path = self.files.ask_open("Replay a session")
        if path is not None:
            self.open_replay(path)

    def _ask_folder(self) -> None:
        folder = self.files.ask_folder()
        if folder is not None:
            self.set_recording_folder(folder)

    def set_recording_folder(self, folder: Path) -> None:
        self.files.set_recording_folder(folder)
        self.store.setValue("recordings/folder", str(folder))

    def _ask_screenshot(self) -> None:
        path = self.files.ask_screenshot()
        if path is not None:
            self.screenshot(path)

    def screenshot(self, path: Path) -> bool:
        path.parent.mkdir(parents=True, exist_ok=True)
        if not self.grab().save(str(path), "PNG"):
            self.show_error(f"could not write the screenshot {path}")
            return False
        return True

    def _replay_shown(self, path: Path, sweep: bool) -> None:
        if sweep:
            self.files.load_session_point(path, quiet=True)
        self.choice.show()

    # -- the frame ------------------------------------------------------------------------------
    def _drive_now(self) -> tuple[float, float, float | None]:
        """The present (DC, AC, drive frequency): of the run, the replay, or the controls."""
        if self.replay is not None:
            return self.replays.drive_now()
        applied = self.runs.drive_now() if self.live is not None else None
        if applied is not None:
            return applied
        return self.controls.value_of("dc") or 0.0, self.controls.value_of("ac") or 0.0, None

    def tick(self) -> None:
        """One frame: records, history, samples, the model, status. Never waits."""
        self.frames += 1
        self.pacer.frame()
        for line in self.log_lines.drain():
            self.note(line)
        source = self.replay or self.live
        assert source is not None
        live = self.live
        if live is not None:
            self.runs.drain()
            while True:
                try:
                    seconds, hv = live.history.get_nowait()
                except queue.Empty:
                    break
                self.models.film.add(seconds, hv)
        v = self.views
        v.trace.update_from(source.buffer)
        dc, ac, freq = self._drive_now()
        since = live.freq_since if self.replay is None and live is not None and live.busy else None
        v.spectrum.set_dwell(freq, since[1] if since and since[0] == freq else None)
        v.spectrum.update_from(source.buffer)
        if self.replay is not None:
            self.replays.tick()  # first: the model value reads the rows it shows
        self._tick_model(dc, ac, freq)
        self.fits.tick(dc)
        if v.mode == "track":
            self.tracks.tick(self.lock_fraction)
        else:
            v.sweep.refit()
        self.refresh_status()
        if self._closing:
            self._continue_close()

    def _tick_model(self, dc: float, ac: float, freq: float | None) -> None:
        """The one model value on screen, for the drive applied or shown: recorded with a
        replay; a tracking run's model along its history; a finished sweep's; else the
        model at the film's state now."""
        m, spectrum = self.models, self.views.spectrum
        if self.replay is not None:
            m.value = self.replays.model_value()
            spectrum.set_model(m.value, None)
            return
        busy = self.live is not None and self.live.busy
        tracked = self.tracks.model_value() if self.views.mode == "track" else None
        if tracked is not None:
            value = tracked
        elif not busy and self.runs.run_value is not None and self.views.mode == "sweep":
            value = self.runs.run_value
        else:
            value = m.value_at(dc)
        m.value = value
        driving = freq is not None and busy and ac > 0 and math.isfinite(value.zeta)
        at_drive = m.at_drive_um(dc, ac, freq, value.zeta) if driving and freq else None
        spectrum.set_model(value, at_drive)
        if self.runs.run_value is None:
            self.views.sweep.set_model_value(value)
        self.drift.set_present(m.present_curves(m.value_at(dc)), value)

    def refresh_status(self) -> None:
        """Bring the indicator and the status line up to date now (not at the next frame)."""
        if self.replay is not None:
            self.status.show_replay(*self.replays.status())
            return
        live = self.live
        assert live is not None
        busy = live.busy
        self.controls.set_running(busy, live.state == "paused", mode=live.mode if busy else None)
        self.bench_panel.set_choosable(not busy)
        self.menu_actions.set_run_going(busy)
        self.status.show_live(
            live,
            self.run_state,
            tracking=busy and live.mode == "track",
            drive=self._drive_now(),
            lock_word=self.tracks.lock.status.word,
            left_s=self.runs.time_left_s(),
        )
        why = live.monitor_error or "no fresh samples from the HV monitor"
        self.status.show_hv(hv_reading(live), why)
        for widget in (self.status.line, self.status.hv_label):  # the latch, with the HV
            widget.setVisible(not self.estop.latched)  # measured, shows in their place
        if self.estop.latched:
            self.estop.show_latch()
        self.controls.set_refusal(
            "the emergency stop has not been acknowledged" if self.estop.latched else None
        )

    # -- closing ----------------------------------------------------------------------------------
    def closeEvent(self, event: QCloseEvent) -> None:
        if self.live is not None and self.live.busy:
            if not self._closing:
                self._closing = True
                self._close_deadline = time.monotonic() + 10.0
                self.live.abort("the window was closed during the sweep")
                self.note("closing: ramping the output to 0 V and closing the file …")
                self.status.show_closing()
            event.ignore()
            return
        self.timer.stop()
        self.fits.close()
        save_settings(self)
        self.estop.uninstall()
        if self.replay is not None:
            self.replay.close()
            self.replays.runner = None
        if self.live is not None:
            self.live.close()
        event.accept()

    def _continue_close(self) -> None:
        live = self.live
        if live is None or not live.busy:
            self._closing = False
            self.close()
        elif self._close_deadline is not None and time.monotonic() > self._close_deadline:
            self._close_deadline = None
            live.emergency_stop()  # the ramp did not finish in time: 0 V at once
