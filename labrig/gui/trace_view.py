"""Live trace: displacement (mm), and HV monitor with the commanded drive (V), over the last
seconds (fixed units: the axes never switch prefix).

Each frame reduces only the samples that arrived since the last one into min/max pairs
per pixel column (`RollingMinMax`: spikes and the drive's envelope stay visible at any
sample rate, and the cost follows the data rate, not the window), then updates the curves
in place. Time runs to 0 at the newest sample, so the x axis never moves.
"""

from __future__ import annotations

import numpy as np
import pyqtgraph as pg
from PySide6.QtWidgets import QVBoxLayout, QWidget

from .decimate import RollingMinMax
from .ranges import StickyYRange
from .ring_buffer import RingBuffer
from .style import C, axis_label, legend_html, pen, shared_x, title


class TraceView(QWidget):
    """Displacement (m) and HV (V) against time, the last `window_s` seconds."""

    def __init__(
        self, sample_rate_Hz: float, window_s: float = 5.0, pixels: int = 1000, parent=None
    ) -> None:
        super().__init__(parent)
        self.sample_rate_Hz = sample_rate_Hz
        self.window_s = window_s
        n = max(2, round(window_s * sample_rate_Hz))
        pixels = min(pixels, n)
        self._dec = RollingMinMax(3, pixels, n // pixels, chunk=n)
        self._x = np.empty(2 * pixels)
        self._rows: tuple[int, int, int] | None = None
        self.newest_index = 0

        self.canvas = pg.GraphicsLayoutWidget()
        self.disp_plot = self.canvas.addPlot(row=0, col=0)
        self.hv_plot = self.canvas.addPlot(row=1, col=0)
        # the legend is the title (outside the data, and no row of its own)
        title(
            self.disp_plot,
            "Live trace "
            + legend_html(
                [
                    ("line", C.measured, "x"),
                    ("line", C.hv, "HV"),
                    ("dashed", C.drive, "HV cmd"),
                ]
            ),
        )
        axis_label(self.disp_plot, "left", "x (mm)")
        axis_label(self.hv_plot, "left", "HV (V)")
        axis_label(self.hv_plot, "bottom", "t (s), 0 = now")
        for p in (self.disp_plot, self.hv_plot):
            for axis in ("left", "bottom"):
                p.getAxis(axis).enableAutoSIPrefix(False)
        shared_x(self.disp_plot, self.hv_plot)
        for p in (self.disp_plot, self.hv_plot):
            p.showGrid(x=True, y=True, alpha=0.25)
            p.disableAutoRange(axis=pg.ViewBox.XAxis)
            p.setXRange(-window_s, 0.0, padding=0.01)
        self.disp_range = StickyYRange(self.disp_plot)
        self.hv_range = StickyYRange(self.hv_plot)
        self.disp_curve = self.disp_plot.plot(pen=pen(C.measured), connect="finite")
        self.drive_curve = self.hv_plot.plot(
            pen=pen(C.drive, dashed=True), connect="finite", name="commanded"
        )
        self.hv_curve = self.hv_plot.plot(pen=pen(C.hv), connect="finite", name="HV monitor")
        layout = QVBoxLayout(self)
        layout.setContentsMargins(0, 0, 0, 0)
        layout.addWidget(self.canvas, 1)

    def clear(self) -> None:
        self._dec.reset()
        self.disp_range.reset()
        self.hv_range.reset()
        for c in (self.disp_curve, self.hv_curve, self.drive_curve):
            c.setData([], [])

    def update_from(self, buffer: RingBuffer) -> int:
        """Redraw from the newest samples; returns the index one past the newest shown."""
        if self._rows is None:
            self._rows = (buffer.row("displacement_m"), buffer.row("hv_V"), buffer.row("drive_V"))
        end = self._dec.update(buffer, self._rows)
        if end == 0 or end == self.newest_index:
            return end
        self.newest_index = end
        x_index, y = self._dec.series()
        np.divide(x_index, self.sample_rate_Hz, out=self._x)
        disp_mm = y[0] * 1e3  # fixed unit: mm
        self.disp_curve.setData(self._x, disp_mm)
        for curve, row in ((self.hv_curve, 1), (self.drive_curve, 2)):
            curve.setData(self._x, y[row])
        self.disp_range.update(disp_mm)
        self.hv_range.update(y[1:3].ravel())
        return end
