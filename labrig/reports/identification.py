"""The film fit's report: residuals per data set and Fig. 3 with the fitted model's band.

- `residuals.png`: each data set's (prediction − data)/σ against time, for the start model
  and for the fitted one as the fit saw it (its fitted common errors applied).
- `fig3.png`: f_r and k_end against Φ_DC: the measured points (tracked bins, sweeps,
  published values), the start and the fitted model at each point's own state (its creep,
  its drive), and the fitted model's 68 % and 95 % prediction band there. With a posterior
  the band is the 16-84 % and 2.5-97.5 % quantiles of the model's prediction over the
  posterior's draws; without, the model's uncertainty propagated from the covariance of
  the identified parameters (a gradient by central differences in x = ln value). The
  parameters not identified are held, and the title says so.
- `pairs.png` (with a posterior): the pair plot (corner) of the sampled parameters, the
  least-squares optimum marked, each panel's 16/50/84 % quantiles in its title.
- `points.csv`: every point with its data set, data, σ (as stated and as the fit weighed
  it, its noise scale applied) and both predictions.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from labrig.identify.datasets import DataSet, SessionData
from labrig.identify.fit import DIFF_STEP, FitResult
from labrig.identify.identifiability import Fisher
from labrig.identify.parameters import Scaling
from labrig.identify.posterior import Posterior
from labrig.identify.residuals import Residuals, datasets, predict

FREQUENCY_KINDS = ("f_track", "f_sweep", "f_published")


def write_report(
    folder: Path,
    result: FitResult,
    sessions: list[SessionData],
    posterior: Posterior | None = None,
) -> list[Path]:
    """Write the report's files into `folder` (created); returns their paths."""
    folder.mkdir(parents=True, exist_ok=True)
    sets = datasets(sessions)
    fitted = predict(result.film, sessions)
    start = predict(result.start, sessions)
    if posterior is not None:
        bands = _posterior_band(posterior, sets)
    else:
        bands = [(p - s, p + s, p - 1.96 * s, p + 1.96 * s)
                 for p, s in zip(fitted, _prediction_sigma(result, sessions), strict=True)]
    out = [folder / "residuals.png", folder / "fig3.png", folder / "points.csv"]
    weighed = Residuals(sessions, result.noise_scales, result.noise_rhos,
                     result.noise_amps)
    seen = weighed(result.film, result.betas)[: weighed.n_points]
    cuts = np.cumsum([len(d) for d in sets])[:-1]
    _residuals_figure(sets, start, np.split(seen, cuts)).savefig(out[0], dpi=120)
    _fig3(result, sets, start, fitted, bands, posterior is not None).savefig(out[1], dpi=120)
    if posterior is not None:
        out.append(folder / "pairs.png")
        pair_plot(posterior).savefig(out[-1], dpi=100)
    with open(out[2], "w", encoding="utf-8") as f:
        f.write("data_set,time_s,dc_V,value,sigma,sigma_weighed,start_model,fitted_model,"
                "band_68_lo,band_68_hi\n")
        for d, sw, s, p, b in zip(sets, weighed.sigmas(), start, fitted, bands, strict=True):
            for i in range(len(d)):
                f.write(f"{d.name},{d.time_s[i]:.6g},{d.dc_V[i]:.6g},{d.value[i]:.10g},"
                        f"{d.sigma[i]:.4g},{sw[i]:.4g},{s[i]:.10g},{p[i]:.10g},"
                        f"{b[0][i]:.10g},{b[1][i]:.10g}\n")
    return out


def _posterior_band(
    posterior: Posterior, sets: list[DataSet]
) -> list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]:
    """(68 % low, high, 95 % low, high) of the prediction at every point, over the draws."""
    q = np.percentile(posterior.predictions, [16.0, 84.0, 2.5, 97.5], axis=0)
    cuts = np.cumsum([len(d) for d in sets])[:-1]
    parts = [np.split(row, cuts) for row in q]
    return [(parts[0][k], parts[1][k], parts[2][k], parts[3][k]) for k in range(len(sets))]


def pair_plot(posterior: Posterior) -> Figure:
    """corner's pair plot of the sampled film parameters (the noise scales left out), the
    least-squares optimum marked in blue."""
    import corner

    names = posterior.parameters()
    idx = [posterior.names.index(n) for n in names]
    fig = Figure(figsize=(2.0 * len(names) + 1, 2.0 * len(names) + 1))
    corner.corner(
        posterior.samples[:, idx], labels=list(names), fig=fig,
        truths=[posterior.least_squares[n] for n in names], truth_color="C0",
        quantiles=[0.16, 0.5, 0.84], show_titles=True, title_fmt=".4g",
        title_kwargs={"fontsize": 8}, label_kwargs={"fontsize": 8},
    )
    verdict = "converged" if posterior.converged else "NOT converged"
    fig.suptitle(
        f"posterior: {posterior.walkers} walkers × {posterior.kept_steps} steps kept, "
        f"acceptance {posterior.acceptance:.2f}, τ ≤ {np.max(posterior.autocorr_steps):.1f} "
        f"steps ({verdict}); blue: least squares", fontsize=9,
    )
    return fig


