"""The adaptive sweep on a film the model does not know: an expected resonance
(`--resonance-Hz`) and the search beyond a window whose largest response is at an edge.

Two oracles, neither the plan's own numbers: a synthetic SDOF resonator with a stated
resonance (closed form, `tests/labrig/measure/test_sweep.py`'s `respond`), and the virtual
plant's own truth (its small-vibration natural frequency, recorded after every block, at
the fit's stated time) on a hidden film made stiffer so that its resonance is ≈ 35 Hz above
the model's.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from labrig.bench.config import load_bench
from labrig.bench.instruments import open_bench, plan_bench
from labrig.measure.measurement import predict, run_sweep, sweep_text
from labrig.measure.sweep import Resonator, SweepSettings, adaptive_plan
from labrig.measure.sweep_config import read_sweep
from labrig.measure.sweep_limits import allowed_at, within_search_limits
from labrig.models import ConfigError
from labrig.models.config_reader import ConfigReader
from tests.labrig.measure.test_sweep import TRUE, _fit, respond, run
from tests.labrig.measure.test_tracking_search import far_config

#: The synthetic resonator's window: entirely below its resonance (241.7 Hz).
BELOW = (150.0, 200.0)


def test_a_window_below_the_resonance_searches_up_to_it() -> None:
    s = SweepSettings(2150, 150, *BELOW, mode="adaptive")
    points = run(adaptive_plan(s, Resonator(180.0, 25.0)))
    beyond = [p for p in points if p.frequency_Hz > BELOW[1]]
    assert beyond, "no point beyond the window"
    assert _fit(points).resonance_Hz == pytest.approx(TRUE.resonance_hz, abs=0.05)


def test_a_window_above_the_resonance_searches_down_to_it() -> None:
    s = SweepSettings(2150, 150, 280.0, 330.0, mode="adaptive")
    points = run(adaptive_plan(s, Resonator(300.0, 25.0)))
    assert min(p.frequency_Hz for p in points) < 280.0
    assert _fit(points).resonance_Hz == pytest.approx(TRUE.resonance_hz, abs=0.05)


def test_without_a_search_span_the_plan_keeps_to_its_window() -> None:
    s = SweepSettings(2150, 150, *BELOW, mode="adaptive", search_span_hz=0.0)
    points = run(adaptive_plan(s, Resonator(180.0, 25.0)))
    assert max(p.frequency_Hz for p in points) <= BELOW[1]


def test_the_search_stops_at_its_span() -> None:
    s = SweepSettings(2150, 150, *BELOW, mode="adaptive", search_span_hz=20.0)
    points = run(adaptive_plan(s, Resonator(180.0, 25.0)))
    assert max(p.frequency_Hz for p in points) <= BELOW[1] + 20.0 + 1e-9


def test_a_peak_inside_the_window_needs_no_search() -> None:
    s = SweepSettings(2150, 150, 200.0, 290.0, mode="adaptive")
    points = run(adaptive_plan(s, TRUE))
    assert all(200.0 <= p.frequency_Hz <= 290.0 for p in points)


def test_a_start_frequency_centres_the_model_cluster() -> None:
    """The plan's dense cluster is at `start_resonance_hz`, not at the resonator it is
    given, when the run passes the start through `planning_resonator`."""
    from labrig.measure.measurement import planning_resonator

    s = SweepSettings(2150, 150, 1.0, 500.0, mode="adaptive", start_resonance_hz=241.0)
    resonator = planning_resonator(s, None)
    assert resonator.resonance_hz == 241.0
    points = run(adaptive_plan(s, resonator))
    near = [p for p in points if abs(p.frequency_Hz - TRUE.resonance_hz) < TRUE.linewidth_hz]
    assert len(near) >= 8
    assert _fit(points).resonance_Hz == pytest.approx(TRUE.resonance_hz, abs=0.05)


def test_the_new_settings_are_recorded_and_read_back() -> None:
    """Wiring: what `sweep_text` records is what `read_sweep` reads (a replay plans alike)."""
    s = SweepSettings(2150, 150, 200.0, 290.0, mode="adaptive", start_resonance_hz=262.5,
                      search_span_hz=40.0)
    doc = ConfigReader.parse(sweep_text(s), "<recorded>")
    assert read_sweep(doc.table("sweep")) == s
    plain = SweepSettings(2150, 150, 200.0, 290.0, mode="adaptive")
    assert read_sweep(ConfigReader.parse(sweep_text(plain), "<r>").table("sweep")) == plain


@pytest.mark.parametrize(
    ("key", "value", "allowed"),
    [
        ("start_resonance_hz", 0, "must be > 0 Hz"),
        ("start_resonance_hz", 600, "inside start_hz"),
        ("search_span_hz", -1, "must be 0"),
        ("search_span_hz", 1e6, "must be 0"),
    ],
)
def test_bad_search_settings_are_one_line(key: str, value: float, allowed: str) -> None:
    text = f"[sweep]\ndc_V = 1000\nac_V = 100\nstart_hz = 1\nstop_hz = 500\n{key} = {value}\n"
    with pytest.raises(ConfigError) as err:
        read_sweep(ConfigReader.parse(text, "s.toml").table("sweep"))
    message = str(err.value)
    assert "\n" not in message and "s.toml" in message and key in message and allowed in message


def test_the_span_is_cut_to_what_the_guard_allows(tmp_path: Path) -> None:
    """Oracle: the guard's own verdict at the cut span's top and just above it."""
    bench = plan_bench(load_bench(far_config(tmp_path)))
    try:
        s = SweepSettings(4000, 150, 200.0, 290.0, mode="adaptive", search_span_hz=5000.0)
        cut = within_search_limits(bench, s)
        assert 0 < cut.search_span_hz < 5000.0
        assert allowed_at(bench, s, s.stop_hz + cut.search_span_hz)
        assert not allowed_at(bench, s, s.stop_hz + cut.search_span_hz + 0.5)
    finally:
        bench.close()


def _truth_sweep(config_path: Path, settings: SweepSettings, path: Path):
    """A sweep on a fresh bench, and the plant's natural frequency at the fit's stated time."""
    bench = open_bench(load_bench(config_path))
    plant = bench.plant
    assert plant is not None
    record: list[tuple[float, float]] = []

    def sink(_block: object) -> None:
        record.append((plant.time_s, plant.natural_frequency_Hz(settings.dc_V, settings.ac_V)))

    try:
        model_hz = predict(bench, settings.dc_V, settings.ac_V)
        outcome = run_sweep(bench, settings, path, block_sinks=[sink])
    finally:
        bench.close()
    assert model_hz is not None
    truth = None
    if outcome.fit is not None and outcome.fit.reference_time_s is not None:
        times, values = np.array(record).T
        truth = float(np.interp(outcome.fit.reference_time_s, times, values))
    return outcome, truth, model_hz.resonance_Hz


def test_a_narrow_window_about_the_model_finds_the_far_film(tmp_path: Path) -> None:
    config = far_config(tmp_path)
    window = dict(dc_V=2000.0, ac_V=100.0, start_hz=200.0, stop_hz=250.0, mode="adaptive")
    blind, _, model_hz = _truth_sweep(
        config, SweepSettings(**window, search_span_hz=0.0), tmp_path / "blind.h5"
    )
    assert blind.fit is None and "edge" in (blind.fit_error or "")
    found, truth, _ = _truth_sweep(config, SweepSettings(**window), tmp_path / "found.h5")
    assert found.fit is not None and truth is not None
    assert truth - model_hz > 20.0  # the film is far from the model
    assert found.fit.resonance_Hz == pytest.approx(truth, abs=0.2)
    assert found.result.exit_status == "success"


def test_a_start_frequency_on_the_far_film(tmp_path: Path) -> None:
    config = far_config(tmp_path)
    settings = SweepSettings(2000.0, 100.0, 200.0, 320.0, mode="adaptive",
                             start_resonance_hz=275.0)
    outcome, truth, _ = _truth_sweep(config, settings, tmp_path / "start.h5")
    assert outcome.fit is not None and truth is not None
    assert outcome.fit.resonance_Hz == pytest.approx(truth, abs=0.2)


def test_determinism_a_searching_sweep_replays_alike(tmp_path: Path) -> None:
    """Determinism, not correctness: the replay re-plans from the recorded settings (the
    cut search span, the start) and must ask for the same points in the same order."""
    from labrig.replay import rerun
    from labrig.session.store import open_session

    config = far_config(tmp_path)
    settings = SweepSettings(2000.0, 100.0, 200.0, 250.0, mode="adaptive",
                             start_resonance_hz=240.0)
    path = tmp_path / "searched.h5"
    outcome, _, _ = _truth_sweep(config, settings, path)
    assert any(p.frequency_Hz > 250.0 for p in outcome.result.points)  # it did search
    original = open_session(path).point_records()
    again = rerun(path)
    assert [p.frequency_Hz for p in again] == [p.frequency_Hz for p in original]


def _model_requests(settings: SweepSettings, resonator: Resonator) -> list[float]:
    """The frequencies the plan asks for as its model cluster, in order."""
    rng = np.random.default_rng(0)
    plan = adaptive_plan(settings, resonator)
    asked: list[float] = []
    try:
        req = next(plan)
        while True:
            if req.reason == "model":
                asked.append(req.freq_hz)
            req = plan.send(respond(req, rng))
    except StopIteration:
        return asked


def test_about_a_given_start_the_cluster_is_measured_from_its_centre_out() -> None:
    start = SweepSettings(2150, 150, 200.0, 290.0, mode="adaptive", start_resonance_hz=241.7)
    centred = _model_requests(start, Resonator(241.7, 25.0))
    distance = [abs(f - 241.7) for f in centred]
    assert distance == sorted(distance) and distance[0] == pytest.approx(0.0)
    plain = _model_requests(SweepSettings(2150, 150, 200.0, 290.0, mode="adaptive"),
                            Resonator(241.7, 25.0))
    assert plain == sorted(plain)  # without a start: low to high


def _requests(settings: SweepSettings, resonator: Resonator) -> list[tuple[str, float]]:
    rng = np.random.default_rng(0)
    plan = adaptive_plan(settings, resonator)
    asked: list[tuple[str, float]] = []
    try:
        req = next(plan)
        while True:
            asked.append((req.reason, req.freq_hz))
            req = plan.send(respond(req, rng))
    except StopIteration:
        return asked


def test_a_peak_far_from_the_plan_is_crossed_twice() -> None:
    """The model's cluster missed the peak (1.4 linewidths off): two refinement rounds at
    interleaved frequencies cross it, so the creep can be told from the shape; a peak
    where the cluster was planned needs one."""
    s = SweepSettings(2150, 150, 1.0, 500.0, mode="adaptive")
    half = 0.5 * TRUE.linewidth_hz
    far = _requests(s, Resonator(TRUE.resonance_hz - 1.4 * 24.17, 10.0))
    near_far = {f for r, f in far if r == "refine" and abs(f - TRUE.resonance_hz) <= half}
    assert len(near_far) >= 10  # more than one round's seven
    close = _requests(s, TRUE)
    near_close = {f for r, f in close if r == "refine" and abs(f - TRUE.resonance_hz) <= half}
    assert len(near_close) <= 7


def test_a_recorded_sweep_table_without_a_search_span_searched_nothing() -> None:
    """A session recorded before the search existed replays without one (0 Hz); a config
    file's sweep table without the key gets the default search."""
    from labrig.measure.sweep_config import read_sweep
    from labrig.models.config_reader import ConfigReader

    text = ('[sweep]\ndc_V = 2150.0\nac_V = 150.0\nstart_hz = 1.0\nstop_hz = 500.0\n'
            'mode = "adaptive"\n')
    recorded = read_sweep(ConfigReader.parse(text, "old.h5 [sweep]").table("sweep"),
                          recorded=True)
    assert recorded.search_span_hz == 0.0
    config = read_sweep(ConfigReader.parse(text, "bench.toml").table("sweep"))
    assert config.search_span_hz == 100.0
