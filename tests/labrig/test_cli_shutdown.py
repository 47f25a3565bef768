"""`labrig sweep` as a real process, ended by every terminating signal it can catch (SIGINT,
SIGTERM, SIGHUP, SIGQUIT, and Windows' Ctrl-Break and console close through the handler
routine the guard installs), two signals 5 ms apart, and each DAQ `--fault`: the issue's own
command on the virtual bench's virtual clock.

The processes run side by side (one fixture starts them all; the CPU-bound part is the
interpreter start and the virtual bench), then each test checks one of them: the
documented exit code, a stop event that agrees with `exit_status`, intact `/events`, and a
ramp to 0 V no faster than the bench's ramp rate — in `/raw/drive_V` when it was streamed,
in the `ending` event when it was made on demand — or the drop the design asks for.

The Windows console events run here through `CONSOLE_DRIVER`: the process is `labrig` with
a SIGUSR1 handler that calls the guard's installed console handler routine from a thread of
its own, as Windows calls it (the routine hands the event to the main thread as
`CONSOLE_SIGNAL`, SIGTERM where there is no SIGBREAK, under the event's name).
"""

from __future__ import annotations

import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from labrig.bench import console_control
from labrig.bench.config import load_bench, shipped_config
from labrig.bench.safety import CONSOLE_SIGNAL
from labrig.measure.acquisition import Acquisition
from labrig.session.store import Session, SessionFileError, open_session

ROOT = Path(__file__).parents[2]
COMMAND = ["sweep", "--sim", "--dc-V", "2150", "--ac-V", "150", "--start-Hz", "200", "--stop-Hz",
           "300"]
COMMAND += ["--points", "40"]
EVENT_KINDS = {"info", "warning", "fault", "pause", "resume", "ending", "stop"}
_SIM = load_bench(shipped_config("sim.toml"))
RATE_V_PER_S = _SIM.limits.dc_ramp_V_per_s
# The drive reaches its level, 2300 V peak, after its ramp (1.15 s) plus the write-ahead's
# latency ((W + 1) blocks, docs/decisions/0014-write-ahead.md); 0.25 s of margin after that.
UP_S = 2300 / RATE_V_PER_S + (
    (Acquisition.WRITE_AHEAD_BLOCKS + 1) * _SIM.daq.block_size / _SIM.daq.sample_rate_Hz
)
FAULT_AT_S = round(UP_S + 0.25, 2)  # plant time


TERMINATING = ("SIGINT", "SIGTERM", "SIGHUP", "SIGQUIT", "SIGBREAK")
CONSOLE_DRIVER = """
import signal, sys, threading
from labrig import cli
from labrig.bench import safety

def windows_calls(signum, frame):  # a console event: Windows calls the routine in a new thread
    routine = safety._signals.console_handler
    threading.Thread(target=routine, args=(int(sys.argv[1]),), daemon=True).start()

signal.signal(signal.SIGUSR1, windows_calls)
sys.exit(cli.main(sys.argv[2:]))
"""


@dataclass(frozen=True)
class Case:
    name: str
    signals: tuple[int, ...] = ()  # sent once the drive is up; the second 5 ms after the first
    fault: str | None = None
    code: int = 1
    status: str = "failed"
    how: str = "ramped"
    via: str = "stream"
    reason: str | None = None  # the stop record's reason, when it is known in advance
    console: int | None = None  # a Windows console event, raised by SIGUSR1 (CONSOLE_DRIVER)


def _signal_case(sig: signal.Signals) -> Case:
    verb = "interrupted" if sig == signal.SIGINT else "terminated"
    code = 130 if sig == signal.SIGINT else 128 + sig
    return Case(sig.name, (sig,), code=code, status="aborted", reason=f"{verb} ({sig.name})")


def _console_case(event: int) -> Case:
    name = console_control.EVENT_NAMES[event]
    return Case(
        name,
        (signal.SIGUSR1,),
        code=128 + CONSOLE_SIGNAL,
        status="aborted",
        reason=f"terminated ({name})",
        console=event,
    )


CASES = [
    # the terminating signals a process can catch (POSIX's, and Windows' SIGBREAK)
    *(_signal_case(getattr(signal, n)) for n in TERMINATING if hasattr(signal, n)),
    _console_case(console_control.CTRL_BREAK_EVENT),
    _console_case(console_control.CTRL_CLOSE_EVENT),
    Case(
        "double SIGINT",
        signals=(signal.SIGINT, signal.SIGINT),
        code=130,
        status="aborted",
        how="dropped: emergency stop",
        via="none",
    ),
    Case("buffer-overrun", fault="buffer-overrun", via="on-demand"),
    Case("output-underrun", fault="output-underrun", via="on-demand"),
    Case("device-missing", fault="device-missing", how="dropped: DAQ unavailable", via="none"),
    Case("driver-missing", fault="driver-missing", how="dropped: DAQ unavailable", via="none"),
]


@dataclass
class Ran:
    code: int
    stderr: str
    session: Session


