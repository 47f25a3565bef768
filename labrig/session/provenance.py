"""What produced a result: labrig's version, its git revision when run from a checkout,
and the versions of the libraries that shape the data (nidaqmx, numpy, scipy, h5py).

Stored in every session file and printed by `labrig --version`, so a result read years
later says which code made it. Versions come from the installed distributions' metadata
(importlib.metadata), so asking imports none of them (nidaqmx stays confined to its driver).
"""

from __future__ import annotations

import subprocess
from functools import cache
from importlib import metadata
from pathlib import Path

from labrig import __version__

#: The libraries whose versions a session records (distribution names).
LIBRARIES = ("nidaqmx", "numpy", "scipy", "h5py")
NOT_INSTALLED = "not installed"


def library_version(name: str) -> str:
    try:
        return metadata.version(name)
    except metadata.PackageNotFoundError:
        return NOT_INSTALLED


@cache
def git_revision() -> str:
    """The checkout's commit (`-dirty` with uncommitted changes), or "" when labrig does not
    run from a git checkout (an installed wheel) or git is not there to ask."""
    root = Path(__file__).resolve().parents[2]
    if not (root / ".git").exists() or not (root / "pyproject.toml").is_file():
        return ""
    try:
        head = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True,
                              text=True, timeout=10, check=True).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain",
                                "--untracked-files=no"], capture_output=True, text=True,
                               timeout=10, check=True).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return ""
    return head + ("-dirty" if dirty else "")


def provenance() -> dict[str, str]:
    """The session file's provenance attributes: `labrig_version`, `labrig_git_revision`
    ("" outside a checkout) and `<library>_version` for each of LIBRARIES."""
    out = {"labrig_version": __version__, "labrig_git_revision": git_revision()}
    out |= {f"{name}_version": library_version(name) for name in LIBRARIES}
    return out


def version_text() -> str:
    """`labrig --version`: one line."""
    rev = git_revision()
    libs = ", ".join(f"{name} {library_version(name)}" for name in LIBRARIES)
    return f"labrig {__version__}" + (f" (git {rev})" if rev else "") + f"; {libs}"
