"""Uncertainty propagation (prrucal.uncertainty) against finite differences and Monte Carlo."""

from __future__ import annotations

import dataclasses
import shutil
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest
import yaml
from helpers_cli import SAMPLE, error_line, run
from helpers_sim import machine_measurements, setpoints
from scipy.spatial.transform import Rotation

from prrucal import calibration as cal_mod
from prrucal import error_model as em
from prrucal import kinematics as kin
from prrucal import limb as lb
from prrucal import poses as poses_mod
from prrucal import uncertainty as unc
from prrucal import validate as validate_mod
from prrucal.errors import PrrucalError
from prrucal.identifiability import reference_poses
from prrucal.identify import identify
from prrucal.measurements import Measurements
from prrucal.noise import TrackerNoise, point_covariance
from prrucal.registration import Registration, rigid_fit
from prrucal.robot import Robot, load_robot
from prrucal.simulate import make_machine

REG = em.REGISTRATION_NAMES


@pytest.fixture(params=["sample_robot", "other_robot"])
def robot(request) -> Robot:
    return request.getfixturevalue(request.param)


def calibrated_like(robot: Robot, seed: int) -> kin.Model:
    """A model with random deviations (0.3 mm, 1 mrad), like an identified one."""
    rng = np.random.default_rng(seed)
    cat = lb.catalogue(robot)
    dev = rng.normal(size=len(cat)) * np.array([1e-3 if p.is_angle else 0.3 for p in cat])
    return kin.Model.nominal(robot).with_deviation(dev)


def workspace(robot: Robot, seed: int, n: int) -> np.ndarray:
    """(n,3) random (z, α, β) within the limits (mm, rad)."""
    rng = np.random.default_rng(seed)
    return np.column_stack([rng.uniform(*robot.z_limits, n),
                            rng.uniform(-robot.tilt, robot.tilt, (n, 2))])


def central_difference(fn, model: kin.Model, h_mm: float = 1e-5, h_rad: float = 1e-7,
                       ) -> np.ndarray:
    """(…,72) ∂fn(model)/∂ε by central differences of fn at model.deviation ± h·e_j."""
    cols = []
    for j, p in enumerate(model.catalogue):
        h = h_rad if p.is_angle else h_mm
        step = np.zeros(len(model.catalogue))
        step[j] = h
        plus = fn(model.with_deviation(model.deviation + step))
        minus = fn(model.with_deviation(model.deviation - step))
        cols.append((plus - minus) / (2 * h))
    return np.stack(cols, axis=-1)


def names_of(model: kin.Model) -> list[str]:
    return [p.name for p in model.catalogue]


# ---------------------------------------------------------------- Jacobians


def test_pose_and_target_jacobians_match_fk_differences(robot):
    model = calibrated_like(robot, 1)
    d = kin.inverse(model, *workspace(robot, 2, 4).T).d
    fk = kin.forward(model, d)
    assert fk.ok.all()
    targets = robot.target_array

    def pose_and_targets(m: kin.Model) -> np.ndarray:
        res = kin.forward(m, d)
        return np.concatenate([res.coords, em.target_positions(res.T, targets).reshape(4, -1)],
                              axis=1)

    fd = central_difference(pose_and_targets, model)
    J = unc.pose_jacobian(model, fk, names_of(model) + REG)
    np.testing.assert_allclose(J[..., :72], fd[:, :6], atol=2e-6)
    np.testing.assert_array_equal(J[..., 72:], 0.0)
    J_t = unc.target_jacobian(model, fk, names_of(model))
    np.testing.assert_allclose(J_t.reshape(4, -1, 72), fd[:, 6:], atol=2e-5)
    assert np.abs(fd).max() > 0.5  # the test sees real sensitivities


def test_setpoint_jacobian_matches_ik_differences(robot):
    model = calibrated_like(robot, 5)
    zab = workspace(robot, 6, 4)
    ik = kin.inverse(model, *zab.T)
    assert ik.ok.all()
    J = unc.setpoint_jacobian(model, ik, names_of(model))
    fd = central_difference(lambda m: kin.inverse(m, *zab.T).d, model)
    np.testing.assert_allclose(J, fd, atol=2e-6)
    # the actuator offsets move the setpoints one to one
    k = names_of(model).index("L2.P.offset")
    np.testing.assert_allclose(J[:, :, k], [[0, -1, 0]] * 4, atol=1e-9)


