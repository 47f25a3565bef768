"""`labrig init [DIR]`: a lab folder to edit; then the commands find its bench.toml."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from labrig.bench.config import load_bench
from labrig.cli import main
from labrig.commands.init import COPIES
from labrig.configs import shipped_file


def listing(root: Path) -> dict[str, bytes | None]:
    return {p.relative_to(root).as_posix(): (p.read_bytes() if p.is_file() else None)
            for p in sorted(root.rglob("*"))}


def test_init_sim_writes_a_virtual_bench_lab_folder(tmp_path: Path, capsys) -> None:
    folder = tmp_path / "my läb"
    assert main(["init", "--sim", str(folder)]) == 0
    assert set(listing(folder)) == {
        "bench.toml", "actuators", "campaigns", "recordings", *(name for name, _ in COPIES)}
    for name, shipped in COPIES:  # copies to edit, byte for byte the shipped files
        assert (folder / name).read_bytes() == shipped_file(shipped).read_bytes()
    config = load_bench(folder / "bench.toml")
    assert config.backend == "sim"
    assert config.actuator_path == (folder / "actuators" / "li2021.toml").resolve()
    assert "virtual-bench lab folder" in capsys.readouterr().err


def test_init_json_lists_what_it_wrote(tmp_path: Path, capsys) -> None:
    assert main(["init", "--sim", "--json", str(tmp_path / "lab")]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["sim"] is True and report["folder"] == str(tmp_path / "lab")
    assert report["files"] == sorted(listing(tmp_path / "lab"))


def test_init_writes_the_bench_template_with_its_questions(tmp_path: Path) -> None:
    folder = tmp_path / "lab"
    folder.mkdir()  # an empty folder is fine
    assert main(["init", str(folder)]) == 0
    text = (folder / "bench.toml").read_text(encoding="utf-8")
    assert text.endswith(shipped_file("bench.toml").read_text(encoding="utf-8"))
    for question in ("name in NI MAX", "20/20C or 20/20C-HS", "analog scaling",
                     "calibrated HV probe", "labrig doctor"):
        assert question in text
    config = load_bench(folder / "bench.toml")  # the comments keep it a valid bench file
    assert config.backend == "nidaqmx"
    assert config.actuator_path == (folder / "actuators" / "li2021.toml").resolve()


def test_init_refuses_a_folder_that_is_not_empty(tmp_path: Path, capsys) -> None:
    folder = tmp_path / "lab"
    folder.mkdir()
    (folder / "bench.toml").write_text("mine\n", encoding="utf-8")
    before = listing(folder)
    assert main(["init", "--sim", str(folder)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "is not empty" in err and str(folder) in err
    assert listing(folder) == before
    assert [p.name for p in tmp_path.iterdir()] == ["lab"]  # no staging folder left


@pytest.mark.parametrize(
    ("target", "needle"),
    [("missing/lab", "does not exist"), ("a-file", "is a file")],
)
def test_init_refuses_where_no_folder_can_be(
    tmp_path: Path, capsys, target: str, needle: str
) -> None:
    (tmp_path / "a-file").write_text("x", encoding="utf-8")
    before = listing(tmp_path)
    assert main(["init", str(tmp_path / target)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and needle in err
    assert listing(tmp_path) == before


@pytest.fixture
def sim_lab(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    folder = tmp_path / "lab"
    assert main(["init", "--sim", str(folder)]) == 0
    monkeypatch.chdir(folder)
    return folder


def test_a_command_in_a_lab_folder_uses_and_names_its_bench_file(sim_lab: Path, capsys) -> None:
    capsys.readouterr()
    assert main(["campaign", "campaigns/li2021.toml", "--dry-run"]) == 0
    err = capsys.readouterr().err
    assert f"labrig: bench file {sim_lab / 'bench.toml'} (the current folder)" in err


def test_a_bench_file_in_two_places_stops_a_command(
    sim_lab: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys
) -> None:
    other = tmp_path / "other"
    assert main(["init", "--sim", str(other)]) == 0
    monkeypatch.setenv("LABRIG_HOME", str(other))
    capsys.readouterr()
    assert main(["campaign", "campaigns/li2021.toml", "--dry-run"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "found in two places" in err


def test_labrig_home_naming_a_file_stops_a_command(
    sim_lab: Path, monkeypatch: pytest.MonkeyPatch, capsys
) -> None:
    monkeypatch.setenv("LABRIG_HOME", str(sim_lab / "bench.toml"))
    capsys.readouterr()
    assert main(["campaign", "campaigns/li2021.toml", "--dry-run"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "LABRIG_HOME" in err and "is a file" in err


def test_a_read_only_recordings_folder_is_refused_before_any_voltage(
    sim_lab: Path, capsys
) -> None:
    """The lab's recordings/ made unwritable (a read-only folder; as root, where
    permissions do not stop anyone, a link to /proc, where nobody creates a file)."""
    recordings = sim_lab / "recordings"
    recordings.rmdir()
    if os.geteuid() == 0:
        recordings.symlink_to("/proc")
    else:
        recordings.mkdir()
        recordings.chmod(0o555)
    capsys.readouterr()
    code = main(["sweep", "--dc-V", "2150", "--ac-V", "150", "--start-Hz", "200",
                 "--stop-Hz", "300", "--points", "5"])
    err = capsys.readouterr().err
    assert code == 2
    assert [line for line in err.splitlines() if "error" in line] == [
        line for line in err.splitlines() if line.startswith("labrig sweep: error:")]
    assert "cannot write there" in err and str(recordings) in err
    assert not list(sim_lab.rglob("*.h5"))
