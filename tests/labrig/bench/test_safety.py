"""The HV guard: each limit refuses a block whole, ramps pass, 0 V on every exit path."""

from __future__ import annotations

import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

from labrig.bench.safety import (
    Guard,
    GuardViolation,
    Limits,
    MonitorCheck,
    MonitorMismatch,
    SafeState,
    exit_guard,
)
from labrig.drivers.daq import AiChannel, AoChannel, DaqBase, DaqConfig

FS = 20_000.0
LIMITS = Limits(
    max_hv_V=5000.0,
    max_slew_V_per_s=2e6,
    max_current_A=1e-3,
    load_capacitance_F=200e-12,
    dc_ramp_V_per_s=5000.0,
)


class RecordingDaq(DaqBase):
    """A DAQ double that records on-demand writes and stops (the guard's view of a card)."""

    def __init__(self) -> None:
        super().__init__()
        self.now: list[list[float]] = []
        self.stops = 0

    def _do_configure(self, config): ...
    def _do_write(self, block): ...
    def _do_start(self): ...
    def _do_read(self, out, timeout_s):
        return out.shape[1]

    def _do_write_now(self, values):
        self.now.append(list(values))

    def _do_stop(self):
        self.stops += 1

    def _do_close(self): ...


def config() -> DaqConfig:
    return DaqConfig(
        "Dev",
        FS,
        (AiChannel("laser", "Dev/ai0"),),
        (AoChannel("drive", "Dev/ao0"),),
        block_size=100,
    )


def test_command_scales_by_the_gain_and_remembers_the_last_sample() -> None:
    guard = Guard(LIMITS, 2000.0, FS)
    hv = guard.ramp(0.0, 2150.0)
    ao = guard.command(hv)
    np.testing.assert_allclose(ao, hv / 2000.0)
    assert guard.last_hv_V == pytest.approx(2150.0)
    assert np.max(np.diff(hv)) * FS <= LIMITS.dc_ramp_V_per_s * 1.0001


@pytest.mark.parametrize(
    ("block", "needle"),
    [
        (np.full(10, 5200.0), "exceeds the bench limit 5000.0 V by 200.0 V"),
        (np.array([0.0, -1.0]), "negative; the bench is unipolar"),
        (np.array([0.0, 200.0]), "dV/dt 4e+06 V/s exceeds the limit 2e+06 V/s"),
        (np.array([float("nan")]), "NaN"),
    ],
)
def test_each_limit_refuses_the_whole_block(block, needle) -> None:
    guard = Guard(LIMITS, 2000.0, FS)
    with pytest.raises(GuardViolation) as info:
        guard.command(block)
    assert needle in str(info.value)
    assert guard.last_hv_V == 0.0  # nothing of the block was accepted


def test_current_limit_for_the_load_capacitance() -> None:
    tight = Limits(5000.0, 1e9, 1e-3, 2e-9, 5000.0)  # 2 nF: 50 V/sample → 2 mA
    with pytest.raises(GuardViolation, match=r"current C·dV/dt = 2 mA .* \(×2\)"):
        Guard(tight, 2000.0, FS).command(np.array([0.0, 50.0]))


def test_field_limit_lowers_the_voltage_limit() -> None:
    guard = Guard(LIMITS, 2000.0, FS, field_limit_hv_V=4000.0)
    assert guard.max_hv_V == 4000.0
    guard.command(guard.ramp(0, 3900.0))
    with pytest.raises(GuardViolation, match=r"true-field limit 4000\.0 V"):
        guard.command(np.full(4, 4000.5))
    assert guard.max_ac_V(3000.0) == 1000.0 and guard.max_ac_V(100.0) == 100.0


def test_setpoints_beyond_the_limits_are_refused_before_they_start() -> None:
    guard = Guard(LIMITS, 2000.0, FS)
    guard.check_setpoint(2150.0, 150.0, 500.0)
    with pytest.raises(GuardViolation, match="= 5100 V exceeds the bench limit 5000 V"):
        guard.check_setpoint(4950.0, 150.0, 10.0)
    with pytest.raises(GuardViolation, match="would go negative"):
        guard.check_setpoint(100.0, 150.0, 10.0)
    with pytest.raises(GuardViolation, match="slews"):
        guard.check_setpoint(2150.0, 1000.0, 500.0)
    with pytest.raises(GuardViolation, match="draws"):
        Guard(Limits(5000.0, 1e9, 1e-3, 25e-9, 5000.0), 2000.0, FS).check_setpoint(
            2150.0, 150.0, 500.0
        )


def test_monitor_check_with_delay_tolerance_and_current() -> None:
    check = MonitorCheck(
        hv_tolerance_V=20.0, hv_tolerance_fraction=0.02, delay_samples=3, current_limit_A=5e-3
    )
    cmd = np.linspace(0, 2000, 50)
    mon = np.concatenate([np.zeros(3), cmd[:-3]]) + 5.0
    check.check(cmd, mon, np.zeros(50))
    with pytest.raises(MonitorMismatch, match="interlock open"):
        check.check(cmd, np.zeros(50), np.zeros(50))
    with pytest.raises(MonitorMismatch, match="overcurrent"):
        check.check(cmd, mon, np.full(50, 6e-3))


def test_safe_state_writes_zero_and_stops_and_is_idempotent() -> None:
    daq = RecordingDaq()
    safe = SafeState(daq)
    safe()  # unconfigured: nothing to do, no error
    daq.configure(config())
    daq.write(np.full((1, 100), 1.0))
    daq.start()
    safe()
    safe()
    assert daq.now == [[0.0], [0.0]] and daq.stops == 1
    daq.close()
    safe()  # closed: nothing more
    assert len(daq.now) == 2


