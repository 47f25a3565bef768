"""Cost of the static resonance methods: the live GUI overlay needs one in < 1 ms."""

from __future__ import annotations

from labrig.benchmarking import BenchResult, per_call_seconds, quick
from labrig.models import FullModel, elm, load_actuator, published_cubic, small_signal

_PARAMS = load_actuator()
_FULL = FullModel(_PARAMS)
_CUBIC = published_cubic(_PARAMS)
_LIMIT_S = 1e-3


def _timed(name: str, fn) -> BenchResult:
    seconds = per_call_seconds(fn)
    return BenchResult(name, seconds * 1e3, "ms", "< 1 ms (GUI overlay)", seconds < _LIMIT_S)


@quick
def bench_small_signal() -> list[BenchResult]:
    return [
        _timed("small-signal, full, 2150 V", lambda: small_signal(_FULL, 2150.0)),
        _timed("small-signal, cubic, 2150 V", lambda: small_signal(_CUBIC, 2150.0)),
    ]


@quick
def bench_elm() -> list[BenchResult]:
    return [
        _timed("elm (a = 0.05), full, 2150 V", lambda: elm(_FULL, 2150.0, 0.05)),
        _timed("elm (a = 0.05), cubic, 2150 V", lambda: elm(_CUBIC, 2150.0, 0.05)),
    ]
