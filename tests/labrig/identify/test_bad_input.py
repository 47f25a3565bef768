"""`labrig model fit` refuses bad input in one line (exit 2), a fit that runs and fails
exits 1, and no FITTED.toml is ever left half-written."""

from __future__ import annotations

import pytest

from labrig.cli import main
from labrig.identify import fit as fit_module
from labrig.identify.toml_text import replace_values
from labrig.session.store import SessionWriter


def run(capsys, *args: str) -> tuple[int, str]:
    rc = main(["model", "fit", *args])
    captured = capsys.readouterr()
    return rc, captured.err.strip()


def one_line(err: str) -> bool:
    return len(err.splitlines()) == 1


def test_an_unknown_parameter_is_refused(hidden_run, tmp_path, capsys) -> None:
    out = tmp_path / "f.toml"
    rc, err = run(capsys, str(hidden_run.sweep), "--actuator", str(hidden_run.start),
                  "--free", "mu_alpha_Pa,mu_gamma_Pa", "--out", str(out))
    assert rc == 2 and one_line(err) and "'mu_gamma_Pa': no such parameter" in err
    assert not out.exists()


def test_a_session_without_any_predicted_quantity_is_refused(hidden_run, tmp_path, capsys):
    empty = tmp_path / "empty.h5"
    with SessionWriter(empty, backend="sim", config_text="[daq]\n\n[sweep]\ndc_V = 1.0\n",
                       sample_rate_Hz=5000.0,
                       actuator_text=hidden_run.start.read_text(encoding="utf-8")) as w:
        w.append_event(0.0, "info", "nothing measured")
    out = tmp_path / "f.toml"
    rc, err = run(capsys, str(empty), "--actuator", str(hidden_run.start), "--out", str(out))
    assert rc == 2 and one_line(err) and "holds no quantity the model predicts" in err
    assert not out.exists()


def test_a_start_file_whose_geometry_contradicts_the_sessions_is_refused(
    hidden_run, tmp_path, capsys
) -> None:
    start = tmp_path / "other.toml"
    text = hidden_run.start.read_text(encoding="utf-8")
    start.write_text(replace_values(text, "geometry", {"L1_m": 0.015}), encoding="utf-8")
    out = tmp_path / "f.toml"
    rc, err = run(capsys, str(hidden_run.track), "--actuator", str(start), "--out", str(out))
    assert rc == 2 and one_line(err)
    assert "geometry.L1_m = 0.015 contradicts the film recorded with" in err
    assert not out.exists()


def test_more_free_parameters_than_data_points_are_refused(hidden_run, tmp_path, capsys):
    """The paper's printed resonances (7 points) and every parameter (16) free."""
    from labrig.bench.config import shipped_config
    from labrig.identify.parameters import PARAMETERS

    csv = shipped_config("sim.toml").parent / "actuators" / "li2021-published.csv"
    out = tmp_path / "f.toml"
    rc, err = run(capsys, str(csv), "--actuator", str(hidden_run.start),
                  "--free", ",".join(PARAMETERS), "--out", str(out))
    assert rc == 2 and one_line(err) and "cannot be identified" in err
    assert not out.exists()


def test_every_parameter_free_from_one_sweep_identifies_only_the_damping(
    hidden_run, tmp_path, capsys
):
    """Every parameter free from one sweep: geometry, mass and material all set its
    resonance together, so the data determine none of them apart and each keeps its start
    value; only the damping is determined, as a resonance's width fixes it whatever sets
    its frequency (Q = 1/(2ζ_d)). (Before the sweep's Q readings had their measured floor
    and the curve was a data set, the whole request was refused.)"""
    import json

    from labrig.identify.parameters import PARAMETERS

    out = tmp_path / "f.toml"
    rc = main(["model", "fit", str(hidden_run.sweep), "--actuator", str(hidden_run.start),
               "--free", ",".join(PARAMETERS), "--out", str(out), "--json"])
    captured = capsys.readouterr()
    summary = json.loads(captured.out)
    assert rc == 0
    # the rest held at the start film, the curve is missed by far more than its σ: said
    assert "warning: noise of curve" in captured.err and "misses what they resolve" in captured.err
    identified = sorted(n for n, p in summary["parameters"].items() if p["identified"])
    assert identified == ["damping_ratio"]
    for name, p in summary["parameters"].items():
        if name != "damping_ratio":
            assert p["stderr"] is None and p["value"] == p["start"]


def test_a_request_the_data_cannot_answer_is_refused_after_the_fit(hidden_run, tmp_path, capsys):
    """One sweep, 20 s at one voltage: neither branch β's Gent limit nor the creep's time
    scale shows in it."""
    out = tmp_path / "f.toml"
    rc, err = run(capsys, str(hidden_run.sweep), "--actuator", str(hidden_run.start),
                  "--free", "J_beta,tau_v_s", "--out", str(out))
    assert rc == 2 and one_line(err) and "determine none of the free parameters" in err
    assert not out.exists()


def test_a_fit_that_does_not_converge_exits_1_and_writes_nothing(
    hidden_run, tmp_path, capsys, monkeypatch
) -> None:
    real = fit_module.least_squares

    def capped(*args, **kw):
        kw["max_nfev"] = 1
        return real(*args, **kw)

    monkeypatch.setattr(fit_module, "least_squares", capped)
    out = tmp_path / "f.toml"
    rc, err = run(capsys, str(hidden_run.track), str(hidden_run.sweep), "--actuator",
                  str(hidden_run.start), "--out", str(out))
    assert rc == 1 and one_line(err) and "did not converge" in err
    assert not out.exists() and not list(tmp_path.glob(".f.toml*"))


def test_an_existing_output_is_never_overwritten(hidden_run, tmp_path, capsys) -> None:
    out = tmp_path / "f.toml"
    out.write_text("mine", encoding="utf-8")
    rc, err = run(capsys, str(hidden_run.sweep), "--actuator", str(hidden_run.start),
                  "--out", str(out))
    assert rc == 2 and one_line(err) and "never overwritten" in err
    assert out.read_text(encoding="utf-8") == "mine"


@pytest.mark.parametrize("missing", ["nothing.h5", "folder"])
def test_missing_sessions_and_empty_folders_are_refused(hidden_run, tmp_path, capsys, missing):
    target = tmp_path / missing
    if missing == "folder":
        target.mkdir()
    rc, err = run(capsys, str(target), "--actuator", str(hidden_run.start),
                  "--out", str(tmp_path / "f.toml"))
    assert rc == 2 and one_line(err)
