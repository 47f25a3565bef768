"""In-session custom scales on the virtual card, through nidaqmx.Scale, against DAQmx's own
definitions of each scale type (DAQmx Help, "Custom Scales") evaluated here in closed form."""

from __future__ import annotations

from collections.abc import Iterator

import grpc
import nidaqmx
import numpy as np
import pytest
from nidaqmx.constants import ScaleType, UnitsPreScaled
from nidaqmx.errors import DaqError
from nidaqmx.scale import Scale

from labrig.drivers.sim.daqmx import VirtualDevice, serve
from labrig.drivers.sim.daqmx.scales import Scales
from tests.drivers.conftest_grpc import DEVICE


@pytest.fixture
def options() -> Iterator[dict]:
    with (
        serve(VirtualDevice(DEVICE), port=0) as server,
        grpc.insecure_channel(server.address) as ch,
    ):
        yield {"grpc_options": nidaqmx.GrpcSessionOptions(ch, "")}


def test_each_scale_type_keeps_its_settings(options) -> None:
    lin = Scale.create_lin_scale("lin", 2.5, y_intercept=-1.0, scaled_units="mm", **options)
    assert (lin.lin_slope, lin.lin_y_intercept, lin.scaled_units) == (2.5, -1.0, "mm")
    assert lin.scale_type == ScaleType.LINEAR and lin.pre_scaled_units == UnitsPreScaled.VOLTS
    m = Scale.create_map_scale("map", 0.0, 10.0, 0.0, 100.0, **options)
    assert (m.map_pre_scaled_max, m.map_scaled_max) == (10.0, 100.0)
    t = Scale.create_table_scale("tab", [0.0, 1.0, 3.0], [0.0, 10.0, 20.0], **options)
    assert t.table_pre_scaled_vals == [0.0, 1.0, 3.0]
    with pytest.raises(DaqError) as err:
        _ = t.lin_slope
    assert err.value.error_code == -200601  # a property of another scale type
    lin.pre_scaled_units = UnitsPreScaled.AMPS
    assert lin.pre_scaled_units == UnitsPreScaled.AMPS


def test_reverse_coefficients_invert_the_forward_polynomial(options) -> None:
    """y = 1 + 2x + 0.1x² on [-5, 5]: the reverse polynomial (order 4) gives x back from y to
    well under a percent of the range; for a straight line it is exact (x = (y − 1)/2)."""
    exact = Scale.calculate_reverse_poly_coeff([1.0, 2.0], -10.0, 10.0, 100, 1, **options)
    assert exact == pytest.approx([-0.5, 0.5])
    forward = [1.0, 2.0, 0.1]
    reverse = Scale.calculate_reverse_poly_coeff(forward, -5.0, 5.0, 1000, 4, **options)
    x = np.linspace(-5.0, 5.0, 51)
    y = np.polynomial.polynomial.polyval(x, forward)
    assert np.max(np.abs(np.polynomial.polynomial.polyval(y, reverse) - x)) < 0.05
    poly = Scale.create_polynomial_scale("poly", forward, [], **options)  # reverse computed
    assert len(poly.poly_reverse_coeff) == 3


def test_the_scaled_values_follow_daqmx_definitions() -> None:
    """The software scaling itself: linear y = mx + b; map ranges proportional; polynomial
    Σ cᵢxⁱ; table piecewise linear, extrapolated from its end segments."""
    s = Scales()
    x = np.array([-1.0, 0.0, 0.5, 2.0, 4.0])
    lin = s.create("l", 10447, 10348, "", slope=3.0, y_intercept=1.0)
    assert lin.scaled(x) == pytest.approx(3 * x + 1)
    m = s.create("m", 10448, 10348, "", pre_min=0.0, pre_max=2.0, scaled_min=10.0, scaled_max=30.0)
    assert m.scaled(x) == pytest.approx(10 + 10 * x)
    p = s.create("p", 10449, 10348, "", forward=[1.0, 0.0, 2.0], reverse=[])
    assert p.scaled(x) == pytest.approx(1 + 2 * x**2)
    t = s.create("t", 10450, 10348, "", pre_vals=[0.0, 1.0, 3.0], scaled_vals=[0.0, 10.0, 20.0])
    assert t.scaled(x) == pytest.approx([-10.0, 0.0, 5.0, 15.0, 25.0])
    with pytest.raises(Exception, match="strictly increasing"):
        s.create("bad", 10450, 10348, "", pre_vals=[0.0, 0.0], scaled_vals=[1.0, 2.0])


def test_a_voltage_channel_through_a_linear_scale_reads_scaled_values() -> None:
    """ai0 reads 0.5 × ao0 (the loopback); through y = 2x + 1 mm, 0.5 V reads 2 mm, and the
    channel's limits are in mm (its voltage range is what they unscale to)."""
    from tests.drivers.conftest_grpc import LOOP_GAIN, start_card

    card = start_card()
    try:
        with grpc.insecure_channel(card.address) as ch:
            opts = nidaqmx.GrpcSessionOptions
            Scale.create_lin_scale(
                "mm", 2.0, y_intercept=1.0, scaled_units="mm", grpc_options=opts(ch, "")
            )
            with (
                nidaqmx.Task("ao", grpc_options=opts(ch, "ao")) as ao,
                nidaqmx.Task("ai", grpc_options=opts(ch, "ai")) as ai,
            ):
                ao.ao_channels.add_ao_voltage_chan(f"{DEVICE}/ao0")
                ao.write(0.5 / LOOP_GAIN)
                chan = ai.ai_channels.add_ai_voltage_chan(
                    f"{DEVICE}/ai0",
                    min_val=-3.0,
                    max_val=5.0,
                    units=nidaqmx.constants.VoltageUnits.FROM_CUSTOM_SCALE,
                    custom_scale_name="mm",
                )
                assert (chan.ai_min, chan.ai_max) == (-3.0, 5.0)
                assert chan.ai_custom_scale.name == "mm"
                assert chan.ai_rng_high == 2.0  # -3..5 mm is -2..2 V: the ±2 V range
                assert ai.read() == pytest.approx(2.0, abs=1e-9)
            with nidaqmx.Task("x", grpc_options=opts(ch, "x")) as t, pytest.raises(DaqError) as err:
                t.ai_channels.add_ai_voltage_chan(
                    f"{DEVICE}/ai1",
                    units=nidaqmx.constants.VoltageUnits.FROM_CUSTOM_SCALE,
                    custom_scale_name="saved_in_max",
                )
            assert err.value.error_code == -200378
    finally:
        card.server.stop(0)
