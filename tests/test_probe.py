"""6-D probe campaigns: robot.yaml, the quaternion columns, Leica T-Mac exports, and the fit.

The machine is hidden: the independent POE simulator (``virtual/simulate.py``, joint lines
moved at random, its own scipy rotations for the probe), measured at 40 random poses with
spherical tracker noise and 0.15 mrad orientation noise. Accuracy is held-out: every target
of robot.yaml in {A} at 30 other poses, against the machine's own forward kinematics
(``helpers_sim.held_out_errors``), never against the fit's residuals.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml
from helpers_cli import run
from helpers_sim import held_out_errors, setpoints

from prrucal.errors import PrrucalError
from prrucal.fit.identifiability import default_prior, reference_poses
from prrucal.fit.identify import identify
from prrucal.measurement.measurements import from_table
from prrucal.measurement.noise import parse_tracker_noise
from prrucal.measurement.tables import QUATERNION_COLUMNS, measurement_columns, write_table
from prrucal.measurement.tracker import import_tracker
from prrucal.measurement.weights import measurement_weights
from prrucal.model.robot import TrackerNoise, load_robot
from prrucal.virtual.simulate import make_machine, simulate_tracker

ROBOT = """\
name: probe
geometry: {base_radius: 200.0, platform_radius: 150.0, link1: 250.0, link2: 40.0,
           reference_height: 400.0}
limits: {actuator: [20.0, 280.0], z: [360.0, 440.0], tilt: 15.0}
targets:
  T1: [50.0, 86.6025, 30.0]
  T2: [-100.0, 0.0, 30.0]
  T3: [50.0, -86.6025, 30.0]
  T4: [0.0, 0.0, 60.0]
  TM: {position: [20.0, 10.0, 80.0], six_dof: true%s}
base_references: {A1: [300.0, 0.0, 0.0], A2: [-150.0, 259.8076, 0.0],
                  A3: [-150.0, -259.8076, 0.0]}
tracker:
  position: [2200.0, 600.0, 700.0]
  noise: {range: 0.005, angle: 6.0, orientation: 150.0}
