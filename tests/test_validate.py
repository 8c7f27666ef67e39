"""prrucal.deliver.validate: validation figures, registration choice, ISO 9283, commanded mode."""

from __future__ import annotations

import dataclasses
import json
import math
import re

import numpy as np
import pandas as pd
import pytest
from helpers_cli import ok, run
from helpers_sim import machine_measurements, setpoints
from scipy.spatial.transform import Rotation

from prrucal.deliver import validate as va
from prrucal.errors import PrrucalError
from prrucal.fit.calibration import Calibration
from prrucal.fit.identify import identify
from prrucal.measurement.measurements import from_table
from prrucal.measurement.registration import Registration
from prrucal.measurement.tables import write_table
from prrucal.model import kinematics as kin
from prrucal.model.robot import load_robot, sample_robot_path
from prrucal.virtual.simulate import make_machine, simulate_tracker

COLUMNS = ["pose_id", "target", "d1", "d2", "d3", "x", "y", "z"]


@pytest.fixture(scope="module")
def robot():
    return load_robot(sample_robot_path())


def deviated(robot, seed: int = 0, scale: float = 1.0) -> kin.Model:
    """The nominal model with random deviations (0.2 mm, 1 mrad) on the identifiable ones."""
    rng = np.random.default_rng(seed)
    nominal = kin.Model.nominal(robot)
    size = np.array([0.0 if p.passive_offset else 1e-3 if p.is_angle else 0.2
                     for p in nominal.catalogue])
    return nominal.with_deviation(rng.normal(0.0, 1.0, size.size) * size * scale)


def tracker_frame(seed: int = 1) -> Registration:
    rng = np.random.default_rng(seed)
    R = Rotation.random(random_state=seed).as_matrix()
    return Registration(R, rng.uniform(-3000, 3000, 3), False)


def calibration(model: kin.Model, reg: Registration | None = None) -> Calibration:
    reg = reg or Registration(np.eye(3), np.zeros(3), False)
    return Calibration(model=model, registration=reg, kind="complete", source="cal.yaml",
                       data={})


def task(robot, n: int, seed: int = 2) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.column_stack([rng.uniform(370, 430, n), np.radians(rng.uniform(-10, 10, (n, 2)))])


def table(robot, points: np.ndarray, d: np.ndarray, reg: Registration,
          ids: list[str] | None = None, base: list[str] | None = None) -> pd.DataFrame:
    """Measurement rows: base references (exact, mapped by ``reg``), then points (N,K,3) in {A}."""
    ids = ids or [f"P{i:02d}" for i in range(len(d))]
    base = list(robot.base_references) if base is None else base
    rows = [("base", n, np.nan, np.nan, np.nan, *reg.to_tracker(robot.base_references[n]))
            for n in base]
    tracker = reg.to_tracker(points)
    for i, pid in enumerate(ids):
        for k, t in enumerate(robot.target_names):
            rows.append((pid, t, *d[i], *tracker[i, k]))
    return pd.DataFrame(rows, columns=COLUMNS)


def model_points(model: kin.Model, d: np.ndarray) -> np.ndarray:
    T = kin.forward(model, d).T
    return np.einsum("nij,kj->nki", T[:, :3, :3], model.robot.target_array) + T[:, None, :3, 3]


def from_csv(tmp_path, robot, df: pd.DataFrame, name: str = "meas.csv"):
    path = tmp_path / name
    write_table(df, path)
    return va.read_measurement_file(str(path), robot), path


# ---------------------------------------------------------------- figures


def _kabsch(src: np.ndarray, dst: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    cs, cd = src.mean(0), dst.mean(0)
    u, _, vt = np.linalg.svd((src - cs).T @ (dst - cd))
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(vt.T @ u.T))])
    R = vt.T @ D @ u.T
    return R, cd - R @ cs


