"""The signal routing of the guard (labrig/bench/safety.py), in this process, step by step.

The protocol (docs/decisions/0008-shutdown-path.md, the module's docstring): the first
terminating signal asks whatever drives the output for a ramped stop (the handler only sets
a field), or raises at once when nothing does; a second one gives 0 V at once from a helper
thread (never from the handler); a third raises the first one's interrupt. SIGINT's
interrupt is KeyboardInterrupt, every other signal's is `Terminated` with exit code 128 +
its number (POSIX's convention for death by a signal). Every handler and the wakeup fd are
restored afterwards.

Each test gets a fresh routing in place of the module's (so nothing leaks between tests)
and calls the installed handler as Python would: `signal.getsignal(sig)(sig, None)`, or
`signal.raise_signal` in the main thread, where Python runs it before returning. The fixture
restores every handler and the wakeup fd afterwards, however the test ended.
"""

from __future__ import annotations

import contextlib
import logging
import os
import signal
import threading
from collections.abc import Iterator

import pytest

from labrig.bench import safety
from labrig.bench.safety import (
    CATCHABLE_SIGNALS,
    CONSOLE_SIGNAL,
    StopControl,
    Terminated,
    _Caught,
    _drop_now,
    _Signals,
    driving,
    exit_guard,
    raise_if_interrupted,
    signal_requests,
)

IDS = [s.name for s in CATCHABLE_SIGNALS]
OTHER = {s: next(t for t in CATCHABLE_SIGNALS if t != s) for s in CATCHABLE_SIGNALS}


def _wakeup_fd() -> int:
    """The current wakeup fd (set_wakeup_fd only reports it by replacing it)."""
    fd = signal.set_wakeup_fd(-1)
    signal.set_wakeup_fd(fd)
    return fd


def _mine(signum, frame) -> None:  # a program's own handler, there before the guard
    raise AssertionError(f"the program's own handler got signal {signum}")


@pytest.fixture
def routing(monkeypatch):
    """A fresh routing as the module's, with the program's own handler on every catchable
    signal before it; afterwards every handler and the wakeup fd as they were."""
    before = {s: signal.getsignal(s) for s in CATCHABLE_SIGNALS}
    fd_before = _wakeup_fd()
    fresh = _Signals()
    monkeypatch.setattr(safety, "_signals", fresh)
    monkeypatch.setattr(safety, "_driving", [])
    for s in CATCHABLE_SIGNALS:
        signal.signal(s, _mine)
    try:
        yield fresh
    finally:
        if fresh.previous:
            fresh.uninstall()
        for s, handler in before.items():
            signal.signal(s, handler)
        signal.set_wakeup_fd(fd_before)


def interrupt_of(sig: int) -> type[BaseException]:
    return KeyboardInterrupt if sig == signal.SIGINT else Terminated


@contextlib.contextmanager
def raises(kind: type[BaseException]) -> Iterator[pytest.ExceptionInfo]:
    """pytest.raises(kind) that also catches the wrong interrupt: a KeyboardInterrupt
    where `Terminated` belongs fails this test instead of ending the whole run."""
    with pytest.raises(BaseException) as info:
        yield info
    assert type(info.value) is kind, f"{type(info.value).__name__}: {info.value}"


def reason_of(sig: signal.Signals) -> str:
    verb = "interrupted" if sig == signal.SIGINT else "terminated"
    return f"{verb} ({sig.name})"


class Target:
    """Something driving the output: records its requests and the thread of each."""

    def __init__(self) -> None:
        self.requests: list[tuple[str, str]] = []
        self.emergencies: list[tuple[str, str, bool]] = []
        self.dropped = threading.Event()

    def request_stop(self, reason: str) -> None:
        self.requests.append((reason, threading.current_thread().name))

    def emergency_stop(self, reason: str = "emergency stop") -> None:
        thread = threading.current_thread()
        self.emergencies.append((reason, thread.name, thread.daemon))
        self.dropped.set()


def deliver(sig: int, *, may_raise: bool = False) -> None:
    """The signal as Python delivers it: to the handler installed for it. Unless
    `may_raise`, an interrupt from the handler fails the test (a KeyboardInterrupt would
    end the whole run instead)."""
    handler = signal.getsignal(sig)
    assert callable(handler)
    if may_raise:
        handler(sig, None)
        return
    try:
        handler(sig, None)
    except BaseException as exc:
        raise AssertionError(f"{sig!r} raised {type(exc).__name__} where it should ask") from exc


