"""Where a command finds bench.toml: --config, --sim, the current folder, LABRIG_HOME, the
user config folder; two found is refused, none found is the shipped virtual bench.

The conftest points XDG_CONFIG_HOME at an empty folder and unsets LABRIG_HOME per test.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

from labrig.bench import lab_folder
from labrig.bench.lab_folder import choose_bench, user_cache_folder, user_config_folder
from labrig.configs import shipped_file
from labrig.models.errors import ConfigError


def lab(folder: Path) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "bench.toml").write_text("# a bench\n", encoding="utf-8")
    (folder / "recordings").mkdir(exist_ok=True)
    return folder


@pytest.fixture
def elsewhere(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """An empty current folder."""
    here = tmp_path / "shell here"
    here.mkdir()
    monkeypatch.chdir(here)
    return here


def test_no_bench_file_anywhere_is_the_shipped_virtual_bench(elsewhere: Path) -> None:
    choice = choose_bench(None, sim=False)
    assert choice.path == shipped_file("sim.toml")
    assert choice.lab is None
    assert "virtual bench" in choice.line() and "labrig init" in choice.line()
    assert choice.recordings == Path("recordings")


def test_the_current_folder_is_a_lab_folder(elsewhere: Path) -> None:
    lab(elsewhere)
    choice = choose_bench(None, sim=False)
    assert choice.path == elsewhere / "bench.toml"
    assert choice.line() == f"labrig: bench file {elsewhere / 'bench.toml'} (the current folder)"
    assert choice.recordings == elsewhere.resolve() / "recordings"


def test_labrig_home_names_the_lab_folder(
    elsewhere: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    home = lab(tmp_path / "läb hôme")
    monkeypatch.setenv("LABRIG_HOME", str(home))
    choice = choose_bench(None, sim=False)
    assert (choice.path, choice.how) == (home / "bench.toml", "LABRIG_HOME")
    assert choice.recordings == home.resolve() / "recordings"


def test_the_user_config_folder_is_searched_last(elsewhere: Path) -> None:
    home = lab(user_config_folder())
    choice = choose_bench(None, sim=False)
    assert (choice.path, choice.how) == (home / "bench.toml", "the user config folder")


def test_a_bench_file_in_two_places_is_refused(
    elsewhere: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    lab(elsewhere)
    home = lab(tmp_path / "home")
    monkeypatch.setenv("LABRIG_HOME", str(home))
    with pytest.raises(ConfigError, match="found in two places") as err:
        choose_bench(None, sim=False)
    assert str(elsewhere / "bench.toml") in str(err.value)
    assert str(home / "bench.toml") in str(err.value)
    assert "\n" not in str(err.value)


def test_labrig_home_at_the_current_folder_is_one_place(
    elsewhere: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    lab(elsewhere)
    monkeypatch.setenv("LABRIG_HOME", str(elsewhere))
    assert choose_bench(None, sim=False).path == elsewhere / "bench.toml"


@pytest.mark.parametrize(
    ("make", "needle"),
    [
        (lambda p: p, "no such lab folder"),
        (lambda p: (p.write_text("x"), p)[1], "is a file; it must name a lab folder"),
    ],
    ids=["missing", "a-file"],
)
def test_a_bad_labrig_home_is_one_line(
    elsewhere: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, make, needle: str
) -> None:
    target = make(tmp_path / "home")
    monkeypatch.setenv("LABRIG_HOME", str(target))
    with pytest.raises(ConfigError, match=needle) as err:
        choose_bench(None, sim=False)
    assert "LABRIG_HOME" in str(err.value) and "\n" not in str(err.value)


def test_an_unreadable_labrig_home_is_one_line(
    elsewhere: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Permissions do not stop root (this suite may run as root), so the listing's
    PermissionError is raised by a stand-in for os.listdir: this checks the message."""
    home = lab(tmp_path / "home")
    real = os.listdir

    def listdir(path: os.PathLike | str = ".") -> list[str]:
        if Path(path) == home:
            raise PermissionError(13, "Permission denied")
        return real(path)

    monkeypatch.setattr(lab_folder.os, "listdir", listdir)
    monkeypatch.setenv("LABRIG_HOME", str(home))
    with pytest.raises(ConfigError, match="cannot read the lab folder \\(Permission denied\\)"):
        choose_bench(None, sim=False)


def test_config_and_sim_need_no_search(
    elsewhere: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """--config and --sim win over a lab folder, even a refused one (two places)."""
    lab(elsewhere)
    monkeypatch.setenv("LABRIG_HOME", str(lab(tmp_path / "home")))
    assert choose_bench(None, sim=True).path == shipped_file("sim.toml")
    chosen = choose_bench(tmp_path / "home" / "bench.toml", sim=False)
    assert chosen.how == "--config" and chosen.lab == tmp_path / "home"


def test_the_user_folders_follow_xdg_on_linux(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("XDG_CONFIG_HOME", str(tmp_path / "c"))
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "k"))
    if sys.platform != "linux":
        pytest.skip("platformdirs' XDG folders are Linux's")
    assert user_config_folder() == tmp_path / "c" / "labrig"
    assert user_cache_folder() == tmp_path / "k" / "labrig"


def test_matplotlib_goes_to_the_cache_unless_the_user_has_its_folder(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """matplotlib makes ~/.config/matplotlib at import: labrig points it at the cache
    folder, except where the user keeps their own (their matplotlibrc stays in force)."""
    if sys.platform != "linux":
        pytest.skip("matplotlib's config folder on Linux")
    monkeypatch.setenv("XDG_CONFIG_HOME", str(tmp_path / "c"))
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "k"))
    monkeypatch.delenv("MPLCONFIGDIR", raising=False)
    lab_folder.keep_matplotlib_in_the_cache()
    assert os.environ["MPLCONFIGDIR"] == str(tmp_path / "k" / "labrig" / "matplotlib")
    monkeypatch.delenv("MPLCONFIGDIR")
    (tmp_path / "c" / "matplotlib").mkdir(parents=True)
    lab_folder.keep_matplotlib_in_the_cache()
    assert "MPLCONFIGDIR" not in os.environ
    monkeypatch.setenv("MPLCONFIGDIR", str(tmp_path / "mine"))
    lab_folder.keep_matplotlib_in_the_cache()
    assert os.environ["MPLCONFIGDIR"] == str(tmp_path / "mine")
