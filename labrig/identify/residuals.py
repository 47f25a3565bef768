"""Data against model: each data set's prediction for a film, and the weighted residuals.

The cheapest adequate model per data set (the scene choice of the fit):

- tracked f_r: the creep model along the session's voltage history (ζ(t)), the
  small-signal frequency at the effective voltage √(Φ_DC² + Φ_AC²/2) (the drive's mean
  square softens the film, docs/models.md), plus the backbone shift at the measured
  vibration amplitude (the −90° loop settles on the natural frequency of the vibration it
  drives, which hardens with amplitude: up to 0.08 Hz at 4.5 kV and 100 V AC);
- sweep f_r: the same creep model at the fit's reference time, small-signal (the SDOF fit
  extrapolates to vanishing amplitude); harmonic balance is not needed at these drives;
- Q: 1/(2ζ_d);
- static stretch: L1·(λ_eq(t) − λ_eq(0 V, at the laser's zero)) plus the vibration's mean
  shift;
- a sweep's response curve and capacitance: the linear response along the history, small
  signal or about the backbone at the measured amplitude, whichever is adequate
  (`labrig.identify.linear_curves`, chosen per set by `labrig.identify.sweep_curves`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from labrig.identify.datasets import DataSet, SessionData
from labrig.identify.history import FilmAlongHistory
from labrig.identify.linear_curves import predict_capacitance, predict_curve
from labrig.identify.parameters import Film
from labrig.models import FullModel

#: Which model each kind of data set is predicted with (reported with the fit).
MODEL_USED = {
    "f_track": "creep model along the voltage history, small-signal + backbone at the "
    "measured amplitude",
    "f_sweep": "creep model at the fit's reference time, small-signal",
    "q": "1/(2 ζ_d)",
    "stretch": "creep model along the voltage history, static equilibrium + vibration's mean",
    "f_published": "small-signal at the fresh film (ζ = λ1p)",
    "curve": "linear response along the voltage history (the set says which)",
    "capacitance": "C(λ) + Φ_DC·C′(λ)·h(ω), the linear response along the voltage history",
}


def models_used(sets: list[DataSet]) -> dict[str, str]:
    """The model of each kind of data set, by kind (a set naming its own model: by name)."""
    out: dict[str, str] = {}
    for d in sorted(sets, key=lambda d: d.kind):
        if d.model:
            out[d.name] = d.model
        else:
            out.setdefault(d.kind, MODEL_USED[d.kind])
    return out


def predict(film: Film, sessions: list[SessionData]) -> list[np.ndarray]:
    """The film's prediction of every data set, in the order `datasets(sessions)` lists."""
    model = FullModel(film.params)
    out = []
    for s in sessions:
        along = FilmAlongHistory(model, s.history) if any(
            d.kind != "q" for d in s.datasets
        ) else None
        for d in s.datasets:
            out.append(_predict_one(film, along, d))
    return out


def datasets(sessions: list[SessionData]) -> list[DataSet]:
    return [d for s in sessions for d in s.datasets]


def _predict_one(film: Film, along: FilmAlongHistory | None, d: DataSet) -> np.ndarray:
    if d.kind == "q":
        return np.full(len(d), 1.0 / (2.0 * film.damping_ratio))
    assert along is not None
    if d.kind == "curve":
        return predict_curve(film, along, d)
    if d.kind == "capacitance":
        return predict_capacitance(film, along, d)
    ex = along.expansion(d.time_s, d.phi_rms_V)
    if d.kind == "f_track":
        return ex.backbone_Hz(d.amplitude)
    if d.kind in ("f_sweep", "f_published"):
        return ex.small_signal_Hz()
    if d.kind == "stretch":
        rest = along.rest_stretch(d.ref_time_s)
        return film.params.L1_m * (ex.stretch + ex.mean_shift(d.amplitude) - rest)
    raise ValueError(f"unknown data set kind {d.kind!r}")


@dataclass(frozen=True)
class Nuisance:
    """One correlated error: a data set's points `mask` offset by β·sigma (or scaled by
    1 + β·sigma), β with a unit Gaussian prior."""

    dataset: int
    mask: np.ndarray
    sigma: float
    relative: bool
    name: str
    #: a fixed per-point shape: the points move by β·sigma·shape (`datasets.Common`)
    shape: np.ndarray | None = None


def nuisances(sets: list[DataSet]) -> list[Nuisance]:
    out = []
    for j, d in enumerate(sets):
        if d.systematic > 0:
            what = "scale" if d.relative else "offset"
            out.append(Nuisance(j, np.ones(len(d), bool), d.systematic, d.relative,
                                f"{what} of {d.name}"))
        if d.level_systematic > 0:
            for level in np.unique(d.levels):
                out.append(Nuisance(j, d.levels == level, d.level_systematic, False,
                                    f"offset of {d.name} at {level * 100} V"))
        for c in d.commons:
            out.append(Nuisance(j, np.ones(len(d), bool), c.sigma, False,
                                f"{c.name} of {d.name}", np.asarray(c.shape, float)))
    return out


