"""Resonance and stiffness against DC voltage (the paper's Fig. 3): model and measurements.

The model's small-signal curves f_r(Φ_DC) and k(Φ_DC) = m·ω_r² (the paper's convention,
its m), with the resonances measured in this session (filled) and in loaded session files
(hollow), ±1 standard error.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pyqtgraph as pg
from PySide6.QtWidgets import QVBoxLayout, QWidget

from .overlay import DriftCurves
from .style import LOADED, MEASURED, MODEL, pen, title


@dataclass(frozen=True)
class Measured:
    """One measured resonance at a DC voltage, and where it came from."""

    dc_V: float
    resonance_Hz: float
    resonance_stderr_Hz: float
    stiffness_N_per_m: float  # the paper's m·ω_r²
    source: str  # "session" (measured now) or "loaded" (from a file)
    label: str = ""

    @property
    def stiffness_stderr_N_per_m(self) -> float:
        return 2.0 * self.stiffness_N_per_m * self.resonance_stderr_Hz / self.resonance_Hz


class DriftView(QWidget):
    """f_r and k against Φ_DC: model curves and measured points."""

    def __init__(self, curves: DriftCurves, parent=None) -> None:
        super().__init__(parent)
        self.measured: list[Measured] = []
        self.canvas = pg.GraphicsLayoutWidget()
        self.f_plot = self.canvas.addPlot(row=0, col=0)
        self.k_plot = self.canvas.addPlot(row=1, col=0)
        title(self.f_plot, "f_r and k against DC voltage (paper's Fig. 3)")
        self.f_plot.setLabel("left", "f_r", units="Hz")
        self.k_plot.setLabel("left", "k = m·ω_r²", units="N/m")
        self.k_plot.setLabel("bottom", "DC voltage", units="V")
        self.k_plot.setXLink(self.f_plot)
        self.f_plot.addLegend(offset=(10, -10), labelTextSize="9pt")
        for p in (self.f_plot, self.k_plot):
            p.showGrid(x=True, y=True, alpha=0.25)
        ok = np.isfinite(curves.resonance_Hz)
        self.f_plot.plot(
            curves.dc_V[ok],
            curves.resonance_Hz[ok],
            pen=pen(MODEL, 1.5),
            name=f"model ({curves.method})",
        )
        self.k_plot.plot(curves.dc_V[ok], curves.stiffness_paper_N_per_m[ok], pen=pen(MODEL, 1.5))
        self._items: dict[
            str, tuple[pg.PlotDataItem, pg.ErrorBarItem, pg.PlotDataItem, pg.ErrorBarItem]
        ] = {}
        for source, colour, brush, name in (
            ("session", MEASURED, MEASURED, "measured now"),
            ("loaded", LOADED, None, "loaded sessions"),
        ):
            fe = pg.ErrorBarItem(pen=pen(colour), beam=0.0)
            ke = pg.ErrorBarItem(pen=pen(colour), beam=0.0)
            self.f_plot.addItem(fe)
            self.k_plot.addItem(ke)
            fp = self.f_plot.plot(
                pen=None,
                symbol="o",
                symbolSize=9,
                symbolBrush=brush,
                symbolPen=pg.mkPen(colour, width=1.5),
                name=name,
            )
            kp = self.k_plot.plot(
                pen=None,
                symbol="o",
                symbolSize=9,
                symbolBrush=brush,
                symbolPen=pg.mkPen(colour, width=1.5),
            )
            self._items[source] = (fp, fe, kp, ke)
        layout = QVBoxLayout(self)
        layout.setContentsMargins(0, 0, 0, 0)
        layout.addWidget(self.canvas)

    def add(self, m: Measured) -> None:
        if not (math.isfinite(m.resonance_Hz) and math.isfinite(m.dc_V)):
            return
        self.measured.append(m)
        self._redraw(m.source)

    def _redraw(self, source: str) -> None:
        rows = [m for m in self.measured if m.source == source]
        fp, fe, kp, ke = self._items[source]
        dc = np.array([m.dc_V for m in rows])
        f = np.array([m.resonance_Hz for m in rows])
        fs = np.nan_to_num(np.array([m.resonance_stderr_Hz for m in rows]))
        k = np.array([m.stiffness_N_per_m for m in rows])
        ks = np.nan_to_num(np.array([m.stiffness_stderr_N_per_m for m in rows]))
        fp.setData(dc, f)
        fe.setData(x=dc, y=f, height=2 * fs)
        kp.setData(dc, k)
        ke.setData(x=dc, y=k, height=2 * ks)
