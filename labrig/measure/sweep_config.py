"""Sweep settings from TOML: a session's `[sweep]` table or a campaign's `[[sweep]]` tables.

Only a sweep's own settings are allowed; a bench table (limits, channels, …) is refused
with a line saying so, so no sweep or campaign file can widen what the bench file allows.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

from labrig.measure.sweep import IntegrateRules, SettleRules, SweepSettings, integrate_time
from labrig.models.config_reader import ConfigReader
from labrig.models.errors import ConfigError

#: Bench tables a sweep or campaign file may not contain.
BENCH_TABLES = ("daq", "amplifier", "laser", "limits", "monitor_check", "actuator", "sim")


def refuse_bench_tables(doc: ConfigReader) -> None:
    for table in BENCH_TABLES:
        if doc.has(table):
            raise ConfigError(
                f"{doc.source}: [{doc.dotted(table)}]: a sweep or campaign file cannot change "
                "the bench (its limits live in the bench file only)"
            )


def merged(defaults: Mapping[str, Any], sweep: Mapping[str, Any]) -> dict[str, Any]:
    """`sweep` over `defaults`, the settle and integrate sub-tables merged key by key."""
    out = {**defaults, **sweep}
    for sub in ("settle", "integrate"):
        if isinstance(defaults.get(sub), Mapping) and isinstance(sweep.get(sub), Mapping):
            out[sub] = {**defaults[sub], **sweep[sub]}
    return out


#: The longest a single point may settle or integrate: ten creep time constants of the
#: paper's film (τ ≈ 50 s); a point longer than that measures a different film.
MAX_POINT_STEP_S = 600.0
#: The farthest an adaptive sweep searches beyond its window (Hz): the shipped bench's whole
#: usable range (the amplifier's and the sample rate's limits cut it further per bench).
MAX_SEARCH_SPAN_HZ = 5000.0
#: At most this many points in a sweep (uniform grid or the adaptive plan's cap).
MAX_POINTS = 100_000

#: Per rule: (lo, hi, why) — bounds of SettleRules / IntegrateRules fields (besides > 0).
RULE_BOUNDS: dict[str, dict[str, tuple[float, float, str]]] = {
    "settle": {
        "min_s": (0.0, MAX_POINT_STEP_S, "ten creep time constants of the film"),
        "max_s": (0.0, MAX_POINT_STEP_S, "ten creep time constants of the film"),
        "min_cycles": (1.0, 1e5, "whole drive periods before the first estimate"),
        "ring_constants": (
            1.0,
            20.0,
            "k in k·Q/(πf_r): e^-1 leaves a third of the transient, e^-20 is below any noise",
        ),
        "converge_tol": (0.0, 0.5, "above half, any two estimates agree"),
    },
    "integrate": {
        "min_s": (0.0, MAX_POINT_STEP_S, "ten creep time constants of the film"),
        "max_s": (0.0, MAX_POINT_STEP_S, "ten creep time constants of the film"),
        "min_cycles": (1.0, 1e5, "whole drive periods per estimate"),
        "target_rel_stderr": (0.0, 0.5, "a point known to worse than half is noise"),
    },
}


@dataclass(frozen=True)
class Refusal:
    """Why a sweep is refused: the setting (a sweep-table key, or None for the guard's
    verdict on the whole drive), its value, and what is allowed."""

    key: str | None
    value: float | None
    allowed: str

    def text(self, name: str | None = None, sep: str = " = ") -> str:
        """One line; `name` is how the setting is called where it came from (a flag)."""
        if self.key is None:
            return self.allowed
        return f"{name or self.key}{sep}{self.value!r}: {self.allowed}"


def toml_ref(key: str, value: float) -> str:
    """How a sweep file names a setting in a message: `start_hz = 300`."""
    return f"{key} = {value:g}"


def sweep_problem(
    s: SweepSettings, ref: Callable[[str, float], str] = toml_ref
) -> tuple[str, float, str] | None:
    """The first setting that makes no sense, as (dotted key, value, what is allowed).

    One set of rules for sweep tables (sessions, campaigns) and the command line: a sweep
    that cannot measure what it says (a range the lock-in cannot resolve, a settle rule that
    is capped before it applies, a resolution wider than the range) is refused. `ref` names
    another setting in a message (the command line passes flags).
    """
    if not s.dc_V >= 0:
        return "dc_V", s.dc_V, "must be >= 0 V"
    if not s.ac_V > 0:
        return "ac_V", s.ac_V, "must be > 0 V"
    if not s.start_hz > 0:
        return "start_hz", s.start_hz, "must be > 0 Hz"
    if not s.stop_hz > s.start_hz:
        return "stop_hz", s.stop_hz, f"must be above {ref('start_hz', s.start_hz)} Hz"
    lowest = 2.0 / s.integrate.max_s
    if s.start_hz < lowest:
        return (
            "start_hz",
            s.start_hz,
            f"must be >= {lowest:g} Hz (the lock-in integrates whole periods of f/2, so two "
            f"periods of f must fit in {ref('integrate.max_s', s.integrate.max_s)} s)",
        )
    if not 2 <= s.points <= MAX_POINTS:
        return "points", s.points, f"must be 2 … {MAX_POINTS}"
    if not 5 <= s.max_points <= MAX_POINTS:
        return "max_points", s.max_points, f"must be 5 … {MAX_POINTS}"
    if s.mode == "adaptive" and not 0 < s.resolution_hz < s.stop_hz - s.start_hz:
        return (
            "resolution_hz",
            s.resolution_hz,
            f"must be > 0 and below the range's width {s.stop_hz - s.start_hz:g} Hz",
        )
    if s.start_resonance_hz is not None and not (
        math.isfinite(s.start_resonance_hz) and s.start_resonance_hz > 0
    ):
        return "start_resonance_hz", s.start_resonance_hz, "must be > 0 Hz (where the plan starts)"
    if s.start_resonance_hz is not None and not s.start_hz <= s.start_resonance_hz <= s.stop_hz:
        return (
            "start_resonance_hz",
            s.start_resonance_hz,
            f"must be inside {ref('start_hz', s.start_hz)} … {ref('stop_hz', s.stop_hz)} Hz "
            "(the plan starts there; widen the range to include it)",
        )
    if not (math.isfinite(s.search_span_hz) and 0 <= s.search_span_hz <= MAX_SEARCH_SPAN_HZ):
        return (
            "search_span_hz",
            s.search_span_hz,
            f"must be 0 … {MAX_SEARCH_SPAN_HZ:g} Hz (0: no search beyond the window)",
        )
    low = s.search_span_low_hz
    if low is not None and not (math.isfinite(low) and 0 <= low <= MAX_SEARCH_SPAN_HZ):
        return (
            "search_span_low_hz",
            low,
            f"must be 0 … {MAX_SEARCH_SPAN_HZ:g} Hz (0: no search below the window; "
            "left out: search_span_hz)",
        )
    for table, bounds in RULE_BOUNDS.items():
        rules = getattr(s, table)
        for name, (lo, hi, why) in bounds.items():
            value = getattr(rules, name)
            inside = (lo < value if lo == 0 else lo <= value) and value <= hi
            if not inside:
                low = f"> {lo:g}" if lo == 0 else f">= {lo:g}"
                return f"{table}.{name}", value, f"must be {low} and <= {hi:g} ({why})"
        if rules.min_s > rules.max_s:
            return (
                f"{table}.min_s",
                rules.min_s,
                f"must be <= {table}.max_s = {rules.max_s:g} s (the maximum caps it)",
            )
    check_s = 2 * integrate_time(s.start_hz, s.integrate)  # the widest: at the lowest f
    if s.settle.max_s < s.settle.min_s + check_s:
        return (
            "settle.max_s",
            s.settle.max_s,
            f"must be >= {s.settle.min_s + check_s:g} s ({ref('settle.min_s', s.settle.min_s)}"
            f" s, then two lock-in windows of {check_s / 2:g} s at "
            f"{ref('start_hz', s.start_hz)} Hz to check settling; with less time every "
            "point would warn 'not settled' unchecked)",
        )
    return None


def read_sweep(table: ConfigReader, recorded: bool = False) -> SweepSettings:
    """Validate one sweep table into `SweepSettings` (types here, sense in `sweep_problem`).

    `recorded`: the table is a session's own; one without `search_span_hz` was recorded
    before the search beyond the range existed, and its sweep searched nothing (0 Hz); one
    without `search_span_low_hz` was recorded before each edge had its own span, and its
    one span served both edges (None: the same)."""
    base = SweepSettings(0.0, 0.0, 1.0, 2.0)
    settings = SweepSettings(
        dc_V=table.number("dc_V"),
        ac_V=table.number("ac_V"),
        start_hz=table.number("start_hz"),
        stop_hz=table.number("stop_hz"),
        points=table.integer("points", default=base.points),
        spacing=table.string("spacing", default=base.spacing, choices=("linear", "log")),
        mode=table.string("mode", default=base.mode, choices=("uniform", "adaptive")),
        settle=_rules(table.table("settle", required=False), SettleRules),
        integrate=_rules(table.table("integrate", required=False), IntegrateRules),
        resolution_hz=table.number("resolution_hz", default=base.resolution_hz),
        max_points=table.integer("max_points", default=base.max_points),
        start_resonance_hz=table.number("start_resonance_hz", default=None),
        search_span_hz=table.number(
            "search_span_hz", default=0.0 if recorded else base.search_span_hz
        ),
        search_span_low_hz=table.number("search_span_low_hz", default=None),
    )
    table.done()
    problem = sweep_problem(settings)
    if problem is not None:
        raise table.fail(*problem)
    return settings


def _rules(table: ConfigReader, cls: type) -> Any:
    values = {name: table.number(name, default=default) for name, default in vars(cls()).items()}
    table.done()
    return cls(**values)
