"""The session browser: the recording folder's sessions, with an overlay of earlier sweeps.

One row per session file (newest first): its time, drive, points, fitted resonance and how
it ended. Ticking "overlay" draws that sweep's points in the sweep view beside the present
one; the buttons replay the selected session, add its resonance to Fig. 3, or export its
points. Only the small parts of each file are read (`labrig.session.summary`), so a folder
of many long sessions lists quickly.
"""

from __future__ import annotations

from pathlib import Path

from PySide6.QtCore import Qt, Signal
from PySide6.QtWidgets import (
    QAbstractItemView,
    QHBoxLayout,
    QHeaderView,
    QLabel,
    QPushButton,
    QTableWidget,
    QTableWidgetItem,
    QVBoxLayout,
    QWidget,
)

from labrig.session.records import Point
from labrig.session.store import SessionFileError
from labrig.session.summary import SessionSummary, read_summary

COLUMNS = ("overlay", "file", "created", "DC (V)", "AC (V)", "points", "f_r (Hz)", "ended")
#: The newest this many sessions are listed.
MAX_ROWS = 300


class SessionBrowser(QWidget):
    """Lists a folder's sessions; emits what the user asks for."""

    overlays_changed = Signal()
    replay_requested = Signal(Path)
    fig3_requested = Signal(Path)
    export_requested = Signal(Path)

    def __init__(self, parent=None) -> None:
        super().__init__(parent)
        self.folder: Path | None = None
        self.summaries: list[SessionSummary] = []
        self.skipped: list[str] = []
        self._cache: dict[Path, tuple[float, SessionSummary | str]] = {}
        self.folder_label = QLabel("–")
        self.folder_label.setWordWrap(True)
        self.table = QTableWidget(0, len(COLUMNS))
        self.table.setHorizontalHeaderLabels(COLUMNS)
        self.table.setSelectionBehavior(QAbstractItemView.SelectionBehavior.SelectRows)
        self.table.setSelectionMode(QAbstractItemView.SelectionMode.SingleSelection)
        self.table.setEditTriggers(QAbstractItemView.EditTrigger.NoEditTriggers)
        self.table.verticalHeader().setVisible(False)
        header = self.table.horizontalHeader()
        header.setSectionResizeMode(QHeaderView.ResizeMode.ResizeToContents)
        header.setStretchLastSection(True)
        self.table.itemChanged.connect(self._item_changed)
        self.refresh_button = QPushButton("Refresh")
        self.replay_button = QPushButton("Replay")
        self.fig3_button = QPushButton("Add to Fig. 3")
        self.export_button = QPushButton("Export points…")
        self.refresh_button.clicked.connect(self.refresh)
        self.replay_button.clicked.connect(lambda: self._emit(self.replay_requested))
        self.fig3_button.clicked.connect(lambda: self._emit(self.fig3_requested))
        self.export_button.clicked.connect(lambda: self._emit(self.export_requested))
        buttons = QHBoxLayout()
        for b in (self.refresh_button, self.replay_button, self.fig3_button, self.export_button):
            buttons.addWidget(b)
        buttons.addStretch(1)
        layout = QVBoxLayout(self)
        layout.setContentsMargins(4, 4, 4, 4)
        layout.addWidget(self.folder_label)
        layout.addWidget(self.table, 1)
        layout.addLayout(buttons)

    def set_folder(self, folder: Path) -> None:
        self.folder = Path(folder)
        self.refresh()

    def refresh(self) -> None:
        """Read the folder again (keeping the ticked overlays that are still there)."""
        ticked = set(self.overlay_paths())
        self.summaries, self.skipped = [], []
        folder = self.folder
        files: list[Path] = []
        if folder is not None and folder.is_dir():
            files = sorted(folder.glob("*.h5"), key=lambda p: p.stat().st_mtime, reverse=True)
        shown_files = files[:MAX_ROWS]
        for gone in self._cache.keys() - set(shown_files):  # memory stays with the rows
            del self._cache[gone]
        for path in shown_files:
            mtime = path.stat().st_mtime
            cached = self._cache.get(path)
            if cached is None or cached[0] != mtime:  # read only what is new or changed
                try:
                    cached = (mtime, read_summary(path))
                except SessionFileError as exc:
                    cached = (mtime, str(exc))
                self._cache[path] = cached
            if isinstance(cached[1], str):
                self.skipped.append(cached[1])
            else:
                self.summaries.append(cached[1])
        shown = f"{folder}" if folder is not None else "–"
        note = f" ({len(self.skipped)} unreadable file(s) left out)" if self.skipped else ""
        self.folder_label.setText(f"recordings in {shown}: {len(self.summaries)}{note}")
        self.table.blockSignals(True)
        self.table.setRowCount(len(self.summaries))
        for row, s in enumerate(self.summaries):
            tick = QTableWidgetItem()
            tick.setFlags(Qt.ItemFlag.ItemIsUserCheckable | Qt.ItemFlag.ItemIsEnabled)
            tick.setCheckState(
                Qt.CheckState.Checked if s.path in ticked else Qt.CheckState.Unchecked
            )
            self.table.setItem(row, 0, tick)
            f_r = s.resonance_Hz
            ended = s.exit_status if s.complete else "incomplete"
            for col, text in enumerate(
                (
                    s.path.name,
                    s.created.replace("T", " ")[:19],
                    _num(s.dc_V),
                    _num(s.ac_V),
                    str(len(s.points)),
                    f"{f_r:.3f}" if f_r is not None else "–",
                    ended + (f" ({s.reason})" if s.reason else ""),
                ),
                start=1,
            ):
                item = QTableWidgetItem(text)
                item.setToolTip(str(s.path) if col == 1 else text)
                self.table.setItem(row, col, item)
        self.table.blockSignals(False)
        self.overlays_changed.emit()

    def _item_changed(self, item: QTableWidgetItem) -> None:
        if item.column() == 0:
            self.overlays_changed.emit()

    def set_overlay(self, path: Path, on: bool) -> None:
        """Tick or untick a session's overlay (as a click on its box does)."""
        for row, s in enumerate(self.summaries):
            if s.path == Path(path):
                self.table.item(row, 0).setCheckState(
                    Qt.CheckState.Checked if on else Qt.CheckState.Unchecked
                )

    def overlay_paths(self) -> list[Path]:
        out = []
        for row, s in enumerate(self.summaries):
            item = self.table.item(row, 0)
            if item is not None and item.checkState() == Qt.CheckState.Checked:
                out.append(s.path)
        return out

    def overlays(self) -> dict[str, list[Point]]:
        """name → points of every ticked session."""
        wanted = set(self.overlay_paths())
        return {s.path.name: s.points for s in self.summaries if s.path in wanted}

    def selected(self) -> Path | None:
        rows = self.table.selectionModel().selectedRows()
        if not rows:
            return None
        return self.summaries[rows[0].row()].path

    def _emit(self, signal: Signal) -> None:  # type: ignore[type-arg]
        path = self.selected()
        if path is not None:
            signal.emit(path)


def _num(value: float | None) -> str:
    return "–" if value is None else f"{value:g}"
