"""The task progress line: done of planned, elapsed, and the time left at the mean rate."""

from __future__ import annotations

import io

from labrig.progress import TaskProgress


class _Tty(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_the_eta_is_the_mean_time_per_task_times_the_tasks_left() -> None:
    now = [100.0]
    bar = TaskProgress(10, "cells", stream=_Tty(), clock=lambda: now[0])
    assert bar.eta_s() is None and "~? s left" in bar.line()
    now[0] = 112.0
    bar.step()
    bar.step()
    bar.step()  # 3 done in 12 s: 4 s each, 7 left
    assert bar.eta_s() == 28.0
    line = bar.line()
    assert "3/10 cells" in line and "12 s elapsed" in line and "~28 s left" in line
    now[0] = 100.0 + 3 * 3600
    assert "3 h 00 min elapsed" in bar.line()


def test_into_a_log_a_plain_line_at_most_every_interval_and_at_the_end() -> None:
    """Not a terminal (a campaign's log file): no carriage returns, a line when it starts,
    then at most one per `log_every_s`, and always one for the last task."""
    now = [0.0]
    stream = io.StringIO()
    bar = TaskProgress(5, "cells", stream=stream, clock=lambda: now[0], log_every_s=30.0)
    bar.draw("starting Dask")
    for t in (10.0, 20.0, 35.0, 40.0, 50.0):
        now[0] = t
        bar.step()
    bar.close()
    lines = stream.getvalue().splitlines()
    assert "\r" not in stream.getvalue()
    assert lines == [
        "0/5 cells, 0 s elapsed, time left unknown yet (starting Dask)",
        "3/5 cells, 35 s elapsed, ~23 s left",
        "5/5 cells, 50 s elapsed, ~0 s left",
    ]


def test_an_empty_batch_writes_nothing_into_a_log() -> None:
    stream = io.StringIO()
    bar = TaskProgress(0, stream=stream)
    bar.draw()
    bar.close()
    assert stream.getvalue() == ""
