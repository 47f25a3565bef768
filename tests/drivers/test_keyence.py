"""Keyence LK-G3001: analog scaling, value fields, errors, and the RS-232 client.

The client runs against drivers/sim/lkg3001.yaml through pyvisa-sim (a fresh temporary copy
per test, CR terminators as in the YAML: hardware.md §5) and against `FakeLkg3001`, an
in-process fake for what pyvisa-sim cannot do: case-insensitive commands, error replies that
echo the command, values that change, silence and malformed replies.
"""

from __future__ import annotations

import math
import shutil
from collections.abc import Callable, Iterator
from importlib.resources import files
from pathlib import Path

import numpy as np
import pytest
import pyvisa
import pyvisa_sim  # noqa: F401  (hard dependencies: a broken install fails here, loudly)

from labrig.drivers.keyence import (
    ALARM,
    ERROR_CODES,
    NOT_A_NUMBER,
    OUT_OF_RANGE,
    SAMPLING_CYCLES_S,
    VALID,
    KeyenceCommandError,
    KeyenceProtocolError,
    KeyenceTimeoutError,
    LaserAnalog,
    Lkg3001,
    Reading,
    ReadingStatus,
    parse_value_field,
)


# -- analog path -----------------------------------------------------------------------------
def test_analog_scaling_from_configuration() -> None:
    laser = LaserAnalog(mm_per_V=5.0, offset_V=0.2)
    disp, valid = laser.to_displacement_m(np.array([0.2, 1.2, -0.8]))
    np.testing.assert_allclose(disp, [0.0, 5e-3, -5e-3])
    assert valid.all()
    np.testing.assert_allclose(laser.volts_for_displacement(disp), [0.2, 1.2, -0.8])
    assert laser.measuring_range_m == pytest.approx((-0.05075, 0.04875))


def test_alarm_and_out_of_range_samples_never_become_displacements() -> None:
    laser = LaserAnalog()
    volts = np.array([1.0, 10.8, 9.99, -10.0, np.nan, 10.49, -9.94])
    disp, valid = laser.to_displacement_m(volts)
    assert valid.tolist() == [True, False, False, False, False, False, True]
    assert np.isnan(disp[~valid]).all() and np.isfinite(disp[valid]).all()
    assert laser.classify(volts).tolist() == [
        VALID,
        ALARM,
        OUT_OF_RANGE,
        OUT_OF_RANGE,
        NOT_A_NUMBER,
        OUT_OF_RANGE,
        VALID,
    ]


def test_analog_configuration_is_checked() -> None:
    with pytest.raises(ValueError, match="non-zero"):
        LaserAnalog(mm_per_V=0.0)
    with pytest.raises(ValueError, match="out_of_range_V"):
        LaserAnalog(out_of_range_V=11.0, alarm_V=10.5)


# -- value fields ----------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("field", "value_mm"),
    [
        ("+01.2345", 1.2345),
        ("-00.0120", -0.012),
        ("+1234.56", 1234.56),
        ("+012.3456", None),  # 9 characters: refused below
        ("-.123456", -0.123456),
        ("+0000000", 0.0),
        ("+  12.34", 12.34),
    ],
)
def test_numbers_in_any_decimal_position(field: str, value_mm: float | None) -> None:
    if len(field) != 8:
        with pytest.raises(KeyenceProtocolError, match="8 characters"):
            parse_value_field(field)
        return
    reading = parse_value_field(field)
    assert reading.valid and reading.value_mm == pytest.approx(value_mm)
    assert reading.value_m == pytest.approx(value_mm * 1e-3)


@pytest.mark.parametrize(
    ("field", "status"),
    [
        ("+FFFFFFF", ReadingStatus.OVER_RANGE_POSITIVE),
        ("-FFFFFFF", ReadingStatus.OVER_RANGE_NEGATIVE),
        ("XXXXXXXX", ReadingStatus.ALARM),
        ("--------", ReadingStatus.NO_VALUE),
    ],
)
def test_special_fields_are_no_value(field: str, status: ReadingStatus) -> None:
    reading = parse_value_field(field)
    assert reading.status is status
    assert not reading.valid and math.isnan(reading.value_mm)


@pytest.mark.parametrize(
    "field",
    [
        "",
        "+1.2",
        "01.23456",
        "+01.23.5",
        "+0A.2345",
        "+FFFFFF ",
        "xxxxxxxx",
        "+-------",
        "+.......",
        "1",
    ],
)
def test_malformed_fields_are_a_protocol_error(field: str) -> None:
    with pytest.raises(KeyenceProtocolError, match="LK-G3001 value field"):
        parse_value_field(field)


