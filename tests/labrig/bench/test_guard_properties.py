"""The guard's limits hold for the accepted stream as a whole, not only within each block.

The oracle is a recomputation written here from the limits' definitions (bench
configuration): the output starts at 0 V, so the stream the amplifier sees is 0 V followed
by every accepted block in order; its |HV| must stay within the limit, it must not go
negative on a unipolar bench, its sample-to-sample step times the sample rate (dV/dt) must
stay within the slew limit, and C·dV/dt within the current limit. A refused block must leave
the guard as it was (nothing of it reached the DAQ, so the next block continues from the
last accepted sample).
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from labrig.bench.safety import Guard, GuardViolation, Limits

FS = 20_000.0
LIMITS = Limits(
    max_hv_V=5000.0,
    max_slew_V_per_s=2e6,  # 100 V per sample at 20 kS/s
    max_current_A=1e-3,
    load_capacitance_F=200e-12,  # 2e6 V/s into 200 pF is 0.4 mA: the slew binds first
    dc_ramp_V_per_s=5000.0,
)
TOLERANCE = 1e-9  # the guard's own relative allowance for rounding


def test_a_jump_from_zero_at_the_start_of_the_first_block_is_refused() -> None:
    """A flat 1000 V block straight after power-on is a 1000 V step in one sample (2e7 V/s,
    10× the 2e6 V/s limit): the step into the block counts, not only the steps within it."""
    guard = Guard(LIMITS, 2000.0, FS)
    with pytest.raises(GuardViolation, match=r"dV/dt 2e\+07 V/s exceeds the limit 2e\+06 V/s"):
        guard.command(np.full(10, 1000.0))
    assert guard.last_hv_V == 0.0


def test_a_jump_between_two_accepted_blocks_is_refused() -> None:
    """After a ramp to 500 V, a block that starts at 700 V steps 200 V in one sample (4e6
    V/s): refused although the block is flat inside; one that starts 100 V above passes."""
    guard = Guard(LIMITS, 2000.0, FS)
    guard.command(np.arange(1, 6) * 100.0)  # 100 V per sample: exactly at the limit
    assert guard.last_hv_V == 500.0
    with pytest.raises(GuardViolation, match=r"dV/dt 4e\+06 V/s"):
        guard.command(np.full(5, 700.0))
    assert guard.last_hv_V == 500.0  # refused whole: the next block still starts from 500 V
    guard.command(np.full(5, 600.0))
    assert guard.last_hv_V == 600.0


def test_the_current_limit_counts_the_step_into_the_block() -> None:
    """2 nF and a 50 V step from 0 V in one sample draw C·dV/dt = 2 mA (limit 1 mA), even when
    the block itself is flat."""
    tight = Limits(5000.0, 1e9, 1e-3, 2e-9, 5000.0)
    with pytest.raises(GuardViolation, match=r"current C·dV/dt = 2 mA"):
        Guard(tight, 2000.0, FS).command(np.full(3, 50.0))


def _stream_breaks_a_limit(stream: np.ndarray, limits: Limits, max_hv_V: float) -> str | None:
    """Which limit the whole stream (starting with the 0 V power-on sample) breaks, if any:
    recomputed from the definitions, independently of the guard's code."""
    if np.any(np.abs(stream) > max_hv_V * (1 + TOLERANCE)):
        return "|HV|"
    if limits.unipolar and np.any(stream < 0):
        return "unipolar"
    slew = np.abs(np.diff(stream)) * FS
    if np.any(slew > limits.max_slew_V_per_s * (1 + TOLERANCE)):
        return "slew"
    if np.any(limits.load_capacitance_F * slew > limits.max_current_A * (1 + TOLERANCE)):
        return "current"
    return None


# A block: where it starts relative to the last sample (a jump, possibly large), then steps.
_blocks = st.lists(
    st.tuples(
        st.one_of(st.floats(-110.0, 110.0), st.floats(-400.0, 400.0)),
        st.lists(st.floats(-110.0, 110.0), min_size=0, max_size=12),
    ),
    min_size=1,
    max_size=12,
)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    blocks=_blocks,
    capacitance_F=st.sampled_from([200e-12, 1e-9, 2e-9]),
    unipolar=st.booleans(),
    field_limit_hv_V=st.sampled_from([None, 800.0, 6000.0]),
)
def test_no_sequence_of_accepted_blocks_breaks_a_limit(
    blocks: list[tuple[float, list[float]]],
    capacitance_F: float,
    unipolar: bool,
    field_limit_hv_V: float | None,
) -> None:
    """Property: feed any sequence of blocks; the concatenation of what the guard accepted
    (after the 0 V it starts from) breaks no limit, and a refused block changes nothing."""
    limits = Limits(1000.0, 2e6, 1e-3, capacitance_F, 5000.0, unipolar=unipolar)
    guard = Guard(limits, 2000.0, FS, field_limit_hv_V=field_limit_hv_V)
    max_hv_V = min(1000.0, field_limit_hv_V or np.inf)
    accepted = [np.zeros(1)]
    last = 0.0
    for jump, steps in blocks:
        block = last + jump + np.cumsum(np.concatenate([[0.0], steps]))
        before = guard.last_hv_V
        try:
            ao = guard.command(block)
        except GuardViolation:
            assert guard.last_hv_V == before, "a refused block moved the continuity state"
            # an independent check that the refusal was deserved: the block after the last
            # accepted sample breaks some limit
            assert _stream_breaks_a_limit(np.concatenate([[last], block]), limits, max_hv_V)
            continue
        np.testing.assert_allclose(ao, block / 2000.0)
        accepted.append(block)
        last = float(block[-1])
        assert guard.last_hv_V == last
    stream = np.concatenate(accepted)
    assert _stream_breaks_a_limit(stream, limits, max_hv_V) is None