# -- install and uninstall ---------------------------------------------------------------


def test_install_routes_every_catchable_signal_and_uninstall_restores_them(routing) -> None:
    """Every catchable signal reaches the routing's handler while installed; the program's
    own handler is back on each afterwards; the wakeup pipe is the fd the C handler writes
    to (non-blocking both ends, so neither it nor the handler can hang), and it is closed and
    the previous wakeup fd back afterwards."""
    fd_before = _wakeup_fd()
    routing.install()
    for s in CATCHABLE_SIGNALS:
        assert signal.getsignal(s) == routing.handler, s.name
    assert set(routing.previous) == set(CATCHABLE_SIGNALS)
    assert all(h is _mine for h in routing.previous.values())
    assert routing.wakeup is not None
    r, w, previous = routing.wakeup
    assert previous == fd_before and _wakeup_fd() == w
    assert not os.get_blocking(r) and not os.get_blocking(w)
    assert callable(routing.console_handler)
    routing.uninstall()
    assert all(signal.getsignal(s) is _mine for s in CATCHABLE_SIGNALS)
    assert routing.previous == {} and routing.wakeup is None and routing.console_handler is None
    assert _wakeup_fd() == fd_before
    for fd in (r, w):
        with pytest.raises(OSError):
            os.fstat(fd)


def test_install_starts_afresh_and_uninstall_forgets_the_signals(routing) -> None:
    routing.received.append(_Caught(signal.SIGTERM, "SIGTERM"))
    routing._counted[int(signal.SIGINT)] = 3
    routing._console_names.append("CTRL_CLOSE_EVENT")
    routing.install()
    assert routing.received == [] and routing._counted == {} and routing._console_names == []
    routing.received.append(_Caught(signal.SIGTERM, "SIGTERM"))
    routing.uninstall()
    assert routing.received == [] and routing.first_reason() is None


def test_without_a_wakeup_fd_each_handler_call_is_one_delivery(routing, monkeypatch) -> None:
    """Where Python refuses a wakeup fd (ValueError), the pipe is closed again and every
    handler call counts as one delivery."""
    pipes: list[tuple[int, int]] = []
    real_pipe = os.pipe

    def pipe() -> tuple[int, int]:
        pipes.append(real_pipe())
        return pipes[-1]

    def refuse(fd, **kw) -> int:
        raise ValueError("set_wakeup_fd only works in main thread of the main interpreter")

    monkeypatch.setattr(safety.os, "pipe", pipe)
    monkeypatch.setattr(safety.signal, "set_wakeup_fd", refuse)
    routing.install()
    monkeypatch.undo()  # the fixture's own patches go too: keep the routing in place
    monkeypatch.setattr(safety, "_signals", routing)
    monkeypatch.setattr(safety, "_driving", [])
    assert routing.wakeup is None and len(pipes) == 1
    for fd in pipes[0]:
        with pytest.raises(OSError):
            os.fstat(fd)
    target = Target()
    with driving(target):
        deliver(signal.SIGTERM)
    assert target.requests == [("terminated (SIGTERM)", "MainThread")]
    routing.uninstall()
    assert all(signal.getsignal(s) is _mine for s in CATCHABLE_SIGNALS)


# -- the first, second and third signal --------------------------------------------------


@pytest.mark.parametrize("sig", CATCHABLE_SIGNALS, ids=IDS)
def test_first_asks_second_drops_from_a_helper_thread_third_raises(routing, sig) -> None:
    """For every catchable signal: the first is a request to each target, in the handler's
    thread, under the signal's name; the second is each target's emergency stop with its
    reason, from a daemon helper thread; the third raises the signal's interrupt."""
    routing.install()
    a, b = Target(), Target()
    with driving(a), driving(b):
        deliver(sig)
        assert a.requests == b.requests == [(reason_of(sig), "MainThread")]
        assert a.emergencies == b.emergencies == []
        assert routing.first_reason() == reason_of(sig)
        deliver(sig)
        assert a.dropped.wait(10) and b.dropped.wait(10)
        why = f"0 V at once on a second {sig.name}"
        assert a.emergencies == b.emergencies == [(why, "labrig-0V", True)]
        assert len(a.requests) == 1  # the second signal asks nothing more
        with raises(interrupt_of(sig)) as raised:
            deliver(sig, may_raise=True)
    if sig != signal.SIGINT:
        assert raised.value.code == 128 + sig and raised.value.name == sig.name
    assert [c.signum for c in routing.received] == [sig] * 3