def test_registration_columns_are_the_point_as_the_tracker_sees_it(sample_robot):
    """REG.* columns of a tracker-frame prediction: Rᵀ(R̂·p + t̂ − t) with R̂ = R·exp(δφ),
    t̂ = t + R·δt (the convention identify applies), by central differences."""
    model = kin.Model.nominal(sample_robot)
    fk = kin.forward(model, kin.inverse(model, *workspace(sample_robot, 7, 3).T).d)
    p = em.target_positions(fk.T, sample_robot.target_array)
    J = unc.target_jacobian(model, fk, REG, registration=True)
    h, fd = 1e-6, []
    for j in range(6):
        step = np.zeros(6)
        step[j] = h
        moved = [Rotation.from_rotvec(s[:3]).apply(p.reshape(-1, 3)).reshape(p.shape) + s[3:]
                 for s in (step, -step)]
        fd.append((moved[0] - moved[1]) / (2 * h))
    np.testing.assert_allclose(J, np.stack(fd, axis=-1), atol=1e-6)
    np.testing.assert_array_equal(unc.target_jacobian(model, fk, REG), 0.0)


def test_registration_covariance_matches_the_rigid_fit(sample_robot):
    """K of the linearised fit against central differences of rigid_fit in the points."""
    rng = np.random.default_rng(8)
    refs = np.vstack([sample_robot.base_reference_array, [[0.0, 120.0, 15.0]]])
    R = Rotation.from_rotvec([0.3, -0.2, 1.1]).as_matrix()
    t = np.array([1500.0, -300.0, 200.0])
    dst = refs @ R.T + t

    def fit(noise: np.ndarray) -> np.ndarray:
        Rh, th, _ = rigid_fit(refs, dst + noise @ R.T)  # noise given in {A} axes
        return np.concatenate([Rotation.from_matrix(R.T @ Rh).as_rotvec(), R.T @ (th - t)])

    h, K = 1e-5, []
    for m in range(refs.shape[0]):
        for i in range(3):
            step = np.zeros(refs.shape)
            step[m, i] = h
            K.append((fit(step) - fit(-step)) / (2 * h))
    K = np.array(K).T
    A = rng.normal(size=(refs.shape[0], 3, 3))
    cov = A @ A.transpose(0, 2, 1) * 1e-4
    C = np.zeros((3 * refs.shape[0],) * 2)
    for m in range(refs.shape[0]):
        C[3 * m:3 * m + 3, 3 * m:3 * m + 3] = cov[m]
    np.testing.assert_allclose(unc.registration_covariance(refs, cov), K @ C @ K.T,
                               rtol=1e-5, atol=1e-14)


def test_unsolved_rows_are_nan(sample_robot):
    model = calibrated_like(sample_robot, 9)
    zab = np.array([[400.0, 0.0, 0.0], [np.nan, 0.0, 0.0], [400.0, 0.1, -0.1]])
    cov = np.eye(3) * 1e-4
    out = unc.setpoint_covariance(model, cov, ["L1.P.offset", "L2.P.a", "L3.R2.a"], zab)
    assert out.shape == (3, 3, 3)
    assert np.isnan(out[1]).all() and np.isfinite(out[[0, 2]]).all()


def test_unknown_name_refused(sample_robot):
    model = kin.Model.nominal(sample_robot)
    with pytest.raises(PrrucalError, match=r"L9\.P\.a"):
        unc.column_index(model, ["L1.P.a", "L9.P.a"])


# ---------------------------------------------------------------- Monte Carlo


def monte_carlo(robot: Robot, reps: int, n_cal: int, n_val: int, noise: float = 0.01):
    """Re-identify one virtual machine (independent simulator) measured ``reps`` times with
    new noise on targets and base references.

    Returns the held-out errors against the machine's truth, each with its Jacobian
    linearised at the first repetition's estimate: pose coordinates in {A} (reps, 6·n_val)
    and target positions as the tracker sees them through the calibration's registration
    ({A} axes, (reps, 3·T·n_val)); and the design covariance (k, k) there.
    """
    machine = make_machine(robot, np.random.default_rng(3))
    d = setpoints(robot, n_cal + n_val, 11)
    d_cal, d_val = d[:n_cal], d[n_cal:]
    T_true = machine.forward(d_val)[0]
    true = kin.pose_coords(T_true)
    Rt, tt = machine.tracker[:3, :3], machine.tracker[:3, 3]
    seen = em.target_positions(T_true, robot.target_array) @ Rt.T + tt
    rng = np.random.default_rng(5)
    pose_err, target_err, first = [], [], None
    for _ in range(reps):
        meas = machine_measurements(robot, machine, d_cal, rng, noise, exact_base=False)
        res = identify(robot, meas, outliers=False, start=first)
        first = first or res.model
        fk = kin.forward(res.model, d_val)
        pose_err.append((fk.coords - true).ravel())
        pred = res.registration.to_tracker(em.target_positions(fk.T, robot.target_array))
        target_err.append(((pred - seen) @ Rt).ravel())
    cov, names = unc.design_covariance(robot, d_cal, noise=noise, model=first,
                                       visible=meas.mask)
    fk = kin.forward(first, d_val)
    J_pose = unc.pose_jacobian(first, fk, names).reshape(-1, len(names))
    J_seen = unc.target_jacobian(first, fk, names, registration=True).reshape(-1, len(names))
    return (np.array(pose_err), J_pose), (np.array(target_err), J_seen), cov


