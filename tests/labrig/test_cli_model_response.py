"""`labrig model response --method hb`: every branch's Floquet stability in the CSV and JSON."""

from __future__ import annotations

import csv
import json

from labrig.cli import main


def test_hb_csv_labels_the_three_branches_inside_the_fold(tmp_path, capsys) -> None:
    """2150 V + 800 V AC: 250.8 Hz lies between the folds (≈ 250.4 and 251.2 Hz)."""
    target = tmp_path / "r.csv"
    code = main(["model", "response", "--dc-V", "2150", "--ac-V", "800", "--start-Hz", "249.8",
                 "--stop-Hz", "251.8", "--points", "3", "--method", "hb", "--out", str(target)])
    assert code == 0
    with target.open(newline="", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    assert "stability" in rows[0]
    by_freq: dict[float, list[dict[str, str]]] = {}
    for r in rows:
        by_freq.setdefault(round(float(r["freq_Hz"]), 3), []).append(r)
    assert [len(v) for _, v in sorted(by_freq.items())] == [1, 3, 1]
    middle = sorted(by_freq[250.8], key=lambda r: float(r["amplitude"]))
    assert [r["stability"] for r in middle] == ["stable", "unstable", "stable"]
    assert by_freq[249.8][0]["stability"] == by_freq[251.8][0]["stability"] == "stable"
    capsys.readouterr()
    code = main(["model", "response", "--dc-V", "2150", "--ac-V", "800", "--start-Hz", "249.8",
                 "--stop-Hz", "251.8", "--points", "3", "--method", "hb", "--json"])
    out = json.loads(capsys.readouterr().out)
    assert code == 0 and [b["kind"] for b in out["bifurcations"]] == ["fold", "fold"]
    assert sorted(b["freq_Hz"] for b in out["bifurcations"]) == sorted(out["folds_Hz"])
    assert {p["stability"] for p in out["points"]} == {"stable", "unstable"}
    assert {r["physical"] for r in rows} == {"True"}  # 2150 V: 40 MV/m, stretch below 5


def test_response_rows_past_the_films_limits_say_so(tmp_path, capsys) -> None:
    """7.5 kV + 1.2 kV AC (176 MV/m at rest, inside the film's 200): the response at 220 Hz
    (0.85 f_n) is physical; the curve climbs from there, and at 505 Hz the orbit's largest
    stretch passes 0.95 of the Gent lock (scipy confirms it:
    tests/models/test_film_limits_of_vibrations.py)."""
    code = main(["model", "response", "--dc-V", "7500", "--ac-V", "1200", "--start-Hz", "220",
                 "--stop-Hz", "505", "--points", "2", "--method", "hb", "--json"])
    out = json.loads(capsys.readouterr().out)
    assert code == 0
    by_freq = {round(p["freq_Hz"]): p for p in out["points"]}
    assert by_freq[220]["physical"] is True
    assert by_freq[505]["physical"] is False and by_freq[505]["max_stretch"] > 7.834
    assert any("past the film's stretch limit 7.834" in w for w in out["warnings"])
