"""Tracking reports: Fig. 3 from one tracking run, the creep after a step, and the loop's
speed-against-accuracy chart (Allan deviation and ramp lag against the loop bandwidth)."""

from __future__ import annotations

import math
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from labrig.bench.config import BenchConfig
from labrig.bench.instruments import open_bench
from labrig.measure.pll import allan_deviation
from labrig.measure.programme import parse_ramp, steps
from labrig.measure.track_run import TrackOutcome, run_track
from labrig.measure.tracking import TrackSettings
from labrig.output_file import make_folder, save_figure

#: Averaging times of the Allan deviation (s): the issue's 0.1–10 s.
ADEV_TAUS_S = (0.1, 0.2, 0.5, 1.0, 2.0, 5.0, 10.0)


@dataclass(frozen=True)
class SweepMark:
    """A stepped-sweep result to draw beside the tracked curve."""

    dc_V: float
    resonance_Hz: float
    stderr_Hz: float
    stiffness_N_per_m: float
    label: str = "adaptive stepped sweep (fit)"
    #: the same, moved to the tracking run's film state by the model's creep (both ways)
    corrected_Hz: float | None = None


def fig3(
    rows: np.ndarray,
    path: Path,
    title: str,
    sweeps: Sequence[SweepMark] = (),
    truth_Hz: np.ndarray | None = None,
    end_mass_kg: float | None = None,
) -> None:
    """f_r and k_end against Φ_DC from one tracking run: the locked rows, coloured by leg (up
    or down), the model along the same history, the plant's truth (virtual bench) and the
    stepped-sweep points when given."""
    fig = Figure(figsize=(11, 5), layout="constrained")
    ax_f, ax_k = fig.subplots(1, 2)
    locked = rows["locked"]
    dc, f = rows["dc_V"], rows["freq_Hz"]
    turn = int(np.argmax(dc))
    legs = [("up", slice(0, turn + 1), "C3"), ("down", slice(turn, None), "C2")]
    mass = end_mass_kg or float(np.median(rows["stiffness_N_per_m"] / (2 * np.pi * f) ** 2))
    for name, sel, color in legs:
        m = np.zeros(rows.size, dtype=bool)
        m[sel] = True
        m &= locked
        if m.sum() < 2 or (name == "down" and np.ptp(dc[m]) < 1.0):
            continue
        ax_f.plot(dc[m], f[m], "-", color=color, lw=1.2, label=f"tracked ({name})")
        ax_k.plot(dc[m], rows["stiffness_N_per_m"][m], "-", color=color, lw=1.2,
                  label=f"tracked k_end ({name})")
    ax_f.plot(dc[locked], rows["model_freq_Hz"][locked], "C0--", lw=1.0,
              label="model along the same history (creep integrated)")
    ax_k.plot(dc[locked], mass * (2 * np.pi * rows["model_freq_Hz"][locked]) ** 2, "C0--",
              lw=1.0, label="model along the history")
    if truth_Hz is not None:
        ax_f.plot(dc[locked], truth_Hz[locked], "k:", lw=1.0,
                  label="plant's true f_r (virtual bench)")
    for i, s in enumerate(sweeps):
        ax_f.errorbar(s.dc_V, s.resonance_Hz, yerr=s.stderr_Hz, fmt="ko", mfc="none", ms=8,
                      capsize=3, label=f"{s.label}, as measured" if i == 0 else None)
        ax_k.plot(s.dc_V, s.stiffness_N_per_m, "ko", mfc="none", ms=8,
                  label=f"{s.label}, as measured" if i == 0 else None)
        if s.corrected_Hz is not None:
            ax_f.errorbar(s.dc_V, s.corrected_Hz, yerr=s.stderr_Hz, fmt="ks", ms=6, capsize=3,
                          label="the sweep moved to this run's film state by the model's creep"
                          if i == 0 else None)
            k = s.stiffness_N_per_m * (s.corrected_Hz / s.resonance_Hz) ** 2
            ax_k.plot(s.dc_V, k, "ks", ms=6, label="sweep, at this run's film state"
                      if i == 0 else None)
    ax_f.set(xlabel="DC voltage (V)", ylabel="resonance f_r (Hz)", title=title)
    ax_k.set(xlabel="DC voltage (V)", ylabel="stiffness at the free end k_end (N/m)",
             title="Stiffness against DC voltage")
    for ax in (ax_f, ax_k):
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    save_figure(fig, path, dpi=110)