def test_after_rms_matches_independent_computation(robot, tmp_path):
    rng = np.random.default_rng(5)
    machine = make_machine(robot, rng)
    d = kin.inverse(kin.Model.nominal(robot), *task(robot, 25).T).d
    ids = [f"V{i}" for i in range(len(d))]
    tr = simulate_tracker(robot, machine, d, ids, rng, noise_mm=0.01)
    sp = pd.DataFrame(d, columns=["d1", "d2", "d3"]).assign(pose_id=ids)
    df = tr.merge(sp, on="pose_id", how="left")[COLUMNS]
    df = df.drop(index=[5, 9])  # two target points missing
    meas, path = from_csv(tmp_path, robot, df)
    cal = calibration(deviated(robot, 3))
    out = va.to_json(va.validate(robot, cal, meas))

    raw = pd.read_csv(path, dtype={"pose_id": str})
    base = raw[raw.pose_id == "base"]
    R, t = _kabsch(np.array([robot.base_references[n] for n in base.target]),
                   base[["x", "y", "z"]].to_numpy())
    pts = raw[raw.pose_id != "base"]
    e = {}
    for label, model in (("before", kin.Model.nominal(robot)), ("after", cal.model)):
        T = kin.forward(model, pts[["d1", "d2", "d3"]].to_numpy()).T
        tgt = np.array([robot.targets[n] for n in pts.target])
        pred = np.einsum("nij,nj->ni", T[:, :3, :3], tgt) + T[:, :3, 3]
        e[label] = np.linalg.norm(pts[["x", "y", "z"]].to_numpy() - (pred @ R.T + t), axis=1)
        assert out[label]["rms"] == pytest.approx(np.sqrt(np.mean(e[label] ** 2)), abs=1e-6)
        assert out[label]["mean"] == pytest.approx(e[label].mean(), abs=1e-6)
        assert out[label]["max"] == pytest.approx(e[label].max(), abs=1e-6)
        t1 = (pts.target == "T1").to_numpy()
        assert out["per_target"]["T1"][label]["rms"] == pytest.approx(
            np.sqrt(np.mean(e[label][t1] ** 2)), abs=1e-6)
    assert out["points"] == len(pts) and out["poses"] == 25  # the simulator drops unseen targets
    assert out["registration"] == "base references"
    expect = 100 * (1 - out["after"]["rms"] / out["before"]["rms"])
    assert out["improvement_percent"] == pytest.approx(expect)
    json.dumps(out, allow_nan=False)
    assert all(isinstance(line, str) for line in va.summary_lines(out))


def test_nominal_calibration_gives_before_equal_after(robot, tmp_path):
    d = kin.inverse(kin.Model.nominal(robot), *task(robot, 10).T).d
    df = table(robot, model_points(deviated(robot, 1), d), d, tracker_frame())
    meas, _ = from_csv(tmp_path, robot, df)
    out = va.to_json(va.validate(robot, calibration(kin.Model.nominal(robot)), meas))
    assert out["before"] == out["after"]
    assert out["improvement_percent"] == pytest.approx(0.0)
    assert out["per_axis"]["tracker"]["before"] == out["per_axis"]["tracker"]["after"]


def test_true_model_has_no_error_and_per_axis_frames(robot, tmp_path):
    truth = deviated(robot, 4)
    d = kin.inverse(truth, *task(robot, 12).T).d
    meas, _ = from_csv(tmp_path, robot, table(robot, model_points(truth, d), d, tracker_frame()))
    rep = va.validate(robot, calibration(truth), meas)
    out = va.to_json(rep)
    assert out["after"]["max"] < 1e-7 < 0.05 < out["before"]["rms"]
    assert out["improvement_percent"] > 99.999
    # per-axis RMS: the 3-D RMS² is the sum of the three components' RMS², in either frame
    for frame in ("tracker", "base"):
        axes = out["per_axis"][frame]["before"]
        assert sum(v**2 for v in axes.values()) == pytest.approx(out["before"]["rms"] ** 2)
    r = rep.residuals(rep.before)[rep.used] @ rep.registration.R
    assert out["per_axis"]["base"]["before"]["z"] == pytest.approx(
        np.sqrt(np.mean(r[:, 2] ** 2)))


def test_targets_never_fit_the_registration(robot, tmp_path):
    truth = deviated(robot, 4)
    d = kin.inverse(truth, *task(robot, 8).T).d
    pts = model_points(truth, d)
    reg = tracker_frame()
    pts[3, 1] += reg.R.T @ np.array([0.3, 0.0, 0.4])  # one point 0.5 mm off in the tracker
    meas, _ = from_csv(tmp_path, robot, table(robot, pts, d, reg))
    rep = va.validate(robot, calibration(truth), meas)
    e = np.linalg.norm(rep.residuals(rep.after), axis=2)
    assert e[3, 1] == pytest.approx(0.5, abs=1e-7)
    assert np.delete(e.ravel(), 3 * 3 + 1).max() < 1e-7
    assert va.to_json(rep)["after"]["max_at"] == {"pose_id": "P03", "target": "T2"}


