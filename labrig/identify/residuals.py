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
  shift.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from labrig.identify.datasets import DataSet, SessionData
from labrig.identify.history import FilmAlongHistory
from labrig.identify.parameters import Film
from labrig.models import FullModel

#: Which model each kind of data set is predicted with (reported with the fit).
MODEL_USED = {
    "f_track": "creep model along the voltage history, small-signal + backbone at the "
    "measured amplitude",
    "f_sweep": "creep model at the fit's reference time, small-signal",
    "q": "1/(2 ζ_d)",
    "stretch": "creep model along the voltage history, static equilibrium + vibration's mean",
}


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
    ex = along.expansion(d.time_s, d.phi_rms_V)
    if d.kind == "f_track":
        return ex.backbone_Hz(d.amplitude)
    if d.kind == "f_sweep":
        return ex.small_signal_Hz()
    if d.kind == "stretch":
        rest = along.rest_stretch(d.ref_time_s)
        return film.params.L1_m * (ex.stretch + ex.mean_shift(d.amplitude) - rest)
    raise ValueError(f"unknown data set kind {d.kind!r}")


@dataclass(frozen=True)
class Residuals:
    """Weighted residuals (prediction − data)/σ, concatenated over the data sets."""

    sessions: list[SessionData]

    def __call__(self, film: Film) -> np.ndarray:
        parts = []
        for d, p in zip(datasets(self.sessions), predict(film, self.sessions), strict=True):
            r = (p - d.value) / d.sigma
            parts.append(np.where(np.isfinite(r), r, 1e6))  # a film the model cannot solve
        return np.concatenate(parts) if parts else np.zeros(0)

    @property
    def n_points(self) -> int:
        return sum(len(d) for d in datasets(self.sessions))
