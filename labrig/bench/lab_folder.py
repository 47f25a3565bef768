"""The lab folder: where a command finds its `bench.toml`, and where its recordings go.

A lab folder (made by `labrig init`) holds the lab's own files: `bench.toml`, `actuators/`,
`campaigns/` and `recordings/`; labrig's shipped files stay in the package and an update of
labrig never touches the lab's. A command given neither `--config` nor `--sim` looks for
`bench.toml` in the current folder, in the folder named by `LABRIG_HOME`, and in the user's
config folder (platformdirs: `~/.config/labrig` on Linux, `%LOCALAPPDATA%\\labrig` on
Windows, `~/Library/Application Support/labrig` on macOS). Finding it in two different
places is refused (which one a command used would depend on where the shell happens to be);
finding none means the shipped virtual bench. Either way the command says in one line which
file it uses (docs/decisions/0034-lab-folder.md).
"""

from __future__ import annotations

import os
import sys
from dataclasses import dataclass
from pathlib import Path

import platformdirs

from labrig.configs import shipped_file
from labrig.models.errors import ConfigError

BENCH_FILE = "bench.toml"
RECORDINGS = "recordings"
#: The environment variable that names a lab folder (not a file).
HOME_VARIABLE = "LABRIG_HOME"


def user_config_folder() -> Path:
    """The user's labrig config folder (platformdirs; XDG_CONFIG_HOME on Linux)."""
    return platformdirs.user_config_path("labrig", appauthor=False)


def user_cache_folder() -> Path:
    """The user's labrig cache folder (platformdirs; XDG_CACHE_HOME on Linux): model
    results and compiled code, never inside the installed package (read-only when system-wide).
    """
    return platformdirs.user_cache_path("labrig", appauthor=False)


@dataclass(frozen=True)
class BenchChoice:
    """The bench file a command uses, why, and the lab folder it belongs to (if any)."""

    path: Path
    how: str  # said in the one line: "--config", "the current folder", "LABRIG_HOME", …
    lab: Path | None  # the lab folder whose recordings/ takes the sessions

    @property
    def recordings(self) -> Path:
        """`<lab>/recordings`, or `recordings/` in the current folder without a lab folder."""
        return (self.lab / RECORDINGS) if self.lab is not None else Path(RECORDINGS)

    def line(self) -> str:
        return f"labrig: bench file {self.path} ({self.how})"


def _readable_folder(folder: Path, what: str) -> None:
    """Refuse a lab folder that is missing, a file, or cannot be listed."""
    if not folder.exists():
        raise ConfigError(f"{what} = {str(folder)!r}: no such lab folder (labrig init makes one)")
    if not folder.is_dir():
        raise ConfigError(
            f"{what} = {str(folder)!r}: is a file; it must name a lab folder (the folder "
            f"that holds {BENCH_FILE})"
        )
    try:
        os.listdir(folder)
    except OSError as exc:
        raise ConfigError(
            f"{what} = {str(folder)!r}: cannot read the lab folder ({exc.strerror or exc})"
        ) from None


def lab_candidates() -> list[tuple[Path, str]]:
    """The folders searched for bench.toml, in order, each with how the line names it."""
    out = [(Path.cwd(), "the current folder")]
    home = os.environ.get(HOME_VARIABLE, "")
    if home:
        folder = Path(home).expanduser()
        _readable_folder(folder, HOME_VARIABLE)
        out.append((folder, HOME_VARIABLE))
    out.append((user_config_folder(), "the user config folder"))
    return out


def find_lab() -> tuple[Path, str] | None:
    """The one lab folder whose bench.toml the search finds, or None; two is bad input."""
    found: list[tuple[Path, str]] = []
    for folder, how in lab_candidates():
        bench = folder / BENCH_FILE
        if bench.exists() and not bench.is_file():
            raise ConfigError(f"{bench}: is a folder, not a bench file")
        if bench.is_file() and all(bench.resolve() != (f / BENCH_FILE).resolve()
                                    for f, _ in found):
            found.append((folder, how))
    if len(found) > 1:
        (a, how_a), (b, how_b) = found[:2]
        raise ConfigError(
            f"{BENCH_FILE} found in two places: {a / BENCH_FILE} ({how_a}) and "
            f"{b / BENCH_FILE} ({how_b}); remove one, or name the file with --config"
        )
    return found[0] if found else None


def choose_bench(config: str | Path | None, sim: bool) -> BenchChoice:
    """The bench file for `--config FILE`, `--sim`, or neither (the lab folder's)."""
    if config is not None:
        path = Path(config)
        lab = path.parent if (path.parent / RECORDINGS).is_dir() else None
        return BenchChoice(path, "--config", lab)
    virtual = shipped_file("sim.toml")
    if sim:
        return BenchChoice(virtual, "--sim", None)
    found = find_lab()
    if found is None:
        return BenchChoice(
            virtual,
            f"the virtual bench: no {BENCH_FILE} here, in ${HOME_VARIABLE} or in "
            f"{user_config_folder()}; labrig init makes a lab folder",
            None,
        )
    folder, how = found
    return BenchChoice(folder / BENCH_FILE, how, folder.resolve())


def keep_matplotlib_in_the_cache() -> None:
    """Point matplotlib's folder at the user cache folder's `matplotlib/` unless the user
    has one of their own (or set MPLCONFIGDIR). matplotlib creates its config folder
    (`~/.config/matplotlib`, `~/.matplotlib` off Linux) at its first import and keeps its
    font cache there or in the cache home; a labrig command writes nothing outside the lab
    folder and the cache. Effective only before matplotlib is imported."""
    if os.environ.get("MPLCONFIGDIR"):
        return
    if sys.platform.startswith(("linux", "freebsd")):
        config_home = os.environ.get("XDG_CONFIG_HOME") or str(Path.home() / ".config")
        own = Path(config_home) / "matplotlib"
    else:
        own = Path.home() / ".matplotlib"
    if not own.exists():
        os.environ["MPLCONFIGDIR"] = str(user_cache_folder() / "matplotlib")
