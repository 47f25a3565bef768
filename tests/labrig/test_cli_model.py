"""`labrig model …`: the JSON contract, human output, and one-line errors with exit code 2."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from labrig.cli import main
from labrig.models.parameters import preset_path


def run(capsys, *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out = capsys.readouterr()
    return code, out.out, out.err


def run_json(capsys, *argv: str) -> dict:
    code, out, _ = run(capsys, *argv, "--json")
    assert code == 0
    return json.loads(out)


@pytest.mark.parametrize(("model", "expected"), [("full", 3.5693), ("cubic", 3.5764)])
def test_equilibrium_json(capsys, model, expected) -> None:
    data = run_json(capsys, "model", "equilibrium", "--dc-V", "2150", "--model", model)
    assert set(data) >= {"dc_V", "stretch", "stable", "model"}
    assert data["stretch"] == pytest.approx(expected, abs=5e-4 if model == "full" else 2e-4)
    assert data["stable"] is True and data["model"] == model and data["dc_V"] == 2150


@pytest.mark.parametrize(
    ("extra", "expected", "tol"),
    [
        (("--method", "small-signal"), 242.00, 0.05),
        (("--method", "small-signal", "--model", "cubic"), 241.04, 0.05),
        (("--method", "elm-paper", "--model", "cubic"), 302.6, 0.1),
    ],
)
def test_resonance_json(capsys, extra, expected, tol) -> None:
    data = run_json(capsys, "model", "resonance", "--dc-V", "2150", *extra)
    keys = {
        "dc_V",
        "method",
        "model",
        "frequency_Hz",
        "stiffness_N_per_m",
        "stiffness_paper_N_per_m",
        "elapsed_s",
    }
    assert keys <= set(data)
    assert data["frequency_Hz"] == pytest.approx(expected, abs=tol)
    assert 0 < data["elapsed_s"] < 5


def test_computed_cubic_and_elm_amplitude(capsys) -> None:
    computed = run_json(
        capsys, "model", "resonance", "--dc-V", "2150", "--model", "cubic", "--cubic", "computed"
    )
    published = run_json(capsys, "model", "resonance", "--dc-V", "2150", "--model", "cubic")
    assert computed["frequency_Hz"] != pytest.approx(published["frequency_Hz"], abs=1e-3)
    small = run_json(
        capsys, "model", "resonance", "--dc-V", "2150", "--method", "elm", "--amplitude", "0"
    )
    wide = run_json(
        capsys, "model", "resonance", "--dc-V", "2150", "--method", "elm", "--amplitude", "0.2"
    )
    assert small["frequency_Hz"] == pytest.approx(242.00, abs=0.05)
    assert wide["frequency_Hz"] != pytest.approx(small["frequency_Hz"], abs=0.1)


def test_human_output_is_a_short_table(capsys) -> None:
    code, out, _ = run(capsys, "model", "resonance", "--dc-V", "2150")
    assert code == 0
    assert "242.00 Hz" in out and "k_end" in out and "m·ω²" in out
    assert len(out.splitlines()) < 15


def test_another_actuator_file(capsys) -> None:
    other = Path(__file__).parents[1] / "models" / "data" / "other_actuator.toml"
    data = run_json(capsys, "model", "resonance", "--actuator", str(other), "--dc-V", "1000")
    paper = run_json(capsys, "model", "resonance", "--dc-V", "1000")
    assert data["frequency_Hz"] != pytest.approx(paper["frequency_Hz"], rel=0.01)


def _bad_actuator(tmp_path: Path, old: str, new: str) -> Path:
    text = preset_path().read_text()
    assert old in text
    path = tmp_path / "bad.toml"
    path.write_text(text.replace(old, new, 1))
    return path


@pytest.mark.parametrize(
    ("old", "new", "needle"),
    [
        ("free_length_m = 0.070", "", "spring.free_length_m is missing"),
        ("tau_v_s = 50", "tau_v_s = 50\ntau_s = 3", "material.tau_s: unknown key"),
        ("density_kg_per_m3 = 1200", 'density_kg_per_m3 = "dense"', "density_kg_per_m3"),
        ("lambda1 = 3.0", "lambda1 = 12.0", "Gent limit"),
    ],
)
def test_bad_actuator_file_exits_2_with_one_line(capsys, tmp_path, old, new, needle) -> None:
    path = _bad_actuator(tmp_path, old, new)
    code, out, err = run(capsys, "model", "resonance", "--actuator", str(path), "--json")
    assert code == 2
    assert out == ""
    assert len(err.strip().splitlines()) == 1 and needle in err and str(path) in err


@pytest.mark.parametrize(
    "argv",
    [
        ("model", "resonance", "--dc-V", "abc"),
        ("model", "resonance", "--dc-V", "nan"),
        ("model", "resonance", "--method", "magic"),
        ("model", "resonance", "--phase-weight", "-1"),
        ("model", "equilibrium", "--actuator", "/no/such/file.toml"),
        ("model", "resonance", "--method", "elm", "--amplitude", "-0.1"),
        ("model", "resonance", "--method", "elm", "--amplitude", "6"),
    ],
)
def test_bad_cli_values_exit_2_with_one_line(capsys, argv) -> None:
    with pytest.raises(SystemExit) as info:
        code = main(list(argv))
        raise SystemExit(code)
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "error" in err and "Traceback" not in err


def test_console_script_entry_point() -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "labrig.cli", "model", "resonance", "--dc-V", "2150", "--json"],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)["frequency_Hz"] == pytest.approx(242.0, abs=0.05)


def test_an_answer_beyond_the_films_limits_is_flagged_not_stable(capsys) -> None:
    """10 kV: the equilibrium's true field (280 MV/m) is past the film's breakdown field,
    while the film at rest would still hold it: answered, and flagged. (Above 13.3 kV even
    the film at rest breaks down: refused, tests/labrig/test_bad_input.py.)"""
    data = run_json(capsys, "model", "equilibrium", "--dc-V", "10000")
    assert data["physical"] is False and data["stable"] is True
    assert any("breakdown field" in w for w in data["warnings"])
    code, out, _ = run(capsys, "model", "equilibrium", "--dc-V", "10000")
    assert code == 0 and "only on paper: beyond the film's limits" in out
    assert "stable      yes" not in out
    data = run_json(capsys, "model", "resonance", "--dc-V", "10000")
    assert data["physical"] is False
    assert run_json(capsys, "model", "equilibrium", "--dc-V", "2150")["physical"] is True


@pytest.mark.parametrize(
    "argv",
    [
        ("model", "resonance", "--damping", "-0.1"),
        ("model", "resonance", "--damping", "1.0"),
        ("model", "resonance", "--ac-V", "-1"),
    ],
)
def test_physically_meaningless_model_values_are_refused(capsys, argv) -> None:
    with pytest.raises(SystemExit) as info:
        main(list(argv))
    assert info.value.code == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1


def test_a_line_about_the_method_is_a_note_not_a_warning(capsys) -> None:
    """elm-paper linearises about stretch 0 by design (the paper's method): that is what the
    method is, not a problem with its answer, so it is labelled "note" (and, in JSON, kept
    out of "warnings")."""
    assert main(["model", "resonance", "--method", "elm-paper"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert any(line.split()[:2] == ["note", "linearised"] for line in lines)
    assert not any(line.split()[:1] == ["warning"] for line in lines)
    assert main(["model", "resonance", "--method", "elm-paper", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["warnings"] == [] and data["notes"][0].startswith("linearised about stretch 0")
    assert data["physical"] is True
