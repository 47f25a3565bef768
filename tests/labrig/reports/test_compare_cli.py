"""`labrig model compare | response | scene | resonance` through the CLI entry point."""

from __future__ import annotations

import contextlib
import csv
import io
import json
import math
from pathlib import Path

import pytest

from labrig.cli import main
from labrig.models.comparison import METHODS, MODELS
from labrig.reports.compare import COLUMNS, STABILITY_COLUMNS, read_measurements

COMPARE = ["model", "compare", "--dc-V", "2150", "--ac-V", "150", "--damping", "0.02",
           "--grid-dc-V", "20000", "--grid-ac-V", "0", "--json"]


@pytest.fixture(scope="module")
def cache_home(tmp_path_factory):
    """XDG_CACHE_HOME in a temporary folder: the tests never touch the user's cache."""
    home = tmp_path_factory.mktemp("xdg-cache")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("XDG_CACHE_HOME", str(home))
        yield home


@pytest.fixture(scope="module")
def report(tmp_path_factory, cache_home) -> Path:
    """One reduced compare run on a local Dask cluster (`--scheduler local`; the default is
    serial): one voltage, a one-point stability grid (same code path)."""
    out = tmp_path_factory.mktemp("compare")
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        code = main([*COMPARE, "--out", str(out), "--scheduler", "local"])
    assert code == 0
    (out / "printed.json").write_text(printed.getvalue(), encoding="utf-8")
    return out


def test_a_warm_run_reads_the_cache_and_a_damaged_entry_is_recomputed(
        report, cache_home, tmp_path, capsys) -> None:
    """Same inputs: the stored answers, nothing computed, no cluster; one damaged entry
    (a cheap one) is computed again with a one-line note."""
    entries = sorted((cache_home / "labrig" / "models").rglob("*.json"))
    assert entries
    stored = [json.loads(p.read_text(encoding="utf-8")) for p in entries]
    assert all("inputs" in e and "params" in e["inputs"] for e in stored)
    capsys.readouterr()
    assert main([*COMPARE, "--out", str(tmp_path / "warm"), "--scheduler", "none"]) == 0
    warm = json.loads(capsys.readouterr().out)
    assert warm["tasks"]["computed"] == 0 and warm["tasks"]["cached"] == len(entries)
    assert warm["rows"] == json.loads((report / "printed.json").read_text("utf-8"))["rows"]
    damaged = next(p for p, e in zip(entries, stored, strict=True)
                   if e["inputs"].get("method") == "small-signal")
    damaged.write_text("{truncated", encoding="utf-8")
    assert main([*COMPARE, "--out", str(tmp_path / "again"), "--scheduler", "none"]) == 0
    captured = capsys.readouterr()
    assert json.loads(captured.out)["tasks"]["computed"] == 1
    notes = [line for line in captured.err.splitlines() if line.startswith("note:")]
    assert len(notes) == 1 and str(damaged) in notes[0]


def test_compare_json_is_compare_csv(report) -> None:
    """--json prints the same rows the CSV holds (stdout holds the JSON only)."""
    printed = json.loads((report / "printed.json").read_text(encoding="utf-8"))
    assert printed["rows"] == _rows(report / "compare.csv")
    assert "compare.csv" in printed["files"] and printed["wall_s"]["total"] > 0


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def test_compare_csv_has_every_method_and_model_and_hb_within_0p05_hz(report):
    rows = _rows(report / "compare.csv")
    assert tuple(rows[0]) == COLUMNS
    assert {(r["method"], r["model"]) for r in rows} == {(m, n) for m in METHODS for n in MODELS}
    hb = next(r for r in rows if r["method"] == "harmonic-balance" and r["model"] == "full")
    assert hb["status"] == "ok" and abs(float(hb["error_Hz"])) < 0.05
    ode = next(r for r in rows if r["method"] == "ode-sweep" and r["model"] == "full")
    assert abs(float(ode["error_Hz"])) < 0.05
    paper = next(r for r in rows if r["method"] == "elm-paper" and r["model"] == "cubic")
    assert float(paper["error_Hz"]) > 50  # the published linearisation about λ = 0 fails


