"""Screw and rigid-motion helpers of the simulator (Lynch & Park, *Modern Robotics*, ch. 3): hat,
matrix exponential of a twist, adjoint, the pose error twist, a pose from task coordinates.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation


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
    w = Rotation.from_matrix(Rd.reshape(-1, 3, 3)).as_rotvec().reshape(*shape, 3)
    v = E[..., :3, 3] - np.einsum("...ij,...j->...i", Rd, T[..., :3, 3])
    return np.concatenate([w, v], axis=-1)


def pose_from_task(x, y, z, alpha, beta, gamma) -> np.ndarray:
    """Pose (N, 4, 4) of {B} in {A}: p = (x, y, z), R = Rx(α)·Ry(β)·Rz(γ) (rad)."""
    x, y, z, alpha, beta, gamma = np.broadcast_arrays(
        *(np.atleast_1d(np.asarray(a, dtype=float)) for a in (x, y, z, alpha, beta, gamma)))
    T = np.zeros((x.size, 4, 4))
    T[:, :3, :3] = Rotation.from_euler(
        "XYZ", np.stack([alpha.ravel(), beta.ravel(), gamma.ravel()], -1)).as_matrix()
    T[:, :3, 3] = np.stack([x.ravel(), y.ravel(), z.ravel()], -1)
    T[:, 3, 3] = 1.0
    return T
