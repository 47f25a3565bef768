"""The X Series AI measurement types on the virtual card, through nidaqmx: a known voltage at
the pin (the loopback source: ai0 reads 0.5 × ao0) read back in the sensor's units, held to
the defining equations computed here (Ohm's law, Callendar–Van Dusen with IEC 60751's Pt100
coefficients, Steinhart–Hart)."""

from __future__ import annotations

import math
from collections.abc import Iterator

import grpc
import nidaqmx
import pytest
from nidaqmx.constants import (
    CurrentShuntResistorLocation,
    ExcitationSource,
    RTDType,
    TemperatureUnits,
    UsageTypeAI,
)
from nidaqmx.errors import DaqError

from tests.drivers.conftest_grpc import DEVICE, LOOP_GAIN, start_card


@pytest.fixture
def channel() -> Iterator[grpc.Channel]:
    card = start_card()
    try:
        with grpc.insecure_channel(card.address) as ch:
            yield ch
    finally:
        card.server.stop(0)


def _read_at(channel: grpc.Channel, pin_V: float, add) -> float:
    """Drive ai0 to pin_V (through ao0 and the loopback), read one sample of the channel."""
    opts = nidaqmx.GrpcSessionOptions
    with (
        nidaqmx.Task("ao", grpc_options=opts(channel, "ao")) as ao,
        nidaqmx.Task("ai", grpc_options=opts(channel, "ai")) as ai,
    ):
        ao.ao_channels.add_ao_voltage_chan(f"{DEVICE}/ao0", min_val=-10.0, max_val=10.0)
        ao.write(pin_V / LOOP_GAIN)
        add(ai.ai_channels)
        return float(ai.read())


def test_current_through_an_external_shunt(channel) -> None:
    got = _read_at(
        channel,
        0.5,
        lambda c: c.add_ai_current_chan(
            f"{DEVICE}/ai0",
            min_val=-0.004,
            max_val=0.004,
            shunt_resistor_loc=CurrentShuntResistorLocation.EXTERNAL,
            ext_shunt_resistor_val=249.0,
        ),
    )
    assert got == pytest.approx(0.5 / 249.0, rel=1e-6)


def test_no_internal_shunt_and_no_internal_excitation_on_the_6361(channel) -> None:
    with nidaqmx.Task("t", grpc_options=nidaqmx.GrpcSessionOptions(channel, "t")) as t:
        with pytest.raises(DaqError) as err:
            t.ai_channels.add_ai_current_chan(
                f"{DEVICE}/ai0", shunt_resistor_loc=CurrentShuntResistorLocation.INTERNAL
            )
        assert err.value.error_code == -200077 and "no internal shunt" in str(err.value)
        with pytest.raises(DaqError) as err:
            t.ai_channels.add_ai_resistance_chan(
                f"{DEVICE}/ai0", current_excit_source=ExcitationSource.INTERNAL
            )
        assert "no excitation source" in str(err.value)


def test_resistance_from_the_excitation_current(channel) -> None:
    got = _read_at(
        channel,
        0.5,
        lambda c: c.add_ai_resistance_chan(
            f"{DEVICE}/ai0", min_val=0.0, max_val=1000.0, current_excit_val=1e-3
        ),
    )
    assert got == pytest.approx(500.0, rel=1e-6)


def test_rtd_temperature_by_callendar_van_dusen(channel) -> None:
    """Pt100 (α = 0.00385, IEC 60751: A = 3.9083e-3, B = −5.775e-7) at 1 mA: 138.5055 Ω
    is 100 °C (R0 (1 + 100 A + 10⁴ B)), 212 °F."""
    r_100 = 100.0 * (1 + 100 * 3.9083e-3 + 1e4 * -5.775e-7)
    for units, expected in ((TemperatureUnits.DEG_C, 100.0), (TemperatureUnits.DEG_F, 212.0)):
        got = _read_at(
            channel,
            r_100 * 1e-3,
            lambda c, u=units: c.add_ai_rtd_chan(
                f"{DEVICE}/ai0",
                min_val=0.0,
                max_val=150.0 if u == TemperatureUnits.DEG_C else 300.0,
                units=u,
                rtd_type=RTDType.PT_3851,
                current_excit_val=1e-3,
                r_0=100.0,
            ),
        )
        assert got == pytest.approx(expected, abs=1e-6)


def test_thermistor_by_steinhart_hart_with_current_and_voltage_excitation(channel) -> None:
    a, b, c = 1.295546e-3, 2.158136e-4, 8.92e-8  # a 10 kΩ NTC's coefficients
    r = 10_000.0
    t_c = 1.0 / (a + b * math.log(r) + c * math.log(r) ** 3) - 273.15
    got = _read_at(
        channel,
        r * 1e-4,
        lambda ch: ch.add_ai_thrmstr_chan_iex(
            f"{DEVICE}/ai0", min_val=0.0, max_val=50.0, current_excit_val=1e-4, a=a, b=b, c=c
        ),
    )
    assert got == pytest.approx(t_c, abs=1e-6)
    vex, r1 = 2.5, 5000.0  # the divider: V = Vex · R / (R + R1)
    got = _read_at(
        channel,
        vex * r / (r + r1),
        lambda ch: ch.add_ai_thrmstr_chan_vex(
            f"{DEVICE}/ai0", min_val=0.0, max_val=50.0, voltage_excit_val=vex, a=a, b=b, c=c, r_1=r1
        ),
    )
    assert got == pytest.approx(t_c, abs=1e-6)


def test_voltage_scaled_by_its_excitation(channel) -> None:
    def add(c):
        chan = c.add_ai_voltage_chan_with_excit(
            f"{DEVICE}/ai0",
            min_val=-0.5,
            max_val=0.5,
            voltage_excit_source=ExcitationSource.EXTERNAL,
            voltage_excit_val=5.0,
            use_excit_for_scaling=True,
        )
        assert chan.ai_meas_type == UsageTypeAI.VOLTAGE_CUSTOM_WITH_EXCITATION
        assert (chan.ai_min, chan.ai_max) == (-0.5, 0.5)  # in V/V

    assert _read_at(channel, 1.0, add) == pytest.approx(0.2, rel=1e-6)


def test_the_board_temperature_sensor(channel) -> None:
    """The internal channel `_boardTempSensor_vs_aignd`: the virtual board is at 25 °C."""

    def add(c):
        chan = c.add_ai_temp_built_in_sensor_chan(
            f"{DEVICE}/_boardTempSensor_vs_aignd", units=TemperatureUnits.DEG_F
        )
        assert chan.ai_meas_type == UsageTypeAI.TEMPERATURE_BUILT_IN_SENSOR

    assert _read_at(channel, 0.0, add) == pytest.approx(77.0)


def test_a_sensor_setting_is_set_and_reset_to_what_the_channel_was_made_with(channel) -> None:
    """ai_rtd_a starts at the type's A (Pt3750: 0.00381), takes a new value (which the
    scaling then uses) and returns to the type's on reset, as NI-DAQmx does."""
    with nidaqmx.Task("t", grpc_options=nidaqmx.GrpcSessionOptions(channel, "t")) as t:
        chan = t.ai_channels.add_ai_rtd_chan(f"{DEVICE}/ai0", rtd_type=RTDType.PT_3750)
        assert chan.ai_rtd_a == 0.00381
        chan.ai_rtd_a = 0.0039
        assert chan.ai_rtd_a == 0.0039
        del chan.ai_rtd_a
        assert chan.ai_rtd_a == 0.00381
