"""tools/ni-conformance/run.py's classifier: what counts as an applicable test of NI's suite.

A failure in the core AI voltage channel must count as a failure (it was filed "out of
scope" by a rule whose optional underscore let the regex backtrack into
`create_ai_voltage_chan(`), and what the PXIe-6361 and its driver do counts as applicable
(decision 0029)."""

from __future__ import annotations

import importlib.util
import re
import sys
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parents[2] / "tools" / "ni-conformance"


def _run_module():
    spec = importlib.util.spec_from_file_location("ni_conformance_run", HERE / "run.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


run = _run_module()
KNOWN = run.load_known(HERE / "known_failures.toml")


def _failure(call: str, file: str = "task/channels/test_ai_channel.py") -> object:
    message = (
        "nidaqmx.errors.DaqError: something went wrong\n"
        f"    self._handle, {call}(\n"
        "tests/component/task/channels/test_ai_channel.py:80: in test"
    )
    return run.Case(file, "test___synthetic[grpc_init_kwargs]", "failed", message)


def test_a_failure_in_add_ai_voltage_chan_counts_as_a_failure() -> None:
    case = _failure("self._interpreter.create_ai_voltage_chan")
    category, _reason = run.classify(case, KNOWN)
    assert category == "wrong semantics"  # applicable: it is the core AI voltage channel
    report = run.summarise([case, run.Case(case.file, "ok", "passed", "")], KNOWN)
    assert "apply: 2; of those pass: 1 (50.0 %)" in report


@pytest.mark.parametrize(
    "call",
    [
        "self._interpreter.create_ai_current_chan",
        "self._interpreter.create_ai_voltage_chan_with_excit",
        "self._interpreter.create_ai_rtd_chan",
        "self._interpreter.create_ci_count_edges_chan",
        "self._interpreter.create_co_pulse_chan_freq",
        "self._interpreter.configure_logging",
        "self._interpreter.configure_teds",
    ],
)
def test_what_the_card_and_its_driver_do_counts_as_applicable(call: str) -> None:
    """Counters, the other AI channel types, TEDS and TDMS logging are missing features
    (counted), not out of scope."""
    case = _failure(call)
    category, _reason = run.classify(case, KNOWN)
    assert category == "missing feature"
    assert "apply: 1; of those pass: 0" in run.summarise([case], KNOWN)


def test_only_what_the_card_cannot_do_is_out_of_scope() -> None:
    assert run.out_of_scope("system/storage/test_persisted_task.py")
    for file in (
        "task/channels/test_ci_channel.py",
        "test_watchdog.py",
        "system/test_watchdog_properties.py",
        "test_scale.py",
        "test_scale_properties.py",
    ):
        assert run.out_of_scope(file) is None, file


def test_the_ai_rule_does_not_match_the_voltage_channel_by_backtracking() -> None:
    rule = next(e["match"] for e in KNOWN if "create_ai_" in e.get("match", ""))
    assert re.search(rule, "self._interpreter.create_ai_voltage_chan(") is None
    assert re.search(rule, "self._interpreter.create_ai_voltage_chan_with_excit(")
