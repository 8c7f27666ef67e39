"""Which targets a laser tracker sees at a platform pose (robot.yaml ``tracker``, README).

A retro-reflector (SMR) in its nest returns the beam only while the beam arrives within the
acceptance half-angle of the nest's axis. With the platform pose (R_AB, p) of {B} in {A}, a
target t and its unit nest axis n (both in {B}) and the tracker at c ({A}, mm):

    a = R_AB t + p,   u = (c − a)/|c − a|,   angle = arccos((R_AB n)·u)

and the target is visible when angle ≤ acceptance. The full platform rotation is used, so the
parasitic motion (x, y, γ) counts. Only the nest's acceptance cone is modelled: the platform
or the limbs hiding the beam are not. A target without a normal, or a robot without a tracker
position or acceptance angle, is always visible.
"""

from __future__ import annotations

import numpy as np

from ..model.robot import Robot


def normals_array(robot: Robot) -> np.ndarray:
    """(T, 3) unit nest axes in {B}, in the order of ``robot.targets``; NaN rows where a
    target gives no normal."""
    nan = np.full(3, np.nan)
    return np.array([robot.target_normals.get(k, nan) for k in robot.targets], dtype=float)


def acceptance_angles(robot: Robot) -> np.ndarray | None:
    """(T,) acceptance half-angles (rad) in the order of ``robot.targets``: a target's own
    (a 6-D probe's cone), else ``tracker.acceptance_angle``, NaN where neither (always
    visible); None when no target has one."""
    tr = robot.tracker
    default = np.nan if tr is None or tr.acceptance_angle is None else tr.acceptance_angle
    out = np.array([robot.target_acceptance.get(k, default) for k in robot.targets], float)
    return None if np.isnan(out).all() else out


def nest_angles(R: np.ndarray, p: np.ndarray, targets: np.ndarray, normals: np.ndarray,
                tracker_position: np.ndarray) -> np.ndarray:
    """(N, T) angle (rad) between each target's rotated nest axis and its beam to the tracker.

    R (N, 3, 3), p (N, 3): poses of {B} in {A}; targets, normals (T, 3) in {B} (NaN rows:
    no normal → NaN angle); tracker_position (3,) in {A}. NaN where the pose is NaN.
    """
    R, p = np.asarray(R, float), np.asarray(p, float)
    a = np.einsum("nij,tj->nti", R, np.asarray(targets, float)) + p[:, None, :]
    beam = np.asarray(tracker_position, float) - a
    u = beam / np.linalg.norm(beam, axis=-1, keepdims=True)
    axis = np.einsum("nij,tj->nti", R, np.asarray(normals, float))
    return np.arccos(np.clip(np.sum(axis * u, axis=-1), -1.0, 1.0))


def visible(R: np.ndarray, p: np.ndarray, targets: np.ndarray, normals: np.ndarray,
            tracker_position: np.ndarray | None, acceptance: float | None) -> np.ndarray:
    """(N, T) bool: target t visible at pose n (see the module docstring for the formula).

    All True without ``tracker_position`` or ``acceptance``; True for targets whose normal
    row is NaN, or whose acceptance is NaN (``acceptance``: one angle, or one per target).
    A NaN pose sees none of the targets that have a normal.
    """
    n = np.asarray(R).shape[0]
    has_normal = np.all(np.isfinite(np.asarray(normals, float)), axis=1)
    if tracker_position is None or acceptance is None or not has_normal.any():
        return np.ones((n, len(has_normal)), dtype=bool)
    with np.errstate(invalid="ignore"):
        within = nest_angles(R, p, targets, normals, tracker_position) <= acceptance
    return within | ~has_normal | np.isnan(acceptance)


def visible_targets(robot: Robot, T: np.ndarray) -> np.ndarray:
    """(N, T) bool visibility of ``robot``'s targets (order of ``robot.targets``) at the
    platform poses T (N, 4, 4) of {B} in {A}, from ``robot.tracker``."""
    T = np.asarray(T, float)
    tr = robot.tracker
    return visible(T[:, :3, :3], T[:, :3, 3], robot.target_array, normals_array(robot),
                   None if tr is None else tr.position, acceptance_angles(robot))