def _recorded_s(path: Path) -> float:
    try:
        s = open_session(path)
    except (SessionFileError, OSError, KeyError):  # not there yet, or mid-creation
        return 0.0
    return len(s.raw["drive_V"]) / s.sample_rate_Hz


def _pending(pid: int, sig: int) -> bool:
    """Whether `sig` is still pending for the process (not yet delivered): the kernel
    merges a second identical signal into a pending one, so on a loaded machine two
    signals sent 5 ms apart could otherwise arrive as one."""
    try:
        with open(f"/proc/{pid}/status", encoding="ascii") as fh:
            status = dict(line.split(":", 1) for line in fh if ":" in line)
    except OSError:
        return False
    mask = int(status.get("ShdPnd", "0").strip(), 16) | int(status.get("SigPnd", "0").strip(), 16)
    return bool(mask & (1 << (sig - 1)))


def _run(case: Case, out: Path) -> tuple[subprocess.Popen, threading.Thread | None]:
    args = [*COMMAND, "--out", str(out)]
    if case.fault:
        args += ["--fault", f"{case.fault}@{FAULT_AT_S}"]
    if case.console is None:
        program = [sys.executable, "-m", "labrig.cli"]
    else:
        program = [sys.executable, "-c", CONSOLE_DRIVER, str(case.console)]
    proc = subprocess.Popen(
        [*program, *args],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        cwd=ROOT,
    )
    if not case.signals:
        return proc, None

    def signal_it() -> None:
        deadline = time.monotonic() + 240
        up = UP_S + 0.15  # until the drive is at its level
        while _recorded_s(out) < up and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)
        first = time.monotonic()
        for i, sig in enumerate(case.signals):
            if i:  # 5 ms after the first, once the kernel has delivered it (see _pending)
                deadline = time.monotonic() + 2
                while _pending(proc.pid, case.signals[0]) and time.monotonic() < deadline:
                    time.sleep(0.0005)
                time.sleep(max(0.0, first + 0.005 - time.monotonic()))
            proc.send_signal(sig)

    thread = threading.Thread(target=signal_it, daemon=True)
    thread.start()
    return proc, thread


@pytest.fixture(scope="module")
def ran(tmp_path_factory) -> dict[str, Ran]:
    folder = tmp_path_factory.mktemp("cli-shutdown")
    started = {c.name: _run(c, folder / f"{i}.h5") for i, c in enumerate(CASES)}
    results = {}
    for i, case in enumerate(CASES):
        proc, thread = started[case.name]
        _, stderr = proc.communicate(timeout=300)
        if thread is not None:
            thread.join()
        results[case.name] = Ran(proc.returncode, stderr, open_session(folder / f"{i}.h5"))
    return results


def _peak_fall_V_per_s(drive: np.ndarray, fs: float, block: int = 2000) -> float:
    n = len(drive) // block * block
    peaks = drive[:n].reshape(-1, block).max(axis=1)
    return float(np.max(-np.diff(peaks), initial=0.0)) * fs / block


@pytest.mark.parametrize("case", CASES, ids=[c.name for c in CASES])
def test_the_sweep_ends_as_documented(ran, case) -> None:
    """Guards `labrig sweep` against unramped exits on signals and DAQ faults, a stop event
    that contradicts exit_status (SIGTERM used to leave `stop: success`), and a second
    signal that corrupts /events."""
    result = ran[case.name]
    assert result.code == case.code, result.stderr
    assert "Traceback" not in result.stderr
    s = result.session
    assert s.complete and s.attrs["exit_status"] == case.status, s.attrs["reason"]
    assert s.stop_message == f"{case.status}: {s.attrs['reason']}"
    if case.reason is not None:  # the signal (or console event) is named in the record
        assert s.attrs["reason"] == case.reason
    assert all(kind in EVENT_KINDS and message for _, kind, message in s.events)
    kinds = [k for _, k, _ in s.events]
    last_stop = len(kinds) - 1 - kinds[::-1].index("stop")
    assert kinds[last_stop - 1] == "ending"  # the run's last two, then the analysis' warnings
    assert set(kinds[last_stop + 1 :]) <= {"warning"}
    ending = s.ending
    assert ending is not None and (ending.how, ending.via) == (case.how, case.via)
    if ending.via == "stream":  # the ramp is in /raw, and ends at 0 V
        drive = s.raw["drive_V"]
        assert drive[-1] == 0.0 and drive.max() > 2000
        assert _peak_fall_V_per_s(drive, s.sample_rate_Hz) <= RATE_V_PER_S * 1.05
        # the virtual amplifier's own HV (the monitor) followed the command down
        assert abs(s.raw["hv_monitor_V"][-200:]).max() < 50
    elif ending.via == "on-demand":  # the ramp is in the ending: from the measured HV, slowly
        assert ending.from_hv_V > 1900 and ending.commanded_hv_V == 0.0
        assert 0 < ending.rate_V_per_s <= RATE_V_PER_S * (1 + 1e-9)
    else:  # dropped by design: the step is on record
        assert ending.ramp_s == 0.0 and ending.commanded_hv_V > 1900
