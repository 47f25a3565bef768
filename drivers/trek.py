"""TREK 20/20C and 20/20C-HS high-voltage amplifiers: spec, conversions, waveform feasibility.

The amplifier multiplies its input (the DAQ's AO0) by a fixed 2000 V/V. Into a capacitive
DEA the limit that matters is the output current I = d(C·V)/dt, not the slew rate; the
`check_waveform` feasibility test says what a planned HV waveform would exceed and by how
much, so a sweep plan can be refused before a single sample reaches the amplifier.

Facts tagged [V] in docs/hardware.md §3 (gain, ranges, current limits, slew, large-signal
bandwidth) are the presets below. The monitor scale factors are tagged [R] (not verified
against the manual): they are constructor arguments of `TrekAmplifier`, fed from the bench
configuration; the defaults exist only so that the virtual bench runs and are named
`UNVERIFIED_*` — verify them on the bench before relying on them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: [R] voltage monitor: 1 V per 2 kV of output. Verify on the bench (hardware.md §3).
UNVERIFIED_HV_MONITOR_V_PER_V = 1.0 / 2000.0
#: [R] current monitor: 2 mA per volt (±10 V = ±20 mA). Verify on the bench.
UNVERIFIED_CURRENT_MONITOR_A_PER_V = 2e-3
#: [R] output noise of order 1 V rms at 20 kV ("typical TREK figure"). Verify on the bench.
UNVERIFIED_OUTPUT_NOISE_V_RMS = 1.0

MODELS = ("20/20C", "20/20C-HS")


class TrekRangeError(ValueError):
    """A voltage outside the amplifier's input or output range."""


@dataclass(frozen=True)
class TrekSpec:
    """Datasheet figures of one amplifier model, SI units.

    `current_peak_A` is the most current the output stage gives at any instant;
    `current_peak_duration_s` how long it may do so (None: indefinitely); `current_rms_A`
    the limit on the rms current. For the 20/20C all three are the 20 mA DC/peak limit; the
    -HS gives 60 mA peak for at most 1 ms and 20 mA rms.
    """

    model: str
    gain_V_per_V: float
    input_max_V: float  # input range 0..±this
    output_max_V: float  # output range 0..±this
    current_continuous_A: float
    current_peak_A: float
    current_peak_duration_s: float | None
    current_rms_A: float
    slew_V_per_s: float
    bandwidth_hz: float  # large-signal bandwidth
    bandwidth_note: str  # how the datasheet defines it
    output_noise_V_rms: float = UNVERIFIED_OUTPUT_NOISE_V_RMS  # [R]

    def __post_init__(self) -> None:
        for name in (
            "gain_V_per_V",
            "input_max_V",
            "output_max_V",
            "current_continuous_A",
            "current_peak_A",
            "current_rms_A",
            "slew_V_per_s",
            "bandwidth_hz",
        ):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f"TREK {self.model}: {name} = {value!r} must be > 0")
        if self.current_peak_A < self.current_continuous_A:
            raise ValueError(
                f"TREK {self.model}: peak current {self.current_peak_A} A is below the "
                f"continuous {self.current_continuous_A} A"
            )
        if self.output_noise_V_rms < 0:
            raise ValueError(f"TREK {self.model}: output noise must be >= 0")

    @classmethod
    def preset(cls, model: str, *, output_noise_V_rms: float | None = None) -> TrekSpec:
        """The datasheet values of "20/20C" or "20/20C-HS" (hardware.md §3, all [V]).

        `output_noise_V_rms` is [R]: pass the figure from the bench configuration.
        """
        noise = UNVERIFIED_OUTPUT_NOISE_V_RMS if output_noise_V_rms is None else output_noise_V_rms
        if model == "20/20C":
            return cls(
                model=model,
                gain_V_per_V=2000.0,
                input_max_V=10.0,
                output_max_V=20e3,
                current_continuous_A=20e-3,
                current_peak_A=20e-3,
                current_peak_duration_s=None,
                current_rms_A=20e-3,
                slew_V_per_s=450e6,
                bandwidth_hz=7.5e3,
                bandwidth_note="-3 dB",
                output_noise_V_rms=noise,
            )
        if model == "20/20C-HS":
            return cls(
                model=model,
                gain_V_per_V=2000.0,
                input_max_V=10.0,
                output_max_V=20e3,
                current_continuous_A=20e-3,
                current_peak_A=60e-3,
                current_peak_duration_s=1e-3,
                current_rms_A=20e-3,
                slew_V_per_s=800e6,
                bandwidth_hz=5.2e3,
                bandwidth_note="1 % distortion",
                output_noise_V_rms=noise,
            )
        raise ValueError(f"TREK model {model!r} unknown: choose one of {', '.join(MODELS)}")


