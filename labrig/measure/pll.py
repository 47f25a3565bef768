"""The phase-locked loop's arithmetic: phase → natural frequency, the PI loop, Q, Allan.

No I/O here; `labrig.measure.tracking` runs it on blocks.

- `natural_frequency` inverts the single-degree-of-freedom phase: the displacement lags the
  drive by θ = atan2(r/Q, 1 − r²), r = f/f_r, so from the measured phase at the applied f
  and Q, r is the positive root of Q r² + cot θ · r − Q = 0. Exact for a linear SDOF at any
  phase, so one window anywhere on the resonance points at it.
- `PiLoop` is a PI controller in velocity form on the *delay-compensated* error. The drive
  reaches the read side 2–3 blocks after it is written (the write-ahead), far longer than
  the loop's time constant at 1 Hz; but the frequency of every sample is known (we generated
  it), so each window's phase is compared with the frequency that produced it, not with the
  latest command. That is a Smith predictor whose delay model is exact (a sample count):
  the error the loop sees is ε = f̂_r − u, with f̂_r from the window and u the loop's present
  frequency, and the loop behaves as if there were no delay. The integral gain sets the loop
  bandwidth, Ki = 2πB (the loop's noise bandwidth is πB/2); the proportional gain puts the
  PI zero on the resonator's own pole, Kp = Ki·τ_r with τ_r = Q/(πf_r) the envelope time
  constant, as Zurich Instruments' PLL advisor does.
- `transient_weight`: a window that starts right after the drive frequency stepped still
  carries the old phase, decaying with τ_r; averaged over a window of length T the share of
  the old phase is w = (τ_r/T)(1 − e^{−T/τ_r}), and the window's f̂_r is corrected by
  −w·(f_now − f_before) (exact for a linear resonator to first order in the step).
- `QFromDither`: with the drive dithered by ±δ, cot θ = Q(f_r/f − f/f_r) ≈ 2Q(f_r − f)/f_r
  over a short stretch; a regression of cot θ on (1, t, f) over the last windows gives
  −2Q/f_r as the coefficient of f, with its standard error, free of any model.
- `allan_deviation`: overlapping Allan deviation of a frequency record (NIST SP 1065).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

#: Keep θ inside (0, π) by this much: beyond, the SDOF phase carries no frequency.
_THETA_MARGIN = 1e-3


def wrap(angle_rad: float) -> float:
    """An angle in [−π, π)."""
    return (angle_rad + math.pi) % (2.0 * math.pi) - math.pi


def natural_frequency(freq_hz: float, phase_rad: float, q: float) -> float:
    """The natural frequency f_r of an SDOF resonator driven at f whose displacement is at
    `phase_rad` (≤ 0: lag) relative to the drive."""
    return freq_hz / drive_ratio(phase_rad, q)


def drive_ratio(phase_rad: float, q: float) -> float:
    """f/f_r at which an SDOF resonator lags its drive by −`phase_rad` (1 at −π/2)."""
    theta = min(max(-wrap(phase_rad), _THETA_MARGIN), math.pi - _THETA_MARGIN)
    cot = math.cos(theta) / math.sin(theta)
    return (-cot + math.sqrt(cot * cot + 4.0 * q * q)) / (2.0 * q)


def phase_slope_rad_per_Hz(resonance_hz: float, q: float) -> float:
    """|dθ/df| at the natural frequency: 2Q/f_r."""
    return 2.0 * q / resonance_hz


def ring_time_s(resonance_hz: float, q: float) -> float:
    """The resonator's envelope time constant τ_r = Q/(πf_r)."""
    return q / (math.pi * resonance_hz)


def transient_weight(window_s: float, tau_s: float) -> float:
    """Share of the previous frequency's phase in a window that starts at a step."""
    if tau_s <= 0:
        return 0.0
    x = window_s / tau_s
    return (1.0 - math.exp(-x)) / x


@dataclass(frozen=True)
class LoopGains:
    """PI gains for a loop bandwidth B, updated every `update_s`."""

    bandwidth_Hz: float
    update_s: float
    kp: float  # dimensionless (Hz per Hz of error)
    ki_per_s: float

    @classmethod
    def for_bandwidth(cls, bandwidth_Hz: float, update_s: float, tau_s: float) -> LoopGains:
        if not (bandwidth_Hz > 0 and math.isfinite(bandwidth_Hz)):
            raise ValueError(f"loop bandwidth {bandwidth_Hz!r} Hz must be > 0")
        if bandwidth_Hz * update_s > 0.25:
            raise ValueError(
                f"loop bandwidth {bandwidth_Hz:g} Hz is too high for updates every "
                f"{update_s * 1e3:.0f} ms (at most {0.25 / update_s:.2g} Hz)"
            )
        # the discrete integrator's pole at e^{−2πB·T}: the same bandwidth as Ki = 2πB
        gain = 1.0 - math.exp(-2.0 * math.pi * bandwidth_Hz * update_s)
        ki = gain / update_s
        return cls(bandwidth_Hz, update_s, ki * tau_s, ki)

    @property
    def integral_step(self) -> float:
        return self.ki_per_s * self.update_s

    def noise_factor(self) -> float:
        """σ(u)/σ(f̂_r) for white window estimates: the loop's output averages them."""
        g = self.integral_step
        return math.sqrt(g / (2.0 - g))


