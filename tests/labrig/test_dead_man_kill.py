"""kill -9 of `labrig sweep` at 2.2 kV with the hardware dead-man wired: the plant's HV falls
below 50 V within the watchdog's timeout plus the amplifier's discharge (the experiment is
benchmarks/dead_man.py; its figure is `labrig bench dead_man`)."""

from __future__ import annotations

import pytest

from benchmarks.dead_man import DC_V, SAFE_V, kill_mid_sweep

FS_HZ = 20_000.0  # configs/sim-grpc.toml


def test_kill_9_at_2_2_kV_leaves_the_hv_to_the_dead_man(tmp_path) -> None:
    """Oracles: the plant's own HV (the virtual amplifier behind the guarded interlock) and
    NI's watchdog semantics (expiry exactly one timeout after the last refresh)."""
    out = kill_mid_sweep(tmp_path)
    assert out.hv_at_kill_V >= 0.95 * DC_V  # killed at the DC level (the AC rides on it)
    assert out.last_refresh_s <= 0.0  # nothing refreshed it after the kill
    assert out.expired_s - out.last_refresh_s == pytest.approx(out.timeout_s, abs=1e-6)
    # the HV falls with the discharge after the expiry (the first low sample may be one
    # sample period early: the card converts up to the expiry's sample)
    assert -1 / FS_HZ <= out.below_safe_s - out.expired_s <= out.discharge_s + 1 / FS_HZ
    assert out.below_safe_s <= out.bound_s, f"HV above {SAFE_V:g} V for {out.below_safe_s} s"
