"""Target visibility (prrucal.measurement.visibility) against a plain per-pose geometric check."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from prrucal.measurement.visibility import nest_angles, normals_array, visible, visible_targets
from prrucal.model.robot import Robot, Tracker
from prrucal.virtual.simulate import nominal_machine

TRACKER = np.array([2200.0, 600.0, 700.0])
ACCEPT = math.radians(30.0)


@pytest.fixture(scope="module")
def robot() -> Robot:
    targets = {"T1": np.array([50.0, 86.6025, 30.0]), "T2": np.array([-100.0, 0.0, 30.0]),
               "T3": np.array([50.0, -86.6025, 30.0]), "T4": np.array([0.0, 0.0, 60.0])}
    normals = {"T1": np.array([0.8, 0.3, 0.5]), "T2": np.array([0.6, -0.2, 0.77]),
               "T3": np.array([0.9, -0.4, 0.2])}
    normals = {k: v / np.linalg.norm(v) for k, v in normals.items()}
    return Robot(
        name="vis", base_radius=200.0, platform_radius=150.0, link1=250.0, link2=40.0,
        reference_height=400.0, actuator_limits=(20.0, 280.0), z_limits=(360.0, 440.0),
        tilt=np.radians(15.0), targets=targets,
        base_references={"BR1": np.array([300.0, 0.0, 0.0]),
                         "BR2": np.array([-150.0, 259.8076, 0.0]),
                         "BR3": np.array([-150.0, -259.8076, 0.0])},
        target_normals=normals,
        tracker=Tracker(position=TRACKER, acceptance_angle=ACCEPT),
    )


def _independent(robot: Robot, T: np.ndarray) -> np.ndarray:
    """Per pose and target: scipy Rotation, arccos of the angle, a plain loop."""
    out = np.zeros((len(T), len(robot.targets)), dtype=bool)
    for n, pose in enumerate(T):
        rot = Rotation.from_matrix(pose[:3, :3])
        for k, name in enumerate(robot.targets):
            if name not in robot.target_normals:
                out[n, k] = True
                continue
            point = rot.apply(robot.targets[name]) + pose[:3, 3]
            axis = rot.apply(robot.target_normals[name])
            to_tracker = TRACKER - point
            cos = axis @ to_tracker / (np.linalg.norm(axis) * np.linalg.norm(to_tracker))
            out[n, k] = math.degrees(math.acos(max(-1.0, min(1.0, cos)))) <= 30.0
    return out


def _poses(n: int, seed: int, tilt_deg: float) -> np.ndarray:
    rng = np.random.default_rng(seed)
    T = np.broadcast_to(np.eye(4), (n, 4, 4)).copy()
    T[:, :3, :3] = Rotation.from_rotvec(
        rng.uniform(-1, 1, (n, 3)) * np.radians(tilt_deg)).as_matrix()
    T[:, :3, 3] = rng.uniform([-20, -20, 350], [20, 20, 450], (n, 3))
    return T


def test_matches_independent_check(robot):
    T = _poses(400, 1, 40.0)
    got = visible_targets(robot, T)
    np.testing.assert_array_equal(got, _independent(robot, T))
    # the case is not trivial: each target with a normal is seen in some poses, not in all
    frac = got[:, :3].mean(axis=0)
    assert np.all((frac > 0.05) & (frac < 0.95)), frac
    assert got[:, 3].all()  # T4 has no normal


def test_machine_poses_with_parasitic_motion(robot):
    """Real platform poses (parasitic x, y, γ included) from the virtual machine's IK."""
    rng = np.random.default_rng(2)
    n = 200
    z = rng.uniform(370, 430, n)
    a, b = np.radians(rng.uniform(-15, 15, (2, n)))
    _, T, ok = nominal_machine(robot).inverse(z, a, b)
    assert ok.all()
    np.testing.assert_array_equal(visible_targets(robot, T), _independent(robot, T))


def test_angle_values(robot):
    T = _poses(50, 3, 30.0)
    ang = nest_angles(T[:, :3, :3], T[:, :3, 3], robot.target_array, normals_array(robot),
                      TRACKER)
    assert np.isnan(ang[:, 3]).all()
    R = Rotation.from_matrix(T[0, :3, :3])
    u = TRACKER - (R.apply(robot.targets["T2"]) + T[0, :3, 3])
    expect = math.acos(R.apply(robot.target_normals["T2"]) @ u / np.linalg.norm(u))
    assert ang[0, 1] == pytest.approx(expect, abs=1e-12)


def test_always_visible_without_tracker_or_normals(robot):
    T = _poses(20, 4, 60.0)
    no_tracker = dataclasses.replace(robot, tracker=None)
    assert visible_targets(no_tracker, T).all()
    no_angle = dataclasses.replace(robot, tracker=Tracker(position=TRACKER))
    assert visible_targets(no_angle, T).all()
    no_normals = dataclasses.replace(robot, target_normals={})
    assert visible_targets(no_normals, T).all()
    assert visible_targets(robot, T).shape == (20, 4)


def test_nan_pose_sees_only_targets_without_normal(robot):
    T = _poses(2, 5, 10.0)
    T[1] = np.nan
    got = visible(T[:, :3, :3], T[:, :3, 3], robot.target_array, normals_array(robot),
                  TRACKER, ACCEPT)
    assert got[1].tolist() == [False, False, False, True]
