"""The window fits its window from 1366 × 768 up: no label cut short, no two labels on
top of each other, no sideways scrolling in the controls, every plot's axis labels and
title inside their room and apart, every point of Fig. 3 and the sweep inside its axes.

The oracle is Qt's and pyqtgraph's own geometry: each QLabel's text against its font
metrics (or, when it wraps, its height for its width), each button's minimum size hint,
the scroll bars' visibility, each axis label's and title's bounding rectangle in the
scene, each data item's bounds against its view range."""

from __future__ import annotations

from itertools import combinations

import pyqtgraph as pg
import pytest
from PySide6.QtCore import QPoint, QRect
from PySide6.QtGui import QTextDocument
from PySide6.QtWidgets import (
    QAbstractButton,
    QAbstractItemView,
    QAbstractScrollArea,
    QLabel,
    QWidget,
)

from tests.gui.conftest import SHORT

SIZES = [(1366, 768), (1920, 1080)]


def _shown_rect(w: QWidget, top: QWidget) -> QRect:
    """The part of `w` that can be seen, in `top`'s coordinates (clipped by every parent,
    so a label scrolled out of its scroll area is not there)."""
    rect = QRect(w.mapTo(top, QPoint(0, 0)), w.size())
    parent = w.parentWidget()
    while parent is not None and parent is not top:
        rect = rect.intersected(QRect(parent.mapTo(top, QPoint(0, 0)), parent.size()))
        parent = parent.parentWidget()
    return rect


def _text_width(label: QLabel) -> float:
    text = label.text()
    if label.textFormat() == label.textFormat().RichText or "<" in text:
        doc = QTextDocument()
        doc.setDefaultFont(label.font())
        doc.setDocumentMargin(0)
        doc.setHtml(text)
        return doc.idealWidth()
    metrics = label.fontMetrics()
    return max(metrics.horizontalAdvance(line) for line in text.splitlines() or [""])


def widget_problems(window: QWidget) -> list[str]:
    out = []
    labels = [
        w for w in window.findChildren(QLabel)
        if w.isVisible() and w.text().strip() and not _shown_rect(w, window).isEmpty()
    ]
    for label in labels:
        room = label.contentsRect()
        name = repr(label.text()[:50])
        if label.wordWrap():
            need = label.heightForWidth(room.width())
            if need > room.height() + 2:
                out.append(f"label {name}: needs {need} px of height, has {room.height()}")
        elif _text_width(label) > room.width() + 2:
            out.append(f"label {name}: needs {_text_width(label):.0f} px, has {room.width()}")
    for a, b in combinations(labels, 2):
        if a.isAncestorOf(b) or b.isAncestorOf(a):
            continue
        if _shown_rect(a, window).intersects(_shown_rect(b, window)):
            out.append(f"labels {a.text()[:30]!r} and {b.text()[:30]!r} overlap")
    for button in window.findChildren(QAbstractButton):
        if button.isVisible() and button.text() and not _shown_rect(button, window).isEmpty():
            need = button.minimumSizeHint().width()
            if button.width() < need - 2:
                out.append(f"button {button.text()!r}: needs {need} px, has {button.width()}")
    for area in window.findChildren(QAbstractScrollArea):
        if isinstance(area, QAbstractItemView | pg.GraphicsView) or not area.isVisible():
            continue
        if area.horizontalScrollBar().isVisible():
            out.append(f"{type(area).__name__} scrolls sideways")
        inner = getattr(area, "widget", lambda: None)()
        if inner is not None and inner.width() > area.viewport().width() + 1:
            out.append(f"{type(area).__name__}: its contents are wider than its view")
    return out


def _scene_rect(item) -> pg.QtCore.QRectF:
    return item.mapRectToScene(item.boundingRect())


