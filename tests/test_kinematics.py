"""Limb chain, batch IK/FK (prrucal.model.kinematics) against DESIGN §1–4 and finite differences.

Expected values come from DESIGN (the §3 table, d_ref, the §4 parasitic figures) or from an
independent construction (tests/reference_geometry.py, plain vector geometry below), never
from the library's own output.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from reference_geometry import reference_ik
from scipy.spatial.transform import Rotation

from prrucal.model import kinematics as kin
from prrucal.model import limb as lb
from prrucal.model.robot import Robot

AZIMUTHS = np.radians([0.0, 120.0, 240.0])  # DESIGN §2
EZ = np.array([0.0, 0.0, 1.0])


# ---------------------------------------------------------------- helpers


@pytest.fixture(params=["sample_robot", "other_robot"])
def robot(request) -> Robot:
    return request.getfixturevalue(request.param)


def limb_axes(phi: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """x_L, y_L, z_L of limb frame {L} (DESIGN §2) in {A}."""
    return (np.array([np.cos(phi), np.sin(phi), 0.0]),
            np.array([-np.sin(phi), np.cos(phi), 0.0]), EZ)


def workspace_poses(robot: Robot, rng: np.random.Generator, n: int, tilt_deg: float = 15.0,
                    z_range: tuple[float, float] | None = None):
    lo, hi = robot.z_limits if z_range is None else z_range
    z = rng.uniform(lo, hi, n)
    alpha, beta = np.radians(rng.uniform(-tilt_deg, tilt_deg, (2, n)))
    return z, alpha, beta


def random_deviation(robot: Robot, rng: np.random.Generator, mm: float = 0.3,
                     rad: float = 1e-3) -> np.ndarray:
    """Deviation (72,) with σ = ``mm`` for lengths, ``rad`` for angles."""
    cat = lb.catalogue(robot)
    size = np.array([rad if p.is_angle else mm for p in cat])
    return rng.normal(size=len(cat)) * size


def reference_joints(robot: Robot) -> np.ndarray:
    """(d_ref, q1..q4) at the reference pose; d_ref from DESIGN §3 written out here."""
    dr = robot.base_radius - robot.platform_radius
    d_ref = robot.reference_height - robot.link2 - np.sqrt(robot.link1**2 - dr**2)
    return np.r_[d_ref, lb.reference_passive_angles(robot)]


def element_index(robot: Robot, limb: int, key: str) -> int:
    """Position in the limb chain of the element carrying parameter ``key`` (e.g. 'R2.a')."""
    names = [p.name for p in lb.catalogue(robot)][limb * lb.PARAMS_PER_LIMB:]
    k = names.index(f"L{limb + 1}.{key}")
    return next(n for n, el in enumerate(lb.limb_elements(limb)) if el.param == k)


def rotation(coords: np.ndarray) -> np.ndarray:
    """R_AB = Rx(α)·Ry(β)·Rz(γ) straight from scipy (DESIGN §2)."""
    return Rotation.from_euler("XYZ", coords[:, 3:]).as_matrix()


def twist_fd(T_plus: np.ndarray, T_minus: np.ndarray, T0: np.ndarray, h: float) -> np.ndarray:
    """Central-difference spatial twist (N,6) from poses at ±h around T0."""
    return (kin.closure_residual(T_plus, T0) - kin.closure_residual(T_minus, T0)) / (2 * h)


# ---------------------------------------------------------------- conventions


def test_pose_matrix_is_intrinsic_xyz():
    rng = np.random.default_rng(11)
    coords = np.hstack([rng.uniform(-100, 100, (20, 3)), rng.uniform(-1.0, 1.0, (20, 3))])
    T = kin.pose_matrix(coords)
    np.testing.assert_allclose(T[:, :3, :3], rotation(coords), atol=1e-14)
    np.testing.assert_allclose(T[:, :3, 3], coords[:, :3], atol=0)
    np.testing.assert_allclose(kin.pose_coords(T), coords, atol=1e-12)


def test_coordinate_twist_map_matches_finite_differences():
    rng = np.random.default_rng(12)
    coords = np.hstack([rng.uniform(-50, 50, (10, 2)), rng.uniform(350, 450, (10, 1)),
                        rng.uniform(-0.3, 0.3, (10, 3))])
    E = kin.coordinate_twist_map(coords)
    T0, h = kin.pose_matrix(coords), 1e-6
    for k in range(6):
        step = np.zeros(6)
        step[k] = h
        fd = twist_fd(kin.pose_matrix(coords + step), kin.pose_matrix(coords - step), T0, h)
        np.testing.assert_allclose(E[:, :, k], fd, atol=1e-6, err_msg=f"coordinate {k}")


def test_catalogue_is_named_and_complete(sample_robot):
    cat = lb.catalogue(sample_robot)
    assert len(cat) == 3 * lb.PARAMS_PER_LIMB == 72
    names = [p.name for p in cat]
    assert len(set(names)) == 72
    for key in ("L2.R1.alpha", "L3.U.alpha", "L1.P.offset", "L1.U.a"):
        assert key in names
    assert {p.unit for p in cat} == {"mm", "rad"}
    u = [p.name for p in cat if p.u_defect]
    assert sorted(u) == sorted(f"L{i}.U.{s}" for i in (1, 2, 3) for s in ("a", "alpha"))


# ---------------------------------------------------------------- DESIGN §3 at the reference


def test_reference_pose_twists_match_design_table(robot):
    """Joint twists at (d_ref, reference passive angles), zero deviation = DESIGN §3 table."""
    model = kin.Model.nominal(robot)
    r1, r2, l2, h = (robot.base_radius, robot.platform_radius, robot.link2,
                     robot.reference_height)
    j = reference_joints(robot)
    for i, phi in enumerate(AZIMUTHS):
        xl, yl, zl = limb_axes(phi)
        S = r1 * xl + j[0] * zl
        C = r2 * xl + (h - l2) * zl
        B = r2 * xl + h * zl
        expected = np.column_stack([
            np.r_[np.zeros(3), zl],          # P along z_L
            np.r_[yl, np.cross(S, yl)],      # R1 along y_L through S
            np.r_[yl, np.cross(C, yl)],      # R2 along y_L through C
            np.r_[xl, np.cross(B, xl)],      # U1 along x_L through B
            np.r_[zl, np.cross(B, zl)],      # U2 along z_L through B
        ])
        T, J_a, J_p, _ = kin.limb_jacobians(model, i, j[None])
        got = np.column_stack([J_a[0], J_p[0]])
        np.testing.assert_allclose(got, expected, atol=1e-9, err_msg=f"limb {i + 1}")
        # and the chain ends at the reference pose: R_AB = I, p = (0, 0, h)
        ref = np.eye(4)
        ref[2, 3] = h
        np.testing.assert_allclose(T[0], ref, atol=1e-9)


def test_reference_pose_round_trip(robot):
    model = kin.Model.nominal(robot)
    ik = kin.inverse(model, robot.reference_height, 0.0, 0.0)
    assert list(ik.status) == ["ok"]
    np.testing.assert_allclose(ik.d[0], np.full(3, reference_joints(robot)[0]), atol=1e-9)
    np.testing.assert_allclose(ik.coords[0], [0, 0, robot.reference_height, 0, 0, 0],
                               atol=1e-12)
    fk = kin.forward(model, ik.d)
    np.testing.assert_allclose(fk.coords[0], ik.coords[0], atol=1e-9)
    assert np.isfinite(fk.condition[0]) and fk.condition[0] >= 1.0


# ---------------------------------------------------------------- FK ∘ IK


def _assert_round_trip(model: kin.Model, z, alpha, beta) -> kin.KinematicsResult:
    ik = kin.inverse(model, z, alpha, beta)
    assert np.all(ik.status == "ok"), np.unique(ik.status, return_counts=True)
    np.testing.assert_allclose(ik.coords[:, 2], z, atol=1e-9)
    np.testing.assert_allclose(ik.coords[:, 3], alpha, atol=1e-12)
    np.testing.assert_allclose(ik.coords[:, 4], beta, atol=1e-12)
    fk = kin.forward(model, ik.d)
    assert np.all(fk.status == "ok"), np.unique(fk.status, return_counts=True)
    np.testing.assert_allclose(fk.coords, ik.coords, atol=1e-9, rtol=0)
    np.testing.assert_allclose(fk.joints, ik.joints, atol=1e-9, rtol=0)
    return ik


def test_fk_recovers_ik_poses_nominal(robot):
    rng = np.random.default_rng(21)
    _assert_round_trip(kin.Model.nominal(robot), *workspace_poses(robot, rng, 300))


def test_fk_recovers_ik_poses_with_deviations(robot):
    rng = np.random.default_rng(22)
    nominal = kin.Model.nominal(robot)
    model = nominal.with_deviation(random_deviation(robot, rng))
    assert not model.is_nominal
    z, alpha, beta = workspace_poses(robot, rng, 200)
    ik = _assert_round_trip(model, z, alpha, beta)
    # the closure holds limb by limb, independently of forward()
    T = kin.pose_matrix(ik.coords)
    for i in range(3):
        np.testing.assert_allclose(kin.limb_pose(model, i, ik.joints[:, i]), T, atol=1e-9)
    # sanity: a calibrated model does not give the nominal setpoints
    ik0 = kin.inverse(nominal, z, alpha, beta)
    diff = np.abs(ik.d - ik0.d)
    assert diff.max() > 0.1 and np.median(diff) > 1e-3


# ---------------------------------------------------------------- independent limb geometry


def test_ik_satisfies_design_limb_geometry(robot):
    """DESIGN §1–3 checked with plain vectors: planes, link lengths, axis perpendicularity."""
    rng = np.random.default_rng(31)
    model = kin.Model.nominal(robot)
    ik = kin.inverse(model, *workspace_poses(robot, rng, 100))
    assert np.all(ik.ok)
    r1, r2, l1, l2 = robot.base_radius, robot.platform_radius, robot.link1, robot.link2
    R, p = rotation(ik.coords), ik.coords[:, :3]
    w = R[:, :, 2]  # platform normal = U2 in the nominal model
    for i, phi in enumerate(AZIMUTHS):
        xl, yl, zl = limb_axes(phi)
        joints = ik.joints[:, i]
        d = joints[:, 0]
        B = p + R @ (r2 * xl)
        S = r1 * xl + d[:, None] * zl
        np.testing.assert_allclose(B @ yl, 0.0, atol=1e-9, err_msg="B off the limb plane")
        # C: origin of the frame after R2.a, from the chain evaluated partially
        elements = lb.limb_elements(i)
        params = model.limb_params(i)
        def origin_after(key: str, i=i, elements=elements, params=params, joints=joints):
            upto = elements[:element_index(robot, i, key) + 1]
            return lb.chain(upto, params, joints)[0][:, :3, 3]

        C = origin_after("R2.a")
        B_chain = origin_after("U1.d")
        np.testing.assert_allclose(B_chain, B, atol=1e-9, err_msg="U centre ≠ p + R·b_i")
        np.testing.assert_allclose(np.linalg.norm(C - S, axis=1), l1, atol=1e-9)
        np.testing.assert_allclose(np.linalg.norm(B - C, axis=1), l2, atol=1e-9)
        np.testing.assert_allclose(C @ yl, 0.0, atol=1e-9)
        assert np.all(C @ zl > d), "slider must lie below R2 (DESIGN §3)"
        # C by construction: link 2 ⟂ y_L and ⟂ U1 = y_L × w, pointing up
        u1 = np.cross(yl, w)
        u1 /= np.linalg.norm(u1, axis=1, keepdims=True)
        np.testing.assert_allclose(C, B - l2 * np.cross(u1, yl), atol=1e-9)
        # joint axes from the chain's twists
        _, J_a, J_p, _ = kin.limb_jacobians(model, i, joints, parameters=False)
        a_r1, a_r2, a_u1, a_u2 = (J_p[:, :3, k] for k in range(4))
        link2 = (B - C) / l2
        dot = lambda a, b: np.einsum("ni,ni->n", a, b)  # noqa: E731
        np.testing.assert_allclose(np.abs(a_r1 @ yl), 1.0, atol=1e-12)
        np.testing.assert_allclose(np.abs(a_r2 @ yl), 1.0, atol=1e-12)
        np.testing.assert_allclose(dot(a_u2, w), 1.0, atol=1e-12)
        np.testing.assert_allclose(dot(link2, a_u1), 0.0, atol=1e-12)
        np.testing.assert_allclose(dot(a_u1, a_u2), 0.0, atol=1e-12)
        np.testing.assert_allclose(dot(a_u1, a_r1), 0.0, atol=1e-12)
        np.testing.assert_allclose(dot(a_u1, a_r2), 0.0, atol=1e-12)
        # each twist's line passes through its DESIGN point: moment = point × axis
        np.testing.assert_allclose(J_a[:, :3], 0.0, atol=1e-15)
        np.testing.assert_allclose(J_a[:, 3:], np.broadcast_to(zl, J_a[:, 3:].shape),
                                   atol=1e-12)
        for axis, point, name in ((a_r1, S, "R1"), (a_r2, C, "R2"), (a_u1, B, "U1"),
                                  (a_u2, B, "U2")):
            k = ["R1", "R2", "U1", "U2"].index(name)
            np.testing.assert_allclose(J_p[:, 3:, k], np.cross(point, axis), atol=1e-9,
                                       err_msg=f"limb {i + 1} {name} twist")


# ---------------------------------------------------------------- analytic vs numerical


def test_limb_jacobians_match_finite_differences(robot):
    rng = np.random.default_rng(41)
    model = kin.Model.nominal(robot).with_deviation(random_deviation(robot, rng))
    n = 8
    joints = reference_joints(robot) + np.column_stack(
        [rng.uniform(-30, 30, n), rng.uniform(-0.2, 0.2, (n, 4))])
    h = 1e-6
    for i in range(3):
        T0, J_a, J_p, J_eps = kin.limb_jacobians(model, i, joints)
        np.testing.assert_allclose(T0, kin.limb_pose(model, i, joints), atol=1e-12)
        J_joint = np.concatenate([J_a[:, :, None], J_p], axis=2)
        for k in range(lb.N_JOINTS):
            step = np.zeros(lb.N_JOINTS)
            step[k] = h
            fd = twist_fd(kin.limb_pose(model, i, joints + step),
                          kin.limb_pose(model, i, joints - step), T0, h)
            np.testing.assert_allclose(J_joint[:, :, k], fd, atol=1e-6,
                                       err_msg=f"limb {i + 1} joint {k}")
        for k in range(lb.PARAMS_PER_LIMB):
            col = i * lb.PARAMS_PER_LIMB + k
            plus, minus = model.params.copy(), model.params.copy()
            plus[col] += h
            minus[col] -= h
            fd = twist_fd(kin.limb_pose(dataclasses.replace(model, params=plus), i, joints),
                          kin.limb_pose(dataclasses.replace(model, params=minus), i, joints),
                          T0, h)
            np.testing.assert_allclose(J_eps[:, :, k], fd, atol=1e-6,
                                       err_msg=model.catalogue[col].name)


# ---------------------------------------------------------------- DESIGN §4 checks


def test_ik_matches_independent_reference_on_other_geometry(other_robot):
    """Must-show: 200 poses, ±12° tilt, ±35 mm about h, against tests/reference_geometry."""
    robot = other_robot
    rng = np.random.default_rng(61)
    h = robot.reference_height
    z, alpha, beta = workspace_poses(robot, rng, 200, tilt_deg=12.0, z_range=(h - 35, h + 35))
    model = kin.Model.nominal(robot)
    ik = kin.inverse(model, z, alpha, beta)
    ref = reference_ik(robot, z, alpha, beta)
    assert np.all(ik.ok)
    np.testing.assert_allclose(ik.d, ref["d"], atol=1e-6, rtol=0)
    np.testing.assert_allclose(ik.coords[:, 0], ref["x"], atol=1e-6, rtol=0)
    np.testing.assert_allclose(ik.coords[:, 1], ref["y"], atol=1e-6, rtol=0)
    np.testing.assert_allclose(np.degrees(ik.coords[:, 5]), np.degrees(ref["gamma"]),
                               atol=1e-6, rtol=0)
    # forward of the reference setpoints returns the commanded z, α, β (and its x, y, γ)
    fk = kin.forward(model, ref["d"])
    assert np.all(fk.ok)
    np.testing.assert_allclose(fk.coords[:, 2], z, atol=1e-6, rtol=0)
    np.testing.assert_allclose(fk.coords[:, 3], alpha, atol=1e-6, rtol=0)
    np.testing.assert_allclose(fk.coords[:, 4], beta, atol=1e-6, rtol=0)
    np.testing.assert_allclose(fk.coords[:, :2], np.column_stack([ref["x"], ref["y"]]),
                               atol=1e-6, rtol=0)
    np.testing.assert_allclose(fk.coords[:, 5], ref["gamma"], atol=1e-8, rtol=0)


def test_parasitic_motion_at_15_degrees(sample_robot):
    """DESIGN §4: at α = β = 15°, |y| ≈ 5 mm and |γ| ≈ 2° on the sample geometry."""
    robot = sample_robot
    z = np.linspace(*robot.z_limits, 5)
    t = np.radians(15.0)
    ik = kin.inverse(kin.Model.nominal(robot), z, np.full(5, t), np.full(5, t))
    assert np.all(ik.ok)
    assert np.all((np.abs(ik.coords[:, 1]) > 4.0) & (np.abs(ik.coords[:, 1]) < 6.0))
    gamma = np.degrees(np.abs(ik.coords[:, 5]))
    assert np.all((gamma > 1.5) & (gamma < 2.5))
    # none at the level platform
    level = kin.inverse(kin.Model.nominal(robot), z, np.zeros(5), np.zeros(5))
    np.testing.assert_allclose(level.coords[:, [0, 1, 5]], 0.0, atol=1e-12)


# ---------------------------------------------------------------- reachability and status


def test_actuator_limits_are_reported(sample_robot):
    model = kin.Model.nominal(sample_robot)
    lo, hi = sample_robot.actuator_limits
    h = sample_robot.reference_height
    # the slider follows z one to one at a level pose: d = d_ref + (z − h)
    d_ref = reference_joints(sample_robot)[0]
    z = np.array([h, h + (hi - d_ref) + 5.0, h - (d_ref - lo) - 5.0, h + 1000.0])
    ik = kin.inverse(model, z, np.zeros(4), np.zeros(4))
    assert list(ik.status) == ["ok", "actuator_limit", "actuator_limit", "actuator_limit"]
    np.testing.assert_allclose(ik.d[:, 0], d_ref + z - h, atol=1e-9)
    # tight limits on the same poses inside the z range
    tight = kin.Model.nominal(dataclasses.replace(sample_robot,
                                                  actuator_limits=(d_ref - 1, d_ref + 1)))
    z2 = np.array([h, h + 10.0, h - 10.0])
    ik2 = kin.inverse(tight, z2, np.zeros(3), np.zeros(3))
    assert list(ik2.status) == ["ok", "actuator_limit", "actuator_limit"]


@pytest.mark.filterwarnings("ignore::RuntimeWarning")
def test_impossible_poses_are_no_solution_and_never_dropped(sample_robot):
    rng = np.random.default_rng(81)
    nominal = kin.Model.nominal(sample_robot)
    h = sample_robot.reference_height
    # β = 120°: limb 1's R2 lies farther than link1 from its slider axis — cannot close;
    # a NaN angle cannot close either. (z alone never makes a pose impossible: the slider
    # height is unbounded in the geometry, so z far above reach is 'actuator_limit', above.)
    z = np.array([h, h, h + 10, h, h + 2000.0])
    alpha = np.array([0.0, 0.0, 0.05, np.nan, 0.0])
    beta = np.array([0.0, np.radians(120.0), -0.05, 0.0, 0.0])
    expected = ["ok", "no_solution", "ok", "no_solution", "actuator_limit"]
    for model in (nominal, nominal.with_deviation(random_deviation(sample_robot, rng))):
        ik = kin.inverse(model, z, alpha, beta)
        assert ik.coords.shape == (5, 6) and ik.joints.shape == (5, 3, 5)
        assert ik.status.shape == (5,) and ik.condition.shape == (5,)
        assert list(ik.status) == expected
        # the good poses are the same as when solved alone
        alone = kin.inverse(model, z[[0, 2]], alpha[[0, 2]], beta[[0, 2]])
        np.testing.assert_allclose(ik.coords[[0, 2]], alone.coords, atol=1e-12)
        np.testing.assert_allclose(ik.joints[[0, 2]], alone.joints, atol=1e-12)


@pytest.mark.filterwarnings("ignore::RuntimeWarning")
def test_inverse_non_finite_z_is_no_solution(sample_robot):
    h = sample_robot.reference_height
    ik = kin.inverse(kin.Model.nominal(sample_robot), [h, np.nan, np.inf], np.zeros(3),
                     np.zeros(3))
    assert list(ik.status) == ["ok", "no_solution", "no_solution"]


@pytest.mark.filterwarnings("ignore::RuntimeWarning")
def test_forward_reports_setpoints_that_cannot_close(sample_robot):
    model = kin.Model.nominal(sample_robot)
    d_ref = reference_joints(sample_robot)[0]
    # B1, B3 are 150·√3 ≈ 260 mm apart but their sliders differ by 1000 mm (> 2·(l1 + l2))
    d = np.array([[d_ref, d_ref, d_ref], [0.0, 0.0, 1000.0], [np.nan, d_ref, d_ref],
                  [d_ref + 5, d_ref - 5, d_ref]])
    fk = kin.forward(model, d)
    assert fk.coords.shape == (4, 6) and fk.status.shape == (4,)
    assert fk.status[0] == "ok" and fk.status[3] == "ok"
    assert fk.status[1] != "ok" and fk.status[2] != "ok"
    # what is reported 'ok' really closes
    ok = fk.ok
    T = kin.pose_matrix(fk.coords[ok])
    for i in range(3):
        np.testing.assert_allclose(kin.limb_pose(model, i, fk.joints[ok, i]), T, atol=1e-9)
    np.testing.assert_allclose(fk.d[ok], d[ok], atol=0)


def test_forward_result_is_independent_of_batch_neighbours(sample_robot):
    rng = np.random.default_rng(91)
    model = kin.Model.nominal(sample_robot).with_deviation(random_deviation(sample_robot, rng))
    ik = kin.inverse(model, *workspace_poses(sample_robot, rng, 20))
    d = np.vstack([ik.d, [[0.0, 0.0, 1000.0]]])
    fk = kin.forward(model, d)
    assert len(fk.status) == 21 and fk.status[-1] != "ok"
    np.testing.assert_allclose(fk.coords[:20], ik.coords, atol=1e-9)


# ---------------------------------------------------------------- forward: start and branch

def test_forward_default_guess_points_the_right_way(sample_robot):
    rng = np.random.default_rng(101)
    z, alpha, beta = workspace_poses(sample_robot, rng, 50, tilt_deg=10.0)
    ref = reference_ik(sample_robot, z, alpha, beta)
    guess = kin._initial_guess(sample_robot, ref["d"])
    np.testing.assert_allclose(np.degrees(guess[:, 3]), np.degrees(alpha), atol=2.0)
    np.testing.assert_allclose(np.degrees(guess[:, 4]), np.degrees(beta), atol=2.0)


def test_forward_returns_the_pose_or_a_failure(sample_robot):
    alpha, beta = np.radians([34.0]), np.radians([10.0])
    ref = reference_ik(sample_robot, 380.0, alpha, beta)
    lo, hi = sample_robot.actuator_limits
    assert np.all((ref["d"] >= lo) & (ref["d"] <= hi))
    fk = kin.forward(kin.Model.nominal(sample_robot), ref["d"])
    assert fk.status[0] in ("workspace_limit", "other_assembly", "not_converged")
    if fk.solved[0]:  # a pose is reported only if it is the right one
        np.testing.assert_allclose(fk.coords[0, 2:5], [380.0, alpha[0], beta[0]], atol=1e-6)


@pytest.mark.filterwarnings("ignore::RuntimeWarning")
def test_forward_ok_means_the_design_assembly_mode(sample_robot):
    rng = np.random.default_rng(0)
    model = kin.Model.nominal(sample_robot)
    d = reference_joints(sample_robot)[0] + rng.uniform(-100, 100, (2000, 3))
    fk = kin.forward(model, d)
    ok = fk.solved
    assert ok.sum() > 1000
    assert np.all(np.abs(fk.coords[ok, 3:]) <= np.pi)
    back = kin.inverse(model, fk.coords[ok, 2], fk.coords[ok, 3], fk.coords[ok, 4])
    np.testing.assert_allclose(back.d, d[ok], atol=1e-6)


def test_closed_form_wrenches_are_reciprocal_and_give_the_same_condition(sample_robot):
    """The nominal IK's closed-form wrenches span the left null space of the D-H J_p, and the
    singularity figure does not depend on which basis of that space is used."""
    rng = np.random.default_rng(5)
    model = kin.Model.nominal(sample_robot)
    z, alpha, beta = workspace_poses(sample_robot, rng, 40)
    coords, joints, _, wrenches = kin._nominal_ik(sample_robot, z, alpha, beta)
    for i in range(3):
        _, _, J_p, _ = kin.limb_jacobians(model, i, joints[:, i], parameters=False)
        W = wrenches[:, 2 * i:2 * i + 2]
        scale = np.abs(W).max() * np.abs(J_p).max()
        assert np.abs(W @ J_p).max() < 1e-12 * scale
        assert np.all(np.linalg.matrix_rank(W) == 2)
    np.testing.assert_allclose(kin.wrench_condition(sample_robot, wrenches),
                               kin.condition_number(model, coords, joints), rtol=1e-9)
