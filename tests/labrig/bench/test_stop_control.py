"""A run's stop requests (StopControl), against the protocol of docs/decisions/0008:
a ramped stop keeps the first reason; an emergency sets its flag, states both reasons in
order and drops the output through the safe state's latch (`emergency`) when it has one,
else through the safe state itself."""

from __future__ import annotations

from labrig.bench.safety import StopControl


class Latching:
    """A safe state with a latch: records which path the stop took."""

    def __init__(self) -> None:
        self.calls: list[str] = []

    def __call__(self) -> None:
        self.calls.append("plain")

    def emergency(self) -> None:
        self.calls.append("latched")


def test_a_new_control_has_no_request() -> None:
    control = StopControl(Latching())
    assert control.reason is None and control.emergency is False


def test_the_first_ramped_stop_reason_stays() -> None:
    state = Latching()
    control = StopControl(state)
    control.request_stop("interrupted (SIGINT)")
    control.request_stop("terminated (SIGTERM)")
    assert control.reason == "interrupted (SIGINT)" and control.emergency is False
    assert state.calls == []  # a ramped stop writes nothing itself


def test_an_emergency_after_a_request_states_both_and_latches() -> None:
    state = Latching()
    control = StopControl(state)
    control.request_stop("interrupted (SIGINT)")
    control.emergency_stop("0 V at once on a second SIGINT")
    assert control.emergency is True
    assert control.reason == "interrupted (SIGINT); then 0 V at once on a second SIGINT"
    assert state.calls == ["latched"]


def test_an_emergency_alone_has_its_own_reason_and_a_default() -> None:
    state = Latching()
    control = StopControl(state)
    control.emergency_stop()
    assert control.reason == "emergency stop" and state.calls == ["latched"]


def test_an_emergency_without_a_latch_calls_the_safe_state() -> None:
    calls: list[int] = []
    control = StopControl(lambda: calls.append(1))
    control.emergency_stop("E-stop")
    assert calls == [1] and control.reason == "E-stop" and control.emergency is True
