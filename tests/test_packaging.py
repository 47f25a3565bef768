"""The built wheel: what `pip install labrig` puts into site-packages.

Built once per test module from a copy of this checkout's sources (`pip wheel --no-deps`, no
build isolation: the installed setuptools, no download), then read as a zip file. The copy
keeps the build's `build/` and `labrig.egg-info/` out of the checkout, where the egg-info
would shadow the installed metadata (the current folder is on sys.path in the tests).
"""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def wheel(tmp_path_factory: pytest.TempPathFactory) -> zipfile.ZipFile:
    out = tmp_path_factory.mktemp("wheel")
    source = tmp_path_factory.mktemp("source")
    for name in ("pyproject.toml", "README.md"):
        shutil.copy2(ROOT / name, source / name)
    for folder in ("labrig", "drivers", "models", "configs"):
        shutil.copytree(ROOT / folder, source / folder,
                        ignore=shutil.ignore_patterns("__pycache__"))
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation",
         "--quiet", "--wheel-dir", str(out), str(source)],
        check=True, capture_output=True, timeout=240,
    )
    (path,) = out.glob("labrig-*.whl")
    return zipfile.ZipFile(path)


def test_the_wheel_installs_labrig_alone_at_the_top_level(wheel: zipfile.ZipFile) -> None:
    tops = {name.split("/")[0] for name in wheel.namelist()}
    packages = {t for t in tops if not t.endswith((".dist-info", ".data"))}
    assert packages == {"labrig"}, packages


def test_the_source_folders_install_under_labrig(wheel: zipfile.ZipFile) -> None:
    names = set(wheel.namelist())
    assert "labrig/models/full.py" in names
    assert "labrig/drivers/sim/plant.py" in names
    assert "labrig/drivers/sim/lkg3001.yaml" in names


#: Calls that name a shipped file, as the code writes them: shipped_config("sim.toml"),
#: shipped_file("actuators/li2021.toml"), preset_path("li2021-paper-consistent").
NAMED = re.compile(r"""(shipped_config|shipped_file|preset_path)\(\s*f?["']([^"']+)["']""")


def names_in_code() -> set[str]:
    """Every shipped file the installed code names, relative to configs/."""
    named: set[str] = set()
    for folder in ("labrig", "drivers", "models", "configs"):
        for path in (ROOT / folder).rglob("*.py"):
            for call, name in NAMED.findall(path.read_text(encoding="utf-8")):
                if "{" in name:  # an f-string's pattern, not a name
                    continue
                named.add(f"actuators/{name}.toml" if call == "preset_path" else name)
    return named


def test_every_shipped_file_the_code_names_is_in_the_wheel(wheel: zipfile.ZipFile) -> None:
    named = names_in_code()
    assert {"sim.toml", "bench.toml"} <= named, named  # the scan finds the calls at all
    missing = {n for n in named if f"labrig/configs/{n}" not in set(wheel.namelist())}
    assert not missing, f"named in the code, not in the wheel: {sorted(missing)}"


def test_every_file_of_configs_is_in_the_wheel(wheel: zipfile.ZipFile) -> None:
    """configs/ is the one copy: all of it ships (presets with their published and method
    tables, the campaign, the study, the GUI scripts), under labrig/configs/."""
    names = set(wheel.namelist())
    files = [p.relative_to(ROOT / "configs").as_posix() for p in (ROOT / "configs").rglob("*")
             if p.is_file() and "__pycache__" not in p.parts]
    assert "actuators/li2021-published.csv" in files and "gui-scripts" in str(files)
    missing = [f for f in files if f"labrig/configs/{f}" not in names]
    assert not missing, f"configs/ files missing from the wheel: {missing}"


def test_the_wheel_installs_labrig_and_labrig_gui(wheel: zipfile.ZipFile) -> None:
    """`labrig` a console script, `labrig-gui` a gui-script (Windows starts it with pythonw,
    without a console window)."""
    (name,) = [n for n in wheel.namelist() if n.endswith(".dist-info/entry_points.txt")]
    text = wheel.read(name).decode()
    console, _, gui = text.partition("[gui_scripts]")
    assert "[console_scripts]" in console and "labrig = labrig.console:main" in console
    assert "labrig-gui = labrig.console:gui_main" in gui


def test_the_package_list_names_every_folder_of_python_code() -> None:
    """pyproject's explicit package list (setuptools' find cannot remap a folder) must name
    every folder with an __init__.py, or its modules are missing from the wheel."""
    config = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["tool"]
    listed = set(config["setuptools"]["packages"])
    folder_of = {package: Path(folder) for package, folder in
                 config["setuptools"]["package-dir"].items()}
    found = set()
    for package, folder in folder_of.items():
        for init in sorted((ROOT / folder).rglob("__init__.py")):
            parts = init.parent.relative_to(ROOT / folder).parts
            found.add(".".join((package, *parts)))
    assert found == listed, {"unlisted": found - listed, "listed, no folder": listed - found}