def whitened(E: np.ndarray, J: np.ndarray, cov: np.ndarray, rank: int) -> np.ndarray:
    """Errors E (R, n) on the ``rank`` leading eigenvectors of J·C·Jᵀ, each divided by its √λ
    (after checking a gap of more than 100 between those eigenvalues and the rest)."""
    lam, U = np.linalg.eigh(J @ cov @ J.T)
    assert lam[-rank] > 100 * lam[-rank - 1]
    return E @ (U[:, -rank:] / np.sqrt(lam[-rank:]))


def test_propagated_uncertainty_matches_monte_carlo(sample_robot):
    """The spread of re-identified held-out outputs is what the propagated covariance says.

    C_y = J·C·Jᵀ of the held-out pose coordinates (72 values) has rank q = 48 (the identified
    combinations). Projected on its eigenvectors u_j and scaled by √λ_j, the errors of each
    repetition are q independent N(0, 1) values if C is right, so mean z² over R repetitions
    is χ²(q·R)/(q·R): relative standard deviation √(2/(q·R)) = 5 % for R = 16; a covariance
    15 % off in every direction fails at 3σ. The same for the targets as the tracker sees them
    through the calibration's registration (the REG.* terms and their correlation with the
    parameters: the base-frame error cancels, the rank stays 48). The plain per-coordinate
    z-scores (what ``fk --uncertainty`` reports) are dominated by a few directions, so their
    RMS is only checked within the band 0.7–1.4 of issue 10.

    Every target is seen (no tracker section): with 15 poses the weakest combinations stay
    linear over the noise. Thinned by the sample tracker's visibility, 15 poses are too few
    for that (mean z² 1.29, the excess in the weakest directions), 25 are enough (1.03).
    """
    robot = dataclasses.replace(sample_robot, tracker=None)
    (E, J), (E_seen, J_seen), cov = monte_carlo(robot, reps=16, n_cal=15, n_val=12)
    assert abs(np.mean(whitened(E, J, cov, 48) ** 2) - 1.0) < 0.15
    assert abs(np.mean(whitened(E_seen, J_seen, cov, 48) ** 2) - 1.0) < 0.15
    z_coord = E / np.sqrt(np.diag(J @ cov @ J.T))
    assert 0.7 < np.sqrt(np.mean(z_coord**2)) < 1.4


# ---------------------------------------------------------------- validation


def test_held_out_covariance_matches_monte_carlo(sample_robot):
    """Noise and base-registration parts of a validation error, spherical tracker noise.

    The calibrated model is the truth here (its part is zero), so a validation error is the
    tracker noise of the point plus the error of the file's base-reference fit. Over R = 400
    simulated files, mean |e|² per point against trace(C_noise + C_registration): the
    registration part has ~6 degrees of freedom per file, so the ratio's relative standard
    deviation is below √(2/(6·400))·(share of that part) < 3 %; the tolerance is 10 %.
    """
    robot, rng = sample_robot, np.random.default_rng(12)
    model = calibrated_like(robot, 13)
    d = kin.inverse(model, *workspace(robot, 14, 8).T).d
    p_A = em.target_positions(kin.forward(model, d).T, robot.target_array)
    refs = robot.base_reference_array
    R = Rotation.from_rotvec([0.1, -0.2, 2.0]).as_matrix()
    t = np.array([2500.0, 400.0, -300.0])
    truth, base = p_A @ R.T + t, refs @ R.T + t
    noise = TrackerNoise(range=0.005, angle=6e-6)

    def measure(points: np.ndarray) -> np.ndarray:
        L = np.linalg.cholesky(point_covariance(points.reshape(-1, 3), np.zeros(3), noise))
        n = np.einsum("mij,mj->mi", L, rng.normal(size=(L.shape[0], 3)))
        return points + n.reshape(points.shape)

    sq = []
    for _ in range(400):
        Rh, th, _ = rigid_fit(refs, measure(base))
        sq.append(np.sum((measure(truth) - (p_A @ Rh.T + th)) ** 2, axis=-1))
    meas = Measurements([f"V{k}" for k in range(8)], d, measure(truth),
                        np.ones(truth.shape[:2], bool),
                        dict(zip(robot.base_references, measure(base))))
    parts = unc.held_out_covariance(model, np.zeros((1, 1)), ["L1.P.a"], meas,
                                    Registration(R, t, False), True, noise)
    predicted = sum(np.trace(v, axis1=-2, axis2=-1) for v in parts.values())
    assert np.all(np.trace(parts["model"], axis1=-2, axis2=-1) == 0.0)
    np.testing.assert_allclose(np.mean(sq, axis=0).mean() / predicted.mean(), 1.0, atol=0.1)
    # the registration part is a real share of it (the test sees it)
    assert np.trace(parts["registration"], axis1=-2, axis2=-1).mean() / predicted.mean() > 0.2


