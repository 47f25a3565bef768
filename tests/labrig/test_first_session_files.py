"""A new user's first session writes only into the lab folder (and the user cache folder).

The commands of the install check (`.ci/wheel-smoke` runs them from the installed wheel):
`labrig init --sim lab`, then in lab/ `labrig doctor`, a five-point sweep, a campaign and a
replay, from a folder whose path has a space and a non-ASCII character, with HOME and the
XDG folders in the test's own folder. The file listing of that folder, outside lab/ and the
cache folder, and the checkout's `git status` must be the same before and after. The
campaign is the paper's with its first sweep only (the same code path; the whole campaign
is the wheel check's and test_campaign's), to keep this cheap.
"""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest

from labrig.cli import main

ROOT = Path(__file__).resolve().parents[2]


def listing(root: Path, skip: tuple[Path, ...]) -> list[str]:
    out = []
    for path in sorted(root.rglob("*")):
        if any(path == s or s in path.parents for s in skip):
            continue
        out.append(path.relative_to(root).as_posix())
    return out


def checkout_status() -> str:
    if shutil.which("git") is None or not (ROOT / ".git").exists():
        return ""
    return subprocess.run(["git", "-C", str(ROOT), "status", "--porcelain"],
                          capture_output=True, text=True, check=True).stdout


def test_the_first_session_writes_only_into_the_lab_folder(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    home = tmp_path / "home"
    for name in ("config", "cache", "data", "state"):
        (home / name).mkdir(parents=True)
    monkeypatch.setenv("HOME", str(home))
    for var, name in (("XDG_CONFIG_HOME", "config"), ("XDG_CACHE_HOME", "cache"),
                      ("XDG_DATA_HOME", "data"), ("XDG_STATE_HOME", "state")):
        monkeypatch.setenv(var, str(home / name))
    here = tmp_path / "essai de Zoë"
    here.mkdir()
    lab = here / "lab"
    skip = (lab, home / "cache")
    before, checkout_before = listing(tmp_path, skip), checkout_status()
    monkeypatch.chdir(here)

    assert main(["init", "--sim", "lab"]) == 0
    monkeypatch.chdir(lab)
    campaign = (lab / "campaigns" / "li2021.toml").read_text(encoding="utf-8")
    first = campaign[: campaign.index("[[sweep]]", campaign.index("[[sweep]]") + 1)]
    (lab / "campaigns" / "first.toml").write_text(first, encoding="utf-8")
    assert main(["doctor"]) == 0
    assert main(["sweep", "--dc-V", "2150", "--ac-V", "150", "--start-Hz", "200",
                 "--stop-Hz", "300", "--points", "5"]) == 0
    assert main(["campaign", "campaigns/first.toml"]) == 0
    (session,) = (lab / "recordings").glob("sweep-*.h5")
    assert main(["replay", str(session.relative_to(lab))]) == 0
    err = capsys.readouterr().err
    assert f"labrig: bench file {lab / 'bench.toml'} (the current folder)" in err

    assert listing(tmp_path, skip) == before
    assert checkout_status() == checkout_before
    written = listing(lab / "recordings", ())
    assert any(n.endswith(".h5") for n in written if n.startswith("li2021-")), written
