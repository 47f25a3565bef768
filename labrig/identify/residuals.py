"""Data against model: each data set's prediction for a film, and the weighted residuals.

The cheapest adequate model per data set (the scene choice of the fit):

- tracked f_r: the creep model along the session's voltage history (ζ(t)), the
  small-signal frequency at the effective voltage √(Φ_DC² + Φ_AC²/2) (the drive's mean
  square softens the film, docs/models.md), plus the backbone shift at the measured
  vibration amplitude (the −90° loop settles on the natural frequency of the vibration it
  drives, which hardens with amplitude: up to 0.08 Hz at 4.5 kV and 100 V AC);
- sweep f_r: the same creep model at the fit's reference time, small-signal (the SDOF fit
  extrapolates to vanishing amplitude); harmonic balance is not needed at these drives;
- Q: what the estimator reads, (1 + its bias)/(2ζ_d) (`Q_READ_BIAS`);
- static stretch: L1·(λ_eq(t) − λ_eq(0 V, at the laser's zero)) plus the vibration's mean
  shift;
- a sweep's response curve and capacitance: the linear response along the history, small
  signal or about the backbone at the measured amplitude, whichever is adequate
  (`labrig.identify.linear_curves`, chosen per set by `labrig.identify.sweep_curves`).

The film's dashpot state at the start of a tracking session is not known exactly (the
film crept before it, at rest or in an earlier session): it is a nuisance of its own
(`DASHPOT_START_SIGMA`, docs/decisions/0050), which enters the model nonlinearly, through
the creep along the history.
"""

from __future__ import annotations

import dataclasses
import itertools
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
    "q": "1/(2 ζ_d) times what the Q estimator reads of it (a sweep's SDOF fit 0.9 % low, "
    "the dither 4.2 %)",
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


#: σ of the film's dashpot state ζ at the start of a tracking session about the recorded
#: one (the relaxed state where none is recorded): a prior wide against what the virtual
#: bench's pre-session seconds leave (≈ 3e-4) and what one hold's creep resolves (≈ 1e-5),
#: so that the data, not the prior, fix it.
DASHPOT_START_SIGMA = 0.01
#: The step in ζ of the finite difference that gives the start state's Jacobian column.
DASHPOT_STEP = 1e-4


#: What each Q estimator reads against the plant's own Q, relative (measured on the virtual
#: bench against its truth, Q = 10, docs/decisions/0050): a sweep's SDOF fit reads 0.81 %
#: low in the identification benchmark's short experiment (seeds 120-149, disjoint from its
#: coverage seeds; seed-to-seed spread 0.07 %) and 1.00 % low in its recovery run (31
#: points at 20 kS/s): 0.9 %, the design's share in the σ floor; the tracker's dither reads
#: 4.2 % low (spread 3.0 %; 0.9 % in the recovery run). The model predicts what the
#: estimator reads, (1 + bias)/(2ζ_d); the spread is the readings' σ floor
#: (`datasets.SWEEP_Q_FLOOR`, `TRACK_Q_FLOOR`). Keyed by the session's kind.
Q_READ_BIAS = {"sweep": -0.009, "tracking": -0.042}


def predict(
    film: Film, sessions: list[SessionData], zeta_shifts: np.ndarray | None = None
) -> list[np.ndarray]:
    """The film's prediction of every data set, in the order `datasets(sessions)` lists;
    `zeta_shifts[i]` moves session i's dashpot start state (0: the recorded or relaxed)."""
    model = FullModel(film.params)
    out = []
    for i, s in enumerate(sessions):
        history = s.history
        if zeta_shifts is not None and zeta_shifts[i] != 0.0:
            z0 = model.zeta_default if history.zeta0 is None else history.zeta0
            history = dataclasses.replace(history, zeta0=z0 + float(zeta_shifts[i]))
        along = FilmAlongHistory(model, history) if any(d.kind != "q" for d in s.datasets) else None
        for d in s.datasets:
            out.append(_predict_one(film, along, d, s.kind))
    return out


def datasets(sessions: list[SessionData]) -> list[DataSet]:
    return [d for s in sessions for d in s.datasets]


