"""`labrig model study`: the shipped example serially and on Dask, and bad study files."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

from labrig.cli import main
from labrig.models.design_study import DesignPoint, design_params, design_point, summarise
from labrig.models.parameters import load_actuator

EXAMPLE = Path(__file__).resolve().parents[3] / "configs" / "studies" / "prestretch-films.toml"


@pytest.fixture(autouse=True)
def cache_home(monkeypatch, tmp_path):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def test_the_example_writes_csv_and_chart_identically_serial_and_on_dask(tmp_path, capsys):
    assert main(["model", "study", str(EXAMPLE), "--out", str(tmp_path / "s"),
                 "--scheduler", "none", "--no-cache", "--json"]) == 0
    serial = json.loads(capsys.readouterr().out)
    assert main(["model", "study", str(EXAMPLE), "--out", str(tmp_path / "d"), "--no-cache",
                 "--scheduler", "local", "--json"]) == 0
    dask = json.loads(capsys.readouterr().out)
    assert dask["tasks"]["workers"] >= 1 and dask["tasks"]["scheduler"] == "local"
    assert serial["designs"] == dask["designs"] and len(serial["designs"]) == 24
    assert (tmp_path / "s" / "points.csv").read_bytes() == (
        tmp_path / "d" / "points.csv").read_bytes()
    png = (tmp_path / "s" / "study.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 20_000
    designs = _rows(tmp_path / "s" / "designs.csv")
    silicone = [d for d in designs if d["material"] == "silicone"]
    assert silicone and all(d["limit"] == "breakdown" for d in silicone)


def test_a_design_summary_against_its_points_computed_by_hand() -> None:
    """Δk/k and the f_r range follow from the points below the first limit (oracle: the
    small-signal points themselves, summarised by hand)."""
    params = design_params(load_actuator(), {"prestretch_lambda1": 3.0, "films": 2})
    points = [design_point(0, params, v) for v in (0.0, 2000.0, 4000.0)]
    points.append(DesignPoint(0, 6000.0, None, None, None, None, "pull-in", "no stable"))
    summary = summarise(0, points)
    ks = [p.stiffness_N_per_m for p in points[:3]]
    assert summary.stiffness_tuning == pytest.approx((max(ks) - min(ks)) / max(ks))
    assert summary.f_min_Hz == min(p.frequency_Hz for p in points[:3])
    assert (summary.limit, summary.limit_dc_V, summary.max_valid_dc_V) == ("pull-in", 6000.0,
                                                                          4000.0)


def test_a_slack_spring_is_a_status_not_an_answer() -> None:
    params = design_params(load_actuator(), {"prestretch_lambda1": 6.0})  # λc = 1.2
    point = design_point(0, params, 1000.0)
    assert point.status == "spring-slack" and "λc" in point.reason
    assert point.frequency_Hz is None


BASE = """[study]
voltages_V = [0, 1000]
[grid]
films = [1, 2]
"""


@pytest.mark.parametrize(("text", "key", "value"), [
    (BASE.replace("[0, 1000]", "[1000, 0]"), "study.voltages_V", "[1000.0, 0.0]"),
    (BASE.replace("[1, 2]", "[1, 200]"), "grid.films", "200"),
    (BASE.replace("[1, 2]", "[1.5]"), "grid.films", "1.5"),
    (BASE + "prestretch_lambda1 = [0.5]\n", "grid.prestretch_lambda1", "0.5"),
    (BASE + "springs = [1]\n", "grid.springs", "unknown key"),
    (BASE + 'material = ["rubber"]\n', "grid.material", "rubber"),
    (BASE + 'material = ["soft"]\n[materials.soft]\nmu_alpha_Pa = 1e9\n',
     "materials.soft.mu_alpha_Pa", "1000000000.0"),
    (BASE.replace("[study]", '[study]\nmethod = "fem"'), "study.method", "fem"),
    (BASE.replace("[study]", '[study]\nactuator = "nope"'), "study.actuator", "nope"),
    ("[study\n", "not valid TOML", ""),
])
def test_a_bad_study_file_is_one_line_naming_file_key_and_value(tmp_path, capsys, text, key,
                                                                 value) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(text, encoding="utf-8")
    assert main(["model", "study", str(path), "--out", str(tmp_path / "o"),
                 "--scheduler", "none"]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "Traceback" not in err
    assert str(path) in err and key in err and value in err
    assert not (tmp_path / "o").exists()  # nothing half-written


@pytest.mark.parametrize("address", ["cluster", "tcp://host", "tcp://host:port"])
def test_a_malformed_scheduler_address_is_refused_before_any_work(tmp_path, capsys,
                                                                   address) -> None:
    with pytest.raises(SystemExit) as info:
        main(["model", "study", str(EXAMPLE), "--out", str(tmp_path / "o"),
              "--scheduler", address])
    assert info.value.code == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and address in err and "tcp://HOST:PORT" in err
    assert not (tmp_path / "o").exists()


HB_STUDY = """[study]
method = "harmonic-balance"
ac_V = 150
damping = 0.02
voltages_V = [0, 2150]
"""


def test_a_harmonic_balance_study_is_the_same_on_dask(tmp_path) -> None:
    """On a Dask worker nothing has registered harmonic balance by name: the design task
    must reach it anyway (it once answered "unknown method" there). At 0 V harmonic
    balance has no drive at f: no answer, which is not a limit of the design."""
    study = tmp_path / "hb.toml"
    study.write_text(HB_STUDY, encoding="utf-8")
    base = ["model", "study", str(study), "--no-cache"]
    assert main([*base, "--scheduler", "none", "--out", str(tmp_path / "s")]) == 0
    assert main([*base, "--out", str(tmp_path / "d")]) == 0
    serial = _rows(tmp_path / "s" / "points.csv")
    assert serial == _rows(tmp_path / "d" / "points.csv")
    assert [p["status"] for p in serial] == ["no-answer", "ok"]
    assert 235.0 < float(serial[1]["frequency_Hz"]) < 250.0  # the 2150 V peak, ≈ 242 Hz
    (design,) = _rows(tmp_path / "s" / "designs.csv")
    assert design["limit"] == "" and design["valid_points"] == "1"
