"""The console command runs numpy with one BLAS thread (processes, not threads, share cores)."""

from __future__ import annotations

import os
import subprocess
import sys
from importlib.metadata import entry_points

import pytest

from labrig.console import BLAS_THREAD_VARIABLES

COUNT_THREADS = (
    "import os, sys\n"
    "if sys.argv[1] == 'console':\n"
    "    from labrig.console import one_blas_thread; one_blas_thread()\n"
    "import numpy, scipy.linalg\n"
    "numpy.linalg.solve(numpy.eye(300), numpy.ones(300))\n"
    "print(len(os.listdir('/proc/self/task')), os.environ.get('OPENBLAS_NUM_THREADS'))\n"
)


def _run(mode: str, **env: str) -> tuple[int, str]:
    clean = {k: v for k, v in os.environ.items() if k not in BLAS_THREAD_VARIABLES}
    out = subprocess.run([sys.executable, "-c", COUNT_THREADS, mode], env={**clean, **env},
                         capture_output=True, text=True, check=True).stdout.split()
    return int(out[0]), out[1]


@pytest.mark.skipif(not os.path.isdir("/proc/self/task"), reason="counts threads in /proc")
def test_the_process_has_no_blas_threads_beyond_its_own() -> None:
    """The oracle is the kernel's list of the process's threads after numpy did a solve."""
    plain, _ = _run("plain")
    limited, value = _run("console")
    assert limited == 1 and value == "1"
    assert plain >= limited  # OpenBLAS's own pool (a thread per core) when left alone


def test_a_thread_count_the_user_set_is_kept() -> None:
    _, value = _run("console", OPENBLAS_NUM_THREADS="2")
    assert value == "2"


def test_the_labrig_command_starts_through_the_console_module() -> None:
    (script,) = [e for e in entry_points(group="console_scripts") if e.name == "labrig"]
    assert script.value == "labrig.console:main"


def test_without_a_console_the_gui_entry_writes_its_messages_to_the_log(
    monkeypatch: pytest.MonkeyPatch, tmp_path
) -> None:
    """pythonw gives no stdout or stderr (both None): a refusal before the window still
    reaches the user, in the user log folder (XDG_STATE_HOME on Linux)."""
    from labrig import console

    monkeypatch.setenv("XDG_STATE_HOME", str(tmp_path))
    monkeypatch.setattr(sys, "stdout", None)
    monkeypatch.setattr(sys, "stderr", None)
    monkeypatch.setattr(sys, "argv", ["labrig-gui", "--screenshot", "shot.png"])
    code = console.gui_main()
    sys.stderr.close()
    assert code == 2
    (log,) = tmp_path.rglob("labrig-gui.log")
    assert "--screenshot and --run-for-s go together" in log.read_text(encoding="utf-8")