@pytest.mark.parametrize("base", [[], ["BR1", "BR3"]])
def test_fallback_to_calibration_registration(robot, tmp_path, base):
    truth = deviated(robot, 6)
    d = kin.inverse(truth, *task(robot, 8).T).d
    reg = tracker_frame(7)
    meas, _ = from_csv(tmp_path, robot, table(robot, model_points(truth, d), d, reg, base=base))
    out = va.to_json(va.validate(robot, calibration(truth, reg), meas))
    assert out["registration"] == "calibration"
    assert out["after"]["max"] < 1e-7
    assert any(f"{len(base)} usable base reference" in n for n in out["notes"])
    # a wrong calibration registration shows up as error: it really was used
    wrong = Registration(reg.R, reg.t + np.array([0.0, 0.0, 1.0]), False)
    out = va.to_json(va.validate(robot, calibration(truth, wrong), meas))
    assert out["after"]["rms"] == pytest.approx(1.0, abs=1e-6)


def test_base_references_take_precedence(robot, tmp_path):
    truth = deviated(robot, 6)
    d = kin.inverse(truth, *task(robot, 8).T).d
    meas, _ = from_csv(tmp_path, robot,
                       table(robot, model_points(truth, d), d, tracker_frame(7)))
    wrong = Registration(np.eye(3), np.zeros(3), False)
    out = va.to_json(va.validate(robot, calibration(truth, wrong), meas))
    assert out["registration"] == "base references"
    assert out["after"]["max"] < 1e-7
    assert set(out["registration_residuals"]) == {"BR1", "BR2", "BR3"}


def test_fk_failures_are_reported_not_dropped(robot, tmp_path):
    truth = deviated(robot, 2)
    d = kin.inverse(truth, *task(robot, 6).T).d
    pts = model_points(truth, d)
    d_bad = np.vstack([d, [[0.0, 400.0, 0.0]]])
    pts = np.concatenate([pts, pts[:1] + 50.0])
    meas, _ = from_csv(tmp_path, robot, table(robot, pts, d_bad, tracker_frame()))
    out = va.to_json(va.validate(robot, calibration(truth), meas))
    assert out["poses"] == 6 and out["poses_in_file"] == 7 and out["points"] == 18
    assert {(f["pose_id"], f["model"]) for f in out["failures"]} == {
        ("P06", "nominal"), ("P06", "calibrated")}
    assert out["after"]["max"] < 1e-7
    assert any("P06" in line and "failed" in line for line in va.summary_lines(out))


# ---------------------------------------------------------------- ISO 9283


def test_iso_formulas():
    pts = np.array([[1.0, 0, 0], [-1.0, 0, 0], [0, 0, 0]]) * 0.2 + [5.0, 6.0, 7.0]
    ap, comp = va.pose_accuracy(pts, np.array([5.0, 6.0, 6.9]))
    assert ap == pytest.approx(0.1) and comp == pytest.approx([0, 0, 0.1])
    s = 0.2
    assert va.pose_repeatability(pts) == pytest.approx(2 * s / 3 + np.sqrt(3) * s)
    assert va.pose_repeatability(pts[:2]) == pytest.approx(s)


def test_repeat_groups_tolerance():
    d = np.array([[1.0, 2, 3], [5, 5, 5], [1.0, 2, 3 + 9e-7], [1.0, 2, 3 + 1e-4], [5, 5, 5]])
    groups = va.repeat_groups(d)
    assert [g.tolist() for g in groups] == [[0, 2], [1, 4]]
    assert va.repeat_groups(d[:2]) == []


