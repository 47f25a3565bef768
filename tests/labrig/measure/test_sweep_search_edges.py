"""Each edge of an adaptive sweep's window has its own search span, cut by its own limit.

Oracles: the guard's own verdict (and the sample rate's fs/8) at the cut spans' ends, the
lock-in's lowest frequency in closed form (two periods in the longest window), a synthetic
SDOF resonator with a stated resonance, and the virtual plant's own truth on a film the
model does not know (its resonance ≈ 35 Hz above the model's).
"""

from __future__ import annotations

from pathlib import Path

import pytest

from labrig.bench.config import load_bench
from labrig.bench.instruments import plan_bench
from labrig.measure.measurement import sweep_text
from labrig.measure.sweep import Resonator, SweepSettings, adaptive_plan
from labrig.measure.sweep_config import read_sweep
from labrig.measure.sweep_limits import allowed_at, within_search_limits
from labrig.models import ConfigError
from labrig.models.config_reader import ConfigReader
from tests.labrig.measure.test_sweep import TRUE, _fit, run
from tests.labrig.measure.test_sweep_search import _truth_sweep
from tests.labrig.measure.test_tracking_search import far_config

#: The synthetic resonator's window: entirely above its resonance (241.7 Hz).
ABOVE = (280.0, 330.0)


def _top_hz(bench, settings: SweepSettings) -> float:
    """The highest allowed drive frequency, by the guard and fs/8, stepped in 0.01 Hz from
    the window's top (independent of the bisection under test)."""
    f = settings.stop_hz
    while allowed_at(bench, settings, f + 0.01):
        f += 0.01
    return f


def test_a_window_at_the_top_limit_keeps_its_search_below(tmp_path: Path) -> None:
    """The high edge's span is cut to nothing by the top limit; the low edge's is not."""
    bench = plan_bench(load_bench(far_config(tmp_path)))
    try:
        probe = SweepSettings(2000.0, 100.0, 290.0, 600.0, mode="adaptive")
        top = _top_hz(bench, probe)
        assert top == pytest.approx(bench.sample_rate_Hz / 8, abs=0.02)  # fs/8 binds here
        s = SweepSettings(2000.0, 100.0, 290.0, top, mode="adaptive", search_span_hz=100.0)
        cut = within_search_limits(bench, s)
        assert cut.search_span_hz < 0.02
        assert cut.search_span_low_hz == 100.0  # 190 Hz is allowed and above the floor
        assert allowed_at(bench, s, s.start_hz - cut.search_span_low_hz)
    finally:
        bench.close()


def test_the_low_span_is_cut_at_the_lock_ins_lowest_frequency(tmp_path: Path) -> None:
    bench = plan_bench(load_bench(far_config(tmp_path)))
    try:
        s = SweepSettings(2000.0, 100.0, 30.0, 290.0, mode="adaptive", search_span_hz=100.0)
        cut = within_search_limits(bench, s)
        floor = 2.0 / s.integrate.max_s  # two periods of f in the longest window
        assert cut.search_span_low_hz == pytest.approx(s.start_hz - floor, abs=1e-6)
        assert cut.search_span_hz == 100.0  # 390 Hz is allowed
    finally:
        bench.close()


def test_a_given_low_span_is_cut_by_its_own_limit_only(tmp_path: Path) -> None:
    bench = plan_bench(load_bench(far_config(tmp_path)))
    try:
        s = SweepSettings(
            2000.0,
            100.0,
            200.0,
            290.0,
            mode="adaptive",
            search_span_hz=20.0,
            search_span_low_hz=150.0,
        )
        cut = within_search_limits(bench, s)
        assert (cut.search_span_hz, cut.search_span_low_hz) == (20.0, 150.0)
    finally:
        bench.close()


def test_the_plan_searches_below_with_the_low_span_alone() -> None:
    s = SweepSettings(
        2150, 150, *ABOVE, mode="adaptive", search_span_hz=0.0, search_span_low_hz=100.0
    )
    points = run(adaptive_plan(s, Resonator(300.0, 25.0)))
    assert min(p.frequency_Hz for p in points) < ABOVE[0]
    assert _fit(points).resonance_Hz == pytest.approx(TRUE.resonance_hz, abs=0.05)


def test_without_a_low_span_one_span_serves_both_edges_as_before() -> None:
    """A session recorded before the spans were separate: its one span (here cut to 0 by
    the top limit) served both edges, and its replay searches nothing below either."""
    s = SweepSettings(2150, 150, *ABOVE, mode="adaptive", search_span_hz=0.0)
    assert s.span_beyond("low") == 0.0
    points = run(adaptive_plan(s, Resonator(300.0, 25.0)))
    assert min(p.frequency_Hz for p in points) >= ABOVE[0]


def test_both_spans_are_recorded_and_an_old_record_reads_as_one_span() -> None:
    """Wiring: `sweep_text` records both spans and `read_sweep` reads them back; a recorded
    table with one span only keeps it for the low edge."""
    s = SweepSettings(
        2150, 150, 200.0, 290.0, mode="adaptive", search_span_hz=0.0, search_span_low_hz=37.5
    )
    text = sweep_text(s)
    assert "search_span_low_hz = 37.5" in text
    assert read_sweep(ConfigReader.parse(text, "<r>").table("sweep"), recorded=True) == s
    old = (
        "[sweep]\ndc_V = 2150.0\nac_V = 150.0\nstart_hz = 1.0\nstop_hz = 500.0\n"
        'mode = "adaptive"\nsearch_span_hz = 12.5\n'
    )
    read = read_sweep(ConfigReader.parse(old, "old.h5 [sweep]").table("sweep"), recorded=True)
    assert read.search_span_low_hz is None and read.span_beyond("low") == 12.5


@pytest.mark.parametrize("value", [-1, 1e6])
def test_a_bad_low_span_is_one_line(value: float) -> None:
    text = (
        f"[sweep]\ndc_V = 1000\nac_V = 100\nstart_hz = 1\nstop_hz = 500\n"
        f"search_span_low_hz = {value}\n"
    )
    with pytest.raises(ConfigError) as err:
        read_sweep(ConfigReader.parse(text, "s.toml").table("sweep"))
    message = str(err.value)
    assert "\n" not in message and "s.toml" in message and "search_span_low_hz" in message
    assert "must be 0" in message


def test_the_far_film_below_a_window_at_the_top_limit_is_found(tmp_path: Path) -> None:
    """Plant truth: a window from above the film's resonance up to fs/8 (no room above)
    searches down to the resonance and fits it within 0.2 Hz of the plant's own."""
    config = far_config(tmp_path)
    s = SweepSettings(2000.0, 100.0, 290.0, 625.0, mode="adaptive")
    outcome, truth, model_hz = _truth_sweep(config, s, tmp_path / "top.h5")
    assert outcome.settings.search_span_hz < 0.02  # nothing above: fs/8
    assert outcome.fit is not None and truth is not None, outcome.fit_error
    assert truth < s.start_hz and truth - model_hz > 20.0
    assert outcome.fit.resonance_Hz == pytest.approx(truth, abs=0.2)