tolerances: {length: 0.5, angle: 2.0}
"""
MOUNT = ", orientation: [10.0, -5.0, 30.0]"
SMRS = ["T1", "T2", "T3", "T4"]


def _robot_file(folder: Path, mount: str = MOUNT) -> Path:
    path = folder / "robot.yaml"
    path.write_text(ROBOT % mount)
    return path


def _measure(folder: Path, robot, seed: int, exact_base: bool = False):
    """(machine, measurement table): a hidden machine measured at 40 random poses through
    files, simulated tracker CSV → import; ``exact_base``: the base references at their
    exact tracker positions (the frame known, so only the identification differs)."""
    rng = np.random.default_rng(seed)
    machine = make_machine(robot, rng)
    d = setpoints(robot, 40, 7)
    ids = [f"P{k:03d}" for k in range(len(d))]
    rows = simulate_tracker(robot, machine, d, ids, rng, tracker_noise=robot.tracker.noise)
    if exact_base:
        base = rows["pose_id"] == "base"
        rows.loc[base, ["x", "y", "z"]] = (robot.base_reference_array @ machine.tracker[:3, :3].T
                                           + machine.tracker[:3, 3])
    write_table(rows, folder / "tracker.csv", float_format="%.9f")
    sp = pd.DataFrame({"pose_id": ids, "d1": d[:, 0], "d2": d[:, 1], "d3": d[:, 2]})
    write_table(sp, folder / "sp.csv", float_format="%.17g")
    table, _ = import_tracker(folder / "tracker.csv", folder / "sp.csv", robot)
    return machine, table, rows


@pytest.fixture(scope="module")
def campaign(tmp_path_factory):
    """(folder, robot, machine, measurement table, tracker rows, validation setpoints)."""
    folder = tmp_path_factory.mktemp("probe")
    robot = load_robot(_robot_file(folder))
    machine, table, rows = _measure(folder, robot, 33)
    write_table(table, folder / "meas.csv")
    return folder, robot, machine, table, rows, setpoints(robot, 30, 99)


def _fit(robot, folder: Path, table: pd.DataFrame, targets: list[str], name: str):
    """identify (weighted, robot.yaml's prior) on the rows of ``targets`` only (and the base
    references), written and read back as a measurement CSV."""
    keep = table["pose_id"].eq("base") | table["target"].isin(targets)
    path = folder / f"{name}.csv"
    write_table(table[keep], path)
    meas = from_table(measurement_columns(path), robot, str(path))
    weights = measurement_weights(meas, robot.tracker.noise, robot)
    return identify(robot, meas, weights=weights, prior=default_prior(robot))


# ---------------------------------------------------------------- robot.yaml


def test_robot_yaml_six_dof_target_and_orientation_noise(tmp_path):
    robot = load_robot(_robot_file(tmp_path))
    assert list(robot.probes) == ["TM"]
    R = robot.probes["TM"]  # Rx(10°)·Ry(−5°)·Rz(30°), written out
    a, b, c = np.radians([10.0, -5.0, 30.0])
    Rx = np.array([[1, 0, 0], [0, math.cos(a), -math.sin(a)], [0, math.sin(a), math.cos(a)]])
    Ry = np.array([[math.cos(b), 0, math.sin(b)], [0, 1, 0], [-math.sin(b), 0, math.cos(b)]])
    Rz = np.array([[math.cos(c), -math.sin(c), 0], [math.sin(c), math.cos(c), 0], [0, 0, 1]])
    np.testing.assert_allclose(R, Rx @ Ry @ Rz, atol=1e-15)
    assert robot.tracker.noise.orientation == pytest.approx(150e-6)
    unknown = load_robot(_robot_file(tmp_path, ""))
    assert unknown.probes == {"TM": None} and unknown.sha256 != robot.sha256


@pytest.mark.parametrize(("mount", "message"), [
    ("-", "must be true or false"),
    (", orientation: [1.0, 2.0]", "must be a list of 3 numbers"),
])
def test_robot_yaml_bad_probe_is_refused(tmp_path, mount, message):
    path = tmp_path / "robot.yaml"
    text = ROBOT % mount if mount != "-" else (ROBOT % "").replace("six_dof: true", "six_dof: 1")
    path.write_text(text)
    with pytest.raises(PrrucalError, match=message):
        load_robot(path)


def test_an_orientation_without_six_dof_is_refused(tmp_path):
    path = tmp_path / "robot.yaml"
    path.write_text((ROBOT % "").replace("six_dof: true", "six_dof: false, orientation: [0.0, "
                                                          "0.0, 0.0]"))
    with pytest.raises(PrrucalError, match="needs six_dof: true") as info:
        load_robot(path)
    assert info.value.line == 10


def test_tracker_noise_option_takes_the_orientation():
    noise = parse_tracker_noise("range=0.005,angle=6,orientation=150")
    assert noise.orientation == pytest.approx(150e-6) and noise.angle == pytest.approx(6e-6)
    assert parse_tracker_noise(noise.spec()) == noise
    with pytest.raises(PrrucalError, match="orientation must be a positive number"):
        parse_tracker_noise("range=0.005,angle=6,orientation=-1")


# ---------------------------------------------------------------- files


def test_simulate_and_import_keep_the_probe_quaternions(campaign):
    """The virtual tracker writes q0..q3 on the probe's rows only (unit norm), import keeps
    them in the measurement table, and the reader turns them into the same rotations as
    scipy's (scalar first)."""
    from scipy.spatial.transform import Rotation

    folder, robot, _, table, rows, _ = campaign
    probe = rows["target"] == "TM"
    q = rows.loc[probe, list(QUATERNION_COLUMNS)].to_numpy()
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-12)
    assert rows.loc[~probe, list(QUATERNION_COLUMNS)].isna().all().all()
    kept = table.loc[table["target"] == "TM", list(QUATERNION_COLUMNS)].to_numpy(float)
    np.testing.assert_allclose(kept, q, atol=1e-9)
    meas = from_table(measurement_columns(folder / "meas.csv"), robot)
    assert meas.orientation_mask[:, 4].all() and not meas.orientation_mask[:, :4].any()
    np.testing.assert_allclose(meas.orientations[:, 4],
                               Rotation.from_quat(q, scalar_first=True).as_matrix(), atol=1e-8)


