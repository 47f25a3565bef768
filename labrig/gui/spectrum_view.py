"""Live spectrum: the displacement's amplitude spectrum, with what the model says about it.

During a sweep the analysis window follows the dwell: only samples taken since the drive
reached its present frequency (up to `window_s`), so the line at the present frequency
shows at its full height and the marker at f sits on it. Markers at f, 2f (parametric:
force ∝ Φ²) and f/2 (super-harmonic). The model is drawn only where it means something:
a vertical line at its resonance for the present DC voltage (labelled with the method and
the film's creep state), and, while a drive is on, the model's amplitude *at the drive
frequency* as one labelled point. Units are fixed: frequency in Hz, amplitude in µm. Log
or linear axes; on a log frequency axis the ticks are 1-2-5 per decade, so they never
overlap.
"""

from __future__ import annotations

import math

import numpy as np
import pyqtgraph as pg
from PySide6.QtWidgets import QCheckBox, QHBoxLayout, QLabel, QVBoxLayout, QWidget

from .overlay import ModelValue
from .ranges import StickyYRange
from .ring_buffer import RingBuffer
from .spectrum import AmplitudeSpectrum
from .style import C, axis_label, legend_html, legend_label, pen, rgb, symbols, title

MARKERS = (("f", 1.0), ("2f", 2.0), ("f/2", 0.5))
UM = 1e6  # metres → µm (the amplitude axis' fixed unit)
#: The shortest dwell the spectrum is computed from (shorter: the previous window stays).
MIN_DWELL_S = 0.1
#: Bins below this are left out of the automatic amplitude range (the static stretch's
#: drift leaks into the first bins and would set the linear scale).
RANGE_FROM_HZ = 10.0