@dataclass(frozen=True)
class Feasibility:
    """Verdict of `TrekAmplifier.check_waveform`: ok, the problems, and the figures."""

    ok: bool
    problems: tuple[str, ...]
    peak_hv_V: float
    peak_current_A: float
    rms_current_A: float
    peak_slew_V_per_s: float
    longest_overcurrent_s: float  # longest run above the continuous current limit
    highest_frequency_hz: float  # highest significant spectral line (0 for DC)

    def __str__(self) -> str:
        if self.ok:
            return "feasible"
        return "; ".join(self.problems)


class TrekAmplifier:
    """One amplifier: its spec and the monitor scales of this bench (from configuration).

    `hv_monitor_V_per_V`: monitor volts per output volt; `current_monitor_A_per_V`: output
    amperes per monitor volt. Both are [R]; the defaults are unverified.
    """

    def __init__(
        self,
        spec: TrekSpec,
        hv_monitor_V_per_V: float = UNVERIFIED_HV_MONITOR_V_PER_V,
        current_monitor_A_per_V: float = UNVERIFIED_CURRENT_MONITOR_A_PER_V,
    ) -> None:
        if not (np.isfinite(hv_monitor_V_per_V) and hv_monitor_V_per_V > 0):
            raise ValueError(f"HV monitor scale {hv_monitor_V_per_V!r} V/V must be > 0")
        if not (np.isfinite(current_monitor_A_per_V) and current_monitor_A_per_V > 0):
            raise ValueError(f"current monitor scale {current_monitor_A_per_V!r} A/V must be > 0")
        self.spec = spec
        self.hv_monitor_V_per_V = float(hv_monitor_V_per_V)
        self.current_monitor_A_per_V = float(current_monitor_A_per_V)

    def __repr__(self) -> str:
        return (
            f"TrekAmplifier({self.spec.model!r}, hv_monitor_V_per_V={self.hv_monitor_V_per_V:g}, "
            f"current_monitor_A_per_V={self.current_monitor_A_per_V:g})"
        )

    # -- conversions ------------------------------------------------------------------
    def hv_for_command(self, v_in: float | np.ndarray) -> float | np.ndarray:
        """Output volts for amplifier-input volts (gain × input); refuses inputs out of range."""
        v = np.asarray(v_in, dtype=float)
        worst = float(np.max(np.abs(v), initial=0.0))
        if worst > self.spec.input_max_V * (1 + 1e-12):
            raise TrekRangeError(
                f"TREK {self.spec.model}: input {worst:.4g} V is outside its ±"
                f"{self.spec.input_max_V:g} V range"
            )
        return _like(v_in, v * self.spec.gain_V_per_V)

    def command_for_hv(self, hv_V: float | np.ndarray) -> float | np.ndarray:
        """Amplifier-input volts that give `hv_V`; refuses voltages beyond the output range."""
        hv = np.asarray(hv_V, dtype=float)
        worst = float(np.max(np.abs(hv), initial=0.0))
        if worst > self.spec.output_max_V * (1 + 1e-12):
            raise TrekRangeError(
                f"TREK {self.spec.model}: {worst:.5g} V is beyond its ±"
                f"{self.spec.output_max_V:g} V output range"
            )
        return _like(hv_V, hv / self.spec.gain_V_per_V)

    def hv_from_monitor(self, v: float | np.ndarray) -> float | np.ndarray:
        """Output volts from the voltage-monitor reading."""
        return _like(v, np.asarray(v, dtype=float) / self.hv_monitor_V_per_V)

    def monitor_for_hv(self, hv_V: float | np.ndarray) -> float | np.ndarray:
        """Voltage-monitor volts for an output voltage (the inverse; used by the virtual bench)."""
        return _like(hv_V, np.asarray(hv_V, dtype=float) * self.hv_monitor_V_per_V)

    def current_from_monitor(self, v: float | np.ndarray) -> float | np.ndarray:
        """Output amperes from the current-monitor reading."""
        return _like(v, np.asarray(v, dtype=float) * self.current_monitor_A_per_V)

    def monitor_for_current(self, current_A: float | np.ndarray) -> float | np.ndarray:
        """Current-monitor volts for an output current (the inverse)."""
        return _like(current_A, np.asarray(current_A, dtype=float) / self.current_monitor_A_per_V)

    # -- feasibility ------------------------------------------------------------------
    def check_waveform(
        self,
        hv_V: np.ndarray,
        sample_rate_Hz: float,
        capacitance_F: float | np.ndarray,
        *,
        margin: float = 1.0,
        spectral_threshold: float = 0.01,
    ) -> Feasibility:
        """Can the amplifier produce `hv_V` (sampled at `sample_rate_Hz`) into this load?

        The current is I = d(C·V)/dt with C the total load (DEA plus cable plus the
        amplifier's own output capacitance): a scalar, or one value per sample when the
        capacitance follows the actuator's stretch. Limits are scaled by `margin` (e.g. 0.8
        to keep 20 % in hand). Checks: output range, peak current, time above the
        continuous current (-HS: ≤ 1 ms at a time), rms current, slew rate, and spectral
        content above the large-signal bandwidth (lines above `spectral_threshold` of the
        largest AC line). Each problem is one line with the figure and by how much it is over.
        """
        spec = self.spec
        if not 0 < margin <= 1:
            raise ValueError(f"margin {margin!r} must be in (0, 1]")
        if not sample_rate_Hz > 0:
            raise ValueError(f"sample rate {sample_rate_Hz!r} Hz must be > 0")
        hv = np.asarray(hv_V, dtype=float)
        if hv.ndim != 1 or hv.size < 2:
            raise ValueError(f"HV waveform must be 1-D with >= 2 samples, got shape {hv.shape}")
        if not np.all(np.isfinite(hv)):
            raise ValueError("HV waveform holds NaN or inf")
        cap = np.broadcast_to(np.asarray(capacitance_F, dtype=float), hv.shape)
        if not np.all(cap >= 0):
            raise ValueError("load capacitance must be >= 0 F")
        dt = 1.0 / sample_rate_Hz
        current = np.gradient(cap * hv, dt)
        slew = np.abs(np.gradient(hv, dt))
        peak_hv = float(np.max(np.abs(hv)))
        peak_i = float(np.max(np.abs(current)))
        rms_i = float(np.sqrt(np.mean(current**2)))
        peak_slew = float(np.max(slew))
        longest_over = _longest_run(np.abs(current) > spec.current_continuous_A * margin) * dt
        top_hz, top_amp, ac_amp = _highest_line(hv, sample_rate_Hz, spectral_threshold)

        problems: list[str] = []
        name = f"TREK {spec.model}"

        def over(what: str, value: float, limit: float, unit: str, scale: float, hint: str) -> None:
            problems.append(
                f"{what} {value * scale:.4g} {unit} exceeds the {name} limit "
                f"{limit * scale:.4g} {unit} by {(value - limit) * scale:.3g} {unit} "
                f"({100 * (value / limit - 1):.0f} %): {hint}"
            )

        lower = "lower the amplitude or frequency, or the load capacitance"
        if peak_hv > spec.output_max_V * margin:
            over("peak |HV|", peak_hv, spec.output_max_V * margin, "V", 1.0, "lower the voltage")
        if peak_i > spec.current_peak_A * margin:
            over("peak current", peak_i, spec.current_peak_A * margin, "mA", 1e3, lower)
        allowed_s = spec.current_peak_duration_s
        if allowed_s is not None and longest_over > allowed_s:
            over(
                f"time above {spec.current_continuous_A * margin * 1e3:.3g} mA",
                longest_over,
                allowed_s,
                "ms",
                1e3,
                lower,
            )
        if rms_i > spec.current_rms_A * margin:
            over("rms current", rms_i, spec.current_rms_A * margin, "mA", 1e3, lower)
        if peak_slew > spec.slew_V_per_s * margin:
            over("slew rate", peak_slew, spec.slew_V_per_s * margin, "V/µs", 1e-6, "ramp slower")
        if top_hz > spec.bandwidth_hz:
            problems.append(
                f"spectral line at {top_hz:.4g} Hz ({top_amp:.3g} V, "
                f"{100 * top_amp / ac_amp:.1f} % of the largest) is above the {name} "
                f"large-signal bandwidth {spec.bandwidth_hz:.4g} Hz ({spec.bandwidth_note}) by "
                f"{top_hz - spec.bandwidth_hz:.4g} Hz: smooth the waveform or lower the frequency"
            )
        return Feasibility(
            ok=not problems,
            problems=tuple(problems),
            peak_hv_V=peak_hv,
            peak_current_A=peak_i,
            rms_current_A=rms_i,
            peak_slew_V_per_s=peak_slew,
            longest_overcurrent_s=longest_over,
            highest_frequency_hz=top_hz,
        )


