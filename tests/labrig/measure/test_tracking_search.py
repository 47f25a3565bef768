"""Tracking a film the model does not know: the acquisition started where the user says
(`start_hz`), and the coarse search when nothing is near the prediction. The oracle is the
virtual plant's own truth (drivers.sim.plant: its resonance along the run), never the
tracker's numbers; the plant's film is a hidden draw made stiffer so that its resonance is
beyond the band about the model's prediction."""

from __future__ import annotations

import itertools
import math
import re
from pathlib import Path

import numpy as np
import pytest

from labrig.bench.config import load_bench
from labrig.bench.instruments import Bench, open_bench
from labrig.identify.toml_text import replace_values
from labrig.identify.virtual_experiment import hidden_bench
from labrig.measure.programme import steps
from labrig.measure.track_run import plan_start, run_track
from labrig.measure.tracking import TrackSettings
from tests.labrig.fast_bench import FAST_RATE_HZ

DC_V = 2000.0
AC_V = 100.0
#: the hidden film's mu_alpha is scaled by this: its resonance moves ≈ 33 Hz above the model's
STIFFER = 1.5


def settings(**kw: object) -> TrackSettings:
    base: dict[str, object] = dict(ac_V=AC_V, programme=steps([DC_V], 3.0, 2000.0))
    base.update(kw)
    return TrackSettings(**base)  # type: ignore[arg-type]


def far_config(folder: Path) -> Path:
    """A bench file (5 kS/s) whose plant holds a hidden film made `STIFFER` in mu_alpha."""
    config, _, hidden, truth = hidden_bench(folder, seed=7, sample_rate_Hz=FAST_RATE_HZ)
    hidden.write_text(
        replace_values(
            hidden.read_text(encoding="utf-8"),
            "material",
            {"mu_alpha_Pa": truth.mu_alpha_Pa * STIFFER},
        ),
        encoding="utf-8",
    )
    return config


@pytest.fixture
def far_bench(tmp_path: Path):
    """A factory of virtual benches whose plant holds a stiffer hidden film (5 kS/s)."""
    config = far_config(tmp_path)
    opened: list[Bench] = []

    def make(faults: tuple[tuple[str, float], ...] = ()) -> Bench:
        bench = open_bench(load_bench(config), faults=faults)
        opened.append(bench)
        return bench

    yield make
    for bench in opened:
        bench.close()


def plant_and_model_hz(bench: Bench) -> tuple[float, float]:
    """(the plant's true f_r at the run's voltage, the model's prediction there)."""
    assert bench.plant is not None
    true_hz = bench.plant.true_resonance_Hz(bench.plant.time_s, DC_V, AC_V)
    return true_hz, plan_start(bench, settings()).freq_hz


def test_the_hidden_film_is_beyond_the_band_about_the_model(far_bench) -> None:
    true_hz, model_hz = plant_and_model_hz(far_bench())
    assert true_hz - model_hz > 1.5 * settings().band_Hz


def test_without_a_search_the_far_film_cannot_be_acquired(far_bench, tmp_path) -> None:
    bench = far_bench()
    outcome = run_track(bench, settings(search_span_Hz=0.0), tmp_path / "s.h5")
    assert outcome.result.exit_status == "failed"
    assert "could not acquire" in outcome.result.reason
    assert bench.daq.last_ao_V == 0.0


