"""Provenance: labrig's version and git revision and its libraries' versions, in every
session file and in `labrig --version`. The oracles are the libraries' own `__version__`
and git itself, not labrig.session.provenance."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import h5py
import numpy as np
import pytest
import scipy

import labrig
from labrig.cli import main
from labrig.session.provenance import git_revision, provenance
from labrig.session.store import SessionWriter, open_session

ROOT = Path(__file__).resolve().parents[3]


def test_the_versions_are_the_libraries_own() -> None:
    p = provenance()
    assert p["labrig_version"] == labrig.__version__
    assert p["numpy_version"] == np.__version__
    assert p["scipy_version"] == scipy.__version__
    assert p["h5py_version"] == h5py.__version__
    assert p["nidaqmx_version"]  # installed with labrig; its version without importing it


def test_the_git_revision_is_the_checkouts_head() -> None:
    if not (ROOT / ".git").exists() or shutil.which("git") is None:
        assert git_revision() == ""
        return
    head = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "HEAD"], capture_output=True,
                          text=True, check=True).stdout.strip()
    assert git_revision().removesuffix("-dirty") == head


def test_every_session_file_records_the_provenance(tmp_path: Path) -> None:
    path = tmp_path / "s.h5"
    SessionWriter(path, backend="sim", config_text="", sample_rate_Hz=20000.0).close(
        "success", "", {})
    attrs = open_session(path).attrs
    for key, value in provenance().items():
        assert attrs[key] == value, key
    assert attrs["numpy_version"] == np.__version__


def test_labrig_version_prints_it_on_one_line(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as end:
        main(["--version"])
    assert end.value.code == 0
    out = capsys.readouterr().out
    assert out.count("\n") == 1 and out.startswith(f"labrig {labrig.__version__}")
    for name in ("nidaqmx", "numpy", "scipy", "h5py"):
        assert f"{name} " in out
    assert f"numpy {np.__version__}" in out
