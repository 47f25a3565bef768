"""The shipped configuration files: the virtual bench, the bench template, the actuator
presets with their tables, the paper's campaign, the example study and the GUI scripts.

The repository's `configs/` folder installs as the package `labrig.configs` (pyproject's
package-dir), so a wheel carries these files and a command finds them with
`importlib.resources` wherever labrig is installed; in a checkout they are read in place.
Nothing here imports the rest of labrig: the physics layer reads its preset from here too.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path


def shipped_file(name: str) -> Path:
    """The shipped file `name` (a path relative to this folder, e.g. "actuators/li2021.toml").

    Raises FileNotFoundError naming the file when the installation lacks it (a broken or
    partial install: the wheel's test checks every named file is in it).
    """
    root = resources.files(__name__)
    candidate = root.joinpath(*name.split("/"))
    if not isinstance(candidate, Path):  # labrig imported from a zip: no file on disk
        raise FileNotFoundError(
            f"labrig's shipped {name} is inside {root} (a zip archive); install labrig as "
            "files (pip install) to use it"
        )
    if not candidate.is_file():
        raise FileNotFoundError(
            f"labrig's shipped {name} is missing from {root} (reinstall labrig)"
        )
    return candidate
