"""Uncertainty propagation (prrucal.fit.uncertainty) against finite differences and Monte Carlo."""

from __future__ import annotations

import dataclasses
import io
import json
import shutil
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest
from helpers_cli import SAMPLE, error_line, ok, run
from helpers_sim import machine_measurements, setpoints
from scipy.spatial.transform import Rotation

from prrucal.deliver import validate as validate_mod
from prrucal.errors import PrrucalError
from prrucal.fit import calibration as cal_mod
from prrucal.fit import limits as lim
from prrucal.fit import uncertainty as unc
from prrucal.fit.identifiability import (
    candidate_parameters,
    column_scale,
    reference_poses,
    structural_identifiability,
)
from prrucal.fit.identify import identify
from prrucal.io import dump_yaml
from prrucal.measurement.measurements import Measurements, from_table
from prrucal.measurement.noise import TrackerNoise, point_covariance
from prrucal.measurement.registration import Registration, rigid_fit
from prrucal.measurement.weights import measurement_weights
from prrucal.model import error_model as em
from prrucal.model import kinematics as kin
from prrucal.model import limb as lb
from prrucal.model.robot import Robot, load_robot
from prrucal.plan import poses as poses_mod
from prrucal.virtual.simulate import make_machine, simulate_tracker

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


def determined(cov: np.ndarray, robot: Robot) -> tuple[np.ndarray, int]:
    """``cov`` of the structural unknowns (parameters then REG.*) without its eigen-directions
    of the scaled unknowns (1 mm, 1 mrad) whose standard error exceeds limits.WEAK_SE, and
    how many those are."""
    idx = candidate_parameters(kin.Model.nominal(robot), "complete")
    scale = column_scale(kin.Model.nominal(robot), idx, True)
    sel = structural_identifiability(robot, "complete", False).identified
    s = scale[np.concatenate([sel, idx.size + np.arange(6)])]
    lam, V = np.linalg.eigh(cov / np.outer(s, s))
    keep = lam <= lim.WEAK_SE**2
    return (V[:, keep] * lam[keep]) @ V[:, keep].T * np.outer(s, s), int(np.sum(~keep))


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
    linear over the noise. A few directions have standard errors of 10–125 mm (beyond
    limits.WEAK_SE): a fit without a prior leaves them at minimum norm, so the estimator's
    spread is the covariance without them (:func:`determined`) and its errors have a constant
    part (those directions' true values), removed by centring the repetitions (mean z² then
    (R − 1)/R of the uncentred one's).
    """
    robot = dataclasses.replace(sample_robot, tracker=None)
    (E, J), (E_seen, J_seen), cov = monte_carlo(robot, reps=16, n_cal=15, n_val=12)
    E, E_seen = E - E.mean(axis=0), E_seen - E_seen.mean(axis=0)
    cov, weak = determined(cov, sample_robot)
    cov, rank = cov * 15 / 16, 48 - weak
    assert abs(np.mean(whitened(E, J, cov, rank) ** 2) - 1.0) < 0.15
    assert abs(np.mean(whitened(E_seen, J_seen, cov, rank) ** 2) - 1.0) < 0.15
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
                                    Registration(R, t, False), "own", noise)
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
    rho = np.linalg.norm(points[1])
    b = points[1] / rho
    h, cos_e = np.array([1.0, 0.0, 0.0]), 1500.0 / rho  # horizontal across the beam
    v = np.cross(b, h)  # vertical across it; azimuth scaled by cos(elevation) (DESIGN §11)
    expected = (0.005**2 * np.outer(b, b) + (6e-6 * rho * cos_e) ** 2 * np.outer(h, h)
                + (6e-6 * rho) ** 2 * np.outer(v, v))
    np.testing.assert_allclose(C[1], expected)


def test_validate_reports_the_predicted_error(files):
    """validate's JSON and text show the prediction beside the achieved errors; its noise
    part is the spherical covariance of the held-out points (the calibration's noise)."""
    robot, calib = files.calib.model.robot, files.calib
    held_out = validate_mod.read_measurement_file(str(files.held_out), robot)
    j = validate_mod.to_json(validate_mod.validate(robot, calib, held_out))
    p = j["predicted"]
    assert set(p) == {"rms", "model", "noise", "registration"}
    pts = held_out.points[held_out.mask]
    noise = np.trace(point_covariance(pts, np.zeros(3), SPHERICAL), axis1=1, axis2=2)
    np.testing.assert_allclose(p["noise"], np.sqrt(noise.mean()))
    np.testing.assert_allclose(p["rms"] ** 2, p["model"] ** 2 + p["noise"] ** 2
                               + p["registration"] ** 2)
    assert j["ratio"] == pytest.approx(j["after"]["rms"] / p["rms"])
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
    d_ik = ik.numeric(["d1", "d2", "d3"])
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
    np.testing.assert_allclose(ik.numeric(["sd1", "sd2", "sd3"]), np.sqrt(var_d),
                               rtol=1e-4)
    sigma = np.sqrt(var_c)
    sigma[:, 3:] = np.degrees(sigma[:, 3:])
    np.testing.assert_allclose(fk.numeric(poses_mod.POSE_SIGMAS), sigma,
                               rtol=1e-4)


def test_target_covariance_matches_directional_differences(sample_robot):
    """target_covariance for C = V·Vᵀ of rank 2: Σ_j (∂p/∂ε·v_j)(∂p/∂ε·v_j)ᵀ, each factor a
    central difference of the targets' FK positions in {A} along v_j."""
    model = calibrated_like(sample_robot, 21)
    d = kin.inverse(model, *workspace(sample_robot, 22, 4).T).d
    names = ["L1.P.offset", "L2.R2.a", "L3.U1.theta", "L1.B.x", "L2.P.beta"]
    V = np.random.default_rng(23).normal(size=(5, 2)) * np.array(
        [[0.01], [0.01], [1e-4], [0.01], [1e-4]])
    index = unc.column_index(model, names)
    expected = 0.0
    for v in V.T:
        ends = []
        for sign in (1.0, -1.0):
            dev = model.deviation.copy()
            dev[index] += sign * 1e-3 * v
            m = model.with_deviation(dev)
            ends.append(em.target_positions(kin.forward(m, d).T, sample_robot.target_array))
        g = (ends[0] - ends[1]) / 2e-3
        expected = expected + g[..., :, None] * g[..., None, :]
    got = unc.target_covariance(model, V @ V.T, names, d)
    assert got.shape == (4, len(sample_robot.targets), 3, 3)
    assert np.sqrt(np.trace(expected, axis1=-2, axis2=-1)).min() > 1e-6  # not vacuous
    np.testing.assert_allclose(got, expected, rtol=1e-4, atol=1e-12)


# ---------------------------------------------------------------- command line


SPHERICAL = TrackerNoise(range=0.005, angle=6e-6)
"""The tracker of issue 10's check: 5 µm along the beam, 6 µrad across."""


def measured(robot: Robot, machine, d: np.ndarray, prefix: str, seed: int) -> pd.DataFrame:
    """Measurement table of the virtual machine (spherical noise, visible targets only)."""
    ids = [f"{prefix}{k:02d}" for k in range(len(d))]
    rows = simulate_tracker(robot, machine, d, ids, np.random.default_rng(seed),
                            tracker_noise=SPHERICAL)
    return rows.merge(pd.DataFrame(d, columns=["d1", "d2", "d3"]).assign(pose_id=ids),
                      on="pose_id", how="left")


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """robot.yaml, a weighted calibration of a virtual machine (40 poses), and held-out
    poses, setpoints and measurements (10 poses, base references measured again)."""
    folder = tmp_path_factory.mktemp("unc")
    robot_path = folder / "robot.yaml"
    shutil.copy(SAMPLE, robot_path)
    robot = load_robot(robot_path)
    machine = make_machine(robot, np.random.default_rng(21))
    d = setpoints(robot, 50, 22)
    meas = from_table(measured(robot, machine, d[:40], "C", 23), robot)
    result = identify(robot, meas, weights=measurement_weights(meas, SPHERICAL))
    cal, old = folder / "cal.yaml", folder / "old.yaml"
    data = cal_mod.to_dict(result, robot)
    cal.write_text(dump_yaml(data))
    old.write_text(dump_yaml({k: v for k, v in data.items() if k != "covariance"}))
    zab = reference_poses(robot, 10, 24)
    poses = folder / "poses.csv"
    pd.DataFrame({"pose_id": [f"V{k}" for k in range(10)], "z": zab[:, 0],
                  "alpha": np.degrees(zab[:, 1]), "beta": np.degrees(zab[:, 2])}
                 ).to_csv(poses, index=False)
    sp = folder / "setpoints.csv"
    pd.DataFrame(d[40:], columns=["d1", "d2", "d3"]).assign(
        pose_id=[f"H{k:02d}" for k in range(10)]).to_csv(sp, index=False)
    held_out = folder / "held_out.csv"
    measured(robot, machine, d[40:], "H", 25).to_csv(held_out, index=False)
    return SimpleNamespace(robot=robot_path, cal=cal, old=old, poses=poses, setpoints=sp,
                           held_out=held_out, machine=machine, d=d[40:], zab=zab,
                           calib=cal_mod.load_calibration(cal, robot))


def read(text: str) -> pd.DataFrame:
    return pd.read_csv(io.StringIO(text), dtype={"pose_id": str})


def test_fk_uncertainty_against_the_true_poses(files):
    """fk --uncertainty: the columns are the library's propagation of the calibration's
    covariance, and the errors against the machine's true poses fit it: projected on the 48
    leading eigenvectors of the held-out poses' covariance and scaled, mean z² is
    χ²(48)/48 = 1 ± 0.2 (asserted within 0.5–1.6)."""
    out = read(ok(run("fk", "--robot", files.robot, "-c", files.cal, "--uncertainty",
                      files.setpoints)).stdout)
    calib = files.calib
    cov, names = calib.covariance, calib.covariance_names
    fk = kin.forward(calib.model, files.d)
    s = unc.sigmas(unc.pose_covariance(calib.model, cov, names, files.d, fk))
    s[:, 3:] = np.degrees(s[:, 3:])
    np.testing.assert_allclose(out[list(poses_mod.POSE_SIGMAS)].to_numpy(float), s,
                               rtol=1e-9)
    assert (s[:, :3] > 1e-4).all() and (s[:, :3] < 0.05).all()
    est = out[["x", "y", "z", "alpha", "beta", "gamma"]].to_numpy(float)
    est[:, 3:] = np.radians(est[:, 3:])
    err = (est - kin.pose_coords(files.machine.forward(files.d)[0])).ravel()
    J = unc.pose_jacobian(calib.model, fk, names).reshape(err.size, -1)
    z = whitened(err[None], J, cov, 48)
    assert 0.5 < np.mean(z**2) < 1.6


def test_ik_uncertainty_columns(files):
    out = read(ok(run("ik", "--robot", files.robot, "-c", files.cal, "--uncertainty",
                      files.poses)).stdout)
    calib = files.calib
    s = unc.sigmas(unc.setpoint_covariance(calib.model, calib.covariance,
                                           calib.covariance_names, files.zab))
    np.testing.assert_allclose(out[["sd1", "sd2", "sd3"]].to_numpy(float), s, rtol=1e-9)
    assert (s > 1e-4).all()


def test_validate_ratio_on_held_out_poses(files):
    """validate --json on poses measured apart (base references measured again)."""
    j = json.loads(ok(run("validate", "--robot", files.robot, "-c", files.cal,
                          files.held_out, "--json")).stdout)
    assert j["predicted"]["registration"] > 0.005  # its own base fit: "own"
    assert 0.6 < j["ratio"] < 1.6


def test_uncertainty_needs_a_calibration(files):
    line = error_line(run("ik", "--robot", files.robot, files.poses, "--uncertainty"))
    assert "--uncertainty needs --calibration" in line


def test_uncertainty_needs_a_covariance(files):
    """A calibration YAML without the covariance section (ik and fk share this code)."""
    line = error_line(run("fk", "--robot", files.robot, "-c", files.old, files.setpoints,
                          "--uncertainty"))
    assert f"{files.old}: has no covariance" in line


def test_calibration_noise_model():
    spherical = {"fit": {"sigma": 0.004, "noise_model": "tracker noise range=0.005,angle=6 "
                                                        "(range mm, angle µrad; spherical)"}}
    assert unc.calibration_noise(spherical) == TrackerNoise(range=0.005, angle=6e-6)
    assert unc.calibration_noise({"fit": {"sigma": 0.004, "noise_model": "unweighted"}}) == 0.004
    assert unc.calibration_noise({"fit": {"sigma": 0.01}}) == 0.01


def test_shared_base_references_part_matches_two_fits(sample_robot):
    """Validation and calibration fitting the same base references differently: Kabsch
    (validation) against a fit weighted by the spherical covariances (identification; here
    an independent Gauss–Newton on the whitened residuals). Over R = 1000 draws, the spread
    their difference puts on the targets is the ``shared`` registration part (its trace).
    The difference lies along nearly one direction (ν ≈ 1 degree of freedom per draw), so
    the ratio's relative standard deviation is √(2/R) = 4.5 %; tolerance 15 %."""
    robot, rng, n = sample_robot, np.random.default_rng(31), 1000
    model = calibrated_like(robot, 32)
    d = kin.inverse(model, *workspace(robot, 33, 5).T).d
    p_A = em.target_positions(kin.forward(model, d).T, robot.target_array)
    refs = robot.base_reference_array
    R = Rotation.from_rotvec([0.0, 0.0, 2.5]).as_matrix()
    t = np.array([2000.0, 900.0, -500.0])
    base = refs @ R.T + t
    noise = TrackerNoise(range=0.005, angle=20e-6)
    C = point_covariance(base, np.zeros(3), noise)
    L, W = np.linalg.cholesky(C), np.linalg.inv(np.linalg.cholesky(C))
    y = base + np.einsum("mij,rmj->rmi", L, rng.normal(size=(n, 3, 3)))
    fits = [rigid_fit(refs, yk)[:2] for yk in y]
    Ru, tu = np.array([f[0] for f in fits]), np.array([f[1] for f in fits])
    Rw, tw = Ru.copy(), tu.copy()
    for _ in range(4):  # Gauss–Newton: R ← exp(φ)·R, t ← t + δt, residual y − R·a − t
        q = np.einsum("rij,mj->rmi", Rw, refs)
        rot = np.cross(np.eye(3), q[..., None, :]).swapaxes(-1, -2)  # columns e_k × q
        J = np.concatenate([rot, np.broadcast_to(np.eye(3), (*q.shape, 3))], axis=-1)
        Jw = np.einsum("mij,rmjk->rmik", W, J).reshape(n, 9, 6)
        rw = np.einsum("mij,rmj->rmi", W, y - q - tw[:, None]).reshape(n, 9)
        step = np.linalg.solve(np.einsum("rki,rkj->rij", Jw, Jw),
                               np.einsum("rki,rk->ri", Jw, rw)[..., None])[..., 0]
        Rw = Rotation.from_rotvec(step[:, :3]).as_matrix() @ Rw
        tw = tw + step[:, 3:]
    assert np.abs(step).max() < 1e-10  # converged (mm, rad)
    gap = np.einsum("rij,pj->rpi", Ru - Rw, p_A.reshape(-1, 3)) + (tu - tw)[:, None]
    meas = Measurements([f"V{k}" for k in range(5)], d, p_A @ R.T + t,
                        np.ones(p_A.shape[:2], bool), dict(zip(robot.base_references, base)))
    parts = unc.held_out_covariance(model, np.zeros((1, 1)), ["L1.P.a"], meas,
                                    Registration(R, t, False), "shared", noise)
    predicted = np.trace(parts["registration"], axis1=-2, axis2=-1).mean()
    assert np.mean(np.sum(gap**2, axis=-1)) / predicted == pytest.approx(1.0, abs=0.15)
    assert predicted > 1e-4  # a real difference (20 µrad across, 5 µm along the beam)
    # isotropic noise: both fits are the same, the part vanishes (and reads 0, not NaN)
    parts = unc.held_out_covariance(model, np.zeros((1, 1)), ["L1.P.a"], meas,
                                    Registration(R, t, False), "shared", 0.01)
    assert np.abs(parts["registration"]).max() < 1e-12
    assert unc.predicted_rms(parts, meas.mask)["registration"] < 1e-6
