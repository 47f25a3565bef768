"""Axis ranges that hold still: a live plot re-ranges only when its data leave the range.

pyqtgraph's auto-range recomputes the bounds of every item and re-lays the axis ticks on
every frame; for a live trace that is most of the frame's cost (measured: 26 ms of a
frame's paint at 250 kS/s against 3.5 ms with fixed ranges). A sticky range moves only
when the data leave it or shrink to a small part of it, with a margin. A user who zooms
with the mouse keeps the zoom until they press the plot's "A" (auto) button.
"""

from __future__ import annotations

import math

import numpy as np
import pyqtgraph as pg


class StickyYRange:
    """Holds a plot's y range; `update(data)` moves it only when needed."""

    def __init__(self, plot: pg.PlotItem, log: bool = False, margin: float = 0.1) -> None:
        self.plot = plot
        self.log = log
        self.margin = margin
        self.range: tuple[float, float] | None = None
        self.manual = False
        vb = plot.getViewBox()
        vb.disableAutoRange(axis=pg.ViewBox.YAxis)
        vb.sigRangeChangedManually.connect(self._zoomed)

    def _zoomed(self, *_: object) -> None:
        self.manual = True

    def reset(self) -> None:
        self.range = None

    def update(self, data: np.ndarray) -> None:
        vb = self.plot.getViewBox()
        if vb.autoRangeEnabled()[1]:  # the user pressed "A": back to holding the range
            vb.disableAutoRange(axis=pg.ViewBox.YAxis)
            self.manual = False
            self.range = None
        if self.manual:
            return
        values = data[np.isfinite(data)]
        if self.log:
            values = values[values > 0]
        if not values.size:
            return
        lo, hi = float(values.min()), float(values.max())
        if self.log:
            lo, hi = math.log10(lo), math.log10(hi)
        span = hi - lo or max(abs(hi) * 0.1, 1e-12)
        if self.range is not None:
            r_lo, r_hi = self.range
            inside = r_lo <= lo and hi <= r_hi
            if inside and span > 0.3 * (r_hi - r_lo):
                return
        pad = self.margin * span
        self.range = (lo - pad, hi + pad)
        self.plot.setYRange(*self.range, padding=0)