@pytest.mark.parametrize("sig", CATCHABLE_SIGNALS, ids=IDS)
def test_a_third_signal_raises_the_first_ones_interrupt(routing, sig) -> None:
    """Mixed signals: the first decides the interrupt (and its exit code), not the last."""
    routing.install()
    target = Target()
    with driving(target):
        deliver(sig)
        deliver(OTHER[sig])
        assert target.dropped.wait(10)
        assert target.emergencies[0][0] == f"0 V at once on a second {OTHER[sig].name}"
        with raises(interrupt_of(sig)) as raised:
            deliver(OTHER[sig], may_raise=True)
    if sig != signal.SIGINT:
        assert raised.value.signum == sig and raised.value.code == 128 + sig


@pytest.mark.parametrize("sig", CATCHABLE_SIGNALS, ids=IDS)
def test_a_first_signal_while_nothing_drives_raises_at_once(routing, sig) -> None:
    """Nothing to ramp: the signal ends the program as it would without the guard."""
    routing.install()
    with raises(interrupt_of(sig)) as raised:
        deliver(sig, may_raise=True)
    if sig != signal.SIGINT:
        assert raised.value.code == 128 + sig and raised.value.name == sig.name
    assert routing.first_reason() == reason_of(sig)


def test_a_second_signal_with_nothing_driving_runs_the_safe_states(routing) -> None:
    """The run ended between the two signals: the second one's 0 V goes through every safe
    state of the guarded blocks instead, from the helper thread."""
    done = threading.Event()
    calls: list[tuple[str, str]] = []

    def safe(name: str):
        def call() -> None:
            calls.append((name, threading.current_thread().name))
            if len(calls) == 2:
                done.set()

        return call

    outer, inner = safe("outer"), safe("inner")
    with raises(Terminated) as raised, signal_requests(outer), signal_requests(inner):
        with driving(Target()):
            deliver(signal.SIGTERM)
        deliver(signal.SIGTERM)
        assert done.wait(10)
    assert raised.value.code == 128 + signal.SIGTERM
    assert sorted(calls) == [("inner", "labrig-0V"), ("outer", "labrig-0V")]


def test_a_real_signal_is_counted_once(routing) -> None:
    """`signal.raise_signal` in the main thread: the C handler writes one byte to the
    wakeup fd and Python runs the handler once; that is one signal (a request), not two
    (an emergency)."""
    target = Target()
    with raises(Terminated) as raised, signal_requests(), driving(target):
        signal.raise_signal(signal.SIGTERM)
        assert target.requests == [("terminated (SIGTERM)", "MainThread")]
        assert target.emergencies == [] and len(routing.received) == 1
    assert raised.value.code == 128 + signal.SIGTERM
    assert all(signal.getsignal(s) is _mine for s in CATCHABLE_SIGNALS)


# -- counting the deliveries (the wakeup fd) -----------------------------------------------


def test_two_deliveries_counted_in_the_wakeup_pipe_are_two_signals(routing) -> None:
    """Python ran the handler once for two deliveries (two bytes in the wakeup pipe, as the
    C handler writes them): the handler acts twice, so the second is the emergency stop."""
    routing.install()
    assert routing.wakeup is not None
    target = Target()
    with driving(target):
        os.write(routing.wakeup[1], bytes([signal.SIGINT, signal.SIGINT]))
        deliver(signal.SIGINT)
        assert target.dropped.wait(10)
    assert target.requests == [("interrupted (SIGINT)", "MainThread")]
    assert [e[0] for e in target.emergencies] == ["0 V at once on a second SIGINT"]
    assert len(routing.received) == 2


def test_another_signals_bytes_wait_for_its_own_handler(routing) -> None:
    """A SIGTERM byte read while handling SIGINT is kept for SIGTERM's own handler call,
    where it counts once (not again for SIGINT, not lost)."""
    routing.install()
    assert routing.wakeup is not None
    target = Target()
    with driving(target):
        os.write(routing.wakeup[1], bytes([signal.SIGTERM, signal.SIGINT]))
        deliver(signal.SIGINT)
        assert routing._counted == {signal.SIGTERM: 1}
        assert len(routing.received) == 1
        deliver(signal.SIGTERM)
        assert routing._counted == {}
        assert target.dropped.wait(10)
    assert [c.name for c in routing.received] == ["SIGINT", "SIGTERM"]


