"""The window's views and how they are arranged: spectrum and trace on top, the sweep or
track view beside Fig. 3 below, in splitters the user can drag (kept per mode).

Sweep mode shows the sweep view at the bottom left, Track mode the track view; Fig. 3
stays for both. Each mode keeps its own splitter sizes (tracking wants its plots larger),
saved and restored with the window's settings.
"""

from __future__ import annotations

import contextlib
from collections.abc import Sequence

from PySide6.QtCore import QByteArray, QSettings, Qt
from PySide6.QtWidgets import (
    QDockWidget,
    QFrame,
    QHBoxLayout,
    QMainWindow,
    QScrollArea,
    QSplitter,
    QStackedWidget,
    QVBoxLayout,
    QWidget,
)

from .drift_view import DriftView
from .spectrum_view import SpectrumView
from .sweep_view import SweepView
from .trace_view import TraceView
from .track_view import TrackView

#: The controls dock's width at least (px).
SIDE_MIN_PX = 360
#: The top bar's height at least (px): room for the E-stop latch's two lines and its button.
TOP_BAR_MIN_PX = 52
#: The splitters' sizes per mode before the user moves them: (main, bottom) as 4 numbers.
DEFAULT_SIZES = {"track": [410, 590, 720, 580]}


class WindowLayout:
    """The views in their splitters, and which mode's views are shown."""

    def __init__(self, sample_rate_Hz: float, drift: DriftView) -> None:
        self.trace = TraceView(sample_rate_Hz)
        self.spectrum = SpectrumView(sample_rate_Hz)
        self.sweep = SweepView()
        self.track_view = TrackView()
        self.drift = drift
        self.left_views = QStackedWidget()
        self.left_views.addWidget(self.sweep)
        self.left_views.addWidget(self.track_view)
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
            (self.main_split, [410, 590]),
        ):
            split.setSizes(sizes)
            split.setChildrenCollapsible(False)
        self.mode = "sweep"  # what the views show: "sweep" or "track"
        self._sizes: dict[str, list[int]] = {k: list(v) for k, v in DEFAULT_SIZES.items()}

    def central(
        self, top: Sequence[QWidget], latch: QWidget, banners: Sequence[QWidget]
    ) -> QWidget:
        """The window's middle: the top bar (its last widget, the status line, takes the
        room left; the E-stop latch shows in its place, in the bar's reserved height, so no
        plot moves when it appears), the banners under it, then the views."""
        bar = QWidget()
        row = QHBoxLayout(bar)
        row.setContentsMargins(0, 0, 0, 0)
        for widget in top[:-1]:
            row.addWidget(widget)
        row.addWidget(top[-1], 1)
        row.addWidget(latch, 1)
        bar.setFixedHeight(max(TOP_BAR_MIN_PX, *(w.sizeHint().height() for w in (*top, latch))))
        central = QWidget()
        vbox = QVBoxLayout(central)
        vbox.setContentsMargins(6, 4, 6, 4)
        vbox.addWidget(bar)
        for widget in banners:
            vbox.addWidget(widget)
        vbox.addWidget(self.main_split, 1)
        return central

    def splits(self) -> dict[str, QSplitter]:
        return {
            "main_split": self.main_split,
            "top_split": self.top_split,
            "bottom_split": self.bottom_split,
        }

    def show_mode(self, mode: str) -> None:
        """The sweep's or the tracking's views, with that mode's splitter sizes."""
        if mode != self.mode:
            self._sizes[self.mode] = self._mode_sizes()
            sizes = self._sizes.get(mode)
            if sizes and len(sizes) == 4 and min(sizes) > 0:
                self.main_split.setSizes(sizes[:2])
                self.bottom_split.setSizes(sizes[2:])
        self.mode = mode
        self.left_views.setCurrentWidget(self.track_view if mode == "track" else self.sweep)

    def _mode_sizes(self) -> list[int]:
        return [*self.main_split.sizes(), *self.bottom_split.sizes()]

    def restore(self, s: QSettings) -> None:
        for name, split in self.splits().items():
            value = s.value(f"window/{name}")
            if isinstance(value, QByteArray):
                split.restoreState(value)
        for mode in ("sweep", "track"):
            sizes = s.value(f"window/sizes_{mode}")
            if isinstance(sizes, list) and len(sizes) == 4:
                with contextlib.suppress(TypeError, ValueError):
                    self._sizes[mode] = [int(v) for v in sizes]

    def save(self, s: QSettings) -> None:
        for name, split in self.splits().items():
            s.setValue(f"window/{name}", split.saveState())
        self._sizes[self.mode] = self._mode_sizes()
        for mode, sizes in self._sizes.items():
            s.setValue(f"window/sizes_{mode}", sizes)


def side_panel(settings: Sequence[QWidget], fixed: Sequence[QWidget]) -> QWidget:
    """The controls dock's contents: the `settings` one under the other in a area that
    scrolls up and down only (it is as wide as their widest), then the `fixed` widgets
    (the run's buttons and status), always in view."""
    inner = QWidget()
    layout = QVBoxLayout(inner)
    layout.setContentsMargins(0, 0, 0, 0)
    for widget in settings:
        layout.addWidget(widget)
    layout.addStretch(1)
    scroll = QScrollArea()
    scroll.setWidget(inner)
    scroll.setWidgetResizable(True)
    scroll.setFrameShape(QFrame.Shape.NoFrame)
    scroll.setHorizontalScrollBarPolicy(Qt.ScrollBarPolicy.ScrollBarAlwaysOff)
    bar = scroll.verticalScrollBar().sizeHint().width()
    scroll.setMinimumWidth(max(SIDE_MIN_PX, inner.minimumSizeHint().width() + bar + 4))
    side = QWidget()
    outer = QVBoxLayout(side)
    outer.setContentsMargins(4, 0, 4, 4)
    outer.addWidget(scroll, 1)
    for widget in fixed:
        outer.addWidget(widget)
    return side


def dock(
    win: QMainWindow, title: str, name: str, widget: QWidget, left: bool = False
) -> QDockWidget:
    """`widget` in a dock of `win`: at the left (movable only), else at the bottom."""
    d = QDockWidget(title, win)
    d.setObjectName(name)
    d.setWidget(widget)
    area = Qt.DockWidgetArea
    win.addDockWidget(area.LeftDockWidgetArea if left else area.BottomDockWidgetArea, d)
    if left:
        d.setFeatures(QDockWidget.DockWidgetFeature.DockWidgetMovable)
    else:  # tabbed at the bottom: the tabs name them, a title bar would take their height
        d.setTitleBarWidget(QWidget())
    return d
