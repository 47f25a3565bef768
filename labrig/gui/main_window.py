"""The one window: emergency stop and the measured HV on top, the views, controls at the side.

Two measurement modes share it (the tabs of the controls): *Sweep* (the sweep view beside
Fig. 3) and *Track* (the tracked f_r(t) beside Fig. 3, which then draws the run's
f_r(Φ_DC) and k(Φ_DC) with the model along the same history; a lock indicator in the top
bar). Both run through the same worker, E-stop, latch, measured-HV indicator, status line
and typed-value checks.

A timer in the Qt thread drives everything: it drains the worker's records and measured
history, copies the newest samples out of the ring buffer, redraws the views in place, and
refreshes the status. No widget is touched from another thread, and nothing here waits on
the worker. The timer's interval stretches when drawing takes more than its share of a
core (`_pace`), so the acquisition thread is never starved of the interpreter.

Safety, in this window:
- The EMERGENCY STOP acts on the button's press and on Esc or F12 anywhere in the program,
  dialogs included (an application-wide event filter, `estop.EmergencyStopKeys`); file
  dialogs are Qt's own, so the filter sees their keys, and none opens while a run goes.
- After an emergency stop the window is latched (a red banner with the measured HV) until
  it is acknowledged; Start is refused meanwhile.
- The HV indicator shows the measured HV monitor (the worker streams 0 V between runs so
  the monitor is always read); "HV not measured" when no fresh samples arrive.
- The status line says what is happening: measuring, ramping up or down, pausing, paused
  at 0 V, closing.
"""

from __future__ import annotations

import contextlib
import logging
import math
import queue
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
from PySide6.QtCore import QByteArray, QSettings, Qt, QTimer
from PySide6.QtGui import QAction, QCloseEvent, QKeySequence, QShortcut
from PySide6.QtWidgets import (
    QApplication,
    QDockWidget,
    QFileDialog,
    QHBoxLayout,
    QLabel,
    QMainWindow,
    QPlainTextEdit,
    QPushButton,
    QScrollArea,
    QSplitter,
    QStackedWidget,
    QVBoxLayout,
    QWidget,
)

from labrig.bench.instruments import Bench
from labrig.bench.safety import GuardViolation
from labrig.measure.measurement import DEFAULT_Q, predict
from labrig.measure.sweep import Resonator, SweepSettings
from labrig.measure.sweep_checks import SweepCheck, check_sweep
from labrig.measure.track_run import TrackOutcome, check_track, plan_start
from labrig.measure.tracking import BANDWIDTH_SETTING, TrackSettings
from labrig.models import (
    ActuatorModel,
    ConfigError,
    FullModel,
    ModelError,
    load_actuator,
    published_cubic,
)
from labrig.replay import recorded_sweep
from labrig.session.export import write_fit, write_points
from labrig.session.records import Event, Point, SessionStart, SessionStop, TrackUpdate
from labrig.session.store import SessionFileError, open_session
from labrig.session.summary import read_summary

from .bench_panel import BenchPanel
from .controls import ABORT_KEY, PAUSE_KEY, START_KEY, ControlPanel, format_duration, sweep_specs
from .drift_view import DriftView, Measured
from .estop import EmergencyStopKeys, LatchBanner
from .film import FilmHistory
from .free_heap import release_free_heap
from .lock_state import LockWatch
from .overlay import ModelValue, drift_curves, model_value, response_complex
from .published import published_values
from .replay_bar import ReplayBar
from .session_browser import SessionBrowser
from .spectrum_view import SpectrumView
from .style import (
    ERROR_STYLE,
    ESTOP_STYLE,
    HV_OFF_STYLE,
    HV_ON_STYLE,
    HV_UNKNOWN_STYLE,
    LOCK_STYLES,
    OK_TEXT_STYLE,
    PROBLEM_TEXT_STYLE,
    WARNING_TEXT_STYLE,
)
from .sweep_view import SweepView
from .trace_view import TraceView
from .track_controls import TrackForm, loop_update_s, track_specs
from .track_view import TrackSeries, TrackView
from .worker import (
    HV_MEASURED_OFF_V,
    LiveRunner,
    ReplayRunner,
    RunFinished,
    open_gui_bench,
    plain_error,
)

log = logging.getLogger(__name__)

FRAME_MS = 33  # ≈ 30 Hz
#: The frame interval grows up to this when drawing takes more than its share of a core.
SLOWEST_FRAME_MS = 250
#: The share of one core the Qt thread may use for drawing: the acquisition thread needs
#: the interpreter too (the GIL), and a starved one lets the output write-ahead run dry.
DRAW_DUTY = 0.4
#: Samples older than this are not "measured now" (the HV indicator says so).
FRESH_S = 0.6
#: The output write-ahead left, as a share of the whole, below which the status warns.
MARGIN_WARN = 0.5
#: Seconds between recomputing the Fig. 3 curve at the film's present creep state (31
#: equilibria: tens of milliseconds of the Qt thread).
CURVE_EVERY_S = 10.0


