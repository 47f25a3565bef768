"""Fig. 3's run labels: one item draws them all, beside their points, in their colours."""

from __future__ import annotations

import numpy as np
import pyqtgraph as pg
from PySide6.QtCore import QPointF
from PySide6.QtGui import QImage

from labrig.gui.app import application
from labrig.gui.point_labels import PointLabels


def _pixels(widget: pg.PlotWidget) -> np.ndarray:
    image = widget.grab().toImage().convertToFormat(QImage.Format.Format_RGB32)
    raw = np.frombuffer(image.constBits(), np.uint8).reshape(image.height(), image.width(), 4)
    return raw[..., :3][..., ::-1].astype(int)  # BGRA in memory → RGB


def test_each_label_is_painted_to_the_right_of_its_point_in_its_colour() -> None:
    """The oracle is the rendered picture: red text pixels right of the red label's point,
    none left of it; clearing the labels leaves no red anywhere."""
    app = application()
    widget = pg.PlotWidget(background="w")
    widget.resize(400, 300)
    widget.show()
    widget.setXRange(0, 10, padding=0)
    widget.setYRange(0, 10, padding=0)
    labels = PointLabels()
    widget.addItem(labels, ignoreBounds=True)
    labels.add(3.0, 5.0, "#1", "#ff0000")
    labels.add(7.0, 2.0, "#2", "#0000ff")
    for _ in range(5):
        app.processEvents()
    assert labels.texts == ["#1", "#2"]
    view = widget.getViewBox()
    at = widget.mapFromScene(view.mapViewToScene(QPointF(3.0, 5.0)))
    rgb = _pixels(widget)
    red = (rgb[..., 0] > 180) & (rgb[..., 1] < 90) & (rgb[..., 2] < 90)
    rows = slice(max(at.y() - 12, 0), at.y() + 12)
    assert red[rows, at.x() + 2 : at.x() + 40].sum() > 10  # the text, just right of the point
    assert red[:, : at.x()].sum() == 0
    blue = (rgb[..., 2] > 180) & (rgb[..., 0] < 90) & (rgb[..., 1] < 90)
    assert blue.sum() > 10
    labels.clear()
    for _ in range(5):
        app.processEvents()
    rgb = _pixels(widget)
    assert not ((rgb[..., 0] > 180) & (rgb[..., 1] < 90) & (rgb[..., 2] < 90)).any()
