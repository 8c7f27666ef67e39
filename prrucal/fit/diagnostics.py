"""What an identification's parameters are worth (README: docs/parameters.md).

All on the whitened, scaled system of the fit (unknowns in 1 mm / 1 mrad, rows of unit
noise), A = [A_d; A_p]: data rows (targets, base references) and prior rows.

- **bias bound** of an estimated parameter j: the held parameters h, each at its
  tolerance t_h, move the estimate by a_jh·t_h, with the alias matrix
  a = (AᵀA)⁻¹·A_dᵀ·A_d,h (the estimate's response to a held column; exact for the
  structurally redundant ones); bound_j = Σ_h |a_jh|·t_h (worst case, each held parameter
  at one tolerance).
- **prior check**: at the MAP estimate x̂ the prior rows cost χ²_p = Σ (x̂_k/σ_k)²; for a
  right prior its expectation is Σ (1 − SE_k²/σ_k²) (SE the posterior standard error).
- **prior bias**: x̂ − x_d = −C_d·P·x̂ (C_d = (A_dᵀA_d)⁻¹, P = A_pᵀA_p), how far the prior
  holds the estimate from the data-only one: the bias a too-tight prior leaves.
"""

from __future__ import annotations

import fnmatch
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from ..errors import PrrucalError

if TYPE_CHECKING:
    from ..measurement.measurements import Measurements

CORRELATION_MIN = 0.9
"""Correlations listed: |ρ| above this."""
BEYOND = 3.0
"""A deviation beyond this many prior σ (tolerances) is named by the prior check."""
CHI2_SIGMAS = 3.0
"""The prior χ² is "far above" its expectation beyond expected + this·√(2·expected)."""


def alias_matrix(cross: np.ndarray, C_s: np.ndarray) -> np.ndarray:
    """(k, h) scaled response of the estimate to the held columns: C_s·A_selᵀ·A_held, from
    ``cross`` = A_selᵀ·A_held (k, h) over the data rows only (R₁₁ᵀ·R₁₂ of their R) and C_s
    the scaled covariance of the full system."""
    return C_s @ cross


def bias_bounds(alias: np.ndarray, scale_sel: np.ndarray, scale_held: np.ndarray,
                tol_held: np.ndarray) -> np.ndarray:
    """(k,) Σ_h |a_jh|·t_h in the estimated parameters' units (mm, rad)."""
    if alias.size == 0:
        return np.zeros(alias.shape[0])
    return scale_sel * (np.abs(alias) @ (tol_held / scale_held))


def correlations(C: np.ndarray, names: Sequence[str], limit: float = CORRELATION_MIN,
                 ) -> list[tuple[str, str, float]]:
    """(a, b, ρ) of the pairs with |ρ| > ``limit``, strongest first (C: covariance)."""
    s = np.sqrt(np.diag(C))
    rho = C / np.outer(s, s)
    i, j = np.triu_indices(len(names), 1)
    keep = np.abs(rho[i, j]) > limit
    order = np.argsort(-np.abs(rho[i, j][keep]))
    return [(names[a], names[b], float(rho[a, b]))
            for a, b in zip(i[keep][order], j[keep][order])]


@dataclass
class PriorCheck:
    """The prior against the data: χ² of the prior rows, its expectation, and the
    parameters the data pull beyond BEYOND tolerances (with their pull, in tolerances)."""

    chi2: float
    expected: float
    beyond_3: list[tuple[str, float]]

    @property
    def too_tight(self) -> bool:
        return bool(self.beyond_3) or self.chi2 > self.expected + CHI2_SIGMAS * np.sqrt(
            2 * max(self.expected, 1.0))

    def warning(self) -> str | None:
        """The one-line warning, or None when the prior fits the data."""
        if not self.too_tight:
            return None
        if self.beyond_3:
            named = ", ".join(f"{n} to {z:.1f}" for n, z in self.beyond_3[:4])
            more = f" (and {len(self.beyond_3) - 4} more)" if len(self.beyond_3) > 4 else ""
            return (f"the data pull {named} tolerances{more}: widen the tolerance or check "
                    "the machine")
        return (f"the prior's χ² is {self.chi2:.1f} against {self.expected:.1f} expected: the "
                "tolerances are too tight for these data; widen them or check the machine")


def prior_check(z: np.ndarray, se_over_sigma: np.ndarray, names: Sequence[str]) -> PriorCheck:
    """From the pulls z_k = x̂_k/σ_k and SE_k/σ_k of the parameters with a prior."""
    big = np.flatnonzero(np.abs(z) > BEYOND)
    big = big[np.argsort(-np.abs(z[big]))]
    return PriorCheck(float(z @ z), float(np.sum(1.0 - se_over_sigma**2)),
                      [(names[k], float(abs(z[k]))) for k in big])


def prior_bias(C_data_s: np.ndarray, prior_weight_s: np.ndarray, x_s: np.ndarray,
               ) -> np.ndarray:
    """(k,) scaled x̂ − x_d = −C_d·P·x̂ (P diagonal: ``prior_weight_s``, 0 where no prior)."""
    return -C_data_s @ (prior_weight_s * x_s)


def matched(patterns: Sequence[str], names: Sequence[str], option: str = "--fix",
            ) -> list[str]:
    """The names matching any glob pattern (fnmatch, case-sensitive); a pattern that
    matches nothing is an error naming it."""
    out: list[str] = []
    for pat in patterns:
        hit = [n for n in names if fnmatch.fnmatchcase(n, pat)]
        if not hit:
            raise PrrucalError(f"{option} '{pat}' matches no parameter (names such as "
                               f"{names[0]}, L2.U.alpha; glob patterns like 'L*.U.*')")
        out += [n for n in hit if n not in out]
    return out


