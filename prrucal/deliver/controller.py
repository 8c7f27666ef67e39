"""What the controller does with a grid compensation table: trilinear look-up of the offsets.

The convention the table is written for (README "Choosing the compensation grid"): the
controller computes the nominal IK of the commanded pose (closed form) and adds the offsets
d1..d3 interpolated trilinearly (:mod:`prrucal.deliver.interpolation`) between the eight nodes of
the
pose's cell; the platform's parasitic x, y, γ are interpolated the same way. `ik
--compensation` does exactly this, so the table itself can be validated on the machine.
"""

from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from ..errors import PrrucalError
from ..model import kinematics as kin
from ..model.robot import Robot
from .compensate import AXES, GRID_DECIMALS, csv_row, grid_nodes, load_table
from .interpolation import TableGrid


@dataclass
class Compensation:
    """A loaded grid compensation table: offsets and parasitic x, y, γ at the nodes."""

    table: TableGrid
    """Values (n_z, n_α, n_β, 6): offset d1..d3 (mm), x, y (mm), gamma (deg); NaN: none."""
    grid: dict[str, np.ndarray]
    robot_sha256: str | None
    source: str


LOOKED_UP = ("offset_d1", "offset_d2", "offset_d3", "x", "y", "gamma")
"""What the controller interpolates, as flat (CSV) columns."""


def _from_yaml(path: str) -> tuple[dict[str, np.ndarray], list[dict[str, Any]], str | None]:
    """The grid (each axis from its start, stop and count), flat node rows, robot sha256."""
    data = load_table(path)
    if not isinstance(data.get("grid"), dict):
        raise PrrucalError("the table was made for a list of poses, not a grid: a "
                           "controller cannot interpolate it (use compensate --grid)", path)
    grid = {a: np.round(np.linspace(float(g["start"]), float(g["stop"]), int(g["count"])),
                        GRID_DECIMALS) for a, g in ((a, data["grid"][a]) for a in AXES)}
    robot = data.get("robot") if isinstance(data.get("robot"), dict) else {}
    return grid, [csv_row(n) for n in data.get("nodes") or []], robot.get("sha256")


def _from_csv(path: str) -> tuple[dict[str, np.ndarray], list[dict[str, Any]], None]:
    """The flat table: axes from the distinct z, alpha, beta values (every node has a row)."""
    from ..io import read_text

    rows = list(csv.DictReader(io.StringIO(read_text(path))))
    if not rows or "pose_id" in rows[0]:
        raise PrrucalError("not a grid compensation CSV (from compensate --grid --format "
                           "csv)", path)
    grid = {a: np.unique([float(r[a]) for r in rows]) for a in AXES}
    nodes = grid_nodes(grid)
    if len(rows) != len(nodes) or any(
            [float(r[a]) for a in AXES] != nodes[int(r["index"])].tolist() for r in rows):
        raise PrrucalError("the rows do not form a complete grid in index order (z slowest, "
                           "beta fastest)", path)
    return grid, [r for r in rows if r["reachable"] == "true"], None


def load_compensation(path: str) -> Compensation:
    """A grid compensation table, YAML or (name ending in ``.csv``) the flat CSV."""
    try:
        grid, rows, sha = (_from_csv if path.lower().endswith(".csv") else _from_yaml)(path)
        values = np.full((math.prod(v.size for v in grid.values()), len(LOOKED_UP)), np.nan)
        for row in rows:
            values[int(row["index"])] = [float(row[k]) for k in LOOKED_UP]
    except (KeyError, TypeError, ValueError, IndexError) as exc:
        raise PrrucalError(f"malformed compensation table ({type(exc).__name__}: {exc})",
                           path) from None
    shape = tuple(grid[a].size for a in AXES)
    return Compensation(TableGrid(tuple(grid[a] for a in AXES), values.reshape(*shape, 6)),
                        grid, sha, path)


def interpolated_table(robot: Robot, comp: Compensation, poses: pd.DataFrame,
                       path: str = "poses") -> pd.DataFrame:
    """What the controller commands for a poses table (pose_id,z,alpha,beta; mm, deg).

    d = nominal IK (closed form) + trilinear offset of the table; x, y, gamma: the table's
    parasitic motion, interpolated the same way. Columns ``pose_id,d1,d2,d3,x,y,gamma,status``
    (status of the nominal IK), then the poses' extra columns. A pose outside the grid, or in
    a cell with an unreachable corner, is an error naming it (file line).
    """
    from ..measurement.tables import row_lines

    if comp.robot_sha256 is not None and comp.robot_sha256 != robot.sha256:
        raise PrrucalError(f"made for another robot.yaml (sha256 {comp.robot_sha256[:12]}…, "
                           f"but {Path(robot.source).name} has {robot.sha256[:12]}…)",
                           comp.source)
    zab = poses[["z", "alpha", "beta"]].to_numpy(float)
    looked_up = comp.table(zab)
    bad = np.flatnonzero(~np.isfinite(looked_up).all(axis=1))
    if bad.size:
        k = int(bad[0])
        where = ("outside the grid" if not comp.table.inside(zab[k:k + 1])[0]
                 else "in a cell with an unreachable node")
        raise PrrucalError(f"pose {poses['pose_id'].iloc[k]} (z={zab[k, 0]:g}, alpha="
                           f"{zab[k, 1]:g}, beta={zab[k, 2]:g}) is {where} of "
                           f"{Path(comp.source).name} ({grid_extent(comp.grid)}); "
                           f"{bad.size} pose(s) refused", path, row_lines(poses)[k])
    nominal = kin.inverse(kin.Model.nominal(robot), zab[:, 0], *np.radians(zab[:, 1:]).T)
    out = pd.DataFrame({"pose_id": poses["pose_id"].to_numpy()})
    d = nominal.d + looked_up[:, :3]
    for i in range(3):
        out[f"d{i + 1}"] = d[:, i]
    for i, name in enumerate(("x", "y", "gamma")):
        out[name] = looked_up[:, 3 + i]
    out["status"] = nominal.status
    for c in poses.columns:
        if c not in out.columns and c not in ("z", "alpha", "beta"):
            out[c] = poses[c].to_numpy()
    return out


def grid_extent(grid: dict[str, np.ndarray]) -> str:
    """``z 370..430, alpha -10..10, beta -10..10`` (mm, deg)."""
    return ", ".join(f"{a} {grid[a][0]:g}..{grid[a][-1]:g}" for a in AXES)
