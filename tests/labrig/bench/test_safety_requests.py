"""The safe state's 0 V write whatever stop() does, and signals as requests (bench/safety.py).

In-process: the signals are sent to this process with `os.kill` from the main thread, where
Python runs their handlers between two bytecodes, as it does in `labrig sweep`.
"""

from __future__ import annotations

import os
import signal
import sys
import threading
import time

import numpy as np
import pytest

from labrig.bench import console_control, safety
from labrig.bench.safety import (
    CATCHABLE_SIGNALS,
    Guard,
    SafeState,
    StopControl,
    Terminated,
    _Signals,
    driving,
    exit_guard,
    exit_reason,
    signal_requests,
)
from labrig.drivers.daq import DaqFault
from tests.labrig.bench.test_safety import LIMITS, RecordingDaq, config


class StopRaises(RecordingDaq):
    """A DAQ whose stop() fails (a card that lost its stream, or a broken driver)."""

    def __init__(self, error: BaseException) -> None:
        super().__init__()
        self.error = error

    def _do_stop(self) -> None:
        self.stops += 1
        raise self.error


def running(daq: RecordingDaq) -> RecordingDaq:
    daq.configure(config())
    daq.write(np.full((1, 100), 1.0))
    daq.start()
    return daq


@pytest.mark.parametrize("error", [DaqFault("stop failed", -200010), KeyboardInterrupt()])
def test_the_0_V_write_happens_when_stop_raises(error) -> None:
    """Guards against a safe state that skips its 0 V write when the DAQ's stop() raises
    (a fault, or even an interrupt arriving inside stop)."""
    daq = running(StopRaises(error))
    guard = Guard(LIMITS, 2000.0, 20_000.0)
    guard.last_hv_V = 2150.0
    safe = SafeState(daq, guard)
    if isinstance(error, KeyboardInterrupt):
        with pytest.raises(KeyboardInterrupt):
            safe()
    else:
        safe()
    assert daq.stops == 1 and daq.now == [[0.0]]
    if not isinstance(error, KeyboardInterrupt):
        assert guard.last_hv_V == 0.0  # and the guard knows the output is at 0 V


def test_an_emergency_latches_until_the_next_stream() -> None:
    """Guards the latch that keeps an on-demand ramp from writing after an emergency stop."""
    daq = running(RecordingDaq())
    safe = SafeState(daq)
    assert safe.write_step([0.5]) and daq.now == [[0.5]]
    safe.emergency()
    assert not safe.write_step([0.4]) and daq.now == [[0.5], [0.0]]
    safe.rearm()
    assert safe.write_step([0.1])


def _handlers() -> tuple[object, object]:
    return signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)


def _kill(sig: int) -> None:
    os.kill(os.getpid(), sig)
    time.sleep(0.01)  # the handler runs at the next bytecode boundary of this thread


@pytest.mark.parametrize("how", ["normal", "exception", "signal", "signal while driving"])
def test_signal_handlers_are_restored_after_exit_guard(how) -> None:
    """Guards against an exit_guard that leaves its handlers installed (a later Ctrl-C would
    then go to a guard that no longer exists), however the guarded block ends."""

    def mine(signum, frame) -> None:  # a program's own handler, installed before the guard
        raise AssertionError("not reached")

    before = (signal.signal(signal.SIGINT, mine), signal.signal(signal.SIGTERM, mine))
    try:
        zeros: list[str] = []
        expected = {"normal": None, "exception": RuntimeError}.get(how, KeyboardInterrupt)
        try:
            with exit_guard(lambda: zeros.append("0 V")):
                assert _handlers() != (mine, mine)
                if how == "exception":
                    raise RuntimeError("boom")
                if how == "signal":
                    _kill(signal.SIGINT)
                if how == "signal while driving":
                    control = StopControl(lambda: zeros.append("0 V at once"))
                    with driving(control):
                        _kill(signal.SIGINT)
                        assert control.reason == "interrupted (SIGINT)"  # asked, not raised
        except BaseException as exc:
            assert expected is not None and isinstance(exc, expected)
        else:
            assert expected is None
        assert zeros[-1] == "0 V"
        assert _handlers() == (mine, mine)
    finally:
        signal.signal(signal.SIGINT, before[0])
        signal.signal(signal.SIGTERM, before[1])


def test_first_signal_asks_second_drops_from_another_thread_third_raises() -> None:
    """Guards the routing: the handler itself does no DAQ work (it runs in the thread that
    may be mid-call); the second signal's 0 V comes from another thread."""
    calls: list[tuple[str, str]] = []

    class Target:
        def request_stop(self, reason: str) -> None:
            calls.append(("request", threading.current_thread().name))

        def emergency_stop(self, reason: str = "emergency stop") -> None:
            calls.append(("0 V", threading.current_thread().name))
            assert "second SIGTERM" in reason

    with pytest.raises(Terminated) as raised, signal_requests(), driving(Target()):
        _kill(signal.SIGTERM)
        _kill(signal.SIGTERM)
        deadline = time.monotonic() + 5
        while len(calls) < 2 and time.monotonic() < deadline:
            time.sleep(0.01)
        with pytest.raises(Terminated):
            _kill(signal.SIGTERM)
    assert raised.value.code == 143
    assert calls[0] == ("request", "MainThread")
    assert calls[1][0] == "0 V" and calls[1][1] != "MainThread"


