"""The window's session files: export, Fig. 3's loaded sessions, the recording folder, and
the file dialogs that ask for them.

Dialogs are Qt's own (`DontUseNativeDialog`): the emergency stop's application-wide key
filter sees their keys, which a native dialog would hide. None opens while a run goes.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path

from PySide6.QtWidgets import QFileDialog, QWidget

from labrig.models import ConfigError
from labrig.replay import recorded_sweep
from labrig.session.export import write_fit, write_points
from labrig.session.store import SessionFileError, open_session
from labrig.session.summary import read_summary

from .drift_view import DriftView, Measured
from .messages import Messages
from .session_browser import SessionBrowser
from .worker import LiveRunner

_OWN_DIALOG = QFileDialog.Option.DontUseNativeDialog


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


class SessionFiles:
    """Export, load into Fig. 3, the recording folder; the dialogs for them."""

    def __init__(
        self,
        parent: QWidget,
        live: LiveRunner | None,
        messages: Messages,
        drift: DriftView,
        browser: SessionBrowser,
        replayed: Callable[[], Path | None],
    ) -> None:
        self.parent = parent
        self.live = live
        self.messages = messages
        self.drift = drift
        self.browser = browser
        self._replayed = replayed  # the replayed session's file, if one is shown
        self.loaded: set[str] = set()  # sessions added to Fig. 3 (resolved paths)
        browser.fig3_requested.connect(lambda p: self.load_session_point(p))
        browser.export_requested.connect(lambda p: self.ask_export(p, "points"))

    def folder(self) -> str:
        """Where the dialogs open: the recording folder."""
        folder = self.live.recordings_dir if self.live else Path.cwd()
        return str(folder if folder.is_dir() else Path.cwd())

    def refused_during_a_run(self, what: str) -> bool:
        if self.live is not None and self.live.busy:
            self.messages.show_error(f"{what}: not while a run is going (stop it first)")
            return True
        return False

    def ask_open(self, title: str) -> Path | None:
        """One session file, asked for (None: cancelled, or refused during a run)."""
        if self.refused_during_a_run(title[0].lower() + title[1:]):
            return None
        path, _ = QFileDialog.getOpenFileName(
            self.parent, title, self.folder(), "labrig sessions (*.h5)", options=_OWN_DIALOG
        )
        return Path(path) if path else None

    def ask_load(self) -> None:
        if self.refused_during_a_run("loading sessions"):
            return
        paths, _ = QFileDialog.getOpenFileNames(
            self.parent,
            "Load sessions into Fig. 3",
            self.folder(),
            "labrig sessions (*.h5)",
            options=_OWN_DIALOG,
        )
        for p in paths:
            self.load_session_point(Path(p))

    def ask_folder(self) -> Path | None:
        """The recording folder, asked for (the caller sets it)."""
        if self.live is None or self.refused_during_a_run("the recording folder"):
            return None
        folder = QFileDialog.getExistingDirectory(
            self.parent,
            "Recording folder",
            self.folder(),
            _OWN_DIALOG | QFileDialog.Option.ShowDirsOnly,
        )
        return Path(folder) if folder else None

    def set_recording_folder(self, folder: Path) -> None:
        assert self.live is not None
        self.live.recordings_dir = folder
        self.browser.set_folder(folder)
        self.messages.note(f"recording folder: {folder}")

    def export_source(self) -> Path | None:
        """The session the window shows: the replayed one, else the last finished run's."""
        replayed = self._replayed()
        if replayed is not None:
            return replayed
        if self.live is not None and self.live.path is not None and not self.live.busy:
            return self.live.path
        return None

    def ask_export(self, path: Path | None, kind: str) -> None:
        source = path or self.export_source()
        if source is None:
            self.messages.show_error("nothing to export yet: run or replay a sweep first")
            return
        default = str(Path(self.folder()) / f"{source.stem}-{kind}.csv")
        target, _ = QFileDialog.getSaveFileName(
            self.parent, f"Export the {kind} of {source.name}", default, "CSV (*.csv)",
            options=_OWN_DIALOG,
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
            self.messages.show_error(f"cannot export {source.name}: {exc}")
            return None
        self.messages.note(f"exported the {kind} of {source.name} to {out}")
        return out

    def load_session_point(self, path: Path, quiet: bool = False) -> Measured | None:
        """Add a recorded session's measured resonance to the Fig. 3 view."""
        key = str(path.resolve())
        if key in self.loaded:
            return None
        try:
            m = session_measurement(path)
        except (SessionFileError, ConfigError, OSError) as exc:
            if not quiet:
                self.messages.show_error(f"cannot load {path.name}: {exc}")
            return None
        if m is None:
            if not quiet:
                self.messages.show_error(f"{path.name}: no fitted resonance in this session")
            return None
        self.loaded.add(key)
        self.drift.add(m)
        self.messages.note(f"Fig. 3: {path.name}: {m.resonance_Hz:.2f} Hz at {m.dc_V:g} V DC")
        return m

    def ask_screenshot(self) -> Path | None:
        path, _ = QFileDialog.getSaveFileName(
            self.parent,
            "Save a screenshot",
            str(Path(self.folder()) / "labrig.png"),
            "PNG (*.png)",
            options=_OWN_DIALOG,
        )
        return Path(path) if path else None
