"""Column-pivoted QR (Businger–Golub) in numpy: which columns a matrix determines, in order.

numpy has no pivoted QR and scipy's costs its import (longer than numpy's) in every command
that checks identifiability; the matrices here have at most a few hundred columns. The rows
are first reduced to R of an unpivoted QR (LAPACK, blocked), which has the same column
norms and the same pivoted factor; then each step moves the remaining column of largest
residual norm to the front and applies one Householder reflection. The residual norms are
recomputed each step (no downdating, so no cancellation), as LAPACK's xGEQP3 does when its
downdated norms lose accuracy.

Ties: columns whose residual norms are equal to within :data:`TIE` (exact dependencies,
such as a parameter that moves the targets as a registration term does) go to the column
of highest original index, not to rounding. prrucal's layouts put the registration terms
last, so of two exactly tied unknowns the nuisance term is determined and the machine
parameter held, the same one on every run.
"""

from __future__ import annotations

import numpy as np

TIE = 1e-9
"""Relative difference of residual norms below which two columns count as tied."""


def pivoted_qr(A: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(R, piv) with A[:, piv] = Q·R, |R_00| ≥ |R_11| ≥ … (ties: the highest column index);
    R is min(m, n) × n, Q not formed."""
    R = np.linalg.qr(np.asarray(A, dtype=float), mode="r") if A.shape[0] > A.shape[1] \
        else np.array(A, dtype=float)
    m, n = R.shape
    piv = np.arange(n)
    for k in range(min(m, n)):
        rest = R[k:, k:]
        norms = np.einsum("ij,ij->j", rest, rest)
        tied = np.flatnonzero(norms >= (1.0 - TIE) * norms.max())
        j = k + int(tied[np.argmax(piv[k + tied])])
        if j != k:
            R[:, [k, j]] = R[:, [j, k]]
            piv[[k, j]] = piv[[j, k]]
        _reflect(R[k:, k:])
    return np.triu(R), piv


def _reflect(B: np.ndarray) -> None:
    """Householder H = I − 2vvᵀ/vᵀv applied in place so that B[1:, 0] = 0 (B[0, 0] = −sign·|b|)."""
    x = B[:, 0]
    norm = float(np.linalg.norm(x))
    if norm == 0.0 or B.shape[0] == 1:
        return
    alpha = -norm if x[0] >= 0 else norm
    v = x.copy()
    v[0] -= alpha
    B -= np.outer(v, (2.0 / float(v @ v)) * (v @ B))
    B[1:, 0] = 0.0
    B[0, 0] = alpha