def plot_problems(window: QWidget) -> list[str]:
    out = []
    for canvas in window.findChildren(pg.GraphicsLayoutWidget):
        if not canvas.isVisible():
            continue
        texts = []
        for plot in canvas.ci.items:
            if not isinstance(plot, pg.PlotItem):
                continue
            title = plot.titleLabel
            if title.isVisible() and title.text:
                need = title.item.boundingRect().width()
                if need > title.boundingRect().width() + 2 or need > plot.width() + 2:
                    out.append(f"title {title.text[:40]!r} is cut ({need:.0f} px)")
                texts.append((title.text, _scene_rect(title.item)))
            for side in ("left", "bottom", "right"):
                axis = plot.getAxis(side)
                if not (axis.isVisible() and axis.label.isVisible() and axis.labelText):
                    continue
                label = _scene_rect(axis.label)
                room = axis.geometry()  # the axis's own extent (its bounding rect has the grid)
                along = label.height() if side != "bottom" else label.width()
                length = room.height() if side != "bottom" else room.width()
                if along > length + 2:
                    out.append(
                        f"axis label {axis.labelText!r} ({along:.0f} px) is longer than its "
                        f"axis ({length:.0f} px)"
                    )
                texts.append((axis.labelText, label))
            vb = plot.getViewBox()
            (x0, x1), (y0, y1) = vb.viewRange()
            for item in plot.listDataItems():
                if not item.isVisible():
                    continue
                for axis_i, (lo, hi) in ((0, (x0, x1)), (1, (y0, y1))):
                    if not vb.state["autoRange"][axis_i]:
                        continue  # a range the view sets on purpose (a time window, …)
                    bounds = item.dataBounds(axis_i)
                    if bounds is None or bounds[0] is None:
                        continue
                    if bounds[0] < lo - 1e-9 * abs(lo) or bounds[1] > hi + 1e-9 * abs(hi):
                        out.append(f"data of {item.name() or item} fall off its axes")
        for (ta, ra), (tb, rb) in combinations(texts, 2):
            if ra.intersects(rb):
                out.append(f"plot labels {ta[:30]!r} and {tb[:30]!r} overlap")
    return out


def _fits(qtbot, window, size: tuple[int, int]) -> list[str]:
    qtbot.wait(150)  # the layouts settle
    window.tick()
    qtbot.wait(50)
    grown = [] if (window.width(), window.height()) == size else [
        f"the window grew to {window.width()} × {window.height()} (its parts need more)"
    ]
    return grown + widget_problems(window) + plot_problems(window)


@pytest.mark.parametrize(("width", "height"), SIZES)
def test_the_window_fits_from_1366_by_768_up(qtbot, make_window, width, height) -> None:
    window = make_window(speed=None)
    window.resize(width, height)
    window.controls.set_settings(SHORT)
    assert _fits(qtbot, window, (width, height)) == [], "before any run"
    window.start_sweep()
    qtbot.waitUntil(lambda: not window.live.busy, timeout=180_000)
    assert _fits(qtbot, window, (width, height)) == [], "after a sweep"
    window.controls.modes.setCurrentIndex(1)  # the Track tab and its views
    assert _fits(qtbot, window, (width, height)) == [], "the Track tab"
    window.controls.modes.setCurrentIndex(0)
    sizes = window.views.main_split.sizes()
    window.emergency_stop()  # the latch shows in the top bar's reserved room
    assert window.latch.isVisible()
    assert _fits(qtbot, window, (width, height)) == [], "with the E-stop latch"
    assert window.views.main_split.sizes() == sizes  # the plots did not move


@pytest.mark.parametrize(("width", "height"), SIZES)
def test_the_window_fits_with_a_film_fit_shown(
    qtbot, make_window, hidden_fit, width, height
) -> None:
    """The Film fit box with a fit's summary, its band on Fig. 3 and the spectrum."""
    window = make_window(speed=None)
    window.resize(width, height)
    window.fits.show(hidden_fit)
    assert window.fit_panel.summary.isVisible()
    assert _fits(qtbot, window, (width, height)) == [], "with a film fit"
    window.controls.modes.setCurrentIndex(1)
    assert _fits(qtbot, window, (width, height)) == [], "with a film fit, the Track tab"