@pytest.mark.parametrize(("edit", "message", "column"), [
    (lambda q: [*q[:3], ""], "q3 is empty but other quaternion cells", 12),
    (lambda q: [f"{2 * float(v):.9f}" for v in q], "has norm 2", 9),
])
def test_a_bad_quaternion_is_refused_at_its_line(campaign, tmp_path, edit, message, column):
    folder, robot, *_ = campaign
    lines = (folder / "meas.csv").read_text().splitlines()
    k = next(i for i, line in enumerate(lines) if ",TM," in line)
    cells = lines[k].split(",")
    cells[8:12] = edit(cells[8:12])
    lines[k] = ",".join(cells)
    path = tmp_path / "bad.csv"
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(PrrucalError, match=message) as info:
        from_table(measurement_columns(path), robot, str(path))
    assert (info.value.line, info.value.column) == (k + 1, column)


def test_an_orientation_on_an_smr_row_is_refused(campaign, tmp_path):
    folder, *_ = campaign
    lines = (folder / "meas.csv").read_text().splitlines()
    k = next(i for i, line in enumerate(lines) if ",T2," in line)
    cells = lines[k].split(",")
    cells[8:12] = ["1", "0", "0", "0"]
    lines[k] = ",".join(cells)
    path = tmp_path / "smr.csv"
    path.write_text("\n".join(lines) + "\n")
    r = run("identify", "--robot", folder / "robot.yaml", path)
    assert r.exit_code == 1
    assert r.stderr.strip().startswith(f"prrucal: error: {path}:{k + 1}:9: target 'T2' has an "
                                     "orientation")


def tmac(rows: pd.DataFrame) -> bytes:
    """A Leica Tracker Pilot CSV of a T-Mac: cp1252, CRLF, bracketed units, U(95), the
    reflector's name in Target, Q0..Q3 beside X [mm] (empty for the base references' RRR)."""
    head = "Target,X [mm],Y [mm],Z [mm],U(95) [mm],Q0,Q1,Q2,Q3,Temperature [°C],Time Stamp"
    body = []
    for k, r in enumerate(rows.itertuples()):
        probe = r.target == "TM"
        q = ",".join(f"{v:.9f}" for v in (r.q0, r.q1, r.q2, r.q3)) if probe else ",,,"
        body.append(f"{'T-Mac #5100' if probe else 'RRR 1.5in #12'},{r.x:.6f},{r.y:.6f},"
                    f"{r.z:.6f},0.030,{q},20.5,2025-02-12 16:{k // 60:02d}:{k % 60:02d}")
    return ("\r\n".join([head, *body]) + "\r\n").encode("cp1252")


def test_leica_tmac_export_imports_with_its_orientations(campaign, tmp_path):
    """Probe-only Tracker Pilot export (no point names: assigned by position)."""
    folder, robot, _, table, rows, _ = campaign
    probe_rows = rows[(rows["pose_id"] == "base") | (rows["target"] == "TM")]
    path = tmp_path / "tmac.csv"
    path.write_bytes(tmac(probe_rows))
    got, report = import_tracker(path, folder / "sp.csv", robot)
    assert any("cp1252" in n for n in report.notes)
    want = table[(table["pose_id"] == "base") | (table["target"] == "TM")].reset_index(drop=True)
    assert got["target"].tolist() == want["target"].tolist()
    assert got["pose_id"].tolist() == want["pose_id"].tolist()
    cols = ["x", "y", "z", *QUATERNION_COLUMNS]
    np.testing.assert_allclose(got[cols].to_numpy(float), want[cols].to_numpy(float),
                               atol=1e-6)
    np.testing.assert_allclose(got["sx"], 0.015)  # U(95) / 2
    assert set(got.loc[got["target"] == "TM", "reflector"]) == {"T-Mac #5100"}


