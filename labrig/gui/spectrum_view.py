"""Live spectrum: the displacement's amplitude spectrum with what the model expects on it.

Overlays: a vertical line at the model's resonance for the present DC voltage (labelled
with the method and value), the model's response curve for the present drive (the
amplitude a drive of Φ_AC at each frequency would give: the measured line at f should sit
on it), and markers at the drive frequency f, at 2f (parametric: force ∝ Φ²) and at f/2
(super-harmonic). Linear or logarithmic axes.
"""

from __future__ import annotations

import math

import numpy as np
import pyqtgraph as pg
from PySide6.QtWidgets import QCheckBox, QHBoxLayout, QLabel, QVBoxLayout, QWidget

from .overlay import OverlayLine
from .ranges import StickyYRange
from .ring_buffer import RingBuffer
from .spectrum import AmplitudeSpectrum
from .style import MARKER, MEASURED, MODEL, pen, title

MARKERS = (("f", 1.0), ("2f", 2.0), ("f/2", 0.5))


class SpectrumView(QWidget):
    """Amplitude spectrum of the last `window_s` seconds of displacement."""

    def __init__(
        self, sample_rate_Hz: float, window_s: float = 1.0, max_freq_Hz: float = 800.0, parent=None
    ) -> None:
        super().__init__(parent)
        n = max(16, round(window_s * sample_rate_Hz))
        self.spectrum = AmplitudeSpectrum(n, sample_rate_Hz, min(max_freq_Hz, sample_rate_Hz / 2))
        self._buf = np.full((1, n), np.nan)
        self._row: int | None = None
        self._last_end = -1
        self.log_x = False
        self.log_y = True
        self.overlay: OverlayLine | None = None
        self.drive_Hz: float | None = None

        self.header = QLabel("model resonance: –")
        self.header.setStyleSheet(f"color:{MODEL}; font-size:12pt; font-weight:bold;")
        self.log_x_box = QCheckBox("log f")
        self.log_y_box = QCheckBox("log amplitude")
        self.log_y_box.setChecked(self.log_y)
        self.log_x_box.toggled.connect(lambda on: self.set_log(on, self.log_y))
        self.log_y_box.toggled.connect(lambda on: self.set_log(self.log_x, on))

        self.canvas = pg.GraphicsLayoutWidget()
        self.plot = self.canvas.addPlot()
        title(
            self.plot,
            f"Live spectrum of the displacement ({window_s:g} s window, "
            f"{self.spectrum.resolution_Hz:.2g} Hz bins)",
        )
        self.plot.setLabel("bottom", "frequency", units="Hz")
        self.plot.setLabel("left", "amplitude", units="m")
        self.plot.showGrid(x=True, y=True, alpha=0.25)
        self.plot.addLegend(offset=(-10, 10), labelTextSize="9pt")
        self.curve = self.plot.plot(pen=pen(MEASURED), name="measured")
        self.model_curve = self.plot.plot(
            pen=pen(MODEL, 1.5, dashed=True), name="model response, present drive"
        )
        self.marker_curve = self.plot.plot(
            pen=None, symbol="t", symbolSize=11, symbolBrush=MARKER, symbolPen=None
        )
        self.model_line = pg.InfiniteLine(
            angle=90,
            pen=pen(MODEL, 2.0),
            label="",
            labelOpts={"position": 0.93, "color": MODEL, "fill": (255, 255, 255, 220)},
        )
        self.model_line.setVisible(False)
        self.plot.addItem(self.model_line, ignoreBounds=True)
        self.marker_lines = []
        self.marker_labels = []
        for name, _ in MARKERS:
            line = pg.InfiniteLine(angle=90, pen=pen(MARKER, 1.0, dashed=True))
            text = pg.TextItem(name, color=MARKER, anchor=(0.5, 1.2))
            line.setVisible(False)
            text.setVisible(False)
            self.plot.addItem(line, ignoreBounds=True)
            self.plot.addItem(text, ignoreBounds=True)
            self.marker_lines.append(line)
            self.marker_labels.append(text)
        self.plot.disableAutoRange(axis=pg.ViewBox.XAxis)
        self.y_range = StickyYRange(self.plot, log=self.log_y)
        self._set_x_range()

        top = QHBoxLayout()
        top.addWidget(self.header, 1)
        top.addWidget(self.log_x_box)
        top.addWidget(self.log_y_box)
        layout = QVBoxLayout(self)
        layout.setContentsMargins(0, 0, 0, 0)
        layout.addLayout(top)
        layout.addWidget(self.canvas)
        self.plot.setLogMode(self.log_x, self.log_y)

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
        self._place_markers()
        self.y_range.update(self.spectrum.amplitude)

    def _set_x_range(self) -> None:
        f = self.spectrum.freq_Hz
        if not f.size:
            return
        lo = self._vx(f[0]) if self.log_x else 0.0
        self.plot.setXRange(lo, self._vx(f[-1]), padding=0.01)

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

    def update_from(self, buffer: RingBuffer) -> bool:
        """Recompute from the newest window if new samples arrived; True when it did."""
        if self._row is None:
            self._row = buffer.row("displacement_m")
        end = buffer.end_index
        if end == self._last_end:
            return False
        self._last_end = end
        _, count = buffer.latest(self._buf, (self._row,))
        if count < 16:
            return False
        n = self._buf.shape[1]
        signal = self._buf[0] if count == n else self._buf[0, n - count :]
        if count < n:  # not a full window yet: pad with the mean of what there is
            self._buf[0, : n - count] = np.nanmean(signal) if np.isfinite(signal).any() else 0.0
        amp = self.spectrum(self._buf[0])
        if self.log_y:
            np.maximum(amp, 1e-12, out=amp)
        self.curve.setData(self.spectrum.freq_Hz, amp)
        self.y_range.update(amp)
        self._place_markers()
        return True

    # -- overlays ---------------------------------------------------------------------------
    def set_overlay(
        self, line: OverlayLine | None, response: tuple[np.ndarray, np.ndarray] | None
    ) -> None:
        """The model's resonance line and its response curve for the present drive."""
        self.overlay = line
        if line is None:
            self.header.setText("model resonance: –")
        else:
            self.header.setText(line.label)
        self._place_overlay()
        if response is None:
            self.model_curve.setData([], [])
        else:
            freq, amp = response
            ok = np.isfinite(amp) & (amp > 0)
            self.model_curve.setData(freq[ok], amp[ok])

    def _place_overlay(self) -> None:
        line = self.overlay
        if line is None or line.frequency_Hz is None:
            self.model_line.setVisible(False)
            return
        self.model_line.setValue(self._vx(line.frequency_Hz))
        self.model_line.label.setFormat(f"model f_r {line.frequency_Hz:.2f} Hz ({line.method})")
        self.model_line.setVisible(True)

    @property
    def model_frequency_Hz(self) -> float | None:
        """Where the model line is drawn, in Hz (None when hidden)."""
        if not self.model_line.isVisible():
            return None
        x = float(self.model_line.value())
        return 10.0**x if self.log_x else x

    def set_drive_frequency(self, freq_Hz: float | None) -> None:
        self.drive_Hz = freq_Hz
        self._place_markers()

    def _place_markers(self) -> None:
        f = self.drive_Hz
        fmax = self.spectrum.freq_Hz[-1] if self.spectrum.freq_Hz.size else 0.0
        xs, ys = [], []
        for (_, k), line, text in zip(MARKERS, self.marker_lines, self.marker_labels, strict=True):
            visible = bool(f is not None and f > 0 and k * f <= fmax)
            line.setVisible(visible)
            text.setVisible(visible)
            if not visible:
                continue
            fk = k * f  # type: ignore[operator]
            y = self.spectrum.value_at(fk)
            line.setValue(self._vx(fk))
            if math.isfinite(y) and y > 0:
                xs.append(fk)
                ys.append(y)
                text.setPos(self._vx(fk), self._vy(y))
            else:
                text.setVisible(False)
        self.marker_curve.setData(xs, ys)

    def set_max_frequency(self, max_freq_Hz: float) -> None:
        """Show the spectrum up to `max_freq_Hz` (e.g. 2f of a new sweep's stop)."""
        s = self.spectrum
        top = min(max_freq_Hz, s.sample_rate_Hz / 2)
        if s.freq_Hz.size and abs(s.freq_Hz[-1] - top) < s.resolution_Hz:
            return
        self.spectrum = AmplitudeSpectrum(s.samples, s.sample_rate_Hz, top)
        self._last_end = -1
        self._set_x_range()
