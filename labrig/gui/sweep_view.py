"""Sweep view: measured points with error bars, the fit forming, the model, overlays, readout.

Amplitude (µm, a fixed unit) and phase per measured point, ±1 standard error bars; the SDOF
fit of the points so far (refitted as points arrive, at most once a frame: a least-squares
fit of ≤ 100 points takes milliseconds); the model's response at the drive frequency for
the sweep's DC and AC at the film's creep state; earlier sweeps overlaid (the session
browser), each in its own colour with its name. The readout: measured resonance ± error,
the window's one model value (method and creep state), and their difference. A label
above says what the panel shows (this run, or which replayed file). When fewer than the
fit's five points remain (a replay seeked back), the fit is taken away, not left drawn.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import pyqtgraph as pg
from PySide6.QtCore import Qt
from PySide6.QtWidgets import QLabel, QVBoxLayout, QWidget

from labrig.measure.fit import FitError, ResonanceFit, fit_resonance
from labrig.models import ActuatorModel
from labrig.session.records import Point

from .overlay import ModelValue, response_complex
from .style import C, axis_label, legend_html, legend_label, pen, shared_x, symbols, title

UM = 1e6  # metres → µm
#: Colours of overlaid sweeps, in turn (readable on light and dark backgrounds).
OVERLAY_COLOURS = ("#e69f00", "#cc79a7", "#009e73", "#56b4e9", "#d55e00", "#999999")


class SweepView(QWidget):
    """The points of one sweep, its fit, the model's curve, and earlier sweeps overlaid."""

    def __init__(self, parent=None) -> None:
        super().__init__(parent)
        self.points: list[Point] = []
        self.fit: ResonanceFit | None = None
        self.fit_note = ""
        self.final: dict[str, Any] | None = None
        self.model_value: ModelValue | None = None
        self._dirty = False
        self._ac_V = 0.0
        self._end_mass_kg = 1.0
        self._paper_mass_kg = 1.0
        self._range: tuple[float, float] | None = None
        self._overlays: dict[str, tuple[pg.PlotDataItem, pg.PlotDataItem]] = {}
        self._overlay_colours: dict[str, str] = {}
        self.paper_k = False  # the stiffness as the paper's m·ω_r² (else k_end)

        self.source_label = QLabel("no sweep yet")
        self.source_label.setStyleSheet("font-weight:bold;")
        self.readout = QLabel()
        self.readout.setTextFormat(Qt.TextFormat.RichText)
        self.readout.setStyleSheet("font-size:10pt;")
        self.readout.setWordWrap(True)
        self.canvas = pg.GraphicsLayoutWidget()
        self.amp_plot = self.canvas.addPlot(row=0, col=0)
        self.phase_plot = self.canvas.addPlot(row=1, col=0)
        self.canvas.ci.layout.setRowStretchFactor(0, 3)
        self.canvas.ci.layout.setRowStretchFactor(1, 3)
        title(self.amp_plot, "Sweep: response at the drive frequency")
        axis_label(self.amp_plot, "left", "|x| (µm)")
        axis_label(self.phase_plot, "left", "phase (°)")
        axis_label(self.phase_plot, "bottom", "drive f (Hz)")
        for p in (self.amp_plot, self.phase_plot):
            for axis in ("left", "bottom"):
                p.getAxis(axis).enableAutoSIPrefix(False)
            p.showGrid(x=True, y=True, alpha=0.25)
        shared_x(self.amp_plot, self.phase_plot)
        self.legend = legend_label()  # under the plots, outside the data
        self._legend_base = [
            ("dot", C.measured, "measured ± 1σ"),
            ("line", C.fit, "fit (SDOF)"),
            ("dashed", C.model, "model"),
        ]
        self.legend.setText(legend_html(self._legend_base))
        self.model_amp = self.amp_plot.plot(
            pen=pen(C.model, 1.5, dashed=True), name="model at the drive frequency"
        )
        self.fit_amp = self.amp_plot.plot(pen=pen(C.fit, 2.0), name="fit (SDOF)")
        self.amp_err = pg.ErrorBarItem(pen=pen(C.measured), beam=0.0)
        self.amp_plot.addItem(self.amp_err)
        self.amp_pts = self.amp_plot.plot(
            pen=None,
            symbol="o",
            symbolSize=7,
            **symbols(C.measured),
            name="measured ± 1σ",
        )
        self.model_phase = self.phase_plot.plot(pen=pen(C.model, 1.5, dashed=True))
        self.fit_phase = self.phase_plot.plot(pen=pen(C.fit, 2.0))
        self.phase_pts = self.phase_plot.plot(
            pen=None, symbol="o", symbolSize=6, **symbols(C.measured)
        )
        self.fr_line = pg.InfiniteLine(angle=90, pen=pen(C.fit, 1.0, dashed=True))
        self.model_fr_line = pg.InfiniteLine(angle=90, pen=pen(C.model, 1.0, dashed=True))
        for line in (self.fr_line, self.model_fr_line):
            line.setVisible(False)
            self.amp_plot.addItem(line, ignoreBounds=True)
        layout = QVBoxLayout(self)
        layout.setContentsMargins(0, 0, 0, 0)
        layout.addWidget(self.source_label)
        layout.addWidget(self.canvas, 1)
        layout.addWidget(self.legend)
        layout.addWidget(self.readout)
        self._show_readout()

    # -- context ----------------------------------------------------------------------------
    def start(
        self,
        model: ActuatorModel,
        dc_V: float,
        ac_V: float,
        start_Hz: float,
        stop_Hz: float,
        damping: float,
        value: ModelValue | None,
        source: str,
    ) -> None:
        """A new sweep: forget the points, draw the model's curve over the sweep's range."""
        self.points = []
        self.fit = None
        self.fit_note = "waiting for points"
        self.final = None
        self._dirty = False
        self._ac_V = ac_V
        self._end_mass_kg = model.params.end_mass_kg
        self._paper_mass_kg = model.params.actuator_mass_kg
        self._range = (start_Hz, stop_Hz)
        self.source_label.setText(source)
        self.model_value = value
        pad = 0.02 * (stop_Hz - start_Hz)
        freq = np.linspace(start_Hz - pad, stop_Hz + pad, 400)
        zeta = value.zeta if value is not None else None
        h = response_complex(model, dc_V, freq, damping, zeta)
        self.model_amp.setData(freq, np.abs(h) * ac_V * UM)
        self.model_phase.setData(freq, np.degrees(np.angle(h)))
        self._place_model_line()
        self._clear_fit()
        self._draw_points()
        self.amp_plot.enableAutoRange()
        self._show_readout()

    def set_source(self, text: str) -> None:
        self.source_label.setText(text)

    def set_model_value(self, value: ModelValue | None) -> None:
        """The window's model value (it follows the film's creep while the sweep runs)."""
        if value == self.model_value:
            return
        self.model_value = value
        self._place_model_line()
        self._show_readout()

    def _place_model_line(self) -> None:
        value = self.model_value
        if value is not None and value.frequency_Hz is not None:
            self.model_fr_line.setValue(value.frequency_Hz)
            self.model_fr_line.setVisible(True)
        else:
            self.model_fr_line.setVisible(False)

    # -- overlays of earlier sweeps ---------------------------------------------------------
    def set_overlays(self, sweeps: dict[str, Sequence[Point]]) -> None:
        """Show exactly these earlier sweeps (name → points), each in its own colour."""
        for name in list(self._overlays):
            if name not in sweeps:
                amp, phase = self._overlays.pop(name)
                self.amp_plot.removeItem(amp)
                self.phase_plot.removeItem(phase)
        for i, (name, points) in enumerate(sweeps.items()):
            if name in self._overlays or not points:
                continue
            colour = OVERLAY_COLOURS[i % len(OVERLAY_COLOURS)]
            order = np.argsort([p.frequency_Hz for p in points])
            f = np.array([points[k].frequency_Hz for k in order])
            a = np.array([points[k].amplitude_m for k in order]) * UM
            ph = np.degrees([points[k].phase_rad for k in order])
            amp = self.amp_plot.plot(
                f,
                a,
                pen=pen(colour, 1.0),
                symbol="s",
                symbolSize=5,
                **symbols(colour),
                name=name,
            )
            phase = self.phase_plot.plot(
                f, ph, pen=pen(colour, 1.0), symbol="s", symbolSize=4, **symbols(colour)
            )
            self._overlays[name] = (amp, phase)
            self._overlay_colours[name] = colour
        entries = list(self._legend_base)
        entries += [("square", self._overlay_colours[name], name) for name in self._overlays]
        self.legend.setText(legend_html(entries))

    @property
    def overlay_names(self) -> list[str]:
        return list(self._overlays)

    # -- points -----------------------------------------------------------------------------
    def add_point(self, point: Point) -> None:
        self.points.append(point)
        self._dirty = True
        self._draw_points()

    def set_points(self, points: Sequence[Point]) -> None:
        """Show exactly these points (replay: those the play position has passed)."""
        if len(points) == len(self.points):
            return
        self.points = list(points)
        self.final = None
        self._dirty = True
        self._draw_points()
        self.refit()

    def _draw_points(self) -> None:
        if not self.points:
            self.amp_pts.setData([], [])
            self.phase_pts.setData([], [])
            self.amp_err.setData(x=np.zeros(0), y=np.zeros(0), height=np.zeros(0))
            return
        f = np.array([p.frequency_Hz for p in self.points])
        a = np.array([p.amplitude_m for p in self.points]) * UM
        s = np.array([p.stderr_m for p in self.points]) * UM
        ph = np.degrees([p.phase_rad for p in self.points])
        self.amp_pts.setData(f, a)
        self.amp_err.setData(x=f, y=a, height=2 * s)
        self.phase_pts.setData(f, ph)

    def _clear_fit(self) -> None:
        self.fit = None
        self.fit_amp.setData([], [])
        self.fit_phase.setData([], [])
        self.fr_line.setVisible(False)

    def refit(self) -> bool:
        """Fit the points so far, if they changed; True when a new fit was drawn."""
        if not self._dirty:
            return False
        self._dirty = False
        pts = self.points
        if len(pts) < 5:
            self._clear_fit()
            self.fit_note = f"{len(pts)} point(s): the fit needs 5"
            self._show_readout()
            return False
        f = np.array([p.frequency_Hz for p in pts])
        ac = self._ac_V or max(p.ac_V for p in pts)
        h = np.array([p.amplitude_m * np.exp(1j * p.phase_rad) for p in pts]) / ac
        s = np.array([p.stderr_m for p in pts]) / ac
        try:
            fit = fit_resonance(f, h, s, self._end_mass_kg, self._paper_mass_kg)
        except FitError as exc:
            self._clear_fit()
            self.fit_note = str(exc)
            self._show_readout()
            return False
        self.fit, self.fit_note = fit, ""
        lo, hi = self._range or (f.min(), f.max())
        freq = np.linspace(min(lo, f.min()), max(hi, f.max()), 400)
        resp = fit.response(freq) * ac
        self.fit_amp.setData(freq, np.abs(resp) * UM)
        self.fit_phase.setData(freq, np.degrees(np.angle(resp)))
        self.fr_line.setValue(fit.resonance_Hz)
        self.fr_line.setVisible(True)
        self._show_readout()
        return True

    def set_final(self, analysis: dict[str, Any]) -> None:
        """The session's own fit (written to its file) replaces the running fit."""
        self.final = dict(analysis)
        self._show_readout()

    # -- readout ----------------------------------------------------------------------------
    def measured(self) -> tuple[float, float] | None:
        """(resonance, standard error) in Hz: the session's fit, else the running fit."""
        a = self.final or {}
        if isinstance(a.get("resonance_Hz"), float):
            return a["resonance_Hz"], float(a.get("resonance_stderr_Hz", math.nan))
        if self.fit is not None:
            return self.fit.resonance_Hz, self.fit.resonance_stderr_Hz
        return None

    def model(self) -> tuple[float, str] | None:
        """The model value the readout compares with: (Hz, method and creep state)."""
        v = self.model_value
        if v is None or v.frequency_Hz is None:
            return None
        return v.frequency_Hz, f"{v.method}; {v.creep}"

    def _show_readout(self) -> None:
        """Two lines: measured f_r, the model value and their difference; then Q, the
        stiffness in the convention shown, the points and the fit's verdict."""
        meas, mod = self.measured(), self.model()
        big = "font-size:12pt; font-weight:bold"
        parts = []
        if meas is not None:
            parts.append(
                f"<span style='color:{C.fit}; {big}'>measured f<sub>r</sub> "
                f"{with_error(meas[0], meas[1])} Hz</span>"
            )
        else:
            parts.append(
                f"<span style='color:{C.fit}'>measured f<sub>r</sub>: {self.fit_note}</span>"
            )
        if mod is not None:
            parts.append(f"<span style='color:{C.model}; {big}'>model {mod[0]:.2f} Hz</span>")
        if meas is not None and mod is not None:
            parts.append(f"<span style='{big}'>difference {meas[0] - mod[0]:+.2f} Hz</span>")
        extra = []
        q = (self.final or {}).get("q", self.fit.q if self.fit else None)
        if isinstance(q, float):
            extra.append(f"Q {q:.1f}")
        k = (self.final or {}).get(
            "stiffness_N_per_m", self.fit.stiffness_N_per_m if self.fit else None
        )
        if isinstance(k, float):
            extra.append(stiffness_text(k, self._paper_mass_kg / self._end_mass_kg, self.paper_k))
        extra.append(f"{len(self.points)} points")
        if self.final is not None:
            extra.append(f"fit: {self.final.get('fit_status', '–')}")
        self.readout.setText(" &nbsp;·&nbsp; ".join(parts) + "<br>" + " · ".join(extra))
        self.readout.setToolTip(
            "" if mod is None else f"model: {mod[1]}; the fit's verdict is written to the file"
        )

    def set_paper_k(self, on: bool) -> None:
        """The readout's stiffness as the paper's m·ω_r² (kN/m) or k_end (N/m)."""
        self.paper_k = on
        self._show_readout()


def stiffness_text(k_end_N_per_m: float, m_per_end: float, paper: bool) -> str:
    """The stiffness in the convention shown (docs/glossary.md): k_end = m_end·ω_r² at the
    free end, or the paper's m·ω_r² = (m / m_end)·k_end."""
    if paper:
        return f"m·ω<sub>r</sub>² {k_end_N_per_m * m_per_end / 1e3:.2f} kN/m (paper)"
    return f"k<sub>end</sub> {k_end_N_per_m:.1f} N/m"


def with_error(value: float, error: float) -> str:
    """ "242.454 ± 0.004": the error to two significant digits, the value to match."""
    if not (math.isfinite(error) and error > 0):
        return f"{value:.2f}"
    decimals = min(6, max(2, 1 - math.floor(math.log10(error))))
    return f"{value:.{decimals}f} ± {error:.{decimals}f}"