class Residuals:
    """Weighted residuals over the data sets, then one prior residual β per correlated error
    (`Nuisance`): the sets' common errors, marginalised by the fit.

    A data set's residuals are r = (prediction − data)/(s·σ), whitened for the model's
    error within a hold (docs/decisions/0045): `scales` holds each set's noise scale s and
    `rhos` the correlation ρ of adjacent points of one voltage level (an AR(1) error along
    the hold), both 1 and 0 until the fit sets them (only a set with `noise_scale` gets
    them). The whitening is Prais-Winsten's: the first point of a level as it is, each
    next one (r_i − ρ r_{i−1})/√(1 − ρ²), so the whitened residuals are independent with
    unit variance when the error model holds."""

    def __init__(
        self,
        sessions: list[SessionData],
        scales: np.ndarray | None = None,
        rhos: np.ndarray | None = None,
    ) -> None:
        self.sessions = sessions
        self.sets = datasets(sessions)
        self.nuisance = nuisances(self.sets)
        self.scales = np.ones(len(self.sets)) if scales is None else np.asarray(scales, float)
        self.rhos = np.zeros(len(self.sets)) if rhos is None else np.asarray(rhos, float)
        self._follows = [_follows(d) for d in self.sets]
        self._last: tuple[Film, list[np.ndarray]] | None = None

    def whiten(self, j: int, r: np.ndarray) -> np.ndarray:
        """Data set `j`'s scaled residuals (or Jacobian columns, along axis 0) whitened."""
        rho = float(self.rhos[j])
        if rho == 0.0:
            return r
        out = np.array(r, dtype=float, copy=True)
        k = self._follows[j]
        out[k] = (r[k] - rho * r[k - 1]) / math.sqrt(1.0 - rho * rho)
        return out

    def log_det(self) -> float:
        """log det of the data's covariance as weighed (Σ 2 ln(s·σ) and the AR(1) terms)."""
        total = 0.0
        for j, sigma in enumerate(self.sigmas()):
            total += 2.0 * float(np.sum(np.log(sigma)))
            total += self._follows[j].size * math.log(1.0 - float(self.rhos[j]) ** 2)
        return total

    def sigmas(self) -> list[np.ndarray]:
        """Each data set's σ as the fit weighs it (its stated σ times its noise scale)."""
        return [d.sigma * s for d, s in zip(self.sets, self.scales, strict=True)]

    def scaled_sets(self) -> tuple[int, ...]:
        """Indices of the data sets that carry a fitted noise scale."""
        return tuple(j for j, d in enumerate(self.sets) if d.noise_scale and len(d) > 1)

    def predict(self, film: Film) -> list[np.ndarray]:
        """The film's predictions (the last film's kept: a Jacobian asks twice)."""
        if self._last is None or self._last[0] != film:
            self._last = (film, predict(film, self.sessions))
        return self._last[1]

    def __call__(self, film: Film, betas: np.ndarray | None = None) -> np.ndarray:
        b = np.zeros(self.n_nuisance) if betas is None else np.asarray(betas, dtype=float)
        preds = [p.copy() for p in self.predict(film)]
        for beta, nu in zip(b, self.nuisance, strict=True):
            p = preds[nu.dataset]
            if nu.relative:
                p[nu.mask] *= 1 + beta * nu.sigma
            elif nu.shape is not None:
                p[nu.mask] += beta * nu.sigma * nu.shape[nu.mask]
            else:
                p[nu.mask] += beta * nu.sigma
        parts = []
        for j, (d, p, sigma) in enumerate(zip(self.sets, preds, self.sigmas(), strict=True)):
            r = self.whiten(j, (p - d.value) / sigma)
            parts.append(np.where(np.isfinite(r), r, 1e6))  # a film the model cannot solve
        parts.append(b)
        return np.concatenate(parts)

    @property
    def n_points(self) -> int:
        return sum(len(d) for d in self.sets)

    @property
    def n_nuisance(self) -> int:
        return len(self.nuisance)

    def nuisance_names(self) -> tuple[str, ...]:
        return tuple(nu.name for nu in self.nuisance)

    def nuisance_jacobian(self, film: Film) -> np.ndarray:
        """∂residuals/∂β (exact: an offset enters linearly, a scale times the prediction)."""
        starts = np.cumsum([0] + [len(d) for d in self.sets])
        preds = self.predict(film) if any(n.relative for n in self.nuisance) else None
        jac = np.zeros((self.n_points + self.n_nuisance, self.n_nuisance))
        sigmas = self.sigmas()
        for k, nu in enumerate(self.nuisance):
            scale = preds[nu.dataset] if (nu.relative and preds is not None) else 1.0
            if nu.shape is not None:
                scale = nu.shape
            col = np.where(nu.mask, nu.sigma * scale / sigmas[nu.dataset], 0.0)
            jac[starts[nu.dataset] : starts[nu.dataset + 1], k] = self.whiten(nu.dataset, col)
            jac[self.n_points + k, k] = 1.0
        return jac


def _follows(d: DataSet) -> np.ndarray:
    """Indices of the points that follow a point of the same voltage level (in time)."""
    if len(d) < 2:
        return np.zeros(0, dtype=int)
    levels = d.levels
    same = (levels[1:] == levels[:-1]) & (np.diff(d.time_s) > 0)
    return np.flatnonzero(same) + 1