def test_many_bytes_in_the_pipe_are_all_read(routing) -> None:
    """More bytes than one read takes (300 SIGHUP and 300 SIGTERM, a signal storm) are all
    read and each signal's count is its own; once taken, a count is not taken again."""
    routing.install()
    assert routing.wakeup is not None
    w = routing.wakeup[1]
    os.write(w, bytes([signal.SIGHUP]) * 300 + bytes([signal.SIGTERM]) * 300)
    assert routing._deliveries(signal.SIGTERM) == 300
    assert routing._deliveries(signal.SIGHUP) == 300
    assert routing._deliveries(signal.SIGHUP) == 1  # the handler call itself


def test_no_byte_in_the_pipe_is_still_one_delivery(routing) -> None:
    routing.install()
    assert routing._deliveries(signal.SIGTERM) == 1


# -- names: signals and the Windows console's events ---------------------------------------


def test_a_console_event_is_recorded_under_its_own_name(routing) -> None:
    """A console event reaches the main thread as CONSOLE_SIGNAL under the event's name;
    another signal meanwhile keeps its own name and leaves the event's name waiting."""
    routing.install()
    target = Target()
    with driving(target):
        routing._console_names.append("CTRL_CLOSE_EVENT")
        deliver(signal.SIGINT if CONSOLE_SIGNAL != signal.SIGINT else signal.SIGHUP)
        assert routing._console_names == ["CTRL_CLOSE_EVENT"]
        deliver(CONSOLE_SIGNAL)
        assert routing._console_names == []
        assert target.dropped.wait(10)
    assert routing.received[1] == _Caught(CONSOLE_SIGNAL, "CTRL_CLOSE_EVENT")
    assert target.emergencies[0][0] == "0 V at once on a second CTRL_CLOSE_EVENT"


def test_a_first_console_event_asks_under_its_name(routing) -> None:
    routing.install()
    target = Target()
    with driving(target):
        routing._console_names.append("CTRL_LOGOFF_EVENT")
        deliver(CONSOLE_SIGNAL)
    assert target.requests == [("terminated (CTRL_LOGOFF_EVENT)", "MainThread")]
    assert routing.first_reason() == "terminated (CTRL_LOGOFF_EVENT)"


def test_the_console_drop_goes_to_whatever_drives_or_else_the_safe_states(routing) -> None:
    """The console handler's own 0 V (the ramp could not end in Windows' grace): each
    target's emergency stop, in the console's thread; with nothing driving, the safe
    states of the guarded blocks."""
    calls: list[str] = []
    with signal_requests(lambda: calls.append("safe state")):
        target = Target()
        with driving(target):
            routing._drop_from_console("0 V at once: CTRL_CLOSE_EVENT leaves no time")
        assert target.emergencies == [
            ("0 V at once: CTRL_CLOSE_EVENT leaves no time", "MainThread", False)
        ]
        assert calls == []
        routing._drop_from_console("again")
        assert calls == ["safe state"]


# -- _drop_now ----------------------------------------------------------------------------


def test_drop_now_stops_every_target_and_leaves_the_safe_states_to_them() -> None:
    calls: list[str] = []
    a, b = Target(), Target()
    _drop_now((a, b), (lambda: calls.append("safe"),), "0 V at once on a second SIGINT")
    assert [e[0] for e in a.emergencies] == [e[0] for e in b.emergencies]
    assert a.emergencies[0][0] == "0 V at once on a second SIGINT"
    assert calls == []


def test_drop_now_with_no_target_runs_every_safe_state() -> None:
    calls: list[str] = []
    _drop_now((), (lambda: calls.append("a"), lambda: calls.append("b")), "why")
    assert calls == ["a", "b"]


def test_drop_now_reports_a_failure_and_does_not_raise(caplog) -> None:
    """It runs in a helper thread with nobody to raise to: a failure is logged (the
    owner's next DAQ call fails anyway)."""

    class Failing(Target):
        def emergency_stop(self, reason: str = "emergency stop") -> None:
            raise RuntimeError("the DAQ is gone")

    def failing_safe() -> None:
        raise OSError("no card")

    with caplog.at_level(logging.WARNING, logger="labrig.bench.safety"):
        _drop_now((Failing(),), (), "why")
        _drop_now((), (failing_safe,), "why")
    messages = [r.getMessage() for r in caplog.records if r.levelno == logging.WARNING]
    assert messages == [
        "0 V on the second signal failed: the DAQ is gone",
        "0 V on the second signal failed: no card",
    ]


