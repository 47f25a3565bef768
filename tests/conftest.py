"""The suite runs as the `labrig` command does: one BLAS thread per process.

pytest-xdist runs a worker process per core; with OpenBLAS's own pool of a thread per core
in each, two workers on two cores would run four busy threads. Set here, before the workers
start (they inherit the environment) and before they import numpy.
"""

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