class PiLoop:
    """u ← u + Kp·(ε − ε_prev) + Ki·T·ε, with ε = f̂_r − u (delay-compensated error)."""

    def __init__(self, gains: LoopGains, start_hz: float) -> None:
        self.gains = gains
        self.freq_hz = float(start_hz)
        self._previous = 0.0

    def update(self, estimate_hz: float) -> float:
        error = estimate_hz - self.freq_hz
        g = self.gains
        self.freq_hz += g.kp * (error - self._previous) + g.integral_step * error
        self._previous = error
        return self.freq_hz

    def retune(self, gains: LoopGains) -> None:
        self.gains = gains

    def reset(self, start_hz: float) -> None:
        self.freq_hz = float(start_hz)
        self._previous = 0.0


@dataclass(frozen=True)
class QEstimate:
    q: float
    stderr: float
    windows: int


class QFromDither:
    """Q from the phase slope under a known frequency dither, over the last `length` windows."""

    def __init__(self, length: int) -> None:
        if length < 8:
            raise ValueError("the Q regression needs at least 8 windows")
        self._rows: deque[tuple[float, float, float]] = deque(maxlen=length)

    def add(self, time_s: float, freq_hz: float, phase_rad: float) -> None:
        theta = -wrap(phase_rad)
        if _THETA_MARGIN < theta < math.pi - _THETA_MARGIN:
            self._rows.append((time_s, freq_hz, math.cos(theta) / math.sin(theta)))

    def clear(self) -> None:
        self._rows.clear()

    def estimate(self) -> QEstimate | None:
        """The regression's Q (None until the window is full or the dither is resolved)."""
        if len(self._rows) < self._rows.maxlen:  # type: ignore[operator]
            return None
        rows = np.array(self._rows)
        t = rows[:, 0] - rows[:, 0].mean()
        f_mean = float(rows[:, 1].mean())
        f = rows[:, 1] - f_mean
        if np.ptp(f) == 0:
            return None
        design = np.column_stack([np.ones_like(t), t, f])
        coef, residual, rank, _ = np.linalg.lstsq(design, rows[:, 2], rcond=None)
        if rank < 3:
            return None
        dof = len(rows) - 3
        sigma2 = float(residual[0]) / dof if residual.size and dof > 0 else 0.0
        cov = sigma2 * np.linalg.inv(design.T @ design)
        slope, slope_err = float(coef[2]), math.sqrt(max(float(cov[2, 2]), 0.0))
        if not slope < 0:
            return None
        return QEstimate(-slope * f_mean / 2.0, slope_err * f_mean / 2.0, len(rows))


def allan_deviation(
    freq_hz: np.ndarray, rate_Hz: float, taus_s: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Overlapping Allan deviation of a frequency record in Hz (a tracked resonance, or its
    error against a truth) at `taus_s`: (taus actually used, deviations in Hz).

    NIST SP 1065 eq. (11) on the record's phase x (its running sum over 1/rate, from 0):
    σ²(mτ0) = Σ (x[i+2m] − 2x[i+m] + x[i])² / (2 (mτ0)² (N − 2m)). Linear in the record, so
    Hz in, Hz out. Each τ is rounded to m samples; repeated m, m < 1, and m leaving fewer
    than two terms are dropped, as allantools' `oadev` does (the tests compare against it:
    allantools itself pulls pytest, sphinx and numpydoc into a bench PC's install).
    """
    freq = np.asarray(freq_hz, dtype=float)
    if freq.ndim != 1 or not np.all(np.isfinite(freq)):
        raise ValueError("allan_deviation needs a one-dimensional record of finite values")
    tau0 = 1.0 / float(rate_Hz)
    # the mean taken out first keeps the running sum's rounding small (as allantools does)
    phase = np.concatenate(([0.0], np.cumsum(freq - freq.mean()) * tau0))
    ms = np.unique(np.round(np.asarray(taus_s, dtype=float) * rate_Hz))
    ms = ms[(ms > 0) & (ms < phase.size)].astype(int)
    used, devs = [], []
    for m in ms:
        if phase.size - 2 * m < 2:
            continue
        terms = phase[2 * m:] - 2.0 * phase[m:-m] + phase[: phase.size - 2 * m]
        devs.append(math.sqrt(float(terms @ terms) / (2.0 * terms.size)) / (m * tau0))
        used.append(m * tau0)
    return np.asarray(used), np.asarray(devs)