# -- a fake controller -------------------------------------------------------------------------
class FakeLkg3001:
    """An LK-G3001 behind the `VisaLike` interface, following the manual's rules:
    commands are case-insensitive, errors echo the command, values come from callables,
    settings need settings mode."""

    def __init__(self, out1: Callable[[], str], out2: Callable[[], str] = lambda: "+00.0000"):
        self.out = {1: out1, 2: out2}
        self.settings = False
        self.cycle = 2
        self.zero = {1: False, 2: False}
        self.silent = False
        self.override: str | None = None
        self.log: list[str] = []
        self._reply: str | None = None
        self.closed = False

    def write(self, message: str) -> int:
        assert "\r" not in message and "\n" not in message  # terminators belong to the transport
        self.log.append(message)
        self._reply = (
            None
            if self.silent
            else self._answer(message)
            if self.override is None
            else self.override
        )
        return len(message)

    def read(self) -> str:
        if self._reply is None:
            raise TimeoutError("no reply")
        reply, self._reply = self._reply, None
        return reply

    def close(self) -> None:
        self.closed = True

    def _answer(self, message: str) -> str:
        fields = message.upper().split(",")
        cmd = fields[0]
        if len(message) > 32:
            return f"ER,{cmd},20"
        if cmd in ("M0", "M1", "M2"):
            if len(fields) != 1:
                return f"ER,{cmd},21"
            if self.settings:
                return f"ER,{cmd},01"
            if cmd == "M0":
                return f"M0,{self.out[1]()},{self.out[2]()}"
            return f"{cmd},{self.out[int(cmd[1])]()}"
        if cmd in ("V1", "V2", "W1", "W2"):
            self.zero[int(cmd[1])] = cmd[0] == "V"
            return cmd
        if cmd in ("Q0", "R0"):
            self.settings = cmd == "Q0"
            return cmd
        if cmd in ("SW", "SR"):
            if not self.settings:
                return f"ER,{cmd},01"
            if fields[1:2] != ["CA"]:
                return f"ER,{cmd},22"
            if cmd == "SR":
                return f"SR,CA,{self.cycle:+07d}"
            if len(fields) != 3:
                return "ER,SW,21"
            value = int(fields[2])
            if not 0 <= value <= 5:
                return "ER,SW,22"
            self.cycle = value
            return "SW,CA"
        if cmd == "BUSY":
            return "ER,BUSY,88"
        if cmd == "OOPS":
            return "ER,OOPS,99"
        return f"ER,{cmd},00"


def _counter() -> Callable[[], str]:
    state = {"n": 0}

    def value() -> str:
        state["n"] += 1
        return f"{state['n'] * 0.5:+08.4f}"

    return value


def test_commands_are_sent_bare_and_answered_once_each() -> None:
    fake = FakeLkg3001(_counter())
    laser = Lkg3001(fake)
    first, _ = laser.measure()
    second = laser.measure_output(1)
    assert first.value_mm == 0.5 and second.value_mm == 1.0  # values that change
    assert fake.log == ["M0", "M1"]


def test_lower_case_commands_work_on_the_device() -> None:
    fake = FakeLkg3001(lambda: "+01.0000")
    laser = Lkg3001(fake)
    assert laser.query("m1") == ["+01.0000"]  # the reply header is upper case


def test_zero_and_settings_mode_and_sampling_cycle() -> None:
    fake = FakeLkg3001(lambda: "+00.0000")
    laser = Lkg3001(fake)
    laser.set_zero(1)
    assert fake.zero[1]
    laser.set_zero(1, on=False)
    assert not fake.zero[1]
    with pytest.raises(KeyenceCommandError, match="status error") as info:
        laser.set_sampling_cycle(50e-6)  # not in settings mode
    assert info.value.code == "01" and info.value.command == "SW"
    with laser.settings_mode():
        laser.set_sampling_cycle(50e-6)
        assert laser.sampling_cycle_s() == 50e-6
        with pytest.raises(KeyenceCommandError, match="status error"):
            laser.measure()
    assert not fake.settings  # back to normal mode
    with pytest.raises(ValueError, match="30 µs not available"):
        laser.set_sampling_cycle(30e-6)


@pytest.mark.parametrize("code", sorted(ERROR_CODES))
def test_every_error_code_is_a_typed_error(code: str) -> None:
    fake = FakeLkg3001(lambda: "+00.0000")
    fake.override = f"ER,M1,{code}"
    with pytest.raises(KeyenceCommandError) as info:
        Lkg3001(fake).measure_output(1)
    err = info.value
    assert err.code == code and err.command == "M1" and err.meaning == ERROR_CODES[code]
    assert ERROR_CODES[code] in str(err) and "\n" not in str(err)


def test_echoed_error_replies_from_the_fake_device() -> None:
    laser = Lkg3001(FakeLkg3001(lambda: "+00.0000"))
    for command, code in [
        ("ZZ", "00"),
        ("M1,5", "21"),
        ("BUSY", "88"),
        ("OOPS", "99"),
        ("X" * 40, "20"),
    ]:
        with pytest.raises(KeyenceCommandError) as info:
            laser.query(command)
        assert info.value.code == code
        assert info.value.command == command.split(",")[0].upper()


