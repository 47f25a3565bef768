"""Campaign figures like the paper's: Fig. 3 (resonance and stiffness against DC voltage)
and Fig. 4 (amplitude against frequency for each DC voltage), model and measured."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from matplotlib.figure import Figure

from labrig.models import FullModel, ModelError, published_cubic, small_signal
from labrig.models.linear_response import displacement_per_volt
from labrig.output_file import save_figure

if TYPE_CHECKING:
    from labrig.bench.config import BenchConfig
    from labrig.campaign_result import CampaignResult

#: The paper's printed numbers, shown for comparison only (model.md §4).
PAPER_NUMERICAL_HZ = {1150.0: 239.2, 2150.0: 237.7, 3150.0: 236.7}
PAPER_MEASURED_HZ = {2150.0: 246.0}


def write_figures(result: CampaignResult, config: BenchConfig) -> None:
    _fig3(result, config)
    _fig4(result, config)


def _model_curve(config: BenchConfig, dcs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    full = FullModel(config.actuator)
    f_full = np.array([small_signal(full, v).frequency_hz for v in dcs])
    try:
        cubic = published_cubic(config.actuator)
        f_cubic = np.array([small_signal(cubic, v).frequency_hz for v in dcs])
    except ModelError:
        f_cubic = np.full(dcs.shape, np.nan)
    return f_full, f_cubic


def _fig3(result: CampaignResult, config: BenchConfig) -> None:
    measured = [o for o in result.outcomes if o.fit is not None and o.result.points]
    top = max([o.result.points[0].dc_V for o in measured] + [3150.0]) * 1.25
    dcs = np.linspace(0.0, top, 60)
    f_full, f_cubic = _model_curve(config, dcs)
    mass = config.actuator.end_mass_kg
    fig = Figure(figsize=(11, 5.4), layout="constrained")
    ax_f, ax_k = fig.subplots(1, 2)
    ax_f.plot(dcs, f_full, "C0-", label="model: small-signal, full (fresh film)")
    ax_f.plot(dcs, f_cubic, "C0--", label="model: small-signal, published cubic")
    ax_k.plot(dcs, mass * (2 * np.pi * f_full) ** 2, "C0-", label="model k_end, full")
    for o in measured:
        dc = o.result.points[0].dc_V
        fit = o.fit
        assert fit is not None
        ax_f.errorbar(
            dc,
            fit.resonance_Hz,
            yerr=fit.resonance_stderr_Hz,
            fmt="C3o",
            ms=7,
            capsize=4,
            label="measured (fit)" if o is measured[0] else None,
        )
        if o.prediction is not None:
            ax_f.plot(
                dc,
                o.prediction.resonance_Hz,
                "C0s",
                mfc="none",
                ms=9,
                label="model after creep, at sweep time" if o is measured[0] else None,
            )
            ax_k.plot(
                dc,
                mass * (2 * np.pi * o.prediction.resonance_Hz) ** 2,
                "C0s",
                mfc="none",
                ms=9,
                label="model after creep, at sweep time" if o is measured[0] else None,
            )
        ax_k.errorbar(
            dc,
            fit.stiffness_N_per_m,
            yerr=fit.stiffness_stderr_N_per_m,
            fmt="C3o",
            ms=7,
            capsize=4,
            label="measured" if o is measured[0] else None,
        )
    ax_f.plot(
        list(PAPER_NUMERICAL_HZ),
        list(PAPER_NUMERICAL_HZ.values()),
        "kx",
        ms=8,
        label="paper: numerical sweep (Fig. 4)",
    )
    ax_f.plot(
        list(PAPER_MEASURED_HZ),
        list(PAPER_MEASURED_HZ.values()),
        "k^",
        ms=8,
        mfc="none",
        label="paper: measured",
    )
    ax_f.set(xlabel="DC voltage (V)", ylabel="resonance (Hz)", title="Resonance against DC voltage")
    ax_k.set(
        xlabel="DC voltage (V)",
        ylabel="stiffness at the free end k_end (N/m)",
        title="Stiffness against DC voltage",
    )
    # the same values in the paper's convention, m·ω² with its m: both are ω² times a mass
    per_end = config.actuator.actuator_mass_kg / mass
    paper = ax_k.secondary_yaxis(
        "right", functions=(lambda k: k * per_end / 1e3, lambda p: p * 1e3 / per_end)
    )
    paper.set_ylabel("m·ω² (kN/m, the paper's convention)")
    for ax in (ax_f, ax_k):
        ax.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=2,
                  frameon=False)
    for ax in (ax_f, ax_k):
        ax.grid(alpha=0.3)
    save_figure(fig, result.folder / "fig3-resonance-stiffness.png", dpi=110)


def _fig4(result: CampaignResult, config: BenchConfig) -> None:
    full = FullModel(config.actuator)
    fig = Figure(figsize=(8, 4.8), layout="constrained")
    ax = fig.subplots()
    for i, o in enumerate(result.outcomes):
        pts = sorted(o.result.points, key=lambda p: p.frequency_Hz)
        if not pts:
            continue
        color = f"C{i}"
        f = np.array([p.frequency_Hz for p in pts])
        a = np.array([p.amplitude_m for p in pts]) * 1e6
        err = np.array([p.stderr_m for p in pts]) * 1e6
        dc, ac = pts[0].dc_V, pts[0].ac_V
        ax.errorbar(
            f,
            a,
            yerr=err,
            fmt="o",
            color=color,
            ms=4,
            capsize=2,
            label=f"measured at {dc:g} V DC, {ac:g} V AC (±1σ)",
        )
        damping = _damping(config, o)
        grid = np.linspace(max(1.0, f.min()), f.max(), 800)
        model = np.abs(displacement_per_volt(full, dc, grid, damping)) * ac * 1e6
        ax.plot(
            grid,
            model,
            "-",
            color=color,
            lw=1.2,
            label=f"model at {dc:g} V DC (small-signal, ζ_d = {damping:.3f})",
        )
    ax.text(
        0.01,
        0.01,
        "error bars: ±1σ of each point (most are smaller than the markers)",
        transform=ax.transAxes,
        fontsize=7,
        color="0.35",
    )
    ax.set(
        xlabel="frequency (Hz)",
        ylabel="displacement amplitude at f (µm)",
        yscale="log",
        title="Frequency response (cf. the paper's Fig. 4)",
    )
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    save_figure(fig, result.folder / "fig4-response.png", dpi=110)


def _damping(config: BenchConfig, outcome: object) -> float:
    """The configured damping of the virtual bench, else the one the fit found."""
    if config.plant is not None and config.plant.damping_ratio > 0:
        return config.plant.damping_ratio
    fit = getattr(outcome, "fit", None)
    return 1.0 / (2.0 * fit.q) if fit is not None else 0.02