# -- helpers ---------------------------------------------------------------------------
def _like(template: float | np.ndarray, value: np.ndarray) -> float | np.ndarray:
    """Return a float for scalar input, an array otherwise."""
    return float(value) if np.ndim(template) == 0 else value


def _longest_run(mask: np.ndarray) -> int:
    """Length of the longest run of True in a boolean array."""
    if not mask.any():
        return 0
    padded = np.concatenate(([False], mask, [False])).astype(np.int8)
    edges = np.flatnonzero(np.diff(padded))
    return int(np.max(edges[1::2] - edges[0::2]))


def _highest_line(hv: np.ndarray, sample_rate_Hz: float, threshold: float) -> tuple[float, ...]:
    """(frequency, amplitude, largest amplitude) of the highest significant AC line.

    Blackman-Harris-windowed amplitude spectrum of the waveform minus its mean: the window's
    side lobes (-92 dB) keep the leakage of a non-periodic record far below the threshold;
    the price is a frequency resolution of about 4 sample_rate/N.
    """
    ac = hv - hv.mean()
    k = np.arange(hv.size) * (2.0 * np.pi / max(hv.size - 1, 1))
    window = 0.35875 - 0.48829 * np.cos(k) + 0.14128 * np.cos(2 * k) - 0.01168 * np.cos(3 * k)
    spectrum = np.abs(np.fft.rfft(ac * window)) * 2.0 / window.sum()
    freqs = np.fft.rfftfreq(hv.size, 1.0 / sample_rate_Hz)
    largest = float(spectrum.max(initial=0.0))
    if largest <= 1e-9 * max(1.0, float(np.max(np.abs(hv)))):
        return 0.0, 0.0, 0.0
    significant = np.flatnonzero(spectrum >= threshold * largest)
    top = significant[-1]
    return float(freqs[top]), float(spectrum[top]), largest
