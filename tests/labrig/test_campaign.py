"""Campaigns: loading, the dry run against the bench's limits, a run and its summary."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest

from labrig.bench.config import shipped_config
from labrig.bench.instruments import open_bench
from labrig.campaign import dry_run, load_campaign, run_campaign
from labrig.cli import main
from labrig.models import ConfigError
from tests.toml_cases import leaf_keys, replace_line, wrong_kind

SHIPPED = shipped_config("campaigns/li2021.toml")


def write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "c.toml"
    path.write_text(text)
    return path


QUICK = """
name = "quick"
[defaults]
ac_V = 20
start_hz = 225
stop_hz = 260
mode = "uniform"
points = 6
[defaults.settle]
min_s = 0.05
min_cycles = 5
ring_constants = 1.0
max_s = 0.3
[defaults.integrate]
min_s = 0.1
max_s = 0.2
[[sweep]]
dc_V = 1150
[[sweep]]
dc_V = 2150
ac_V = 30
"""


def test_the_shipped_campaign_is_the_papers_protocol() -> None:
    c = load_campaign(SHIPPED)
    assert [s.dc_V for s in c.sweeps] == [1150.0, 2150.0, 3150.0]
    assert {(s.ac_V, s.start_hz, s.stop_hz) for s in c.sweeps} == {(150.0, 1.0, 500.0)}


def test_sweeps_take_defaults_and_override_them(tmp_path) -> None:
    c = load_campaign(write(tmp_path, QUICK))
    assert [s.ac_V for s in c.sweeps] == [20.0, 30.0]
    assert c.sweeps[0].settle.min_s == 0.05 and c.sweeps[1].integrate.max_s == 0.2


@pytest.mark.parametrize(
    ("edit", "needle"),
    [
        (lambda t: t + "\n[limits]\nmax_hv_V = 20000\n", "cannot change the bench"),
        (lambda t: t.replace("dc_V = 1150", "dc_V = -5"), "sweep[0].dc_V = -5"),
        (lambda t: t.replace("points = 6", "pionts = 6"), "sweep[0].pionts: unknown key"),
        (lambda t: t.replace('mode = "uniform"', 'mode = "smart"'), "sweep[0].mode = 'smart'"),
        (lambda t: t.replace('name = "quick"', 'name = "../evil"'), "name = '../evil'"),
    ],
)
def test_bad_campaigns_are_refused_with_one_line(tmp_path, edit, needle) -> None:
    with pytest.raises(ConfigError) as info:
        load_campaign(write(tmp_path, edit(QUICK)))
    assert needle in str(info.value) and "\n" not in str(info.value)


def test_dry_run_checks_each_sweep_against_the_bench(sim_config, tmp_path) -> None:
    bench = open_bench(sim_config)
    try:
        plan = dry_run(load_campaign(SHIPPED), bench)
        assert all(p.problem is None and p.estimated_s > 1 for p in plan)
        too_high = load_campaign(write(tmp_path, QUICK.replace("dc_V = 2150", "dc_V = 4990")))
        problems = [p.problem for p in dry_run(too_high, bench)]
        assert problems[0] is None and "exceeds the bench limit" in problems[1]
    finally:
        bench.close()


def test_cli_refuses_a_campaign_beyond_the_limits_and_writes_nothing(capsys, tmp_path) -> None:
    path = write(tmp_path, QUICK.replace("dc_V = 2150", "dc_V = 4990"))
    out = tmp_path / "rec"
    assert main(["campaign", str(path), "--sim", "--out", str(out)]) == 2
    assert "exceed the bench's limits; nothing was run" in capsys.readouterr().err
    assert not out.exists()


def test_a_run_writes_sessions_and_a_summary(sim_config, tmp_path) -> None:
    folder = tmp_path / "quick-run"
    result = run_campaign(load_campaign(write(tmp_path, QUICK)), sim_config, folder)
    assert result.stopped_early is None and len(result.outcomes) == 2
    names = {p.name for p in folder.iterdir()}
    assert {
        "campaign.toml",
        "summary.csv",
        "summary.md",
        "fig3-resonance-stiffness.png",
        "fig4-response.png",
        "sweep-01-1150V.h5",
        "sweep-02-2150V.h5",
    } <= names
    rows = list(csv.DictReader((folder / "summary.csv").read_text(encoding="utf-8").splitlines()))
    assert [float(r["dc_V"]) for r in rows] == [1150.0, 2150.0]
    for r in rows:
        assert abs(float(r["resonance_Hz"]) - float(r["model_resonance_Hz"])) < 0.5
    assert "| 2150 |" in (folder / "summary.md").read_text()


def test_check_config(capsys, tmp_path) -> None:
    files = [
        str(shipped_config(n))
        for n in (
            "sim.toml",
            "bench.toml",
            "sim-grpc.toml",
            "campaigns/li2021.toml",
            "actuators/li2021.toml",
        )
    ]
    assert main(["check-config", *files]) == 0
    assert capsys.readouterr().out.count(": ok (") == 5
    bad = write(tmp_path, QUICK.replace("points = 6", "points = 1"))
    assert main(["check-config", str(bad)]) == 2
    captured = capsys.readouterr()
    err = captured.err
    assert len(err.strip().splitlines()) == 1 and "sweep[0].points = 1" in err
    assert captured.out == ""
    assert main(["check-config", str(write(tmp_path, "x = 1\n"))]) == 2


SHIPPED_KEYS = leaf_keys(SHIPPED.read_text())


@pytest.mark.parametrize(
    ("line", "dotted", "key", "value"), SHIPPED_KEYS, ids=[k[1] for k in SHIPPED_KEYS]
)
def test_every_campaign_key_refuses_a_value_of_the_wrong_kind(
    tmp_path, line, dotted, key, value
) -> None:
    text = replace_line(SHIPPED.read_text(), line, f"{key} = {wrong_kind(value)}")
    with pytest.raises(ConfigError) as info:
        load_campaign(write(tmp_path, text))
    message = str(info.value)
    # a [defaults] value is reported where it is used: in the first sweep that takes it
    where = dotted.replace("defaults.", "sweep[0].")
    assert f"{where} = " in message and "\n" not in message


def test_an_interrupted_campaign_still_writes_its_summary(
    sim_config, tmp_path, monkeypatch
) -> None:
    import labrig.campaign as campaign_module

    real = campaign_module.run_sweep
    calls = {"n": 0}

    def second_sweep_interrupted(*args, **kwargs):
        calls["n"] += 1
        if calls["n"] == 2:
            raise KeyboardInterrupt
        return real(*args, **kwargs)

    monkeypatch.setattr(campaign_module, "run_sweep", second_sweep_interrupted)
    folder = tmp_path / "interrupted"
    with pytest.raises(KeyboardInterrupt):
        run_campaign(load_campaign(write(tmp_path, QUICK)), sim_config, folder)
    text = (folder / "summary.md").read_text()
    assert "| 1150 |" in text and "Stopped early" in text


def test_the_dry_run_plans_the_real_bench_without_touching_hardware(capsys) -> None:
    # configs/bench.toml names the nidaqmx backend; this machine has no NI driver
    assert (
        main(["campaign", str(SHIPPED), "--config", str(shipped_config("bench.toml")), "--dry-run"])
        == 0
    )
    out = capsys.readouterr().out
    assert "3 sweeps" in out and out.count("  ok") == 3


def test_a_campaign_with_a_tracking_run(sim_config, tmp_path) -> None:
    text = QUICK.replace("[[sweep]]\ndc_V = 2150\nac_V = 30\n", "") + (
        "[[track]]\nac_V = 150\nsteps = [1150]\nhold_s = 2\nbandwidth_Hz = 1\n"
    )
    campaign = load_campaign(write(tmp_path, text))
    assert len(campaign.sweeps) == 1 and len(campaign.tracks) == 1
    folder = tmp_path / "with-track"
    result = run_campaign(campaign, sim_config, folder)
    assert result.stopped_early is None and len(result.tracks) == 1
    assert {"track-01.h5", "track-01-fig3.png"} <= {p.name for p in folder.iterdir()}
    summary = (folder / "summary.md").read_text()
    assert "## Tracking runs" in summary and "| 1150 | hold |" in summary


@pytest.mark.parametrize(
    ("track", "message"),
    [
        ("ac_V = 150\n", "exactly one programme"),
        ('ac_V = 150\nramp = "1000:2000@20"\nsteps = [1000]\n', "exactly one programme"),
        ('ac_V = 150\nramp = "1000:2000@20"\nbandwith_Hz = 1\n', "unknown key"),
        ('ac_V = 150\nramp = "1000:2000@20"\non_lock_loss = "panic"\n', "on_lock_loss"),
    ],
)
def test_bad_tracking_tables_are_one_line_errors(tmp_path, track, message) -> None:
    with pytest.raises(ConfigError, match=message):
        load_campaign(write(tmp_path, QUICK + "[[track]]\n" + track))


def test_the_shipped_campaign_on_the_virtual_bench_ends_without_a_warning(
    tmp_path, sim_config
) -> None:
    """The first thing a new user runs must not cry wolf: the 1 Hz points (ten cycles of
    settling asked, capped at settle.max_s = 5 s) used to warn "not settled" on every
    sweep without two estimates ever being compared. The plant's truth is the oracle: its
    1 Hz response is quasi-static (f_r ≈ 243 Hz, transient τ = Q/(πf_r) ≈ 13 ms) and the
    creeping level is removed by the lock-in's trend, so there is nothing to warn about."""
    result = run_campaign(load_campaign(SHIPPED), sim_config, tmp_path / "c")
    assert [o.result.exit_status for o in result.outcomes] == ["success"] * 3
    assert [o.warnings for o in result.outcomes] == [()] * 3
    assert all(o.fit_status == "ok" for o in result.outcomes)
    assert "## Warnings" not in (tmp_path / "c" / "summary.md").read_text()
