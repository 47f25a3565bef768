"""The task progress line: done of planned, elapsed, and the time left at the mean rate."""

from __future__ import annotations

import io

import pytest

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


def test_with_costs_the_tasks_left_are_weighed_by_their_group() -> None:
    """The compare map's shape: a few long tasks first, many millisecond ones last. Two
    workers finish two 10 s tasks in 10 s of wall time: 2 long tasks are left (10 s each,
    their group's mean) and 100 short ones (never run yet: their 1 ms hint, rescaled by the
    finished tasks' time against their hints, 20 s / 20 s); 20.1 s of work at the measured
    rate of 10 s wall per 20 s of work is 10.05 s. The plain mean rate would say
    10 s / 2 × 102 = 510 s."""
    now = [0.0]
    costs = [("long", 10.0)] * 4 + [("short", 1e-3)] * 100
    bar = TaskProgress(0, "tasks", stream=_Tty(), clock=lambda: now[0], costs=costs)
    assert bar.total == 104
    now[0] = 10.0
    bar.step("a", "long", 10.0)
    bar.step("b", "long", 10.0)
    assert bar.eta_s() == pytest.approx(10.05)
    # The first short tasks take 4 ms each: their own mean replaces the hint.
    bar.step("c", "short", 4e-3)
    bar.step("d", "short", 4e-3)
    work_s = 20.0 + 8e-3
    assert bar.eta_s() == pytest.approx((2 * 10.0 + 98 * 4e-3) * 10.0 / work_s)