def _predict_one(
    film: Film, along: FilmAlongHistory | None, d: DataSet, session_kind: str = ""
) -> np.ndarray:
    if d.kind == "q":
        bias = Q_READ_BIAS.get(session_kind, 0.0)
        return np.full(len(d), (1.0 + bias) / (2.0 * film.damping_ratio))
    assert along is not None
    if d.kind == "curve":
        return predict_curve(film, along, d)
    if d.kind == "capacitance":
        return predict_capacitance(film, along, d)
    if d.kind == "f_track":  # the loop's output: the film as it was `lag_s` before
        return along.expansion(d.time_s - d.lag_s, d.phi_rms_V).backbone_Hz(d.amplitude)
    ex = along.expansion(d.time_s, d.phi_rms_V)
    if d.kind in ("f_sweep", "f_published"):
        return ex.small_signal_Hz()
    if d.kind == "stretch":
        rest = along.rest_stretch(d.ref_time_s)
        return film.params.L1_m * (ex.stretch + ex.mean_shift(d.amplitude) - rest)
    raise ValueError(f"unknown data set kind {d.kind!r}")


@dataclass(frozen=True)
class Nuisance:
    """One correlated error, β with a unit Gaussian prior: a data set's points `mask`
    offset by β·sigma (or scaled by 1 + β·sigma); or, with `session` ≥ 0, that session's
    dashpot start state moved by β·sigma (nonlinear: through the creep model); or, with
    `columns` (data set → its points' change per unit β), a fixed linear column (the
    start state linearised, as the posterior uses it)."""

    dataset: int
    mask: np.ndarray
    sigma: float
    relative: bool
    name: str
    #: a fixed per-point shape: the points move by β·sigma·shape (`datasets.Common`)
    shape: np.ndarray | None = None
    session: int = -1
    columns: dict[int, np.ndarray] | None = None


def nuisances(sets: list[DataSet], sessions: list[SessionData] | None = None) -> list[Nuisance]:
    """The common errors of `sets` and, for every tracking session of `sessions` that holds
    a set of many points, its dashpot start state."""
    out = []
    for j, d in enumerate(sets):
        if d.systematic > 0:
            what = "scale" if d.relative else "offset"
            out.append(
                Nuisance(j, np.ones(len(d), bool), d.systematic, d.relative, f"{what} of {d.name}")
            )
        if d.level_systematic > 0:
            for level in np.unique(d.levels):
                out.append(
                    Nuisance(
                        j,
                        d.levels == level,
                        d.level_systematic,
                        False,
                        f"offset of {d.name} at {level * 100} V",
                    )
                )
        for c in d.commons:
            out.append(
                Nuisance(
                    j,
                    np.ones(len(d), bool),
                    c.sigma,
                    False,
                    f"{c.name} of {d.name}",
                    np.asarray(c.shape, float),
                )
            )
    for i, s in enumerate(sessions or []):
        if s.kind == "tracking" and any(d.noise_scale and len(d) > 1 for d in s.datasets):
            out.append(
                Nuisance(
                    -1,
                    np.zeros(0, bool),
                    DASHPOT_START_SIGMA,
                    False,
                    f"dashpot start state of {s.path.name}",
                    session=i,
                )
            )
    return out