# ---------------------------------------------------------------- the fit


def test_probe_alone_is_as_accurate_as_four_smrs(campaign):
    """40 poses, only the 6-D probe: held-out accuracy of every target within 1.5× of the
    four-SMR campaign on the same poses (same machine, same tracker)."""
    folder, robot, machine, table, _, d_val = campaign
    smr = _fit(robot, folder, table, SMRS, "smr4")
    probe = _fit(robot, folder, table, ["TM"], "probe")
    assert smr.converged and probe.converged
    assert probe.equations == 40 * 6
    e_smr, _ = held_out_errors(smr.model, machine, d_val)
    e_probe, _ = held_out_errors(probe.model, machine, d_val)
    nominal, _ = held_out_errors(probe.model.with_deviation(probe.model.deviation * 0),
                                 machine, d_val)
    assert e_probe < 1.5 * e_smr
    assert e_probe < 0.2 * nominal
    tm = probe.probes["TM"]
    assert tm["given"] and tm["orientations"] == 40
    assert tm["rms"] < 3 * 150e-6 * math.sqrt(3)


def test_three_smrs_and_a_probe_fit_at_least_as_well_as_the_smrs(campaign, tmp_path):
    """Held-out RMS over three hidden machines whose base references are exact: what the
    probe adds to three SMRs is then not hidden by the base frame's own error, which all
    campaigns share (with noisy references the two differ by ±5 % either way)."""
    _, robot, _, _, _, d_val = campaign
    e3, e_mixed = [], []
    for seed in range(3):
        machine, table, _ = _measure(tmp_path, robot, seed, exact_base=True)
        for targets, out in ((SMRS[:3], e3), ([*SMRS[:3], "TM"], e_mixed)):
            res = _fit(robot, tmp_path, table, targets, "fit")
            out.append(held_out_errors(res.model, machine, d_val)[0])
    assert np.sqrt(np.mean(np.square(e_mixed))) <= np.sqrt(np.mean(np.square(e3)))


def test_an_unknown_mounting_is_estimated_with_smrs(campaign, tmp_path):
    """Without robot.yaml's orientation the mounting is three nuisance angles: with SMRs it
    is found (the machine's probe sits at the orientation the file no longer gives)."""
    folder, _, _, table, _, _ = campaign
    robot = load_robot(_robot_file(tmp_path, ""))
    res = _fit(robot, tmp_path, table, [*SMRS[:3], "TM"], "free")
    tm = res.probes["TM"]
    assert not tm["given"] and all(s < 0.5e-3 for s in tm["sigma"])
    R_true = load_robot(folder / "robot.yaml").probes["TM"]
    angle = np.arccos(np.clip((np.trace(tm["R"].T @ R_true) - 1) / 2, -1.0, 1.0))
    assert angle < 0.5e-3  # rad; the file's 10°, −5°, 30° mounting found to better than 0.03°
    assert not any(n.startswith("PROBE.") for n in res.estimated)


def test_probe_alone_with_an_unknown_mounting_is_refused_with_a_hint_that_works(campaign,
                                                                                tmp_path):
    table = campaign[3]
    free = _robot_file(tmp_path, "")
    keep = table["pose_id"].eq("base") | table["target"].eq("TM")
    write_table(table[keep], tmp_path / "probe.csv")
    r = run("identify", "--robot", free, tmp_path / "probe.csv", "-o", tmp_path / "cal.yaml")
    assert r.exit_code == 1 and "give the probe's orientation in robot.yaml" in r.stderr
    assert not (tmp_path / "cal.yaml").exists()
    _robot_file(tmp_path, MOUNT)  # the hint followed
    r = run("identify", "--robot", free, tmp_path / "probe.csv", "-o", tmp_path / "cal.yaml")
    assert r.exit_code == 0, r.stderr


