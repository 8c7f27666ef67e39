"""Assignment by position uses the geometry it has: a scalene target triangle is not a
symmetric layout (the rigid shape tells its assignments apart), and point names that are
robot.yaml's target names (``1``, ``2``, ``3``) give the targets, measurement order the
poses."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from helpers_cli import SAMPLE, ok, run
from helpers_sim import setpoints as nominal_setpoints

from prrucal.measurement.tables import read_measurements, write_table
from prrucal.model.robot import load_robot
from prrucal.virtual.simulate import make_machine, simulate_tracker

SCALENE = {"1": [60.0, 80.0, 30.0], "2": [-95.0, 5.0, 30.0], "3": [40.0, -90.0, 30.0]}
"""Sides 172.2, 171.2 and 165.1 mm: within 10 mm of each other (the position tolerance),
far apart for the 0.5 mm rigid-shape tolerance."""


@pytest.fixture
def scalene(tmp_path):
    text = Path(SAMPLE).read_text().split("\n")
    start = next(i for i, line in enumerate(text) if line.startswith("targets:"))
    end = next(i for i, line in enumerate(text) if line.startswith("base_references:"))
    targets = "targets: {" + ", ".join(f"'{k}': {v}" for k, v in SCALENE.items()) + "}"
    path = tmp_path / "robot.yaml"
    path.write_text("\n".join([*text[:start], targets, *text[end:]]))
    return path


def _export(robot_path, tmp_path, repeats: int, poses: int = 1):
    """An SA export of ``poses`` poses (one: nothing to tell a mirrored frame by but the
    shape), points named by SA's numbers 1, 2, 3 (the targets' names),
    each pose's targets shot ``repeats`` times, no base references; and the setpoints."""
    robot = load_robot(robot_path)
    rng = np.random.default_rng(4)
    machine = make_machine(robot, rng)
    d = nominal_setpoints(robot, poses, 4)
    ids = [f"P{k + 1}" for k in range(poses)]
    lines = ["// SpatialAnalyzer 2024.1", "// Cartesian, X Y Z, mm"]
    truth = []
    for _ in range(repeats):
        rows = simulate_tracker(robot, machine, d, ids, rng, 0.005)
        truth.append(rows[rows.pose_id != "base"])
    for pose in ids:
        for shot in truth:
            for r in shot[shot.pose_id == pose].itertuples():
                lines.append(f"{r.target},{r.x:.4f},{r.y:.4f},{r.z:.4f}")
    (tmp_path / "sa.txt").write_text("\n".join(lines) + "\n")
    sp = pd.DataFrame(d, columns=["d1", "d2", "d3"]).assign(pose_id=ids)
    write_table(sp[["pose_id", "d1", "d2", "d3"]], tmp_path / "sp.csv")
    return truth[0]


@pytest.mark.parametrize(("repeats", "poses"), [(1, 1), (3, 1), (2, 3)])
def test_scalene_targets_named_by_number_are_assigned(scalene, tmp_path, repeats, poses):
    truth = _export(scalene, tmp_path, repeats, poses)
    out = tmp_path / "m.csv"
    ok(run("import", tmp_path / "sa.txt", "--setpoints", tmp_path / "sp.csv", "--robot",
           scalene, "--duplicates", "mean", "-o", out))
    table = read_measurements(out)
    got = {(p, t) for p, t in zip(table["pose_id"], table["target"], strict=True)}
    assert got == {(p, t) for p, t in zip(truth.pose_id, truth.target.astype(str),
                                          strict=True)}


def test_without_names_the_shape_still_decides(scalene, tmp_path):
    """The same export with every name replaced by SA's running number: the rigid shape
    alone picks the one assignment of the scalene triangle."""
    truth = _export(scalene, tmp_path, 1)
    lines = (tmp_path / "sa.txt").read_text().split("\n")
    data = [k for k, line in enumerate(lines) if line and not line.startswith("//")]
    for n, k in enumerate(data, start=1):
        lines[k] = f"{n + 100}," + lines[k].split(",", 1)[1]
    (tmp_path / "sa.txt").write_text("\n".join(lines))
    out = tmp_path / "m.csv"
    ok(run("import", tmp_path / "sa.txt", "--setpoints", tmp_path / "sp.csv", "--robot",
           scalene, "-o", out))
    table = read_measurements(out)
    xyz = np.column_stack([table["x"], table["y"], table["z"]])
    for (p, t), row in zip(zip(table["pose_id"], table["target"], strict=True), xyz,
                           strict=True):
        want = truth[(truth.pose_id == p) & (truth.target.astype(str) == t)]
        assert np.abs(want[["x", "y", "z"]].to_numpy()[0] - row).max() < 1e-3