# -- raise_if_interrupted, driving, signal_requests ----------------------------------------


def test_raise_if_interrupted_raises_only_after_a_signal(routing) -> None:
    raise_if_interrupted()  # nothing yet: returns
    with raises(Terminated) as raised, signal_requests():
        with driving(Target()):
            deliver(signal.SIGHUP)
        with raises(Terminated) as inner:
            raise_if_interrupted()
        assert inner.value.signum == signal.SIGHUP and inner.value.code == 128 + signal.SIGHUP
    assert raised.value.name == "SIGHUP"


def test_raise_if_interrupted_after_sigint_is_keyboard_interrupt(routing) -> None:
    with raises(KeyboardInterrupt), signal_requests(), driving(Target()):
        deliver(signal.SIGINT)
        with raises(KeyboardInterrupt):
            raise_if_interrupted()


def test_driving_passes_a_pending_request_on_and_leaves(routing) -> None:
    routing.install()
    first, second = StopControl(lambda: None), StopControl(lambda: None)
    with driving(first):
        assert safety._driving == [first]
        deliver(signal.SIGQUIT)
    assert safety._driving == []
    with driving(second):
        assert second.reason == "terminated (SIGQUIT)" and not second.emergency
    fresh = StopControl(lambda: None)
    routing.uninstall()
    with driving(fresh):
        assert fresh.reason is None


def test_nested_blocks_install_once_and_restore_at_the_outermost(routing) -> None:
    with signal_requests():
        assert routing.depth == 1
        handler = signal.getsignal(signal.SIGTERM)
        with signal_requests():
            assert routing.depth == 2 and signal.getsignal(signal.SIGTERM) == handler
        assert routing.depth == 1 and signal.getsignal(signal.SIGTERM) == handler
        assert routing.previous  # still installed
    assert routing.depth == 0 and signal.getsignal(signal.SIGTERM) is _mine


def test_an_exception_leaving_the_block_is_not_replaced_by_the_interrupt(routing) -> None:
    """A signal came, but the block is left by an error: the error goes up (the interrupt
    would hide it); the handlers are restored all the same."""
    with pytest.raises(RuntimeError, match="analysis failed"), signal_requests():
        with driving(Target()):
            deliver(signal.SIGTERM)
        raise RuntimeError("analysis failed")
    assert all(signal.getsignal(s) is _mine for s in CATCHABLE_SIGNALS)


def test_a_signal_in_an_inner_block_ends_each_block(routing) -> None:
    """The interrupt leaves the inner block and, being an exception, the outer one too."""
    seen: list[str] = []
    with raises(Terminated), signal_requests():
        try:
            with signal_requests(), driving(Target()):
                deliver(signal.SIGTERM)
        except Terminated:
            seen.append("inner")
            raise
    assert seen == ["inner"] and routing.depth == 0 and routing.safe_states == []


def test_the_safe_states_are_those_of_the_blocks_still_open(routing) -> None:
    def a() -> None: ...
    def b() -> None: ...

    with signal_requests(a):
        with signal_requests(b):
            assert routing.safe_states == [a, b]
        assert routing.safe_states == [a]
        with signal_requests():
            assert routing.safe_states == [a]
    assert routing.safe_states == []


def test_outside_the_main_thread_nothing_is_installed(routing) -> None:
    """Python runs handlers in the main thread only: a block in another thread changes
    nothing and raises nothing."""
    seen: list[object] = []

    def worker() -> None:
        with signal_requests(lambda: None):
            seen.append(signal.getsignal(signal.SIGTERM))
            seen.append(routing.depth)
            seen.append(list(routing.safe_states))

    t = threading.Thread(target=worker)
    t.start()
    t.join(10)
    assert seen == [_mine, 0, []]


def test_exit_guard_runs_the_safe_state_on_the_way_out_and_at_exit_only_inside(
    routing, monkeypatch
) -> None:
    """The safe state is registered with atexit while inside (a crash of the interpreter's
    shutdown still gets 0 V), run once on leaving, and unregistered after."""
    registered: list[object] = []
    monkeypatch.setattr(safety.atexit, "register", registered.append)
    monkeypatch.setattr(safety.atexit, "unregister", registered.remove)
    calls: list[str] = []

    def zero() -> None:
        calls.append("0 V")

    with exit_guard(zero):
        assert registered == [zero] and routing.safe_states == [zero]
        assert calls == []
    assert calls == ["0 V"] and registered == [] and routing.safe_states == []


