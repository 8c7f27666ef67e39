"""A 6-D probe in the planner: its orientation rows in the design criterion.

Three rows per probe a candidate pose sees, as ``identify`` has them at the nominal model
(e = 0, so J_l⁻¹ = I): [R_APᵀ, 0]·M over the parameters and [R_APᵀ, 0] over REG.*, whitened
by the orientation noise (the noise model's ``orientation``, robot.yaml's, else
:func:`~prrucal.model.orientation.orientation_noise`). A mounting robot.yaml does not give is
planned as the identity; its three nuisance angles are not counted.
"""

from __future__ import annotations

import numpy as np

from ..model import error_model as em
from ..model import kinematics as kin
from ..model import orientation as ori
from ..model.robot import Robot
from . import design as ds


def probe_columns(robot: Robot) -> list[int]:
    """Indices (order of robot.targets) of the 6-D probes."""
    return [k for k, n in enumerate(robot.target_names) if n in robot.probes]


def orientation_rows(robot: Robot, coords: np.ndarray, joints: np.ndarray, kind: str,
                     registration: bool, sigma: float) -> np.ndarray:
    """(n, J, 3, L) the whitened, scaled orientation rows of the J probes at nominal poses
    (coordinates (n, 6) and joints (n, 3, 5) of IK), columns as :func:`design.columns`."""
    model = kin.Model.nominal(robot)
    idx, scale, sel = ds.columns(model, kind, registration)
    M = em.platform_error_matrix(model, coords, joints)[:, :, idx]
    R_AB = kin.pose_matrix(coords)[:, :3, :3]
    out = []
    for name in (robot.target_names[k] for k in probe_columns(robot)):
        R_BP = robot.probes[name]
        R_AP = R_AB if R_BP is None else R_AB @ R_BP
        T = ori.twist_map(R_AP, np.zeros((R_AP.shape[0], 3))) / sigma
        out.append((np.concatenate([T @ M, T], axis=-1) * scale)[..., sel])
    return np.stack(out, axis=1)


def with_orientation_rows(robot: Robot, W: np.ndarray, seen: np.ndarray, coords: np.ndarray,
                          joints: np.ndarray, kind: str, registration: bool, noise: ds.Noise,
                          ) -> np.ndarray:
    """The candidates' whitened point rows W (n, R, L) with the orientation rows of the
    probes each one sees (``seen`` (n, K)) after them."""
    rows = orientation_rows(robot, coords, joints, kind, registration,
                            ori.orientation_noise(robot, noise))
    rows = rows * seen[:, probe_columns(robot), None, None]
    return np.concatenate([W, rows.reshape(rows.shape[0], -1, rows.shape[-1])], axis=1)
