"""6-D probe orientations: the quaternion convention, the rotation error and its Jacobians.

The convention is checked against rotations written out by hand (Rodrigues' formula, a
quarter turn about z), not against the code's own conversions; the fit's orientation rows
against central differences of the numerical kinematics (FK at perturbed parameters), of the
registration and of the probe's mounting.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from helpers_sim import setpoints

from prrucal.fit.identify import _apply, _Problem
from prrucal.fit.result import MANUFACTURING
from prrucal.measurement.measurements import Measurements
from prrucal.measurement.registration import Registration
from prrucal.model import kinematics as kin
from prrucal.model import orientation as ori
from prrucal.model.robot import parse_robot

ROBOT = {
    "name": "probe",
    "geometry": {"base_radius": 200.0, "platform_radius": 150.0, "link1": 250.0,
                 "link2": 40.0, "reference_height": 400.0},
    "limits": {"actuator": [20.0, 280.0], "z": [360.0, 440.0], "tilt": 15.0},
    "targets": {"T1": [50.0, 86.6025, 30.0], "T2": [-100.0, 0.0, 30.0],
                "T3": [50.0, -86.6025, 30.0],
                "TM": {"position": [20.0, 10.0, 80.0], "six_dof": True}},
    "base_references": {"A1": [300.0, 0.0, 0.0], "A2": [-150.0, 259.8076, 0.0],
                        "A3": [-150.0, -259.8076, 0.0]},
}


def rodrigues(axis: np.ndarray, angle: float) -> np.ndarray:
    """The rotation by ``angle`` about ``axis``, written out: cI + s[u]× + (1 − c)uuᵀ."""
    u = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0, -u[2], u[1]], [u[2], 0, -u[0]], [-u[1], u[0], 0]])
    c, s = math.cos(angle), math.sin(angle)
    return c * np.eye(3) + s * K + (1 - c) * np.outer(u, u)


def test_a_quarter_turn_about_z_maps_x_to_y():
    q = [math.cos(math.pi / 4), 0.0, 0.0, math.sin(math.pi / 4)]  # scalar first
    R = ori.quaternion_matrix(np.array(q))
    np.testing.assert_allclose(R @ [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(R @ [0.0, 0.0, 1.0], [0.0, 0.0, 1.0], atol=1e-15)


@pytest.mark.parametrize("angle", [1e-9, 0.3, 2.0, math.pi - 1e-7])
def test_quaternions_and_logs_match_rodrigues(angle):
    """q = (cos θ/2, sin θ/2·u) is the rotation by θ about u; log gives θ·u back; the
    quaternion of a matrix is that q (q0 ≥ 0), also near θ = π."""
    u = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    q = np.concatenate([[math.cos(angle / 2)], math.sin(angle / 2) * u])
    R = rodrigues(u, angle)
    np.testing.assert_allclose(ori.quaternion_matrix(q), R, atol=1e-14)
    np.testing.assert_allclose(ori.matrix_quaternion(R), q, atol=1e-9)
    np.testing.assert_allclose(ori.rotation_log(R), angle * u, atol=1e-9)


def test_left_jacobian_inverse_against_differences():
    """log(exp(−u)·exp(e)) = e − J_l⁻¹(e)·u + O(u²), at a large e."""
    e = np.array([0.4, -0.7, 0.2])
    h = 1e-6
    num = np.empty((3, 3))
    for k in range(3):
        u = np.zeros(3)
        u[k] = h
        plus = ori.rotation_log(kin.rotvec_matrix(-u) @ kin.rotvec_matrix(e))
        minus = ori.rotation_log(kin.rotvec_matrix(u) @ kin.rotvec_matrix(e))
        num[:, k] = -(plus - minus) / (2 * h)
    np.testing.assert_allclose(ori.left_jacobian_inverse(e), num, atol=1e-8)


@pytest.fixture(scope="module")
def problem():
    """A fit's problem on a perturbed model, the probe measured at random orientations
    (mrad to 50 mrad from the prediction) with an unknown mounting, base references noisy
    (so the registration is an unknown)."""
    robot = parse_robot(ROBOT, {}, "robot.yaml")
    rng = np.random.default_rng(4)
    model = kin.Model.nominal(robot)
    scale = np.where([p.is_angle for p in model.catalogue], 1e-3, 1.0)
    dev = rng.normal(0, 0.5, 72) * scale * [not p.passive_offset for p in model.catalogue]
    model = model.with_deviation(dev)
    d = setpoints(robot, 6, 3)
    fk = kin.forward(model, d)
    T = fk.T
    R_T = T[:, :3, :3] @ kin.rotvec_matrix(rng.normal(0, 0.03, (6, 3)))
    points = np.einsum("nij,kj->nki", T[:, :3, :3], robot.target_array) + T[:, None, :3, 3]
    orientations = np.full((6, 4, 3, 3), np.nan)
    orientations[:, 3] = R_T
    base = {n: p + rng.normal(0, 0.01, 3) for n, p in robot.base_references.items()}
    meas = Measurements([f"P{k}" for k in range(6)], d, points, np.ones((6, 4), bool),
                        base, orientations=orientations)
    pb = _Problem(robot, meas, "complete", "ls", model, None, None, None, MANUFACTURING, 2e-4)
    st = pb.evaluate(model, Registration(kin.rotvec_matrix(np.array([0.01, -0.02, 0.03])),
                                         np.array([5.0, -3.0, 2.0]), False))
    return pb, st


def _orientation_rows(pb, A: np.ndarray) -> np.ndarray:
    """The orientation rows of the stacked system: after each pose's 12 point rows."""
    per = 3 * 4 + 3
    return np.concatenate([A[n * per + 12:(n + 1) * per] for n in range(A.shape[0] // per)])


def test_orientation_rows_against_differences_of_the_kinematics(problem):
    """Every unknown's orientation column (parameters through FK, REG.*, PROBE.*) is
    −∂e/∂(scaled unknown) / σ, with e recomputed by FK at ± h."""
    pb, st = problem
    assert pb.probes.unknowns == ["PROBE.TM.rx", "PROBE.TM.ry", "PROBE.TM.rz"]
    cols = np.arange(len(pb.names))
    B = np.vstack(list(pb.blocks(st, pb.meas.mask, cols, n_par=0)))
    A = _orientation_rows(pb, B[:, :-1])
    np.testing.assert_allclose(_orientation_rows(pb, B[:, -1:])[:, 0],
                               st.e[:, 0].ravel() / 2e-4)
    main = pb.idx.size + pb.n_reg
    h = 1e-5
    checked = [0, 3, 7, 20, 33, 47, 60, *range(pb.idx.size, len(pb.names))]
    for j in checked:
        step = np.zeros(len(pb.names))
        step[j] = h * pb.scale[j]
        e = []
        for s in (step, -step):
            new = pb.evaluate(*_apply(st.model, st.reg, pb.idx, s[:main]),
                              mounts=pb.probes.stepped(st.mounts, s[main:]))
            e.append(new.e[:, 0].ravel())
        num = -(e[0] - e[1]) / (2 * h) / 2e-4
        np.testing.assert_allclose(A[:, j], num, atol=1e-5 * max(1.0, np.abs(num).max()),
                                   err_msg=pb.names[j])
