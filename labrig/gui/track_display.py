"""What the Track views show: a tracking run's rows, its lock state and its loop bandwidth.

A live tracking run and a replayed one feed the same `TrackDisplay`: the rows go to the
track view and to Fig. 3 (its own curve), the loop's events to the lock indicator (the
top bar's label and the view's badge), `setting` events to the bandwidth shown. The run
controller and the replay controller both write here; neither knows about the other.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import replace

import numpy as np
from PySide6.QtWidgets import QLabel

from labrig.measure.tracking import BANDWIDTH_SETTING
from labrig.session.records import Event

from .drift_view import DriftView
from .lock_state import LockWatch
from .overlay import ModelValue
from .style import LOCK_STYLES
from .track_view import TrackSeries, TrackView


def bandwidth_setting(e: Event) -> float | None:
    """The loop bandwidth a `setting` event records (Hz), else None."""
    if e.kind == "setting" and e.message.startswith(f"{BANDWIDTH_SETTING}="):
        return float(e.message.partition("=")[2])
    return None


class TrackDisplay:
    """The rows, lock and bandwidth of the tracking run shown (live or replayed)."""

    def __init__(
        self, view: TrackView, drift: DriftView, end_mass_kg: Callable[[], float]
    ) -> None:
        self.view = view
        self.drift = drift
        self._end_mass_kg = end_mass_kg
        self.series = TrackSeries()
        self.lock = LockWatch()
        self.bandwidth_Hz: float | None = None  # the loop's, as recorded
        self.label = QLabel()  # the top bar's lock indicator, shown in Track mode
        self.label.setToolTip("the tracking loop: locked, acquiring, or lost (and why)")
        self.label.setVisible(False)
        self._drift_version = -1
        self._events_seen = -1

    def clear(self, source: str, bandwidth_Hz: float | None) -> None:
        """A new run or replay: no rows yet, Fig. 3's tracked curve gone."""
        self.series.clear()
        self.view.clear()
        self.view.set_source(source)
        self.drift.set_track(None, self._end_mass_kg())
        self._drift_version = -1
        self._events_seen = -1
        self.bandwidth_Hz = bandwidth_Hz

    def show_lock(self, fraction: float | None) -> None:
        """The indicator and the view's badge as the lock watch says (with the lock
        fraction once the run has ended)."""
        status = self.lock.status
        if status.state == "ended" and fraction is not None:
            status = replace(status, reason=f"{status.reason}; locked {fraction:.0%} of the time")
        self.label.setText(status.word)
        self.label.setToolTip(status.reason)
        self.label.setStyleSheet(LOCK_STYLES[status.state])
        self.view.set_lock(status)

    def replay_at(self, rows: np.ndarray, events: Sequence[Event], fraction: float | None) -> None:
        """A replay as of the play position: its rows, and the lock from its events (all of
        them again when their number changed, so a seek back says what it said then)."""
        self.series.set(rows)
        if len(events) != self._events_seen:
            self._events_seen = len(events)
            self.lock.reset("replay: before the run's first event")
            self.lock.set_rows(rows)
            for e in events:
                self.lock.event(e)
            self.show_lock(fraction)
        else:
            self.lock.set_rows(rows)
        for e in events:
            bandwidth = bandwidth_setting(e)
            if bandwidth is not None:
                self.bandwidth_Hz = bandwidth

    def model_value(self) -> ModelValue | None:
        """The model along the run's voltage history at the newest locked update (None
        before the first): the value the track view's readout compares with."""
        row = self.series.newest_locked()
        if row is None:
            return None
        return ModelValue(
            float(row["dc_V"]),
            "model along the run's voltage history",
            float(row["model_freq_Hz"]),
            "the dashpot integrated through the run",
            float("nan"),
        )

    def tick(self, fraction: float | None) -> None:
        """The track view, and Fig. 3's tracked curve when new rows arrived."""
        self.view.update_from(self.series, self.bandwidth_Hz, fraction)
        if self.series.version != self._drift_version:
            self._drift_version = self.series.version
            self.drift.set_track(self.series.rows, self._end_mass_kg(), self.view.source.text())
