"""Scripted GUI: the script format is checked in full, and the shipped acceptance script
restarts after an emergency stop (the issue's "must show")."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from labrig.gui.script import load_script
from labrig.models import ConfigError

ROOT = Path(__file__).resolve().parents[2]
SCRIPT = ROOT / "configs" / "gui-scripts" / "estop-and-restart.toml"
KEYS = {
    "action",
    "t_s",
    "hv_measured_V",
    "hv_indicator",
    "run_state",
    "status",
    "message",
    "start_enabled",
    "last_exit_status",
    "track_locked",
    "lock_fraction",
}


def test_the_shipped_script_reads() -> None:
    script = load_script(SCRIPT)
    assert [a.do for a in script.actions][-6:] == [
        "wait",
        "estop",
        "acknowledge",
        "start",
        "wait_idle",
        "quit",
    ]


@pytest.mark.parametrize(
    ("text", "says"),
    [
        ('[[action]]\ndo = "jump"\n', "must be one of"),
        ('[[action]]\ndo = "wait"\n', "seconds is missing"),
        ('[[action]]\ndo = "wait"\nseconds = 1\nuntil = "never"\n', "until"),
        ('[[action]]\ndo = "set"\ncontrol = "DC"\n', "value is missing"),
        ('[[action]]\ndo = "start"\ncolour = "red"\n', "unknown key"),
        ('[[action]]\ndo = "screenshot"\nname = "a/b.png"\n', "without folders"),
        ("", "action is missing"),
    ],
)
def test_a_bad_script_is_one_line_naming_the_action(tmp_path: Path, text: str, says: str) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(ConfigError, match=says) as exc:
        load_script(path)
    assert str(path) in str(exc.value) and "\n" not in str(exc.value)


def test_an_unknown_control_is_refused_before_anything_runs(tmp_path: Path, capsys) -> None:
    from labrig.cli import main

    path = tmp_path / "s.toml"
    path.write_text('[[action]]\ndo = "set"\ncontrol = "warp drive"\nvalue = 9\n', "utf-8")
    code = main(["gui", "--sim", "--script", str(path), "--report", str(tmp_path / "r.json")])
    assert code == 2
    err = capsys.readouterr().err
    assert "warp drive" in err and "DC voltage" in err  # it lists the labels there are
    assert not (tmp_path / "r.json").exists()


def test_restart_after_an_emergency_stop(tmp_path: Path) -> None:
    """The shipped script through `labrig gui --sim --script`, its virtual clock at half
    real time.

    At real time the card needs the acquisition thread back within its 0.5 s write-ahead
    (decision 0014). A CI worker on 2 cores beside another worker's multi-process tests
    sometimes starved it past that: the second sweep met an output underrun and failed,
    safely (0 V, ramped). The same starvation fails the revision before the suspected
    change too (3 of 3 runs beside two busy processes), so it is the test's margin, not a
    regression. At half speed the margin is 1 s of wall time and the demand half: 4 of 4
    runs passed beside two busy processes at a load average of 15. The margin under load
    at real time is the GUI soak benchmark's to measure.
    """
    from labrig.cli import main

    report = tmp_path / "R.json"
    code = main(
        ["gui", "--sim", "--speed", "0.5", "--script", str(SCRIPT), "--report", str(report)]
    )
    entries = json.loads(report.read_text(encoding="utf-8"))["actions"]
    assert all(set(e) >= KEYS for e in entries)
    estop = next(e for e in entries if e["action"] == "estop")
    assert estop["hv_below_20V_after_s"] is not None and estop["hv_below_20V_after_s"] < 0.1
    starts = [e for e in entries if e["action"] == "start"]
    assert len(starts) == 2
    assert all(e["run_state"] not in ("idle", "emergency stop") for e in starts)
    # no start was refused (a stopped sweep's own "fit refused: 1 points" is a true line)
    refusals = ("start refused", "cannot start", "refused by the safety guard")
    assert not any(r in e["message"] for e in entries for r in refusals)
    assert entries[-1]["last_exit_status"] == "success"
    assert code == 0


TRACK_SCRIPT = ROOT / "configs" / "gui-scripts" / "track-ramp.toml"


def test_the_shipped_track_script_names_the_track_tabs_controls(
    make_window, tmp_path: Path
) -> None:
    from labrig.gui.script_runner import check_script

    script = load_script(TRACK_SCRIPT)
    assert script.actions[0].do == "mode" and script.actions[0].value == "track"
    assert any(a.do == "wait" and a.until == "locked" for a in script.actions)
    window = make_window(speed=None)
    check_script(window, script, tmp_path)  # every `set` finds its control on the Track tab
    # without the `mode` action the same controls are not on the Sweep tab: refused
    sweep_only = tmp_path / "s.toml"
    sweep_only.write_text('[[action]]\ndo = "set"\ncontrol = "ramp rate"\nvalue = 5\n', "utf-8")
    with pytest.raises(ConfigError, match=r"action\[0\] \(set\).*ramp rate"):
        check_script(window, load_script(sweep_only), tmp_path)
