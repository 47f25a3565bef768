"""The damping slice of the comparison: every method at several ζ_d, charted and summarised."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import pytest

from labrig.cli import main
from labrig.models import FullModel, load_actuator, small_signal
from labrig.models.comparison import CompareSettings
from labrig.models.frequency_sweep import SweepSettings
from labrig.reports.compare import write_report

#: Reduced (same code path): a looser reference, the cheap methods and harmonic balance.
REDUCED = CompareSettings(
    reference=SweepSettings(rtol=1e-9, atol=1e-11, amplitude_rtol=1e-5, freq_tol_hz=0.02),
    methods=("small-signal", "harmonic-balance"), models=("full",), static_repeats=1,
)


@pytest.fixture(scope="module")
def report(tmp_path_factory) -> tuple[Path, list[str]]:
    out = tmp_path_factory.mktemp("damping")
    _, written = write_report(load_actuator(), out, (2150.0,), 150.0, (0.02, 0.1), grid=None,
                              settings=REDUCED)
    return out, written


def test_rows_at_each_damping_and_the_damping_chart(report) -> None:
    out, written = report
    assert written == ["compare.csv", "compare.png", "damping.png", "summary.md"]
    assert not (out / "stability.csv").exists()
    with (out / "compare.csv").open(newline="", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    assert {float(r["damping"]) for r in rows} == {0.02, 0.1}
    small = {float(r["damping"]): r for r in rows if r["method"] == "small-signal"}
    # small-signal ignores damping, the reference's peak moves down with it: f_n √(1 − 2ζ²)
    # is 2.3 Hz lower at ζ_d = 0.1, so small-signal's error grows by about that much (plus
    # the ≈ 0.25 Hz of hardening the larger amplitude at ζ_d = 0.02 adds to its reference).
    f_n = small_signal(FullModel(load_actuator()), 2150.0).frequency_hz
    growth = float(small[0.1]["error_Hz"]) - float(small[0.02]["error_Hz"])
    expected = f_n * (math.sqrt(1 - 2 * 0.02**2) - math.sqrt(1 - 2 * 0.1**2))
    assert growth == pytest.approx(expected, abs=0.4)
    hb = [r for r in rows if r["method"] == "harmonic-balance"]
    assert all(abs(float(r["error_Hz"])) < 0.05 for r in hb)
    png = (out / "damping.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 20_000
    summary = (out / "summary.md").read_text(encoding="utf-8")
    assert "## Error against damping" in summary and "ζ_d 0.1" in summary


@pytest.mark.parametrize("damping", ["0.02,0.02", "0.02,1.5", "0.02,x"])
def test_a_bad_damping_list_is_one_line_and_exit_2(damping, capsys) -> None:
    with pytest.raises(SystemExit) as info:
        main(["model", "compare", "--damping", damping, "--out", "x"])
    assert info.value.code == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "--damping" in err
