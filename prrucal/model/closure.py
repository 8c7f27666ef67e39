"""Batch-last numerics of the loop closure: the same small matrix algebra for many poses.

Arrays here carry the batch (the pose index) on their **last** axis, (…, N): numpy is fast on
long contiguous rows and slow on the short inner axes (3, 4, 6) of batch-first arrays, and
these few-by-few products are all element-wise work. :mod:`prrucal.model.kinematics` keeps
its batch-first interface and calls these inside.
"""

from __future__ import annotations

import contextlib

import numpy as np


def euler_t(angles: np.ndarray) -> np.ndarray:
    """Rx(α)·Ry(β)·Rz(γ) of angles (3, N) → (3, 3, N) (``kinematics.euler_matrix``)."""
    ca, cb, cg = np.cos(angles)
    sa, sb, sg = np.sin(angles)
    return np.array([[cb * cg, -cb * sg, sb],
                     [sa * sb * cg + ca * sg, -sa * sb * sg + ca * cg, -sa * cb],
                     [-ca * sb * cg + sa * sg, ca * sb * sg + sa * cg, ca * cb]])


def twist_map_t(coords: np.ndarray) -> np.ndarray:
    """E (6, 6, N) with δX = E·δcoords for coordinates (6, N) (``coordinate_twist_map``):
    δω = W·δ(α, β, γ) with W's columns x, Rx(α)·y, Rx(α)·Ry(β)·z; δv = δp + p × W·δangles."""
    n = coords.shape[1]
    alpha, beta = coords[3], coords[4]
    W = np.zeros((3, 3, n))
    W[0, 0] = 1.0
    W[1, 1], W[2, 1] = np.cos(alpha), np.sin(alpha)
    W[0, 2] = np.sin(beta)
    W[1, 2] = -np.sin(alpha) * np.cos(beta)
    W[2, 2] = np.cos(alpha) * np.cos(beta)
    p = coords[:3, None]
    E = np.zeros((6, 6, n))
    E[:3, 3:] = W
    E[3, 0] = E[4, 1] = E[5, 2] = 1.0
    E[3, 3:] = p[1] * W[2] - p[2] * W[1]
    E[4, 3:] = p[2] * W[0] - p[0] * W[2]
    E[5, 3:] = p[0] * W[1] - p[1] * W[0]
    return E


