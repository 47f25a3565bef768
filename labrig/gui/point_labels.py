"""Text labels beside data points, all drawn by one graphics item.

Fig. 3 labels every run ("#12") beside its point. One `pg.TextItem` per label costs about
48 kB of resident memory each (a QGraphicsTextItem with its own text document), which over
an hour of back-to-back sweeps was the larger part of the window's memory growth. This
item keeps only (x, y, text, colour) per label and paints them all in one pass, in device
pixels so the text keeps its size and stays readable whatever the zoom.
"""

from __future__ import annotations

import pyqtgraph as pg
from PySide6.QtCore import QPointF, QRectF
from PySide6.QtGui import QColor, QFontMetricsF, QPainter


class PointLabels(pg.GraphicsObject):
    """Labels anchored at data coordinates, drawn to the right of their point."""

    def __init__(self, offset_px: float = 6.0) -> None:
        super().__init__()
        self.offset_px = offset_px
        self._labels: list[tuple[float, float, str, QColor]] = []
        self._colours: dict[str, QColor] = {}

    @property
    def texts(self) -> list[str]:
        return [t for _, _, t, _ in self._labels]

    def add(self, x: float, y: float, text: str, colour: str) -> None:
        qcolour = self._colours.setdefault(colour, QColor(colour))
        self._labels.append((float(x), float(y), text, qcolour))
        self.update()

    def clear(self) -> None:
        self._labels.clear()
        self.update()

    # -- QGraphicsItem --------------------------------------------------------------------
    def viewTransformChanged(self) -> None:
        self.prepareGeometryChange()  # the visible range is the bounding box

    def boundingRect(self) -> QRectF:
        view = self.getViewBox()
        if view is None or not self._labels:
            return QRectF()
        return view.viewRect()  # labels reach past their points by their text's width

    def paint(self, painter: QPainter, *args) -> None:
        widget = self.getViewWidget()
        if not self._labels or widget is None:
            return
        to_device = self.deviceTransform(widget.viewportTransform())
        painter.save()
        painter.resetTransform()
        metrics = QFontMetricsF(painter.font())
        rise = (metrics.ascent() - metrics.descent()) / 2.0
        for x, y, text, colour in self._labels:
            at = to_device.map(QPointF(x, y))
            painter.setPen(colour)
            painter.drawText(QPointF(at.x() + self.offset_px, at.y() + rise), text)
        painter.restore()