def test_measured_covariance_uses_own_sigmas_first():
    points = np.array([[2000.0, 0.0, 0.0], [0.0, 1500.0, 300.0]])
    sigmas = np.array([[0.01, 0.02, 0.03], [np.nan, np.nan, np.nan]])
    noise = TrackerNoise(range=0.005, angle=6e-6)
    C = unc.measured_covariance(points, sigmas, noise)
    np.testing.assert_allclose(C[0], np.diag([1e-4, 4e-4, 9e-4]))
    b = points[1] / np.linalg.norm(points[1])
    bb, across = np.outer(b, b), (6e-6 * np.linalg.norm(points[1])) ** 2
    np.testing.assert_allclose(C[1], 0.005**2 * bb + across * (np.eye(3) - bb))


def test_validate_reports_the_predicted_error(files):
    """validate's JSON and text show the prediction beside the achieved errors."""
    robot = load_robot(files.robot)
    calib = cal_mod.load_calibration(files.cal, robot)
    cov, names = unc.design_covariance(robot, files.d_cal, noise=0.01, model=calib.model,
                                       visible=files.visible)
    calib = dataclasses.replace(calib, covariance=cov, covariance_names=tuple(names))
    held_out = machine_measurements(robot, files.machine, files.d, np.random.default_rng(25),
                                    0.01, exact_base=False)
    j = validate_mod.to_json(validate_mod.validate(robot, calib, held_out))
    p = j["predicted"]
    assert set(p) == {"rms", "model", "noise", "registration"}
    np.testing.assert_allclose(p["noise"], np.sqrt(3) * calib.data["fit"]["sigma"])
    np.testing.assert_allclose(p["rms"] ** 2, p["model"] ** 2 + p["noise"] ** 2
                               + p["registration"] ** 2)
    assert p["registration"] > 0.005 and p["model"] > 0.005
    assert j["ratio"] == pytest.approx(j["after"]["rms"] / p["rms"])
    assert 0.5 < j["ratio"] < 2.0
    text = "\n".join(validate_mod.summary_lines(j))
    assert "predicted" in text and f"calibrated/predicted{j['ratio']:9.2f}" in text
    j = validate_mod.to_json(validate_mod.validate(robot, dataclasses.replace(
        calib, covariance=None), held_out))
    assert j["predicted"] is None and j["ratio"] is None


# ---------------------------------------------------------------- ik / fk tables


