"""The decision records name only what the repository holds: every file they mention
(a path, or a bare file name of a kind the repository keeps) exists in the checkout.

A decision outlives the code it was written against; when a file moves, the record says
where it went, or describes it without a name that now leads nowhere."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DECISIONS = sorted((ROOT / "docs" / "decisions").glob("*.md"))
#: What a decision may name without the repository holding it: files a command writes
#: into its own output folder.
OUTPUTS = {"damping.png", "summary.md", "summary.csv", "campaign.toml", "stability.csv",
           "compare.csv"}
NAME = re.compile(r"(?<![\w/.-])([\w./-]+\.(?:md|py|toml|csv|json|png|sh|txt))(?![\w/-])")
_TRACKED = None


def _every_file() -> list[str]:
    global _TRACKED
    if _TRACKED is None:
        _TRACKED = [
            p.relative_to(ROOT).as_posix()
            for p in ROOT.rglob("*")
            if p.is_file() and not any(part.startswith(".") for part in p.relative_to(ROOT).parts)
        ]
    return _TRACKED


def held(name: str) -> bool:
    """Is `name` a file of the checkout: a path from the root, from docs/, from
    docs/decisions/, or the end of one?"""
    if name in OUTPUTS:
        return True
    if any((base / name).is_file() for base in (ROOT, ROOT / "docs", ROOT / "docs/decisions")):
        return True
    return any(f.endswith("/" + name) for f in _every_file())


def test_the_check_tells_a_held_file_from_a_missing_one() -> None:
    assert held("pyproject.toml") and held("labrig/measure/fit.py") and held("measuring.md")
    assert not held("architecture.md") and not held("drivers/sim/daqmx_device.py")


def test_decisions_name_only_files_the_repository_holds() -> None:
    missing = [
        f"{path.name}: {name}"
        for path in DECISIONS
        for name in NAME.findall(path.read_text(encoding="utf-8"))
        if not held(name.rstrip("."))
    ]
    assert not missing, "decisions name files the repository does not hold: " + "; ".join(missing)


def test_decisions_are_numbered_without_gaps() -> None:
    """0001, 0002, … with no number missing or taken twice, and each file's title carries
    its own number (a reader follows "decision 0027" to one file); a number that was held
    and never used has a note of its own."""
    numbers = [int(p.name[:4]) for p in DECISIONS]
    assert numbers == list(range(1, len(numbers) + 1)), numbers
    for path in DECISIONS:
        title = path.read_text(encoding="utf-8").splitlines()[0]
        assert title.startswith(f"# {path.name[:4]}"), (path.name, title)
