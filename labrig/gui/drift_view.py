"""Resonance and stiffness against DC voltage (the paper's Fig. 3): model, runs, the paper.

- The model's small-signal f_r(Φ_DC) and the stiffness at the free end k_end(Φ_DC) =
  m_end·ω_r² (the physical one, as everywhere in labrig), twice: with the film relaxed
  (dashed) and at the film's present creep state (solid), and the window's one model value
  now as a star.
- Each run of this program as its own point, labelled with its number; runs that did not
  end in success apart (grey, hollow, "aborted"/"failed" in the label).
- Loaded session files (hollow), labelled with their names.
- The paper's published values (from the data file beside the actuator; `published.py`).
- A tracking run's f_r(Φ_DC) and k(Φ_DC) as continuous curves (locked updates; up and
  down legs both drawn, so hysteresis shows), beside the model along the same voltage
  history (`set_track`).
The legend sits in its own row under the plots, so no point hides behind it. The stiffness
plot's right axis reads the same curves in the paper's convention, k = m·ω_r² with the
paper's m (its (3-17)), labelled as such: both are ω_r² times a mass, so one scale maps one
onto the other.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pyqtgraph as pg
from PySide6.QtWidgets import QCheckBox, QHBoxLayout, QVBoxLayout, QWidget

from .film_fit import FitCurves
from .overlay import DriftCurves, ModelValue
from .point_labels import PointLabels
from .published import Published
from .style import (
    C,
    axis_label,
    history_pen,
    legend_html,
    legend_label,
    pen,
    rgb,
    shared_x,
    symbols,
    title,
)

PAPER_SYMBOLS = ("d", "t", "star", "s", "p", "h")
#: Each symbol's legend mark (style.MARKS).
PAPER_MARKS = {"d": "diamond", "t": "triangle", "star": "star", "s": "square", "p": "pentagon",
               "h": "hexagon"}


@dataclass(frozen=True)
class Measured:
    """One measured resonance at a DC voltage, and where it came from."""

    dc_V: float
    resonance_Hz: float
    resonance_stderr_Hz: float
    stiffness_N_per_m: float  # k_end = m_end·ω_r², at the free end
    source: str  # "session" (a run of this program) or "loaded" (from a file)
    label: str = ""
    status: str = "success"  # the run's exit status

    @property
    def stiffness_stderr_N_per_m(self) -> float:
        return 2.0 * self.stiffness_N_per_m * self.resonance_stderr_Hz / self.resonance_Hz

    @property
    def group(self) -> str:
        if self.source == "loaded":
            return "loaded"
        return "session" if self.status == "success" else "unfinished"


GROUPS = {
    # group: (legend name, colour attribute, filled)
    "session": ("runs (#n)", "measured", True),
    "unfinished": ("aborted or failed", "failed", False),
    "loaded": ("loaded sessions", "loaded", False),
}


class DriftView(QWidget):
    """f_r and k against Φ_DC: model curves, each run labelled, the paper's values."""

    def __init__(
        self,
        relaxed: DriftCurves,
        published: list[Published] = (),  # type: ignore[assignment]
        paper_per_end: float = 1.0,
        parent=None,
    ) -> None:
        """`paper_per_end`: the paper's mass over the free-end mass, m / m_end, which maps
        k_end onto the paper's m·ω_r² for the right axis."""
        super().__init__(parent)
        self.measured: list[Measured] = []
        self.published = list(published)
        self.canvas = pg.GraphicsLayoutWidget()
        self.f_plot = self.canvas.addPlot(row=0, col=0)
        self.k_plot = self.canvas.addPlot(row=1, col=0)
        title(self.f_plot, "Fig. 3: f<sub>r</sub> and k against Φ<sub>DC</sub>")
        axis_label(self.f_plot, "left", "f<sub>r</sub> (Hz)")
        self._paper_per_end = paper_per_end
        axis_label(self.k_plot, "bottom", "Φ<sub>DC</sub> (V)")
        for p in (self.f_plot, self.k_plot):
            p.showGrid(x=True, y=True, alpha=0.25)
            for axis in ("left", "bottom"):
                p.getAxis(axis).enableAutoSIPrefix(False)
        shared_x(self.f_plot, self.k_plot)
        self.legend = legend_label()  # under the plots, outside the data
        self.legend.setToolTip("\n".join(dict.fromkeys(p.series for p in self.published)))
        self._legend: dict[object, tuple[str, str, str]] = {}
        self.paper_k = QCheckBox("k as m·ω²")
        self.paper_k.setToolTip(
            "k_end = m_end·ω_r² is the stiffness at the free end (the CLI's, the fit's); the "
            "paper's (3-17) is m·ω_r² with the whole actuator's mass m: the same curve, "
            f"{paper_per_end:.3g}× larger"
        )
        self.paper_k.toggled.connect(self.set_paper_k)
        self.set_paper_k(False)
        self.canvas.ci.layout.setRowStretchFactor(0, 3)
        self.canvas.ci.layout.setRowStretchFactor(1, 3)

        self.relaxed_f = self.f_plot.plot(pen=pen(C.model, 1.2, dashed=True))
        self.relaxed_k = self.k_plot.plot(pen=pen(C.model, 1.2, dashed=True))
        self.now_f = self.f_plot.plot(pen=pen(C.model, 2.0))
        self.now_k = self.k_plot.plot(pen=pen(C.model, 2.0))
        self._add_legend(self.relaxed_f, "dashed", C.model, "relaxed,")
        self._add_legend(self.now_f, "line", C.model, f"creep now: model ({relaxed.method})")
        self.value_f = self.f_plot.plot(pen=None, symbol="star", symbolSize=16, **symbols(C.model))
        self._add_legend(self.value_f, "star", C.model, "the model value shown")
        self._set_curve(self.relaxed_f, self.relaxed_k, relaxed)
        self._track: tuple[pg.PlotDataItem, ...] | None = None  # made at the first run
        self.fit_curves: FitCurves | None = None
        self._fit: tuple[object, ...] | None = None  # made at the first fit shown

        self._items: dict[
            str, tuple[pg.PlotDataItem, pg.ErrorBarItem, pg.PlotDataItem, pg.ErrorBarItem]
        ] = {}
        self.labels = PointLabels()  # one item draws every run's "#n"
        self.f_plot.addItem(self.labels, ignoreBounds=True)
        for group, (_name, colour_name, filled) in GROUPS.items():
            colour = getattr(C, colour_name)
            fe = pg.ErrorBarItem(pen=pen(colour), beam=0.0)
            ke = pg.ErrorBarItem(pen=pen(colour), beam=0.0)
            self.f_plot.addItem(fe)
            self.k_plot.addItem(ke)
            symbol = "o" if group != "unfinished" else "x"
            kw = {
                "pen": None,
                "symbol": symbol,
                "symbolSize": 9,
                **symbols(colour if filled else None, pg.mkPen(colour, width=1.5)),
            }
            fp = self.f_plot.plot(**kw)
            kp = self.k_plot.plot(**kw)
            self._items[group] = (fp, fe, kp, ke)  # in the legend once it has a point

        self.paper_box = QCheckBox("paper's values")
        self.paper_box.setChecked(True)
        self.paper_box.toggled.connect(self._show_paper)
        self._paper_items: list[pg.PlotDataItem] = []
        series = list(dict.fromkeys(p.series for p in self.published))
        for i, name in enumerate(series):
            rows = [p for p in self.published if p.series == name]
            kw = {
                "pen": None,
                "symbol": PAPER_SYMBOLS[i % len(PAPER_SYMBOLS)],
                "symbolSize": 11,
                **symbols(C.paper, pg.mkPen(C.foreground, width=0.8)),
            }
            fp = self.f_plot.plot([p.dc_V for p in rows], [p.resonance_Hz for p in rows], **kw)
            kp = self.k_plot.plot([p.dc_V for p in rows], [p.stiffness_N_per_m for p in rows], **kw)
            mark = PAPER_MARKS[PAPER_SYMBOLS[i % len(PAPER_SYMBOLS)]]
            self._add_legend(fp, mark, C.paper, name.split(",")[0])
            self._paper_items += [fp, kp]

        boxes = QVBoxLayout()
        boxes.addWidget(self.paper_k)
        boxes.addWidget(self.paper_box)
        boxes.addStretch(1)
        below = QHBoxLayout()  # the legend, and beside it what to show
        below.addWidget(self.legend, 1)
        below.addLayout(boxes)
        layout = QVBoxLayout(self)
        layout.setContentsMargins(0, 0, 0, 0)
        layout.addWidget(self.canvas, 1)
        layout.addLayout(below)

    def _add_legend(self, item: object, mark: str, colour: str, text: str) -> None:
        self._legend[item] = (mark, colour, text)
        self.legend.setText(legend_html(list(self._legend.values())))

    def set_paper_k(self, on: bool) -> None:
        """The k axis in the paper's m·ω_r² (kN/m) or, by default, k_end (N/m): the same
        data, the axis scaled by m / m_end."""
        axis = self.k_plot.getAxis("left")
        if on:
            axis.setScale(self._paper_per_end / 1e3)
            axis_label(self.k_plot, "left", "m·ω<sub>r</sub>² (kN/m)")
        else:
            axis.setScale(1.0)
            axis_label(self.k_plot, "left", "k<sub>end</sub> (N/m)")
        if self.paper_k.isChecked() != on:
            self.paper_k.setChecked(on)

    def _set_curve(self, fi: pg.PlotDataItem, ki: pg.PlotDataItem, curves: DriftCurves) -> None:
        ok = np.isfinite(curves.resonance_Hz)
        fi.setData(curves.dc_V[ok], curves.resonance_Hz[ok])
        ki.setData(curves.dc_V[ok], curves.stiffness_N_per_m[ok])

    def set_relaxed(self, curves: DriftCurves) -> None:
        self._set_curve(self.relaxed_f, self.relaxed_k, curves)

    def set_present(self, curves: DriftCurves | None, value: ModelValue | None) -> None:
        """The model at the film's present state, and the window's model value."""
        if curves is not None:
            self._set_curve(self.now_f, self.now_k, curves)
        if value is not None and value.frequency_Hz is not None:
            self.value_f.setData([value.dc_V], [value.frequency_Hz])
        else:
            self.value_f.setData([], [])

    def set_track(self, rows: np.ndarray | None, end_mass_kg: float, label: str = "") -> None:
        """A tracking run's rows (a /track table; None: none shown): the tracked f_r and
        k_end while locked, and the model along the same history."""
        if self._track is None:
            if rows is None or rows.size == 0:
                return
            tracked = {"pen": pen(C.measured, 2.0), "connect": "finite"}
            model = {"pen": history_pen(), "connect": "finite"}
            self._track = (
                self.f_plot.plot(**tracked),
                self.k_plot.plot(**tracked),
                self.f_plot.plot(**model),
                self.k_plot.plot(**model),
            )
            self._add_legend(self._track[0], "line", C.measured, "tracked (locked)")
            self._add_legend(self._track[2], "dashdot", C.model, "model along the run")
        f_track, k_track, f_model, k_model = self._track
        if rows is None or rows.size == 0:
            for item in self._track:
                item.setData([], [])
            return
        dc = rows["dc_V"]
        locked = rows["locked"]
        f_track.setData(dc, np.where(locked, rows["freq_Hz"], np.nan))
        k_track.setData(dc, np.where(locked, rows["stiffness_N_per_m"], np.nan))
        f_model.setData(dc, rows["model_freq_Hz"])
        k_model.setData(dc, end_mass_kg * (2.0 * np.pi * rows["model_freq_Hz"]) ** 2)
        if label:
            self._add_legend(f_track, "line", C.measured, f"tracked (locked): {label}")

    def set_fit(self, curves: FitCurves | None, end_mass_kg: float, label: str = "") -> None:
        """A film fit (None: none shown): the fitted model's f_r(Φ_DC) and k_end(Φ_DC) with
        the film relaxed, its 68 % band, and the fit's start model (dotted)."""
        self.fit_curves = curves
        if self._fit is None:
            if curves is None:
                return
            items = []
            brush = pg.mkBrush(*rgb(C.fit), 70)
            for plot in (self.f_plot, self.k_plot):
                lo, hi = plot.plot(pen=pg.mkPen(None)), plot.plot(pen=pg.mkPen(None))
                band = pg.FillBetweenItem(lo, hi, brush=brush)
                plot.addItem(band)
                start = plot.plot(pen=pen(C.model, 1.5, dotted=True))
                fitted = plot.plot(pen=pen(C.fit, 2.0))
                items += [lo, hi, band, start, fitted]
            self._fit = tuple(items)
        if curves is None:
            for item in self._fit:
                if isinstance(item, pg.PlotDataItem):
                    item.setData([], [])
            for key in ("fit", "fit start"):
                self._legend.pop(key, None)
            self.legend.setText(legend_html(list(self._legend.values())))
            return
        ok = np.isfinite(curves.fitted_Hz) & np.isfinite(curves.sigma_Hz)
        dc, f, s = curves.dc_V[ok], curves.fitted_Hz[ok], curves.sigma_Hz[ok]
        start_ok = np.isfinite(curves.start_Hz)

        def k(freq: np.ndarray) -> np.ndarray:
            return end_mass_kg * (2.0 * np.pi * freq) ** 2

        for offset, conv in ((0, lambda x: x), (5, k)):
            lo, hi, _band, start, fitted = self._fit[offset : offset + 5]
            lo.setData(dc, conv(f - s))  # type: ignore[attr-defined]
            hi.setData(dc, conv(f + s))  # type: ignore[attr-defined]
            start.setData(  # type: ignore[attr-defined]
                curves.dc_V[start_ok], conv(curves.start_Hz[start_ok])
            )
            fitted.setData(dc, conv(f))  # type: ignore[attr-defined]
        self._legend["fit"] = ("square", C.fit, "fitted film ± 1σ" + (f": {label}" if label
                                                                       else ""))
        self._legend["fit start"] = ("dotted", C.model, "fit's start film")
        self.legend.setText(legend_html(list(self._legend.values())))

    def _show_paper(self, on: bool) -> None:
        for item in self._paper_items:
            item.setVisible(on)

    def add(self, m: Measured) -> None:
        if not (math.isfinite(m.resonance_Hz) and math.isfinite(m.dc_V)):
            return
        self.measured.append(m)
        self._redraw(m.group)
        fp = self._items[m.group][0]
        if fp not in self._legend:
            name, colour_name, filled = GROUPS[m.group]
            mark = "cross" if m.group == "unfinished" else ("dot" if filled else "ring")
            self._add_legend(fp, mark, getattr(C, colour_name), name)
        if m.label:
            self.labels.add(m.dc_V, m.resonance_Hz, m.label, getattr(C, GROUPS[m.group][1]))

    def _redraw(self, group: str) -> None:
        rows = [m for m in self.measured if m.group == group]
        fp, fe, kp, ke = self._items[group]
        dc = np.array([m.dc_V for m in rows])
        f = np.array([m.resonance_Hz for m in rows])
        fs = np.nan_to_num(np.array([m.resonance_stderr_Hz for m in rows]))
        k = np.array([m.stiffness_N_per_m for m in rows])
        ks = np.nan_to_num(np.array([m.stiffness_stderr_N_per_m for m in rows]))
        fp.setData(dc, f)
        fe.setData(x=dc, y=f, height=2 * fs)
        kp.setData(dc, k)
        ke.setData(x=dc, y=k, height=2 * ks)

    def clear_model(self) -> None:
        """Forget the measured points (another actuator was chosen)."""
        self.measured.clear()
        for group in self._items:
            self._redraw(group)
        self.labels.clear()
