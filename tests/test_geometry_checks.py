"""Geometry checks at import: what no real campaign gives is refused, naming the pose or
the line (a mirrored or axis-swapped export, two pose labels exchanged, setpoints outside
the actuator limits, an uncertainty out of range)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from helpers_cli import SAMPLE, error_line, run
from helpers_sim import setpoints as nominal_setpoints

from prrucal.measurement.tables import write_table
from prrucal.model.robot import Robot, load_robot
from prrucal.virtual.simulate import make_machine, simulate_tracker


@pytest.fixture(scope="module")
def robot() -> Robot:
    return load_robot(SAMPLE)


@pytest.fixture(scope="module")
def campaign(robot):
    rng = np.random.default_rng(29)
    machine = make_machine(robot, rng)
    d = nominal_setpoints(robot, 12, 29)
    ids = [f"P{k:02d}" for k in range(12)]
    rows = simulate_tracker(robot, machine, d, ids, rng, 0.01)
    sp = pd.DataFrame(d, columns=["d1", "d2", "d3"]).assign(pose_id=ids)
    return rows, sp[["pose_id", "d1", "d2", "d3"]]


def _import(tmp_path, rows, sp, *extra) -> str:
    write_table(rows, tmp_path / "tr.csv")
    write_table(sp, tmp_path / "sp.csv")
    out = tmp_path / "m.csv"
    line = error_line(run("import", tmp_path / "tr.csv", "--setpoints", tmp_path / "sp.csv",
                          "--robot", SAMPLE, "-o", out, *extra))
    assert not out.exists()
    return line


@pytest.mark.parametrize("how", ["z negated", "x and y exchanged"])
def test_a_left_handed_export_is_refused(campaign, tmp_path, how):
    rows, sp = campaign
    bad = rows.copy()
    if how == "z negated":
        bad["z"] = -bad["z"]
    else:
        bad[["x", "y"]] = bad[["y", "x"]].to_numpy()
    assert "fit robot.yaml only mirrored" in _import(tmp_path, bad, sp)


def test_two_pose_labels_exchanged_are_refused_naming_the_pose(campaign, tmp_path):
    rows, sp = campaign
    d = sp[["d1", "d2", "d3"]].to_numpy()
    gap = np.abs(d[:, None] - d[None]).max(axis=2)
    i, j = np.unravel_index(np.argmax(np.where(gap > 20, -gap, -np.inf)), gap.shape)
    a, b = sp.pose_id[i], sp.pose_id[j]
    bad = rows.copy()
    bad["pose_id"] = bad["pose_id"].replace({a: b, b: a})
    line = _import(tmp_path, bad, sp)
    assert (f"pose {a}:" in line or f"pose {b}:" in line) and "from where the nominal" in line
    assert "tr.csv:" in line


def test_setpoints_outside_the_actuator_limits(robot, campaign, tmp_path):
    rows, sp = campaign
    bad = sp.copy()
    bad.loc[3, "d2"] = robot.actuator_limits[1] + 5
    line = _import(tmp_path, rows, bad)
    assert f"sp.csv:5:3: pose {sp.pose_id[3]}: d2 = " in line and "limits.actuator" in line


def test_an_uncertainty_out_of_range_names_its_line(campaign, tmp_path):
    rows, sp = campaign
    leica = rows.rename(columns={"x": "X [mm]", "y": "Y [mm]", "z": "Z [mm]"})
    leica["U(95)"] = 0.02
    leica.loc[7, "U(95)"] = 1e4
    line = _import(tmp_path, leica, sp)
    assert "tr.csv:9:" in line and "1-sigma sx = 5000 mm is outside" in line