def test_start_hz_near_the_plant_locks_and_follows_it(far_bench, tmp_path) -> None:
    bench = far_bench()
    true_hz, model_hz = plant_and_model_hz(bench)
    start = round(true_hz + 2.0)  # a sweep's f_r: near, not exact
    outcome = run_track(
        bench, settings(start_hz=float(start), search_span_Hz=0.0), tmp_path / "s.h5"
    )
    assert outcome.result.exit_status == "success", outcome.result.reason
    assert bench.daq.last_ao_V == 0.0
    rows = outcome.rows
    locked = rows["locked"]
    assert locked.sum() > 0.8 * 3.0 / outcome.window_s
    err = rows["freq_Hz"][locked] - outcome.truth_Hz[locked]
    assert np.sqrt(np.mean(err**2)) < 0.05  # the plant's truth, as on a film the model knows
    # the band: the model's course shifted to the start, and the loop stayed inside it
    band = settings().band_Hz
    centre = rows["model_freq_Hz"] + (start - model_hz)
    assert np.all(np.abs(rows["freq_Hz"] - centre) <= band + 1e-9)
    assert np.all(np.abs(rows["freq_Hz"][locked] - rows["model_freq_Hz"][locked]) > band)
    first = next(m for _, k, m in outcome_events(outcome) if k == "info")
    assert f"{start:.2f} Hz as asked" in first


def outcome_events(outcome) -> list[tuple[float, str, str]]:
    return [(e.time_s, e.kind, e.message) for e in outcome.events]


def test_without_a_start_the_search_finds_the_far_film_and_locks(far_bench, tmp_path) -> None:
    bench = far_bench()
    _, model_hz = plant_and_model_hz(bench)
    outcome = run_track(bench, settings(), tmp_path / "s.h5")
    assert outcome.result.exit_status == "success", outcome.result.reason
    assert bench.daq.last_ao_V == 0.0
    messages = [m for _, k, m in outcome_events(outcome) if k == "info"]
    assert any("searching" in m for m in messages)
    assert any("search found" in m for m in messages)
    assert not any(
        "nothing found" in m
        for m in messages[messages.index(next(m for m in messages if "search found" in m)) :]
    )  # one search, then a normal acquisition
    rows = outcome.rows
    locked = rows["locked"]
    assert locked.sum() > 0.8 * 3.0 / outcome.window_s
    err = rows["freq_Hz"][locked] - outcome.truth_Hz[locked]
    assert np.sqrt(np.mean(err**2)) < 0.05  # the plant's truth
    assert np.all(np.abs(rows["freq_Hz"][locked] - model_hz) > settings().band_Hz)


def test_no_resonance_in_the_search_range_fails_in_one_line_at_0_V(far_bench, tmp_path) -> None:
    """The search stops short of the plant's resonance (a span of 20 Hz, the film ≈ 33 Hz
    away, beyond the last search point): the response only rises towards the range's edge,
    so there is no peak; it fails, saying where it looked, and the drive ends at 0 V."""
    bench = far_bench()
    true_hz, model_hz = plant_and_model_hz(bench)
    span = 20.0
    assert true_hz - model_hz > span + 0.4 * model_hz / 10.0  # beyond the last search step
    outcome = run_track(bench, settings(search_span_Hz=span), tmp_path / "s.h5")
    assert outcome.result.exit_status == "failed"
    reason = outcome.result.reason
    assert "\n" not in reason and "no resonance between" in reason
    assert bench.daq.last_ao_V == 0.0


def test_a_dark_laser_during_the_search_fails_at_0_V(far_bench, tmp_path) -> None:
    bench = far_bench(faults=(("laser-alarm", 4.0),))
    outcome = run_track(bench, settings(), tmp_path / "s.h5")
    assert any("searching" in e.message for e in outcome.events)  # the fault hit the search
    assert outcome.result.exit_status in ("failed", "aborted")
    assert "\n" not in outcome.result.reason and "laser" in outcome.result.reason.lower()
    assert bench.daq.last_ao_V == 0.0


def test_the_search_span_is_cut_to_what_the_guard_allows(sim_bench) -> None:
    """Oracle: the guard's own check (the slew 2πf·Φ_AC and the current C·slew, limits from
    sim.toml) at the cut span's top frequency passes and just above it is refused."""
    from labrig.bench.safety import GuardViolation
    from labrig.measure.track_run import within_guard

    bench = sim_bench()
    wide = settings(ac_V=400.0, search_span_Hz=2000.0)
    start_hz = plan_start(bench, wide).freq_hz
    cut = within_guard(bench, wide, start_hz)
    assert wide.band_Hz < cut.search_span_Hz < 2000.0
    bench.guard.check_setpoint(DC_V, 400.0, start_hz + cut.search_span_Hz)
    with pytest.raises(GuardViolation):
        bench.guard.check_setpoint(DC_V, 400.0, start_hz + cut.search_span_Hz + 1.0)
    assert within_guard(bench, settings(), start_hz) == settings()  # 100 Hz at 100 V: allowed