def test_stability_csv_gives_reasons_and_no_nan(report):
    rows = _rows(report / "stability.csv")
    assert tuple(rows[0]) == STABILITY_COLUMNS
    for r in rows:
        for key in ("frequency_Hz", "reference_Hz", "error_Hz", "elapsed_s"):
            if r[key]:
                assert math.isfinite(float(r[key])), (key, r)
        if r["status"] != "ok":
            assert r["reason"]
    statuses = {(r["method"], r["model"]): r["status"] for r in rows}
    reasons = {(r["method"], r["model"]): r["reason"] for r in rows}
    # 20 kV on this film: 748 MV/m at the equilibrium (Φλ1λ2/L3 = 20 kV · 7.483 · 5 / 1 mm),
    # beyond the actuator file's 200 MV/m: every answer there is only on paper
    for key in (("small-signal", "full"), ("small-signal", "cubic"), ("elm", "full")):
        assert statuses[key] == "not-physical", (key, reasons[key])
        assert "200 MV/m" in reasons[key] and "breakdown" in reasons[key]
    assert statuses[("elm-paper", "full")] == "linearisation-invalid"
    assert statuses[("ode-sweep", "full")] == "no-drive"


def test_charts_and_summary_are_written(report):
    for name in ("compare.png", "stability.png"):
        data = (report / name).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 20_000
    summary = (report / "summary.md").read_text(encoding="utf-8")
    assert "237.70" in summary and "277.40" in summary  # the paper's printed values
    assert "Reference" in summary and "harmonic-balance" in summary
    assert len(read_measurements(report)) == 2 * len(METHODS) * len(MODELS)


def test_scene_command_reads_the_measurements(report, capsys):
    code = main(["model", "scene", "--scene", "live-overlay", "--dc-V", "2150", "--ac-V", "150",
                 "--measurements", str(report), "--json"])
    out = json.loads(capsys.readouterr().out)
    assert code == 0 and out["reason"]
    # The choice follows the measured rows (their times are this machine's, loaded or not):
    # within budget exactly when some row meets both budgets (1 ms, 1 Hz), and then the
    # fastest of those.
    fits = [c for c in out["candidates"] if c["status"] == "ok" and abs(c["error_Hz"]) <= 1.0
            and c["elapsed_s"] <= 1e-3]
    assert out["within_budget"] == bool(fits)
    if fits:
        best = min(fits, key=lambda c: c["elapsed_s"])
        assert (out["method"], out["model"]) == (best["method"], best["model"])
    # what does not depend on the machine: the full model's small-signal is accurate enough
    small = next(c for c in out["candidates"] if (c["method"], c["model"]) ==
                 ("small-signal", "full"))
    assert abs(small["error_Hz"]) <= 1.0


def test_response_command_json_and_csv(tmp_path, capsys):
    code = main(["model", "response", "--dc-V", "2150", "--ac-V", "150", "--start-Hz", "230",
                 "--stop-Hz", "250", "--points", "5", "--method", "hb", "--json"])
    out = json.loads(capsys.readouterr().out)
    assert code == 0 and len(out["points"]) == 5
    amps = [p["amplitude"] for p in out["points"]]
    assert max(amps) == amps[2]  # 240 Hz is nearest the 242 Hz resonance
    target = tmp_path / "r.csv"
    code = main(["model", "response", "--dc-V", "2150", "--ac-V", "150", "--start-Hz", "235",
                 "--stop-Hz", "245", "--points", "2", "--method", "ode", "--out", str(target)])
    assert code == 0 and len(_rows(target)) == 2


@pytest.mark.parametrize("argv", [
    ["model", "response", "--dc-V", "2150", "--ac-V", "150", "--start-Hz", "250", "--stop-Hz",
     "240"],
    ["model", "response", "--dc-V", "2150", "--ac-V", "-5", "--start-Hz", "1", "--stop-Hz", "2"],
    ["model", "compare", "--dc-V", "abc", "--out", "x"],
    ["model", "compare", "--damping", "-1", "--out", "x"],
    ["model", "resonance", "--method", "harmonic-balance", "--dc-V", "2150"],
])
def test_bad_input_exits_2_with_one_line(argv, capsys):
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse's own errors
        code = exc.code
    assert code == 2
    err = capsys.readouterr().err.strip()
    assert err and "\n" not in err and "Traceback" not in err
