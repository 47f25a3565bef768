"""Lock-in analysis of one stepped-sine point: amplitudes at f, 2f and f/2 with uncertainty.

The record is cut to whole periods of f/2 (so that all three components complete whole
cycles) and the components are found jointly by linear least squares on {1, cos, sin} at
f, 2f and f/2 and a linear trend (a creeping level): a digital lock-in whose reference is
the sample clock, exact for any number of samples per period (no leakage between the
three when whole cycles are used, none from a drifting level). The uncertainty comes
from the spread of the same fit over sub-blocks, so it reflects the noise actually
present, not a model of it. A transfer function's uncertainty (`transfer_stderr`) comes
from the spread of the sub-blocks' *ratios*, so the noise of the reference (the HV
monitor) counts as well as the response's.

Phases refer to absolute sample indices (t = index / fs), so the phase of the displacement
relative to the *measured* HV monitor is the ratio of two analyses of the same span.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np

#: Components: (name, multiple of the drive frequency)
COMPONENTS = (("f", 1.0), ("2f", 2.0), ("f/2", 0.5))


class LockinError(ValueError):
    """The record is too short to demodulate at the requested frequency."""


@dataclass(frozen=True)
class Harmonics:
    """Complex amplitudes c such that x(t) ≈ dc + Re(c·e^{iωt}) per component."""

    freq_hz: float
    dc: float
    fundamental: complex
    second: complex
    half: complex
    stderr: float  # standard error of |fundamental|
    stderr_second: float
    stderr_half: float
    n_samples: int
    n_blocks: int
    #: the fundamental's estimate in each sub-block (empty with one block)
    fundamental_parts: tuple[complex, ...] = ()

    @property
    def amplitude(self) -> float:
        return abs(self.fundamental)

    @property
    def phase_rad(self) -> float:
        return math.atan2(self.fundamental.imag, self.fundamental.real)

    @property
    def relative_stderr(self) -> float:
        return self.stderr / self.amplitude if self.amplitude > 0 else math.inf


def whole_cycle_samples(n: int, sample_rate_Hz: float, freq_hz: float) -> int:
    """The largest sample count ≤ n spanning a whole number of periods of f/2."""
    period = 2.0 * sample_rate_Hz / freq_hz  # samples per period of f/2
    cycles = math.floor(n / period)
    return round(cycles * period) if cycles >= 1 else 0


def _design(n: int, start_index: int, sample_rate_Hz: float, freq_hz: float) -> np.ndarray:
    """Columns {1, cos, sin} at f, 2f and f/2 over n samples from `start_index`, and a
    linear trend.

    The trend column matters: a slow drift of the level (the film creeping after a DC
    step, ≈ 10 µm/s on the virtual bench) is not orthogonal to a sine even over whole
    cycles (a ramp r·t projects as 2r/ω onto it), so without it the drift leaks into the
    fundamental: 1 % of the response at 22 Hz and 10 V AC.
    """
    t = (start_index + np.arange(n)) / sample_rate_Hz
    half = np.exp(1j * math.pi * freq_hz * t)  # e^{iωt/2}
    one = half * half
    two = one * one
    trend = (np.arange(n) - 0.5 * (n - 1)) / n
    return np.column_stack(
        [np.ones(n), one.real, one.imag, two.real, two.imag, half.real, half.imag, trend]
    )


def _solve(design: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Least squares by the normal equations: with whole cycles the columns are nearly
    orthogonal, so the 8×8 Gram matrix is well conditioned and this is ~10× cheaper than
    an SVD. Returns complex [dc, c_f, c_2f, c_f/2] per column of x."""
    coef = np.linalg.solve(design.T @ design, design.T @ x)
    # x = a cos + b sin = Re((a − i b) e^{iωt})
    return np.stack(
        [coef[0] + 0j, coef[1] - 1j * coef[2], coef[3] - 1j * coef[4], coef[5] - 1j * coef[6]]
    )