def test_the_cli_start_hz_tracks_the_far_film(tmp_path, capsys) -> None:
    """`labrig track --start-Hz`: the JSON's rms error is against the plant's truth."""
    import json

    from labrig.cli import main

    config = far_config(tmp_path)
    bench = open_bench(load_bench(config))
    try:
        true_hz, _ = plant_and_model_hz(bench)
    finally:
        bench.close()
    args = [
        "track",
        "--config",
        str(config),
        "--ac-V",
        "100",
        "--steps",
        "2000",
        "--hold-s",
        "3",
        "--start-Hz",
        f"{true_hz + 2:.1f}",
        "--search-span-Hz",
        "0",
        "--out",
        str(tmp_path / "t.h5"),
        "--json",
    ]
    assert main(args) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["exit_status"] == "success"
    assert summary["tracking_error_rms_Hz"] < 0.05
    (rep,) = summary["resonance_at"]
    assert abs(rep["resonance_Hz"] - true_hz) < 1.0  # at the end of the hold (creep ≪ 1 Hz)
    with pytest.raises(SystemExit) as refused:
        main([*args[:-3], "--start-Hz", "-5", "--out", str(tmp_path / "u.h5")])
    assert refused.value.code == 2
    assert "--start-Hz" in capsys.readouterr().err
    assert main([*args[:-5], "--search-span-Hz", "-1", "--out", str(tmp_path / "v.h5")]) == 2
    assert "search_span_Hz" in capsys.readouterr().err
    assert not (tmp_path / "u.h5").exists() and not (tmp_path / "v.h5").exists()


def test_once_locked_the_band_follows_the_measured_resonance(far_bench, tmp_path) -> None:
    """A start 10 Hz below the plant and a 12 Hz band: the lock at the plant's f_r recentres
    the band there, so when the plant's resonance jumps +8 Hz (the `resonance-jump` fault)
    the re-acquisition reaches it: a band left about the start would end at start + 12 Hz,
    2 Hz above the old f_r. Oracle: the plant's truth after the jump."""
    bench = far_bench(faults=(("resonance-jump", 6.0),))
    true_hz, _ = plant_and_model_hz(bench)
    s = settings(
        programme=steps([DC_V], 6.0, 2000.0),
        start_hz=true_hz - 10.0,
        band_Hz=12.0,
        search_span_Hz=0.0,
    )
    outcome = run_track(bench, s, tmp_path / "s.h5")
    assert outcome.result.exit_status == "success", outcome.result.reason
    rows, truth = outcome.rows, outcome.truth_Hz
    jumped = truth > true_hz + 5.0
    settled = rows["time_s"] > rows["time_s"][jumped][0] + 1.0  # the loop's 1 Hz transient
    after = rows["locked"] & jumped & settled  # locked on the jumped resonance
    assert after.sum() > 10
    assert np.all(rows["freq_Hz"][after] > true_hz - 10.0 + 12.0)  # beyond the start's band
    err = rows["freq_Hz"][after] - truth[after]
    assert np.sqrt(np.mean(err**2)) < 0.1
    assert bench.daq.last_ao_V == 0.0


def test_determinism_a_searched_run_replays_exactly(far_bench, tmp_path) -> None:
    """Determinism only (the same plan code on the recorded blocks): the search, its
    recentred band and the lock are re-run from the recording and give the same /track."""
    from labrig.replay import replay_track
    from labrig.session.store import open_session

    path = tmp_path / "s.h5"
    outcome = run_track(far_bench(), settings(), path)
    assert outcome.result.exit_status == "success"
    session = open_session(path)
    replayed = replay_track(session)
    assert len(replayed) == len(session.track)
    np.testing.assert_array_equal([r.freq_Hz for r in replayed], session.track["freq_Hz"])


