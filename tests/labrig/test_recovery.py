"""After a fault, an emergency stop or any failed run, the next run starts normally, in the
same process: through the CLI-level API, a campaign, and the GUI worker (issue 16, defect 1).

Before, the guard kept the last queued HV (about 2 kV) after the safe state's 0 V write,
so every later start was refused with a dV/dt violation (each refusal writing an empty
"failed" session), and the virtual amplifier stayed at the old HV, so the next run failed
its monitor check at once.
"""

from __future__ import annotations

import threading
import time

import pytest

import labrig.gui.worker as worker_module
import labrig.reports.campaign as reports_campaign
from labrig.bench.config import load_bench
from labrig.bench.instruments import open_bench
from labrig.campaign import load_campaign, run_campaign
from labrig.cli import main
from labrig.drivers.daq import DeviceMissingError
from labrig.gui.worker import LiveRunner, RunFinished, open_gui_bench
from labrig.measure.measurement import run_sweep
from labrig.session.records import Point
from labrig.session.store import open_session
from tests.labrig.conftest import quick_sweep
from tests.labrig.fast_bench import write_fast_config

SWEEP = dict(dc_V=500.0, ac_V=50.0, start_hz=200.0, stop_hz=300.0, points=2)


@pytest.fixture
def fast_toml(tmp_path):
    return write_fast_config(tmp_path / "bench")


def estop_at_first_point(holder: dict):
    """A record sink that presses the emergency stop from another thread at the first point."""

    def sink(record) -> None:
        if isinstance(record, Point) and not holder.get("done"):
            holder["done"] = True
            t = threading.Thread(target=holder["engine"].emergency_stop)
            t.start()
            t.join()

    return sink


@pytest.mark.parametrize("first", ["buffer-overrun", "output-underrun", "overcurrent", "estop"])
def test_the_api_runs_again_on_the_same_bench(fast_toml, tmp_path, first) -> None:
    """Guards the guard's and the virtual amplifier's state across runs on one bench."""
    faults = () if first == "estop" else ((first, 0.6),)
    bench = open_bench(load_bench(fast_toml), faults=faults)
    try:
        holder: dict = {}
        sinks = [estop_at_first_point(holder)] if first == "estop" else []
        failed = run_sweep(
            bench,
            quick_sweep(**SWEEP),
            tmp_path / "first.h5",
            record_sinks=sinks,
            engine_hook=lambda e: holder.__setitem__("engine", e),
        )
        assert failed.result.exit_status in ("failed", "aborted")
        assert bench.guard.last_hv_V == 0.0
        again = run_sweep(bench, quick_sweep(**SWEEP), tmp_path / "again.h5")
        assert again.result.exit_status == "success", again.result.reason
        assert open_session(tmp_path / "again.h5").attrs["exit_status"] == "success"
    finally:
        bench.close()


def test_the_command_line_runs_again_in_the_same_process(fast_toml, tmp_path, capsys) -> None:
    """Guards process-wide state (signal routing, handlers, atexit) left by a failed run."""
    args = ["sweep", "--config", str(fast_toml), "--dc-V", "500", "--ac-V", "50"]
    args += ["--start-Hz", "200", "--stop-Hz", "300", "--points", "2"]
    assert main([*args, "--out", str(tmp_path / "a.h5"), "--fault", "buffer-overrun@0.6"]) == 1
    assert main([*args, "--out", str(tmp_path / "b.h5")]) == 0
    assert open_session(tmp_path / "b.h5").attrs["exit_status"] == "success"
    capsys.readouterr()


def test_a_campaign_runs_again_after_a_failed_one(fast_toml, tmp_path, monkeypatch) -> None:
    """Guards a campaign after a faulted campaign in the same process. (The summary's
    figures take seconds and are tested in test_campaign.py; they are left out here.)"""
    monkeypatch.setattr(reports_campaign, "write_figures", lambda result, config: None)
    toml = tmp_path / "c.toml"
    toml.write_text(
        'name = "again"\n[defaults]\nac_V = 50\nstart_hz = 200\nstop_hz = 300\npoints = 2\n'
        "[defaults.settle]\nmin_s = 0.05\nmin_cycles = 5\nring_constants = 1\nmax_s = 0.3\n"
        "[defaults.integrate]\nmin_s = 0.1\nmin_cycles = 5\nmax_s = 0.2\n"
        "[[sweep]]\ndc_V = 500\n",
        encoding="utf-8",
    )
    campaign, config = load_campaign(toml), load_bench(fast_toml)
    first = run_campaign(campaign, config, tmp_path / "first", faults=(("output-underrun", 0.6),))
    assert first.stopped_early and first.outcomes[0].result.exit_status == "failed"
    again = run_campaign(campaign, config, tmp_path / "again")
    assert again.stopped_early is None and again.outcomes[0].result.exit_status == "success"


