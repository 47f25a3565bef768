"""What the window keeps between starts (QSettings, organisation `labrig`, application
`labrig-gui`): geometry, docks and splitters, the settings of both tabs, the spectrum's
axes, the stiffness convention shown, the recording folder and the sessions loaded into
Fig. 3. A screenshot or script run starts from the defaults and keeps nothing (its
settings file is a temporary one).
"""

from __future__ import annotations

from pathlib import Path
from typing import Protocol

from PySide6.QtCore import QByteArray, QSettings

from .controls import ControlPanel
from .drift_view import DriftView
from .session_browser import SessionBrowser
from .session_files import SessionFiles
from .window_layout import WindowLayout
from .worker import LiveRunner


class SettingsHost(Protocol):
    """What is kept of the window (the main window is one): its settings store, geometry
    and the parts whose state outlives a start. A protocol, so this module does not import
    the window."""

    store: QSettings
    views: WindowLayout
    controls: ControlPanel
    drift: DriftView
    live: LiveRunner | None
    browser: SessionBrowser
    files: SessionFiles

    def restoreGeometry(self, geometry: QByteArray) -> bool: ...
    def saveGeometry(self) -> QByteArray: ...
    def restoreState(self, state: QByteArray) -> bool: ...
    def saveState(self) -> QByteArray: ...
    def resize(self, width: int, height: int) -> None: ...

#: The window's size when nothing was kept (it fits a 1920 × 1080 screen).
DEFAULT_SIZE = (1600, 1000)


def as_bool(value: object) -> bool:
    """A QSettings value as a bool (an INI file gives strings back)."""
    if isinstance(value, str):
        return value.lower() in ("1", "true", "yes")
    return bool(value)


def restore_settings(win: SettingsHost, recordings_from_command_line: bool) -> None:
    s = win.store
    geometry = s.value("window/geometry")
    if isinstance(geometry, QByteArray):
        win.restoreGeometry(geometry)
    else:
        win.resize(*DEFAULT_SIZE)
    state = s.value("window/state")
    if isinstance(state, QByteArray):
        win.restoreState(state)
    win.views.restore(s)
    win.controls.restore(s)
    win.views.spectrum.set_log(
        as_bool(s.value("spectrum/log_x", False)), as_bool(s.value("spectrum/log_y", True))
    )
    win.drift.set_paper_k(as_bool(s.value("view/paper_k", False)))
    if win.live is not None:
        folder = s.value("recordings/folder")
        if folder and not recordings_from_command_line and Path(str(folder)).is_dir():
            win.live.recordings_dir = Path(str(folder))
        win.browser.set_folder(win.live.recordings_dir)
    for path in s.value("drift/loaded", []) or []:
        if Path(str(path)).is_file():
            win.files.load_session_point(Path(str(path)), quiet=True)


def save_settings(win: SettingsHost) -> None:
    s = win.store
    s.setValue("window/geometry", win.saveGeometry())
    s.setValue("window/state", win.saveState())
    win.views.save(s)
    if win.live is not None:  # a replay-only window shows the recording's settings
        win.controls.save(s)
        s.setValue("recordings/folder", str(win.live.recordings_dir))
    s.setValue("spectrum/log_x", win.views.spectrum.log_x)
    s.setValue("spectrum/log_y", win.views.spectrum.log_y)
    s.setValue("view/paper_k", win.drift.paper_k.isChecked())
    s.setValue("drift/loaded", sorted(win.files.loaded))
    s.sync()