class SpectrumView(QWidget):
    """Amplitude spectrum of the newest displacement samples (at most `window_s`)."""

    def __init__(
        self, sample_rate_Hz: float, window_s: float = 1.0, max_freq_Hz: float = 800.0, parent=None
    ) -> None:
        super().__init__(parent)
        n = max(16, round(window_s * sample_rate_Hz))
        self.window_s = window_s
        self.spectrum = AmplitudeSpectrum(n, sample_rate_Hz, min(max_freq_Hz, sample_rate_Hz / 2))
        self._buf = np.full((1, n), np.nan)
        self._row: int | None = None
        self._last_end = -1
        self.log_x = False
        self.log_y = True
        self.model: ModelValue | None = None
        self.drive_Hz: float | None = None
        self.dwell_from: int | None = None  # first sample index of the present dwell
        self.model_at_drive_um: float | None = None
        self._amp_um: np.ndarray | None = None
        self._markers_shown: tuple[tuple[float, ...], tuple[float, ...]] = ((), ())

        self.header = QLabel("model resonance: –")
        self.header.setStyleSheet(f"color:{C.model}; font-size:10pt; font-weight:bold;")
        self.header.setWordWrap(True)
        self._title = ""
        self.log_x_box = QCheckBox("log f")
        self.log_y_box = QCheckBox("log amplitude")
        self.log_y_box.setChecked(self.log_y)
        self.log_x_box.toggled.connect(lambda on: self.set_log(on, self.log_y))
        self.log_y_box.toggled.connect(lambda on: self.set_log(self.log_x, on))

        self.canvas = pg.GraphicsLayoutWidget()
        self.plot = self.canvas.addPlot()
        axis_label(self.plot, "bottom", "f (Hz)")
        axis_label(self.plot, "left", "|x| (µm)")
        for axis in ("bottom", "left"):
            self.plot.getAxis(axis).enableAutoSIPrefix(False)
        self.plot.showGrid(x=True, y=True, alpha=0.25)
        self.legend = legend_label()  # under the plot, outside the data
        self._show_legend()
        self.curve = self.plot.plot(pen=pen(C.measured), name="measured")
        self.model_point = self.plot.plot(
            pen=None,
            symbol="x",
            symbolSize=14,
            **symbols(None, pg.mkPen(C.model, width=2)),
            name="model at the drive frequency",
        )
        self.marker_curve = self.plot.plot(
            pen=None, symbol="t", symbolSize=11, **symbols(C.marker)
        )
        self.model_line = pg.InfiniteLine(
            angle=90,
            pen=pen(C.model, 2.0),
            label="",
            labelOpts={"position": 0.93, "color": C.model, "fill": (*rgb(C.background), 220)},
        )
        self.model_line.setVisible(False)
        self.plot.addItem(self.model_line, ignoreBounds=True)
        # a film fit's resonance at the DC shown, and its 68 % band (set_fit)
        self.fit: tuple[float, float] | None = None
        self.fit_band = pg.LinearRegionItem(
            movable=False, brush=pg.mkBrush(*rgb(C.fit), 60), pen=pg.mkPen(None)
        )
        self.fit_line = pg.InfiniteLine(
            angle=90,
            pen=pen(C.fit, 2.0),
            label="",
            labelOpts={"position": 0.55, "color": C.fit, "fill": (*rgb(C.background), 220)},
        )
        for item in (self.fit_band, self.fit_line):
            item.setVisible(False)
            self.plot.addItem(item, ignoreBounds=True)
        self.marker_lines = []
        self.marker_labels = []
        for name, _ in MARKERS:
            line = pg.InfiniteLine(angle=90, pen=pen(C.marker, 1.0, dashed=True))
            text = pg.TextItem(name, color=C.marker, anchor=(0.5, 1.2))
            line.setVisible(False)
            text.setVisible(False)
            self.plot.addItem(line, ignoreBounds=True)
            self.plot.addItem(text, ignoreBounds=True)
            self.marker_lines.append(line)
            self.marker_labels.append(text)
        self.plot.disableAutoRange(axis=pg.ViewBox.XAxis)
        self.y_range = StickyYRange(self.plot, log=self.log_y)
        self._set_x_range()

        below = QHBoxLayout()
        below.addWidget(self.legend, 1)
        below.addWidget(self.log_x_box)
        below.addWidget(self.log_y_box)
        layout = QVBoxLayout(self)
        layout.setContentsMargins(0, 0, 0, 0)
        layout.addWidget(self.header)
        layout.addWidget(self.canvas, 1)
        layout.addLayout(below)
        self.plot.setLogMode(self.log_x, self.log_y)
        self._show_window()

    def _show_legend(self) -> None:
        entries = [
            ("line", C.measured, "measured"),
            ("line", C.model, "model f<sub>r</sub>"),
            ("cross", C.model, "model at the drive"),
            ("triangle", C.marker, "f, 2f, f/2"),
        ]
        if getattr(self, "fit", None) is not None:
            entries.insert(2, ("square", C.fit, "fitted film f<sub>r</sub> ± 1σ"))
        self.legend.setText(legend_html(entries))

    # -- axes -------------------------------------------------------------------------------
    def set_log(self, log_x: bool, log_y: bool) -> None:
        self.log_x, self.log_y = log_x, log_y
        for box, on in ((self.log_x_box, log_x), (self.log_y_box, log_y)):
            if box.isChecked() != on:
                box.setChecked(on)
        self.plot.setLogMode(log_x, log_y)
        self.y_range.log = log_y
        self.y_range.reset()
        self._set_x_range()
        self._place_overlay()
        self._place_fit()
        self._markers_shown = ((), ())
        self._place_markers()
        self._update_range()

    def _set_x_range(self) -> None:
        f = self.spectrum.freq_Hz
        if not f.size:
            return
        lo = self._vx(f[0]) if self.log_x else 0.0
        self.plot.setXRange(lo, self._vx(f[-1]), padding=0.01)
        axis = self.plot.getAxis("bottom")
        if self.log_x:
            axis.setTicks(_log_ticks(f[0], f[-1]))
        else:
            axis.setTicks(None)

    def _vx(self, freq_Hz: float) -> float:
        return math.log10(freq_Hz) if self.log_x else freq_Hz

    def _vy(self, value: float) -> float:
        return math.log10(value) if self.log_y else value

    # -- data -------------------------------------------------------------------------------
    def clear(self) -> None:
        self._buf.fill(np.nan)
        self._last_end = -1
        self.y_range.reset()
        self.curve.setData([], [])
        self.marker_curve.setData([], [])
        self._markers_shown = ((), ())

    def set_dwell(self, drive_Hz: float | None, from_index: int | None) -> None:
        """The present drive frequency and the sample from which the drive was at it
        (None: no drive; the spectrum then uses the whole window)."""
        if drive_Hz != self.drive_Hz or from_index != self.dwell_from:
            self.drive_Hz, self.dwell_from = drive_Hz, from_index
            self._last_end = -1  # recompute with the new window
            self._place_markers()

    def update_from(self, buffer: RingBuffer) -> bool:
        """Recompute from the newest samples if new ones arrived; True when it did."""
        if self._row is None:
            self._row = buffer.row("displacement_m")
        end = buffer.end_index
        if end == self._last_end:
            return False
        n = self._buf.shape[1]
        used = n
        if self.dwell_from is not None:
            used = min(n, end - self.dwell_from)
            if used < MIN_DWELL_S * self.spectrum.sample_rate_Hz:
                return False  # not enough of the new dwell yet: keep the last spectrum
        self._last_end = end
        _, count = buffer.latest(self._buf, (self._row,))
        used = min(used, count)
        if used < 16:
            return False
        amp = self.spectrum(self._buf[0], used) * UM
        if self.log_y:
            np.maximum(amp, 1e-9, out=amp)
        self.curve.setData(self.spectrum.freq_Hz, amp)
        self._amp_um = amp
        self._update_range()
        self._place_markers()
        self._show_window()
        return True

    def _update_range(self) -> None:
        amp = self._amp_um
        if amp is None:
            return
        f = self.spectrum.freq_Hz
        lo = RANGE_FROM_HZ if self.drive_Hz is None else max(RANGE_FROM_HZ, 0.4 * self.drive_Hz)
        self.y_range.update(amp[f >= lo])

    def _show_window(self) -> None:
        used_s = self.spectrum.used_s
        what = "the present dwell" if self.dwell_from is not None else "the newest samples"
        text = f"Live spectrum · {used_s:.2f} s of {what}, Hann, Δf {1 / used_s:.2g} Hz"
        if text != self._title:
            self._title = text
            title(self.plot, text)
        self.plot.titleLabel.setToolTip(
            f"the spectrum's window: {used_s:.2f} s of {what} (Hann window; resolution "
            f"{1 / used_s:.2g} Hz; a sine of amplitude A peaks at A)"
        )

    # -- the model --------------------------------------------------------------------------
    def set_model(self, value: ModelValue | None, at_drive_um: float | None) -> None:
        """The model's resonance (the window's one model value) and, while a drive is on,
        the model's amplitude at the drive frequency (µm; None: not shown)."""
        self.model = value
        self.header.setText("model resonance: –" if value is None else value.label)
        self._place_overlay()
        self.model_at_drive_um = at_drive_um
        f = self.drive_Hz
        if at_drive_um is None or f is None or not (at_drive_um > 0):
            self.model_point.setData([], [])
        else:
            self.model_point.setData([f], [at_drive_um])

    def _place_overlay(self) -> None:
        value = self.model
        if value is None or value.frequency_Hz is None:
            self.model_line.setVisible(False)
            return
        self.model_line.setValue(self._vx(value.frequency_Hz))
        self.model_line.label.setFormat(f"model f_r {value.frequency_Hz:.2f} Hz")
        self.model_line.setVisible(True)

    def set_fit(self, fit: tuple[float, float] | None, dc_V: float | None = None) -> None:
        """A film fit's resonance and its 1σ (Hz) at the DC shown (None: no fit shown)."""
        shown = self.fit is not None
        self.fit = fit
        if (fit is not None) != shown:
            self._show_legend()
        if fit is not None:
            f, sigma = fit
            at = f" at {dc_V:.0f} V" if dc_V is not None else ""
            self.fit_line.label.setFormat(f"fitted f_r {f:.2f} ± {sigma:.2f} Hz{at}")
        self._place_fit()

    def _place_fit(self) -> None:
        fit = self.fit
        for item in (self.fit_band, self.fit_line):
            item.setVisible(fit is not None)
        if fit is None:
            return
        f, sigma = fit
        self.fit_line.setValue(self._vx(f))
        self.fit_band.setRegion((self._vx(max(f - sigma, 1e-3)), self._vx(f + sigma)))

    @property
    def fitted_frequency_Hz(self) -> float | None:
        """Where the fitted film's line is drawn, in Hz (None when hidden)."""
        return self._line_Hz(self.fit_line)

    @property
    def model_frequency_Hz(self) -> float | None:
        """Where the model line is drawn, in Hz (None when hidden)."""
        return self._line_Hz(self.model_line)

    def _line_Hz(self, line: pg.InfiniteLine) -> float | None:
        if not line.isVisible():
            return None
        x = float(line.value())
        return 10.0**x if self.log_x else x

    def _place_markers(self) -> None:
        f = self.drive_Hz
        fmax = self.spectrum.freq_Hz[-1] if self.spectrum.freq_Hz.size else 0.0
        amp = self._amp_um
        xs, ys = [], []
        for (_, k), line, text in zip(MARKERS, self.marker_lines, self.marker_labels, strict=True):
            visible = bool(f is not None and f > 0 and k * f <= fmax)
            line.setVisible(visible)
            text.setVisible(visible)
            if not visible:
                continue
            fk = k * f  # type: ignore[operator]
            y = self.spectrum.value_at(fk) * UM if amp is not None else math.nan
            line.setValue(self._vx(fk))
            if math.isfinite(y) and y > 0:
                xs.append(fk)
                ys.append(y)
                text.setPos(self._vx(fk), self._vy(y))
            else:
                text.setVisible(False)
        shown = (tuple(xs), tuple(round(y, 9) for y in ys))
        if shown != self._markers_shown:  # a scatter's setData costs milliseconds
            self._markers_shown = shown
            self.marker_curve.setData(xs, ys)

    def marker_height_um(self, name: str = "f") -> float | None:
        """The spectrum's height (µm) at a marker, as drawn (None when hidden)."""
        names = [m for m, _ in MARKERS]
        xs, ys = self._markers_shown
        f = self.drive_Hz
        if f is None:
            return None
        k = MARKERS[names.index(name)][1]
        for x, y in zip(xs, ys, strict=True):
            if abs(x - k * f) < 1e-9:
                return y
        return None

    def set_max_frequency(self, max_freq_Hz: float) -> None:
        """Show the spectrum up to `max_freq_Hz` (e.g. 2f of a new sweep's stop)."""
        s = self.spectrum
        top = min(max_freq_Hz, s.sample_rate_Hz / 2)
        if s.freq_Hz.size and abs(s.freq_Hz[-1] - top) < s.resolution_Hz:
            return
        self.spectrum = AmplitudeSpectrum(s.samples, s.sample_rate_Hz, top)
        self._amp_um = None
        self._last_end = -1
        self._set_x_range()


def _log_ticks(lo_Hz: float, hi_Hz: float) -> list[list[tuple[float, str]]]:
    """1-2-5 major ticks per decade (labelled), the other integers as minor ticks."""
    major, minor = [], []
    for decade in range(math.floor(math.log10(max(lo_Hz, 1e-3))), math.ceil(math.log10(hi_Hz)) + 1):
        for m in range(1, 10):
            v = m * 10.0**decade
            if not lo_Hz <= v <= hi_Hz:
                continue
            if m in (1, 2, 5):
                major.append((math.log10(v), f"{v:g}"))
            else:
                minor.append((math.log10(v), ""))
    return [major, minor]
