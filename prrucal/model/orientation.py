"""A 6-D probe's orientation: quaternions, the rotation error and its Jacobians.

The probe's frame {P} sits on the platform at R_BP; the model predicts R_AP = R_AB·R_BP, the
tracker measures R_TP, which the registration (y = R·x + t from {A} to the tracker) turns into
R_m = Rᵀ·R_TP in {A}. The orientation residual is the rotation from the prediction to the
measurement as a rotation vector in the probe's own axes,

    e = log(R_APᵀ·R_m)   (rad, 3 rows per 6-D measurement).

It is the tracker-frame vector log(R_TP·(R·R_AP)ᵀ) turned into {P}'s axes: the same length,
so the same χ² under the isotropic noise ``tracker.noise.orientation``. In these axes the
platform's error twist (δω; δv) (R_AB ← exp(δω)·R_AB), the registration's rotation δφ
(R ← R·exp(δφ)) and the probe's mounting error ψ (R_BP ← R_BP·exp(ψ)) all enter at the same
place, R_APᵀ·exp(−u)·R_m, so the Jacobians below are exact (not only to first order in e):

    −∂e/∂(δω; δv) = −∂e/∂(δφ; δt) = [J_l⁻¹(e)·R_APᵀ, 0],   −∂e/∂ψ = J_l⁻¹(e),

with J_l the left Jacobian of SO(3). Quaternions are scalar first, (q0, q1, q2, q3) =
(cos θ/2, sin θ/2·u) for a rotation by θ about the unit axis u.
"""

from __future__ import annotations

import numpy as np

from .error_model import skew
from .robot import Robot, TrackerNoise

DEFAULT_NOISE = 150e-6
"""A 6-D probe's orientation 1-sigma per axis (rad) where nothing gives one (planning, the
virtual probe): about a Leica T-Mac's specified ±0.01°."""
SMALL_ANGLE = 1e-6
"""Below this rotation angle (rad) the series forms replace the closed forms."""


def orientation_noise(robot: Robot, noise: object = None) -> float:
    """A 6-D probe's orientation 1-sigma (rad): ``noise``'s (a
    :class:`~prrucal.model.robot.TrackerNoise`), robot.yaml's, else DEFAULT_NOISE."""
    for n in (noise, robot.tracker.noise if robot.tracker else None):
        if isinstance(n, TrackerNoise) and n.orientation is not None:
            return n.orientation
    return DEFAULT_NOISE


def quaternion_matrix(q: np.ndarray) -> np.ndarray:
    """(…,4) unit quaternions, scalar first → (…,3,3) rotation matrices."""
    q = np.asarray(q, float)
    w, x, y, z = np.moveaxis(q, -1, 0)
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
    ], -2)


def matrix_quaternion(R: np.ndarray) -> np.ndarray:
    """(…,3,3) rotation matrices → (…,4) unit quaternions, scalar first, q0 ≥ 0 (from the
    largest of the four diagonal forms, so it is accurate for every rotation)."""
    R = np.asarray(R, float)
    tr = np.trace(R, axis1=-2, axis2=-1)
    d = np.stack([tr, R[..., 0, 0], R[..., 1, 1], R[..., 2, 2]], -1)
    k = np.argmax(d, axis=-1)
    s = np.sqrt(np.maximum(1.0 + 2 * np.take_along_axis(d, k[..., None], -1)[..., 0] - tr,
                           1e-300))  # 4·|q_k|
    a = R[..., 2, 1] - R[..., 1, 2]
    b = R[..., 0, 2] - R[..., 2, 0]
    c = R[..., 1, 0] - R[..., 0, 1]
    xy, xz, yz = R[..., 0, 1] + R[..., 1, 0], R[..., 0, 2] + R[..., 2, 0], \
        R[..., 1, 2] + R[..., 2, 1]
    forms = np.stack([np.stack([s * s, a, b, c], -1), np.stack([a, s * s, xy, xz], -1),
                      np.stack([b, xy, s * s, yz], -1), np.stack([c, xz, yz, s * s], -1)], -2)
    q = np.take_along_axis(forms, k[..., None, None], -2)[..., 0, :] / (2 * s[..., None])
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    return np.where(q[..., :1] < 0, -q, q)


def rotation_log(R: np.ndarray) -> np.ndarray:
    """(…,3,3) → (…,3) the rotation vector θ·u (θ ≤ π) of each rotation matrix."""
    q = matrix_quaternion(R)
    v = q[..., 1:]
    s = np.linalg.norm(v, axis=-1, keepdims=True)
    safe = np.where(s < SMALL_ANGLE, 1.0, s)
    factor = np.where(s < SMALL_ANGLE, 2.0 / q[..., :1], 2.0 * np.arctan2(s, q[..., :1]) / safe)
    return factor * v


def left_jacobian_inverse(e: np.ndarray) -> np.ndarray:
    """(…,3) → (…,3,3) J_l⁻¹(e) = I − ½[e]× + (1/θ² − (1 + cos θ)/(2θ·sin θ))·[e]×², with
    log(exp(−u)·exp(e)) = e − J_l⁻¹(e)·u + O(u²)."""
    th = np.linalg.norm(e, axis=-1)[..., None, None]
    small = th < SMALL_ANGLE
    safe = np.where(small, 1.0, th)
    c = np.where(small, 1.0 / 12.0,
                 1.0 / safe**2 - (1.0 + np.cos(safe)) / (2.0 * safe * np.sin(safe)))
    K = skew(e)
    return np.eye(3) - 0.5 * K + c * (K @ K)


def probe_rotations(R_AB: np.ndarray, R_BP: np.ndarray) -> np.ndarray:
    """R_AP (N,J,3,3) of J probes mounted at R_BP (J,3,3) on platforms at R_AB (N,3,3)."""
    return np.einsum("nij,pjk->npik", R_AB, R_BP)


def residuals(R_AP: np.ndarray, R_m: np.ndarray) -> np.ndarray:
    """e = log(R_APᵀ·R_m) (…,3): predicted (…,3,3) to measured (…,3,3), both in {A}."""
    return rotation_log(np.swapaxes(R_AP, -1, -2) @ R_m)


def twist_map(R_AP: np.ndarray, e: np.ndarray) -> np.ndarray:
    """(…,3,6) [J_l⁻¹(e)·R_APᵀ, 0]: the rows −∂e/∂(δω; δv) of a platform twist, and of the
    registration's (δφ; δt)."""
    out = np.zeros((*e.shape[:-1], 3, 6))
    out[..., :3] = left_jacobian_inverse(e) @ np.swapaxes(R_AP, -1, -2)
    return out


def mounting_map(e: np.ndarray) -> np.ndarray:
    """(…,3,3) −∂e/∂ψ = J_l⁻¹(e) of the probe's mounting rotation R_BP ← R_BP·exp(ψ)."""
    return left_jacobian_inverse(e)


def mean_rotation(R: np.ndarray) -> np.ndarray:
    """The chordal mean (3,3) of rotations (n,3,3): the rotation nearest to their sum."""
    U, _, Vt = np.linalg.svd(R.sum(axis=0))
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))])
    return U @ D @ Vt