def creep_figure(outcome: TrackOutcome, path: Path, title: str) -> None:
    """f_r(t) after a DC step: tracked, the plant's truth and the model along the history."""
    rows = outcome.rows
    fig = Figure(figsize=(10, 6), layout="constrained")
    ax, ax_e = fig.subplots(2, 1, sharex=True, height_ratios=(3, 1.3))
    t, locked = rows["time_s"], rows["locked"]
    ax.plot(t[locked], rows["freq_Hz"][locked], "C3-", lw=1.2, label="tracked f_r")
    if outcome.truth_Hz is not None:
        ax.plot(t, outcome.truth_Hz, "k:", lw=1.2, label="plant's true f_r (phase resonance)")
        ax_e.plot(t[locked], (rows["freq_Hz"] - outcome.truth_Hz)[locked] * 1e3, "C3-", lw=0.8)
        ax_e.axhspan(-50, 50, color="C2", alpha=0.1, label="±0.05 Hz")
        ax_e.set(ylabel="tracked − true (mHz)")
        ax_e.legend(fontsize=8)
    ax.plot(t, rows["model_freq_Hz"], "C0--", lw=1.0, label="model along the same history")
    ax2 = ax.twinx()
    ax2.plot(t, rows["dc_V"], color="0.6", lw=0.8)
    ax2.set_ylabel("DC voltage (V)", color="0.4")
    ax.set(ylabel="resonance (Hz)", title=title)
    ax_e.set(xlabel="time from the start of /raw (s)")
    ax.legend(fontsize=8, loc="lower right")
    for a in (ax, ax_e):
        a.grid(alpha=0.3)
    save_figure(fig, path, dpi=110)


# -- speed against accuracy -------------------------------------------------------------------
@dataclass(frozen=True)
class Tradeoff:
    """One loop bandwidth, measured on the virtual bench against the plant's truth."""

    bandwidth_Hz: float
    taus_s: tuple[float, ...]
    adev_Hz: tuple[float, ...]  # Allan deviation of (tracked − true) while holding
    lag_s: float  # on a ramp: mean (true − tracked) / mean d(true)/dt
    expected_lag_s: float  # a first-order loop: 1/(2πB)
    error_rms_Hz: float  # over the ramp, lag included
    ramp_rate_Hz_per_s: float

    def adev_at(self, tau_s: float) -> float:
        return float(np.interp(tau_s, self.taus_s, self.adev_Hz))

    def as_dict(self) -> dict[str, Any]:
        return {
            "bandwidth_Hz": self.bandwidth_Hz,
            "adev": [{"tau_s": t, "adev_Hz": a} for t, a in zip(self.taus_s, self.adev_Hz,
                                                                 strict=True)],
            "lag_s": self.lag_s,
            "expected_lag_s": self.expected_lag_s,
            "error_rms_Hz": self.error_rms_Hz,
            "ramp_rate_Hz_per_s": self.ramp_rate_Hz_per_s,
        }


def characterise(
    config: BenchConfig,
    bandwidths_Hz: Sequence[float],
    ac_V: float = 150.0,
    hold_s: float = 60.0,
    ramp: str = "1000:4000@200",
) -> list[Tradeoff]:
    """For each bandwidth: a hold at 2000 V (the Allan deviation of the tracking error, the
    plant's creep removed by its truth) and a fast ramp (the lag)."""
    out = []
    with tempfile.TemporaryDirectory() as tmp:
        for i, bw in enumerate(bandwidths_Hz):
            hold = _run(config, TrackSettings(ac_V=ac_V, programme=steps(
                [2000.0], hold_s, config.limits.dc_ramp_V_per_s), bandwidth_Hz=bw),
                Path(tmp) / f"hold-{i}.h5")
            ramped = _run(config, TrackSettings(ac_V=ac_V, programme=parse_ramp(ramp),
                                                bandwidth_Hz=bw), Path(tmp) / f"ramp-{i}.h5")
            out.append(_tradeoff(bw, hold, ramped))
    return out