def test_ik_and_fk_sigma_columns_match_directional_differences(sample_robot):
    """sd1..sd3 (mm) and sx..sgamma (mm, deg) for a covariance C = V·Vᵀ of rank 3: the
    output variance is Σ_j (∂y/∂ε·v_j)², each term a central difference of IK or FK along v_j.
    V also moves the REG.* terms, which must not change anything in {A}."""
    robot = sample_robot
    model = calibrated_like(robot, 15)
    zab = workspace(robot, 16, 5)
    names = ["L1.P.offset", "L2.R2.a", "L3.U1.theta", "L1.B.x", "L2.P.beta", *REG]
    rng = np.random.default_rng(17)
    V = rng.normal(size=(len(names), 3)) * np.array(
        [[0.01], [0.01], [1e-4], [0.01], [1e-4], *[[1e-4]] * 3, *[[0.01]] * 3])
    poses = pd.DataFrame({"pose_id": [f"P{k}" for k in range(5)], "z": zab[:, 0],
                          "alpha": np.degrees(zab[:, 1]), "beta": np.degrees(zab[:, 2])})
    ik = poses_mod.ik_table(model, poses, (V @ V.T, tuple(names)))
    fk = poses_mod.fk_table(model, ik, (V @ V.T, tuple(names)))
    assert list(ik.columns[:7]) == ["pose_id", "d1", "d2", "d3", "sd1", "sd2", "sd3"]
    assert list(fk.columns[7:13]) == list(poses_mod.POSE_SIGMAS)
    assert not set(poses_mod.SETPOINT_SIGMAS) & set(fk.columns)
    index = unc.column_index(model, names[:5])
    d_ik = ik[["d1", "d2", "d3"]].to_numpy(float)
    var_d, var_c = 0.0, 0.0
    for v in V[:5].T:
        ends = []
        for sign in (1.0, -1.0):
            dev = model.deviation.copy()
            dev[index] += sign * 1e-3 * v
            m = model.with_deviation(dev)
            ends.append((kin.inverse(m, *zab.T).d, kin.forward(m, d_ik).coords))
        var_d = var_d + ((ends[0][0] - ends[1][0]) / 2e-3) ** 2
        var_c = var_c + ((ends[0][1] - ends[1][1]) / 2e-3) ** 2
    assert min(np.sqrt(var_d).min(), np.sqrt(var_c).min()) > 1e-6  # not vacuous
    np.testing.assert_allclose(ik[["sd1", "sd2", "sd3"]].to_numpy(float), np.sqrt(var_d),
                               rtol=1e-4)
    sigma = np.sqrt(var_c)
    sigma[:, 3:] = np.degrees(sigma[:, 3:])
    np.testing.assert_allclose(fk[list(poses_mod.POSE_SIGMAS)].to_numpy(float), sigma,
                               rtol=1e-4)


# ---------------------------------------------------------------- command line


@pytest.fixture(scope="module")
def files(sample_robot, tmp_path_factory):
    """robot.yaml, held-out poses and setpoints, a calibration YAML of a virtual machine."""
    folder = tmp_path_factory.mktemp("unc")
    robot_path = folder / "robot.yaml"
    shutil.copy(SAMPLE, robot_path)
    robot = load_robot(robot_path)
    machine = make_machine(robot, np.random.default_rng(21))
    d = setpoints(robot, 40, 22)
    meas = machine_measurements(robot, machine, d[:30], np.random.default_rng(23), 0.01,
                                exact_base=False)
    cal = folder / "cal.yaml"
    cal.write_text(cal_mod.dumps(identify(robot, meas), robot))
    zab = reference_poses(robot, 10, 24)
    poses = folder / "poses.csv"
    pd.DataFrame({"pose_id": [f"V{k}" for k in range(10)], "z": zab[:, 0],
                  "alpha": np.degrees(zab[:, 1]), "beta": np.degrees(zab[:, 2])}
                 ).to_csv(poses, index=False)
    sp = folder / "setpoints.csv"
    pd.DataFrame(d[30:], columns=["d1", "d2", "d3"]).assign(
        pose_id=[f"H{k}" for k in range(10)]).to_csv(sp, index=False)
    return SimpleNamespace(robot=robot_path, cal=cal, poses=poses, setpoints=sp,
                           machine=machine, d_cal=d[:30], visible=meas.mask, d=d[30:],
                           folder=folder)


@pytest.mark.parametrize("command", ["ik", "fk"])
def test_uncertainty_needs_a_calibration(files, command):
    table = files.poses if command == "ik" else files.setpoints
    line = error_line(run(command, "--robot", files.robot, table, "--uncertainty"))
    assert "--uncertainty needs --calibration" in line


@pytest.mark.parametrize("command", ["ik", "fk"])
def test_uncertainty_needs_a_covariance(files, command):
    data = yaml.safe_load(files.cal.read_text())
    for key in [k for k in data if "covariance" in k]:
        del data[key]
    old = files.folder / "old.yaml"
    old.write_text(yaml.safe_dump(data))
    table = files.poses if command == "ik" else files.setpoints
    line = error_line(run(command, "--robot", files.robot, "-c", old, table, "--uncertainty"))
    assert f"{old}: has no covariance" in line


def test_calibration_noise_model():
    spherical = {"fit": {"sigma": 0.004, "noise_model": "tracker noise range=0.005,angle=6 "
                                                        "(range mm, angle µrad; spherical)"}}
    assert unc.calibration_noise(spherical) == TrackerNoise(range=0.005, angle=6e-6)
    assert unc.calibration_noise({"fit": {"sigma": 0.004, "noise_model": "unweighted"}}) == 0.004
    assert unc.calibration_noise({"fit": {"sigma": 0.01}}) == 0.01
