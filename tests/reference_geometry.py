"""Slow, from-scratch NOMINAL inverse kinematics of DESIGN §3–4, as a test reference.

Independent of prrucal's kinematics: per pose, scipy ``fsolve`` finds the parasitic
(x, y, γ) that put every U centre B_i = p + R·b_i in its limb's vertical plane; then each
limb is closed by hand:

- U2 = R·e_z (platform normal); U1 ⟂ U2 and ⟂ y_L: U1 = y_L × U2 / |y_L × U2| (radial out
  at the reference pose);
- link 2 ⟂ U1 and ⟂ y_L, pointing up: e2 = U1 × y_L; C_i = B_i − l2·e2;
- in {L_i}, C = (c_x, 0, c_z) and S = (r1, 0, d): |C − S| = l1 with the slider below R2,
  d = c_z − sqrt(l1² − (r1 − c_x)²).
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import fsolve
from scipy.spatial.transform import Rotation

from prrucal.model.robot import Robot

AZIMUTHS = np.radians([0.0, 120.0, 240.0])


def _rotation(alpha: float, beta: float, gamma: float) -> np.ndarray:
    """R = Rx(α)·Ry(β)·Rz(γ)."""
    return Rotation.from_euler("XYZ", [alpha, beta, gamma]).as_matrix()


def _plane_residual(u: np.ndarray, robot: Robot, z: float, alpha: float,
                    beta: float) -> np.ndarray:
    """y_L,i · B_i for the three limbs, u = (x, y, γ)."""
    R = _rotation(alpha, beta, u[2])
    p = np.array([u[0], u[1], z])
    out = []
    for phi in AZIMUTHS:
        b = robot.platform_radius * np.array([np.cos(phi), np.sin(phi), 0.0])
        y_l = np.array([-np.sin(phi), np.cos(phi), 0.0])
        out.append(y_l @ (p + R @ b))
    return np.array(out)


def _actuator(robot: Robot, p: np.ndarray, R: np.ndarray, phi: float) -> float:
    """d of the limb at azimuth φ, from the closed-limb construction in the module doc."""
    x_l = np.array([np.cos(phi), np.sin(phi), 0.0])
    y_l = np.array([-np.sin(phi), np.cos(phi), 0.0])
    B = p + R @ (robot.platform_radius * x_l)
    u2 = R[:, 2]
    u1 = np.cross(y_l, u2)
    u1 /= np.linalg.norm(u1)
    e2 = np.cross(u1, y_l)
    C = B - robot.link2 * e2
    cx, cz = C @ x_l, C[2]
    return float(cz - np.sqrt(robot.link1**2 - (robot.base_radius - cx) ** 2))


def reference_ik(robot: Robot, z, alpha, beta) -> dict[str, np.ndarray]:
    """Nominal IK: z (mm), α, β (rad), each (N,) or scalar → {d (N, 3), x, y, gamma (N,)}."""
    z, alpha, beta = (np.ravel(a).astype(float) for a in np.broadcast_arrays(z, alpha, beta))
    n = z.size
    d, xyg = np.zeros((n, 3)), np.zeros((n, 3))
    for k in range(n):
        u, _, ier, msg = fsolve(_plane_residual, np.zeros(3), args=(robot, z[k], alpha[k],
                                                                    beta[k]),
                                xtol=1e-14, full_output=True)
        res = _plane_residual(u, robot, z[k], alpha[k], beta[k])
        if ier != 1 and np.abs(res).max() > 1e-10:
            raise RuntimeError(f"reference IK did not converge at pose {k}: {msg}")
        xyg[k] = u
        R, p = _rotation(alpha[k], beta[k], u[2]), np.array([u[0], u[1], z[k]])
        d[k] = [_actuator(robot, p, R, phi) for phi in AZIMUTHS]
    return {"d": d, "x": xyg[:, 0], "y": xyg[:, 1], "gamma": xyg[:, 2]}
