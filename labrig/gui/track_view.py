"""Track view: the tracked resonance, beside the model along the same voltage history.

Left: f_r(t), the loop's natural frequency at every update (a line while locked, grey
points while not), and the model's resonance along the same measured voltage history
(`model_freq_Hz` of each row: the dashpot integrated through the run, so the creep is in
it); under it the measured DC of each update, so the programme reads beside the
resonance. Right: f_r(Φ_DC), the same rows against their DC (up and down legs both drawn:
hysteresis and creep show as two curves), with the model along the history. Above: the
lock indicator (state and the reason from the loop's own events) and a readout of the
newest locked update. Units are fixed (Hz, V); time is seconds of the session (from the
start of /raw), as in the session's /track table. The legend sits under the plots.

`TrackSeries` holds the rows (live: one `TrackUpdate` at a time; a replay: the recorded
rows up to the play position) for this view and for Fig. 3's f_r(Φ_DC).
"""

from __future__ import annotations

import math

import numpy as np
import pyqtgraph as pg
from PySide6.QtCore import Qt
from PySide6.QtWidgets import QHBoxLayout, QLabel, QVBoxLayout, QWidget

from labrig.session.records import TrackUpdate
from labrig.session.store import TRACK_DTYPE

from .lock_state import LockStatus
from .ranges import StickyYRange
from .style import (
    LOCK_STYLES,
    C,
    axis_label,
    history_pen,
    legend_html,
    legend_label,
    pen,
    shared_x,
    symbols,
    title,
)


class TrackSeries:
    """A tracking run's /track rows as one growing structured array (`rows`)."""

    def __init__(self, capacity: int = 4096) -> None:
        self._data = np.zeros(capacity, dtype=TRACK_DTYPE)
        self.n = 0
        self.version = 0  # changes whenever the rows do

    @property
    def rows(self) -> np.ndarray:
        return self._data[: self.n]

    def add(self, update: TrackUpdate) -> None:
        if self.n == len(self._data):
            grown = np.zeros(2 * len(self._data), dtype=TRACK_DTYPE)
            grown[: self.n] = self._data
            self._data = grown
        self._data[self.n] = update.row()
        self.n += 1
        self.version += 1

    def set(self, rows: np.ndarray) -> None:
        """Show exactly these rows (a replay's, up to the play position)."""
        if len(rows) == self.n and (
            self.n == 0 or rows["time_s"][-1] == self._data["time_s"][self.n - 1]
        ):
            return  # the same rows: nothing to redraw
        if len(rows) > len(self._data):
            self._data = np.zeros(max(len(rows), 2 * len(self._data)), dtype=TRACK_DTYPE)
        self._data[: len(rows)] = rows
        self.n = len(rows)
        self.version += 1

    def clear(self) -> None:
        self.n = 0
        self.version += 1

    def newest_locked(self) -> np.void | None:
        rows = self.rows
        locked = np.flatnonzero(rows["locked"])
        return rows[locked[-1]] if locked.size else None


def locked_only(rows: np.ndarray, name: str) -> np.ndarray:
    """The column where the loop was locked, NaN elsewhere (a line with gaps)."""
    return np.where(rows["locked"], rows[name], np.nan)


