"""Voltage programmes: shapes, timing, report points and refusals."""

from __future__ import annotations

import pytest

from labrig.measure.programme import dwell_list, parse_list, parse_ramp, parse_steps_text, steps
from labrig.models.errors import ConfigError


def test_a_ramp_up_and_down_and_its_report_voltages() -> None:
    p = parse_ramp("1000:4000@20", shape="updown")
    assert p.duration_s == pytest.approx(300.0)
    assert p.dc_at(0.0) == 1000.0 and p.dc_at(75.0) == pytest.approx(2500.0)
    assert p.dc_at(150.0) == pytest.approx(4000.0) and p.dc_at(225.0) == pytest.approx(2500.0)
    assert p.dc_at(1e9) == 1000.0
    ups = [r for r in p.reports if r.direction == "up"]
    downs = [r for r in p.reports if r.direction == "down"]
    assert [r.dc_V for r in ups] == [1000.0 + 250.0 * i for i in range(13)]
    assert [r.dc_V for r in downs] == [4000.0 - 250.0 * i for i in range(13)]
    assert ups[1].time_s == pytest.approx(12.5) and downs[1].time_s == pytest.approx(162.5)
    assert parse_ramp("4000:1000@20", shape="down").dc_at(0.0) == 4000.0


def test_steps_move_at_the_bench_rate_and_hold() -> None:
    p = steps([1000.0, 3000.0], hold_s=120.0, ramp_V_per_s=2000.0)
    assert p.duration_s == pytest.approx(120.0 + 1.0 + 120.0)
    assert p.dc_at(120.5) == pytest.approx(2000.0)
    assert [(r.dc_V, r.time_s) for r in p.reports] == [(1000.0, 120.0), (3000.0, 241.0)]


def test_a_dwell_list() -> None:
    p = dwell_list(parse_list("1000@5,2000@10"), ramp_V_per_s=1000.0)
    assert p.duration_s == pytest.approx(5 + 1 + 10)
    assert p.reports[-1].direction == "up"


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda: parse_ramp("1000-4000@20"), "START:STOP@RATE"),
        (lambda: parse_ramp("1000:1000@20"), "must differ"),
        (lambda: parse_ramp("1000:4000@0"), "must be > 0"),
        (lambda: parse_ramp("1000:4000@x"), "not a number"),
        (lambda: parse_list("1000,2000"), "VOLTS@SECONDS"),
        (lambda: dwell_list([(1000.0, 0.0)], 2000.0), "must be > 0 s"),
        (lambda: steps([-5.0], 10.0, 2000.0), ">= 0 V"),
        (lambda: parse_steps_text(""), "separated by commas"),
    ],
)
def test_meaningless_programmes_are_refused_in_one_line(make, message) -> None:
    with pytest.raises(ConfigError, match=message):
        make()
