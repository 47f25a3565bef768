"""`labrig model resonance --method ode-sweep` over the damping range of real benches.

Issue 15's grid: DC 1150, 2150, 3150 V, 150 V AC, ζ_d ∈ {0.005, 0.02, 0.04, 0.05, 0.1, 0.15,
0.2}. Every case must end in an answer (exit 0) or one typed error line (exit 2, the CLI's
rule for a model that cannot answer), never a traceback or an internal error (exit 1). The
command runs in-process through `labrig.cli.main`, exactly as typed; the figure of each case
is its resonance (Hz) or, for a typed failure, its wall time with the failure in the name.
"""

from __future__ import annotations

import contextlib
import io
import json
import time

from labrig.benchmarking import BenchResult
from labrig.cli import main

DC_VOLTS = (1150.0, 2150.0, 3150.0)
DAMPINGS = (0.005, 0.02, 0.04, 0.05, 0.1, 0.15, 0.2)
AC_VOLTS = 150.0


def run_case(dc_V: float, damping: float) -> tuple[int, str, str, float]:
    """(exit code, stdout, stderr, seconds) of one `labrig model resonance` run."""
    out, err = io.StringIO(), io.StringIO()
    argv = ["model", "resonance", "--method", "ode-sweep", "--dc-V", f"{dc_V:g}",
            "--ac-V", f"{AC_VOLTS:g}", "--damping", f"{damping:g}", "--json"]
    start = time.perf_counter()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(argv)
    return code, out.getvalue(), err.getvalue(), time.perf_counter() - start


def bench_ode_sweep_damping_grid() -> list[BenchResult]:
    results = []
    for dc_V in DC_VOLTS:
        for damping in DAMPINGS:
            code, out, err, seconds = run_case(dc_V, damping)
            case = f"ode-sweep {dc_V:g} V, ζ_d {damping:g}"
            lines = err.strip().splitlines()
            typed = code == 2 and len(lines) == 1 and lines[0].startswith(
                "labrig model resonance: error: ")
            if code == 0:
                freq = json.loads(out)["frequency_Hz"]
                results.append(BenchResult(f"{case}: resonance ({seconds:.1f} s)", freq, "Hz",
                                           "answer or typed failure", True))
            else:
                results.append(BenchResult(f"{case}: exit {code}: {err.strip()[:160]}",
                                           seconds, "s", "answer or typed failure", typed))
    return results
