"""A refit between the voltage steps of one tracking run (labrig.measure.track_run's
`RefitBetweenSteps`), with a stand-in for the refit's worker that answers after a stated
number of blocks: the programme waits at the hold's end with the DC held (the HV monitor
and the plant's own drive are the oracle, not the plan's numbers), the loop keeps tracking
(a row every window), the next step's band is centred where the refit says, a failed or
contradicting refit changes nothing but a warning, and the replay does the same.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import labrig.measure.track_run as track_run
from labrig.measure.programme import steps
from labrig.measure.track_run import RunRecord, StepRefit, run_track, track_array
from labrig.measure.tracking import TrackSettings
from labrig.models import ConfigError
from labrig.replay import replay_track
from labrig.session.store import open_session

LEVELS_V = (1000.0, 2000.0)
HOLD_S = 3.0
#: the stand-in's answer comes this many blocks after it was asked
ANSWER_BLOCKS = 25


class FakeRefits:
    """A `StepRefits` whose answer (`offsets`, or a failure) comes after `after` polls."""

    def __init__(
        self, offsets: dict[float, float] | None, after: int | None = ANSWER_BLOCKS
    ) -> None:
        self.offsets = offsets
        self.after = after
        self.blocks = 0
        self.rows_seen = 0
        self.asked: list[str] = []
        self._countdown: int | None = None
        self.closed = False

    def block(self, hv_V: np.ndarray, displacement_m: np.ndarray) -> None:
        self.blocks += 1

    def rows(self, rows: np.ndarray) -> None:
        self.rows_seen += rows.size

    def submit(self, label: str) -> None:
        self.asked.append(label)
        self._countdown = self.after

    def poll(self) -> StepRefit | None:
        if self._countdown is None:
            return None
        if self._countdown > 0:
            self._countdown -= 1
            return None
        self._countdown = None
        if self.offsets is None:
            return StepRefit(None, "refit failed (stand-in); the previous film stays", True, 0.1)
        return StepRefit(dict(self.offsets), "refit (stand-in)", False, 0.1)

    def close(self) -> None:
        self.closed = True


def _settings(**kw: object) -> TrackSettings:
    base: dict[str, object] = dict(
        ac_V=100.0, programme=steps(list(LEVELS_V), HOLD_S, 2000.0), refit_each_step=True
    )
    base.update(kw)
    return TrackSettings(**base)  # type: ignore[arg-type]


def _run(bench, tmp_path: Path, fake: FakeRefits, **kw: object):
    seen: list[RunRecord] = []

    def refits_for(record: RunRecord):
        seen.append(record)
        return fake, "tracking: refit after each step's hold (stand-in)"

    outcome = run_track(bench, _settings(**kw), tmp_path / "r.h5", refits_for=refits_for)
    return outcome, seen


def _settings_events(outcome, key: str) -> list[tuple[float, str]]:
    return [
        (e.time_s, e.message.partition("=")[2])
        for e in outcome.events
        if e.kind == "setting" and e.message.startswith(f"{key}=")
    ]


def test_the_programme_waits_at_the_holds_end_with_the_dc_held(sim_bench, tmp_path) -> None:
    bench = sim_bench()
    model_offset = {1000.0: 0.0, 2000.0: 0.3}  # the stand-in's band offsets
    fake = FakeRefits(model_offset)
    outcome, seen = _run(bench, tmp_path, fake)
    assert outcome.result.exit_status == "success", outcome.result.reason
    assert fake.asked == ["after 1000 V"] and fake.closed
    assert seen[0].voltages_V == LEVELS_V and fake.rows_seen > 0
    held = _settings_events(outcome, "programme_held")
    assert [v for _, v in held] == ["1", "0"]
    (t_hold, _), (t_release, _) = held
    block_s = bench.block_size / bench.sample_rate_Hz
    # asked min(REFIT_LEAD_S, half the hold) before the hold's end: the wait is the rest
    lead_s = min(track_run.REFIT_LEAD_S, HOLD_S / 2)
    # (±3 blocks: the answer is polled a block after it is due; hold and release apply
    # from the next block)
    assert t_release - t_hold == pytest.approx(ANSWER_BLOCKS * block_s - lead_s, abs=3 * block_s)
    # oracle: the HV monitor in /raw over the held blocks is the first step's DC
    session = open_session(outcome.path)
    fs = session.sample_rate_Hz
    hv = session.raw["hv_monitor_V"][int(t_hold * fs) : int(t_release * fs)]
    assert np.mean(hv) == pytest.approx(LEVELS_V[0], abs=5.0)
    # the acquisition never waited: a locked row every window while held
    rows = outcome.rows[(outcome.rows["time_s"] > t_hold) & (outcome.rows["time_s"] < t_release)]
    assert rows.size >= (t_release - t_hold) / outcome.window_s - 2
    assert np.all(rows["locked"]) and np.max(np.diff(rows["time_s"])) <= 1.01 * outcome.window_s
    # the hold at 1000 V lasted its programme time plus the wait (the plant's own clock)
    at_first = outcome.rows[np.abs(outcome.rows["dc_V"] - LEVELS_V[0]) < 2.0]
    span = at_first["time_s"][-1] - at_first["time_s"][0]
    assert span >= HOLD_S + (t_release - t_hold) - 2 * block_s
    # the next step's band: centred where the refit said, from the release on
    offsets = _settings_events(outcome, "band_offset_Hz")
    assert offsets and float(offsets[-1][1]) == model_offset[2000.0]
    assert offsets[-1][0] == pytest.approx(t_release)
    assert outcome.refit_wait_s == pytest.approx(t_release - t_hold)
    assert outcome.summary()["refits"] == ["refit (stand-in)"]


def test_the_replay_does_the_same(sim_bench, tmp_path) -> None:
    """Determinism: the recorded "setting" events make the replay wait and shift alike."""
    outcome, _ = _run(sim_bench(), tmp_path, FakeRefits({1000.0: 0.0, 2000.0: 0.3}))
    again = track_array(replay_track(open_session(outcome.path)))
    assert again.size == outcome.rows.size
    assert np.array_equal(again["freq_Hz"], outcome.rows["freq_Hz"])
    assert np.array_equal(again["dc_V"], outcome.rows["dc_V"])


def test_a_failed_refit_keeps_the_band_with_one_warning(sim_bench, tmp_path) -> None:
    outcome, _ = _run(sim_bench(), tmp_path, FakeRefits(None))
    assert outcome.result.exit_status == "success"
    warnings = [e.message for e in outcome.events if e.kind == "warning"]
    assert warnings == ["tracking: refit failed (stand-in); the previous film stays"]
    assert not _settings_events(outcome, "band_offset_Hz")
    assert [v for _, v in _settings_events(outcome, "programme_held")] == ["1", "0"]


def test_a_refit_that_contradicts_the_lock_is_not_used(sim_bench, tmp_path) -> None:
    """The stand-in puts f_r at the locked voltage 8 Hz (0.4 band) off the loop's."""
    outcome, _ = _run(sim_bench(), tmp_path, FakeRefits({1000.0: 8.0, 2000.0: 8.0}))
    assert outcome.result.exit_status == "success"
    warnings = [e.message for e in outcome.events if e.kind == "warning"]
    assert len(warnings) == 1 and "not used" in warnings[0] and "1000 V" in warnings[0]
    assert not _settings_events(outcome, "band_offset_Hz")
    assert outcome.refits[0].failed