def test_a_deferred_signal_reaches_a_run_that_starts_later_and_ends_the_block() -> None:
    """Guards the hand-over: a signal that came while one run was ending is passed to the
    next one at once (a campaign never starts its next sweep as if nothing happened)."""
    first, second = StopControl(lambda: None), StopControl(lambda: None)
    with pytest.raises(KeyboardInterrupt), signal_requests():
        with driving(first):
            _kill(signal.SIGINT)
        with driving(second):
            assert second.reason == "interrupted (SIGINT)"


def test_two_signals_python_runs_one_handler_for_still_count_as_two(monkeypatch) -> None:
    """Guards the double signal when the main thread is busy in C code: Python then runs the
    handler once for both deliveries; the wakeup fd still counts two, so the second one is
    still the emergency stop. (The main thread blocks SIGINT and sleeps through both, so the
    kernel hands them to the sender thread, where the C-level handler runs twice.)"""
    calls: list[str] = []
    counted: list[int] = []
    real = _Signals._deliveries

    def spy(self, signum: int) -> int:
        counted.append(real(self, signum))
        return counted[-1]

    monkeypatch.setattr(_Signals, "_deliveries", spy)

    class Target:
        def request_stop(self, reason: str) -> None:
            calls.append("request")

        def emergency_stop(self, reason: str = "emergency stop") -> None:
            calls.append("0 V")

    go = threading.Event()

    def sender() -> None:
        go.wait()
        time.sleep(0.05)  # the main thread is inside its sleep by now
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(0.005)
        os.kill(os.getpid(), signal.SIGINT)

    thread = threading.Thread(target=sender)  # started before the mask: SIGINT open there
    thread.start()
    with pytest.raises(KeyboardInterrupt), signal_requests(), driving(Target()):
        signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
        try:
            go.set()
            time.sleep(0.5)  # one C call: no bytecode, so no handler, until it returns
        finally:
            signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
        deadline = time.monotonic() + 5
        while len(calls) < 2 and time.monotonic() < deadline:
            time.sleep(0.01)
    thread.join()
    assert counted == [2]  # one handler call for both
    assert calls == ["request", "0 V"]


@pytest.mark.parametrize("sig", CATCHABLE_SIGNALS, ids=[s.name for s in CATCHABLE_SIGNALS])
def test_every_catchable_signal_is_a_request_and_ends_the_block_under_its_name(sig) -> None:
    """Guards SIGHUP and SIGQUIT (a closed terminal, Ctrl-\\), which once left the output at
    its level: each catchable signal asks for the ramped stop, the block then ends with the
    signal's own exit code (128 + its number; KeyboardInterrupt for SIGINT), and every
    handler is restored afterwards."""
    before = {s: signal.getsignal(s) for s in CATCHABLE_SIGNALS}
    control = StopControl(lambda: None)
    expected = KeyboardInterrupt if sig == signal.SIGINT else Terminated
    with pytest.raises(expected) as raised, signal_requests(), driving(control):
        assert all(signal.getsignal(s) != before[s] for s in CATCHABLE_SIGNALS)
        _kill(sig)
        assert not control.emergency
    verb = "interrupted" if sig == signal.SIGINT else "terminated"
    assert control.reason == f"{verb} ({sig.name})"
    if expected is Terminated:
        assert raised.value.code == 128 + sig and raised.value.name == sig.name
        assert exit_reason(raised.value) == f"terminated ({sig.name})"
    assert {s: signal.getsignal(s) for s in CATCHABLE_SIGNALS} == before


def test_the_posix_terminating_signals_are_all_caught() -> None:
    """The list itself, against POSIX's terminating signals a process can catch."""
    if sys.platform != "win32":
        names = {s.name for s in CATCHABLE_SIGNALS}
        assert {"SIGINT", "SIGTERM", "SIGHUP", "SIGQUIT"} <= names


@pytest.mark.parametrize(
    ("code", "name"),
    [
        (console_control.CTRL_BREAK_EVENT, "SIGBREAK"),
        (console_control.CTRL_CLOSE_EVENT, "CTRL_CLOSE_EVENT"),
    ],
)
def test_a_console_event_from_windows_thread_is_the_same_request(monkeypatch, code, name):
    """Ctrl-Break and closing the console, through the handler routine the guard installs,
    called from another thread as Windows calls it: the run is asked to ramp (in the main
    thread, as for SIGINT), the block ends under the event's name, and a close waits until
    the program has finished before it returns (Windows ends the process then)."""
    monkeypatch.setattr(safety._signals, "finished", threading.Event())
    calls: list[tuple[str, str]] = []

    class Target:
        def request_stop(self, reason: str) -> None:
            calls.append((reason, threading.current_thread().name))

        def emergency_stop(self, reason: str = "emergency stop") -> None:
            calls.append(("0 V at once", reason))

    result: list[bool] = []
    with pytest.raises(Terminated) as raised, signal_requests(), driving(Target()):
        handler = safety._signals.console_handler
        assert handler is not None
        thread = threading.Thread(target=lambda: result.append(handler(code)))
        thread.start()
        deadline = time.monotonic() + 5
        while not calls and time.monotonic() < deadline:
            time.sleep(0.01)
    assert calls == [(f"terminated ({name})", "MainThread")]
    assert raised.value.name == name and raised.value.code == 128 + safety.CONSOLE_SIGNAL
    if code == console_control.CTRL_CLOSE_EVENT:
        time.sleep(0.1)
        assert thread.is_alive() and not result  # holds Windows off until the exit
        safety._signals.finished.set()
    thread.join(5)
    assert result == [True] and len(calls) == 1  # no 0 V drop: the ramp was in time