def test_exit_guard_runs_on_exceptions() -> None:
    calls: list[str] = []
    with pytest.raises(RuntimeError), exit_guard(lambda: calls.append("zero")):
        raise RuntimeError("analysis failed")
    assert calls == ["zero"]


# SIGTERM: SystemExit(143); SIGINT: KeyboardInterrupt, which Python ends as death by SIGINT
@pytest.mark.parametrize(("sig", "code"), [(signal.SIGTERM, 143), (signal.SIGINT, -signal.SIGINT)])
def test_exit_guard_runs_on_signals(tmp_path, sig, code) -> None:
    marker = tmp_path / "zero"
    script = textwrap.dedent(f"""
        import pathlib, sys, time
        from labrig.bench.safety import exit_guard
        def zero():
            with open({str(marker)!r}, "a") as fh:
                fh.write("0V\\n")
        with exit_guard(zero):
            print("ready", flush=True)
            time.sleep(30)
    """)
    proc = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True)
    assert proc.stdout is not None and proc.stdout.readline().strip() == "ready"
    time.sleep(0.1)
    proc.send_signal(sig)
    assert proc.wait(timeout=20) == code
    assert marker.read_text().count("0V") >= 1


def test_a_second_interrupt_during_the_safe_state_does_not_deadlock(tmp_path) -> None:
    marker = tmp_path / "zero"
    script = textwrap.dedent(f"""
        import os, signal, threading, time
        import numpy as np
        from labrig.drivers.daq import AiChannel, AoChannel, DaqBase, DaqConfig
        from labrig.bench.safety import SafeState, exit_guard

        class SlowStopDaq(DaqBase):
            def _do_configure(self, config): pass
            def _do_write(self, block): pass
            def _do_start(self): pass
            def _do_read(self, out, timeout_s): return out.shape[1]
            def _do_write_now(self, values):
                with open({str(marker)!r}, "a") as fh:
                    fh.write(f"{{values[0]}}\\n")
            def _do_stop(self): time.sleep(0.6)
            def _do_close(self): pass

        daq = SlowStopDaq()
        daq.configure(DaqConfig("D", 1000.0, (AiChannel("laser", "D/ai0"),),
                                (AoChannel("drive", "D/ao0"),), 10))
        daq.write(np.ones((1, 10)))
        daq.start()
        safe = SafeState(daq)
        threading.Timer(0.2, lambda: os.kill(os.getpid(), signal.SIGINT)).start()
        with exit_guard(safe):
            safe()  # the interrupt arrives while this call is inside stop()
    """)
    proc = subprocess.run(
        [sys.executable, "-c", script], timeout=20, capture_output=True, text=True, check=False
    )
    assert proc.returncode == -signal.SIGINT, proc.stderr
    assert marker.read_text().split() and set(marker.read_text().split()) == {"0.0"}


@pytest.mark.parametrize(
    ("fault", "cause", "how"),
    [
        ("interlock-open", "interlock open or amplifier disabled under load", "ramped"),
        ("overcurrent", "overcurrent — breakdown of the actuator", "dropped: overcurrent"),
    ],
)
def test_an_interlock_opened_under_load_is_told_from_a_breakdown(
    sim_bench, tmp_path, fault, cause, how
) -> None:
    """Guards the cause on record: at 2150 V both faults collapse the HV monitor and drive
    the current past the 18 mA check (the film discharging at the amplifier's 20 mA after
    the interlock opens), and the open interlock used to be recorded as "dropped:
    overcurrent". The oracle is the fault the virtual plant was given; the current's sign
    against the HV tells them apart (back out of the film vs sourced into a puncture)."""
    from labrig.measure.measurement import run_sweep
    from tests.labrig.conftest import quick_sweep

    bench = sim_bench(faults=((fault, 1.5),))
    outcome = run_sweep(bench, quick_sweep(dc_V=2150.0, ac_V=150.0), tmp_path / "s.h5")
    result = outcome.result
    assert result.exit_status == "failed" and cause in result.reason, result.reason
    assert result.ending is not None and result.ending.how == how
    assert bench.plant is not None and bench.plant.faults[0].name == fault


def test_the_discharge_rule_reads_the_currents_sign_against_the_hv() -> None:
    """Synthetic traces (a closed form: I = C·dV/dt of a falling output is negative on a
    positive HV), including the sign on a bipolar bench's negative half."""
    check = MonitorCheck(
        hv_tolerance_V=20.0, hv_tolerance_fraction=0.02, delay_samples=0, current_limit_A=18e-3
    )
    cmd = np.full(40, 2000.0)
    falling = np.concatenate([np.full(10, 2000.0), np.linspace(2000, 0, 30)])
    with pytest.raises(MonitorMismatch, match="interlock open") as raised:
        check.check(cmd, falling, np.concatenate([np.zeros(10), np.full(30, -20e-3)]))
    assert not raised.value.overcurrent
    with pytest.raises(MonitorMismatch, match="breakdown") as raised:
        check.check(cmd, np.concatenate([np.full(10, 2000.0), np.zeros(30)]),
                    np.concatenate([np.zeros(10), np.full(30, 20e-3)]))
    assert raised.value.overcurrent
    # the negative half of a bipolar drive: a discharge is then a positive current
    with pytest.raises(MonitorMismatch, match="interlock open") as raised:
        check.check(-cmd, -falling, np.concatenate([np.zeros(10), np.full(30, 20e-3)]))
    assert not raised.value.overcurrent
