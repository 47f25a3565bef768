"""`labrig model resonance --method ode-sweep` at the bench's damping (issue 15).

Until issue 15 these commands ended in scipy's `ValueError: Values in t_eval are not within
t_span` for every ζ_d ≥ 0.04. The issue's own command runs here, through the CLI in-process
as typed; the whole grid (1150/2150/3150 V × ζ_d 0.005–0.2) is the benchmark
`labrig bench --only damping_grid`, its result in
docs/investigations/2026-12-16-ode-sweep-damping-range.md. The oracle is the
other method: harmonic balance (frequency domain, dashpot frozen) must agree within 0.05 Hz.
"""

from __future__ import annotations

import json

import pytest

from labrig.cli import main
from labrig.models import FullModel, load_actuator
from labrig.models.harmonic_balance import find_peak


@pytest.mark.parametrize(("dc_V", "damping"), [(1150.0, 0.05)])  # the command
def test_ode_sweep_answers_at_bench_damping_and_agrees_with_harmonic_balance(
        capsys, dc_V, damping) -> None:
    code = main(["model", "resonance", "--method", "ode-sweep", "--dc-V", f"{dc_V:g}",
                 "--ac-V", "150", "--damping", f"{damping:g}", "--json"])
    out = capsys.readouterr()
    assert code == 0, out.err
    assert out.err == ""
    answer = json.loads(out.out)
    hb = find_peak(FullModel(load_actuator()), dc_V, 150.0, damping)
    assert abs(answer["frequency_Hz"] - hb.freq_hz) < 0.05
    assert answer["physical"] is True
