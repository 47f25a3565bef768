"""The frame interval stretches while drawing takes more than its share of a core.

The acquisition thread needs the interpreter too (the GIL): a Qt thread that draws flat
out starves it, and the output's write-ahead runs dry. `FramePacer` measures the Qt
thread's CPU time over each second of frames and lengthens the timer's interval (up to
`SLOWEST_FRAME_MS`) while the share is above `DRAW_DUTY`, shortening it back below.
"""

from __future__ import annotations

import time

from PySide6.QtCore import QTimer

#: The frame interval grows up to this when drawing takes more than its share of a core.
SLOWEST_FRAME_MS = 250
#: The share of one core the Qt thread may use for drawing.
DRAW_DUTY = 0.4


class FramePacer:
    """Call `frame()` once a frame; it adjusts `timer`'s interval once a second."""

    def __init__(self, timer: QTimer, fastest_ms: int) -> None:
        self.timer = timer
        self.fastest_ms = fastest_ms
        self._wall, self._cpu = time.monotonic(), time.thread_time()

    def frame(self) -> None:
        now, cpu = time.monotonic(), time.thread_time()
        wall = now - self._wall
        if wall < 1.0:
            return
        duty = (cpu - self._cpu) / wall
        self._wall, self._cpu = now, cpu
        interval = self.timer.interval()
        if duty > DRAW_DUTY:
            interval = min(SLOWEST_FRAME_MS, round(interval * 1.5))
        elif duty < 0.6 * DRAW_DUTY:
            interval = max(self.fastest_ms, round(interval / 1.25))
        if interval != self.timer.interval():
            self.timer.setInterval(interval)
