"""The window's menus: File, Run, Model, View (each item calls the window's part for it).

Replay, Load and the recording folder are not offered while a run goes (their dialogs
would sit over a running bench); `MenuActions.set_run_going` greys them.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

from PySide6.QtCore import Qt
from PySide6.QtGui import QAction, QKeySequence
from PySide6.QtWidgets import QMenu

from .controls import ABORT_KEY, PAUSE_KEY, START_KEY

if TYPE_CHECKING:
    from .main_window import MainWindow


@dataclass
class MenuActions:
    """The items that depend on whether a run goes."""

    replay: QAction
    load: QAction
    folder: QAction

    def set_run_going(self, going: bool) -> None:
        for action in (self.replay, self.load, self.folder):
            action.setEnabled(not going)


def _add(win: MainWindow, menu: QMenu, text: str, slot: Callable[..., object]) -> QAction:
    action = QAction(text, win)
    action.triggered.connect(slot)
    menu.addAction(action)
    return action


def build_menus(win: MainWindow) -> MenuActions:
    """The menu bar of `win`."""
    bar = win.menuBar()
    files = bar.addMenu("&File")
    replay = _add(win, files, "&Replay a session…", win._ask_replay)
    replay.setShortcut(QKeySequence.StandardKey.Open)
    load = _add(win, files, "&Load sessions into Fig. 3…", win.files.ask_load)
    _add(win, files, "Export &points (CSV)…", lambda: win.files.ask_export(None, "points"))
    _add(win, files, "Export the &fit (CSV)…", lambda: win.files.ask_export(None, "fit"))
    folder = _add(win, files, "Recording &folder…", win._ask_folder)
    _add(win, files, "Save a &screenshot…", win._ask_screenshot)
    _add(win, files, "&Quit", win.close).setShortcut(QKeySequence.StandardKey.Quit)
    run = bar.addMenu("&Run")
    for text, key, slot in (
        ("&Start", START_KEY, win.start_run),
        ("&Pause / resume", PAUSE_KEY, win.runs.pause_or_resume),
        ("&Abort (ramp to 0 V)", ABORT_KEY, win.runs.abort),
    ):
        action = _add(win, run, text, slot)
        action.setShortcut(QKeySequence(key))
        action.setShortcutContext(Qt.ShortcutContext.WindowShortcut)
        win.addAction(action)
    _add(win, run, "&Emergency stop (Esc, F12)", win.estop.press)
    model = bar.addMenu("&Model")
    _add(win, model, "Film &relaxed (start the creep history again)", win.choice.film_relaxed)
    view = bar.addMenu("&View")
    view.addAction(win.log_dock.toggleViewAction())
    view.addAction(win.browser_dock.toggleViewAction())
    colours = view.addMenu("Plot &colours (from the next start)")
    for text, value in (("follow the desktop", "auto"), ("light", "light"), ("dark", "dark")):
        _add(win, colours, text, lambda _=False, v=value: win.set_colours(v))
    return MenuActions(replay, load, folder)
