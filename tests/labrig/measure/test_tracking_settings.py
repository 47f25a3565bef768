"""Tracking settings: every documented limit holds at its edge, a value beyond it is refused
in one line naming the key, the value and what is allowed, and the settings stored with a
session read back as the same settings (what the replay starts from).

The limits are the ones the settings state (docs/tracking.md and TrackSettings' messages):
the test puts a value exactly at each edge (allowed where the range is closed) and just
beyond it (refused). No bench is needed.
"""

from __future__ import annotations

import math

import pytest

from labrig.measure.programme import dwell_list, parse_ramp, steps
from labrig.measure.tracking import (
    Start,
    TrackSettings,
    programme_from,
    read_track_table,
    settings_table,
)
from labrig.models.config_reader import ConfigReader
from labrig.models.errors import ConfigError

PROGRAMME = steps([2000.0], 4.0, 2000.0)


def make(**kw: object) -> TrackSettings:
    base: dict[str, object] = dict(ac_V=150.0, programme=PROGRAMME)
    base.update(kw)
    return TrackSettings(**base)  # type: ignore[arg-type]


EDGES_ALLOWED = [
    dict(ac_V=1e-3),
    dict(bandwidth_Hz=1e-3),
    dict(windows_per_block=1),
    dict(windows_per_block=16),
    dict(phase_setpoint_rad=-math.pi + 1e-9),
    dict(phase_setpoint_rad=-1e-9),
    dict(on_lock_loss="hold"),
    dict(on_lock_loss="stop"),
    dict(q_estimator="compliance", dither_linewidths=0.0),
    dict(lock_rad=1e-6),
    dict(lock_rad=0.3, unlock_rad=0.3 + 1e-9),
    dict(unlock_rad=math.pi / 2 - 1e-9),
    dict(band_Hz=1e-6),
    dict(hold_timeout_s=1e-6),
    dict(amplitude_ref_s=1e-6),
    dict(q_window_s=1e-6),
    dict(amplitude_drop=1e-9),
    dict(amplitude_drop=1 - 1e-9),
    dict(dither_linewidths=0.25),
    dict(lock_windows=1, unlock_windows=1, dither_windows=1),
    dict(lock_windows=100, unlock_windows=100, dither_windows=100),
    dict(max_amplitude_m=1e-9),
    dict(laser_delay_s=0.0),
    dict(laser_delay_s=0.01 - 1e-9),
    dict(start_hz=1e-3),
    dict(search_span_Hz=0.0),
    dict(film_zeta=1e-9),
]


def _id(kw: dict[str, object]) -> str:
    return ",".join(f"{k}={v}" for k, v in kw.items())


@pytest.mark.parametrize("kw", EDGES_ALLOWED, ids=_id)
def test_values_at_the_edges_of_the_allowed_ranges_are_accepted(kw) -> None:
    settings = make(**kw)
    for key, value in kw.items():
        assert getattr(settings, key) == value


