"""The plant's truth log keeps constant memory and answers like the full record would."""

from __future__ import annotations

import numpy as np
import pytest

from labrig.drivers.sim.truth_log import TruthLog, TruthLogError


def test_answers_like_np_interp_over_the_whole_record_while_it_fits() -> None:
    t = np.arange(0.0, 1.0, 0.1)
    z = 3.0 + np.sin(t)
    log = TruthLog(t[0], z[0], capacity=16)
    for ti, zi in zip(t[1:], z[1:], strict=True):
        log.append(ti, zi)
    asked = np.array([0.0, 0.05, 0.33, 0.9, 2.0])
    np.testing.assert_array_equal(log.zeta_at(asked), np.interp(asked, t, z))


def test_memory_is_bounded_and_old_times_are_refused() -> None:
    """Guards the soak's growth: the log holds its capacity, not the run's length."""
    log = TruthLog(0.0, 3.0, capacity=4)
    for k in range(1, 1000):
        log.append(0.1 * k, 3.0 + k)
    assert len(log) == 4 and log.oldest_s() == pytest.approx(99.6)
    assert log.zeta_at(99.85) == pytest.approx(3.0 + 998.5)
    with pytest.raises(TruthLogError, match=r"starts at 99\.6 s"):
        log.zeta_at(50.0)
