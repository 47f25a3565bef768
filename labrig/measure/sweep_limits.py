"""How far an adaptive sweep's search may go: what the bench allows at the sweep's drive.

A first pass that sees no peak in its window searches beyond the edge its response rises
towards (labrig.measure.sweep). Each edge has its own span, cut before the run by its own
limit:

- **above the window** (`search_span_hz`) the drive's slew and current grow with the
  frequency: the span is cut to the highest frequency the guard, the sample rate (2f well
  below Nyquist) and the amplifier's large-signal bandwidth all allow at the sweep's DC
  and AC;
- **below the window** (`search_span_low_hz`) the limit is the lowest frequency the
  lock-in resolves (`lowest_hz`: two periods in the longest window), and the guard's
  verdict there.

The guard then never refuses a search point mid-run. Both cut spans are what the session
records, so a replay plans alike; and a window whose top is already at a limit (its high
span cut to 0) keeps its search below its bottom.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace

from labrig.bench.instruments import Bench
from labrig.bench.safety import GuardViolation
from labrig.measure.sweep import SweepSettings, lowest_hz

#: Bisection steps for the widest allowed span (100 Hz / 2^30: far below any step).
BISECTIONS = 30


def allowed_at(bench: Bench, settings: SweepSettings, freq_hz: float) -> bool:
    """Whether the bench allows the sweep's drive at `freq_hz`."""
    if freq_hz > bench.sample_rate_Hz / 8 or freq_hz > bench.config.amplifier.spec.bandwidth_hz:
        return False
    try:
        bench.guard.check_setpoint(settings.dc_V, settings.ac_V, freq_hz)
    except GuardViolation:
        return False
    return True


def widest(span: float, allowed: Callable[[float], bool]) -> float:
    """The widest span in [0, `span`] that `allowed` accepts (by bisection: the limits are
    monotonic in the distance from the window's edge; 0 is the window's own, accepted)."""
    if span <= 0 or allowed(span):
        return max(span, 0.0)
    low, high = 0.0, span
    for _ in range(BISECTIONS):
        mid = 0.5 * (low + high)
        low, high = (mid, high) if allowed(mid) else (low, mid)
    return low


def within_search_limits(bench: Bench, settings: SweepSettings) -> SweepSettings:
    """The settings with each edge's span cut by its own limit: `stop_hz + search_span_hz`
    and `start_hz - search_span_low_hz` are allowed (the window itself was checked before).
    The low span, when not given, starts as `search_span_hz`; it is always recorded."""
    if settings.mode != "adaptive":
        return settings
    high = widest(
        settings.search_span_hz, lambda s: allowed_at(bench, settings, settings.stop_hz + s)
    )
    floor = lowest_hz(settings)
    low = widest(
        settings.span_beyond("low"),
        lambda s: (
            settings.start_hz - s >= floor and allowed_at(bench, settings, settings.start_hz - s)
        ),
    )
    return replace(settings, search_span_hz=high, search_span_low_hz=low)
