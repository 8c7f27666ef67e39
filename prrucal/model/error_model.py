"""The calibration model (README: The model): parameter errors → platform and target errors.

Per limb, δX = J_ε·δε + J_a·δd + J_p·δq. The passive motion errors δq are removed with N_i,
the rows spanning the left null space of J_p (N_i·J_p = 0); stacking the three limbs gives
N·δX = G·δε, so δX = N⁻¹·G·δε. A target at p (in {A}) moves by δp = δv + δω × p.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import kinematics as kin
from .limb import PARAMS_PER_LIMB

REGISTRATION_NAMES = ["REG.rx", "REG.ry", "REG.rz", "REG.x", "REG.y", "REG.z"]
"""Small rotation (rad) and translation (mm) of {A} as the tracker sees it, in {A}."""


def _limb_rows(model: kin.Model, joints: np.ndarray, parameters: bool = True,
               ) -> list[tuple[np.ndarray, np.ndarray | None, np.ndarray]]:
    """Per limb i: N_i (N,2,6), the left null space of J_p,i; N_i·J_ε,i (N,2,24) (None
    without ``parameters``) and N_i·J_a,i (N,2)."""
    out = []
    for i in range(3):
        _, J_a, J_p, J_eps = kin.limb_jacobians(model, i, joints[:, i], parameters)
        N_i = kin.left_null_space(J_p)
        out.append((N_i, None if J_eps is None else N_i @ J_eps,
                    np.einsum("nij,nj->ni", N_i, J_a)))
    return out


def projected_equations(model: kin.Model, joints: np.ndarray,
                        ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The limbs' projected error equations N·δX = G·δε + H·δd at joints (N,3,5).

    N (N,6,6) stacks each limb's two rows N_i (left null space of J_p,i), G (N,6,72) is
    blockdiag(N_i·J_ε,i) and H (N,6,3) has N_i·J_a,i in limb i's rows and column.
    """
    n = joints.shape[0]
    N = np.zeros((n, 6, 6))
    G = np.zeros((n, 6, 3 * PARAMS_PER_LIMB))
    H = np.zeros((n, 6, 3))
    for i, (N_i, G_i, H_i) in enumerate(_limb_rows(model, joints)):
        rows = slice(2 * i, 2 * i + 2)
        N[:, rows] = N_i
        G[:, rows, i * PARAMS_PER_LIMB:(i + 1) * PARAMS_PER_LIMB] = G_i
        H[:, rows, i] = H_i
    return N, G, H


def platform_error_matrix(model: kin.Model, coords: np.ndarray, joints: np.ndarray,
                          ) -> np.ndarray:
    """M (N,6,72) with δX = M·δε = N⁻¹·G·δε at poses ``coords`` (N,6), ``joints`` (N,3,5);
    G = blockdiag(N_i·J_ε,i), so M's columns of limb i are N⁻¹'s columns 2i, 2i+1 times
    N_i·J_ε,i (G itself, mostly zeros, is never formed)."""
    limbs = _limb_rows(model, joints)
    N_inv = np.linalg.inv(np.concatenate([N_i for N_i, _, _ in limbs], axis=1))
    M = np.empty((joints.shape[0], 6, 3 * PARAMS_PER_LIMB))
    for i, (_, G_i, _) in enumerate(limbs):
        M[:, :, i * PARAMS_PER_LIMB:(i + 1) * PARAMS_PER_LIMB] = N_inv[:, :, 2 * i:2 * i + 2] @ G_i
    return M


def skew(v: np.ndarray) -> np.ndarray:
    """[v]× (…,3,3) with [v]×·u = v × u."""
    S = np.zeros((*v.shape[:-1], 3, 3))
    S[..., 0, 1], S[..., 0, 2] = -v[..., 2], v[..., 1]
    S[..., 1, 0], S[..., 1, 2] = v[..., 2], -v[..., 0]
    S[..., 2, 0], S[..., 2, 1] = -v[..., 1], v[..., 0]
    return S


def target_positions(T: np.ndarray, targets: np.ndarray) -> np.ndarray:
    """Targets (K,3) in {B} → positions (N,K,3) in {A} for platform poses T (N,4,4)."""
    return np.einsum("nij,kj->nki", T[:, :3, :3], targets) + T[:, None, :3, 3]


def point_motion_matrix(positions: np.ndarray) -> np.ndarray:
    """(…,3,6) [−[p]×, I]: a small rigid motion (δω; δv) moves the point p by δv + δω × p.

    It also gives a registration error (δφ, δt) as seen on the points: δφ × p + δt.
    """
    return np.concatenate([-skew(positions), np.broadcast_to(np.eye(3), (*positions.shape, 3))],
                          axis=-1)


def target_error_matrix(M: np.ndarray, positions: np.ndarray) -> np.ndarray:
    """(N,K,3,72): δp_k = [−[p_k]×, I]·δX with δX = M·δε."""
    w, v = M[:, None, :3, :], M[:, None, 3:, :]  # δω and δv rows (N,1,3,72)
    p = positions[..., None]  # (N,K,3,1)
    J = np.empty((*positions.shape, M.shape[-1]))
    for i in range(3):  # (δv + δω × p)_i, by components: no (N,K,3,6) factor, no temporaries
        j, k = (i + 1) % 3, (i + 2) % 3
        J[..., i, :] = v[..., i, :] + w[..., j, :] * p[..., k, :] - w[..., k, :] * p[..., j, :]
    return J


@dataclass
class Prediction:
    """Model prediction of the measured targets at commanded setpoints."""

    fk: kin.KinematicsResult
    positions: np.ndarray
    """(N,K,3) targets in {A}."""
    jacobian: np.ndarray | None
    """(N,K,3,72) ∂positions/∂ε, or None."""


def predict(model: kin.Model, d: np.ndarray, targets: np.ndarray, jacobian: bool = True,
            guess: np.ndarray | None = None) -> Prediction:
    """Numerical FK at setpoints d (N,3), target positions and (optionally) their Jacobian."""
    fk = kin.forward(model, d, guess)
    positions = target_positions(fk.T, targets)
    J = None
    if jacobian:
        good = fk.solved
        if good.all():  # the usual case: no copy of the (N,K,3,72) array
            J = target_error_matrix(platform_error_matrix(model, fk.coords, fk.joints),
                                    positions)
        else:
            J = np.full((d.shape[0], targets.shape[0], 3, 3 * PARAMS_PER_LIMB), np.nan)
            if good.any():
                M = platform_error_matrix(model, fk.coords[good], fk.joints[good])
                J[good] = target_error_matrix(M, positions[good])
    return Prediction(fk, positions, J)