def _block_frequency_hz(block, fs: float) -> float:
    """The drive's frequency in one block, from its own samples (rising zero crossings of
    drive − mean, linearly interpolated): the signal the plant was driven with."""
    x = block.drive_V - np.mean(block.drive_V)
    i = np.flatnonzero((x[:-1] < 0) & (x[1:] >= 0))
    if i.size < 3:
        return float("nan")
    t = i + x[i] / (x[i] - x[i + 1])
    return float((i.size - 1) / ((t[-1] - t[0]) / fs))


def test_the_search_scans_its_range_about_the_prediction_in_steps_of_0p4_linewidths(
    far_bench, tmp_path
) -> None:
    """The coarse search's design (TrackPlan._begin_search): from the prediction, a grid of
    0.4 linewidths f/Q (Q the plan's) over ±band_Hz, widened up to ±search_span_Hz. Read
    from the drive signal itself (each dwell's frequency from its own samples), on a search
    that cannot succeed (span = band = 20 Hz, the film ≈ 33 Hz away): one pass, symmetric
    about the prediction, evenly spaced by 0.4 f/Q, holding every grid point within ±20 Hz
    and none beyond. Every event of the run lies inside it in time (seconds of the run,
    not samples)."""
    bench = far_bench()
    _, model_hz = plant_and_model_hz(bench)
    q = plan_start(bench, settings()).q
    fs = bench.sample_rate_Hz
    span = 20.0
    blocks: list[tuple[float, float]] = []
    outcome = run_track(
        bench,
        settings(search_span_Hz=span),
        tmp_path / "s.h5",
        block_sinks=[lambda b: blocks.append((b.stop_index / fs, _block_frequency_hz(b, fs)))],
    )
    assert outcome.result.exit_status == "failed"
    (begun,) = [e for e in outcome.events if "searching" in e.message]
    assert not any("widening" in e.message for e in outcome.events)  # one pass held them all
    end_s = outcome.samples / fs
    assert all(0.0 <= e.time_s <= end_s for e in outcome.events)
    # the dwells after the search began: runs of at least two blocks at one frequency (to
    # 0.05 Hz; a block in which the drive moved between two dwells is neither)
    dwells: list[float] = []
    after = [f for t, f in blocks if t > begun.time_s + 0.2]
    for f, g in itertools.pairwise(after):
        if abs(f - g) < 0.05 and (not dwells or abs(f - dwells[-1]) > 0.05):
            dwells.append(f)
    step = 0.4 * model_hz / q
    k = math.floor(span / step)
    assert len(dwells) == 2 * k + 1
    scanned = np.sort(dwells)
    np.testing.assert_allclose(np.diff(scanned), step, rtol=0.02)
    assert float(np.mean(scanned)) == pytest.approx(model_hz, abs=0.5)
    assert scanned[0] - step < model_hz - span < scanned[0]
    assert scanned[-1] < model_hz + span < scanned[-1] + step
    # the failure names the range it scanned: the lowest and highest dwell
    where = re.search(r"no resonance between ([\d.]+) and ([\d.]+) Hz", outcome.result.reason)
    assert where, outcome.result.reason
    assert float(where[1]) == pytest.approx(scanned[0], abs=0.1)
    assert float(where[2]) == pytest.approx(scanned[-1], abs=0.1)


def test_a_search_span_below_the_band_still_searches_the_band(far_bench, tmp_path) -> None:
    """search_span_Hz = 0.5 (> 0, below band_Hz): a search runs over the band itself (the
    span is at least the band), so a film beyond it fails as "no resonance between", not as
    an acquisition that never searched."""
    outcome = run_track(far_bench(), settings(search_span_Hz=0.5), tmp_path / "s.h5")
    assert outcome.result.exit_status == "failed"
    assert "no resonance between" in outcome.result.reason
    assert any("searching" in e.message for e in outcome.events)