def _run(config: BenchConfig, settings: TrackSettings, path: Path) -> TrackOutcome:
    bench = open_bench(config)
    try:
        return run_track(bench, settings, path)
    finally:
        bench.close()


def _locked_after(outcome: TrackOutcome, skip_s: float) -> np.ndarray:
    rows = outcome.rows
    first = rows["time_s"][rows["locked"]][0] if rows["locked"].any() else math.inf
    return rows["locked"] & (rows["time_s"] >= first + skip_s)


def _tradeoff(bw: float, hold: TrackOutcome, ramped: TrackOutcome) -> Tradeoff:
    assert hold.truth_Hz is not None and ramped.truth_Hz is not None
    settle = 5.0 / (2 * math.pi * bw)  # five loop time constants
    sel = _locked_after(hold, settle + 1.0)
    error = (hold.rows["freq_Hz"] - hold.truth_Hz)[sel]
    rate = 1.0 / hold.window_s
    taus = [t for t in ADEV_TAUS_S if t * 3 <= error.size / rate]
    taus_used, adev = allan_deviation(error, rate, np.array(taus))
    sel = _locked_after(ramped, settle + 1.0)
    t = ramped.rows["time_s"]
    truth = ramped.truth_Hz
    slope = np.gradient(truth, t)
    lag_error = (truth - ramped.rows["freq_Hz"])[sel]
    lag = float(np.mean(lag_error) / np.mean(slope[sel]))
    return Tradeoff(
        bw,
        tuple(float(x) for x in taus_used),
        tuple(float(x) for x in adev),
        lag,
        1.0 / (2 * math.pi * bw),
        float(np.sqrt(np.mean(lag_error**2))),
        float(np.mean(slope[sel])),
    )


def write_tradeoff_chart(results: Sequence[Tradeoff], path: Path) -> None:
    """Allan deviation against τ for each bandwidth, and lag and noise against bandwidth."""
    make_folder(path.parent)
    fig = Figure(figsize=(11, 4.6), layout="constrained")
    ax_a, ax_l = fig.subplots(1, 2)
    for i, r in enumerate(results):
        ax_a.loglog(r.taus_s, np.array(r.adev_Hz) * 1e3, "o-", color=f"C{i}", ms=4,
                    label=f"B = {r.bandwidth_Hz:g} Hz")
    ax_a.set(xlabel="averaging time τ (s)", ylabel="Allan deviation of f_r (mHz)",
             title="Frequency noise of the tracked resonance")
    ax_a.grid(alpha=0.3, which="both")
    ax_a.legend(fontsize=8)
    bws = np.array([r.bandwidth_Hz for r in results])
    ax_l.loglog(bws, [r.lag_s for r in results], "C3o-", label="ramp lag (measured)")
    ax_l.loglog(bws, [r.expected_lag_s for r in results], "C3:", label="1/(2πB)")
    ax_l.set(xlabel="loop bandwidth B (Hz)", ylabel="lag on a ramp (s)",
             title="Speed against accuracy")
    ax_n = ax_l.twinx()
    ax_n.loglog(bws, [r.adev_at(0.1) * 1e3 for r in results], "C0s-",
                label="Allan deviation at 0.1 s")
    ax_n.set_ylabel("Allan deviation at 0.1 s (mHz)", color="C0")
    lines = ax_l.get_legend_handles_labels()
    more = ax_n.get_legend_handles_labels()
    ax_l.legend(lines[0] + more[0], lines[1] + more[1], fontsize=8, loc="upper center")
    ax_l.grid(alpha=0.3, which="both")
    save_figure(fig, path, dpi=110)
