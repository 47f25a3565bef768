"""The `labrig` console command: one BLAS thread per process, then the command line.

labrig computes in parallel with processes (a Dask worker per core), never with threads
inside a numerical library. OpenBLAS, left to itself, starts a thread per core for every
matrix operation; on the bench PC's two cores, with another job running, that made harmonic
balance's peak search 34× slower (45.7 s against 1.33 s at 10 kV + 500 V AC,
docs/investigations/2026-12-24-harmonic-balance-grid.md) and would compete with the
acquisition thread in the GUI. The limit has to be in the environment before numpy is first
imported, so it is set here, before `labrig.cli` (which imports numpy) is; a value the user
set is kept. Dask's worker processes inherit it.
"""

from __future__ import annotations

import os

#: The thread-count variables of the BLAS and OpenMP builds numpy and scipy may use.
BLAS_THREAD_VARIABLES = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


def one_blas_thread() -> None:
    """Set every unset BLAS thread count to 1 (effective only before numpy is imported)."""
    for name in BLAS_THREAD_VARIABLES:
        os.environ.setdefault(name, "1")


def main() -> int:
    one_blas_thread()
    from labrig.cli import main as cli_main

    return cli_main()


def gui_main() -> int:
    """The `labrig-gui` entry point (a gui-script: on Windows it starts without a console
    window): `labrig gui` with the same arguments. Without a console, Python has no stdout
    or stderr, so the one-line messages go to `labrig-gui.log` in the user log folder."""
    import sys

    one_blas_thread()
    if sys.stderr is None or sys.stdout is None:
        import platformdirs

        folder = platformdirs.user_log_path("labrig", appauthor=False)
        folder.mkdir(parents=True, exist_ok=True)
        log = open(folder / "labrig-gui.log", "a", encoding="utf-8", buffering=1)  # noqa: SIM115
        sys.stdout = sys.stdout or log
        sys.stderr = sys.stderr or log
    from labrig.cli import main as cli_main

    return cli_main(["gui", *sys.argv[1:]])