def test_unknown_error_code_is_still_a_command_error() -> None:
    fake = FakeLkg3001(lambda: "+00.0000")
    fake.override = "ER,M1,42"
    with pytest.raises(KeyenceCommandError, match="unknown error code"):
        Lkg3001(fake).measure_output(1)


@pytest.mark.parametrize(
    "reply",
    [
        "",
        "ER,M1",
        "ER,M1,7",
        "M2,+01.0000",
        "M1,+01.0000,+02.0000",
        "M1,+1.0",
        "M1,\x00\x01",
        "M1,+0é.1234",
    ],
)
def test_malformed_replies_are_clear_errors(reply: str) -> None:
    fake = FakeLkg3001(lambda: "+00.0000")
    fake.override = reply
    with pytest.raises(KeyenceProtocolError, match="LK-G3001"):
        Lkg3001(fake).measure_output(1)


def test_silence_is_a_timeout_with_a_clear_message() -> None:
    fake = FakeLkg3001(lambda: "+00.0000")
    fake.silent = True
    with pytest.raises(KeyenceTimeoutError, match=r"no reply to 'M0' within 0\.2 s; check the"):
        Lkg3001(fake, timeout_s=0.2).measure()


def test_output_numbers_are_checked() -> None:
    with pytest.raises(ValueError, match="OUT1"):
        Lkg3001(FakeLkg3001(lambda: "+00.0000")).measure_output(3)


# -- pyvisa-sim ------------------------------------------------------------------------------
@pytest.fixture
def sim_rm(tmp_path: Path) -> Iterator[object]:
    """A ResourceManager on a fresh copy of the shipped YAML (pyvisa-sim keeps state per path)."""
    source = files("labrig.drivers") / "sim" / "lkg3001.yaml"
    copy = tmp_path / "lkg3001.yaml"
    shutil.copyfile(str(source), copy)
    rm = pyvisa.ResourceManager(f"{copy}@sim")
    yield rm
    rm.close()


def test_sim_measures_through_pyvisa(sim_rm: object) -> None:
    with Lkg3001.open("ASRL1::INSTR", resource_manager=sim_rm, timeout_s=0.2) as laser:
        out1, out2 = laser.measure()
        assert out1.value_mm == pytest.approx(12.3456) and out2.value_mm == pytest.approx(-0.012)
        assert laser.measure_output(2) == Reading(ReadingStatus.VALUE, -0.012, "-00.0120")
        laser.set_zero(1)
        laser.set_zero(2, on=False)


def test_sim_sampling_cycle_in_settings_mode(sim_rm: object) -> None:
    laser = Lkg3001.open("ASRL1::INSTR", resource_manager=sim_rm, timeout_s=0.2)
    with laser, laser.settings_mode():
        assert laser.sampling_cycle_s() == 100e-6  # the YAML's default
        for cycle in SAMPLING_CYCLES_S:
            laser.set_sampling_cycle(cycle)
            assert laser.sampling_cycle_s() == cycle


def test_sim_error_reply_and_fresh_state_per_copy(sim_rm: object) -> None:
    with Lkg3001.open("ASRL1::INSTR", resource_manager=sim_rm, timeout_s=0.2) as laser:
        with pytest.raises(KeyenceCommandError, match="command error") as info:
            laser.query("m0")  # pyvisa-sim is case-sensitive: its fixed error reply
        assert info.value.code == "00"
        with laser.settings_mode():
            assert laser.sampling_cycle_s() == 100e-6  # not the 1 ms the previous test left


def test_sim_special_fields_and_timeout(sim_rm: object) -> None:
    with Lkg3001.open("ASRL2::INSTR", resource_manager=sim_rm, timeout_s=0.05) as laser:
        out1, out2 = laser.measure()
        assert out1.status is ReadingStatus.ALARM and out2.status is ReadingStatus.NO_VALUE
        assert laser.measure_output(1).status is ReadingStatus.OVER_RANGE_POSITIVE
        assert laser.measure_output(2).status is ReadingStatus.OVER_RANGE_NEGATIVE
        with pytest.raises(KeyenceTimeoutError, match=r"within 0\.05 s"):
            laser.set_zero(1)  # this controller does not answer V1


def test_sim_serial_settings(sim_rm: object) -> None:
    laser = Lkg3001.open("ASRL1::INSTR", resource_manager=sim_rm, timeout_s=0.2, baud_rate=115200)
    resource = laser._resource
    assert resource.baud_rate == 115200 and resource.data_bits == 8  # type: ignore[attr-defined]
    assert resource.write_termination == "\r" and resource.read_termination == "\r"  # type: ignore[attr-defined]
    laser.close()
