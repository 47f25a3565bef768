"""The suite runs as the `labrig` command does: one BLAS thread per process.

pytest-xdist runs a worker process per core; with OpenBLAS's own pool of a thread per core
in each, two workers on two cores would run four busy threads. Set here, before the workers
start (they inherit the environment) and before they import numpy.
"""

import os

import pytest

from labrig.console import one_blas_thread

one_blas_thread()


@pytest.fixture(autouse=True)
def no_lab_folder_of_the_user(
    monkeypatch: pytest.MonkeyPatch, tmp_path_factory: pytest.TempPathFactory
) -> None:
    """The tests never find the developer's own lab folder: LABRIG_HOME unset and an empty
    user config folder (labrig.bench.lab_folder), so a command without --config gets what
    the test set up, not what happens to be on this machine."""
    monkeypatch.delenv("LABRIG_HOME", raising=False)
    monkeypatch.setenv("XDG_CONFIG_HOME", str(tmp_path_factory.mktemp("config-home")))
    # labrig.cli.main may set MPLCONFIGDIR (lab_folder.keep_matplotlib_in_the_cache): undone
    # after each test, so one test's folder never leaks into the next
    if "MPLCONFIGDIR" in os.environ:
        monkeypatch.setenv("MPLCONFIGDIR", os.environ["MPLCONFIGDIR"])
    else:
        monkeypatch.delenv("MPLCONFIGDIR", raising=False)


@pytest.fixture(params=["default", "spawn"])
def process_start_method(request: pytest.FixtureRequest):
    """Run a parallel path with this platform's start method and with `spawn`, the only
    one Windows has (no fork): a worker that works only when forked (it relies on state the
    parent built, or on an unpicklable object) fails the spawn run. Process pools made
    without an explicit context take the default one, which this sets."""
    import multiprocessing

    if request.param == "default":
        yield multiprocessing.get_start_method()
        return
    previous = multiprocessing.get_start_method(allow_none=True)
    multiprocessing.set_start_method("spawn", force=True)
    try:
        yield "spawn"
    finally:
        multiprocessing.set_start_method(previous, force=True)
