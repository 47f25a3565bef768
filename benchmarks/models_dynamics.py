"""Harmonic balance against the ODE sweep (the whole comparison: benchmarks/model_compare.py).

Both methods must reach the resonance within 0.05 Hz of the reference (the full model's
sweep at tight tolerance) on 2150 V DC, 150 V AC, ζ_d = 0.02; the figure is the ratio of
their times measured in the same run (target: harmonic balance at least 100× faster).
"""

from __future__ import annotations

from labrig.benchmarking import BenchResult, per_call_seconds, wall_seconds
from labrig.models import FullModel, load_actuator
from labrig.models.cubic import CubicModel
from labrig.models.frequency_sweep import REFERENCE_SETTINGS, SweepSettings, find_resonance
from labrig.models.harmonic_balance import find_peak
from labrig.models.protocol import ModelWrapper

_PARAMS = load_actuator()
_FULL = FullModel(_PARAMS)
_DC_V, _AC_V, _DAMPING = 2150.0, 150.0, 0.02
_WITHIN_HZ = 0.05


def bench_hb_against_ode_sweep() -> list[BenchResult]:
    ref_s, ref = wall_seconds(lambda: find_resonance(_FULL, _DC_V, _AC_V, _DAMPING,
                                                     REFERENCE_SETTINGS))
    ode_s, ode = wall_seconds(lambda: find_resonance(_FULL, _DC_V, _AC_V, _DAMPING,
                                                     SweepSettings()))
    hb = find_peak(_FULL, _DC_V, _AC_V, _DAMPING)
    hb_s = per_call_seconds(lambda: find_peak(_FULL, _DC_V, _AC_V, _DAMPING), repeat=5)
    ode_err = abs(ode.freq_hz - ref.freq_hz)  # type: ignore[attr-defined]
    hb_err = abs(hb.freq_hz - ref.freq_hz)  # type: ignore[attr-defined]
    case = f"{_DC_V:g} V + {_AC_V:g} V, ζ_d {_DAMPING:g}"
    return [
        BenchResult(f"reference sweep (tight), {case}", ref_s, "s"),
        BenchResult(f"ODE sweep, |error| {ode_err:.4f} Hz", ode_s, "s",
                    f"|error| < {_WITHIN_HZ} Hz", ode_err < _WITHIN_HZ),
        BenchResult(f"harmonic balance, |error| {hb_err:.4f} Hz", hb_s * 1e3, "ms",
                    f"|error| < {_WITHIN_HZ} Hz", hb_err < _WITHIN_HZ),
        BenchResult("ODE sweep time / harmonic balance time", ode_s / hb_s, "x", ">= 100",
                    ode_s / hb_s >= 100 and ode_err < _WITHIN_HZ and hb_err < _WITHIN_HZ),
    ]


class NumpySeparateTerms(ModelWrapper):
    """The full model seen through delegation: its class does not define the compiled
    right-hand side, so time integration calls numpy's `accel` and `dashpot_rate`, as it
    did when issue 14 was filed."""


def bench_equation_of_motion_compiled() -> list[BenchResult]:
    """The stability map's reference sweep at one cell (2500 V + 400 V AC) with the compiled
    right-hand side and with numpy's terms, alternately, twice each, in one process."""
    from dataclasses import replace

    from labrig.models.comparison import GRID_REFERENCE_SETTINGS

    settings = replace(GRID_REFERENCE_SETTINGS, workers=1)
    dc, ac = 2500.0, 400.0
    variants = (("compiled", _FULL), ("numpy", NumpySeparateTerms(_FULL)))
    find_resonance(_FULL, dc, ac, _DAMPING, replace(settings, freq_tol_hz=1.0))  # compile
    times: dict[str, list[float]] = {name: [] for name, _ in variants}
    freqs: dict[str, float] = {}
    for _ in range(2):
        for name, model in variants:
            t, found = wall_seconds(lambda m=model: find_resonance(m, dc, ac, _DAMPING, settings))
            times[name].append(t)
            freqs[name] = found.freq_hz  # type: ignore[attr-defined]
    best = {name: min(t) for name, t in times.items()}
    diff = abs(freqs["compiled"] - freqs["numpy"])
    return [
        BenchResult(f"grid reference sweep {dc:g} V + {ac:g} V, compiled right-hand side",
                    best["compiled"], "s"),
        BenchResult("the same, numpy accel and dashpot rate", best["numpy"], "s"),
        BenchResult(f"numpy / compiled (best of 2 each; peaks differ by {diff:.1e} Hz)",
                    best["numpy"] / best["compiled"], "x", "> 1, same peak to 1e-6 Hz",
                    best["numpy"] > best["compiled"] and diff < 1e-6),
        # The two differ in the last bits (rounding; 1.3e-11 Hz measured): adaptive steps
        # may magnify that, so the bound is far below the sweep's 0.02 Hz, not at rounding.
    ]


class _NumpyCubic(CubicModel):
    """The published cubic without its compiled right-hand side (a wrapper would do, but
    the statics tell a cubic by its class): time integration calls numpy's `accel`."""

    sine_batch_rhs = None  # type: ignore[assignment]


def bench_cubic_equation_of_motion_compiled() -> list[BenchResult]:
    """The cubic's `ode-sweep` (default `SweepSettings`, one process) at two map cells
    with its compiled right-hand side (`models.cubic_compiled`) and through numpy's
    `accel`, alternately, twice each, in one process."""
    from dataclasses import fields, replace

    from labrig.models.cubic import published_cubic

    cubic = published_cubic(_PARAMS)
    numpy_cubic = _NumpyCubic(**{f.name: getattr(cubic, f.name) for f in fields(cubic)})
    settings = replace(SweepSettings(), workers=1)
    out: list[BenchResult] = []
    find_resonance(cubic, 2500.0, 400.0, _DAMPING, replace(settings, freq_tol_hz=1.0))  # compile
    for dc, ac in ((2500.0, 400.0), (5000.0, 800.0)):
        variants = (("compiled", cubic), ("numpy", numpy_cubic))
        times: dict[str, list[float]] = {name: [] for name, _ in variants}
        freqs: dict[str, float] = {}
        for _ in range(2):
            for name, model in variants:
                t, found = wall_seconds(lambda m=model, d=dc, a=ac: find_resonance(
                    m, d, a, _DAMPING, settings))
                times[name].append(t)
                freqs[name] = found.freq_hz  # type: ignore[attr-defined]
        best = {name: min(t) for name, t in times.items()}
        diff = abs(freqs["compiled"] - freqs["numpy"])
        out += [
            BenchResult(f"cubic ode-sweep {dc:g} V + {ac:g} V, compiled right-hand side",
                        best["compiled"], "s"),
            BenchResult(f"cubic ode-sweep {dc:g} V + {ac:g} V, numpy accel", best["numpy"], "s"),
            BenchResult(f"{dc:g} V + {ac:g} V: numpy / compiled (best of 2 each; peaks differ "
                        f"by {diff:.1e} Hz)", best["numpy"] / best["compiled"], "x",
                        "> 1, same peak to 1e-6 Hz",
                        best["numpy"] > best["compiled"] and diff < 1e-6),
        ]
    return out
