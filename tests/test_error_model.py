"""The error model (prrucal.model.error_model, METHOD §2–4) against finite differences of the FK."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from prrucal.model import error_model as em
from prrucal.model import kinematics as kin
from prrucal.model import limb as lb
from prrucal.model.robot import Robot

NP = lb.PARAMS_PER_LIMB


@pytest.fixture(params=["sample_robot", "other_robot"])
def robot(request) -> Robot:
    return request.getfixturevalue(request.param)


def random_deviation(robot: Robot, rng: np.random.Generator, mm: float = 0.3,
                     rad: float = 1e-3) -> np.ndarray:
    cat = lb.catalogue(robot)
    return rng.normal(size=len(cat)) * np.array([rad if p.is_angle else mm for p in cat])


def setup(robot: Robot, seed: int, n: int = 6) -> tuple[kin.Model, kin.KinematicsResult]:
    """A model with random deviations and its IK at n random workspace poses."""
    rng = np.random.default_rng(seed)
    model = kin.Model.nominal(robot).with_deviation(random_deviation(robot, rng))
    z = rng.uniform(*robot.z_limits, n)
    alpha, beta = rng.uniform(-robot.tilt, robot.tilt, (2, n))
    ik = kin.inverse(model, z, alpha, beta)
    assert np.all(ik.ok)
    return model, ik


def shifted(model: kin.Model, delta: np.ndarray) -> kin.Model:
    return dataclasses.replace(model, params=model.params + delta)


def platform_twist(fk_new: kin.KinematicsResult, fk_old: kin.KinematicsResult) -> np.ndarray:
    return kin.closure_residual(fk_new.T, fk_old.T)


# ---------------------------------------------------------------- projections


def test_left_null_space_annihilates_passive_twists(robot):
    model, ik = setup(robot, 1, n=20)
    for i in range(3):
        _, J_a, J_p, _ = kin.limb_jacobians(model, i, ik.joints[:, i], parameters=False)
        N_i = kin.left_null_space(J_p)
        assert N_i.shape == (20, 2, 6)
        np.testing.assert_allclose(N_i @ J_p, 0.0, atol=1e-9)
        np.testing.assert_allclose(N_i @ N_i.transpose(0, 2, 1),
                                   np.broadcast_to(np.eye(2), (20, 2, 2)), atol=1e-12)
        # the actuator is not a passive motion: N_i sees it (else the limb is singular)
        assert np.all(np.linalg.norm(N_i @ J_a[:, :, None], axis=(1, 2)) > 1e-3)


def test_platform_error_matrix_is_consistent_with_every_limb(robot):
    """M·δε differs from J_ε,i·δε_i only by a passive motion of limb i (d held fixed)."""
    model, ik = setup(robot, 2, n=10)
    M = em.platform_error_matrix(model, ik.coords, ik.joints)
    assert M.shape == (10, 6, 3 * NP)
    for i in range(3):
        _, _, J_p, J_eps = kin.limb_jacobians(model, i, ik.joints[:, i])
        own = np.zeros_like(M)
        own[:, :, i * NP:(i + 1) * NP] = J_eps
        diff = M - own
        for k in range(10):
            coef = np.linalg.lstsq(J_p[k], diff[k], rcond=None)[0]
            np.testing.assert_allclose(J_p[k] @ coef, diff[k], atol=1e-8)


# ---------------------------------------------------------------- against the numerical FK


def test_platform_error_matrix_matches_fk_finite_differences(robot):
    model, ik = setup(robot, 3)
    fk0 = kin.forward(model, ik.d, guess=ik.coords)
    assert np.all(fk0.ok)
    M = em.platform_error_matrix(model, fk0.coords, fk0.joints)
    h = 1e-5
    for k, par in enumerate(model.catalogue):
        step = np.zeros(3 * NP)
        step[k] = h
        plus = kin.forward(shifted(model, step), ik.d, guess=fk0.coords)
        minus = kin.forward(shifted(model, -step), ik.d, guess=fk0.coords)
        assert np.all(plus.ok) and np.all(minus.ok)
        fd = (platform_twist(plus, fk0) - platform_twist(minus, fk0)) / (2 * h)
        tol = 1e-6 * (1.0 + np.abs(M[:, :, k]).max())
        np.testing.assert_allclose(M[:, :, k], fd, atol=tol, rtol=0, err_msg=par.name)
        if par.passive_offset:  # a passive-joint zero offset cannot move the platform
            np.testing.assert_allclose(M[:, :, k], 0.0, atol=1e-9, err_msg=par.name)


def test_u_defects_move_the_platform(robot):
    """The complete model needs the U defects: their columns are not zero (DESIGN §5)."""
    model, ik = setup(robot, 4)
    M = em.platform_error_matrix(model, ik.coords, ik.joints)
    for k, par in enumerate(model.catalogue):
        if par.u_defect:
            assert np.abs(M[:, :, k]).max() > 1e-2, par.name


def test_linear_prediction_of_a_small_parameter_change(robot):
    """N⁻¹·G·δε against FK(ε + δε) − FK(ε) (METHOD §6)."""
    model, ik = setup(robot, 5, n=10)
    rng = np.random.default_rng(55)
    fk0 = kin.forward(model, ik.d)
    M = em.platform_error_matrix(model, fk0.coords, fk0.joints)
    for scale, rel in ((1e-4, 1e-5), (1.0, 0.05)):
        delta = scale * random_deviation(robot, rng)
        fk1 = kin.forward(shifted(model, delta), ik.d, guess=fk0.coords)
        assert np.all(fk1.solved)
        actual = platform_twist(fk1, fk0)
        predicted = M @ delta
        err = np.linalg.norm(predicted - actual, axis=1)
        assert np.all(err <= rel * np.linalg.norm(actual, axis=1) + 1e-10), (scale, err)


def test_predict_positions_and_jacobian(robot):
    model, ik = setup(robot, 6, n=5)
    targets = robot.target_array
    pred = em.predict(model, ik.d, targets)
    assert pred.positions.shape == (5, len(targets), 3)
    assert pred.jacobian.shape == (5, len(targets), 3, 3 * NP)
    # positions: p + R·t straight from the IK pose
    R = kin.pose_matrix(ik.coords)[:, :3, :3]
    expected = np.einsum("nij,kj->nki", R, targets) + ik.coords[:, None, :3]
    np.testing.assert_allclose(pred.positions, expected, atol=1e-9)
    # M itself is checked against the FK above; here the target mapping, on a subset
    h = 1e-5
    subset = [k for k, p in enumerate(model.catalogue) if p.u_defect or k % 7 == 0]
    for k in subset:
        par = model.catalogue[k]
        step = np.zeros(3 * NP)
        step[k] = h
        plus = em.predict(shifted(model, step), ik.d, targets, jacobian=False, guess=ik.coords)
        minus = em.predict(shifted(model, -step), ik.d, targets, jacobian=False,
                           guess=ik.coords)
        fd = (plus.positions - minus.positions) / (2 * h)
        tol = 1e-6 * (1.0 + np.abs(pred.jacobian[..., k]).max())
        np.testing.assert_allclose(pred.jacobian[..., k], fd, atol=tol, rtol=0,
                                   err_msg=par.name)


@pytest.mark.filterwarnings("ignore::RuntimeWarning")
def test_predict_keeps_failed_setpoints_as_nan(sample_robot):
    model, ik = setup(sample_robot, 7, n=3)
    d = np.vstack([ik.d, [[0.0, 0.0, 1000.0]], [[np.nan, 100.0, 100.0]]])
    pred = em.predict(model, d, sample_robot.target_array)
    assert pred.positions.shape[0] == 5 and pred.jacobian.shape[0] == 5
    assert np.all(pred.fk.ok[:3]) and not np.any(pred.fk.ok[3:])
    assert np.all(np.isfinite(pred.jacobian[:3])) and np.all(np.isnan(pred.jacobian[3:]))
