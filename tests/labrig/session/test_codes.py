"""The 16-bit codes of session format 2: every value round-trips to its step, or is flagged.

The oracle is the stated convention (CF's scale_factor/add_offset): value = code · step +
offset, codes −32767 … 32767 for values, −32768 (the fill code) only for "no value" (NaN).
A finite value beyond the codes is clipped to the nearest end code and counted, never
turned into the fill code (which would read back as a missing sample).
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from labrig.session.codes import FILL_CODE, RawScale, quantize_volts

LOW, HIGH = -32767, 32767  # the codes a value may take


def test_a_value_clipped_at_the_low_end_reads_back_as_the_lowest_value_not_nan() -> None:
    scale = RawScale(1e-3, 0.5)
    codes, clipped = scale.encode(np.array([-1e9, 0.5, 1e9]))
    assert codes.tolist() == [LOW, 0, HIGH] and clipped == 2
    back = scale.decode(codes)
    assert np.all(np.isfinite(back))
    np.testing.assert_allclose(back, [LOW * 1e-3 + 0.5, 0.5, HIGH * 1e-3 + 0.5])


def test_an_inverted_scale_clips_at_the_other_end() -> None:
    """A negative step (an inverted scaling): a large positive value is a low code."""
    scale = RawScale(-2e-3)
    codes, clipped = scale.encode(np.array([1e6, -1e6]))
    assert codes.tolist() == [LOW, HIGH] and clipped == 2
    assert np.all(np.isfinite(scale.decode(codes)))


def test_nan_is_the_fill_code_and_reads_back_as_nan() -> None:
    scale = RawScale(1e-3)
    codes, clipped = scale.encode(np.array([np.nan, 0.0]))
    assert codes.tolist() == [FILL_CODE, 0] and clipped == 0
    back = scale.decode(codes)
    assert np.isnan(back[0]) and back[1] == 0.0


_scales = st.tuples(
    st.floats(1e-6, 1e3).flatmap(lambda m: st.sampled_from([m, -m])),
    st.floats(-1e3, 1e3),
)


@settings(deadline=None)  # no deadline: a mutation run traces every call
@given(
    scale=_scales,
    codes_wanted=st.lists(st.floats(-40000.0, 40000.0), min_size=1, max_size=30),
    nan_at=st.sets(st.integers(0, 29)),
)
def test_property_every_value_round_trips_to_half_a_step_or_is_counted_as_clipped(
    scale: tuple[float, float], codes_wanted: list[float], nan_at: set[int]
) -> None:
    """Values placed anywhere from beyond the low end to beyond the high end (and NaNs):
    inside the codes, decode(encode(v)) is within half a step of v; beyond them the value
    reads back as the end code's value, finite, and the clip count is exactly those."""
    step, offset = scale
    raw = RawScale(step, offset)
    position = np.array(codes_wanted)  # where each value lies, in codes
    values = position * step + offset
    missing = np.array([i in nan_at for i in range(len(values))])
    values[missing] = np.nan
    codes, clipped = raw.encode(values)
    back = raw.decode(codes)
    assert codes.dtype == np.int16
    assert np.all(np.isnan(back[missing])) and np.all(codes[missing] == FILL_CODE)
    present = ~missing
    assert np.all(np.isfinite(back[present])) and np.all(codes[present] != FILL_CODE)
    nearest = np.rint((values - offset) / step)  # the code each value rounds to
    beyond = present & ((nearest < LOW) | (nearest > HIGH))
    assert clipped == int(beyond.sum())
    inside = present & ~beyond
    half_step = abs(step) * 0.5 * (1 + 1e-9) + 1e-12 * abs(offset)
    np.testing.assert_allclose(back[inside], values[inside], rtol=0, atol=half_step)
    ends = np.where(nearest > HIGH, HIGH, LOW)
    np.testing.assert_array_equal(codes[beyond], ends[beyond])


@settings(deadline=None)
@given(st.lists(st.floats(-10.0, 10.0), min_size=1, max_size=50), st.sampled_from([1e-3, 3.05e-4]))
def test_property_quantized_volts_are_whole_steps_within_half_a_step(
    volts: list[float], lsb_V: float
) -> None:
    v = np.array(volts)
    q = quantize_volts(v.copy(), lsb_V)
    assert np.all(np.abs(q - v) <= 0.5 * lsb_V * (1 + 1e-9))
    np.testing.assert_allclose(q / lsb_V, np.rint(q / lsb_V), atol=1e-6)


@pytest.mark.parametrize(
    ("position", "code", "clipped"),
    [(-32767.0, LOW, 0), (32767.0, HIGH, 0), (-32768.0, LOW, 1), (32768.0, HIGH, 1)],
)
def test_the_end_codes_are_values_and_one_code_beyond_is_clipped(position, code, clipped):
    """The ends of the range exactly: ±32767 are values (not clipped), one code beyond is
    clipped to them and counted (−32768 is the fill code, never a value)."""
    scale = RawScale(0.5, 10.0)
    codes, n = scale.encode(np.array([position * 0.5 + 10.0]))
    assert codes.tolist() == [code] and n == clipped


@pytest.mark.parametrize(
    ("step", "offset"),
    [(0.0, 0.0), (np.inf, 0.0), (np.nan, 0.0), (1e-3, np.inf), (1e-3, np.nan), (0.0, np.nan)],
)
def test_a_scale_that_cannot_map_codes_is_refused_in_one_line(step, offset) -> None:
    """A zero step maps every value to one code; a non-finite step or offset maps none."""
    whole = r"^raw scale step=\S+ offset=\S+: both must be finite, the step nonzero$"
    with pytest.raises(ValueError, match=whole) as info:
        RawScale(step, offset)
    assert f"step={step!r}" in str(info.value) and "\n" not in str(info.value)