def divergence_cause(residuals: np.ndarray, labels: Sequence[str], base_max: float | None,
                     nominal_rms: float, expected_rms: float) -> str:
    """What to check when the iteration leaves the workspace: the points with the largest
    residuals (labels of each residual norm), the base registration when its residuals are
    large, the units or the robot file when the nominal model misses by far more than
    geometric errors can (``expected_rms``: what errors of the tolerance size give)."""
    order = np.argsort(-residuals)[:5]
    worst = ", ".join(f"{labels[k]} {residuals[k]:.3g} mm" for k in order)
    med = float(np.median(residuals))
    parts = [f"largest residuals {worst} (median {med:.3g} mm)"]
    if base_max is not None and base_max > max(10 * med, 0.5):
        parts.append(f"the base references fit robot.yaml only to {base_max:.3g} mm: check "
                     "their names and positions (the base registration looks wrong)")
    if nominal_rms > 20 * expected_rms:
        parts.append(f"the nominal model misses the points by {nominal_rms:.3g} mm RMS, "
                     f"far more than errors of the tolerances explain (~{expected_rms:.2g} mm): "
                     "check the units (--units) and the robot file")
    elif residuals[order[0]] > 20 * med:
        far = int(np.sum(residuals > 20 * med))
        parts.append(f"{far} point(s) lie more than 20 times the median off: check those "
                     "poses (a wrong nest, a broken beam) or remove them")
    return "; ".join(parts)


def known_combinations(C: np.ndarray, prior_weight: np.ndarray,
                       ) -> tuple[np.ndarray, np.ndarray]:
    """What the data know best of each parameter: row j of (a, σ) is the combination
    w_j = Σ_k a_jk·x_k with a_jj = 1, a_jk = F_jk/F_jj, known to σ_j = 1/√F_jj, where
    F = C⁻¹ − diag(prior_weight) is the data's information (C: the parameters' covariance,
    other unknowns marginalised out; prior_weight: 1/σ_prior², 0 without a prior).
    Var(aᵀx) = aᵀ·F⁻¹·a = 1/F_jj, the smallest of any combination with a_jj = 1."""
    F = np.linalg.inv(C) - np.diag(prior_weight)
    d = np.diag(F)
    return F / d[:, None], 1.0 / np.sqrt(np.maximum(d, 1e-300))


def combination_table(C: np.ndarray, names: Sequence[str], is_angle: np.ndarray,
                      deviation: np.ndarray, prior: tuple[float, float] | None,
                      wanted: Sequence[str], terms: int = 6,
                      ) -> list[tuple[str, list[tuple[float, str]], float, float]]:
    """Per ``wanted`` parameter: (name, its largest other terms (coefficient, name), value,
    1σ) of :func:`known_combinations`, in mm and mrad (coefficients per mm or mrad); C, the
    deviations and ``prior`` (length mm, angle rad) in internal units (mm, rad)."""
    u = np.where(is_angle, 1e-3, 1.0)
    w = np.zeros(len(names)) if prior is None else 1.0 / np.where(is_angle, prior[1],
                                                                   prior[0]) ** 2
    a, sigma = known_combinations(C, w)
    out = []
    for name in wanted:
        j = list(names).index(name)
        c = a[j] * u / u[j]
        order = [k for k in np.argsort(-np.abs(c)) if k != j and abs(c[k]) >= 0.01][:terms]
        out.append((name, [(float(c[k]), names[k]) for k in order],
                    float(a[j] @ deviation / u[j]), float(sigma[j] / u[j])))
    return out


def _pose_rows(meas: Measurements) -> np.ndarray:
    """(N,) equations per pose: 3 per point, 3 per 6-D probe orientation."""
    return 3 * meas.mask.sum(axis=1) + 3 * meas.orientation_mask.sum(axis=1)


def max_rank(meas: Measurements) -> int:
    """Most independent equations the poses can give: ≤ 6 per pose, 3 per point and 3 per
    orientation."""
    return int(np.minimum(6, _pose_rows(meas)).sum())


def needed_poses(n_unknowns: int, meas: Measurements, rank: int) -> str:
    per_pose = min(6, int(_pose_rows(meas).max()))
    have = meas.n_poses
    need = max(int(np.ceil(n_unknowns / per_pose)) - have, int(np.ceil((n_unknowns - rank)
                                                                      / per_pose)), 1)
    return (f"the {have} poses determine only {rank} of {n_unknowns} identifiable parameter "
            f"combinations; add at least {need} more poses spread over the workspace "
            f"(z, α and β all varied; see 'prrucal plan')")


def prior_terms(pb: Any, model: Any, sel: np.ndarray, C_data_s: np.ndarray, C: np.ndarray,
                ) -> dict:
    """``prior_check`` and ``prior_bias`` of a MAP fit of identify's problem ``pb`` at
    ``model`` (both None without a prior)."""
    if pb.prior is None:
        return {"prior_check": None, "prior_bias": None}
    par = sel < pb.idx.size
    k = sel[par]
    sigma = pb.prior.of(pb.is_angle[k])
    x = model.deviation[pb.idx[k]]
    se = np.sqrt(np.diag(C))[par]
    check = prior_check(x / sigma, se / sigma, [pb.names[j] for j in k])
    weight = np.zeros(sel.size)
    weight[par] = (pb.scale[k] / sigma) ** 2
    x_s = np.zeros(sel.size)
    x_s[par] = x / pb.scale[k]
    return {"prior_check": check,
            "prior_bias": prior_bias(C_data_s, weight, x_s) * pb.scale[sel]}