class TrackView(QWidget):
    """f_r(t) with the model along the history, the DC, the lock indicator, a readout."""

    def __init__(self, parent=None) -> None:
        super().__init__(parent)
        self._drawn = -1
        self.source = QLabel("no tracking run yet")
        self.source.setStyleSheet("font-weight:bold;")
        self.badge = QLabel()
        self.badge.setAlignment(Qt.AlignmentFlag.AlignCenter)
        self.reason = QLabel()
        self.reason.setWordWrap(True)
        self.readout = QLabel()
        self.readout.setWordWrap(True)
        self.readout.setTextFormat(Qt.TextFormat.RichText)

        self.canvas = pg.GraphicsLayoutWidget()
        self.f_plot = self.canvas.addPlot(row=0, col=0)
        self.dc_plot = self.canvas.addPlot(row=1, col=0)
        self.map_plot = self.canvas.addPlot(row=0, col=1, rowspan=2)
        title(self.f_plot, "Tracked f<sub>r</sub>(t)")
        title(self.map_plot, "Tracked f<sub>r</sub>(Φ<sub>DC</sub>)")
        axis_label(self.f_plot, "left", "f<sub>r</sub> (Hz)")
        axis_label(self.dc_plot, "left", "Φ<sub>DC</sub> (V)")
        axis_label(self.dc_plot, "bottom", "t (s of the session)")
        axis_label(self.map_plot, "left", "f<sub>r</sub> (Hz)")
        axis_label(self.map_plot, "bottom", "Φ<sub>DC</sub> measured (V)")
        for p in (self.f_plot, self.dc_plot, self.map_plot):
            p.showGrid(x=True, y=True, alpha=0.25)
            for axis in ("left", "bottom"):
                p.getAxis(axis).enableAutoSIPrefix(False)
        shared_x(self.f_plot, self.dc_plot)
        grid = self.canvas.ci.layout
        grid.setRowStretchFactor(0, 2)
        grid.setRowStretchFactor(1, 1)
        grid.setColumnStretchFactor(0, 3)
        grid.setColumnStretchFactor(1, 2)
        self.legend = legend_label()  # under the plots, outside the data
        self.legend.setText(
            legend_html(
                [
                    ("line", C.measured, "tracked f<sub>r</sub> (locked)"),
                    ("dashdot", C.model, "model along the voltage history"),
                    ("dot", C.failed, "not locked"),
                    ("line", C.hv, "Φ<sub>DC</sub> measured"),
                ]
            )
        )

        tracked = {"pen": pen(C.measured, 2.0), "connect": "finite"}
        unlocked = {"pen": None, "symbol": "o", "symbolSize": 4, **symbols(C.failed)}
        self.tracked_curve = self.f_plot.plot(**tracked)
        self.model_curve = self.f_plot.plot(pen=history_pen(), connect="finite")
        self.unlocked_points = self.f_plot.plot(**unlocked)
        self.map_tracked = self.map_plot.plot(**tracked)
        self.map_model = self.map_plot.plot(pen=history_pen(), connect="finite")
        self.map_unlocked = self.map_plot.plot(**unlocked)
        self.dc_curve = self.dc_plot.plot(pen=pen(C.hv, 1.5))
        self.f_range = StickyYRange(self.f_plot)
        self.map_range = StickyYRange(self.map_plot)

        head = QHBoxLayout()
        head.addWidget(self.badge)
        head.addWidget(self.reason, 1)
        layout = QVBoxLayout(self)
        layout.setContentsMargins(0, 0, 0, 0)
        layout.addWidget(self.source)
        layout.addLayout(head)
        layout.addWidget(self.readout)
        layout.addWidget(self.canvas, 1)
        layout.addWidget(self.legend)
        self.set_lock(LockStatus("off", "no tracking run"))

    def set_source(self, text: str) -> None:
        """What the view shows (run #n and its file, or the replayed file)."""
        self.source.setText(text)

    def set_lock(self, status: LockStatus) -> None:
        self.badge.setText(status.word)
        self.badge.setStyleSheet(LOCK_STYLES[status.state])
        self.reason.setText(status.reason)

    def clear(self) -> None:
        self._drawn = -1
        self.f_range.reset()
        self.map_range.reset()
        for curve in (
            self.model_curve,
            self.tracked_curve,
            self.unlocked_points,
            self.dc_curve,
            self.map_tracked,
            self.map_model,
            self.map_unlocked,
        ):
            curve.setData([], [])
        self.readout.setText("")

    def update_from(
        self, series: TrackSeries, bandwidth_Hz: float | None, lock_fraction: float | None
    ) -> bool:
        """Redraw if the rows changed since the last frame; True when it did."""
        if series.version == self._drawn:
            return False
        self._drawn = series.version
        rows = series.rows
        t, dc = rows["time_s"], rows["dc_V"]
        f = locked_only(rows, "freq_Hz")
        unlocked = ~rows["locked"]
        self.tracked_curve.setData(t, f)
        self.unlocked_points.setData(t[unlocked], rows["freq_Hz"][unlocked])
        self.model_curve.setData(t, rows["model_freq_Hz"])
        self.dc_curve.setData(t, dc)
        self.map_tracked.setData(dc, f)
        self.map_unlocked.setData(dc[unlocked], rows["freq_Hz"][unlocked])
        self.map_model.setData(dc, rows["model_freq_Hz"])
        if rows.size:
            both = np.concatenate([rows["freq_Hz"], rows["model_freq_Hz"]])
            self.f_range.update(both)
            self.map_range.update(both)
        self.readout.setText(self._readout(series, bandwidth_Hz, lock_fraction))
        return True

    @staticmethod
    def _readout(
        series: TrackSeries, bandwidth_Hz: float | None, lock_fraction: float | None
    ) -> str:
        row = series.newest_locked()
        parts = []
        if row is None:
            parts.append("tracked f<sub>r</sub>: – (not locked yet)")
        else:
            f, sigma, model = float(row["freq_Hz"]), float(row["freq_stderr_Hz"]), float(
                row["model_freq_Hz"]
            )
            err = f" ± {sigma:.3f}" if math.isfinite(sigma) else ""
            parts.append(
                f"tracked f<sub>r</sub> <b>{f:.3f}{err} Hz</b> at {float(row['dc_V']):.0f} V DC"
                f" · model along the history {model:.3f} Hz (difference {f - model:+.3f} Hz)"
            )
            q, k = float(row["q"]), float(row["stiffness_N_per_m"])
            parts.append(f"Q {q:.1f} · k<sub>end</sub> {k:.1f} N/m")
        if bandwidth_Hz is not None:
            parts.append(f"loop bandwidth {bandwidth_Hz:g} Hz")
        if lock_fraction is not None:
            parts.append(f"locked {lock_fraction:.0%} of the time")
        return " · ".join(parts)
