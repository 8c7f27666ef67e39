"""Outliers are data: a target off its pose's rigid shape is kept and flagged ``off-shape``,
counted and listed by ``import``, and identify's outlier test treats it; exchanged targets
and a wrong unit are still refused."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from helpers_cli import SAMPLE, ok, run
from helpers_sim import held_out_errors
from helpers_sim import setpoints as nominal_setpoints

from prrucal.errors import PrrucalError
from prrucal.fit.identify import identify
from prrucal.measurement.measurements import from_table
from prrucal.measurement.tables import read_measurements, write_table
from prrucal.measurement.tracker import import_tracker
from prrucal.model.robot import Robot, load_robot
from prrucal.virtual.simulate import make_machine, simulate_tracker


@pytest.fixture(scope="module")
def robot() -> Robot:
    return load_robot(SAMPLE)


@pytest.fixture(scope="module")
def campaign(robot):
    """A machine, 40 calibration poses' tracker rows and setpoints, 30 held-out setpoints."""
    rng = np.random.default_rng(28)
    machine = make_machine(robot, rng)
    d = nominal_setpoints(robot, 70, 28)
    ids = [f"P{k:02d}" for k in range(40)]
    rows = simulate_tracker(robot, machine, d[:40], ids, rng, 0.01)
    sp = pd.DataFrame(d[:40], columns=["d1", "d2", "d3"]).assign(pose_id=ids)
    return machine, rows, sp[["pose_id", "d1", "d2", "d3"]], d[40:]


def moved(rows: pd.DataFrame, fraction: float, seed: int) -> tuple[pd.DataFrame, set]:
    """``rows`` with ``fraction`` of the target points (one per pose at most) moved 2–5 mm
    in a random direction, and their (pose, target)."""
    rng = np.random.default_rng(seed)
    targets = rows[rows.pose_id != "base"]
    poses = targets.pose_id.unique()
    picked = rng.choice(poses, size=max(1, round(fraction * len(targets))), replace=False)
    out, which = rows.copy(), set()
    for pose in picked:
        i = rng.choice(np.flatnonzero(rows.pose_id == pose))
        u = rng.normal(size=3)
        out.loc[i, ["x", "y", "z"]] += rng.uniform(2, 5) * u / np.linalg.norm(u)
        which.add((pose, rows.target[i]))
    return out, which


def visible(rows: pd.DataFrame, bad: pd.DataFrame, which: set) -> set:
    """The moved points a rigid shape can see: a distance to another target of the pose
    changed by more than 0.6 mm (a move along the platform's normal tilts the triangle)."""
    out = set()
    for pose, target in which:
        at = (rows.pose_id == pose).to_numpy()
        one, other = (rows.target[at] == target).to_numpy(), (rows.target[at] != target).to_numpy()
        before, after = (f.loc[at, ["x", "y", "z"]].to_numpy() for f in (rows, bad))
        gaps = [np.linalg.norm(p[other] - p[one], axis=1) for p in (before, after)]
        if np.abs(gaps[1] - gaps[0]).max() > 0.6:
            out.add((pose, target))
    return out


def _accuracy(robot, table, machine, held) -> float:
    result = identify(robot, from_table(table, robot))
    return held_out_errors(result.model, machine, held)[0]


def test_five_percent_gross_outliers(robot, campaign, tmp_path):
    machine, rows, sp, held = campaign
    write_table(sp, tmp_path / "sp.csv")
    write_table(rows, tmp_path / "clean.csv")
    bad, which = moved(rows, 0.05, 1)
    write_table(bad, tmp_path / "bad.csv")
    out = tmp_path / "m.csv"
    result = ok(run("import", tmp_path / "bad.csv", "--setpoints", tmp_path / "sp.csv",
                    "--robot", SAMPLE, "-o", out))
    table = read_measurements(out)
    flagged = {(p, t) for p, t, f in zip(table["pose_id"], table["target"], table["flag"],
                                         strict=True) if f == "off-shape"}
    assert {p for p, _ in flagged} <= {p for p, _ in which}
    assert visible(rows, bad, which) <= flagged and len(flagged) <= 2 * len(which)
    assert f"{len(flagged)} target point(s) off their pose's rigid shape" in result.stderr
    assert f"{sorted(flagged)[0][0]} {sorted(flagged)[0][1]}" in result.stderr
    clean, _ = import_tracker(tmp_path / "clean.csv", tmp_path / "sp.csv", robot)
    assert "flag" not in clean.columns
    a_clean = _accuracy(robot, clean, machine, held)
    a_bad = _accuracy(robot, table, machine, held)
    assert a_bad <= 1.2 * a_clean, (a_bad, a_clean)
    for cmd in (["identify", "--robot", SAMPLE, out, "-o", tmp_path / "cal.yaml"],
                ["validate", "--robot", SAMPLE, "--calibration", tmp_path / "cal.yaml", out,
                 "--in-sample"],
                ["report", "--robot", SAMPLE, "--calibration", tmp_path / "cal.yaml", out,
                 "-o", tmp_path / "r.html"]):
        ok(run(*cmd))


def test_flagged_points_start_outside_the_fit(robot, campaign, tmp_path):
    """identify leaves a flagged point out of its robust start; a flagged point that fits
    comes back (the flag is a hint, the outlier test decides)."""
    _, rows, sp, _ = campaign
    write_table(sp, tmp_path / "sp.csv")
    write_table(rows, tmp_path / "clean.csv")
    table, _ = import_tracker(tmp_path / "clean.csv", tmp_path / "sp.csv", robot)
    table["flag"] = ""
    table.loc[table.index[-1], "flag"] = "off-shape"
    meas = from_table(table, robot)
    assert meas.flagged.sum() == 1 and meas.flagged[-1, -1]
    result = identify(robot, meas)
    assert not result.outliers


def test_exchange_and_unit_still_refused(robot, campaign, tmp_path):
    _, rows, sp, _ = campaign
    write_table(sp, tmp_path / "sp.csv")
    swapped = rows.copy()
    i, j = np.flatnonzero((rows.pose_id == "P05").to_numpy())[:2]
    swapped.loc[[i, j], "target"] = swapped.loc[[j, i], "target"].to_numpy()
    write_table(swapped, tmp_path / "s.csv")
    with pytest.raises(PrrucalError, match="look exchanged"):
        import_tracker(tmp_path / "s.csv", tmp_path / "sp.csv", robot)
    metres = rows.copy()
    metres[["x", "y", "z"]] /= 1000
    write_table(metres, tmp_path / "m.csv")
    with pytest.raises(PrrucalError, match="--units m"):
        import_tracker(tmp_path / "m.csv", tmp_path / "sp.csv", robot)
