"""The refit between a tracking run's steps (labrig.identify.step_learning) against the
plant's truth: the hidden film's own small-signal resonance (read from the plant's film
file, which the refit never sees) less the start film's is the band offset a perfect refit
would give. The film is made stiffer in μ_α, ≈ 34 Hz above the model, beyond the band.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from labrig.bench.config import load_bench
from labrig.bench.instruments import open_bench
from labrig.identify.step_learning import StepLearning, _refit, _Setup, offsets_hz
from labrig.measure.programme import steps
from labrig.measure.track_run import TrackOutcome, run_track
from labrig.measure.tracking import TrackSettings
from labrig.models import ConfigError, FullModel, load_actuator, small_signal
from labrig.session.store import open_session
from tests.labrig.measure.test_tracking_search import far_config

AC_V = 100.0
#: a refitted film's band offset is within this of the truth's (the band is ±20 Hz; the
#: tracker's own acquisition then needs no search)
OFFSET_TOL_HZ = 0.5


def _track(
    config: Path,
    path: Path,
    levels: list[float],
    hold_s: float,
    learning: StepLearning | None = None,
) -> TrackOutcome:
    cfg = load_bench(config)
    settings = TrackSettings(
        ac_V=AC_V, programme=steps(levels, hold_s, 2000.0), refit_each_step=learning is not None
    )
    bench = open_bench(cfg)
    try:
        return run_track(
            bench, settings, path, refits_for=learning.refits_for if learning is not None else None
        )
    finally:
        bench.close()


@pytest.fixture(scope="module")
def far(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """(the bench file, one step at 2000 V held 6 s on it): what a user measured before."""
    folder = tmp_path_factory.mktemp("far")
    config = far_config(folder)
    session = folder / "before.h5"
    out = _track(config, session, [2000.0], 6.0)
    assert out.result.exit_status == "success", out.result.reason
    return config, session


def _true_offset(config: Path, dc_V: float) -> float:
    """The hidden film's small-signal f_r less the start film's (the plant's truth)."""
    folder = config.parent
    hidden = load_actuator(folder / "actuators" / "hidden.toml")
    start = load_actuator(folder / "actuators" / "start.toml")
    return (
        small_signal(FullModel(hidden), dc_V).frequency_hz
        - small_signal(FullModel(start), dc_V).frequency_hz
    )


def _setup(learning: StepLearning, session: Path, voltages: tuple[float, ...]) -> tuple:
    s = open_session(session)
    setup = _Setup(
        learning.start,
        learning.present,
        learning.free,
        (),
        voltages,
        s.path,
        s.attrs["config"],
        s.attrs["actuator"],
        s.sample_rate_Hz,
    )
    return setup, s


def test_a_refit_of_the_run_so_far_knows_the_far_film(far) -> None:
    """The run's own record, built in memory as from the file: the refit's offsets at the
    measured voltage and at one not yet measured are within 0.5 Hz of the truth's."""
    config, session = far
    learning = StepLearning.prepare(load_bench(config).actuator_path, [])
    setup, s = _setup(learning, session, (2000.0, 3000.0))
    result, film = _refit(
        setup,
        learning.present,
        [s.raw["hv_monitor_V"]],
        [s.raw["displacement_m"]],
        [s.track],
        "after 2000 V",
    )
    assert not result.failed, result.message
    assert result.offsets_Hz is not None and film is not learning.present
    for v in (2000.0, 3000.0):
        truth = _true_offset(config, v)
        assert truth > 20.0  # beyond the band about the model
        assert result.offsets_Hz[v] == pytest.approx(truth, abs=OFFSET_TOL_HZ)
    assert offsets_hz(learning.start, film, (3000.0,))[3000.0] == result.offsets_Hz[3000.0]


def test_data_that_determine_nothing_keep_the_film_with_one_line(far) -> None:
    config, session = far
    learning = StepLearning.prepare(load_bench(config).actuator_path, [], free=())
    setup, s = _setup(learning, session, (2000.0,))
    result, film = _refit(
        setup,
        learning.present,
        [s.raw["hv_monitor_V"]],
        [s.raw["displacement_m"]],
        [s.track],
        "after 2000 V",
    )
    assert result.failed and result.offsets_Hz is None and film is learning.present
    assert "\n" not in result.message and "previous film stays" in result.message


def test_no_locked_rows_yet_is_a_failed_refit_not_an_error(far) -> None:
    config, session = far
    learning = StepLearning.prepare(load_bench(config).actuator_path, [])
    setup, s = _setup(learning, session, (2000.0,))
    none = s.track[:0]
    result, film = _refit(
        setup,
        learning.present,
        [s.raw["hv_monitor_V"][:100]],
        [s.raw["displacement_m"][:100]],
        [none],
        "after 2000 V",
    )
    assert result.failed and "previous film stays" in result.message
    assert film is learning.present


def test_a_session_given_starts_the_run_at_the_fitted_resonance(far) -> None:
    """Before the run: the film fitted to the session given predicts the resonance at a
    voltage it did not measure within 0.5 Hz of the plant's film."""
    config, session = far
    learning = StepLearning.prepare(load_bench(config).actuator_path, [str(session)])
    assert learning.before is not None and "before the run" in learning.before
    start = load_actuator(config.parent / "actuators" / "start.toml")
    hidden = load_actuator(config.parent / "actuators" / "hidden.toml")
    for v in (1000.0, 3000.0):
        got = learning.start_hz(v)
        assert got is not None
        assert got == pytest.approx(
            small_signal(FullModel(hidden), v).frequency_hz, abs=OFFSET_TOL_HZ
        )
        assert abs(got - small_signal(FullModel(start), v).frequency_hz) > 20.0


def test_a_bad_session_given_is_one_line(tmp_path: Path, far) -> None:
    config, _ = far
    with pytest.raises(ConfigError) as err:
        StepLearning.prepare(load_bench(config).actuator_path, [str(tmp_path / "none.h5")])
    assert "\n" not in str(err.value) and "none.h5" in str(err.value)


def test_a_run_refitted_between_steps_centres_the_next_band_on_the_film(far, tmp_path) -> None:
    """The worker process end to end: the band offset applied for the second step is the
    truth's within 0.5 Hz, the run's acquisition after the first needs no search, and the
    worker has ended with the run."""
    config, _ = far
    learning = StepLearning.prepare(load_bench(config).actuator_path, [])
    made: list = []

    def refits_for(record):
        learner, line = learning.refits_for(record)
        made.append(learner)
        return learner, line

    cfg = load_bench(config)
    settings = TrackSettings(
        ac_V=AC_V, programme=steps([1000.0, 2500.0], 6.0, 2000.0), refit_each_step=True
    )
    bench = open_bench(cfg)
    try:
        out = run_track(bench, settings, tmp_path / "r.h5", refits_for=refits_for)
    finally:
        bench.close()
    assert out.result.exit_status == "success", out.result.reason
    assert len(out.refits) == 1 and not out.refits[0].failed, out.refits[0].message
    shifts = [
        float(e.message.partition("=")[2])
        for e in out.events
        if e.kind == "setting" and e.message.startswith("band_offset_Hz=")
    ]
    assert shifts and shifts[-1] == pytest.approx(_true_offset(config, 2500.0), abs=OFFSET_TOL_HZ)
    assert sum("searching" in e.message for e in out.events) == 1  # the first step's only
    assert not made[0]._process.is_alive()
    # the tracker's own rows at 2500 V against the plant's truth
    at = out.rows["locked"] & (np.abs(out.rows["dc_V"] - 2500.0) < 2.0)
    assert out.truth_Hz is not None
    assert np.max(np.abs(out.rows["freq_Hz"][at] - out.truth_Hz[at])) < 0.2
    assert json.dumps(out.summary()["refits"])


def test_the_command_line_refits_between_steps_and_refuses_a_ramp(far, tmp_path, capsys) -> None:
    """`labrig track --refit-each-step --refit-from`: the run starts at the fitted film's
    resonance (no search: the session given knew it) and refits after the first step; with
    a ramp, one line and exit 2, no file."""
    from labrig.cli import main

    config, session = far
    out = tmp_path / "t.h5"
    args = [
        "track",
        "--config",
        str(config),
        "--ac-V",
        "100",
        "--steps",
        "1000,2000",
        "--hold-s",
        "4",
        "--refit-each-step",
        "--refit-from",
        str(session),
        "--out",
        str(out),
        "--json",
    ]
    assert main(args) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["exit_status"] == "success"
    assert len(summary["refits"]) == 1 and "refit after 1000 V" in summary["refits"][0]
    events = open_session(out).events
    assert not any("searching" in m for _, _, m in events)
    assert "refit_each_step = true" in open_session(out).attrs["config"]
    ramp = [
        "track",
        "--config",
        str(config),
        "--ac-V",
        "100",
        "--ramp",
        "1000:2000@100",
        "--refit-each-step",
        "--out",
        str(tmp_path / "r.h5"),
    ]
    assert main(ramp) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--refit-each-step" in err[0] and "--steps" in err[0]
    assert not (tmp_path / "r.h5").exists()


def test_a_set_without_its_own_scatter_yet_is_left_out() -> None:
    """A hold's first bins have no σ of their own (NaN): such a set is not fitted (the
    least squares' SVD fails on it), the others are."""
    from labrig.identify.datasets import DataSet, History, SessionData
    from labrig.identify.step_learning import finite

    one = np.ones(2)

    def data_set(kind: str, sigma: np.ndarray) -> DataSet:
        return DataSet(kind, "run.h5", one, one, one, one, sigma)

    params = load_actuator(Path(__file__).parents[3] / "configs" / "actuators" / "li2021.toml")
    data = SessionData(
        Path("run.h5"),
        "tracking",
        params,
        History(one, one, None),
        (data_set("f_track", np.array([np.nan, np.nan])), data_set("q", np.array([0.6, 0.6]))),
    )
    assert [s.kind for s in finite(data).datasets] == ["q"]
