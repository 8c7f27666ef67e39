"""The solver's steps (README: The model): one Gauss–Newton step of the scaled system from the
R of [Φ_s | r] (:func:`~prrucal.fit.identifiability.triangular`), by total or ordinary least
squares, truncated for the robust start, or of minimum norm in the directions the data
barely determine (a fit without a prior); and the covariance of such a fit."""

from __future__ import annotations

import numpy as np

from ..errors import PrrucalError
from . import limits as lim

SOLVERS = ("tls", "ls")
ROBUST_SV = 1e-2
"""Robust start: singular values below this fraction of the largest are truncated."""
TLS_MARGIN = 0.1
"""TLS weighting: the data column is scaled to at most this fraction of σ_min(Φ_s)."""

def solve_step(R: np.ndarray, solver: str) -> np.ndarray:
    """Scaled step δ with Φ_s·δ ≈ r: (generalised) total least squares, or least squares, both
    from the R of [Φ_s | r] (n + 1 columns, :func:`~prrucal.fit.identifiability.triangular`).

    TLS: with v the last right singular vector of [Φ_s | w·r], δ = −v[:n] / (w·v[n]).
    w = 1 is plain TLS; when ‖r‖ exceeds TLS_MARGIN times the smallest
    singular value of Φ_s that problem is ill posed or nearly so, so the data column is
    down-weighted to w = TLS_MARGIN·σ_min / ‖r‖. Either way the iteration stops where
    r ⟂ range(Φ_s): the fixed point is the (weighted) least-squares estimate, not an
    errors-in-variables one. LS: min ‖R[:n, :n]·δ − (Qᵀr)[:n]‖, the same as min ‖Φ_s·δ − r‖.
    [Φ_s | w·r] = Q·R·diag(1, …, 1, w) and ‖r‖ = ‖R[:, n]‖.
    """
    if solver not in SOLVERS:
        raise PrrucalError(f"unknown solver '{solver}' (choose tls or ls)")
    n = R.shape[1] - 1
    if solver == "ls":
        return np.linalg.lstsq(R[:n, :n], R[:n, n], rcond=None)[0]
    norm = float(np.linalg.norm(R[:, n]))
    if norm == 0.0:
        return np.zeros(n)
    s_min = np.linalg.svd(R[:, :n], compute_uv=False)[-1]
    w = min(1.0, TLS_MARGIN * s_min / norm)
    v = np.linalg.svd(R * np.append(np.ones(n), w), full_matrices=False)[2][-1]
    if abs(v[-1]) < 1e-12:
        raise PrrucalError("total least squares has no solution for these data (the residual "
                           "is orthogonal to the data column); use --solver ls")
    return -v[:-1] / (w * v[-1])


def weak_directions(R: np.ndarray) -> np.ndarray:
    """(n, w) orthonormal directions of the scaled unknowns that the system R of [Φ_s | r]
    barely determines: right singular vectors with standard error 1/σ_i > WEAK_SE."""
    n = R.shape[1] - 1
    _, s, Vt = np.linalg.svd(R[:n, :n], full_matrices=False)
    return Vt[s * lim.WEAK_SE < 1.0].T


def min_norm_step(R: np.ndarray, x: np.ndarray, weak: np.ndarray, solver: str,
                   ) -> np.ndarray:
    """The step of a fit without a prior, from the R of [Φ_s | r], the scaled unknowns ``x``
    now and the ``weak`` directions (fixed over the iteration, so that it converges):
    :func:`solve_step` when there are none; else least squares over the other directions,
    and on the weak ones the step that brings x's component to zero (minimum norm)."""
    if weak.shape[1] == 0:
        return solve_step(R, solver)
    n = R.shape[1] - 1
    keep = np.linalg.svd(np.eye(n) - weak @ weak.T)[0][:, :n - weak.shape[1]]
    back = -weak @ (weak.T @ x)
    z = np.linalg.lstsq(R[:n, :n] @ keep, R[:n, n] - R[:n, :n] @ back, rcond=None)[0]
    return keep @ z + back


def capped_inverse(R: np.ndarray) -> np.ndarray:
    """(RᵀR)⁻¹ with each singular direction's variance at most WEAK_SIGMA² (scaled): the
    covariance of a fit without a prior, whose weak directions are held at minimum norm."""
    _, s, Vt = np.linalg.svd(R, full_matrices=False)
    var = np.minimum(1.0 / np.maximum(s, 1e-300) ** 2, lim.WEAK_SIGMA**2)
    return (Vt.T * var) @ Vt


def truncated_lstsq(R: np.ndarray, rel: float) -> np.ndarray:
    """Least squares on the singular directions with σ_i ≥ rel·σ_max (the rest left at 0),
    from the R of [Φ_s | r] (R[:, :n] has Φ_s's SVD directions, R[:, n] = Qᵀr)."""
    n = R.shape[1] - 1
    U, s, Vt = np.linalg.svd(R[:n, :n], full_matrices=False)
    keep = s >= rel * s[0]
    return Vt[keep].T @ ((U[:, keep].T @ R[:n, n]) / s[keep])
