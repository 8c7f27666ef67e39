"""Base parameters (FIGAROH's form): what the data determine, each as one independent
parameter plus Σ β·dependent parameters.

From the whitened, scaled target rows J over the estimated parameters E and the held ones
H: pivoted QR of J_E orders E by how well each is determined beyond the ones before it;
the leading pivots whose standard error 1/|R_kk| is at most BASE_SE (scaled: 1 mm,
1 mrad) are the independents, every other parameter (the rest of E, and H) a dependent.
With R = [R₁₁ R₁₂] of [J_ind | J_dep], J·θ = Q₁·R₁₁·(θ_ind + β·θ_dep) + Q₂·R₂₂·θ_dep,
β = R₁₁⁻¹·R₁₂: the data see θ_ind + β·θ_dep through R₁₁ alone, and a fit's residual is
orthogonal to it, so b = θ_ind + β·θ_dep is estimated without bias from the dependents'
values, held or not.

The value written is the listed sum (terms with |β| ≥ BETA_MIN per mm or mrad, the held
parameters at 0); ``sigma`` its data standard error, √(aᵀ·C_data·a); ``bias_bound`` what the
value can be off beyond it: the unlisted terms at the held tolerance (RSS) plus, with a
prior, what the prior moved it (|aᵀ·prior bias|).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .pivoted_qr import pivoted_qr

BASE_SE = 1.0
"""An independent's largest standard error (scaled units, 1 mm or 1 mrad) beyond the
independents before it: what the data determine worse is a dependent."""
BETA_MIN = 0.01
"""Terms with |β| below this (per mm or mrad of the dependent, in mm or mrad of the
independent) are not listed; their effect at the tolerance goes into ``bias_bound``."""
RAD_DEG = 180.0 / np.pi


@dataclass
class BaseParameter:
    """One base parameter, in file units (mm or deg of the independent)."""

    independent: str
    terms: list[tuple[str, float]]
    """(dependent name, β in the independent's unit per the dependent's file unit)."""
    value: float
    sigma: float
    bias_bound: float
    unlisted: int
    """Dependents with |β| < BETA_MIN (not in ``terms``)."""


def pivot_order(R_E: np.ndarray) -> tuple[np.ndarray, int]:
    """Column order of the estimated parameters (pivoted QR of their R) and how many lead
    as independents (|R_kk| ≥ 1/BASE_SE)."""
    R, piv = pivoted_qr(R_E)
    return piv, int(np.sum(np.abs(np.diag(R)) * BASE_SE >= 1.0))


def base_parameters(R: np.ndarray, r: int, names: list[str], is_angle: np.ndarray,
                    deviation: np.ndarray, estimated: np.ndarray, cov_data: np.ndarray,
                    tolerance: np.ndarray, prior_bias: np.ndarray | None = None,
                    ) -> list[BaseParameter]:
    """The base parameters from R of the scaled rows over ``names`` (r independents first,
    then the dependents), their deviations (mm, rad), which are ``estimated`` (bool; held
    ones are 0), the data covariance (mm, rad) and ``prior_bias`` over the estimated
    ones (in ``names`` order), and every parameter's ``tolerance`` (mm, rad)."""
    unit = np.where(is_angle, 1e-3, 1.0)  # one scaled unit, in mm or rad
    file = np.where(is_angle, RAD_DEG, 1.0)  # mm or rad → mm or deg
    beta_s = np.linalg.solve(R[:r, :r], R[:r, r:]) if r else np.zeros((0, len(names)))
    est = np.flatnonzero(estimated)
    out = []
    for i in range(r):
        listed = np.flatnonzero(np.abs(beta_s[i]) >= BETA_MIN) + r
        a = np.zeros(len(names))
        a[i] = 1.0
        a[listed] = beta_s[i, listed - r] * unit[i] / unit[listed]  # internal units
        rest = np.setdiff1d(np.arange(r, len(names)), listed)
        omitted = beta_s[i, rest - r] * unit[i] / unit[rest] * tolerance[rest]
        a_e = a[est]
        bound = float(np.sqrt(np.sum(omitted**2)))
        if prior_bias is not None:
            bound += abs(float(a_e @ prior_bias))
        out.append(BaseParameter(
            names[i], [(names[j], float(a[j] * file[i] / file[j])) for j in listed],
            float(a @ deviation * file[i]), float(np.sqrt(max(a_e @ cov_data @ a_e, 0.0))
                                                  * file[i]),
            bound * float(file[i]), int(rest.size)))
    return out


def of_fit(R_of: Callable[[np.ndarray], np.ndarray], sel: np.ndarray, held: np.ndarray,
           names: list[str], is_angle: np.ndarray, deviation: np.ndarray,
           tolerance: np.ndarray, C_data: np.ndarray, prior_bias: np.ndarray | None,
           ) -> list[BaseParameter]:
    """:func:`base_parameters` of a fit: ``R_of(cols)`` is the R of its whitened target rows
    over the unknowns ``cols``; ``sel`` the estimated unknowns (sorted; parameters, then
    REG.*), ``held`` the held parameters; ``names``, ``is_angle``, ``deviation``,
    ``tolerance`` per parameter; ``C_data`` (mm, rad) and ``prior_bias`` over ``sel``."""
    est = sel[sel < len(is_angle)]
    piv, r = pivot_order(R_of(est))
    order = np.concatenate([est[piv], held])
    where = np.searchsorted(sel, est[piv])  # positions in the covariance
    return base_parameters(
        R_of(order), r, [names[k] for k in order], is_angle[order], deviation[order],
        np.arange(order.size) < est.size, C_data[np.ix_(where, where)], tolerance[order],
        None if prior_bias is None else prior_bias[where])
