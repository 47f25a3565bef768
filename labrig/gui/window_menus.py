"""The window's menus: File, Run, Model, View (each item calls the window's part for it).

Replay, Load and the recording folder are not offered while a run goes (their dialogs
would sit over a running bench); `MenuActions.set_run_going` greys them.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

from PySide6.QtCore import QObject, Qt
from PySide6.QtGui import QAction, QKeySequence
from PySide6.QtWidgets import QDockWidget, QMenu, QMenuBar

from .bench_choice import BenchChoice
from .controls import ABORT_KEY, PAUSE_KEY, START_KEY
from .estop import EmergencyStop
from .fit_control import FitControl
from .run_control import RunController
from .session_files import SessionFiles


class MenuHost(Protocol):
    """What the menus call on the window (the main window is one): its parts and the few
    dialogs it opens itself. A protocol, so this module does not import the window."""

    files: SessionFiles
    runs: RunController
    estop: EmergencyStop
    choice: BenchChoice
    fits: FitControl
    log_dock: QDockWidget
    browser_dock: QDockWidget

    def menuBar(self) -> QMenuBar: ...
    def addAction(self, action: QAction) -> None: ...
    def close(self) -> bool: ...
    def start_run(self) -> None: ...
    def set_colours(self, value: str) -> None: ...
    def _ask_replay(self) -> None: ...
    def _ask_folder(self) -> None: ...
    def _ask_screenshot(self) -> None: ...


@dataclass
class MenuActions:
    """The items that depend on whether a run goes."""

    replay: QAction
    load: QAction
    folder: QAction

    def set_run_going(self, going: bool) -> None:
        for action in (self.replay, self.load, self.folder):
            action.setEnabled(not going)


def _add(parent: QObject, menu: QMenu, text: str, slot: Callable[..., object]) -> QAction:
    action = QAction(text, parent)
    action.triggered.connect(slot)
    menu.addAction(action)
    return action


def build_menus(win: MenuHost) -> MenuActions:
    """The menu bar of `win` (its actions belong to the bar, which lives as long as it)."""
    bar = win.menuBar()
    files = bar.addMenu("&File")
    replay = _add(bar, files, "&Replay a session…", win._ask_replay)
    replay.setShortcut(QKeySequence.StandardKey.Open)
    load = _add(bar, files, "&Load sessions into Fig. 3…", win.files.ask_load)
    _add(bar, files, "Export &points (CSV)…", lambda: win.files.ask_export(None, "points"))
    _add(bar, files, "Export the &fit (CSV)…", lambda: win.files.ask_export(None, "fit"))
    folder = _add(bar, files, "Recording &folder…", win._ask_folder)
    _add(bar, files, "Save a &screenshot…", win._ask_screenshot)
    _add(bar, files, "&Quit", win.close).setShortcut(QKeySequence.StandardKey.Quit)
    run = bar.addMenu("&Run")
    for text, key, slot in (
        ("&Start", START_KEY, win.start_run),
        ("&Pause / resume", PAUSE_KEY, win.runs.pause_or_resume),
        ("&Abort (ramp to 0 V)", ABORT_KEY, win.runs.abort),
    ):
        action = _add(bar, run, text, slot)
        action.setShortcut(QKeySequence(key))
        action.setShortcutContext(Qt.ShortcutContext.WindowShortcut)
        win.addAction(action)
    _add(bar, run, "&Emergency stop (Esc, F12)", win.estop.press)
    model = bar.addMenu("&Model")
    _add(bar, model, "Film &relaxed (start the creep history again)", win.choice.film_relaxed)
    _add(bar, model, "&Fit the film (the chosen sessions)", lambda: win.fits.start())
    _add(bar, model, "&Save the fitted film (FITTED.toml)…", win.fits.ask_save)
    _add(bar, model, "&Use the fitted film for the next run", lambda: win.fits.use())
    view = bar.addMenu("&View")
    view.addAction(win.log_dock.toggleViewAction())
    view.addAction(win.browser_dock.toggleViewAction())
    colours = view.addMenu("Plot &colours (from the next start)")
    for text, value in (("follow the desktop", "auto"), ("light", "light"), ("dark", "dark")):
        _add(bar, colours, text, lambda _=False, v=value: win.set_colours(v))
    return MenuActions(replay, load, folder)