def test_exit_guard_unregisters_even_when_the_safe_state_fails(routing, monkeypatch) -> None:
    registered: list[object] = []
    monkeypatch.setattr(safety.atexit, "register", registered.append)
    monkeypatch.setattr(safety.atexit, "unregister", registered.remove)

    def broken() -> None:
        raise OSError("no card")

    with pytest.raises(OSError, match="no card"), exit_guard(broken):
        pass
    assert registered == []


# -- a fresh routing, Windows' console handler, a full wakeup pipe ----------------------------


def test_a_new_routing_is_not_installed_and_is_told_at_exit(monkeypatch) -> None:
    """Nothing installed, nothing received; the program's exit sets `finished` (which the
    Windows console handler waits for)."""
    registered: list[object] = []
    monkeypatch.setattr(safety.atexit, "register", registered.append)
    fresh = _Signals()
    assert (fresh.depth, fresh.previous, fresh.received, fresh.safe_states) == (0, {}, [], [])
    assert fresh.wakeup is None and fresh.console_handler is None
    assert fresh._counted == {} and fresh._console_names == [] and fresh.first_reason() is None
    assert isinstance(fresh.finished, threading.Event) and not fresh.finished.is_set()
    assert registered == [fresh.finished.set]
    fresh.install()
    fresh.uninstall()  # nothing of Windows' to remove here


def test_the_console_handler_gets_the_routings_own_hand_over_and_drop(routing, monkeypatch) -> None:
    """The handler routine is built with the routing's hand-over to the main thread, the
    exit event it waits for, and its 0 V drop."""
    built: list[tuple] = []
    real = safety.console_control.console_handler

    def spy(deliver, finished, drop_now, *rest):
        built.append((deliver, finished, drop_now))
        return real(deliver, finished, drop_now, *rest)

    monkeypatch.setattr(safety.console_control, "console_handler", spy)
    routing.install()
    assert built == [(routing._deliver_console_event, routing.finished, routing._drop_from_console)]
    assert callable(routing.console_handler)


def test_on_windows_the_console_handler_is_registered_and_removed(routing, monkeypatch) -> None:
    """On Windows the routine is registered with the system while installed, and removed
    again by uninstall (so a later close of the console does not reach a stale guard)."""
    registered: list[object] = []
    removed: list[object] = []

    def register(handler):
        registered.append(handler)
        return lambda: removed.append(handler)

    monkeypatch.setattr(safety, "sys", type("Win", (), {"platform": "win32"}))
    monkeypatch.setattr(safety.console_control, "register", register)
    routing.install()
    assert registered == [routing.console_handler] and removed == []
    handler = routing.console_handler
    routing.uninstall()
    assert removed == [handler] and routing._remove_console is None


def test_elsewhere_no_console_handler_is_registered(routing, monkeypatch) -> None:
    monkeypatch.setattr(safety, "sys", type("Linux", (), {"platform": "linux"}))
    monkeypatch.setattr(
        safety.console_control, "register", lambda h: pytest.fail("registered off Windows")
    )
    routing.install()
    assert routing._remove_console is None
    routing.uninstall()


def test_a_full_wakeup_pipe_is_no_error_and_the_signal_still_asks(routing, monkeypatch) -> None:
    """A signal storm can fill the wakeup pipe before the handler reads it: the C handler's
    write then fails. That is not reported (warn_on_full_buffer off: the byte only counts a
    delivery), and the signal still arrives as a request."""
    unraisable: list[object] = []
    monkeypatch.setattr("sys.unraisablehook", unraisable.append)
    target = Target()
    with raises(Terminated), signal_requests(), driving(target):
        assert routing.wakeup is not None
        w = routing.wakeup[1]
        with pytest.raises(BlockingIOError):
            while True:
                os.write(w, bytes(4096))
        signal.raise_signal(signal.SIGTERM)
        for _ in range(100):  # let any pending report run in this thread
            pass
        assert target.requests == [("terminated (SIGTERM)", "MainThread")]
    assert unraisable == []


def test_terminated_names_its_signal_and_exits_128_plus_its_number() -> None:
    for sig in CATCHABLE_SIGNALS:
        if sig == signal.SIGINT:
            continue
        exc = Terminated(sig)
        assert (exc.signum, exc.code, exc.name) == (sig, 128 + sig, sig.name)
    assert Terminated(signal.SIGTERM, "CTRL_CLOSE_EVENT").name == "CTRL_CLOSE_EVENT"
