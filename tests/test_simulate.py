"""The virtual machine (prrucal.simulate): closure, IK/FK, perturbations, tracker rows."""

from __future__ import annotations

import numpy as np
import pytest
import yaml
from reference_geometry import reference_ik
from scipy.spatial.transform import Rotation

from prrucal.errors import PrrucalError
from prrucal.robot import Robot
from prrucal.simulate import (
    ErrorSizes,
    machine_truth,
    make_machine,
    nominal_machine,
    simulate_tracker,
)


@pytest.fixture(scope="module")
def robot() -> Robot:
    return Robot(
        name="test", base_radius=200.0, platform_radius=150.0, link1=250.0, link2=40.0,
        reference_height=400.0, actuator_limits=(20.0, 280.0), z_limits=(360.0, 440.0),
        tilt=np.radians(15.0),
        targets={"T1": np.array([50.0, 86.6025, 30.0]), "T2": np.array([-100.0, 0.0, 30.0]),
                 "T3": np.array([50.0, -86.6025, 30.0])},
        base_references={"A1": np.array([300.0, 0.0, 0.0]),
                         "A2": np.array([-150.0, 259.8076, 0.0]),
                         "A3": np.array([-150.0, -259.8076, 0.0])},
    )


def _task(rng: np.random.Generator, n: int, tilt_deg: float = 12.0):
    z = 400.0 + rng.uniform(-35, 35, n)
    a, b = np.radians(rng.uniform(-tilt_deg, tilt_deg, (2, n)))
    return z, a, b


def test_nominal_reference_closure(robot):
    m = nominal_machine(robot)
    E, _ = m.limb_poses(np.full((1, 3), robot.d_ref), np.zeros((1, 3, 4)))
    expect = np.eye(4)
    expect[2, 3] = robot.reference_height
    np.testing.assert_allclose(E[0], np.broadcast_to(expect, (3, 4, 4)), atol=1e-12)
    T, ok = m.forward(np.full((1, 3), robot.d_ref))
    assert ok.all()
    np.testing.assert_allclose(T[0], expect, atol=1e-10)


@pytest.mark.parametrize("perturbed", [False, True])
def test_forward_inverse_round_trip(robot, perturbed):
    rng = np.random.default_rng(3)
    m = make_machine(robot, rng) if perturbed else nominal_machine(robot)
    d, T, ok = m.inverse(*_task(rng, 300))
    assert ok.all()
    T2, ok2 = m.forward(d)
    assert ok2.all()
    np.testing.assert_allclose(T2[:, :3, :3], T[:, :3, :3], atol=1e-11)
    np.testing.assert_allclose(T2[:, :3, 3], T[:, :3, 3], atol=1e-9)


def test_inverse_matches_reference(robot):
    rng = np.random.default_rng(4)
    z, a, b = _task(rng, 25)
    d, T, ok = nominal_machine(robot).inverse(z, a, b)
    assert ok.all()
    ref = reference_ik(robot, z, a, b)
    np.testing.assert_allclose(d, ref["d"], atol=1e-8)
    np.testing.assert_allclose(T[:, 0, 3], ref["x"], atol=1e-8)
    np.testing.assert_allclose(T[:, 1, 3], ref["y"], atol=1e-8)
    gamma = Rotation.from_matrix(T[:, :3, :3]).as_euler("XYZ")[:, 2]
    np.testing.assert_allclose(gamma, ref["gamma"], atol=1e-8)
    np.testing.assert_allclose(T[:, 2, 3], z, atol=1e-12)


def test_parasitic_motion_size(robot):
    t = np.radians(15.0)
    _, T, ok = nominal_machine(robot).inverse(400.0, t, t)
    assert ok.all()
    gamma = np.degrees(Rotation.from_matrix(T[:, :3, :3]).as_euler("XYZ")[:, 2])
    assert 3.0 < abs(T[0, 1, 3]) < 7.0
    assert 1.0 < abs(gamma[0]) < 3.0


@pytest.mark.parametrize("scale", [1.0, 3.0])
def test_u_defects_present(robot, scale):
    sizes = ErrorSizes()
    m = make_machine(robot, np.random.default_rng(5), error_scale=scale)
    dist, dev = m.u_defects()
    np.testing.assert_allclose(dist, m.u_shift, atol=1e-12)
    np.testing.assert_allclose(dev, m.u_twist, atol=1e-12)
    assert np.all(np.abs(dist) >= 0.5 * sizes.u_distance * scale - 1e-12)
    assert np.all(np.abs(dist) <= 1.5 * sizes.u_distance * scale + 1e-12)
    assert np.all(np.abs(dev) >= 0.5 * sizes.u_angle * scale - 1e-12)
    assert np.all(np.abs(dev) <= 1.5 * sizes.u_angle * scale + 1e-12)
    truth = machine_truth(m)
    for i in range(3):
        limb = truth["limbs"][f"L{i + 1}"]
        assert limb["u_distance"] == pytest.approx(dist[i])
        assert limb["u_angle_deviation_deg"] == pytest.approx(np.degrees(dev[i]))


