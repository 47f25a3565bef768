"""Plot colours follow the desktop: the dark set on a dark palette, the light set otherwise."""

from __future__ import annotations

import pyqtgraph as pg
from PySide6.QtGui import QColor, QPalette

from labrig.gui.app import application
from labrig.gui.style import DARK, LIGHT, C, configure_pyqtgraph


def test_the_plot_colours_follow_a_dark_or_light_desktop() -> None:
    app = application()
    saved = app.palette()
    try:
        dark = QPalette(saved)
        dark.setColor(QPalette.ColorRole.Window, QColor("#202020"))
        app.setPalette(dark)
        assert configure_pyqtgraph() is True
        assert C.background == DARK.background and C.measured == DARK.measured
        assert pg.getConfigOption("background") == DARK.background
        light = QPalette(saved)
        light.setColor(QPalette.ColorRole.Window, QColor("#f0f0f0"))
        app.setPalette(light)
        assert configure_pyqtgraph() is False
        assert C.background == LIGHT.background
        assert configure_pyqtgraph(dark=True) is True  # the user's choice wins
    finally:
        app.setPalette(saved)
        configure_pyqtgraph(dark=False)


def test_redrawing_every_scatter_in_the_window_adds_no_symbol_atlas_entries(make_window) -> None:
    """pyqtgraph caches each rendered symbol under the identity of its pen and brush: a
    colour string makes a new pen per `setData`, and the cache grew by one entry per redraw
    (the GUI soak's memory slope). Redraw every symbol item of the real window 30 times with
    fresh data: each one's cache must stay at its size after the first draw."""
    from PySide6.QtWidgets import QGraphicsView

    window = make_window()
    items = [
        item
        for view in window.findChildren(QGraphicsView)
        for item in view.scene().items()
        if isinstance(item, pg.PlotDataItem) and item.opts.get("symbol") is not None
    ]
    assert len(items) >= 6  # the sweep, spectrum, Fig. 3 and track views' markers
    sizes = []
    for k in range(30):
        for item in items:
            item.setData([1.0 + k, 2.0 + k, 3.0], [1.0, 2.0 + k, 3.0])
        if k == 0:
            sizes = [len(item.scatter.fragmentAtlas) for item in items]
    assert [len(item.scatter.fragmentAtlas) for item in items] == sizes
