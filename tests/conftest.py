"""The suite runs as the `labrig` command does: one BLAS thread per process.

pytest-xdist runs a worker process per core; with OpenBLAS's own pool of a thread per core
in each, two workers on two cores would run four busy threads. Set here, before the workers
start (they inherit the environment) and before they import numpy.
"""

from labrig.console import one_blas_thread

one_blas_thread()
