"""The virtual bench's DAQ on demand: the plant follows held values, faults make it refuse.

The plant is the oracle: its HV monitor reads gain × AO × monitor scale = AO (in these
units), so a value the amplifier follows shows up as that AO value on the HV monitor.
"""

from __future__ import annotations

import numpy as np
import pytest

from labrig.drivers.daq import DaqStateError, DeviceMissingError, DriverMissingError
from labrig.drivers.sim.daq import FOLLOW_S
from tests.drivers.test_sim_daq import CONFIG, FS, make

HV_ROW = CONFIG.ai_index("hv_monitor")


def streamed(daq, level_V: float, blocks: int = 3) -> None:
    """Configure, stream `blocks` blocks at `level_V`, leave it running."""
    daq.configure(CONFIG)
    daq.write(np.full((1, (blocks + 1) * CONFIG.block_size), level_V))
    daq.start()
    buf = np.empty((len(CONFIG.ai), CONFIG.block_size))
    for _ in range(blocks):
        daq.read(buf)


def test_hold_runs_the_plant_at_the_held_value_and_read_now_sees_it() -> None:
    """Guards the on-demand ramp's view of the bench: each step reaches the amplifier."""
    daq = make()
    streamed(daq, 2.0)
    t0 = daq.plant.time_s
    daq.open_on_demand()
    assert daq.read_now()[HV_ROW] == pytest.approx(2.0, abs=2e-3)
    daq.write_now([1.0])
    assert daq.read_now()[HV_ROW] == pytest.approx(2.0, abs=2e-3)  # no time has passed yet
    daq.hold(0.02)
    assert daq.plant.time_s == pytest.approx(t0 + 0.02)
    assert daq.read_now()[HV_ROW] == pytest.approx(1.0, abs=2e-3)
    daq.close()


@pytest.mark.parametrize(
    ("fault", "error"),
    [("device-missing", DeviceMissingError), ("driver-missing", DriverMissingError)],
)
def test_a_missing_card_refuses_on_demand_use_from_the_moment_a_read_found_it(
    fault, error
) -> None:
    """Guards "nothing answers": once a read has raised device-missing, on-demand calls do
    too (the plant's clock is a block behind the read that found it)."""
    daq = make()
    block_s = CONFIG.block_size / FS
    daq.plant.inject(fault, 3.5 * block_s)
    with pytest.raises(error):
        streamed(daq, 1.0, blocks=5)
    with pytest.raises(error):
        daq.open_on_demand()
    with pytest.raises(error):
        daq.read_now()
    daq.close()
    with pytest.raises(DaqStateError):
        daq.read_now()


def test_the_plant_follows_a_value_written_while_stopped_before_the_next_run() -> None:
    """Guards issue 16's second defect: after a run that ended with a 0 V write outside the
    clock (an emergency stop, a fault), the next run must not start from the old HV."""
    daq = make()
    streamed(daq, 1.0)
    daq.stop()
    daq.write_now([0.0])  # the safe state, with the clock stopped
    assert daq.plant.state.hv_V == pytest.approx(1.0 * 2000, rel=1e-3)  # frozen meanwhile
    t0 = daq.plant.time_s
    daq.configure(CONFIG)
    assert daq.plant.time_s == pytest.approx(t0 + FOLLOW_S)
    assert abs(daq.plant.state.hv_V) < 1.0
    daq.write(np.zeros((1, 2 * CONFIG.block_size)))
    daq.start()
    buf = np.empty((len(CONFIG.ai), CONFIG.block_size))
    daq.read(buf)
    assert np.max(np.abs(buf[HV_ROW])) < 1e-3  # the first block is at 0 V, not 2 kV
    daq.close()


def test_a_run_that_ended_at_the_held_value_costs_no_plant_time() -> None:
    """Guards the common case: a ramped end (0 V generated, then 0 V written) changes
    nothing in the plant's clock between runs."""
    daq = make()
    streamed(daq, 0.0)
    daq.stop()
    daq.write_now([0.0])
    t0 = daq.plant.time_s
    daq.configure(CONFIG)
    assert daq.plant.time_s == t0
    daq.close()
