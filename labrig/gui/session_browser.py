"""The session browser: the recording folder's sessions, with an overlay of earlier sweeps.

One row per session file (newest first): its time, drive, points, fitted resonance and how
it ended. Ticking "overlay" draws that sweep's points in the sweep view beside the present
one; the buttons replay the selected session, add its resonance to Fig. 3, or export its
points. Only the small parts of each file are read (`labrig.session.summary`), so a folder
of many long sessions lists quickly.

Memory follows what is shown, not how long the program has run: the table is a model over
one small `SessionRow` per file (no Qt item per cell: a `QTableWidget` of 300 rows cost
about 50 kB of resident memory per row in the window), and the points of a session are
read again only when its overlay is ticked, and kept only while it stays ticked.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from PySide6.QtCore import QAbstractTableModel, QItemSelectionModel, QModelIndex, Qt, Signal
from PySide6.QtWidgets import (
    QAbstractItemView,
    QHBoxLayout,
    QHeaderView,
    QLabel,
    QPushButton,
    QTableView,
    QVBoxLayout,
    QWidget,
)

from labrig.session.records import Point
from labrig.session.store import SessionFileError
from labrig.session.summary import SessionSummary, read_summary

COLUMNS = ("overlay", "file", "created", "DC (V)", "AC (V)", "points", "f_r (Hz)", "ended")
#: The newest this many sessions are listed.
MAX_ROWS = 300


@dataclass(frozen=True)
class SessionRow:
    """What the browser lists of one session file: its table cells, not its points."""

    path: Path
    created: str
    dc_V: float | None
    ac_V: float | None
    points: int
    resonance_Hz: float | None
    ended: str

    @classmethod
    def of(cls, s: SessionSummary) -> SessionRow:
        ended = s.exit_status if s.complete else "incomplete"
        return cls(
            s.path,
            s.created.replace("T", " ")[:19],
            s.dc_V,
            s.ac_V,
            len(s.points),
            s.resonance_Hz,
            ended + (f" ({s.reason})" if s.reason else ""),
        )

    def cells(self) -> tuple[str, ...]:
        f_r = self.resonance_Hz
        return (
            "",
            self.path.name,
            self.created,
            _num(self.dc_V),
            _num(self.ac_V),
            str(self.points),
            f"{f_r:.3f}" if f_r is not None else "–",
            self.ended,
        )


class SessionTable(QAbstractTableModel):
    """The rows, and which of them are ticked for an overlay."""

    ticks_changed = Signal()

    def __init__(self, parent=None) -> None:
        super().__init__(parent)
        self.rows: list[SessionRow] = []
        self.ticked: set[Path] = set()

    def set_rows(self, rows: list[SessionRow]) -> None:
        """Show these rows; ticks of files no longer listed are dropped."""
        self.beginResetModel()
        self.rows = rows
        self.ticked &= {r.path for r in rows}
        self.endResetModel()

    def set_ticked(self, path: Path, on: bool) -> None:
        for row, r in enumerate(self.rows):
            if r.path == path and (path in self.ticked) != on:
                (self.ticked.add if on else self.ticked.discard)(path)
                index = self.index(row, 0)
                self.dataChanged.emit(index, index, [Qt.ItemDataRole.CheckStateRole])
                self.ticks_changed.emit()

    # -- QAbstractTableModel ----------------------------------------------------------------
    def rowCount(self, parent: QModelIndex = QModelIndex()) -> int:  # noqa: B008
        return 0 if parent.isValid() else len(self.rows)

    def columnCount(self, parent: QModelIndex = QModelIndex()) -> int:  # noqa: B008
        return 0 if parent.isValid() else len(COLUMNS)

    def headerData(self, section, orientation, role=Qt.ItemDataRole.DisplayRole):
        if orientation == Qt.Orientation.Horizontal and role == Qt.ItemDataRole.DisplayRole:
            return COLUMNS[section]
        return None

    def flags(self, index: QModelIndex) -> Qt.ItemFlag:
        base = Qt.ItemFlag.ItemIsEnabled | Qt.ItemFlag.ItemIsSelectable
        return base | Qt.ItemFlag.ItemIsUserCheckable if index.column() == 0 else base

    def data(self, index: QModelIndex, role=Qt.ItemDataRole.DisplayRole):
        if not index.isValid():
            return None
        r = self.rows[index.row()]
        col = index.column()
        if role == Qt.ItemDataRole.CheckStateRole and col == 0:
            return Qt.CheckState.Checked if r.path in self.ticked else Qt.CheckState.Unchecked
        if role == Qt.ItemDataRole.DisplayRole and col > 0:
            return r.cells()[col]
        if role == Qt.ItemDataRole.ToolTipRole and col > 0:
            return str(r.path) if col == 1 else r.cells()[col]
        return None

    def setData(self, index: QModelIndex, value, role=Qt.ItemDataRole.EditRole) -> bool:
        if not index.isValid() or index.column() != 0 or role != Qt.ItemDataRole.CheckStateRole:
            return False
        on = Qt.CheckState(value) == Qt.CheckState.Checked
        self.set_ticked(self.rows[index.row()].path, on)
        return True


class SessionBrowser(QWidget):
    """Lists a folder's sessions; emits what the user asks for."""

    overlays_changed = Signal()
    replay_requested = Signal(Path)
    fig3_requested = Signal(Path)
    export_requested = Signal(Path)
    fit_requested = Signal(list)  # the selected sessions' paths

    def __init__(self, parent=None) -> None:
        super().__init__(parent)
        self.folder: Path | None = None
        self.skipped: list[str] = []
        self._cache: dict[Path, tuple[float, SessionRow | str]] = {}
        self._points: dict[Path, list[Point]] = {}  # of the ticked sessions only
        self.model = SessionTable(self)
        self.model.ticks_changed.connect(self.overlays_changed)
        self.folder_label = QLabel("–")
        self.folder_label.setWordWrap(True)
        self.table = QTableView()
        self.table.setModel(self.model)
        self.table.setSelectionBehavior(QAbstractItemView.SelectionBehavior.SelectRows)
        self.table.setSelectionMode(QAbstractItemView.SelectionMode.ExtendedSelection)
        self.table.setEditTriggers(QAbstractItemView.EditTrigger.NoEditTriggers)
        self.table.verticalHeader().setVisible(False)
        header = self.table.horizontalHeader()
        header.setSectionResizeMode(QHeaderView.ResizeMode.ResizeToContents)
        header.setStretchLastSection(True)
        self.refresh_button = QPushButton("Refresh")
        self.replay_button = QPushButton("Replay")
        self.fig3_button = QPushButton("Add to Fig. 3")
        self.export_button = QPushButton("Export points…")
        self.fit_button = QPushButton("Fit the film")
        self.fit_button.setToolTip(
            "fit the film to the selected sessions (Ctrl- or Shift-click: more than one)"
        )
        self.fit_button.clicked.connect(
            lambda: self.selected_paths() and self.fit_requested.emit(self.selected_paths())
        )
        self.refresh_button.clicked.connect(self.refresh)
        self.replay_button.clicked.connect(lambda: self._emit(self.replay_requested))
        self.fig3_button.clicked.connect(lambda: self._emit(self.fig3_requested))
        self.export_button.clicked.connect(lambda: self._emit(self.export_requested))
        buttons = QHBoxLayout()
        for b in (self.refresh_button, self.replay_button, self.fig3_button, self.export_button,
                  self.fit_button):
            buttons.addWidget(b)
        buttons.addStretch(1)
        layout = QVBoxLayout(self)
        layout.setContentsMargins(4, 4, 4, 4)
        layout.addWidget(self.folder_label)
        layout.addWidget(self.table, 1)
        layout.addLayout(buttons)

    @property
    def rows(self) -> list[SessionRow]:
        return self.model.rows

    def set_folder(self, folder: Path) -> None:
        self.folder = Path(folder)
        self.refresh()

    def refresh(self) -> None:
        """Read the folder again (keeping the ticks and the selection that are still there)."""
        rows: list[SessionRow] = []
        self.skipped = []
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
                    cached = (mtime, SessionRow.of(read_summary(path)))
                except SessionFileError as exc:
                    cached = (mtime, str(exc))
                self._cache[path] = cached
                self._points.pop(path, None)  # a changed file's points are read again
            if isinstance(cached[1], str):
                self.skipped.append(cached[1])
            else:
                rows.append(cached[1])
        shown = f"{folder}" if folder is not None else "–"
        note = f" ({len(self.skipped)} unreadable file(s) left out)" if self.skipped else ""
        self.folder_label.setText(f"recordings in {shown}: {len(rows)}{note}")
        if rows != self.model.rows:
            selected = self.selected()
            self.model.set_rows(rows)
            if selected is not None:
                self._select(selected)
        self.overlays_changed.emit()

    def set_overlay(self, path: Path, on: bool) -> None:
        """Tick or untick a session's overlay (as a click on its box does)."""
        self.model.set_ticked(Path(path), on)

    def overlay_paths(self) -> list[Path]:
        return [r.path for r in self.model.rows if r.path in self.model.ticked]

    def overlays(self) -> dict[str, list[Point]]:
        """name → points of every ticked session (read from its file when first ticked)."""
        wanted = self.overlay_paths()
        for path in self._points.keys() - set(wanted):
            del self._points[path]
        out: dict[str, list[Point]] = {}
        for path in wanted:
            if path not in self._points:
                try:
                    self._points[path] = read_summary(path).points
                except SessionFileError as exc:
                    self.skipped.append(str(exc))
                    continue
            out[path.name] = self._points[path]
        return out

    def selected(self) -> Path | None:
        """The selected session (the first, when several are)."""
        paths = self.selected_paths()
        return paths[0] if paths else None

    def selected_paths(self) -> list[Path]:
        """Every selected session, in the table's order."""
        rows = sorted(i.row() for i in self.table.selectionModel().selectedRows())
        return [self.model.rows[r].path for r in rows]

    def select(self, paths: list[Path]) -> None:
        """Select these sessions (as Ctrl-clicks on their rows do)."""
        self.table.clearSelection()
        flags = QItemSelectionModel.SelectionFlag.Select | QItemSelectionModel.SelectionFlag.Rows
        for row, r in enumerate(self.model.rows):
            if r.path in paths:
                self.table.selectionModel().select(self.model.index(row, 0), flags)

    def _select(self, path: Path) -> None:
        for row, r in enumerate(self.model.rows):
            if r.path == path:
                flags = (
                    QItemSelectionModel.SelectionFlag.ClearAndSelect
                    | QItemSelectionModel.SelectionFlag.Rows
                )
                self.table.selectionModel().select(self.model.index(row, 0), flags)
                return

    def _emit(self, signal: Signal) -> None:  # type: ignore[type-arg]
        path = self.selected()
        if path is not None:
            signal.emit(path)


def _num(value: float | None) -> str:
    return "–" if value is None else f"{value:g}"