def test_u_defects_absent_but_rest_perturbed(robot):
    m = make_machine(robot, np.random.default_rng(6), u_defects=False)
    dist, dev = m.u_defects()
    np.testing.assert_allclose(dist, 0.0, atol=1e-12)
    np.testing.assert_allclose(dev, 0.0, atol=1e-12)
    nom = nominal_machine(robot)
    assert np.abs(m.directions - nom.directions).max() > 1e-4
    assert np.abs(m.offsets).max() > 1e-3
    assert np.abs(m.home - nom.home).max() > 1e-3


def test_perturbation_sizes(robot):
    """Errors scale with error_scale and have the documented order of magnitude."""
    nom = nominal_machine(robot)
    m = make_machine(robot, np.random.default_rng(7), error_scale=2.0)
    ang = np.arccos(np.clip(np.sum(m.directions * nom.directions, axis=-1), -1, 1))
    assert 0.2e-3 < np.sqrt(np.mean(ang**2)) < 8e-3
    m0 = make_machine(robot, np.random.default_rng(7), error_scale=0.0)
    np.testing.assert_allclose(m0.directions, nom.directions, atol=1e-15)
    np.testing.assert_allclose(m0.points, nom.points, atol=1e-12)


def test_simulate_tracker_rows_and_noise(robot):
    rng = np.random.default_rng(8)
    m = make_machine(robot, rng)
    d, _, ok = m.inverse(*_task(rng, 200))
    assert ok.all()
    ids = [f"P{k:03d}" for k in range(200)]
    clean = simulate_tracker(robot, m, d, ids, np.random.default_rng(9), noise_mm=0.0)
    noisy = simulate_tracker(robot, m, d, ids, np.random.default_rng(9), noise_mm=0.05)
    assert list(clean.columns) == ["pose_id", "target", "x", "y", "z"]
    base = clean[clean.pose_id == "base"]
    assert list(base.target) == list(robot.base_references)
    assert len(clean) == 3 + 200 * 3
    assert list(clean.target[3:6]) == list(robot.targets)
    # base references and the tracker distance
    refs = robot.base_reference_array
    expect = refs @ m.tracker[:3, :3].T + m.tracker[:3, 3]
    np.testing.assert_allclose(base[["x", "y", "z"]].to_numpy(), expect, atol=1e-9)
    assert 1500 < np.linalg.norm(m.tracker[:3, 3]) < 5000
    # a target row equals tracker·T·p_B
    T, _ = m.forward(d[:1])
    p = m.tracker @ T[0] @ np.append(robot.targets["T1"], 1.0)
    np.testing.assert_allclose(clean.iloc[3][["x", "y", "z"]].to_numpy(float), p[:3], atol=1e-9)
    err = (noisy[["x", "y", "z"]] - clean[["x", "y", "z"]]).to_numpy()
    assert abs(err.std() / 0.05 - 1.0) < 0.1
    assert abs(err.mean()) < 0.01


def test_simulate_tracker_raises_on_failed_pose(robot):
    m = nominal_machine(robot)
    d = np.array([[robot.d_ref] * 3, [robot.d_ref, robot.d_ref, robot.d_ref + 2000.0]])
    with pytest.raises(PrrucalError, match="B"):
        simulate_tracker(robot, m, d, ["A", "B"], np.random.default_rng(0))


def test_forward_reports_unreachable(robot):
    m = make_machine(robot, np.random.default_rng(10))
    h = robot.d_ref
    d = np.array([[h, h, h], [h, h, h + 2000.0], [h - 1500.0, h, h], [h + 5.0, h, h - 5.0]])
    T, ok = m.forward(d)
    assert ok.tolist() == [True, False, False, True]
    assert np.isnan(T[1]).all() and np.isfinite(T[[0, 3]]).all()


def test_machine_truth_plain(robot):
    truth = machine_truth(make_machine(robot, np.random.default_rng(11)))
    text = yaml.safe_dump(truth)
    assert "L3" in text and "tracker" in text
    assert set(truth["limbs"]["L1"]["axes"]) == {"P", "R1", "R2", "U1", "U2"}
