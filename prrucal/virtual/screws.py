"""Screw and rigid-motion helpers of the simulator (Lynch & Park, *Modern Robotics*, ch. 3): hat,
matrix exponential of a twist and of a rotation vector, the rotation vector of a matrix (through
its quaternion), adjoint, the pose error twist, a pose from task coordinates.

None of it is shared with the estimator's kinematics (:mod:`prrucal.model`), so that the
simulator stays an independent check; ``tests/test_simulate.py`` checks the rotations against
scipy's ``Rotation`` (not imported here: ``scipy.spatial`` alone takes longer to import
than numpy).
"""

from __future__ import annotations

import numpy as np


def hat(w: np.ndarray) -> np.ndarray:
    """Skew matrix [w] with [w]·x = w × x; (..., 3) → (..., 3, 3)."""
    z = np.zeros(w.shape[:-1])
    return np.stack([
        np.stack([z, -w[..., 2], w[..., 1]], -1),
        np.stack([w[..., 2], z, -w[..., 0]], -1),
        np.stack([-w[..., 1], w[..., 0], z], -1),
    ], -2)


def exp_twist(xi: np.ndarray) -> np.ndarray:
    """exp([ξ]) for twists ξ = (ω; v) (..., 6) → (..., 4, 4) (Modern Robotics eq. 3.88).

    With θ = |ω|: R = I + (sin θ/θ)[ω] + ((1 − cos θ)/θ²)[ω]²,
    p = (I + ((1 − cos θ)/θ²)[ω] + ((θ − sin θ)/θ³)[ω]²)·v. Series used for small θ.
    """
    w, v = xi[..., :3], xi[..., 3:]
    th2 = np.sum(w * w, axis=-1)
    th = np.sqrt(th2)
    small = th < 1e-4
    ths = np.where(small, 1.0, th)
    a = np.where(small, 1 - th2 / 6 + th2**2 / 120, np.sin(ths) / ths)
    b = np.where(small, 0.5 - th2 / 24 + th2**2 / 720, (1 - np.cos(ths)) / ths**2)
    c = np.where(small, 1 / 6 - th2 / 120 + th2**2 / 5040, (ths - np.sin(ths)) / ths**3)
    W = hat(w)
    W2 = W @ W
    eye = np.eye(3)
    R = eye + a[..., None, None] * W + b[..., None, None] * W2
    V = eye + b[..., None, None] * W + c[..., None, None] * W2
    T = np.zeros((*xi.shape[:-1], 4, 4))
    T[..., :3, :3] = R
    T[..., :3, 3] = np.einsum("...ij,...j->...i", V, v)
    T[..., 3, 3] = 1.0
    return T


def exp_rotation(w: np.ndarray) -> np.ndarray:
    """exp([ω]) for rotation vectors ω (..., 3) → (..., 3, 3) (Rodrigues, :func:`exp_twist`)."""
    w = np.asarray(w, dtype=float)
    return exp_twist(np.concatenate([w, np.zeros_like(w)], axis=-1))[..., :3, :3]


def rotation_vector(R: np.ndarray) -> np.ndarray:
    """log of rotations R (..., 3, 3) → ω (..., 3), |ω| ≤ π, through the unit quaternion
    (Shepperd's choice of the largest of w, x, y, z; robust at every angle)."""
    R = np.asarray(R, dtype=float)
    tr = np.trace(R, axis1=-2, axis2=-1)
    diag = np.diagonal(R, axis1=-2, axis2=-1)
    cand = np.stack([1 + tr, 1 + 2 * diag[..., 0] - tr, 1 + 2 * diag[..., 1] - tr,
                     1 + 2 * diag[..., 2] - tr], -1)  # 4·(w², x², y², z²)
    k = np.argmax(cand, axis=-1)
    r = lambda i, j: R[..., i, j]  # noqa: E731
    q = np.stack([  # 4·q_k·(w, x, y, z) for each choice k of the largest component
        np.stack([cand[..., 0], r(2, 1) - r(1, 2), r(0, 2) - r(2, 0), r(1, 0) - r(0, 1)], -1),
        np.stack([r(2, 1) - r(1, 2), cand[..., 1], r(0, 1) + r(1, 0), r(0, 2) + r(2, 0)], -1),
        np.stack([r(0, 2) - r(2, 0), r(0, 1) + r(1, 0), cand[..., 2], r(1, 2) + r(2, 1)], -1),
        np.stack([r(1, 0) - r(0, 1), r(0, 2) + r(2, 0), r(1, 2) + r(2, 1), cand[..., 3]], -1),
    ], -2)
    q = np.take_along_axis(q, k[..., None, None], axis=-2)[..., 0, :]
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    q *= np.where(q[..., :1] < 0, -1.0, 1.0)  # w ≥ 0: the angle is at most π
    s = np.linalg.norm(q[..., 1:], axis=-1)
    angle = 2 * np.arctan2(s, q[..., 0])
    scale = np.where(s > 1e-12, angle / np.where(s > 1e-12, s, 1.0), 2.0 / q[..., 0])
    return q[..., 1:] * scale[..., None]


