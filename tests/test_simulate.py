"""The virtual machine (prrucal.virtual.simulate): closure, IK/FK, perturbations, tracker rows,
noise, visibility, saved machines and the simulate command."""

from __future__ import annotations

import dataclasses

import numpy as np
import pandas as pd
import pytest
import yaml
from helpers_cli import error_line, ok, run, run_main
from reference_geometry import reference_ik
from scipy.spatial.transform import Rotation

from prrucal.errors import PrrucalError
from prrucal.io import dump_yaml
from prrucal.measurement.noise import TrackerNoise, noise_model
from prrucal.model.robot import Robot, Tracker
from prrucal.virtual.simulate import (
    ErrorSizes,
    make_machine,
    measure,
    nominal_machine,
    point_noise,
    simulate_tracker,
)
from prrucal.virtual.truth import load_machine, machine_truth


@pytest.fixture(scope="module")
def robot() -> Robot:
    return Robot(
        name="test", base_radius=200.0, platform_radius=150.0, link1=250.0, link2=40.0,
        reference_height=400.0, actuator_limits=(20.0, 280.0), z_limits=(360.0, 440.0),
        tilt=np.radians(15.0),
        targets={"T1": np.array([50.0, 86.6025, 30.0]), "T2": np.array([-100.0, 0.0, 30.0]),
                 "T3": np.array([50.0, -86.6025, 30.0])},
        base_references={"BR1": np.array([300.0, 0.0, 0.0]),
                         "BR2": np.array([-150.0, 259.8076, 0.0]),
                         "BR3": np.array([-150.0, -259.8076, 0.0])},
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


# --------------------------------------------------------------------------- tracker, noise,
# visibility, saved machines

TRACKER_AT = np.array([2200.0, 600.0, 700.0])
NORMALS = {"T1": np.array([0.8, 0.3, 0.5]), "T2": np.array([0.9, 0.1, 0.35]),
           "T3": np.array([0.9, 0.4, 0.45])}


@pytest.fixture(scope="module")
def seen_robot(robot) -> Robot:
    """``robot`` with T4 (no normal), a tracker at TRACKER_AT, 30° acceptance and nest
    normals on T1..T3."""
    return dataclasses.replace(
        robot, targets={**robot.targets, "T4": np.array([0.0, 0.0, 60.0])},
        target_normals={k: v / np.linalg.norm(v) for k, v in NORMALS.items()},
        tracker=Tracker(position=TRACKER_AT, acceptance_angle=np.radians(30.0)))


def _setpoints(machine, seed: int, n: int) -> np.ndarray:
    d, _, ok = machine.inverse(*_task(np.random.default_rng(seed), n))
    assert ok.all()
    return d


def test_tracker_stands_at_robot_tracker_position(robot, seen_robot):
    free = make_machine(robot, np.random.default_rng(12))
    placed = make_machine(seen_robot, np.random.default_rng(12))
    np.testing.assert_allclose(placed.tracker_position, TRACKER_AT, atol=1e-9)
    # the instrument is the tracker frame's origin: TRACKER_AT maps to (0, 0, 0)
    np.testing.assert_allclose(placed.tracker @ np.append(TRACKER_AT, 1.0), [0, 0, 0, 1],
                               atol=1e-9)
    # the tracker's place changes nothing else of the machine
    for name in ("directions", "points", "home", "offsets"):
        np.testing.assert_array_equal(getattr(placed, name), getattr(free, name))
    np.testing.assert_array_equal(placed.tracker[:3, :3], free.tracker[:3, :3])


def _spherical_cov(point: np.ndarray, noise: TrackerNoise) -> np.ndarray:
    """The spherical-instrument covariance written out here (tracker at the origin)."""
    rho = np.linalg.norm(point)
    b = point / rho
    return noise.range**2 * np.outer(b, b) + (noise.angle * rho)**2 * (np.eye(3) - np.outer(b, b))


def test_spherical_noise_covariance_at_one_point(robot):
    """n draws at one measured target point: whitened sample covariance ≈ I within the
    Wishart spread (5 σ: diagonal √(2/n), off-diagonal √(1/n))."""
    m = make_machine(robot, np.random.default_rng(13))
    point = measure(robot, m, _setpoints(m, 14, 1), ["P"], np.random.default_rng(0),
                    noise_mm=0.0).points[0, 0]
    n = 4000
    noise = TrackerNoise(range=0.005, angle=6e-6)
    e = point_noise(np.repeat(point[None], n, axis=0), np.random.default_rng(15),
                    tracker_noise=noise)
    C = _spherical_cov(point, noise)
    assert np.sqrt(C[0, 0]) > 2 * noise.range  # the across-beam part matters here
    W = np.linalg.inv(np.linalg.cholesky(C))
    S = W @ (e.T @ e / n) @ W.T
    assert np.abs(np.diag(S) - 1).max() < 5 * np.sqrt(2 / n), S
    assert np.abs(S - np.diag(np.diag(S))).max() < 5 * np.sqrt(1 / n), S
    # an isotropic draw of the same total variance fails the same test
    e_iso = point_noise(np.repeat(point[None], n, axis=0), np.random.default_rng(15),
                        noise_mm=float(np.sqrt(np.trace(C) / 3)))
    S_iso = W @ (e_iso.T @ e_iso / n) @ W.T
    assert np.abs(np.diag(S_iso) - 1).max() > 10 * np.sqrt(2 / n)


def test_spherical_noise_on_base_references(robot):
    """Base references get the same beam-wise noise: χ² of the along-beam and across-beam
    components over 400 references, each within 5 σ of its degrees of freedom."""
    rng = np.random.default_rng(16)
    refs = {f"B{k}": p for k, p in enumerate(rng.uniform([-800, -800, -200], [800, 800, 200],
                                                         (400, 3)))}
    many = dataclasses.replace(robot, base_references=refs)
    m = make_machine(many, np.random.default_rng(17))
    d = _setpoints(m, 18, 1)
    noise = TrackerNoise(range=0.005, angle=6e-6)
    clean = measure(many, m, d, ["P"], np.random.default_rng(0), noise_mm=0.0)
    noisy = measure(many, m, d, ["P"], np.random.default_rng(19), tracker_noise=noise)
    p = np.array(list(clean.base.values()))
    e = np.array(list(noisy.base.values())) - p
    rho = np.linalg.norm(p, axis=1)
    b = p / rho[:, None]
    along = np.sum(e * b, axis=1) / noise.range
    across = (e - (e * b).sum(1, keepdims=True) * b) / (noise.angle * rho)[:, None]
    k = len(refs)
    assert abs(np.sum(along**2) - k) < 5 * np.sqrt(2 * k)
    assert abs(np.sum(across**2) - 2 * k) < 5 * np.sqrt(4 * k)


def _seen_independent(robot: Robot, machine, d: np.ndarray) -> np.ndarray:
    """Visibility from the machine's true poses, angle by angle in a loop."""
    T, _ = machine.forward(d)
    c = -machine.tracker[:3, :3].T @ machine.tracker[:3, 3]
    out = np.ones((len(d), len(robot.targets)), bool)
    for n in range(len(d)):
        for k, name in enumerate(robot.targets):
            if name in robot.target_normals:
                a = T[n, :3, :3] @ robot.targets[name] + T[n, :3, 3]
                axis = T[n, :3, :3] @ robot.target_normals[name]
                cos = axis @ (c - a) / np.linalg.norm(c - a)
                out[n, k] = np.degrees(np.arccos(np.clip(cos, -1, 1))) <= 30.0
    return out


def test_only_visible_targets_are_written(robot, seen_robot):
    m = make_machine(seen_robot, np.random.default_rng(20))
    d = _setpoints(m, 21, 150)
    ids = [f"P{k:03d}" for k in range(len(d))]
    expect = _seen_independent(seen_robot, m, d)
    assert 0.1 < expect.mean() < 0.95  # some targets are hidden at some poses
    got = measure(seen_robot, m, d, ids, np.random.default_rng(22))
    np.testing.assert_array_equal(got.seen, expect)
    assert got.missing == int((~expect).sum())
    rows = simulate_tracker(seen_robot, m, d, ids, np.random.default_rng(22))
    written = rows[rows.pose_id != "base"]
    assert len(written) == int(expect.sum())
    names = list(seen_robot.targets)
    pairs = {(p, t) for p, t in zip(written.pose_id, written.target)}
    assert pairs == {(ids[n], names[k]) for n, k in zip(*np.nonzero(expect))}
    # the seen points carry the same noise as without visibility (same seed)
    everything = measure(dataclasses.replace(seen_robot, target_normals={}), m, d, ids,
                         np.random.default_rng(22))
    np.testing.assert_array_equal(got.points[expect], everything.points[expect])
    assert np.isnan(got.points[~expect]).all()


def test_pose_with_nothing_visible_is_reported(seen_robot):
    away = dataclasses.replace(seen_robot, targets={"T1": seen_robot.targets["T1"]},
                               target_normals={"T1": np.array([-1.0, 0.0, 0.0])})
    m = make_machine(away, np.random.default_rng(23))
    got = measure(away, m, _setpoints(m, 24, 3), ["A", "B", "C"], np.random.default_rng(0))
    assert got.blind == ["A", "B", "C"]
    rows = got.rows()
    assert rows.pose_id.tolist() == ["base"] * 3


def test_noise_model_precedence(robot, seen_robot):
    spherical = TrackerNoise(range=0.005, angle=6e-6)
    from_yaml = dataclasses.replace(seen_robot, tracker=Tracker(noise=spherical))
    assert noise_model(robot) == (0.01, None)
    assert noise_model(from_yaml) == (0.01, spherical)
    assert noise_model(from_yaml, noise_mm=0.02) == (0.02, None)
    other = TrackerNoise(range=0.001, angle=2e-6)
    assert noise_model(from_yaml, tracker_noise=other) == (0.01, other)
    with pytest.raises(PrrucalError, match="not both"):
        noise_model(robot, 0.01, other)


def _truth_round_trip(machine, robot: Robot, tmp_path) -> tuple:
    path = tmp_path / "truth.yaml"
    path.write_text(dump_yaml(machine_truth(machine)))
    return load_machine(path, robot), path


def test_truth_round_trip_is_exact(seen_robot, tmp_path):
    m = make_machine(seen_robot, np.random.default_rng(25), error_scale=2.0)
    back, path = _truth_round_trip(m, seen_robot, tmp_path)
    for name in ("directions", "points", "home", "offsets", "tracker"):
        np.testing.assert_array_equal(getattr(back, name), getattr(m, name))
    assert back.d_ref == m.d_ref and back.error_scale == m.error_scale
    assert machine_truth(back) == machine_truth(m)
    assert yaml.safe_load(path.read_text())["tracker"]["position_in_A"] == \
        pytest.approx(TRACKER_AT.tolist(), abs=1e-9)


def test_saved_machine_remeasured_differs_only_by_noise(seen_robot, tmp_path):
    m = make_machine(seen_robot, np.random.default_rng(26))
    back, _ = _truth_round_trip(m, seen_robot, tmp_path)
    d = _setpoints(m, 27, 60)
    ids = [f"P{k}" for k in range(60)]
    a = measure(seen_robot, m, d, ids, np.random.default_rng(1), noise_mm=0.0)
    b = measure(seen_robot, back, d, ids, np.random.default_rng(2), noise_mm=0.0)
    np.testing.assert_array_equal(a.seen, b.seen)
    np.testing.assert_allclose(a.points[a.seen], b.points[b.seen], rtol=0, atol=1e-9)
    np.testing.assert_allclose(np.array(list(a.base.values())),
                               np.array(list(b.base.values())), rtol=0, atol=1e-9)
    s1 = measure(seen_robot, back, d, ids, np.random.default_rng(3), noise_mm=0.02)
    s2 = measure(seen_robot, back, d, ids, np.random.default_rng(4), noise_mm=0.02)
    diff = s1.points[s1.seen] - s2.points[s2.seen]
    assert abs(diff.std() / (0.02 * np.sqrt(2)) - 1) < 0.15
    assert np.abs(diff).max() < 0.02 * np.sqrt(2) * 6


@pytest.mark.parametrize(("edit", "key"), [
    (lambda t: t.update(format="something else"), "format"),
    (lambda t: t["limbs"]["L2"]["axes"].pop("R1"), "limbs.L2.axes.R1"),
    (lambda t: t["limbs"]["L1"]["axes"]["U1"].update(direction=[1.0, 0.0]),
     "limbs.L1.axes.U1.direction"),
    (lambda t: t["limbs"]["L1"]["axes"]["U1"].update(direction=[1.0, 0.1, 0.0]),
     "limbs.L1.axes.U1.direction"),
    (lambda t: t["limbs"]["L3"].update(actuator_offset="0.1"), "limbs.L3.actuator_offset"),
    (lambda t: t["limbs"]["L3"]["home"][0].__setitem__(0, 2.0), "limbs.L3.home"),
    (lambda t: t["tracker"].update(matrix=[[1.0, 0.0, 0.0, 0.0]] * 4), "tracker.matrix"),
    (lambda t: t.update(d_ref=t["d_ref"] + 0.5), "d_ref"),
])
def test_bad_truth_files_name_the_key(robot, tmp_path, edit, key):
    truth = machine_truth(make_machine(robot, np.random.default_rng(28)))
    edit(truth)
    path = tmp_path / "bad.yaml"
    path.write_text(dump_yaml(truth))
    with pytest.raises(PrrucalError) as exc:
        load_machine(path, robot)
    text = str(exc.value)
    assert text.startswith(f"{path}:") and f"'{key}'" in text and "\n" not in text


def test_truth_of_another_geometry_is_refused(robot, tmp_path):
    """Base and platform radius both +10 mm: same d_ref, but every line has moved."""
    truth_path = tmp_path / "truth.yaml"
    truth_path.write_text(dump_yaml(machine_truth(make_machine(robot, np.random.default_rng(29)))))
    other = dataclasses.replace(robot, base_radius=robot.base_radius + 10,
                                platform_radius=robot.platform_radius + 10)
    assert other.d_ref == pytest.approx(robot.d_ref)
    with pytest.raises(PrrucalError, match=r"limbs\.L1\.axes\.P\.point.*another robot"):
        load_machine(truth_path, other)


# --------------------------------------------------------------------------- the command

ROBOT_YAML = """\
name: seen
geometry: {base_radius: 200.0, platform_radius: 150.0, link1: 250.0, link2: 40.0,
           reference_height: 400.0}
limits: {actuator: [20.0, 280.0], z: [360.0, 440.0], tilt: 15.0}
targets:
  T1: {position: [50.0, 86.6025, 30.0], normal: [0.8, 0.3, 0.5]}
  T2: {position: [-100.0, 0.0, 30.0], normal: [0.9, 0.1, 0.35]}
  T3: {position: [50.0, -86.6025, 30.0], normal: [0.9, 0.4, 0.45]}
  T4: [0.0, 0.0, 60.0]
base_references: {BR1: [300.0, 0.0, 0.0], BR2: [-150.0, 259.8076, 0.0],
                  BR3: [-150.0, -259.8076, 0.0]}
tracker:
  position: [2200.0, 600.0, 700.0]
  acceptance_angle: 30.0
  noise: {range: 0.005, angle: 6.0}
"""


@pytest.fixture(scope="module")
def cli_files(tmp_path_factory):
    """robot.yaml with a tracker and normals, poses and setpoints of 20 poses (made once)."""
    d = tmp_path_factory.mktemp("simulate_cli")
    (d / "robot.yaml").write_text(ROBOT_YAML)
    ok(run("plan", "--robot", d / "robot.yaml", "--count", 20, "--seed", 2,
           "-o", d / "poses.csv"))
    ok(run("ik", "--robot", d / "robot.yaml", d / "poses.csv", "-o", d / "sp.csv"))
    return d


@pytest.fixture
def cli_dir(cli_files, tmp_path, monkeypatch):
    """A fresh folder with copies of ``cli_files``."""
    for name in ("robot.yaml", "poses.csv", "sp.csv"):
        (tmp_path / name).write_bytes((cli_files / name).read_bytes())
    monkeypatch.chdir(tmp_path)
    return tmp_path


def _xyz(path: str) -> pd.DataFrame:
    return pd.read_csv(path, dtype={"pose_id": str, "target": str}).set_index(
        ["pose_id", "target"])


def test_cli_writes_visible_targets_and_counts_missing(cli_dir):
    res = ok(run("simulate", "--robot", "robot.yaml", "sp.csv", "--truth", "truth.yaml",
                 "-o", "tr.csv"))
    rows = _xyz("tr.csv")
    points = rows.drop(index="base", level=0)
    missing = 20 * 4 - len(points)
    assert missing > 0
    assert f"{missing} of 80 target points not visible" in res.stderr
    assert (points.index.get_level_values("target") == "T4").sum() == 20  # no normal: seen


def test_cli_machine_remeasures_the_saved_machine(cli_dir):
    R = ("--robot", "robot.yaml", "sp.csv")
    ok(run("simulate", *R, "--noise", 0, "--seed", 5, "--truth", "truth.yaml", "-o", "a.csv"))
    ok(run("simulate", *R, "--noise", 0, "--seed", 6, "--machine", "truth.yaml",
           "--truth", "again.yaml", "-o", "b.csv"))
    a, b = _xyz("a.csv"), _xyz("b.csv")
    assert a.index.equals(b.index)
    np.testing.assert_allclose(a.to_numpy(), b.to_numpy(), rtol=0, atol=2e-6)  # %.6f
    assert (cli_dir / "again.yaml").read_text() == (cli_dir / "truth.yaml").read_text()
    ok(run("simulate", *R, "--noise", 0.02, "--seed", 7, "--machine", "truth.yaml",
           "-o", "c.csv"))
    diff = (_xyz("c.csv") - a).to_numpy()
    assert 0.015 < diff.std() < 0.025


@pytest.mark.parametrize(("args", "has"), [
    (["--machine", "truth.yaml", "--error-scale", "2"], "--machine"),
    (["--noise", "0.01", "--tracker-noise", "range=0.005,angle=6"], "not both"),
    (["--tracker-noise", "range=0.005"], "angle"),
    (["--machine", "nope.yaml"], "nope.yaml"),
])
def test_cli_bad_options_one_line(cli_dir, args, has):
    res = run_main("simulate", "--robot", "robot.yaml", "sp.csv", *args)
    line = error_line(res, code=1 if has == "nope.yaml" else 2)
    assert has in line


def test_cli_bad_truth_file_one_line(cli_dir):
    ok(run("simulate", "--robot", "robot.yaml", "sp.csv", "--truth", "truth.yaml",
           "-o", "tr.csv"))
    text = (cli_dir / "truth.yaml").read_text().replace("actuator_offset", "actuator_ofset")
    (cli_dir / "bad.yaml").write_text(text)
    line = error_line(run("simulate", "--robot", "robot.yaml", "sp.csv", "--machine",
                          "bad.yaml", "-o", "out.csv"))
    assert "bad.yaml:" in line and "'limbs.L1.actuator_offset': missing" in line
    assert not (cli_dir / "out.csv").exists()


def test_cli_reports_poses_where_nothing_is_seen(cli_dir):
    away = ROBOT_YAML.replace("[0.8, 0.3, 0.5]", "[-1, 0, 0]").replace(
        "[0.9, 0.1, 0.35]", "[-1, 0, 0]").replace("[0.9, 0.4, 0.45]", "[-1, 0, 0]").replace(
        "  T4: [0.0, 0.0, 60.0]\n", "")
    (cli_dir / "away.yaml").write_text(away)
    ok(run("ik", "--robot", "away.yaml", "poses.csv", "-o", "sp2.csv"))
    res = ok(run("simulate", "--robot", "away.yaml", "sp2.csv", "-o", "tr.csv"))
    assert "20 pose(s) with no visible target: C001" in res.stderr
    assert set(_xyz("tr.csv").index.get_level_values("pose_id")) == {"base"}


def test_identify_copes_with_visibility_thinned_data(seen_robot):
    """Noise-free, visibility-thinned measurements of a machine: the complete model's
    structural set still fits them as well as on full data (below 10·RANK_TOL, see the
    README's completeness note) and predicts every target at held-out poses to that level
    (through the import path)."""
    from helpers_sim import held_out_errors, setpoints

    from prrucal.fit.identify import identify
    from prrucal.measurement.measurements import from_table

    m = make_machine(seen_robot, np.random.default_rng(30))
    d = setpoints(seen_robot, 90, 31)
    ids = [f"P{k:03d}" for k in range(60)]
    got = measure(seen_robot, m, d[:60], ids, np.random.default_rng(0), noise_mm=0.0)
    assert 20 < got.missing < 0.6 * got.seen.size
    sp = pd.DataFrame(d[:60], columns=["d1", "d2", "d3"]).assign(pose_id=ids)
    meas = from_table(got.rows().merge(sp, on="pose_id", how="left"), seen_robot)
    np.testing.assert_array_equal(meas.mask, got.seen[[ids.index(p) for p in meas.pose_ids]])
    from prrucal.fit.identifiability import RANK_TOL

    res = identify(seen_robot, meas, "complete", "tls")
    assert res.before.rms > 0.1 and res.after.rms < 10 * RANK_TOL
    pos_rms, _ = held_out_errors(res.model, m, d[60:])
    assert pos_rms < 10 * RANK_TOL


def test_cli_compares_with_the_plans_targets_column(cli_dir):
    sp = pd.read_csv("sp.csv", dtype=str, keep_default_na=False)
    sp["targets"] = "T1 T2 T3 T4"
    sp.loc[0, "targets"] = "T4"
    sp.to_csv("sp_t.csv", index=False)
    res = ok(run("simulate", "--robot", "robot.yaml", "sp_t.csv", "-o", "tr.csv"))
    seen = _xyz("tr.csv").drop(index="base", level=0)
    first = seen.loc[sp.loc[0, "pose_id"]].index.tolist()
    assert "T4" in first  # no normal: always seen
    unseen = 4 * 19 - (len(seen) - len(first))  # the other 19 poses planned all four
    unplanned = len(first) - 1
    assert f"{unseen} planned target point(s) not seen, {unplanned} seen but not planned" \
        in res.stderr


def test_cli_notes_a_saved_tracker_elsewhere(cli_dir, robot):
    (cli_dir / "truth.yaml").write_text(dump_yaml(machine_truth(
        make_machine(robot, np.random.default_rng(32)))))
    res = ok(run("simulate", "--robot", "robot.yaml", "sp.csv", "--machine", "truth.yaml",
                 "-o", "tr.csv"))
    assert "not at robot.yaml tracker.position [2200.0, 600.0, 700.0]" in res.stderr


def test_simulator_rotations_match_scipy():
    """The simulator's own rotations (screws.py) against scipy's Rotation: exp and log of
    rotation vectors at every angle up to π (and 0), intrinsic X-Y-Z angles both ways."""
    from scipy.spatial.transform import Rotation

    from prrucal.virtual.screws import exp_rotation, rotation_vector, xyz_angles, xyz_matrix

    rng = np.random.default_rng(4)
    w = rng.normal(size=(500, 3))
    w *= (rng.uniform(0, np.pi, 500) / np.linalg.norm(w, axis=1))[:, None]
    w = np.vstack([w, [[0, 0, 0], [1e-13, 0, 0], [0, np.pi - 1e-9, 0], [0, 0, 3.0]]])
    R = Rotation.from_rotvec(w).as_matrix()
    np.testing.assert_allclose(exp_rotation(w), R, atol=1e-14)
    np.testing.assert_allclose(rotation_vector(R), Rotation.from_matrix(R).as_rotvec(),
                               atol=1e-12)
    e = rng.uniform(-1.5, 1.5, (200, 3))
    np.testing.assert_allclose(xyz_matrix(e), Rotation.from_euler("XYZ", e).as_matrix(),
                               atol=1e-14)
    np.testing.assert_allclose(xyz_angles(xyz_matrix(e)), e, atol=1e-12)