def test_iso9283_on_repeated_poses(robot, tmp_path):
    truth = deviated(robot, 8)
    zab = task(robot, 4)
    d = kin.inverse(truth, *zab.T).d
    d = np.vstack([d, d[[1, 1]]])
    d[5, 0] += 4e-7  # still the same pose (within 1e-6 mm)
    pts = model_points(truth, d)
    reg = tracker_frame(3)
    mean, s = np.array([0.03, -0.04, 0.0]), 0.02  # AP = 0.05 mm, spread s along x
    offsets = mean + np.array([[s, 0, 0], [-s, 0, 0], [0, 0, 0]])
    for j, p in enumerate([1, 4, 5]):
        pts[p] += reg.R.T @ offsets[j]  # offsets given in the tracker frame
    ids = ["P0", "P1", "P2", "P3", "R1", "R2"]
    meas, _ = from_csv(tmp_path, robot, table(robot, pts, d, reg, ids=ids))
    out = va.to_json(va.validate(robot, calibration(truth), meas))
    iso = out["iso9283"]
    assert iso["repeated_poses"] == 1
    group = iso["groups"][0]
    assert group["pose_ids"] == ["P1", "R1", "R2"]
    for name in robot.target_names:
        cell = group["targets"][name]
        assert cell["n"] == 3
        assert cell["ap_after"] == pytest.approx(0.05, abs=1e-6)
        assert cell["ap_after_xyz"] == pytest.approx(mean, abs=1e-6)
        assert cell["rp"] == pytest.approx(2 * s / 3 + np.sqrt(3) * s, abs=1e-6)
        assert cell["ap_before"] > 0.05
    assert iso["rp_max"] == pytest.approx(2 * s / 3 + np.sqrt(3) * s, abs=1e-6)


def test_no_repeats_gives_null(robot, tmp_path):
    d = kin.inverse(kin.Model.nominal(robot), *task(robot, 5).T).d
    df = table(robot, model_points(kin.Model.nominal(robot), d), d, tracker_frame())
    meas, _ = from_csv(tmp_path, robot, df)
    assert va.to_json(va.validate(robot, calibration(deviated(robot)), meas))["iso9283"] is None


# ---------------------------------------------------------------- commanded mode


def _poses(zab: np.ndarray, ids: list[str]) -> pd.DataFrame:
    return pd.DataFrame({"pose_id": ids, "z": zab[:, 0], "alpha": np.degrees(zab[:, 1]),
                         "beta": np.degrees(zab[:, 2])})


def test_commanded_on_the_machine_itself(robot, tmp_path):
    truth = deviated(robot, 9)
    zab = task(robot, 7)
    ids = [f"P{i:02d}" for i in range(7)]
    d = kin.inverse(truth, *zab.T).d
    reg = tracker_frame(4)
    offset = np.array([0.01, -0.02, 0.02])
    pts = model_points(truth, d) + reg.R.T @ offset
    meas, _ = from_csv(tmp_path, robot, table(robot, pts, d, reg))
    rep = va.validate_commanded(robot, calibration(truth), meas, _poses(zab, ids)[::-1])
    out = va.to_json(rep)
    assert out["mode"] == "commanded" and out["before"] is None
    assert out["improvement_percent"] is None
    assert out["after"]["rms"] == pytest.approx(0.03, abs=1e-7)
    assert out["after"]["max"] == pytest.approx(0.03, abs=1e-7)
    axes = out["per_axis"]["tracker"]["after"]
    assert [axes[a] for a in "xyz"] == pytest.approx(np.abs(offset), abs=1e-7)
    assert out["setpoint_mismatch"] < 1e-8 and not out["notes"]
    assert all(isinstance(line, str) for line in va.summary_lines(rep))
    json.dumps(out, allow_nan=False)


def test_commanded_independent_and_setpoint_note(robot, tmp_path):
    truth = deviated(robot, 10)
    zab = task(robot, 6)
    ids = [f"P{i:02d}" for i in range(6)]
    nominal = kin.Model.nominal(robot)
    ik = kin.inverse(nominal, *zab.T)
    d = ik.d  # nominal setpoints sent to the deviated machine
    pts = model_points(truth, d)
    meas, _ = from_csv(tmp_path, robot, table(robot, pts, d, tracker_frame(5)))
    out = va.to_json(va.validate_commanded(robot, calibration(nominal), meas, _poses(zab, ids)))
    T = ik.T
    cmd = np.einsum("nij,kj->nki", T[:, :3, :3], robot.target_array) + T[:, None, :3, 3]
    e = np.linalg.norm(pts - cmd, axis=2)
    assert out["after"]["rms"] == pytest.approx(np.sqrt(np.mean(e**2)), abs=1e-6)
    # with the deviated calibration, these nominal setpoints are not the corrected ones
    out = va.to_json(va.validate_commanded(robot, calibration(truth), meas, _poses(zab, ids)))
    assert out["setpoint_mismatch"] > 0.01
    assert any("corrected setpoints" in n for n in out["notes"])


