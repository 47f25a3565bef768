"""Tracking settings from TOML: a campaign's `[[track]]` tables.

    [[track]]
    ac_V = 150
    ramp = "1000:4000@20"      # or: steps = [1000, 2000, 3000] with hold_s = 120,
    shape = "updown"           #     or: list = "1000@30,2000@60"
    bandwidth_Hz = 1.0
    on_lock_loss = "reacquire" # hold, reacquire or stop
    refit_each_step = true     # refit the film after each step's hold (steps and lists)

Every other field of `TrackSettings` may be given too; bad values are one-line errors.
"""

from __future__ import annotations

from dataclasses import fields
from typing import Any

from labrig.measure.programme import RAMP_SHAPES, dwell_list, parse_list, parse_ramp, steps
from labrig.measure.tracking import TrackSettings
from labrig.models.config_reader import ConfigReader

PROGRAMME_KEYS = ("ramp", "steps", "list")


def read_track(table: ConfigReader, dc_ramp_V_per_s: float) -> TrackSettings:
    """Validate one `[[track]]` table."""
    given = [k for k in PROGRAMME_KEYS if table.has(k)]
    if len(given) != 1:
        raise table.fail(
            "ramp", given or None, "give exactly one programme: ramp, steps (+ hold_s) or list"
        )
    kind = given[0]
    if kind == "ramp":
        programme = parse_ramp(
            table.string("ramp"), table.string("shape", default="up", choices=RAMP_SHAPES)
        )
    elif kind == "steps":
        programme = steps(
            list(table.number_list("steps", ge=0)), table.number("hold_s", gt=0), dc_ramp_V_per_s
        )
    else:
        programme = dwell_list(parse_list(table.string("list")), dc_ramp_V_per_s)
    values: dict[str, Any] = {"programme": programme, "ac_V": table.number("ac_V", gt=0)}
    for f in fields(TrackSettings):
        if f.name in values or not table.has(f.name):
            continue
        if f.type == "str":
            values[f.name] = table.string(f.name)
        elif f.type == "bool":
            values[f.name] = table.boolean(f.name)
        elif f.type == "int":
            values[f.name] = table.integer(f.name)
        else:
            values[f.name] = table.number(f.name)
    if values.get("refit_each_step") and kind == "ramp":
        raise table.fail(
            "refit_each_step", True, "needs steps or a list (a ramp has no holds to refit after)"
        )
    table.done()
    return TrackSettings(**values)