REFUSED = [
    (dict(ac_V=0.0), "ac_V = 0.0: must be > 0 V (the loop needs a drive)"),
    (dict(ac_V=math.inf), "ac_V = inf: must be > 0 V"),
    (dict(ac_V=math.nan), "ac_V = nan: must be > 0 V"),
    (dict(bandwidth_Hz=0.0), "bandwidth_Hz = 0.0: must be > 0 Hz"),
    (dict(bandwidth_Hz=math.inf), "bandwidth_Hz = inf: must be > 0 Hz"),
    (dict(windows_per_block=0), "windows_per_block = 0: must be 1 … 16"),
    (dict(windows_per_block=17), "windows_per_block = 17: must be 1 … 16"),
    (dict(phase_setpoint_rad=-math.pi), "phase_setpoint_rad = -3.14159"),
    (dict(phase_setpoint_rad=0.0), "phase_setpoint_rad = 0.0: must be in (−π, 0): a lag"),
    (dict(on_lock_loss="pray"), "on_lock_loss = 'pray': choose one of hold, reacquire, stop"),
    (dict(q_estimator="guess"), "q_estimator = 'guess': choose one of dither, compliance"),
    (dict(lock_rad=0.0), "unlock_rad = 0.5: must be above lock_rad = 0 and below π/2"),
    (dict(lock_rad=0.5), "unlock_rad = 0.5: must be above lock_rad = 0.5 and below π/2"),
    (dict(unlock_rad=math.pi / 2), "unlock_rad = 1.5707963267948966: must be above lock_rad"),
    (dict(band_Hz=0.0), "band_Hz = 0.0: must be > 0"),
    (dict(hold_timeout_s=0.0), "hold_timeout_s = 0.0: must be > 0"),
    (dict(amplitude_ref_s=0.0), "amplitude_ref_s = 0.0: must be > 0"),
    (dict(q_window_s=-1.0), "q_window_s = -1.0: must be > 0"),
    (dict(amplitude_drop=0.0), "amplitude_drop = 0.0: must be between 0 and 1"),
    (dict(amplitude_drop=1.0), "amplitude_drop = 1.0: must be between 0 and 1"),
    (dict(dither_linewidths=-0.01), "dither_linewidths = -0.01: must be 0 … 0.25"),
    (dict(dither_linewidths=0.26), "dither_linewidths = 0.26: must be 0 … 0.25 (a small"),
    (dict(dither_linewidths=0.0), "dither_linewidths = 0.0: must be > 0 for q_estimator ="),
    (dict(lock_windows=0), "lock_windows = 0: must be 1 … 100"),
    (dict(unlock_windows=101), "unlock_windows = 101: must be 1 … 100"),
    (dict(dither_windows=0), "dither_windows = 0: must be 1 … 100"),
    (dict(max_amplitude_m=0.0), "max_amplitude_m = 0.0: must be > 0 m"),
    (dict(laser_delay_s=0.01), "laser_delay_s = 0.01: must be 0 … 10 ms"),
    (dict(laser_delay_s=-1e-6), "laser_delay_s = -1e-06: must be 0 … 10 ms"),
    (dict(start_hz=0.0), "start_hz = 0.0: must be a finite frequency > 0 Hz"),
    (dict(start_hz=math.inf), "start_hz = inf: must be a finite frequency > 0 Hz"),
    (dict(search_span_Hz=-1.0), "search_span_Hz = -1.0: must be ≥ 0 Hz (0: no search)"),
    (dict(search_span_Hz=math.inf), "search_span_Hz = inf: must be ≥ 0 Hz"),
    (dict(film_zeta=0.0), "film_zeta = 0.0: must be a finite stretch > 0"),
    (dict(film_zeta=math.nan), "film_zeta = nan: must be a finite stretch > 0"),
]


@pytest.mark.parametrize(("kw", "message"), REFUSED, ids=[m.split(":")[0] for _, m in REFUSED])
def test_a_value_beyond_a_range_is_refused_naming_key_value_and_range(kw, message) -> None:
    with pytest.raises(ConfigError) as refused:
        make(**kw)
    text = str(refused.value)
    assert text.startswith("tracking: ") and "\n" not in text
    assert message in text


def test_the_stored_settings_read_back_as_the_same_settings() -> None:
    """What the session stores (`settings_table`) is what the replay reads: the same
    settings, start and write-ahead, for every kind of programme and the optional keys."""
    start = Start(242.125, 10.5, "small-signal + creep", 0.05)
    for programme in (
        PROGRAMME,
        steps([1500.0, 2500.0], 2.5, 2000.0),
        parse_ramp("1000:4000@20", "updown"),
        dwell_list([(1000.0, 30.0), (2500.0, 60.0)], 2000.0),
    ):
        settings = make(
            programme=programme,
            on_lock_loss="hold",
            windows_per_block=4,
            bandwidth_Hz=0.7,
            max_amplitude_m=1.5e-3,
            start_hz=250.0,
            film_zeta=1.31,
            q_estimator="compliance",
        )
        table = ConfigReader.parse(settings_table(settings, start, 3), "stored").table("track")
        again, start_again, ahead = read_track_table(table, 2000.0)
        assert (again, start_again, ahead) == (settings, start, 3)
    unset = make()  # the optional keys left out are left out, and read back as unset
    text = settings_table(unset, start, 2)
    assert "start_hz" not in text and "max_amplitude_m" not in text
    again, _, _ = read_track_table(ConfigReader.parse(text, "s").table("track"), 2000.0)
    assert again == unset


def test_an_unknown_programme_kind_is_refused() -> None:
    with pytest.raises(ConfigError, match=r"^tracking: programme kind 'spiral': choose ramp"):
        programme_from("spiral", "1000", 2000.0)
    assert programme_from("ramp", "1000:2000@50", 2000.0) == parse_ramp("1000:2000@50")
