"""`labrig replay` and the GUI's replay refuse a file that is not a readable session at once:
one line naming the file and what is wrong, exit 2, never a hang or a traceback.

Each case is made from one real session recorded on the virtual bench. The time bound
here only catches a hang (the first 4 KB of a session used to block for ten minutes in
HDF5's SWMR reader); the refusal times themselves are measured by `labrig bench --only
shutdown` (docs/investigations/2026-12-16-shutdown-path.md).
"""

from __future__ import annotations

import shutil
import time
from collections.abc import Callable
from pathlib import Path

import h5py
import numpy as np
import pytest

from labrig.bench.instruments import open_bench
from labrig.cli import main
from labrig.gui.worker import ReplayRunner
from labrig.measure.measurement import run_sweep
from labrig.session.store import SessionFileError, SessionWriter
from tests.labrig.conftest import quick_sweep
from tests.labrig.fast_bench import fast_config

HANG_GUARD_S = 5.0


@pytest.fixture(scope="module")
def good(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("broken")
    bench = open_bench(fast_config(folder))
    try:
        path = folder / "good.h5"
        run_sweep(
            bench, quick_sweep(dc_V=500.0, ac_V=50.0, start_hz=200.0, stop_hz=300.0, points=3), path
        )
    finally:
        bench.close()
    return path


def _bytes(cut: Callable[[bytes], bytes]) -> Callable[[Path, Path], None]:
    def make(good: Path, out: Path) -> None:
        out.write_bytes(cut(good.read_bytes()))

    return make


def _edited(edit: Callable[[h5py.File], None]) -> Callable[[Path, Path], None]:
    def make(good: Path, out: Path) -> None:
        shutil.copyfile(good, out)
        with h5py.File(out, "r+") as f:
            edit(f)

    return make


def _not_a_session(good: Path, out: Path) -> None:
    with h5py.File(out, "w") as f:
        f["x"] = np.arange(3.0)


def _corrupt(good: Path, out: Path) -> None:
    data = bytearray(good.read_bytes())
    data[48:4096] = bytes(4096 - 48)  # the metadata after the superblock: zeroed
    out.write_bytes(bytes(data))


def _partial(good: Path, out: Path) -> None:
    """The first 4 KB of a session still being written (HDF5's SWMR flag is set)."""
    live = out.with_suffix(".live.h5")
    writer = SessionWriter(
        live, backend="sim", config_text="", sample_rate_Hz=5000.0, flush_interval_s=0.0
    )
    writer.append_raw(*(np.ones(20_000),) * 4)
    out.write_bytes(live.read_bytes()[:4096])
    writer.close("success")


def _config(edit: Callable[[str], str]) -> Callable[[h5py.File], None]:
    """The stored bench configuration, edited."""

    def apply(f: h5py.File) -> None:
        text = f.attrs["config"]
        f.attrs["config"] = edit(text if isinstance(text, str) else text.decode())

    return apply


def _widened(text: str) -> str:
    """The stored limit raised to 20 kV, as a hand-edited file would (the guard's limit
    on replay is the recorded one, so widening it must be refused, not trusted)."""
    lines = [
        "max_hv_V = 20000" if line.startswith("max_hv_V") else line for line in text.split("\n")
    ]
    assert lines != text.split("\n")
    return "\n".join(lines)


def _bad_index(f: h5py.File) -> None:
    """The last point's samples moved past the end of /raw."""
    rows = f["points"][...]
    rows[-1]["start_index"] = len(f["raw/drive_V"]) + 10
    rows[-1]["stop_index"] = len(f["raw/drive_V"]) + 2010
    f["points"][...] = rows


#: What plain replay and `replay --rerun` must refuse alike (issue: plain replay took the
#: first two, --rerun the last)
BOTH = {
    "stored config is not TOML": (
        _edited(_config(lambda text: "[daq\n" + text)),
        "not valid TOML",
    ),
    "stored limits widened to 20 kV": (_edited(_config(_widened)), ": limits."),
    "a point's samples beyond the recording": (_edited(_bad_index), "outside the recording"),
}

CASES = {
    "first 4 KB": (_bytes(lambda b: b[:4096]), "truncated"),
    "cut in half": (_bytes(lambda b: b[: len(b) // 2]), "truncated"),
    "no /raw": (_edited(lambda f: f.__delitem__("raw")), "no /raw/drive_V dataset"),
    "no /points": (_edited(lambda f: f.__delitem__("points")), "no /points dataset"),
    "sample_rate_Hz = 0": (
        _edited(lambda f: f["raw/drive_V"].attrs.__setitem__("sample_rate_Hz", 0.0)),
        "sample_rate_Hz = 0.0: must be a finite number > 0",
    ),
    "not HDF5": (_bytes(lambda b: b"time,amplitude\n0,1\n" * 100), "no HDF5 signature"),
    "HDF5, not a session": (_not_a_session, "not a labrig session"),
    "corrupt": (_corrupt, "not a readable"),
    "partial, still being written": (_partial, "truncated"),
    "empty": (_bytes(lambda b: b""), "empty"),
}


@pytest.mark.parametrize("case", list(CASES))
def test_replay_refuses_it_in_one_line_with_exit_2(good, tmp_path, capsys, case) -> None:
    """Guards `labrig replay` against hangs and tracebacks on files that are not sessions."""
    make, why = CASES[case]
    path = tmp_path / "broken.h5"
    make(good, path)
    t0 = time.monotonic()
    code = main(["replay", str(path)])
    elapsed = time.monotonic() - t0
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1, err
    assert str(path) in err[0] and why in err[0]
    assert elapsed < HANG_GUARD_S


@pytest.mark.parametrize("rerun", [False, True], ids=["replay", "replay --rerun"])
@pytest.mark.parametrize("case", list(BOTH))
def test_replay_and_rerun_refuse_a_bad_stored_session_alike(good, tmp_path, capsys, case, rerun):
    make, why = BOTH[case]
    path = tmp_path / "bad.h5"
    make(good, path)
    code = main(["replay", str(path), *(["--rerun"] if rerun else [])])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1, err
    assert str(path) in err[0] and why in err[0], err


@pytest.mark.parametrize("case", ["first 4 KB", "no /raw", "sample_rate_Hz = 0", "corrupt"])
def test_the_gui_replay_refuses_it_the_same_way(good, tmp_path, case) -> None:
    """Guards `labrig gui --replay` and the window's Replay, which open sessions through
    the same `ReplayRunner`: the same one-line refusal (the GUI exits 2 with it)."""
    make, why = CASES[case]
    path = tmp_path / "broken.h5"
    make(good, path)
    with pytest.raises(SessionFileError) as raised:
        ReplayRunner(path)
    assert str(path) in str(raised.value) and why in str(raised.value)
    assert "\n" not in str(raised.value)


def test_the_good_session_replays(good, capsys) -> None:
    """The cases above are made from a file that replays (so each refusal is the cut's)."""
    assert main(["replay", str(good)]) == 0
    capsys.readouterr()
