"""How far an adaptive sweep's search may go: what the bench allows at the sweep's drive.

A first pass that sees no peak in its window searches beyond its edge (labrig.measure.sweep,
`search_span_hz`). Above the window the drive's slew and current grow with the frequency,
so the span is cut before the run to the highest frequency the guard, the sample rate
(2f well below Nyquist) and the amplifier's large-signal bandwidth all allow at the
sweep's DC and AC: the guard then never refuses a search point mid-run, and the cut span
is what the session records, so a replay plans alike.
"""

from __future__ import annotations

from dataclasses import replace

from labrig.bench.instruments import Bench
from labrig.bench.safety import GuardViolation
from labrig.measure.sweep import SweepSettings

#: Bisection steps for the highest allowed frequency (100 Hz / 2^30: far below any step).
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


def within_search_limits(bench: Bench, settings: SweepSettings) -> SweepSettings:
    """The settings with `search_span_hz` cut so that `stop_hz + span` is allowed (the
    window itself was checked before: `stop_hz` is allowed)."""
    span = settings.search_span_hz
    if settings.mode != "adaptive" or span <= 0:
        return settings
    if allowed_at(bench, settings, settings.stop_hz + span):
        return settings
    low, high = 0.0, span
    for _ in range(BISECTIONS):
        mid = 0.5 * (low + high)
        ok = allowed_at(bench, settings, settings.stop_hz + mid)
        low, high = (mid, high) if ok else (low, mid)
    return replace(settings, search_span_hz=low)
