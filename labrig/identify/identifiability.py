"""What the data determine: the Fisher information of a least-squares fit, read honestly.

With J the Jacobian of the weighted residuals in the scaled parameters x = ln(value/start)
at the optimum, the Fisher information is F = JᵀJ and the covariance F⁻¹ (from J's singular
value decomposition, so a direction the data do not see has an infinite σ rather than a
meaningless finite one). A parameter is identified when its marginal σ in x (its relative
σ) is below `IDENTIFIED_MAX_REL`; each eigen-direction of F is a combination of parameters,
a product of powers, determined to 1/√eigenvalue. A parameter that is not identified keeps
its start value and gets no σ.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

#: A parameter is identified when the data fix it to better than this relative σ.
IDENTIFIED_MAX_REL = 0.25
#: Singular values below this fraction of the largest count as zero (an unseen direction).
RCOND = 1e-10
#: Eigenvalues of the information below this fraction of the largest count as zero (the
#: square of RCOND would sit below the eigen-solver's own rounding).
EIGEN_RCOND = 1e-12
#: Components of a combination below this (relative to its largest) are not written.
SHOWN_COMPONENT = 0.1


@dataclass(frozen=True)
class Combination:
    """One eigen-direction of the Fisher information: Π value_i^power_i, relative σ."""

    powers: dict[str, float]
    rel_sigma: float  # inf where the data do not see it

    @property
    def determined(self) -> bool:
        return self.rel_sigma < IDENTIFIED_MAX_REL

    def text(self) -> str:
        terms = " · ".join(
            f"{n}^{p:+.2f}" if abs(p - 1) > 1e-9 else n for n, p in self.powers.items()
        )
        sig = "not seen" if not math.isfinite(self.rel_sigma) else f"±{100 * self.rel_sigma:.2g} %"
        return f"{terms}: {sig}"


@dataclass(frozen=True)
class Fisher:
    """Covariance of the scaled parameters and what it says."""

    names: tuple[str, ...]
    covariance: np.ndarray  # in x = ln(value/start); inf on unseen directions
    combinations: tuple[Combination, ...]  # best determined first

    def rel_sigma(self, name: str) -> float:
        i = self.names.index(name)
        v = self.covariance[i, i]
        return math.sqrt(v) if math.isfinite(v) and v >= 0 else math.inf

    def identified(self, name: str) -> bool:
        return self.rel_sigma(name) < IDENTIFIED_MAX_REL

    def correlations(self) -> dict[str, dict[str, float]]:
        """Correlation between each pair of identified parameters."""
        ids = [n for n in self.names if self.identified(n)]
        out: dict[str, dict[str, float]] = {}
        for a in ids:
            i = self.names.index(a)
            out[a] = {}
            for b in ids:
                j = self.names.index(b)
                c = self.covariance[i, j] / math.sqrt(self.covariance[i, i] * self.covariance[j, j])
                out[a][b] = float(c)
        return out


def fisher(
    names: tuple[str, ...], jacobian: np.ndarray, scale: float = 1.0, nuisance: int = 0
) -> Fisher:
    """The Fisher analysis of a weighted Jacobian (rows: residuals, columns: `names`, then
    `nuisance` more columns: offsets marginalised over, not reported).

    `scale` multiplies the covariance (χ²_red where the residuals show the σ were too small;
    1 where they were right or too large)."""
    _, s, vt = np.linalg.svd(jacobian, full_matrices=False)
    top = float(s[0]) if s.size and s[0] > 0 else 0.0
    inv = np.where(s > RCOND * top, 1.0 / np.where(s > 0, s, 1.0) ** 2, math.inf)
    width = jacobian.shape[1]
    full = np.zeros((width, width))
    with np.errstate(invalid="ignore"):
        for k in range(s.size):
            outer = np.outer(vt[k], vt[k])
            if math.isfinite(inv[k]):
                full += inv[k] * outer
            else:  # an unseen direction: infinite wherever it has a share
                full = np.where(np.abs(outer) > 1e-12, math.inf, full)
    if s.size < width:  # fewer residuals than columns: the rest is unseen too
        full[:] = math.inf
    p = width - nuisance
    cov = full[:p, :p] * scale
    info = jacobian.T @ jacobian
    marginal = info[:p, :p]
    if nuisance:  # the Schur complement: the nuisances (with their priors) marginalised
        marginal = marginal - info[:p, p:] @ np.linalg.solve(info[p:, p:], info[p:, :p])
    return Fisher(names[:p], cov, _combinations(names[:p], marginal / scale))


def _combinations(names: tuple[str, ...], information: np.ndarray) -> tuple[Combination, ...]:
    """Eigen-directions of the (marginal) Fisher information, best determined first, each
    a product of powers normalised to its largest; an eigenvalue ≈ 0 is an unseen one."""
    if not names:
        return ()
    values, vectors = np.linalg.eigh((information + information.T) / 2)
    top = float(np.max(values)) if values.size else 0.0
    out = []
    for k in np.argsort(-values):
        v = vectors[:, k]
        big = float(np.max(np.abs(v)))
        v = v / v[np.argmax(np.abs(v))]
        powers = {names[i]: float(c) for i, c in enumerate(v) if abs(c) >= SHOWN_COMPONENT}
        lam = float(values[k])
        sig = 1.0 / (math.sqrt(lam) * big) if lam > EIGEN_RCOND * top and lam > 0 else math.inf
        out.append(Combination(powers, sig))
    return tuple(out)
