"""The numpy pivoted QR against LAPACK's (scipy.linalg.qr with pivoting)."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla

from prrucal.fit.pivoted_qr import pivoted_qr


def _matrix(rng: np.random.Generator, m: int, n: int) -> np.ndarray:
    """Columns of very different sizes, two of them combinations of three others (rank
    n − 2; no two residual norms tie on the way)."""
    A = rng.normal(size=(m, n)) * np.exp(3 * rng.normal(size=n))
    A[:, n // 2] = 0.7 * A[:, 1] - 0.2 * A[:, 3] + 0.4 * A[:, 5]
    A[:, -1] = 0.5 * A[:, 0] + 0.3 * A[:, 2] - 0.6 * A[:, 4]
    return A


@pytest.mark.parametrize("shape", [(400, 72), (67, 67), (12, 30), (2000, 54)])
def test_same_pivots_and_diagonal_as_lapack(shape):
    A = _matrix(np.random.default_rng(sum(shape)), *shape)
    R, piv = pivoted_qr(A)
    _, R_lapack, piv_lapack = sla.qr(A, mode="raw", pivoting=True)
    k = min(shape)
    rank = min(shape[0], shape[1] - 2)  # beyond it the order of the null columns is noise
    np.testing.assert_array_equal(piv[:rank], piv_lapack[:rank])
    assert set(piv[rank:]) == set(piv_lapack[rank:])
    scale = np.abs(R_lapack[0, 0])
    np.testing.assert_allclose(np.abs(np.diag(R)), np.abs(np.diag(R_lapack)[:k]),
                               rtol=0, atol=1e-12 * scale)


def test_factor_reproduces_the_pivoted_normal_matrix():
    A = _matrix(np.random.default_rng(5), 300, 40)
    R, piv = pivoted_qr(A)
    assert R.shape == (40, 40) and np.allclose(R, np.triu(R))
    d = np.abs(np.diag(R))
    assert np.all(d[:-1] >= d[1:] - 1e-9 * d[0])  # non-increasing
    N = A[:, piv].T @ A[:, piv]
    np.testing.assert_allclose(R.T @ R, N, rtol=0, atol=1e-10 * np.abs(N).max())
    assert sorted(piv.tolist()) == list(range(40))
    assert d[-2:].max() < 1e-10 * d[0]  # the two dependent columns come last


def test_exactly_tied_columns_go_to_the_highest_index_whatever_the_rounding():
    """Column 6 is column 1 again (as a parameter that moves the targets as a registration
    term does): the one of higher index is determined, the other held, on every row order
    and under perturbations at the rounding level (LAPACK leaves it to rounding)."""
    rng = np.random.default_rng(5)
    A = rng.normal(size=(60, 7))
    A[:, 1] *= 40.0  # the largest norm: the tie is at the first pivot
    A[:, 6] = A[:, 1]
    for trial in range(20):
        B = A[rng.permutation(60)] * (1.0 + 1e-14 * rng.normal(size=A.shape))
        R, piv = pivoted_qr(B if trial else A)
        assert piv[0] == 6
        assert abs(R[-1, -1]) < 1e-9 * abs(R[0, 0])  # column 1 then has nothing left
        assert piv[-1] == 1