def residual_t(F: np.ndarray, R: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Twist (6, N) taking the platform (rotations R (3,3,N), origins p (3,N)) to the limb
    end frames F (3,4,N), to first order (``closure_residual``): ΔR = R_F·Rᵀ, ω = vee of
    its skew part, Δp = p_F − ΔR·p (ΔR·p as R_F·(Rᵀ·p))."""
    R_F = F[:, :3]

    def dR(a: int, b: int) -> np.ndarray:  # (R_F·Rᵀ)[a, b]
        return R_F[a, 0] * R[b, 0] + R_F[a, 1] * R[b, 1] + R_F[a, 2] * R[b, 2]

    u = R[0] * p[0] + R[1] * p[1] + R[2] * p[2]  # Rᵀ·p
    dp = F[:, 3] - (R_F[:, 0] * u[0] + R_F[:, 1] * u[1] + R_F[:, 2] * u[2])
    omega = 0.5 * np.array([dR(2, 1) - dR(1, 2), dR(0, 2) - dR(2, 0), dR(1, 0) - dR(0, 1)])
    return np.concatenate([omega, dp])


def closure_step(E: np.ndarray, res: np.ndarray,
                 bases: list[tuple[np.ndarray, np.ndarray, np.ndarray]]) -> np.ndarray:
    """Newton step (3·nj + npose, N) (the limbs' joints, limb by limb, then the pose) of the
    closure J_i·δq_i − E·δc = −ρ_i (i = 1..3; ρ (3, 6, N) the limbs' residual twists,
    E (6, npose, N) the free pose columns), batch last, by eliminating each limb's joints.

    With J_i = Q_i·R_i and the rows N_i of its left null space (N_i·J_i = 0), ``bases``
    from :func:`orthonormal_t`: N_i·E·δc = N_i·ρ_i for the three limbs is square (npose),
    then δq_i = R_i⁻¹·Q_iᵀ·(E·δc − ρ_i). The solution of the whole 18 × 18 system.
    """
    rows = np.concatenate([b[2] for b in bases])  # (npose, 6, N)
    A = np.einsum("rkn,kcn->nrc", rows, E)
    rhs = np.concatenate([np.einsum("rkn,kn->nr", b[2], r) for b, r in zip(bases, res)], axis=1)
    dc = np.ascontiguousarray(batch_solve(A, rhs).T)
    dX = np.einsum("kcn,cn->kn", E, dc)
    dq = [back_substitute(R, np.einsum("kcn,kn->cn", Q, dX - r))
          for (Q, R, _), r in zip(bases, res)]
    return np.concatenate([*dq, dc])


def back_substitute(R: np.ndarray, y: np.ndarray) -> np.ndarray:
    """x with R·x = y for upper triangular R (k, k, N) and y (k, N), batch last."""
    x = np.empty_like(y)
    for c in range(y.shape[0] - 1, -1, -1):
        x[c] = (y[c] - np.einsum("kn,kn->n", R[c, c + 1:], x[c + 1:])) / R[c, c]
    return x


def orthonormal_t(J: np.ndarray, passes: int = 2) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Q (6, k, N), R (k, k, N) upper with J = Q·R, and the rows N (6 − k, 6, N) of an
    orthonormal basis of the left null space (N·J = 0), for J (6, k, N) of rank k, batch last.

    Gram–Schmidt, by default with one re-orthogonalisation (orthogonal to the rounding;
    ``passes=1``: to about ε·κ(J), enough for a Newton step); the null space continues it
    with the unit vectors e_c, each time the one with the largest part 1 − Σ_b b_c² outside
    the basis b so far (at least (6 − k − j)/6 for the j-th).
    """
    m, k, n = J.shape
    basis = np.empty((m, m, n))  # basis[b]: the b-th orthonormal vector (6, N)
    R = np.zeros((k, k, n))
    for c in range(k):
        v, R[:c, c] = orthogonalise(J[:, c], basis[:c], passes)
        R[c, c] = np.sqrt(np.einsum("kn,kn->n", v, v))
        basis[c] = v / R[c, c]
    for b in range(k, m):
        outside = 1.0 - np.einsum("bkn,bkn->kn", basis[:b], basis[:b])
        e = np.zeros((m, n))
        e[np.argmax(outside, axis=0), np.arange(n)] = 1.0
        v, _ = orthogonalise(e, basis[:b], passes)
        basis[b] = v / np.sqrt(np.einsum("kn,kn->n", v, v))
    return np.ascontiguousarray(basis[:k].transpose(1, 0, 2)), R, basis[k:]


def orthogonalise(v: np.ndarray, basis: np.ndarray, passes: int = 2,
                  ) -> tuple[np.ndarray, np.ndarray]:
    """v (6, N) less its parts along the orthonormal ``basis`` (b, 6, N) (``passes`` times),
    and those parts (b, N)."""
    coef = np.zeros((basis.shape[0], v.shape[1]))
    v = v.copy()
    for _ in range(passes if basis.shape[0] else 0):
        h = np.einsum("bkn,kn->bn", basis, v)
        v -= np.einsum("bkn,bn->kn", basis, h)
        coef += h
    return v, coef


def batch_solve(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Solve A x = b for a batch; singular systems give NaN instead of failing the batch."""
    try:
        return np.linalg.solve(A, b[..., None])[..., 0]
    except np.linalg.LinAlgError:
        out = np.full_like(b, np.nan)
        for k in range(A.shape[0]):  # rare: only when some system of the batch is singular
            with contextlib.suppress(np.linalg.LinAlgError):
                out[k] = np.linalg.solve(A[k], b[k])
        return out
