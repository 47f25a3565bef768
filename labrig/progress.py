"""A console progress bar fed by the record stream: points done and the time left."""

from __future__ import annotations

import sys
import time
from collections import Counter
from collections.abc import Callable, Sequence
from typing import TextIO

from labrig.session.records import Point, Record, SessionStart, TrackUpdate


class ProgressBar:
    """Redraws one line on a terminal; prints nothing when the stream is not a terminal."""

    def __init__(self, stream: TextIO | None = None, width: int = 30) -> None:
        self.stream = stream or sys.stderr
        self.width = width
        self.enabled = self.stream.isatty()
        self._planned = 0
        self._done = 0
        self._t0 = time.monotonic()
        self._estimate = 0.0

    def __call__(self, record: Record) -> None:
        if isinstance(record, SessionStart):
            # a new run (a campaign's next sweep): count and time from zero again
            self._planned, self._estimate = record.planned_points, record.estimated_s
            self._done = 0
            self._t0 = time.monotonic()
        elif isinstance(record, Point):
            self._done += 1
            self._draw(record)
        elif isinstance(record, TrackUpdate):
            self._done += 1
            if self._done % 10 == 0:
                self._draw_track(record)

    def eta_s(self) -> float:
        elapsed = time.monotonic() - self._t0
        left = max(self._planned - self._done, 0)
        return elapsed / self._done * left if self._done else self._estimate

    def _draw(self, point: Point) -> None:
        if not self.enabled:
            return
        total = max(self._planned, self._done)
        filled = round(self.width * self._done / total)
        bar = "#" * filled + "." * (self.width - filled)
        self.stream.write(
            f"\r[{bar}] {self._done}/{total} points  {point.frequency_Hz:8.2f} Hz  "
            f"{point.amplitude_m * 1e6:9.3f} µm  ~{self.eta_s():5.0f} s left "
        )
        self.stream.flush()

    def _draw_track(self, update: TrackUpdate) -> None:
        if not self.enabled:
            return
        state = "locked" if update.locked else "searching"
        self.stream.write(
            f"\r{update.time_s:7.1f} s  {update.dc_V:7.0f} V  {update.freq_Hz:9.3f} Hz  "
            f"Q {update.q:5.1f}  {state:<9} "
        )
        self.stream.flush()

    def close(self) -> None:
        if self.enabled:
            self.stream.write("\n")
            self.stream.flush()


class TaskProgress:
    """Tasks done of planned and the time left, for batches of independent computations.

    Without `costs` the time left is the mean time per finished task times the tasks left.
    That misleads when the tasks differ by orders of magnitude and the long ones run first
    (the compare map: 15 s reference sweeps first, millisecond formulas last, so it said
    "20 min left" a minute before the end). With `costs`, one (group, hint in s) per planned
    task, the tasks left are weighed: each by the mean compute time of its group's finished
    tasks, or, for a group none of whose tasks has finished, by its hint scaled by how the
    finished tasks' times compared with their hints; and the work left is converted to wall
    time at the rate the finished work took (so the workers' parallelism is measured, not
    assumed). It says "?" until the first task is done.

    On a terminal it redraws one line. Into a file or a pipe (a scripted campaign's log) it
    writes a plain line at most every `log_every_s` and one when the last task ends, so a
    long run's log shows where it is without growing by a line per task.
    """

    def __init__(self, total: int, label: str = "tasks", stream: TextIO | None = None,
                 width: int = 30, clock: Callable[[], float] = time.monotonic,
                 log_every_s: float = 30.0,
                 costs: Sequence[tuple[str, float]] | None = None) -> None:
        self.stream = stream or sys.stderr
        self.width = width
        self.tty = self.stream.isatty()
        self.total = int(total) if costs is None else len(costs)
        self.label = label
        self.done = 0
        self.log_every_s = float(log_every_s)
        self._clock = clock
        self._t0 = clock()
        self._logged_at: float | None = None
        self._drawn = False
        self._pending: Counter[str] = Counter(group for group, _ in costs or ())
        self._hint_s = {group: float(hint) for group, hint in costs or ()}
        self._measured: dict[str, list[float]] = {}

    def eta_s(self) -> float | None:
        """Seconds left (None before the first task ends)."""
        if self.done == 0:
            return None
        elapsed = self._clock() - self._t0
        work_s = sum(sum(v) for v in self._measured.values())
        if not self._hint_s or work_s <= 0:
            return elapsed / self.done * max(self.total - self.done, 0)
        hinted = sum(self._hint_s[g] * len(v) for g, v in self._measured.items())
        scale = work_s / hinted if hinted > 0 else 1.0
        left_s = sum(n * (sum(self._measured[g]) / len(self._measured[g]) if g in self._measured
                          else self._hint_s[g] * scale)
                     for g, n in self._pending.items() if n > 0)
        return left_s * elapsed / work_s

    def line(self, note: str = "") -> str:
        total = max(self.total, self.done, 1)
        filled = round(self.width * self.done / total)
        bar = "#" * filled + "." * (self.width - filled)
        eta = self.eta_s()
        left = "~? s left" if eta is None else f"~{_duration(eta)} left"
        elapsed = _duration(self._clock() - self._t0)
        return f"[{bar}] {self.done}/{self.total} {self.label}  {elapsed} elapsed  {left}  {note}"

    def step(self, note: str = "", group: str | None = None,
             seconds: float | None = None) -> None:
        """One task done: of `group` (one of `costs`), computed in `seconds`."""
        self.done += 1
        if group is not None and group in self._hint_s:
            self._pending[group] -= 1
            if seconds is not None:
                self._measured.setdefault(group, []).append(max(float(seconds), 0.0))
        self.draw(note)

    def draw(self, note: str = "") -> None:
        if self.tty:
            self.stream.write("\r" + self.line(note)[:150].ljust(150))
            self.stream.flush()
            self._drawn = True
            return
        now = self._clock()
        last = self.done >= self.total > 0
        due = self._logged_at is None or now - self._logged_at >= self.log_every_s
        if self.total > 0 and (due or last):
            self.stream.write(self._log_line(note) + "\n")
            self.stream.flush()
            self._logged_at = now

    def _log_line(self, note: str) -> str:
        eta = self.eta_s()
        left = "time left unknown yet" if eta is None else f"~{_duration(eta)} left"
        return (f"{self.done}/{self.total} {self.label}, {_duration(self._clock() - self._t0)} "
                f"elapsed, {left}" + (f" ({note})" if note else ""))

    def close(self) -> None:
        """End the line (nothing if the bar was never drawn)."""
        if self.tty and self._drawn:
            self.stream.write("\n")
            self.stream.flush()


def _duration(seconds: float) -> str:
    """5 s, 3 min 20 s, 1 h 05 min."""
    s = max(0, round(seconds))
    if s < 60:
        return f"{s} s"
    if s < 3600:
        return f"{s // 60} min {s % 60:02d} s"
    return f"{s // 3600} h {s % 3600 // 60:02d} min"