def test_validate_reports_the_probe_orientation_error(campaign, tmp_path):
    """identify → calibration YAML (with the probe block) → validate on other poses: the
    orientation error of the probe beside the positions, smaller calibrated than nominal."""
    folder, robot, machine, *_ = campaign
    d = setpoints(robot, 15, 5)
    ids = [f"V{k:02d}" for k in range(len(d))]
    rows = simulate_tracker(robot, machine, d, ids, np.random.default_rng(8),
                            tracker_noise=robot.tracker.noise)
    write_table(rows, tmp_path / "vt.csv")
    write_table(pd.DataFrame({"pose_id": ids, "d1": d[:, 0], "d2": d[:, 1], "d3": d[:, 2]}),
                tmp_path / "vsp.csv", float_format="%.17g")
    r = run("import", tmp_path / "vt.csv", "--setpoints", tmp_path / "vsp.csv", "--robot",
            folder / "robot.yaml", "-o", tmp_path / "val.csv")
    assert r.exit_code == 0, r.stderr
    cal = tmp_path / "cal.yaml"
    r = run("identify", "--robot", folder / "robot.yaml", folder / "meas.csv", "-o", cal)
    assert r.exit_code == 0, r.stderr
    assert "6-D probe" in r.stderr
    block = yaml.safe_load(cal.read_text())["probes"]["TM"]
    assert block["given"] and block["orientations"] == 40
    r = run("validate", "--robot", folder / "robot.yaml", "--calibration", cal,
            tmp_path / "val.csv", "--json")
    assert r.exit_code == 0, r.stderr
    o = json.loads(r.stdout)["orientation"]["TM"]
    assert o["points"] == 15
    assert o["calibrated"]["rms"] < 0.5 * o["nominal"]["rms"]
    assert o["calibrated"]["rms"] < 3 * 0.15 * math.sqrt(3)


# ---------------------------------------------------------------- plan and check


def _probe_only(folder: Path, six_dof: bool = True):
    """robot.yaml with the probe as its only target (as a 3-D point without ``six_dof``)."""
    text = "\n".join(line for line in (ROBOT % MOUNT).split("\n")
                     if not line.startswith(tuple(f"  {t}:" for t in SMRS)))
    if not six_dof:
        text = text.replace(", six_dof: true" + MOUNT, "")
    path = folder / ("tmac.yaml" if six_dof else "point.yaml")
    path.write_text(text)
    return load_robot(path)


def test_the_probe_alone_determines_what_three_smrs_do(tmp_path):
    """Structural identifiability counts the orientation rows: the probe alone determines
    the 48 combinations four SMRs do; its position alone determines fewer."""
    from prrucal.fit.identifiability import structural_identifiability

    smrs = load_robot(_robot_file(tmp_path))
    four = structural_identifiability(smrs, "complete", False).rank
    assert structural_identifiability(_probe_only(tmp_path), "complete", False).rank == four
    assert structural_identifiability(_probe_only(tmp_path, False), "complete", False).rank \
        < four


def test_plan_counts_the_orientation_rows(tmp_path):
    """The probe alone: the plan is feasible (its position alone cannot determine every
    combination, see above), and its design matrix follows the orientation noise: ten times
    the noise, a worse-conditioned plan. (The predicted RMS, of the probe's own point only,
    hardly depends on it.)"""
    from prrucal.plan.plan import plan_table

    robot = _probe_only(tmp_path)
    cond = {}
    for sigma in (150e-6, 1500e-6):
        noise = TrackerNoise(range=0.005, angle=6e-6, orientation=sigma)
        rep = plan_table(robot, 30, seed=2, pool=300, noise=noise)[1]
        assert rep.predicted_rms < 0.05
        cond[sigma] = rep.condition
    assert cond[1500e-6] > 2 * cond[150e-6]