def analyse_many(
    signals: list[np.ndarray],
    sample_rate_Hz: float,
    freq_hz: float,
    start_index: int = 0,
    n_blocks: int = 4,
) -> list[Harmonics]:
    """Demodulate several signals of the same span at f, 2f and f/2 (one shared design)."""
    if not (freq_hz > 0 and sample_rate_Hz > 0):
        raise LockinError(f"frequency {freq_hz!r} Hz and sample rate must be > 0")
    # at 2f = fs/2 exactly the second harmonic is sampled as a·cos φ·(−1)ⁿ: amplitude and
    # phase cannot be told apart (the sampling theorem), so that is refused too
    if freq_hz * 2.0 >= sample_rate_Hz / 2.0:
        raise LockinError(
            f"2f = {2 * freq_hz:g} Hz is at or above the Nyquist frequency "
            f"({sample_rate_Hz / 2:g} Hz)"
        )
    length = min(len(x) for x in signals)
    n = whole_cycle_samples(length, sample_rate_Hz, freq_hz)
    if n == 0:
        raise LockinError(
            f"{length} samples at {sample_rate_Hz:g} S/s hold less than two periods of "
            f"{freq_hz:g} Hz"
        )
    x = np.column_stack([np.asarray(s[:n], dtype=float) for s in signals])
    design = _design(n, start_index, sample_rate_Hz, freq_hz)
    whole = _solve(design, x)  # (4, k)
    period = 2.0 * sample_rate_Hz / freq_hz
    blocks = min(n_blocks, round(n / period))  # n holds a whole number of periods
    if blocks >= 2:
        edges = [round(round(i * (n / blocks) / period) * period) for i in range(blocks + 1)]
        parts = np.array([_solve(design[a:b], x[a:b]) for a, b in itertools.pairwise(edges)])
        spread = np.std(np.abs(parts[:, 1:, :]), axis=0, ddof=1) / math.sqrt(blocks)  # (3, k)
        fundamentals = parts[:, 1, :]  # (blocks, k)
    else:
        spread = np.full((3, x.shape[1]), math.inf)  # one block: no honest estimate
        fundamentals = np.empty((0, x.shape[1]), dtype=complex)
    return [
        Harmonics(
            freq_hz=freq_hz,
            dc=float(whole[0, j].real),
            fundamental=complex(whole[1, j]),
            second=complex(whole[2, j]),
            half=complex(whole[3, j]),
            stderr=float(spread[0, j]),
            stderr_second=float(spread[1, j]),
            stderr_half=float(spread[2, j]),
            n_samples=n,
            n_blocks=max(blocks, 1),
            fundamental_parts=tuple(complex(c) for c in fundamentals[:, j]),
        )
        for j in range(x.shape[1])
    ]


def analyse(
    x: np.ndarray,
    sample_rate_Hz: float,
    freq_hz: float,
    start_index: int = 0,
    n_blocks: int = 4,
) -> Harmonics:
    """Demodulate `x` (samples from absolute index `start_index`) at f, 2f and f/2."""
    return analyse_many([x], sample_rate_Hz, freq_hz, start_index, n_blocks)[0]


def hv_lag_rad(hv: Harmonics, command: Harmonics) -> float:
    """How far the HV monitor's fundamental lags the command's, in (−π, π] (the
    amplifier's delay at f: decision 0005 left it for format 2)."""
    return float(np.angle(command.fundamental / hv.fundamental))


def transfer_stderr(response: Harmonics, drive: Harmonics) -> float:
    """Standard error, per real component, of the transfer function response/drive at f,
    times |drive| (so in the response's units, comparable with `response.stderr`).

    From the spread of the sub-blocks' ratios: it counts the reference's noise (on the
    bench the HV monitor's, ≈ 2e-4 of 150 V AC per point, thirty times the laser's at
    resonance) and any noise the two share (amplifier noise drives the actuator), which
    the response's own spread misses. Infinite without at least two sub-blocks.
    """
    r = np.asarray(response.fundamental_parts)
    d = np.asarray(drive.fundamental_parts)
    if len(r) < 2 or len(r) != len(d) or not np.all(d != 0):
        return math.inf
    ratio = r / d
    per_component = np.sum(np.abs(ratio - ratio.mean()) ** 2) / (2 * (len(ratio) - 1))
    return float(math.sqrt(per_component / len(ratio)) * drive.amplitude)


def transfer(response: Harmonics, drive: Harmonics) -> complex:
    """Response per unit drive at f (e.g. metres per volt of the measured HV)."""
    if drive.amplitude == 0:
        raise LockinError("the drive has no component at f: no transfer function")
    return response.fundamental / drive.fundamental