class Residuals:
    """Weighted residuals over the data sets, then one prior residual β per correlated error
    (`Nuisance`): the sets' common errors, marginalised by the fit.

    A data set's residuals are r = (prediction − data)/(s·σ), whitened for its error
    model (docs/decisions/0045 and 0050). A set with `noise_scale` has, besides the white
    part s·σ (its stated σ times its noise scale s), a **correlated part** within each hold
    (the bins of one voltage level in a row): an error of amplitude `amps` (the data's
    unit) correlated ρ^|k| between bins k apart (`rhos`), independent between holds. That
    is what the model's error within a hold looks like (on the virtual bench the tracked
    f_r departs from the model in steps a few bins long, by up to 30 mHz where its stated
    σ is 2 mHz): a white error scaled up cannot describe it, and an AR(1) of the scaled
    white error made every point's σ as large as the steps. A hold's covariance is thus
    C = s²·diag(σ²) + a²·R(ρ); the whitening is by its Cholesky factor, so the whitened
    residuals are independent with unit variance when the model holds. Until the fit sets
    them, s = 1 and a = 0 (white, as stated)."""

    def __init__(
        self,
        sessions: list[SessionData],
        scales: np.ndarray | None = None,
        rhos: np.ndarray | None = None,
        amps: np.ndarray | None = None,
    ) -> None:
        self.sessions = sessions
        self.sets = datasets(sessions)
        self.nuisance = nuisances(self.sets, sessions)
        first = np.cumsum([0] + [len(s.datasets) for s in sessions])
        #: each session's data set indices (the sets a start state moves)
        self.session_sets = [range(int(a), int(b)) for a, b in itertools.pairwise(first)]
        self.scales = np.ones(len(self.sets)) if scales is None else np.asarray(scales, float)
        self.rhos = np.zeros(len(self.sets)) if rhos is None else np.asarray(rhos, float)
        self.amps = np.zeros(len(self.sets)) if amps is None else np.asarray(amps, float)
        self._holds = [_holds(d) for d in self.sets]
        #: each set's hold factors and their inverses, by (a/s, ρ), what they depend on
        self._factors: dict[
            int, dict[tuple[float, float], tuple[list[np.ndarray], list[np.ndarray]]]
        ] = {}
        self._last: tuple[Film, tuple[float, ...], list[np.ndarray]] | None = None
        #: the start states' shifts the predictions are made at besides the nuisances' (set
        #: by `linearise_start_states`), and each nuisance's prior mean in units of its σ
        #: (its prior residual is β + offset; 0 but for a linearised start state)
        self.fixed_shifts = np.zeros(len(sessions))
        self.prior_offsets = np.zeros(self.n_nuisance)

    def hold_factors(self, j: int) -> list[np.ndarray]:
        """Each hold's Cholesky factor of C/(s²) in units of the stated σ: I + a²/s² ·
        R(ρ)/(σ_i σ_k)."""
        return self._hold_factors(j)[0]

    def _hold_factors(self, j: int) -> tuple[list[np.ndarray], list[np.ndarray]]:
        """The hold factors and their inverses, kept by (a/s, ρ), all they depend on: the
        posterior scales a set's whole noise, s and a alike, so a/s stays (to the last
        bit, mostly) while s moves, and the factors are made once, not at every draw."""
        ratio, rho = float(self.amps[j]) / float(self.scales[j]), float(self.rhos[j])
        kept = self._factors.setdefault(j, {})
        made = kept.get((ratio, rho))
        if made is not None:
            return made
        sigma = self.sets[j].sigma
        out = []
        for idx, lag in self._holds[j]:
            c = ratio**2 * np.power(rho, lag) / np.outer(sigma[idx], sigma[idx])
            c[np.diag_indices_from(c)] += 1.0
            out.append(np.linalg.cholesky(c))
        if len(kept) >= 16:  # a few neighbours of one a/s in the last bit, or a fit's path
            kept.clear()
        made = kept[(ratio, rho)] = (out, [np.linalg.inv(chol) for chol in out])
        return made

    def whiten(self, j: int, r: np.ndarray) -> np.ndarray:
        """Data set `j`'s scaled residuals (or Jacobian columns, along axis 0) whitened."""
        if self.amps[j] == 0.0:
            return r
        _, inverses = self._hold_factors(j)  # (re)made for the present a/s, ρ
        out = np.array(r, dtype=float, copy=True)
        for (idx, _), inverse in zip(self._holds[j], inverses, strict=True):
            out[idx] = inverse @ r[idx]  # L⁻¹ r: small holds, a product beats a solve
        return out

    def log_det(self) -> float:
        """log det of the data's covariance as weighed (Σ 2 ln(s·σ) and each hold's
        correlated part)."""
        total = 0.0
        for j, sigma in enumerate(self.sigmas()):
            total += 2.0 * float(np.sum(np.log(sigma)))
            if self.amps[j] != 0.0:
                for chol in self.hold_factors(j):
                    total += 2.0 * float(np.sum(np.log(np.diag(chol))))
        return total

    def sigmas(self) -> list[np.ndarray]:
        """Each data set's σ as the fit weighs it (its stated σ times its noise scale)."""
        return [d.sigma * s for d, s in zip(self.sets, self.scales, strict=True)]

    def scaled_sets(self) -> tuple[int, ...]:
        """Indices of the data sets that carry a fitted noise scale."""
        return tuple(j for j, d in enumerate(self.sets) if d.noise_scale and len(d) > 1)

    def zeta_shifts(self, betas: np.ndarray | None) -> np.ndarray:
        """Each session's dashpot start state's shift from the start-state nuisances."""
        out = np.zeros(len(self.sessions))
        if betas is None:
            return out
        for beta, nu in zip(betas, self.nuisance, strict=True):
            if nu.session >= 0:
                out[nu.session] = float(beta) * nu.sigma
        return out

    def predict(self, film: Film, betas: np.ndarray | None = None) -> list[np.ndarray]:
        """The film's predictions at the start states `betas` give (the last film's kept: a
        Jacobian asks twice)."""
        shifts = self.zeta_shifts(betas) + self.fixed_shifts
        key = tuple(float(v) for v in shifts)
        if self._last is None or self._last[0] != film or self._last[1] != key:
            self._last = (film, key, predict(film, self.sessions, shifts))
        return self._last[2]

    def linearise_start_states(self, film: Film, betas: np.ndarray | None) -> None:
        """Replace each start-state nuisance by a fixed linear column about its value in
        `betas` (the least squares'): the predictions are made at that start state, the
        nuisance becomes the departure from it (its prior mean moved by as much) with its
        Jacobian column at (`film`, `betas`). The posterior integrates such a nuisance out
        exactly at every draw, without a second model evaluation per draw."""
        b = np.zeros(self.n_nuisance) if betas is None else np.asarray(betas, dtype=float)
        base = self.predict(film, b)
        fixed = self.zeta_shifts(b)
        offsets = self.prior_offsets.copy()
        out = []
        for k, nu in enumerate(self.nuisance):
            if nu.session < 0:
                out.append(nu)
                continue
            step = b.copy()
            step[k] += DASHPOT_STEP / nu.sigma
            moved = self.predict(film, step)
            cols = {
                j: (moved[j] - base[j]) * nu.sigma / DASHPOT_STEP
                for j in self.session_sets[nu.session]
            }
            out.append(dataclasses.replace(nu, session=-1, columns=cols))
            offsets[k] += b[k]
        self.nuisance = out
        self.fixed_shifts = self.fixed_shifts + fixed
        self.prior_offsets = offsets
        self._last = None

    def __call__(self, film: Film, betas: np.ndarray | None = None) -> np.ndarray:
        b = np.zeros(self.n_nuisance) if betas is None else np.asarray(betas, dtype=float)
        preds = [p.copy() for p in self.predict(film, b)]
        for beta, nu in zip(b, self.nuisance, strict=True):
            if nu.session >= 0:  # in the predictions already
                continue
            if nu.columns is not None:
                for j, col in nu.columns.items():
                    preds[j] += beta * col
                continue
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
        parts.append(b + self.prior_offsets)
        return np.concatenate(parts)

    @property
    def n_points(self) -> int:
        return sum(len(d) for d in self.sets)

    @property
    def n_nuisance(self) -> int:
        return len(self.nuisance)

    def nuisance_names(self) -> tuple[str, ...]:
        return tuple(nu.name for nu in self.nuisance)

    def nuisance_jacobian(self, film: Film, betas: np.ndarray | None = None) -> np.ndarray:
        """∂residuals/∂β at `betas` (exact for an offset, which enters linearly, and a scale,
        times the prediction; a start state's by a forward difference of `DASHPOT_STEP`)."""
        starts = np.cumsum([0] + [len(d) for d in self.sets])
        b = np.zeros(self.n_nuisance) if betas is None else np.asarray(betas, dtype=float)
        dynamic = any(n.session >= 0 for n in self.nuisance)
        preds = (
            self.predict(film, b) if (dynamic or any(n.relative for n in self.nuisance)) else None
        )
        jac = np.zeros((self.n_points + self.n_nuisance, self.n_nuisance))
        sigmas = self.sigmas()
        for k, nu in enumerate(self.nuisance):
            if nu.session >= 0 or nu.columns is not None:
                if nu.columns is not None:
                    cols = nu.columns
                else:
                    assert preds is not None
                    base = [p.copy() for p in preds]
                    step = b.copy()
                    step[k] += DASHPOT_STEP / nu.sigma
                    moved = self.predict(film, step)
                    cols = {
                        j: (moved[j] - base[j]) * nu.sigma / DASHPOT_STEP
                        for j in self.session_sets[nu.session]
                    }
                    preds = base
                for j, col in cols.items():
                    jac[starts[j] : starts[j + 1], k] = self.whiten(j, col / sigmas[j])
                jac[self.n_points + k, k] = 1.0
                continue
            scale = preds[nu.dataset] if (nu.relative and preds is not None) else 1.0
            if nu.shape is not None:
                scale = nu.shape
            col = np.where(nu.mask, nu.sigma * scale / sigmas[nu.dataset], 0.0)
            jac[starts[nu.dataset] : starts[nu.dataset + 1], k] = self.whiten(nu.dataset, col)
            jac[self.n_points + k, k] = 1.0
        return jac


def _holds(d: DataSet) -> list[tuple[np.ndarray, np.ndarray]]:
    """The holds of a data set: (indices, lags) of each run of points of one voltage level
    in time order, with the lags |k − l| in bins (the set's median spacing) between them."""
    if len(d) < 2:
        return [(np.arange(len(d)), np.zeros((len(d), len(d))))]
    levels = d.levels
    same = (levels[1:] == levels[:-1]) & (np.diff(d.time_s) > 0)
    cuts = np.flatnonzero(~same) + 1
    spacing = float(np.median(np.diff(d.time_s)[same])) if same.any() else 1.0
    out = []
    for idx in np.split(np.arange(len(d)), cuts):
        t = d.time_s[idx]
        out.append((idx, np.round(np.abs(t[:, None] - t[None, :]) / spacing)))
    return out