def test_the_probe_has_its_own_acceptance_cone(tmp_path):
    """A probe's ``acceptance_angle`` replaces the tracker's (an SMR's) for it: the probe
    and an SMR on the same axis, 20° for the SMR and 60° for the probe; the probe is seen
    wherever the SMR is, and at poses where the SMR is not."""
    from prrucal.measurement.visibility import visible_targets
    from prrucal.model import kinematics as kin

    text = (ROBOT % MOUNT).replace(
        "T4: [0.0, 0.0, 60.0]", "T4: {position: [20.0, 10.0, 80.0], normal: [1.0, 0.3, 0.2]}"
    ).replace("six_dof: true" + MOUNT, "six_dof: true" + MOUNT + ", normal: [1.0, 0.3, 0.2], "
              "acceptance_angle: 60.0").replace("position: [2200.0, 600.0, 700.0]",
                                                "position: [2200.0, 600.0, 700.0]\n"
                                                "  acceptance_angle: 20.0")
    path = tmp_path / "cone.yaml"
    path.write_text(text)
    robot = load_robot(path)
    assert robot.target_acceptance == {"TM": pytest.approx(math.radians(60.0))}
    fk = kin.inverse(kin.Model.nominal(robot), *reference_poses(robot, 60, 4).T)
    seen = visible_targets(robot, fk.T[fk.ok])
    smr, probe = seen[:, 3], seen[:, 4]
    assert (probe | ~smr).all() and (probe & ~smr).any()



def test_noise_reports_the_orientation_of_a_static_probe(tmp_path):
    """A static run of two fixed probes, 40 shots each, orientation noise 150 µrad per axis
    drawn with scipy's rotations: ``prrucal noise`` finds it (and the point noise still)."""
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(5)
    rows = []
    for name, centre in (("TM", [2500.0, 300.0, 100.0]), ("TN", [2300.0, -400.0, 50.0])):
        R0 = Rotation.from_rotvec(rng.normal(0, 1.0, 3))
        turns = Rotation.from_rotvec(rng.normal(0, 150e-6, (40, 3))) * R0
        xyz = np.asarray(centre) + rng.normal(0, 0.01, (40, 3))
        for p, q in zip(xyz, turns.as_quat(scalar_first=True), strict=True):
            rows.append(f"{name},{p[0]:.6f},{p[1]:.6f},{p[2]:.6f},"
                        + ",".join(f"{v:.10f}" for v in q))
    path = tmp_path / "static.csv"
    path.write_text("target,x,y,z,q0,q1,q2,q3\n" + "\n".join(rows) + "\n")
    r = run("noise", path, "--json")
    assert r.exit_code == 0, r.stderr
    j = json.loads(r.stdout)
    assert j["points"] == 80 and j["targets"] == 2
    assert j["orientation"] == pytest.approx(150.0, rel=0.15)
    assert "orientation=" in j["tracker_noise"]
    assert parse_tracker_noise(j["tracker_noise"]).orientation == pytest.approx(
        j["orientation"] * 1e-6, rel=0.05)


def test_a_table_with_some_quaternion_columns_is_refused(campaign, tmp_path):
    folder, robot, *_ = campaign
    head, body = (folder / "meas.csv").read_text().split("\n", 1)
    assert head.endswith(",q0,q1,q2,q3")
    text = head.replace(",q3", ",note") + "\n" + body
    path = tmp_path / "three.csv"
    path.write_text(text)
    with pytest.raises(PrrucalError, match="column q0 without q3") as info:
        from_table(measurement_columns(path), robot, str(path))
    assert (info.value.line, info.value.column) == (1, 9)