class MainWindow(QMainWindow):
    """Live bench (a `LiveRunner`) or a replay (a `ReplayRunner`), in the same views."""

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
        self.replay: ReplayRunner | None = None
        self.store = settings
        self._closing = False
        self._close_deadline: float | None = None
        self._run_estimate_s = 0.0
        self._drift_added: set[str] = set()
        self.last_estop_s: float | None = None
        self.estop_latched = False
        self.frames = 0
        self.runs_started = 0
        self.runs_finished = 0
        self.run_reasons: list[str] = []  # "status: reason" of every run, in order
        self.last_message = ""
        self.log_lines = LogLines()
        self._point_zeta: list[float] = []  # the film's ζ as each point of the run arrived
        self._run_value: ModelValue | None = None  # the model value a finished run keeps
        self._curve_at = 0.0
        self._curve_zeta: float | None = None
        self.value: ModelValue | None = None
        # tracking: the run's rows (live or replayed), its lock state, the loop bandwidth
        self.track_series = TrackSeries()
        self.lock = LockWatch()
        self.track_fraction: float | None = None  # of the last tracking run that ended
        self.last_track: TrackOutcome | None = None  # the last tracking run's outcome
        self.bandwidth_Hz: float | None = None  # the running loop's, as recorded
        self._drift_track_version = -1
        self._replay_events = -1
        self.view_mode = "sweep"  # what the views show: "sweep" or "track"
        #: the splitters' sizes per mode: (main, bottom); tracking wants its plots larger
        self._split_sizes: dict[str, list[int]] = {"track": [380, 620, 720, 580]}

        bench = (live or replay).bench  # type: ignore[union-attr]
        self._first_bench = bench
        self.model: ActuatorModel = bench.model
        self.model_name = "full"
        self.film = FilmHistory(self.model)
        fs = bench.sample_rate_Hz
        self.setWindowTitle("labrig: DEA resonance bench")

        # -- top bar: emergency stop, measured HV, what is happening ---------------------------
        self.estop_button = QPushButton("EMERGENCY STOP  (Esc, F12)")
        self.estop_button.setStyleSheet(ESTOP_STYLE)
        self.estop_button.setToolTip(
            "Writes 0 V to the amplifier input at once (Esc or F12, also inside dialogs)"
        )
        self.estop_button.setFocusPolicy(Qt.FocusPolicy.NoFocus)
        self.estop_button.pressed.connect(self.emergency_stop)
        self.hv_label = QLabel("HV not measured")
        self.hv_label.setStyleSheet(HV_UNKNOWN_STYLE)
        self.lock_label = QLabel()
        self.lock_label.setToolTip("the tracking loop: locked, acquiring, or lost (and why)")
        self.lock_label.setVisible(False)
        self.status_line = QLabel()
        self.status_line.setStyleSheet("font-size:11pt;")
        self.status_line.setWordWrap(True)
        self.error_label = QLabel()
        self.error_label.setStyleSheet(ERROR_STYLE)
        self.error_label.setWordWrap(True)
        self.error_label.setVisible(False)
        self.latch = LatchBanner()
        self.latch.acknowledged.connect(self.acknowledge)
        top = QHBoxLayout()
        top.addWidget(self.estop_button)
        top.addWidget(self.hv_label)
        top.addWidget(self.lock_label)
        top.addWidget(self.status_line, 1)
        self.estop_keys = EmergencyStopKeys(self.emergency_stop, self)
        app = QApplication.instance()
        if app is not None:
            app.installEventFilter(self.estop_keys)
        self._ack_keys = []
        for key in ("Return", "Enter"):
            shortcut = QShortcut(QKeySequence(key), self)
            shortcut.setEnabled(False)
            shortcut.activated.connect(self.acknowledge)
            self._ack_keys.append(shortcut)

        # -- views ----------------------------------------------------------------------------
        limits = bench.config.limits
        self.trace = TraceView(fs)
        self.spectrum = SpectrumView(fs)
        self.sweep = SweepView()
        self.track_view = TrackView()
        self.left_views = QStackedWidget()
        self.left_views.addWidget(self.sweep)
        self.left_views.addWidget(self.track_view)
        actuator = bench.config.actuator
        self.drift = DriftView(
            drift_curves(self.model, limits.max_hv_V),
            published_values(actuator),
            paper_per_end=actuator.actuator_mass_kg / actuator.end_mass_kg,
        )
        self.top_split = QSplitter(Qt.Orientation.Horizontal)
        self.top_split.addWidget(self.spectrum)
        self.top_split.addWidget(self.trace)
        self.bottom_split = QSplitter(Qt.Orientation.Horizontal)
        self.bottom_split.addWidget(self.left_views)
        self.bottom_split.addWidget(self.drift)
        self.main_split = QSplitter(Qt.Orientation.Vertical)
        self.main_split.addWidget(self.top_split)
        self.main_split.addWidget(self.bottom_split)
        for split, sizes in (
            (self.top_split, [620, 380]),
            (self.bottom_split, [620, 380]),
            (self.main_split, [500, 500]),
        ):
            split.setSizes(sizes)
            split.setChildrenCollapsible(False)
        self.replay_bar = ReplayBar()
        self.replay_bar.setVisible(False)
        self.replay_bar.close_button.setVisible(live is not None)  # nothing to go back to
        central = QWidget()
        vbox = QVBoxLayout(central)
        vbox.setContentsMargins(6, 6, 6, 6)
        vbox.addLayout(top)
        vbox.addWidget(self.latch)
        vbox.addWidget(self.error_label)
        vbox.addWidget(self.replay_bar)
        vbox.addWidget(self.main_split, 1)
        self.setCentralWidget(central)

        # -- controls, bench, sessions, messages (docks) --------------------------------------
        guard = bench.guard
        why_max = f"{guard._why_max} of this bench ({bench.config.source.name})"
        self.track_form = TrackForm(
            track_specs(
                guard.max_hv_V,
                why_max,
                limits.dc_ramp_V_per_s,
                loop_update_s(bench.block_size, fs),
            ),
            check=self._check_track,
            dc_ramp_V_per_s=limits.dc_ramp_V_per_s,
        )
        self.track_form.bandwidth_requested.connect(self.apply_bandwidth)
        self.controls = ControlPanel(
            sweep_specs(guard.max_hv_V, why_max, fs / 8, fs),
            dc_ramp_V_per_s=limits.dc_ramp_V_per_s,
            check_sweep=self._check_sweep,
            track=self.track_form,
        )
        self.bench_panel = BenchPanel()
        self.bench_panel.actuator_chosen.connect(self.choose_actuator)
        self.bench_panel.model_chosen.connect(self.choose_model)
        side = QWidget()
        side_layout = QVBoxLayout(side)
        side_layout.setContentsMargins(0, 0, 0, 0)
        side_layout.addWidget(self.controls)
        side_layout.addWidget(self.bench_panel)
        scroll = QScrollArea()
        scroll.setWidget(side)
        scroll.setWidgetResizable(True)
        scroll.setMinimumWidth(max(380, self.controls.sizeHint().width() + 30))
        self.controls_dock = QDockWidget("Controls", self)
        self.controls_dock.setObjectName("controls")
        self.controls_dock.setWidget(scroll)
        self.controls_dock.setFeatures(QDockWidget.DockWidgetFeature.DockWidgetMovable)
        self.addDockWidget(Qt.DockWidgetArea.LeftDockWidgetArea, self.controls_dock)
        self.log_view = QPlainTextEdit()
        self.log_view.setReadOnly(True)
        self.log_view.setMaximumBlockCount(2000)
        self.log_dock = QDockWidget("Messages", self)
        self.log_dock.setObjectName("messages")
        self.log_dock.setWidget(self.log_view)
        self.addDockWidget(Qt.DockWidgetArea.BottomDockWidgetArea, self.log_dock)
        self.browser = SessionBrowser()
        self.browser_dock = QDockWidget("Sessions", self)
        self.browser_dock.setObjectName("sessions")
        self.browser_dock.setWidget(self.browser)
        self.addDockWidget(Qt.DockWidgetArea.BottomDockWidgetArea, self.browser_dock)
        self.tabifyDockWidget(self.log_dock, self.browser_dock)
        self.log_dock.raise_()
        self.resizeDocks([self.log_dock], [150], Qt.Orientation.Vertical)
        self.browser.overlays_changed.connect(
            lambda: self.sweep.set_overlays(self.browser.overlays())
        )
        self.browser.replay_requested.connect(self.open_replay)
        self.browser.fig3_requested.connect(lambda p: self.load_session_point(p))
        self.browser.export_requested.connect(lambda p: self._ask_export(p, "points"))

        self.controls.start_requested.connect(self.start_run)
        self.controls.measurement_changed.connect(self._mode_chosen)
        self.controls.pause_requested.connect(self._pause)
        self.controls.resume_requested.connect(self._resume)
        self.controls.abort_requested.connect(self._abort)
        self.controls.settings_changed.connect(self._settings_changed)
        self.replay_bar.play_requested.connect(lambda: self.replay and self.replay.play())
        self.replay_bar.pause_requested.connect(lambda: self.replay and self.replay.pause())
        self.replay_bar.speed_changed.connect(lambda s: self.replay and self.replay.set_speed(s))
        self.replay_bar.seek_requested.connect(self._seek)
        self.replay_bar.close_requested.connect(self.close_replay)
        self._menus()
        self._restore(recordings_from_command_line)
        stop = self.controls.value_of("stop")
        self.spectrum.set_max_frequency(2.2 * (stop or 290.0))
        self._show_bench()
        self.view_mode = self.controls.measurement  # the splitters were saved in this mode
        self.show_mode(self.view_mode)

        self._frame_ms = frame_ms
        self._pace_wall, self._pace_cpu = time.monotonic(), time.thread_time()
        self.timer = QTimer(self)
        self.timer.setInterval(frame_ms)
        self.timer.timeout.connect(self.tick)
        self.timer.start()
        if replay is not None:
            self.show_replay(replay)
        self.note(f"bench: {self._bench_text()}")
        if live is not None:
            self.note(
                "the model's creep state follows this program's voltage history, from a film "
                "relaxed at its pre-stretch (ζ = λ1p) when the bench was opened; Model → Film "
                "relaxed starts it again"
            )
        self.tick()

    # -- menus and persistence ------------------------------------------------------------------
    def _menus(self) -> None:
        bar = self.menuBar()
        file_menu = bar.addMenu("&File")
        self.replay_action = QAction("&Replay a session…", self)
        self.replay_action.setShortcut(QKeySequence.StandardKey.Open)
        self.replay_action.triggered.connect(self._ask_replay)
        self.load_action = QAction("&Load sessions into Fig. 3…", self)
        self.load_action.triggered.connect(self._ask_load)
        self.export_points_action = QAction("Export &points (CSV)…", self)
        self.export_points_action.triggered.connect(lambda: self._ask_export(None, "points"))
        self.export_fit_action = QAction("Export the &fit (CSV)…", self)
        self.export_fit_action.triggered.connect(lambda: self._ask_export(None, "fit"))
        self.folder_action = QAction("Recording &folder…", self)
        self.folder_action.triggered.connect(self._ask_folder)
        shot_action = QAction("Save a &screenshot…", self)
        shot_action.triggered.connect(self._ask_screenshot)
        quit_action = QAction("&Quit", self)
        quit_action.setShortcut(QKeySequence.StandardKey.Quit)
        quit_action.triggered.connect(self.close)
        for a in (
            self.replay_action,
            self.load_action,
            self.export_points_action,
            self.export_fit_action,
            self.folder_action,
            shot_action,
            quit_action,
        ):
            file_menu.addAction(a)
        run_menu = bar.addMenu("&Run")
        for text, key, slot in (
            ("&Start", START_KEY, self.start_run),
            ("&Pause / resume", PAUSE_KEY, self._pause_or_resume),
            ("&Abort (ramp to 0 V)", ABORT_KEY, self._abort),
        ):
            action = QAction(text, self)
            action.setShortcut(QKeySequence(key))
            action.setShortcutContext(Qt.ShortcutContext.WindowShortcut)
            action.triggered.connect(slot)
            run_menu.addAction(action)
            self.addAction(action)
        estop = QAction("&Emergency stop (Esc, F12)", self)
        estop.triggered.connect(self.emergency_stop)
        run_menu.addAction(estop)
        model_menu = bar.addMenu("&Model")
        relax = QAction("Film &relaxed (start the creep history again)", self)
        relax.triggered.connect(self.film_relaxed)
        model_menu.addAction(relax)
        view_menu = bar.addMenu("&View")
        view_menu.addAction(self.log_dock.toggleViewAction())
        view_menu.addAction(self.browser_dock.toggleViewAction())
        colours = view_menu.addMenu("Plot &colours (from the next start)")
        for text, value in (("follow the desktop", "auto"), ("light", "light"), ("dark", "dark")):
            action = QAction(text, self)
            action.triggered.connect(lambda _=False, v=value: self._set_colours(v))
            colours.addAction(action)

    def _set_colours(self, value: str) -> None:
        self.store.setValue("view/colours", value)
        self.note(f"plot colours: {value} (from the next start)")

    def _restore(self, recordings_from_command_line: bool) -> None:
        s = self.store
        geometry = s.value("window/geometry")
        if isinstance(geometry, QByteArray):
            self.restoreGeometry(geometry)
        else:
            self.resize(1600, 1000)
        state = s.value("window/state")
        if isinstance(state, QByteArray):
            self.restoreState(state)
        for name, split in self._splits().items():
            value = s.value(f"window/{name}")
            if isinstance(value, QByteArray):
                split.restoreState(value)
        for mode in ("sweep", "track"):
            sizes = s.value(f"window/sizes_{mode}")
            if isinstance(sizes, list) and len(sizes) == 4:
                with contextlib.suppress(TypeError, ValueError):
                    self._split_sizes[mode] = [int(v) for v in sizes]
        self.controls.restore(s)
        self.spectrum.set_log(
            _as_bool(s.value("spectrum/log_x", False)), _as_bool(s.value("spectrum/log_y", True))
        )
        if self.live is not None:
            folder = s.value("recordings/folder")
            if folder and not recordings_from_command_line and Path(str(folder)).is_dir():
                self.live.recordings_dir = Path(str(folder))
            self.browser.set_folder(self.live.recordings_dir)
        for path in s.value("drift/loaded", []) or []:
            if Path(str(path)).is_file():
                self.load_session_point(Path(str(path)), quiet=True)

    def _splits(self) -> dict[str, QSplitter]:
        return {
            "main_split": self.main_split,
            "top_split": self.top_split,
            "bottom_split": self.bottom_split,
        }

    def save_settings(self) -> None:
        s = self.store
        s.setValue("window/geometry", self.saveGeometry())
        s.setValue("window/state", self.saveState())
        for name, split in self._splits().items():
            s.setValue(f"window/{name}", split.saveState())
        self._split_sizes[self.view_mode] = self._mode_sizes()
        for mode, sizes in self._split_sizes.items():
            s.setValue(f"window/sizes_{mode}", sizes)
        if self.live is not None:  # a replay-only window shows the recording's settings
            self.controls.save(s)
            s.setValue("recordings/folder", str(self.live.recordings_dir))
        s.setValue("spectrum/log_x", self.spectrum.log_x)
        s.setValue("spectrum/log_y", self.spectrum.log_y)
        s.setValue("drift/loaded", sorted(self._drift_added))
        s.sync()

    # -- messages -----------------------------------------------------------------------------
    def note(self, text: str) -> None:
        stamp = time.strftime("%H:%M:%S")
        self.last_message = text
        self.log_view.appendPlainText(f"{stamp}  {text}")

    def show_error(self, text: str) -> None:
        """A problem in plain words: the banner and the message log (never a traceback)."""
        self.error_label.setText(text)
        self.error_label.setVisible(True)
        self.note(f"ERROR: {text}")

    def clear_error(self) -> None:
        self.error_label.setVisible(False)

    # -- safety -----------------------------------------------------------------------------
    def emergency_stop(self) -> None:
        """0 V now: the engine's emergency stop (or the bench's safe state) in this thread;
        then the window is latched until acknowledged."""
        t0 = time.monotonic()
        try:
            if self.live is not None:
                self.live.emergency_stop()
            if self.replay is not None:
                self.replay.pause()
        finally:
            self.last_estop_s = time.monotonic() - t0
        if self.live is None:
            self.note("Esc: the replay is paused (no bench is connected to this window)")
            return
        was_running = self.live.busy
        self.estop_latched = True
        self._show_latch()
        for shortcut in self._ack_keys:
            shortcut.setEnabled(True)
        self.controls.set_refusal("the emergency stop has not been acknowledged")
        self.note(
            "EMERGENCY STOP: 0 V written to the amplifier input"
            + ("; the run ends as aborted" if was_running else "")
        )

    def _show_latch(self) -> None:
        hv = self.measured_hv_V()
        detail = (
            "HV not measured yet."
            if hv is None
            else f"Measured HV now: {hv:.0f} V"
            + (" (below 20 V)." if hv < HV_MEASURED_OFF_V else " — STILL ABOVE 20 V.")
        )
        self.latch.show_latched(detail)

    def acknowledge(self) -> None:
        """The user has seen the emergency stop: Start is offered again."""
        if not self.estop_latched:
            return
        self.estop_latched = False
        self.latch.setVisible(False)
        for shortcut in self._ack_keys:
            shortcut.setEnabled(False)
        self.controls.set_refusal(None)
        hv = self.measured_hv_V()
        self.note(
            "emergency stop acknowledged"
            + ("" if hv is None else f" (measured HV {hv:.0f} V)")
        )

    # -- the measured high voltage ------------------------------------------------------------
    def measured_hv_V(self) -> float | None:
        """Largest |HV monitor| over the newest 0.1 s; None when no fresh samples arrive."""
        source = self.replay or self.live
        if source is None or self.live is None or self.replay is not None:
            return None
        buffer = self.live.buffer
        if time.monotonic() - buffer.written_at > FRESH_S:
            return None
        n = max(1, round(0.1 * self.live.bench.sample_rate_Hz))
        buf = np.zeros((1, n))
        _, count = buffer.latest(buf, (buffer.row("hv_V"),))
        return float(np.abs(buf[0, n - count :]).max()) if count else None

    # -- runs -------------------------------------------------------------------------------
    def _resonator(self, dc_V: float) -> Resonator:
        source = self.replay or self.live
        bench = source.bench if source is not None else self._first_bench
        pred = predict(bench, dc_V)
        if pred is None:
            lo = self.controls.value_of("start") or 1.0
            hi = self.controls.value_of("stop") or 2.0
            return Resonator(0.5 * (lo + hi), DEFAULT_Q)
        return Resonator(pred.resonance_Hz, pred.q)

    def _check_sweep(self, settings: SweepSettings) -> SweepCheck:
        """The sweep against this bench, as `labrig sweep` checks it (its verdict and its
        estimated time)."""
        return check_sweep(self._bench(), settings)

    def _check_track(self, settings: TrackSettings) -> str | None:
        """The tracking run against this bench, as `labrig track` and a campaign's dry run
        check it: the model's start, then the guard at the programme's extremes."""
        bench = self._bench()
        try:
            check_track(bench, settings, plan_start(bench, settings).freq_hz)
        except (GuardViolation, ModelError, ConfigError) as exc:
            return str(exc)
        return None

    def _bench(self) -> Bench:
        """The bench the window shows: the live one, else the replay's."""
        source = self.live or self.replay
        return source.bench if source is not None else self._first_bench

    def _damping(self, dc_V: float) -> float:
        return 1.0 / (2.0 * self._resonator(dc_V).q)

    def start_refusal(self) -> str | None:
        """Why Start would be refused now (one line), or None."""
        if self.live is None or self.replay is not None:
            return "this window is showing a replay: go back to the bench to measure"
        if self.live.busy:
            return "a run is going: abort it first"
        if self.estop_latched:
            return "acknowledge the emergency stop first"
        hv = self.measured_hv_V()
        if hv is not None and hv >= HV_MEASURED_OFF_V and self.live.drive_V < 1.0:
            return f"the HV monitor reads {hv:.0f} V while 0 V is commanded: check the amplifier"
        return self.controls.start_refusal()

    def start_run(self) -> None:
        """Start (F5, the button, the Run menu): the mode of the tab shown."""
        if self.controls.measurement == "track":
            self.start_track()
        else:
            self.start_sweep()

    def _drain_worker(self) -> None:
        """Handle what the worker has sent (the last run's records belong to the last run,
        before a new one starts)."""
        if self.live is not None:
            for msg in self.live.drain():
                self._handle(msg)

    def start_sweep(self) -> None:
        self._drain_worker()
        refusal = self.start_refusal()
        if refusal is not None:
            self.show_error(f"cannot start: {refusal}")
            return
        assert self.live is not None
        settings = self.controls.settings()
        assert settings is not None
        try:
            path = self.live.start_sweep(settings)
        except Exception as exc:
            self.show_error(plain_error(exc))
            return
        self.runs_started += 1
        self.clear_error()
        self._run_estimate_s = self.controls.estimated_s() or 0.0
        self._point_zeta = []
        self._run_value = None
        self.spectrum.clear()
        self.spectrum.set_max_frequency(2.2 * settings.stop_hz)
        self.controls.progress.setFormat("%v of %m points")
        self.controls.progress.setRange(0, 1)
        self.controls.progress.setValue(0)
        self.sweep.start(
            self.model,
            settings.dc_V,
            settings.ac_V,
            settings.start_hz,
            settings.stop_hz,
            self._damping(settings.dc_V),
            self._value_at(settings.dc_V),
            f"run #{self.runs_started}: {path.name}",
        )
        self.controls.file_label.setText(str(path))
        self.show_mode("sweep")
        self.note(
            f"sweep #{self.runs_started} started: {settings.dc_V:g} V DC, {settings.ac_V:g} V AC, "
            f"{settings.start_hz:g}–{settings.stop_hz:g} Hz, {settings.points} points "
            f"({settings.mode}); recording to {path}"
        )

    def start_track(self) -> None:
        """A tracking run from the Track tab, with the model starting at the film's state."""
        self._drain_worker()
        refusal = self.start_refusal()
        if refusal is not None:
            self.show_error(f"cannot start: {refusal}")
            return
        assert self.live is not None
        film = self.film.state()
        same_model = self.model is self.live.bench.model and film.error is None
        settings = self.controls.track_settings(film.zeta if same_model else None)
        assert settings is not None
        try:
            path = self.live.start_track(settings)
        except Exception as exc:
            self.show_error(plain_error(exc))
            return
        self.runs_started += 1
        self.clear_error()
        self._run_estimate_s = self.controls.estimated_s() or 0.0
        self.bandwidth_Hz = settings.bandwidth_Hz
        self.track_fraction = None
        self.track_series.clear()
        self.track_view.clear()
        self.lock.start()
        self.track_view.set_source(f"run #{self.runs_started}: {path.name}")
        self.drift.set_track(None, self._end_mass_kg())
        self._drift_track_version = -1
        self.spectrum.clear()
        top_hz = self._resonator(settings.programme.min_V).resonance_hz + settings.band_Hz
        self.spectrum.set_max_frequency(2.2 * top_hz)
        self.controls.progress.setFormat("%v of %m s of the programme")
        self.controls.progress.setRange(0, max(1, math.ceil(settings.programme.duration_s)))
        self.controls.progress.setValue(0)
        self.controls.file_label.setText(str(path))
        self.show_mode("track")
        film_note = (
            f"the model starts from the film's state, {film.text}"
            if same_model
            else "the model along the history assumes a relaxed film at the start (the "
            "window's model is not the bench's)"
        )
        self.note(
            f"tracking run #{self.runs_started} started: "
            f"{self.track_form.describe(settings)}; {film_note}; recording to {path}"
        )

    def apply_bandwidth(self, bandwidth_Hz: float) -> None:
        """The loop bandwidth, now, to the running tracking loop (recorded by the run)."""
        if self.live is None or not self.live.busy or self.live.mode != "track":
            return
        try:
            self.live.set_bandwidth(bandwidth_Hz)
        except (RuntimeError, ConfigError) as exc:
            self.show_error(f"loop bandwidth: {exc}")
            return
        self.note(f"loop bandwidth {bandwidth_Hz:g} Hz requested: the loop takes it at its "
                  "next block (recorded in the session)")

    def _end_mass_kg(self) -> float:
        return self._bench().config.actuator.end_mass_kg

    def _mode_chosen(self, mode: str) -> None:
        """The user chose a tab: its views, unless a run or a replay shows the other."""
        running = self.live is not None and self.live.busy
        if self.replay is None and not running:
            self.show_mode(mode)

    def show_mode(self, mode: str) -> None:
        """Show the sweep's or the tracking's views (Fig. 3 stays for both)."""
        if mode != self.view_mode:
            self._split_sizes[self.view_mode] = self._mode_sizes()
            sizes = self._split_sizes.get(mode)
            if sizes and len(sizes) == 4 and min(sizes) > 0:
                self.main_split.setSizes(sizes[:2])
                self.bottom_split.setSizes(sizes[2:])
        self.view_mode = mode
        self.left_views.setCurrentWidget(self.track_view if mode == "track" else self.sweep)
        self.lock_label.setVisible(mode == "track")
        self._show_lock()

    def _mode_sizes(self) -> list[int]:
        return [*self.main_split.sizes(), *self.bottom_split.sizes()]

    def _show_lock(self) -> None:
        status = self.lock.status
        fraction = self.lock_fraction
        if status.state == "ended" and fraction is not None:
            status = replace(status, reason=f"{status.reason}; locked {fraction:.0%} of the time")
        self.lock_label.setText(f"{status.word}")
        self.lock_label.setToolTip(status.reason)
        self.lock_label.setStyleSheet(LOCK_STYLES[status.state])
        self.track_view.set_lock(status)

    @property
    def track_locked(self) -> bool | None:
        """Whether the tracking loop is locked now (None: no tracking run or replay shown)."""
        tracking = (self.live is not None and self.live.busy and self.live.mode == "track") or (
            self.replay is not None and self.replay.tracking
        )
        return self.lock.status.locked if tracking else None

    @property
    def lock_fraction(self) -> float | None:
        """The running tracking run's share of time locked so far (as `labrig track`
        counts it), else the last one's; None before the first."""
        live = self.live
        if live is not None and live.busy and live.mode == "track":
            plan = live.plan
            return self.lock.lock_fraction(plan.tracking_from_s if plan is not None else None)
        if self.replay is not None and self.replay.tracking:
            recorded = self.replay.session.analysis.get("lock_fraction")
            return float(recorded) if isinstance(recorded, float) else self.lock.lock_fraction()
        return self.track_fraction

    def _tracking(self) -> bool:
        """A tracking run is going."""
        return self.live is not None and self.live.busy and self.live.mode == "track"

    def _pause(self) -> None:
        if self.live is not None and self.live.busy:
            self.live.pause()
            then = "the loop re-acquires on resume" if self._tracking() else (
                "the point will be repeated"
            )
            self.note(f"pause requested: the output ramps to 0 V, {then}")

    def _resume(self) -> None:
        if self.live is not None and self.live.busy:
            self.live.resume()
            again = "re-acquiring the lock" if self._tracking() else "repeating the point"
            self.note(f"resumed: ramping up, {again}")

    def _pause_or_resume(self) -> None:
        if self.live is not None and self.live.state == "paused":
            self._resume()
        else:
            self._pause()

    def _abort(self) -> None:
        if self.live is not None and self.live.busy:
            self.live.abort("aborted by the user")
            self.note("abort requested: ramping the output to 0 V")

    def _settings_changed(self) -> None:
        stop = self.controls.value_of("stop")
        if stop and not (self.live and self.live.busy):
            self.spectrum.set_max_frequency(2.2 * stop)

    def _handle(self, msg: Any) -> None:
        tracking = self.live is not None and self.live.mode == "track"
        if isinstance(msg, TrackUpdate):
            self.track_series.add(msg)
            self.lock.row(msg)
        elif isinstance(msg, SessionStart):
            if not tracking:  # a tracking run's progress is its programme's time
                self.controls.progress.setRange(0, max(1, msg.planned_points))
                self.controls.progress.setValue(0)
        elif isinstance(msg, Point):
            self.sweep.add_point(msg)
            self._point_zeta.append(self.film.state().zeta)
            bar = self.controls.progress
            bar.setMaximum(max(bar.maximum(), len(self.sweep.points)))
            self.controls.progress.setValue(len(self.sweep.points))
        elif isinstance(msg, Event):
            if tracking:
                self.lock.event(msg)
                self._show_lock()
            if msg.kind == "setting" and msg.message.startswith(f"{BANDWIDTH_SETTING}="):
                self.bandwidth_Hz = float(msg.message.partition("=")[2])
                self.note(f"loop bandwidth now {self.bandwidth_Hz:g} Hz (recorded at "
                          f"{msg.time_s:.2f} s of the session)")
            elif msg.kind in ("warning", "fault"):
                self.note(f"{msg.kind}: {msg.message}")
            elif msg.kind == "unlock":
                self.note(f"LOCK LOST: {msg.message}")
            else:
                self.note(msg.message)
            if msg.kind == "fault":
                self.show_error(msg.message)
        elif isinstance(msg, SessionStop) and tracking:
            fraction = msg.analysis.get("lock_fraction")
            if isinstance(fraction, float):
                self.track_fraction = fraction
        elif isinstance(msg, SessionStop):
            self.sweep.refit()
            self.sweep.set_final(msg.analysis)
            self._run_value = self._value_for_run()
            self.sweep.set_model_value(self._run_value)
            self._add_live_measurement(msg)
        elif isinstance(msg, RunFinished):
            self._finished(msg)
            release_free_heap()  # between runs: the heap's free pages back to the system

    def _value_for_run(self) -> ModelValue | None:
        """The model value the run is compared with: at the film's state when the sweep
        measured the point nearest its fitted resonance."""
        measured = self.sweep.measured()
        settings = self.live.settings if self.live else None
        if measured is None or settings is None or not self._point_zeta:
            return self.value
        points = self.sweep.points[: len(self._point_zeta)]
        nearest = min(range(len(points)), key=lambda i: abs(points[i].frequency_Hz - measured[0]))
        zeta = self._point_zeta[nearest]
        state = self.film.state()
        creep = f"film state when the sweep passed f_r (ζ = {zeta:.4f}; {state.since})"
        return model_value(self.model, settings.dc_V, zeta, creep)

    def _finished(self, msg: RunFinished) -> None:
        self.runs_finished += 1
        if msg.error is not None:
            self.run_reasons.append(f"failed: {msg.error}")
            self.show_error(msg.error)
            if self.live is not None and self.live.mode == "track":
                self.lock.reset(f"the run did not start: {msg.error}")
                self._show_lock()
            return
        assert msg.outcome is not None
        if isinstance(msg.outcome, TrackOutcome):
            self._track_finished(msg.path, msg.outcome)
            return
        result = msg.outcome.result
        self.run_reasons.append(f"{result.exit_status}: {result.reason}")
        text = f"sweep #{self.runs_finished} ended: {result.exit_status}"
        if result.reason:
            text += f" ({result.reason})"
        text += f"; {len(result.points)} points in {result.measurement_s:.1f} s (DAQ)"
        text += f"; file {msg.path}"
        self.note(text)
        if result.exit_status == "failed":
            self.show_error(f"the sweep failed: {result.reason}")
        self.browser.refresh()

    def _track_finished(self, path: Path | None, outcome: TrackOutcome) -> None:
        result = outcome.result
        self.last_track = outcome
        self.track_fraction = outcome.lock_fraction
        self._show_lock()
        self.run_reasons.append(f"{result.exit_status}: {result.reason}")
        text = f"tracking run #{self.runs_finished} ended: {result.exit_status}"
        if result.reason:
            text += f" ({result.reason})"
        text += (
            f"; {outcome.rows.size} loop updates over {outcome.duration_s:.1f} s, locked "
            f"{outcome.lock_fraction:.0%} of the time; file {path}"
        )
        self.note(text)
        for r in outcome.resonance_at:
            self.note(
                f"  {r['dc_V']:g} V ({r['direction']}): f_r {r['resonance_Hz']:.3f} Hz, "
                f"model along the history {r['model_resonance_Hz']:.3f} Hz"
            )
        if result.exit_status == "failed":
            self.show_error(f"the tracking run failed: {result.reason}")
        self.browser.refresh()

    def _add_live_measurement(self, stop: SessionStop) -> None:
        analysis = stop.analysis
        f = analysis.get("resonance_Hz")
        settings = self.live.settings if self.live else None
        if not isinstance(f, float) or settings is None:
            return
        status = stop.exit_status
        self.drift.add(
            Measured(
                settings.dc_V,
                f,
                float(analysis.get("resonance_stderr_Hz", math.nan)),
                float(analysis.get("stiffness_N_per_m", math.nan)),
                "session",
                f"#{self.runs_started}" + ("" if status == "success" else f" ({status})"),
                status,
            )
        )

    # -- dialogs (Qt's own: the emergency stop's filter sees their keys) ----------------------
    def _dialog_folder(self) -> str:
        folder = self.live.recordings_dir if self.live else Path.cwd()
        return str(folder if folder.is_dir() else Path.cwd())

    def _no_dialog_during_a_run(self, what: str) -> bool:
        if self.live is not None and self.live.busy:
            self.show_error(f"{what}: not while a run is going (stop it first)")
            return True
        return False

    def _ask_load(self) -> None:
        if self._no_dialog_during_a_run("loading sessions"):
            return
        paths, _ = QFileDialog.getOpenFileNames(
            self,
            "Load sessions into Fig. 3",
            self._dialog_folder(),
            "labrig sessions (*.h5)",
            options=QFileDialog.Option.DontUseNativeDialog,
        )
        for p in paths:
            self.load_session_point(Path(p))

    def _ask_folder(self) -> None:
        if self.live is None or self._no_dialog_during_a_run("the recording folder"):
            return
        folder = QFileDialog.getExistingDirectory(
            self,
            "Recording folder",
            self._dialog_folder(),
            QFileDialog.Option.DontUseNativeDialog | QFileDialog.Option.ShowDirsOnly,
        )
        if folder:
            self.set_recording_folder(Path(folder))

    def set_recording_folder(self, folder: Path) -> None:
        assert self.live is not None
        self.live.recordings_dir = folder
        self.store.setValue("recordings/folder", str(folder))
        self.browser.set_folder(folder)
        self.note(f"recording folder: {folder}")

    def _export_source(self) -> Path | None:
        if self.replay is not None:
            return self.replay.path
        if self.live is not None and self.live.path is not None and not self.live.busy:
            return self.live.path
        return None

    def _ask_export(self, path: Path | None, kind: str) -> None:
        source = path or self._export_source()
        if source is None:
            self.show_error("nothing to export yet: run or replay a sweep first")
            return
        default = str(Path(self._dialog_folder()) / f"{source.stem}-{kind}.csv")
        target, _ = QFileDialog.getSaveFileName(
            self,
            f"Export the {kind} of {source.name}",
            default,
            "CSV (*.csv)",
            options=QFileDialog.Option.DontUseNativeDialog,
        )
        if target:
            self.export(source, kind, Path(target))

    def export(self, source: Path, kind: str, target: Path) -> Path | None:
        """Write a session's points or fit as CSV (the same code as `labrig export`)."""
        try:
            summary = read_summary(source)
            if kind == "points":
                out = write_points(summary.points, target)
            else:
                out = write_fit(summary.analysis, target)
        except (SessionFileError, OSError) as exc:
            self.show_error(f"cannot export {source.name}: {exc}")
            return None
        self.note(f"exported the {kind} of {source.name} to {out}")
        return out

    def load_session_point(self, path: Path, quiet: bool = False) -> Measured | None:
        """Add a recorded session's measured resonance to the Fig. 3 view."""
        key = str(path.resolve())
        if key in self._drift_added:
            return None
        try:
            m = session_measurement(path)
        except (SessionFileError, ConfigError, OSError) as exc:
            if not quiet:
                self.show_error(f"cannot load {path.name}: {exc}")
            return None
        if m is None:
            if not quiet:
                self.show_error(f"{path.name}: no fitted resonance in this session")
            return None
        self._drift_added.add(key)
        self.drift.add(m)
        self.note(f"Fig. 3: {path.name}: {m.resonance_Hz:.2f} Hz at {m.dc_V:g} V DC")
        return m

    def _ask_replay(self) -> None:
        if self._no_dialog_during_a_run("replaying a session"):
            return
        path, _ = QFileDialog.getOpenFileName(
            self,
            "Replay a session",
            self._dialog_folder(),
            "labrig sessions (*.h5)",
            options=QFileDialog.Option.DontUseNativeDialog,
        )
        if path:
            self.open_replay(Path(path))

    def open_replay(self, path: Path, speed: float = 1.0) -> None:
        if self.live is not None and self.live.busy:
            self.show_error("a run is going: stop it before replaying a session")
            return
        try:
            runner = ReplayRunner(path, speed)
        except Exception as exc:
            self.show_error(f"cannot replay {path.name}: {plain_error(exc)}")
            return
        if self.replay is not None:
            self.replay.close()
        self.show_replay(runner)

    def show_replay(self, runner: ReplayRunner) -> None:
        self.replay = runner
        self.clear_error()
        s = runner.settings
        fs = runner.sample_rate_Hz
        self.replay_bar.set_session(runner.path.name, runner.length, fs, runner.speed)
        self.replay_bar.setVisible(True)
        self.trace.clear()
        self.spectrum.clear()
        if runner.tracking:
            self._show_track_replay(runner)
            return
        self.show_mode("sweep")
        points = runner.points
        lo = s.start_hz if s else min((p.frequency_Hz for p in points), default=1.0)
        hi = s.stop_hz if s else max((p.frequency_Hz for p in points), default=2.0)
        self.spectrum.set_max_frequency(2.2 * hi)
        recorded = runner.session.analysis
        value = None
        if isinstance(recorded.get("model_resonance_Hz"), float):
            value = ModelValue(
                runner.dc_V,
                str(recorded.get("model_method", "model")),
                recorded["model_resonance_Hz"],
                "as recorded with the session",
                float("nan"),
            )
        self.sweep.start(
            self.model,
            runner.dc_V,
            runner.ac_V,
            lo,
            hi,
            self._damping(runner.dc_V),
            value,
            f"replay: {runner.path.name}",
        )
        self._replay_value = value
        if s is not None and self.live is None:  # show what was measured (greyed out)
            self.controls.set_settings(s)
        self.controls.set_running(False, False, enabled=False)
        self.controls.progress.setRange(0, max(1, len(points)))
        self.controls.progress.setValue(0)
        self.controls.file_label.setText(f"replaying {runner.path}")
        self.load_session_point(runner.path, quiet=True)
        self._show_bench()
        self.note(f"replay of {runner.path} ({len(points)} points, {runner.length / fs:.1f} s)")
        runner.play()

    def _show_track_replay(self, runner: ReplayRunner) -> None:
        """A tracking session: the Track views, fed by /track and /events as the play
        position passes them."""
        track = runner.track
        assert track is not None
        self.show_mode("track")
        self.track_series.clear()
        self.track_view.clear()
        self.lock.reset("replay: not locked yet")
        self._replay_events = -1
        self._drift_track_version = -1
        self.drift.set_track(None, self._end_mass_kg())
        self.bandwidth_Hz = None
        self.track_view.set_source(f"replay: {runner.path.name}")
        top = float(np.max(track["freq_Hz"])) if track.size else 300.0
        self.spectrum.set_max_frequency(2.2 * top)
        self._replay_value = None
        self.controls.set_running(False, False, enabled=False)
        self.controls.progress.setFormat("%v of %m loop updates")
        self.controls.progress.setRange(0, max(1, len(track)))
        self.controls.progress.setValue(0)
        self.controls.file_label.setText(f"replaying {runner.path}")
        self._show_bench()
        fs = runner.sample_rate_Hz
        self.note(
            f"replay of {runner.path} (a tracking run: {len(track)} loop updates, "
            f"{runner.length / fs:.1f} s)"
        )
        runner.play()

    def close_replay(self) -> None:
        if self.replay is None:
            return
        name = self.replay.path.name
        tracking = self.replay.tracking
        self.replay.close()
        self.replay = None
        self.replay_bar.setVisible(False)
        self.controls.file_label.setText("–")
        if tracking:
            self.track_view.set_source(f"replayed: {name} (the replay is closed)")
            self.lock.reset("no tracking run")
            self._show_lock()
            self.controls.progress.setFormat("%v of %m points")
        else:
            self.sweep.set_source(f"replayed: {name} (the replay is closed)")
        self.trace.clear()
        self.spectrum.clear()
        if self.live is None:
            self.close()

    def _seek(self, index: int) -> None:
        if self.replay is not None:
            self.replay.seek(index)
            if self.replay.tracking:
                self._replay_track_at(self.replay, index)
            else:
                self.sweep.set_points(self.replay.visible_points(index))

    def _ask_screenshot(self) -> None:
        path, _ = QFileDialog.getSaveFileName(
            self,
            "Save a screenshot",
            str(Path(self._dialog_folder()) / "labrig.png"),
            "PNG (*.png)",
            options=QFileDialog.Option.DontUseNativeDialog,
        )
        if path:
            self.screenshot(Path(path))

    def screenshot(self, path: Path) -> bool:
        path.parent.mkdir(parents=True, exist_ok=True)
        if not self.grab().save(str(path), "PNG"):
            self.show_error(f"could not write the screenshot {path}")
            return False
        return True

    # -- actuator, model, film --------------------------------------------------------------
    def film_relaxed(self) -> None:
        self.film.reset("'film relaxed' was chosen")
        self._curve_zeta = None
        self.note("film relaxed: the model's creep history starts again from ζ = λ1p")

    def choose_model(self, name: str) -> None:
        if name == self.model_name:
            return
        bench = (self.live or self.replay).bench  # type: ignore[union-attr]
        try:
            model: ActuatorModel = (
                FullModel(bench.config.actuator)
                if name == "full"
                else published_cubic(bench.config.actuator)
            )
        except (ModelError, ConfigError) as exc:
            self.show_error(f"cannot use the {name} model: {exc}")
            return
        self.model, self.model_name = model, name
        self.film = FilmHistory(model, f"the {name} model was chosen (relaxed then)")
        self._curve_zeta = None
        self.drift.set_relaxed(drift_curves(model, bench.config.limits.max_hv_V))
        self.note(f"model: {name}" + (" (no dashpot: no creep)" if name == "cubic" else ""))

    def choose_actuator(self, path: Path) -> None:
        if self.live is None or self.live.busy or self.replay is not None:
            self.show_error("the actuator can be changed only on the bench, between runs")
            self._show_bench()
            return
        old = self.live.bench.config
        if path == old.actuator_path:
            return
        try:
            params = load_actuator(path)
            config = replace(old, actuator=params, actuator_path=path)
            bench = open_gui_bench(config, speed=self.live.speed)
        except (ConfigError, ModelError, OSError) as exc:
            self.show_error(f"cannot use the actuator {path.name}: {plain_error(exc)}")
            self._show_bench()
            return
        self.live.replace_bench(bench)
        self.model = bench.model
        self.model_name = "full"
        self.film = FilmHistory(self.model, f"the actuator {path.name} was mounted")
        self._curve_zeta = None
        self.drift.clear_model()
        self.drift.set_relaxed(drift_curves(self.model, config.limits.max_hv_V))
        self._show_bench()
        self.note(f"actuator: {params.name} ({path})")

    def _show_bench(self) -> None:
        source = self.live or self.replay
        if source is None:  # a replay-only window, before its replay is shown
            return
        write_ahead = self.live.write_ahead_s if self.live else 0.0
        self.bench_panel.show_bench(source.bench.config, self._bench_text(), write_ahead)

    # -- the frame ----------------------------------------------------------------------------
    def _drive_now(self) -> tuple[float, float, float | None]:
        """The present (DC, AC, drive frequency): of the run, the replay, or the controls."""
        if self.replay is not None:
            r = self.replay
            if r.tracking:
                rows = self.track_series.rows
                if rows.size:
                    return float(rows["dc_V"][-1]), float(rows["ac_V"][-1]), float(
                        rows["drive_freq_Hz"][-1]
                    )
            return r.dc_V, r.ac_V, r.frequency_at(r.position)
        live = self.live
        if live is not None and live.busy and isinstance(live.settings, TrackSettings):
            rows = self.track_series.rows
            freq = float(rows["drive_freq_Hz"][-1]) if rows.size else None
            return live.drive_V, live.settings.ac_V, freq
        if live is not None and live.busy:
            engine = live.engine
            request = engine.current if engine is not None else None
            if request is not None:
                return request.dc_V, request.ac_V, request.freq_hz
            if live.settings is not None:
                return live.settings.dc_V, live.settings.ac_V, None
        return self.controls.value_of("dc") or 0.0, self.controls.value_of("ac") or 0.0, None

    def _value_at(self, dc_V: float) -> ModelValue:
        state = self.film.state()
        return model_value(self.model, dc_V, state.zeta, state.text)

    def _pace(self) -> None:
        """Stretch the frame interval while the Qt thread uses more than DRAW_DUTY of a
        core (drawing, painting), shrink it back when it uses less."""
        now, cpu = time.monotonic(), time.thread_time()
        wall = now - self._pace_wall
        if wall < 1.0:
            return
        duty = (cpu - self._pace_cpu) / wall
        self._pace_wall, self._pace_cpu = now, cpu
        interval = self.timer.interval()
        if duty > DRAW_DUTY:
            interval = min(SLOWEST_FRAME_MS, round(interval * 1.5))
        elif duty < 0.6 * DRAW_DUTY:
            interval = max(self._frame_ms, round(interval / 1.25))
        if interval != self.timer.interval():
            self.timer.setInterval(interval)

    def tick(self) -> None:
        """One frame: records, history, samples, the model, status. Never waits."""
        self.frames += 1
        self._pace()
        for line in self.log_lines.drain():
            self.note(line)
        source = self.replay or self.live
        assert source is not None
        if self.live is not None:
            for msg in self.live.drain():
                self._handle(msg)
            while True:
                try:
                    seconds, hv = self.live.history.get_nowait()
                except queue.Empty:
                    break
                self.film.add(seconds, hv)
        buffer = source.buffer
        self.trace.update_from(buffer)
        dc, ac, freq = self._drive_now()
        if self.replay is None and self.live is not None and self.live.busy:
            since = self.live.freq_since
            self.spectrum.set_dwell(freq, since[1] if since and since[0] == freq else None)
        else:
            self.spectrum.set_dwell(freq, None)
        self.spectrum.update_from(buffer)
        if self.replay is not None:
            self._tick_replay(self.replay)  # first: the model value reads the rows it shows
        self._tick_model(dc, ac, freq)
        if self.view_mode == "track":
            self._tick_track()
        else:
            self.sweep.refit()
        self._status()
        if self._closing:
            self._continue_close()

    def _tick_track(self) -> None:
        """The track view and Fig. 3's tracked curves, when new rows arrived."""
        self.track_view.update_from(self.track_series, self.bandwidth_Hz, self.lock_fraction)
        series = self.track_series
        if series.version != self._drift_track_version:
            self._drift_track_version = series.version
            self.drift.set_track(series.rows, self._end_mass_kg(), self.track_view.source.text())

    def _tick_model(self, dc: float, ac: float, freq: float | None) -> None:
        if self.replay is not None and self.replay.tracking:
            row = self.track_series.newest_locked()
            method = str(self.replay.session.analysis.get("model_method", "model"))
            self.value = None if row is None else ModelValue(
                float(row["dc_V"]),
                f"{method}, along the recorded voltage history",
                float(row["model_freq_Hz"]),
                "as recorded with the session",
                float("nan"),
            )
            self.spectrum.set_model(self.value, None)
            return
        if self.replay is not None:
            value = getattr(self, "_replay_value", None)
            self.value = value
            self.spectrum.set_model(value, None)
            return
        value = self._value_at(dc)
        self.value = value
        at_drive = None
        live = self.live
        if freq is not None and live is not None and live.busy and ac > 0:
            h = response_complex(
                self.model, dc, np.array([freq]), self._damping(dc), value.zeta
            )
            at_drive = float(np.abs(h[0]) * ac * 1e6)
        self.spectrum.set_model(value, at_drive if math.isfinite(at_drive or 0.0) else None)
        if self._run_value is None:
            self.sweep.set_model_value(value)
        now = time.monotonic()
        if self._curve_zeta is None or (
            now - self._curve_at > CURVE_EVERY_S and abs(value.zeta - self._curve_zeta) > 1e-4
        ):
            self._curve_at, self._curve_zeta = now, value.zeta
            bench = (self.live or self.replay).bench  # type: ignore[union-attr]
            curves = drift_curves(self.model, bench.config.limits.max_hv_V, 31, value.zeta)
            self.drift.set_present(curves, value)
        else:
            self.drift.set_present(None, value)

    def _replay_track_at(self, r: ReplayRunner, pos: int) -> None:
        """The tracking replay as of sample `pos`: its rows, and the lock from its events."""
        rows = r.visible_track(pos)
        self.track_series.set(rows)
        events = r.visible_events(pos)
        if len(events) != self._replay_events:
            self._replay_events = len(events)
            self.lock.reset("replay: before the run's first event")
            self.lock.set_rows(rows)
            for e in events:
                self.lock.event(e)
            self._show_lock()
        else:
            self.lock.set_rows(rows)
        for e in events:
            if e.kind == "setting" and e.message.startswith(f"{BANDWIDTH_SETTING}="):
                self.bandwidth_Hz = float(e.message.partition("=")[2])
        self.controls.progress.setValue(len(rows))

    def _tick_replay(self, r: ReplayRunner) -> None:
        pos = r.position
        self.replay_bar.show_position(pos, r.playing)
        if r.tracking:
            self._replay_track_at(r, pos)
            if r.error:
                self.show_error(r.error)
                r.error = None
            return
        visible = r.visible_points(pos)
        self.sweep.set_points(visible)
        self.controls.progress.setValue(len(visible))
        if len(visible) == len(r.points) and r.session.analysis and self.sweep.final is None:
            self.sweep.refit()
            self.sweep.set_final(r.session.analysis)
        if r.error:
            self.show_error(r.error)
            r.error = None

    def _bench_text(self) -> str:
        if self.replay is not None:
            return f"replay of {self.replay.path.name} (recorded on {self.replay.session.attrs.get('backend', '?')})"  # noqa: E501
        assert self.live is not None
        cfg = self.live.bench.config
        rate = f"{cfg.daq.sample_rate_Hz / 1e3:g} kS/s"
        if cfg.backend == "sim":
            speed = self.live.speed
            pace = (
                "as fast as it computes"
                if speed is None
                else "real time"
                if speed == 1
                else f"{speed:g}× real time"
            )
            return f"virtual bench (sim, {pace}) · {cfg.daq.device} · {rate}"
        where = f"over gRPC {cfg.grpc}" if cfg.grpc else "local NI-DAQmx"
        return f"{cfg.daq.device} ({where}) · {rate} · TREK {cfg.amplifier.spec.model}"

    def refresh_status(self) -> None:
        """Bring the indicator and the status line up to date now (not at the next frame)."""
        self._status()

    @property
    def run_state(self) -> str:
        """What the bench is doing, in one or two words (the script report's `run_state`)."""
        if self.replay is not None:
            return "replay"
        live = self.live
        assert live is not None
        if self._closing:
            return "closing"
        if self.estop_latched:
            return "emergency stop"
        if not live.busy:
            return "idle"
        if live.engine is None:
            return "starting"
        state = live.state
        hv = self.measured_hv_V()
        if state == "paused":
            return "paused" if hv is not None and hv < HV_MEASURED_OFF_V else "pausing"
        if live.abort_requested or live.drive_trend < 0:
            return "ramping down"
        if live.drive_trend > 0:
            return "ramping up"
        return "measuring"

    def _status(self) -> None:
        c = self.controls
        hv = self.measured_hv_V()
        if self.replay is not None:
            r = self.replay
            left = (r.length - r.position) / r.sample_rate_Hz / r.speed
            c.state_label.setText("replay " + ("playing" if r.playing else "paused"))
            c.time_left_label.setText(format_duration(left))
            c.margin_label.setText("replay (no acquisition)")
            self.hv_label.setText("REPLAY · no bench")
            self.hv_label.setStyleSheet(HV_UNKNOWN_STYLE)
            if r.tracking:
                total = 0 if r.track is None else len(r.track)
                self.status_line.setText(
                    f"Replay {r.path.name}: {self.track_series.n} of {total} loop updates · "
                    f"loop {self.lock.status.word}"
                )
            else:
                self.status_line.setText(
                    f"Replay {r.path.name}: {len(r.visible_points())} of {len(r.points)} points"
                )
            return
        live = self.live
        assert live is not None
        busy = live.busy
        engine = live.engine
        state = self.run_state
        done, planned = engine.progress if engine is not None and busy else (0, 0)
        tracking = busy and isinstance(live.settings, TrackSettings)
        c.set_running(busy, live.state == "paused", mode=live.mode if busy else None)
        self.bench_panel.set_choosable(not busy)
        for action in (self.replay_action, self.load_action, self.folder_action):
            action.setEnabled(not busy)
        request = engine.current if engine is not None and busy else None
        text = state
        if request is not None:
            text += f": point {done + 1} at {request.freq_hz:.2f} Hz ({request.reason})"
        dc, ac, freq = self._drive_now()
        if tracking and freq is not None:
            text += f": tracking, drive at {freq:.2f} Hz, loop {self.lock.status.word}"
        c.state_label.setText(text)
        if tracking:
            c.progress.setRange(0, max(1, planned))
            c.progress.setValue(min(done, max(1, planned)))
        if busy:
            elapsed = time.monotonic() - live.started_at
            speed = live.speed or 1.0
            left = max(0.0, self._run_estimate_s / speed - elapsed)
            if tracking and done > 0 and isinstance(live.settings, TrackSettings):
                # the programme runs in real time while locked; then the ramp down
                ramp_s = live.settings.programme.max_V / self._bench().config.limits.dc_ramp_V_per_s
                left = (max(0, planned - done) + ramp_s) / speed
            elif done >= 3 and planned > done:
                left = elapsed / done * (planned - done)
            c.time_left_label.setText(f"≈ {format_duration(left)}")
        else:
            c.time_left_label.setText("–")
            if live.path is None:
                c.file_label.setText(f"into {live.recordings_dir}")
        self._show_margin(live)
        # -- the measured HV
        if hv is None:
            why = live.monitor_error or "no fresh samples from the HV monitor"
            self.hv_label.setText("HV not measured")
            self.hv_label.setToolTip(why)
            self.hv_label.setStyleSheet(HV_UNKNOWN_STYLE)
        elif hv >= HV_MEASURED_OFF_V:
            self.hv_label.setText(f"HV ON · {_kv(hv)} measured")
            self.hv_label.setToolTip("the HV monitor's largest reading over the last 0.1 s")
            self.hv_label.setStyleSheet(HV_ON_STYLE)
        else:
            self.hv_label.setText(f"HV off · {hv:.0f} V measured")
            self.hv_label.setToolTip("the HV monitor's largest reading over the last 0.1 s")
            self.hv_label.setStyleSheet(HV_OFF_STYLE)
        if self.estop_latched:
            self._show_latch()
        # -- the status line
        model = self.value.label if self.value is not None else ""
        if state in ("measuring", "ramping up"):
            drive = f"{dc:.0f} V DC + {ac:.0f} V AC" + (f" at {freq:.2f} Hz" if freq else "")
            doing = "Tracking" if tracking else "Measuring"
            head = (doing if state == "measuring" else "Ramping up") + f" · {drive}"
            if tracking:
                head += f" · loop {self.lock.status.word}"
        elif state == "ramping down":
            head = "Ramping down to 0 V"
            if live.abort_requested:
                head += " (abort requested)"
        elif state == "pausing":
            head = "Pausing: ramping down to 0 V"
        elif state == "paused":
            again = "re-acquires the lock" if tracking else "repeats the point"
            head = f"Paused at 0 V · Resume {again}"
        elif state == "starting":
            head = "Starting the tracking run" if tracking else "Starting the sweep"
        elif state == "emergency stop":
            head = "EMERGENCY STOP · output at 0 V · acknowledge before the next run"
        elif state == "closing":
            head = "Closing: ramping the output to 0 V, then closing the file"
        else:
            head = "Idle · output at 0 V" if live.monitoring else "Idle"
        self.status_line.setText(f"{head} · {model}")
        c.set_refusal(
            "the emergency stop has not been acknowledged" if self.estop_latched else None
        )

    def _show_margin(self, live: LiveRunner) -> None:
        c = self.controls
        if not live.paced:
            c.margin_label.setText("virtual clock: no real-time margin needed")
            c.margin_label.setStyleSheet("")
            return
        total = live.write_ahead_wall_s  # margin_s is wall-clock time
        now_ms, worst_ms = live.margin_s * 1e3, live.min_margin_s * 1e3
        dropped = live.buffer.gaps
        text = (
            f"{now_ms:.0f} ms left of {total * 1e3:.0f} ms (least this run {worst_ms:.0f} ms)"
            + (f" · {dropped} samples dropped" if dropped else "")
        )
        if live.min_margin_s < MARGIN_WARN * total:
            c.margin_label.setText(
                text + " — the acquisition is falling behind: at 0 ms the output underruns"
            )
            c.margin_label.setStyleSheet(
                PROBLEM_TEXT_STYLE if live.min_margin_s < 0.25 * total else WARNING_TEXT_STYLE
            )
        else:
            c.margin_label.setText(text + " · OK")
            c.margin_label.setStyleSheet(OK_TEXT_STYLE)

    # -- closing ------------------------------------------------------------------------------
    def closeEvent(self, event: QCloseEvent) -> None:
        if self.live is not None and self.live.busy:
            if not self._closing:
                self._closing = True
                self._close_deadline = time.monotonic() + 10.0
                self.live.abort("the window was closed during the sweep")
                self.note("closing: ramping the output to 0 V and closing the file …")
                self.status_line.setText(
                    "Closing: ramping the output to 0 V, then closing the file"
                )
            event.ignore()
            return
        self.timer.stop()
        self.save_settings()
        app = QApplication.instance()
        if app is not None:
            app.removeEventFilter(self.estop_keys)
        if self.replay is not None:
            self.replay.close()
            self.replay = None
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