def xyz_matrix(angles: np.ndarray) -> np.ndarray:
    """R = Rx(a)·Ry(b)·Rz(c) (intrinsic X-Y-Z) for angles (..., 3) rad → (..., 3, 3)."""
    a, b, c = np.moveaxis(np.asarray(angles, dtype=float), -1, 0)
    ca, sa, cb, sb, cc, sc = np.cos(a), np.sin(a), np.cos(b), np.sin(b), np.cos(c), np.sin(c)
    return np.stack([
        np.stack([cb * cc, -cb * sc, sb], -1),
        np.stack([ca * sc + sa * sb * cc, ca * cc - sa * sb * sc, -sa * cb], -1),
        np.stack([sa * sc - ca * sb * cc, sa * cc + ca * sb * sc, ca * cb], -1),
    ], -2)


def xyz_angles(R: np.ndarray) -> np.ndarray:
    """(a, b, c) rad with R = Rx(a)·Ry(b)·Rz(c), |b| ≤ π/2 (away from b = ±π/2)."""
    R = np.asarray(R, dtype=float)
    return np.stack([np.arctan2(-R[..., 1, 2], R[..., 2, 2]),
                     np.arcsin(np.clip(R[..., 0, 2], -1.0, 1.0)),
                     np.arctan2(-R[..., 0, 1], R[..., 0, 0])], -1)


def adjoint(T: np.ndarray, xi: np.ndarray) -> np.ndarray:
    """Ad_T·ξ = (R ω; p × R ω + R v) for T (..., 4, 4), ξ (..., 6) → (..., 6)."""
    R, p = T[..., :3, :3], T[..., :3, 3]
    w = np.einsum("...ij,...j->...i", R, xi[..., :3])
    v = np.einsum("...ij,...j->...i", R, xi[..., 3:]) + np.cross(p, w)
    return np.concatenate([w, v], axis=-1)


def pose_error(E: np.ndarray, T: np.ndarray) -> np.ndarray:
    """Closure residual of limb ends E (..., 4, 4) against the platform pose T (..., 4, 4).

    r = (rotvec(R_E R_Tᵀ); p_E − R_E R_Tᵀ p_T) (..., 6): the twist of E·T⁻¹ to first order,
    zero exactly when E = T. Its derivative is +ξ for E → exp([ξ])E and −ξ for T → exp([ξ])T
    (at the solution).
    """
    Rd = E[..., :3, :3] @ np.swapaxes(T[..., :3, :3], -1, -2)
    shape = Rd.shape[:-2]
    w = rotation_vector(Rd.reshape(-1, 3, 3)).reshape(*shape, 3)
    v = E[..., :3, 3] - np.einsum("...ij,...j->...i", Rd, T[..., :3, 3])
    return np.concatenate([w, v], axis=-1)


def pose_from_task(x, y, z, alpha, beta, gamma) -> np.ndarray:
    """Pose (N, 4, 4) of {B} in {A}: p = (x, y, z), R = Rx(α)·Ry(β)·Rz(γ) (rad)."""
    x, y, z, alpha, beta, gamma = np.broadcast_arrays(
        *(np.atleast_1d(np.asarray(a, dtype=float)) for a in (x, y, z, alpha, beta, gamma)))
    T = np.zeros((x.size, 4, 4))
    T[:, :3, :3] = xyz_matrix(np.stack([alpha.ravel(), beta.ravel(), gamma.ravel()], -1))
    T[:, :3, 3] = np.stack([x.ravel(), y.ravel(), z.ravel()], -1)
    T[:, 3, 3] = 1.0
    return T
