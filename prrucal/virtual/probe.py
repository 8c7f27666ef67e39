"""The virtual tracker's 6-D probe: its measured orientations, with noise."""

from __future__ import annotations

import numpy as np

from ..model.robot import Robot


def probe_quaternions(robot: Robot, R_TB: np.ndarray, rng: np.random.Generator,
                      sigma: float) -> np.ndarray | None:
    """(N, T, 4) scalar-first quaternions of R_TP = exp([n]×)·R_TB·R_BP for the 6-D probes
    (robot.yaml's mounting R_BP, the identity where it gives none; noise n ~ N(0, σ²I) in
    the tracker frame, drawn after the points' noise), NaN for the other targets; None
    without probes. scipy's rotations: independent of the model's conversions."""
    from scipy.spatial.transform import Rotation

    names = list(robot.targets)
    probes = [k for k, n in enumerate(names) if n in robot.probes]
    if not probes:
        return None
    out = np.full((R_TB.shape[0], len(names), 4), np.nan)
    for k in probes:
        R_BP = robot.probes[names[k]]
        R_TP = R_TB @ (np.eye(3) if R_BP is None else R_BP)
        noisy = Rotation.from_rotvec(rng.normal(0.0, sigma, (R_TB.shape[0], 3))) * \
            Rotation.from_matrix(R_TP)
        out[:, k] = noisy.as_quat(scalar_first=True)
    return out