class LogLines(logging.Handler):
    """Log records (from any thread) kept for the window's message list, not the console."""

    def __init__(self) -> None:
        super().__init__(logging.WARNING)
        self._lines: queue.SimpleQueue[str] = queue.SimpleQueue()
        self.setFormatter(logging.Formatter("%(levelname)s %(name)s: %(message)s"))

    def emit(self, record: logging.LogRecord) -> None:
        self._lines.put(self.format(record).splitlines()[0])

    def drain(self) -> list[str]:
        out = []
        while True:
            try:
                out.append(self._lines.get_nowait())
            except queue.Empty:
                return out


def session_measurement(path: Path) -> Measured | None:
    """A session file's fitted resonance as a Fig. 3 point (None without a fit)."""
    session = open_session(path)
    a = session.analysis
    f = a.get("resonance_Hz")
    if not isinstance(f, float):
        return None
    try:
        dc = recorded_sweep(session).dc_V
    except (SessionFileError, ConfigError):
        points = session.point_records()
        if not points:
            return None
        dc = points[0].dc_V
    return Measured(
        dc,
        f,
        float(a.get("resonance_stderr_Hz", math.nan)),
        float(a.get("stiffness_N_per_m", math.nan)),
        "loaded",
        path.stem,
        str(session.attrs.get("exit_status", "success")) or "success",
    )


def _kv(volts: float) -> str:
    return f"{volts / 1e3:.2f} kV" if volts >= 1000 else f"{volts:.0f} V"


def _as_bool(value: object) -> bool:
    if isinstance(value, str):
        return value.lower() in ("1", "true", "yes")
    return bool(value)
