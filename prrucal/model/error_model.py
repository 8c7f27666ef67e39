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


def _limb_rows(model: kin.Model, joints: np.ndarray,
               ) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Per limb i, batch last: N_i (2,6,N), the left null space of J_p,i; N_i·J_ε,i (2,24,N)
    and N_i·J_a,i (2,N), at joints (N,3,5)."""
    n = joints.shape[0]
    twists = [kin.limb_twists_t(model, i, np.ascontiguousarray(joints[:, i].T))[1:]
              for i in range(3)]
    null = kin.left_null_space_t(np.concatenate([J[:, 1:] for J, _ in twists], axis=-1))
    out = []
    for i, (J_joint, J_eps) in enumerate(twists):  # the three limbs' null spaces in one batch
        N_i = null[..., i * n:(i + 1) * n]
        out.append((N_i, np.einsum("rkn,kcn->rcn", N_i, J_eps),
                    np.einsum("rkn,kn->rn", N_i, J_joint[:, 0])))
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
        N[:, rows] = np.moveaxis(N_i, -1, 0)
        G[:, rows, i * PARAMS_PER_LIMB:(i + 1) * PARAMS_PER_LIMB] = np.moveaxis(G_i, -1, 0)
        H[:, rows, i] = H_i.T
    return N, G, H


def platform_error_matrix(model: kin.Model, coords: np.ndarray, joints: np.ndarray,
                          ) -> np.ndarray:
    """M (N,6,72) with δX = M·δε = N⁻¹·G·δε at poses ``coords`` (N,6), ``joints`` (N,3,5);
    G = blockdiag(N_i·J_ε,i), so M's columns of limb i are N⁻¹'s columns 2i, 2i+1 times
    N_i·J_ε,i (G itself, mostly zeros, is never formed). By blocks of poses (in cache)."""
    M = np.empty((joints.shape[0], 6, 3 * PARAMS_PER_LIMB))
    for s in range(0, joints.shape[0], kin.CHUNK_POSES):
        part = slice(s, s + kin.CHUNK_POSES)
        limbs = _limb_rows(model, joints[part])
        N_inv = np.linalg.inv(np.moveaxis(np.concatenate([N_i for N_i, _, _ in limbs]), -1, 0))
        for i, (_, G_i, _) in enumerate(limbs):
            np.matmul(N_inv[:, :, 2 * i:2 * i + 2], np.moveaxis(G_i, -1, 0),
                      out=M[part, :, i * PARAMS_PER_LIMB:(i + 1) * PARAMS_PER_LIMB])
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
    platform: np.ndarray | None
    """(N,6,72) the platform error matrix M (:func:`platform_error_matrix`, NaN where FK
    failed), or None."""

    @property
    def jacobian(self) -> np.ndarray | None:
        """(N,K,3,72) ∂positions/∂ε (:func:`target_error_matrix`, formed on each call), or
        None."""
        return None if self.platform is None else target_error_matrix(self.platform,
                                                                      self.positions)


def predict(model: kin.Model, d: np.ndarray, targets: np.ndarray, jacobian: bool = True,
            guess: np.ndarray | None = None, start: kin.KinematicsResult | None = None,
            ) -> Prediction:
    """Numerical FK at setpoints d (N,3), target positions and (optionally) their Jacobian.

    FK from ``guess`` coordinates (:func:`~prrucal.model.kinematics.forward`), or refined
    from ``start``, the FK of a nearby model at the same setpoints
    (:func:`~prrucal.model.kinematics.forward_from`, without the condition number).
    """
    fk = (kin.forward(model, d, guess) if start is None
          else kin.forward_from(model, d, start, condition=False))
    positions = target_positions(fk.T, targets)
    M = None
    if jacobian:
        good = fk.solved
        if good.all():  # the usual case: no copy of the (N,6,72) array
            M = platform_error_matrix(model, fk.coords, fk.joints)
        else:
            M = np.full((d.shape[0], 6, 3 * PARAMS_PER_LIMB), np.nan)
            if good.any():
                M[good] = platform_error_matrix(model, fk.coords[good], fk.joints[good])
    return Prediction(fk, positions, M)