def _prediction_sigma(result: FitResult, sessions: list[SessionData]) -> list[np.ndarray]:
    """σ of the fitted model's prediction at every point: g·Cov·g over the identified."""
    info: Fisher = result.fisher
    names = tuple(n for n in result.free if info.identified(n))
    base = predict(result.film, sessions)
    if not names:
        return [np.zeros_like(b) for b in base]
    idx = [result.free.index(n) for n in names]
    cov = info.covariance[np.ix_(idx, idx)]
    scaling = Scaling(names, result.film)
    grads = []
    for i in range(len(names)):
        x = np.zeros(len(names))
        x[i] = DIFF_STEP
        up = predict(scaling.film(list(x)), sessions)
        x[i] = -DIFF_STEP
        down = predict(scaling.film(list(x)), sessions)
        grads.append([(u - d) / (2 * DIFF_STEP) for u, d in zip(up, down, strict=True)])
    out = []
    for k in range(len(base)):
        g = np.stack([grads[i][k] for i in range(len(names))])  # (params, points)
        out.append(np.sqrt(np.maximum(np.einsum("ip,ij,jp->p", g, cov, g), 0.0)))
    return out


def _residuals_figure(
    sets: list[DataSet], start: list[np.ndarray], fitted_weighted: list[np.ndarray]
) -> Figure:
    """The start model's (model − data)/σ, and the fitted model's as the fit saw them: with
    each data set's fitted common errors (offsets, the laser's scale) applied."""
    fig = Figure(figsize=(9, 2.2 * max(1, len(sets))), layout="constrained")
    axes = fig.subplots(len(sets), 1, squeeze=False)[:, 0]
    for ax, d, s, r in zip(axes, sets, start, fitted_weighted, strict=True):
        ax.axhline(0.0, color="0.6", lw=0.8)
        ax.plot(d.time_s, (s - d.value) / d.sigma, "C1.", ms=3, label="start model")
        ax.plot(d.time_s, r, "C0o", ms=3, label="fitted model (with its common errors)")
        ax.set_title(d.name, fontsize=9)
        ax.set_ylabel("(model − data)/σ")
        lim = max(3.0, float(np.nanmax(np.abs(r))) * 1.2)
        ax.set_ylim(-lim, lim)
    axes[-1].set_xlabel("time in the session (s)")
    axes[0].legend(fontsize=8, loc="upper right")
    return fig


def _fig3(
    result: FitResult,
    sets: list[DataSet],
    start: list[np.ndarray],
    fitted: list[np.ndarray],
    bands: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]],
    from_posterior: bool = False,
) -> Figure:
    """f_r and k_end against Φ_DC; a tracked level is drawn at the end of its hold (its
    last bin: the film crept the longest), every other point as it is."""
    fig = Figure(figsize=(8, 7), layout="constrained")
    ax_f, ax_k = fig.subplots(2, 1, sharex=True)
    end_mass = result.film.params.end_mass_kg
    first = True
    for d, s, p, b in zip(sets, start, fitted, bands, strict=True):
        if d.kind not in FREQUENCY_KINDS:
            continue
        pick = _hold_ends(d) if d.kind == "f_track" else np.arange(len(d))
        v = d.dc_V[pick]
        for ax, scale in ((ax_f, None), (ax_k, end_mass)):
            def conv(f: np.ndarray, scale: float | None = scale) -> np.ndarray:
                return f if scale is None else scale * (2 * math.pi * f) ** 2

            mid = p[pick]
            for lo, hi, alpha, label in ((b[2], b[3], 0.25, "fitted, 95 % band"),
                                         (b[0], b[1], 0.6, "fitted, 68 % band")):
                ax.vlines(v, conv(lo[pick]), conv(hi[pick]), color="C0", lw=10, alpha=alpha,
                          label=label if first else None)
            ax.plot(v, conv(d.value[pick]), "ko", ms=4, label="measured" if first else None)
            ax.plot(v, conv(s[pick]), "C1x", ms=6, label="start model" if first else None)
            ax.plot(v, conv(mid), "C0_", ms=14, label="fitted model" if first else None)
        first = False
    ax_f.set_ylabel("f_r (Hz)")
    ax_k.set_ylabel("k_end (N/m)")
    ax_k.set_xlabel("Φ_DC (V)")
    held = [n for n in result.free if not result.identified(n)]
    title = "Fig. 3: measured, start and fitted model (tracked levels at the end of each hold)"
    title += ("\nband: the posterior's draws" if from_posterior
              else "\nband: the least squares' covariance")
    if held:
        title += f"\n(not identified, held at the start value: {', '.join(held)})"
    ax_f.set_title(title, fontsize=9)
    ax_f.legend(fontsize=8)
    return fig


def _hold_ends(d: DataSet) -> np.ndarray:
    """Index of the last point of each voltage level."""
    levels = d.levels
    return np.array([int(np.flatnonzero(levels == lv)[-1]) for lv in np.unique(levels)])
