"""Base references measured more than once: the drift check, and a registration that uses
every set (DESIGN §10)."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from helpers_cli import SAMPLE, error_line, run
from helpers_sim import setpoints as nominal_setpoints
from scipy.spatial.transform import Rotation
from test_tracker import fails

from prrucal.fit.identify import identify
from prrucal.measurement.measurements import from_table
from prrucal.measurement.registration import base_drift, register_base, register_sets, rigid_fit
from prrucal.measurement.tables import read_measurements, write_table
from prrucal.measurement.tracker import import_tracker
from prrucal.model.robot import Robot, load_robot
from prrucal.virtual.simulate import make_machine, simulate_tracker

NOISE = 0.005


@pytest.fixture(scope="module")
def robot() -> Robot:
    return load_robot(SAMPLE)


def moved(points: dict[str, np.ndarray], R: np.ndarray, t: np.ndarray
          ) -> dict[str, np.ndarray]:
    return {n: R @ p + t for n, p in points.items()}


def tracker_points(robot: Robot) -> dict[str, np.ndarray]:
    R = Rotation.from_euler("xyz", [0.2, -0.4, 1.1]).as_matrix()
    return moved(dict(robot.base_references), R, np.array([2500.0, -300.0, 150.0]))


# --- registration and drift, against independent computations -------------------------------

def test_joint_fit_of_two_full_sets_is_the_fit_of_their_mean(robot):
    rng = np.random.default_rng(4)
    first = {n: p + rng.normal(0, 0.01, 3) for n, p in tracker_points(robot).items()}
    second = {n: p + rng.normal(0, 0.01, 3) for n, p in tracker_points(robot).items()}
    reg = register_sets(robot, {"base": first, "base-end": second})
    names = list(robot.base_references)
    mean = np.array([(first[n] + second[n]) / 2 for n in names])
    R, t, _ = rigid_fit(robot.base_reference_array, mean)
    np.testing.assert_allclose(reg.R, R, atol=1e-12)
    np.testing.assert_allclose(reg.t, t, atol=1e-9)
    assert set(reg.residuals) == {*names, *(f"base-end/{n}" for n in names)}
    a1 = np.linalg.norm(second["BR1"] - (R @ robot.base_references["BR1"] + t))
    assert reg.residuals["base-end/BR1"] == pytest.approx(a1, abs=1e-9)


def test_register_base_uses_every_set_of_the_measurements(robot):
    pts = tracker_points(robot)
    end = moved(pts, np.eye(3), np.array([0.02, 0.0, 0.0]))
    rows = [("base", n, *p, np.nan) for n, p in pts.items()]
    rows += [("base-end", n, *p, np.nan) for n, p in end.items()]
    rows += [("P1", "T1", 1.0, 2.0, 3.0, 100.0)]
    df = pd.DataFrame(rows, columns=["pose_id", "target", "x", "y", "z", "d1"])
    meas = from_table(df.assign(d2=100.0, d3=100.0), robot)
    assert list(meas.base) == list(robot.base_references)
    np.testing.assert_allclose(meas.base["BR1"], pts["BR1"])
    assert list(meas.base.sets) == ["base", "base-end"]
    reg = register_base(robot, meas.base)
    # both sets fitted jointly: the translation is half-way between them
    single = register_base(robot, dict(meas.base))
    np.testing.assert_allclose(reg.t - single.t, [0.01, 0.0, 0.0], atol=1e-9)


def test_drift_of_a_translated_set(robot):
    pts = tracker_points(robot)
    drift = base_drift(robot, {"base": pts, "base-end": moved(pts, np.eye(3), [0, 0.3, 0])})
    assert (drift.first, drift.second) == ("base", "base-end")
    assert drift.displacement == pytest.approx(0.3, abs=1e-9)


def workspace_points(robot: Robot) -> np.ndarray:
    """Base references and the targets at the reference pose and the 8 corners of the limits,
    in {A}: platform pose from scipy's intrinsic XYZ rotation and the three planar limb
    constraints n_i·(p + R·r2·u_i) = 0 solved by least squares (not the library's code)."""
    h, (z0, z1), tilt = robot.reference_height, robot.z_limits, robot.tilt
    out = [robot.base_reference_array]
    for z, a, b in [(h, 0, 0)] + [(z, a, b) for z in (z0, z1) for a in (-tilt, tilt)
                                  for b in (-tilt, tilt)]:
        g = np.arctan2(-np.sin(a) * np.sin(b), np.cos(a) + np.cos(b))
        Rb = Rotation.from_euler("XYZ", [a, b, g]).as_matrix()
        phis = np.radians([0.0, 120.0, 240.0])
        n = np.stack([-np.sin(phis), np.cos(phis)], axis=1)
        u = np.stack([np.cos(phis), np.sin(phis), 0 * phis], axis=1)
        rhs = [-robot.platform_radius * np.r_[ni, 0.0] @ Rb @ ui for ni, ui in zip(n, u)]
        xy = np.linalg.lstsq(n, np.array(rhs), rcond=None)[0]
        out.append(robot.target_array @ Rb.T + [xy[0], xy[1], z])
    return np.concatenate(out)


def test_drift_of_a_rotated_set_is_judged_at_the_targets_too(robot):
    R0 = Rotation.from_euler("xyz", [0.2, -0.4, 1.1]).as_matrix()
    t0 = np.array([2500.0, -300.0, 150.0])
    pts = tracker_points(robot)
    R = Rotation.from_rotvec([0.0, 0.0, 2e-4]).as_matrix()
    centre = pts["BR1"]
    turned = {n: R @ (p - centre) + centre for n, p in pts.items()}
    drift = base_drift(robot, {"base": pts, "base-mid": turned})
    q = workspace_points(robot) @ R0.T + t0
    expected = np.linalg.norm((q - centre) @ R.T + centre - q, axis=1).max()
    at_base = max(np.linalg.norm(turned[n] - pts[n]) for n in pts)
    assert expected > 1.05 * at_base  # the targets move more than the base references
    assert drift.displacement == pytest.approx(expected, rel=1e-6)


def test_a_rotation_within_the_limit_at_the_base_but_not_at_the_targets_is_refused(
        robot, tmp_path):
    """Issue 21 item 5: tilting the tracker about the base references' x axis moves them by
    at most θ·|y| (< 0.05 mm) but the targets, 400 mm up, by about θ·√(y² + z²)."""
    tr, sp, tracker = session(robot, tmp_path, seed=3)
    base = tracker[tracker.pose_id == "base"]
    reg = register_sets(robot, {"base": dict(zip(base.target, base[["x", "y", "z"]]
                                                 .to_numpy(float)))})
    theta = 1.5e-4
    tilt = reg.R @ Rotation.from_rotvec([theta, 0.0, 0.0]).as_matrix() @ reg.R.T
    end = tracker.pose_id == "Base-End"
    xyz = base[["x", "y", "z"]].to_numpy(float)
    origin = reg.t  # {A}'s origin in the tracker frame: the axis passes through it
    tracker.loc[end, ["x", "y", "z"]] = (xyz - origin) @ tilt.T + origin
    at_base = np.linalg.norm(tracker.loc[end, ["x", "y", "z"]].to_numpy(float) - xyz,
                             axis=1).max()
    assert at_base < 0.05
    write_table(tracker, tr)
    first_end = int(np.flatnonzero(end)[0]) + 2
    err = fails(import_tracker, tr, sp, robot, line=first_end, column=1, max_drift=0.05,
                match="base-reference sets 'base' and 'base-end' are ")
    assert "more than --max-drift 0.05 mm" in err.message
    shown = float(re.search(r"are ([0-9.]+) mm apart", err.message)[1])
    assert 0.05 < shown < 0.1 and "at target" in err.message


def test_33000_sets_without_a_matrix_over_pairs_of_sets(robot):
    """The moved set is found among 33 000 in memory linear in the sets: a distance matrix
    over pairs of them would take 33 000² × 8 bytes per drift point (bench/drift.py times it)."""
    import tracemalloc

    pts = tracker_points(robot)
    rng = np.random.default_rng(2)
    sets = {"base": pts} | {f"base-{k}": {n: p + rng.normal(0, 0.002, 3) for n, p in
                                          pts.items()} for k in range(33_000)}
    sets["base-17"] = moved(pts, np.eye(3), [0.0, 0.0, 0.4])
    tracemalloc.start()
    drift = base_drift(robot, sets)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert peak < 200e6  # the sets' arrays and images, a few kB per set
    assert "base-17" in (drift.first, drift.second) and drift.displacement > 0.39


def test_drift_of_a_small_set_is_point_by_point(robot):
    pts = tracker_points(robot)
    drift = base_drift(robot, {"base": pts, "base-end": {"BR2": pts["BR2"] + [0, 0, 0.2]}})
    assert drift.displacement == pytest.approx(0.2, abs=1e-9)
    assert base_drift(robot, {"base": pts}) is None


# --- import ---------------------------------------------------------------------------------

def session(robot: Robot, tmp_path: Path, shift: float = 0.0, seed: int = 11,
            n_poses: int = 14) -> tuple[Path, Path, pd.DataFrame]:
    """Simulated session (independent machine model), base references re-measured at the
    end as ``Base-End`` with fresh noise, the tracker moved by ``shift`` mm in between."""
    rng = np.random.default_rng(seed)
    machine = make_machine(robot, rng)
    d = nominal_setpoints(robot, n_poses, seed)
    ids = [f"P{k:03d}" for k in range(n_poses)]
    rows = simulate_tracker(robot, machine, d, ids, rng, NOISE)
    base = rows[rows.pose_id == "base"]
    end = base.assign(pose_id="Base-End")
    end[["x", "y", "z"]] = (base[["x", "y", "z"]].to_numpy() + rng.normal(0, NOISE, (3, 3))
                            + [shift, 0.0, 0.0])
    tracker = pd.concat([rows, end], ignore_index=True)
    write_table(tracker, tmp_path / "tracker.csv")
    write_table(pd.DataFrame(d, columns=["d1", "d2", "d3"]).assign(pose_id=ids)
                [["pose_id", "d1", "d2", "d3"]], tmp_path / "sp.csv")
    return tmp_path / "tracker.csv", tmp_path / "sp.csv", tracker


def test_re_measured_within_noise_is_kept_and_registered(robot, tmp_path):
    tr, sp, _ = session(robot, tmp_path)
    table, report = import_tracker(tr, sp, robot)
    assert table["pose_id"].tolist()[:6] == ["base"] * 3 + ["base-end"] * 3
    assert np.isnan(table.loc[:5, ["d1", "d2", "d3"]].to_numpy(float)).all()
    assert report.base_sets == ["base", "base-end"] and report.n_base_references == 6
    assert report.drift.drift.displacement < 0.05 and report.drift.passed
    assert "base-end/BR3" in report.registration_residuals
    assert any("largest displacement" in line for line in report.summary())
    write_table(table, tmp_path / "m.csv")
    meas = from_table(read_measurements(tmp_path / "m.csv"), robot)
    assert list(meas.base.sets) == ["base", "base-end"]


def test_tracker_moved_is_refused(robot, tmp_path):
    tr, sp, tracker = session(robot, tmp_path, shift=0.3)
    first_end = int(np.flatnonzero(tracker.pose_id == "Base-End")[0]) + 2
    err = fails(import_tracker, tr, sp, robot, line=first_end, column=1,
                match="base-reference sets 'base' and 'base-end' are 0.3")
    limit = float(re.search(r"more than the ([0-9.]+) mm their noise explains", err.message)[1])
    assert 0.05 < limit < 0.2 and "99.9 %" in err.message
    fails(import_tracker, tr, sp, robot, line=first_end, column=1, max_drift=5.0,
          match="their noise explains")  # --max-drift only lowers the limit


def test_identify_as_before(robot, tmp_path):
    """Re-measured base references within the noise: the same calibration, to noise level;
    an exact copy of the first set: the same calibration to 1 % of a standard error (two
    sets give the references a σ̂ of their own, three points a pooled one: the weights
    differ a little)."""
    _, sp, tracker = session(robot, tmp_path)
    single = tracker[tracker.pose_id != "Base-End"]
    copy = pd.concat([single, single[single.pose_id == "base"].assign(pose_id="base-end")])
    results = {}
    for name, frame in {"single": single, "copy": copy, "re-measured": tracker}.items():
        write_table(frame, tmp_path / f"{name}.csv")
        table, _ = import_tracker(tmp_path / f"{name}.csv", sp, robot)
        results[name] = identify(robot, from_table(table, robot))
    a, b, c = results["single"], results["copy"], results["re-measured"]
    se = np.array([a.std_errors.get(p.name, 0.0) for p in a.model.catalogue])
    assert np.all(np.abs(b.model.deviation - a.model.deviation) <= 0.01 * se + 1e-12)
    assert c.identified == a.identified
    assert c.after.rms == pytest.approx(a.after.rms, rel=0.1)
    names = a.unknowns
    for name in a.identified:
        k = names.index(name)
        diff = abs(c.model.deviation[k] - a.model.deviation[k])
        assert diff < 3 * a.std_errors[name] + 1e-6, name


def test_cli_refuses_a_moved_tracker_without_output(robot, tmp_path):
    tr, sp, _ = session(robot, tmp_path, shift=0.3)
    out = tmp_path / "m.csv"
    line = error_line(run("import", tr, "--setpoints", sp, "--robot", SAMPLE, "-o", out))
    found = re.search(r"'base' and 'base-end' are (\d\.\d{3}) mm apart", line)
    assert found and 0.28 < float(found[1]) < 0.32, line
    assert not out.exists()


def test_cli_set_filter_keeps_every_base_set(robot, tmp_path):
    from prrucal.cli.common import read_measurements

    tr, sp, _ = session(robot, tmp_path)
    table, _ = import_tracker(tr, sp, robot)
    table["set"] = ["" if p.startswith("base") else ("calibration" if i % 2 else "validation")
                    for i, p in enumerate(table.pose_id)]
    write_table(table, tmp_path / "m.csv")
    meas = read_measurements(str(tmp_path / "m.csv"), robot, "calibration")
    assert list(meas.base.sets) == ["base", "base-end"]
