"""The window's film fit without a window: it runs in a process of its own, its band holds
the plant's truth, it can be cancelled, and bad input is one line.

The oracle is the virtual plant's own natural frequency of a hidden film (a seeded draw no
test states, labrig.identify.hidden_film), which the fit never reads."""

from __future__ import annotations

import os
import time

from labrig.gui.film_fit import FilmFit, FitError, FitJob, FitRequest, run_fit
from labrig.models import FullModel, load_actuator, small_signal
from labrig.session.store import SessionWriter
from tests.gui.conftest import plant_resonance_Hz

#: Voltages neither the tracking run (500 … 4500 V) nor the sweep (3000 V) measured.
UNMEASURED_V = (1000.0, 2000.0, 4000.0)


def _wait(job: FitJob, timeout_s: float = 300.0) -> FilmFit | FitError:
    deadline = time.monotonic() + timeout_s
    while not job.done:
        assert time.monotonic() < deadline, "the fit did not end"
        job.poll()
        time.sleep(0.05)
    assert job.outcome is not None
    return job.outcome


def test_the_fit_runs_in_its_own_process_and_its_band_holds_the_plants_truth(hidden_run):
    request = FitRequest(hidden_run.start, (hidden_run.track, hidden_run.sweep), 5000.0)
    job = FitJob(request)
    fit = _wait(job)
    assert isinstance(fit, FilmFit), fit
    assert fit.pid != os.getpid()  # not this process, so not the Qt thread either
    assert job.stage is not None and job.stage.index == 2  # every stage was reported
    start = FullModel(load_actuator(hidden_run.start))
    for v in UNMEASURED_V:
        truth = plant_resonance_Hz(hidden_run.config, v)
        at = fit.curves.at(v)
        assert at is not None
        f, sigma = at
        assert 0 < sigma < 0.2
        assert abs(f - truth) <= sigma, (v, f, sigma, truth)  # within its 68 % band
        assert abs(small_signal(start, v).frequency_hz - truth) > 5 * sigma  # not void
    # the start curve is the start film's own model
    assert abs(fit.curves.start_Hz[10] - small_signal(start, fit.curves.dc_V[10]).frequency_hz
               ) < 1e-9


def test_the_summary_names_what_was_identified_and_what_not(hidden_fit) -> None:
    lines = hidden_fit.summary_lines()
    assert lines[0].startswith(f"χ²_red {hidden_fit.chi2_red:.3g}")
    for row in hidden_fit.rows:
        if row.identified:
            assert any(line.startswith(f"{row.name} = ") and "±" in line for line in lines)
        else:  # named, never with a σ
            assert row.value == row.start
            assert not any(line.startswith(f"{row.name} = ") for line in lines)
            assert any(line.startswith("not identified") and row.name in line for line in lines)


def test_a_cancelled_fit_ends_at_once(hidden_run) -> None:
    """Cancel returns without waiting for the process (the Qt thread calls it); the
    terminated process has ended within 5 s."""
    job = FitJob(FitRequest(hidden_run.start, (hidden_run.track, hidden_run.sweep), 5000.0))
    began = time.monotonic()
    job.cancel()
    assert time.monotonic() - began < 1.0
    assert isinstance(job.outcome, FitError) and "cancelled" in job.outcome.message
    while job._process.is_alive() and time.monotonic() - began < 5.0:
        time.sleep(0.05)
    assert not job._process.is_alive()
    assert job.poll() == []


def test_a_session_with_nothing_to_fit_is_one_line(hidden_run, tmp_path) -> None:
    empty = tmp_path / "empty.h5"
    with SessionWriter(empty, backend="sim", config_text="[daq]\n\n[sweep]\ndc_V = 1.0\n",
                       sample_rate_Hz=5000.0,
                       actuator_text=hidden_run.start.read_text(encoding="utf-8")) as w:
        w.append_event(0.0, "info", "nothing measured")
    out = run_fit(FitRequest(hidden_run.start, (empty,), 5000.0))
    assert isinstance(out, FitError)
    assert "holds no quantity the model predicts" in out.message and "\n" not in out.message


def test_a_fit_the_data_cannot_answer_is_one_line(hidden_run) -> None:
    """One sweep, 20 s at one voltage: neither branch β's Gent limit nor the creep's time
    scale shows in it."""
    out = run_fit(FitRequest(hidden_run.start, (hidden_run.sweep,), 5000.0,
                             free=("J_beta", "tau_v_s")))
    assert isinstance(out, FitError)
    assert "determine none of the free parameters" in out.message and "\n" not in out.message