def test_commanded_missing_pose(robot, tmp_path):
    d = kin.inverse(kin.Model.nominal(robot), *task(robot, 3).T).d
    df = table(robot, model_points(kin.Model.nominal(robot), d), d, tracker_frame())
    meas, _ = from_csv(tmp_path, robot, df)
    poses = _poses(task(robot, 2), ["P00", "P01"])
    with pytest.raises(PrrucalError, match=r"1 measured pose.*P02"):
        va.validate_commanded(robot, calibration(kin.Model.nominal(robot)), meas, poses,
                              "poses.csv")


# ---------------------------------------------------------------- "before" and fitted poses


def test_before_means_the_same_in_identify_and_validate(robot):
    """One meaning of "before" (issue 14.4): with base references, validate's nominal RMS
    equals identify's "before" RMS (both the nominal model in the base-reference frame)."""
    machine = make_machine(robot, np.random.default_rng(81))
    meas = machine_measurements(robot, machine, setpoints(robot, 40, 8),
                                np.random.default_rng(3), 0.01)
    res = identify(robot, meas)
    out = va.to_json(va.validate(robot, calibration(res.model, res.registration), meas))
    assert out["before"]["rms"] == pytest.approx(res.before.rms, rel=1e-9)
    assert out["after"]["rms"] == pytest.approx(res.after.rms, rel=1e-6)
    assert out["after"]["rms"] < out["before"]["rms"]


def test_without_base_references_targets_never_fit_the_frame(robot):
    """Without base references both models are placed by the calibration's registration
    (DESIGN: targets never fit the registration for validation): the nominal errors equal
    the nominal FK mapped by that registration, computed here directly."""
    machine = make_machine(robot, np.random.default_rng(81))
    meas = machine_measurements(robot, machine, setpoints(robot, 40, 8),
                                np.random.default_rng(3), 0.01)
    meas = dataclasses.replace(meas, base={})
    res = identify(robot, meas)
    rep = va.validate(robot, calibration(res.model, res.registration), meas)
    T = kin.forward(kin.Model.nominal(robot), meas.d).T
    p_A = np.einsum("nij,kj->nki", T[:, :3, :3], robot.target_array) + T[:, None, :3, 3]
    pred = p_A @ res.registration.R.T + res.registration.t
    e = np.linalg.norm(meas.points - pred, axis=-1)[meas.mask]
    out = va.to_json(rep)
    assert out["before"]["rms"] == pytest.approx(np.sqrt(np.mean(e**2)), rel=1e-9)
    assert out["before"]["rms"] > res.before.rms  # identify's own best frame is lower
    assert any("no base references" in n for n in rep.notes)


def test_fitted_poses_counted_and_refused(robot):
    """poses_in_fit: the calibration's pose ids when the file is the one it was fitted on
    (same sha256, or unknown); another file (other sha256) has none; held_out_only refuses."""
    d = kin.inverse(kin.Model.nominal(robot), *task(robot, 6).T).d
    model = deviated(robot, 4)
    meas = from_table(table(robot, model_points(model, d), d, tracker_frame()), robot)
    cal = calibration(model)
    cal.data["measurements"] = {"sha256": "abc", "pose_ids": ["P00", "P01", "P02"]}
    assert va.validate(robot, cal, meas).poses_in_fit == 3
    assert va.validate(robot, cal, meas, sha256="abc").poses_in_fit == 3
    assert va.validate(robot, cal, meas, sha256="other", held_out_only=True).poses_in_fit == 0
    with pytest.raises(PrrucalError, match=r"3 of the 6 poses.*--in-sample"):
        va.validate(robot, cal, meas, sha256="abc", held_out_only=True)


def test_the_printed_prediction_is_its_parts_added_in_squares(demo_run):
    """validate's output names the four parts of the predicted held-out error, and the
    printed total is their root sum of squares (to the printed rounding)."""
    work, _ = demo_run
    res = ok(run("validate", "--robot", work / "robot.yaml", "-c", work / "cal-complete.yaml",
                 work / "measurements.csv", "--set", "validation"))
    line = next(x for x in res.stdout.splitlines() if x.startswith("predicted"))
    names = re.findall(r"([a-z ]+) (\d\.\d{4})", line.split("=", 1)[1])
    shown = [n.strip() for n, _ in names]  # prior bias only with a prior that biases
    assert shown[:3] == ["tracker noise", "base registration", "model uncertainty"]
    assert shown[3:] in ([], ["prior bias"])
    total = float(line.split()[1])
    assert math.sqrt(sum(float(v) ** 2 for _, v in names)) == pytest.approx(total, abs=2e-4)