@pytest.mark.parametrize("first", ["estop", "buffer-overrun"])
def test_the_gui_worker_starts_again_after_a_failed_run(
    fast_toml, tmp_path, monkeypatch, first
) -> None:
    """Guards the GUI's Start after an emergency stop or a DAQ fault: no refusal, no empty
    failed file, a successful second run."""
    faults = () if first == "estop" else ((first, 0.6),)
    # no idle monitor: the fault is scheduled in plant time for the first run's first point
    runner = LiveRunner(open_gui_bench(load_bench(fast_toml), speed=None, faults=faults),
                        tmp_path, monitor=False)
    real = worker_module.run_sweep
    pressed: dict = {}

    def with_estop(bench, settings, path, record_sinks=(), **kw):
        def sink(record) -> None:
            if first == "estop" and isinstance(record, Point) and not pressed:
                pressed["at"] = record.frequency_Hz
                t = threading.Thread(target=runner.emergency_stop)  # as from the Qt thread
                t.start()
                t.join()

        return real(bench, settings, path, record_sinks=[*record_sinks, sink], **kw)

    monkeypatch.setattr(worker_module, "run_sweep", with_estop)
    try:
        outcomes = []
        for name in ("first.h5", "second.h5"):
            runner.start_sweep(quick_sweep(**SWEEP), tmp_path / name)
            assert runner.join(120)
            done = [m for m in runner.drain() if isinstance(m, RunFinished)]
            assert len(done) == 1 and done[0].error is None, done
            outcomes.append(done[0].outcome.result.exit_status)
        assert outcomes == ["aborted" if first == "estop" else "failed", "success"]
    finally:
        runner.close()
    assert sorted(p.name for p in tmp_path.glob("*.h5")) == ["first.h5", "second.h5"]


def test_a_card_gone_before_the_run_is_a_failed_run_not_a_dead_bench_thread(
    fast_toml, tmp_path, monkeypatch
) -> None:
    """The card fails while it is set up for the next run (between runs, as when it is
    unplugged): that is reported as the run's failure, and the bench thread lives on to
    answer the next Start. It used to die in `ready_for_stream`, with no message and no
    safe state."""
    runner = LiveRunner(open_gui_bench(load_bench(fast_toml), speed=None), tmp_path,
                        monitor=False)
    real = runner.bench.ready_for_stream
    try:
        outcomes = []
        for name in ("first.h5", "second.h5", "third.h5"):
            if name == "second.h5":
                def gone() -> None:
                    raise DeviceMissingError("device 'PXI1Slot2' not found", -200220)

                monkeypatch.setattr(runner.bench, "ready_for_stream", gone)
            elif name == "third.h5":
                monkeypatch.setattr(runner.bench, "ready_for_stream", real)
            runner.start_sweep(quick_sweep(**SWEEP), tmp_path / name)
            assert runner.join(60)
            (done,) = [m for m in runner.drain() if isinstance(m, RunFinished)]
            outcomes.append("failed: " + done.error if done.outcome is None
                            else done.outcome.result.exit_status)
            assert runner._thread is not None and runner._thread.is_alive()
        assert outcomes[0] == outcomes[2] == "success"
        assert outcomes[1].startswith("failed: ") and "-200220" in outcomes[1]
    finally:
        runner.close()


def test_an_unexpected_failure_of_the_idle_monitor_is_reported_and_the_thread_lives_on(
    fast_toml, tmp_path, caplog
) -> None:
    """The idle monitor (between runs) meets an error nobody foresaw while it streams, and
    then a safe state that fails as well: it says so and starts again, and the next Start
    still runs."""
    runner = LiveRunner(open_gui_bench(load_bench(fast_toml), speed=None), tmp_path)
    bench = runner.bench
    real_block, real_safe = runner._on_block, bench.safe_state
    calls = {"blocks": 0, "safe": 0}

    def broken_block(block) -> None:
        calls["blocks"] += 1
        if calls["blocks"] == 3:
            raise RuntimeError("an error nobody foresaw")
        real_block(block)

    class BrokenSafe:  # the bench's SafeState, failing once after it has done its work
        def __call__(self) -> None:
            calls["safe"] += 1
            real_safe()
            if calls["safe"] == 1:
                raise RuntimeError("and the safe state's report failed too")

        def __getattr__(self, name: str):
            return getattr(real_safe, name)

    broken_safe = BrokenSafe()

    runner._on_block = broken_block  # type: ignore[method-assign]
    bench.safe_state = broken_safe  # type: ignore[method-assign]
    try:
        deadline = time.monotonic() + 30
        while calls["blocks"] < 6 and time.monotonic() < deadline:  # failed, then streams again
            time.sleep(0.02)
        assert calls["blocks"] >= 6 and calls["safe"] >= 1, (calls, runner.monitor_error)
        # said on the log with its traceback (monitor_error is cleared once it streams again)
        assert any("an error nobody foresaw" in r.getMessage() and r.levelname == "ERROR"
                   and r.exc_info for r in caplog.records)
        assert runner._thread is not None and runner._thread.is_alive()
        runner.start_sweep(quick_sweep(**SWEEP), tmp_path / "after.h5")
        assert runner.join(60)
        (done,) = [m for m in runner.drain() if isinstance(m, RunFinished)]
        assert done.error is None and done.outcome.result.exit_status == "success"
    finally:
        runner._on_block, bench.safe_state = real_block, real_safe  # type: ignore[method-assign]
        runner.close()