def test_a_refit_that_takes_too_long_releases_the_programme(
    sim_bench, tmp_path, monkeypatch
) -> None:
    monkeypatch.setattr(track_run, "REFIT_WAIT_S", 0.0)
    outcome, _ = _run(sim_bench(), tmp_path, FakeRefits({1000.0: 0.0, 2000.0: 0.3}, after=10**6))
    assert outcome.result.exit_status == "success"
    warnings = [e.message for e in outcome.events if e.kind == "warning"]
    assert len(warnings) == 1 and "still running" in warnings[0]
    assert outcome.refits == ()


def test_a_ramp_cannot_refit_between_steps(sim_bench, tmp_path) -> None:
    from labrig.measure.programme import ramp

    with pytest.raises(ConfigError, match="needs steps or a list"):
        run_track(
            sim_bench(),
            _settings(programme=ramp(1000.0, 2000.0, 100.0)),
            tmp_path / "r.h5",
            refits_for=lambda r: (FakeRefits(None), ""),
        )
    assert not (tmp_path / "r.h5").exists()


def test_refit_each_step_needs_a_refit_set_up(sim_bench, tmp_path) -> None:
    with pytest.raises(ConfigError, match="no refit was set up"):
        run_track(sim_bench(), _settings(), tmp_path / "r.h5")
    assert not (tmp_path / "r.h5").exists()


def test_the_setting_is_recorded_and_read_back() -> None:
    """Wiring: `settings_table` records `refit_each_step` as TOML and reads it back."""
    from labrig.measure.tracking import Start, read_track_table, settings_table
    from labrig.models.config_reader import ConfigReader

    s = _settings()
    text = settings_table(s, Start(240.0, 10.0, "small-signal", 0.05), 2)
    assert "refit_each_step = true" in text
    back, _, _ = read_track_table(ConfigReader.parse(text, "<r>").table("track"), 2000.0)
    assert back.refit_each_step is True and back == s
