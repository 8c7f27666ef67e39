"""What the controller does with a grid compensation table, and the strict reader of that table.

The convention the table is written for (docs "What prrucal refuses"): the controller
computes the nominal IK of the commanded pose (closed form) and adds the offsets d1..d3
interpolated trilinearly (:mod:`prrucal.deliver.interpolation`) between the eight nodes of
the pose's cell. The platform's parasitic x, y, γ are the nominal closed form's plus the
trilinear interpolation of their deviation from it at the nodes (the table's calibrated x, y,
γ minus the nominal ones): the deviation is small and smooth, the closed form is not
interpolated. `ik --compensation` does exactly this, so the table can be validated on the
machine.

The reader (:func:`load_compensation`, YAML or CSV) refuses, at its line and column, anything
that is not exactly what ``compensate --grid`` writes for this robot: numbers that are not
decimal numbers, a grid whose start, stop, step and count disagree, nodes that are not the
header's grid (each index once, at its own z, α, β), nominal setpoints that are not this
robot's nominal IK, corrected ≠ nominal + offset, corrected setpoints beyond the actuator
limits, units other than mm and deg, a table made for another robot.yaml, a table without a
reachable node.
"""

from __future__ import annotations

import csv
import hashlib
import io
import math
import re
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from ..errors import PrrucalError
from ..io import DECIMAL_NUMBER, load_yaml, read_text
from ..model import kinematics as kin
from ..model.robot import Robot
from .compensate import (
    AXES,
    FORMAT,
    GRID_DECIMALS,
    MAX_NODES,
    USABLE,
    grid_nodes,
    outside_limits,
)
from .interpolation import TableGrid
from .table_text import CSV_PARASITIC, CSV_SETPOINTS, csv_columns, nodes_text


@dataclass
class Compensation:
    """A loaded grid compensation table: offsets and parasitic deviations at the nodes."""

    table: TableGrid
    """Values (n_z, n_α, n_β, 6): offset d1..d3 (mm), deviation of x, y (mm) and gamma (deg)
    from the nominal closed form; NaN: unreachable node."""
    grid: dict[str, np.ndarray]
    robot_sha256: str | None
    source: str


COLUMNS = tuple(csv_columns({}))
"""The columns of the flat (CSV) grid table, in order (as compensate writes them)."""
LOOKED_UP = ("offset_d1", "offset_d2", "offset_d3", "x", "y", "gamma")
"""What the controller interpolates, as flat (CSV) columns."""
SETPOINT_TOL = 1e-6
"""mm: nominal setpoints against this robot's nominal IK, corrected against nominal + offset,
corrected against the actuator limits."""
NODE_TOL = 1e-9
"""A node's z, α, β against the grid's (relative to max(1, |value|))."""
_YAML_KEY = {"x": ("parasitic", "x"), "y": ("parasitic", "y"), "gamma": ("parasitic", "gamma"),
             **{c: (c[:-3], c[-2:]) for c in CSV_SETPOINTS}}

Fail = Callable[[int | None, str | None, str], PrrucalError]
"""fail(row k or None, column or None, message): the error, located in the file."""


# ---------------------------------------------------------------- YAML


def _number(value: Any) -> float | None:
    """A finite YAML number as float, else None (booleans and text are not numbers)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return None
    return float(value) if math.isfinite(value) else None


def _yaml_axis(g: Any, fail: Callable[[tuple, str], PrrucalError], a: str) -> np.ndarray:
    """An axis from its start, stop, step and count, which must agree."""
    key = ("grid", a)
    if not isinstance(g, dict) or set(g) != {"start", "stop", "step", "count"}:
        raise fail(key, f"grid.{a} must have exactly start, stop, step and count")
    start, stop, step = (_number(g[k]) for k in ("start", "stop", "step"))
    count = g["count"]
    if None in (start, stop, step):
        raise fail(key, f"grid.{a}: start, stop and step must be numbers")
    if isinstance(count, bool) or not isinstance(count, int) or not 1 <= count <= MAX_NODES:
        raise fail((*key, "count"), f"grid.{a}.count must be an integer in 1..{MAX_NODES}")
    if count == 1 and start != stop:
        raise fail(key, f"grid.{a}: a single node needs start = stop")
    if count > 1 and not (step > 0 and abs(start + (count - 1) * step - stop)
                          <= 1e-6 * step):
        raise fail(key, f"grid.{a}: start {start:g} + (count {count} − 1) × step {step:g} "
                        f"is not stop {stop:g}")
    return np.round(np.linspace(start, stop, count), GRID_DECIMALS)


def _yaml_rows(path: str) -> tuple[dict[str, np.ndarray], list[dict[str, Any]], str, Fail]:
    """Grid, flat typed rows (reachable nodes and unreachable ones), robot sha256, fail."""
    text = read_text(path)
    data, marks = load_yaml(path, text)

    def at(key: tuple, message: str) -> PrrucalError:
        while key and key not in marks:
            key = key[:-1]
        line, col = marks.get(key, (None, None))
        return PrrucalError(message, path, line, col)

    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise at(("format",), f"not a prrucal compensation table (expected format: {FORMAT})")
    if not isinstance(data.get("grid"), dict):
        raise at(("grid",), "the table was made for a list of poses, not a grid: a controller "
                            "cannot interpolate it (use compensate --grid)")
    if "nodes_sha256" in data:
        body = nodes_text(text)
        if body is None or hashlib.sha256(body.encode()).hexdigest() != data["nodes_sha256"]:
            raise at(("nodes_sha256",), "the nodes are not those the table was written with "
                                        "(nodes_sha256 differs): edited or damaged")
    if data.get("units") != {"length": "mm", "angle": "deg"}:
        raise at(("units",), "units must be {length: mm, angle: deg}")
    robot = data.get("robot")
    sha = robot.get("sha256") if isinstance(robot, dict) else None
    if not isinstance(sha, str) or not re.fullmatch(r"[0-9a-f]{64}", sha):
        raise at(("robot",), "robot.sha256 (the robot.yaml the table was made for) is missing "
                             "or not a sha256")
    if set(data["grid"]) != set(AXES):
        raise at(("grid",), f"grid must have exactly the axes {', '.join(AXES)}")
    grid = {a: _yaml_axis(data["grid"][a], at, a) for a in AXES}
    if math.prod(v.size for v in grid.values()) > MAX_NODES:
        raise at(("grid",), f"more than {MAX_NODES:,} nodes")
    rows, groups = [], []
    for group in ("nodes", "unreachable"):
        items = data.get(group)
        if not isinstance(items, list):
            raise at((group,), f"'{group}' must be a list")
        for k, node in enumerate(items):
            rows.append(_yaml_row(node, group == "nodes", lambda key, m, k=k, g=group:
                                  at((g, k, *key), m)))
            groups.append((group, k))

    def fail(k: int | None, column: str | None, message: str) -> PrrucalError:
        if k is None:
            return at(("nodes",), message)
        group, j = groups[k]
        return at((group, j, *_YAML_KEY.get(column, (column,))), message)

    return grid, rows, sha, fail


def _yaml_row(node: Any, reachable: bool, fail: Callable[[tuple, str], PrrucalError]
              ) -> dict[str, Any]:
    """A node mapping → flat typed row; exactly the keys compensate writes."""
    keys = {"index", *AXES, "outside_limits"} | (
        {"nominal", "corrected", "offset", "parasitic"} if reachable else {"reason"})
    if not isinstance(node, dict) or set(node) != keys:
        extra = sorted(map(str, set(node) - keys)) if isinstance(node, dict) else []
        raise fail((), f"a{'' if reachable else 'n unreachable'} node must have exactly the "
                       f"keys {', '.join(sorted(keys))}" + (f" (not {extra[0]})" if extra
                                                            else ""))
    row: dict[str, Any] = {"reachable": reachable, "index": node["index"],
                           "outside_limits": node["outside_limits"]}
    for a in AXES:
        row[a] = node[a]
    if not reachable:
        row["reason"] = node["reason"]
        return row
    for column, (group, name) in _YAML_KEY.items():
        values = node[group]
        want = {"d1", "d2", "d3"} if group != "parasitic" else set(CSV_PARASITIC)
        if not isinstance(values, dict) or set(values) != want:
            raise fail((group,), f"{group} must have exactly {', '.join(sorted(want))}")
        row[column] = values[name]
    return row


# ---------------------------------------------------------------- CSV


def _csv_rows(path: str) -> tuple[dict[str, np.ndarray], list[dict[str, Any]], None, Fail]:
    """Grid (each axis: the distinct values, evenly spaced), flat typed rows, no sha, fail."""
    text = read_text(path)
    lines: list[int] = []
    reader = csv.reader(io.StringIO(text))
    try:
        header = next(reader, None)
        raw = []
        for fields in reader:
            lines.append(reader.line_num)
            raw.append(fields)
    except csv.Error as exc:
        raise PrrucalError(f"not a valid CSV: {exc}", path, reader.line_num) from None
    if not header or "pose_id" in header:
        raise PrrucalError("not a grid compensation CSV (from compensate --grid --format "
                           "csv)", path, 1)
    if tuple(header) != COLUMNS:
        raise PrrucalError(f"the header must be exactly {','.join(COLUMNS)}", path, 1)

    def fail(k: int | None, column: str | None, message: str) -> PrrucalError:
        return PrrucalError(message, path, None if k is None else lines[k],
                            None if column is None else COLUMNS.index(column) + 1)

    rows = []
    for k, fields in enumerate(raw):
        if len(fields) != len(COLUMNS):
            raise fail(k, None, f"{len(fields)} fields, the header has {len(COLUMNS)}")
        rows.append(_csv_row(dict(zip(COLUMNS, fields)), lambda c, m, k=k: fail(k, c, m)))
    if not rows:
        raise PrrucalError("no nodes", path)
    if len(rows) > MAX_NODES:
        raise fail(MAX_NODES, None, f"more than {MAX_NODES:,} nodes")
    grid = {}
    for a in AXES:
        v = np.unique([r[a] for r in rows])
        step = np.diff(v)
        if step.size and np.abs(step - step.mean()).max() > 1e-6 * step.mean():
            raise fail(None, a, f"the {a} values are not evenly spaced: not a grid")
        grid[a] = v
    return grid, rows, None, fail


def _csv_row(fields: dict[str, str], fail: Callable[[str, str], PrrucalError]
             ) -> dict[str, Any]:
    """Flat typed row from text fields: decimal numbers, true/false flags."""
    row: dict[str, Any] = {}
    for c in ("reachable", "outside_limits"):
        if fields[c] not in ("true", "false"):
            raise fail(c, f"{c} must be true or false, not '{fields[c]:.20}'")
        row[c] = fields[c] == "true"
    if not re.fullmatch(r"[0-9]{1,9}", fields["index"]):
        raise fail("index", f"index must be a node number, not '{fields['index']:.20}'")
    row["index"] = int(fields["index"])
    numbers = (*AXES, *CSV_SETPOINTS, *CSV_PARASITIC) if row["reachable"] else AXES
    for c in numbers:
        if not DECIMAL_NUMBER.fullmatch(fields[c]):
            raise fail(c, f"{c} must be a decimal number, not '{fields[c]:.20}'")
        row[c] = float(fields[c])
    for c in (*CSV_SETPOINTS, *CSV_PARASITIC) if not row["reachable"] else ():
        if fields[c]:
            raise fail(c, f"an unreachable node has no {c}")
    row["reason"] = fields["reason"] if not row["reachable"] else None
    return row


# ---------------------------------------------------------------- checks


def _check_rows(grid: dict[str, np.ndarray], rows: list[dict[str, Any]], robot: Robot,
                fail: Fail) -> np.ndarray:
    """Every node once at its own (z, α, β), the setpoints consistent with this robot;
    returns the looked-up values (N, 6) in index order, NaN at unreachable nodes."""
    nodes = grid_nodes(grid)
    n = len(nodes)
    seen = np.full(n, -1)
    for k, r in enumerate(rows):
        idx = r["index"]
        if isinstance(idx, bool) or not isinstance(idx, int) or not 0 <= idx < n:
            raise fail(k, "index", f"index must be a node number 0..{n - 1}")
        if seen[idx] >= 0:
            raise fail(k, "index", f"node {idx} is listed twice")
        seen[idx] = k
        for j, a in enumerate(AXES):
            v = _number(r[a])
            if v is None or abs(v - nodes[idx, j]) > NODE_TOL * max(1.0, abs(nodes[idx, j])):
                raise fail(k, a, f"node {idx} has {a} = {r[a]!r:.20}, the grid says "
                                 f"{nodes[idx, j]:g}")
        if not isinstance(r["outside_limits"], bool):
            raise fail(k, "outside_limits", "outside_limits must be true or false")
        if not r["reachable"] and not (isinstance(r["reason"], str) and r["reason"].strip()):
            raise fail(k, "reason", "an unreachable node needs its reason")
    missing = np.flatnonzero(seen < 0)
    if missing.size:
        raise fail(None, None, f"node {int(missing[0])} is missing ({missing.size} of {n}): "
                               "the nodes must be exactly the grid's")
    outside = outside_limits(robot, nodes)
    for idx in np.flatnonzero(outside != np.array([rows[k]["outside_limits"] for k in seen])):
        raise fail(int(seen[idx]), "outside_limits",
                   f"node {idx}: outside_limits must be {str(bool(outside[idx])).lower()}")
    return _values(nodes, [rows[k] for k in seen], seen, robot, fail)


def _values(nodes: np.ndarray, rows: list[dict[str, Any]], seen: np.ndarray, robot: Robot,
            fail: Fail) -> np.ndarray:
    """(N, 6) offsets and parasitic deviations from the nominal closed form (index order)."""
    reach = np.array([r["reachable"] for r in rows])
    if not reach.any():
        raise fail(None, None, "no reachable node: the table cannot compensate anything")
    columns = (*CSV_SETPOINTS, *CSV_PARASITIC)
    flat = np.full((len(rows), len(columns)), np.nan)
    for i in np.flatnonzero(reach):
        for j, c in enumerate(columns):
            v = _number(rows[i][c])
            if v is None:
                raise fail(int(seen[i]), c, f"{c} must be a finite number, not "
                                            f"{rows[i][c]!r:.20}")
            flat[i, j] = v
    nom, cor, off, par = flat[:, 0:3], flat[:, 3:6], flat[:, 6:9], flat[:, 9:12]
    model = kin.inverse(kin.Model.nominal(robot), nodes[:, 0], *np.radians(nodes[:, 1:]).T)
    unsolved = reach & ~np.isin(model.status, USABLE)
    if unsolved.any():
        i = int(np.argmax(unsolved))
        raise fail(int(seen[i]), "nominal_d1", f"node {i} is listed as reachable, but this "
                                               "robot's nominal IK has no solution there")
    lo, hi = robot.actuator_limits
    nominal_par = np.column_stack([model.coords[:, :2], np.degrees(model.coords[:, 5])])
    checks = (
        (np.abs(nom - model.d), "nominal_d", "is not this robot's nominal IK at the node "
                                             "(another robot.yaml, or a shifted grid?)"),
        (np.abs(cor - nom - off), "offset_d", "≠ corrected − nominal"),
        (np.maximum(lo - cor, cor - hi), "corrected_d", f"is beyond limits.actuator "
                                                       f"[{lo:g}, {hi:g}]"),
        (np.abs(par - nominal_par) - (hi - lo), "x", "is further from the nominal parasitic "
                                                     "motion than the actuator range"),
    )
    for err, prefix, why in checks:
        bad = np.argwhere(np.nan_to_num(err, nan=0.0) > SETPOINT_TOL)
        if bad.size:
            i, j = map(int, bad[0])
            column = f"{prefix}{j + 1}" if prefix.endswith("_d") else CSV_PARASITIC[j]
            raise fail(int(seen[i]), column, f"node {i}: {column} {why}")
    return np.column_stack([off, par - nominal_par])


def load_compensation(path: str, robot: Robot) -> Compensation:
    """A grid compensation table for ``robot``, YAML or (name ending in ``.csv``) the flat
    CSV, strictly checked (see the module)."""
    grid, rows, sha, fail = (_csv_rows if path.lower().endswith(".csv") else _yaml_rows)(path)
    if sha is not None and sha != robot.sha256:
        raise PrrucalError(f"made for another robot.yaml (sha256 {sha[:12]}…, but "
                           f"{Path(robot.source).name} has {robot.sha256[:12]}…)", path)
    values = _check_rows(grid, rows, robot, fail)
    shape = tuple(grid[a].size for a in AXES)
    return Compensation(TableGrid(tuple(grid[a] for a in AXES), values.reshape(*shape, 6)),
                        grid, sha, path)


# ---------------------------------------------------------------- the controller


def controller_status(robot: Robot, nominal: kin.KinematicsResult, zab: np.ndarray,
                      d: np.ndarray) -> np.ndarray:
    """(N,) status of the commanded setpoints ``d``: the nominal IK's where it has none
    (no solution, singular…), else ``actuator_limit`` when d is beyond limits.actuator,
    ``workspace_limit`` outside the z or tilt limits, ``ok``."""
    status = nominal.status.astype(object).copy()
    solved = np.isin(status, ("ok", "actuator_limit", "workspace_limit"))
    lo, hi = robot.actuator_limits
    beyond = ~np.all((d >= lo) & (d <= hi), axis=1)
    status[solved] = "ok"
    status[solved & outside_limits(robot, zab)] = "workspace_limit"
    status[solved & beyond] = "actuator_limit"
    return status


def interpolated_table(robot: Robot, comp: Compensation, poses: pd.DataFrame,
                       path: str = "poses") -> pd.DataFrame:
    """What the controller commands for a poses table (pose_id,z,alpha,beta; mm, deg).

    d = nominal IK (closed form) + trilinear offset of the table; x, y, gamma = the nominal
    closed form's + the trilinear deviation. Columns ``pose_id,d1,d2,d3,x,y,gamma,status``
    (:func:`controller_status` of the corrected setpoints), then the poses' extra columns. A
    pose outside the grid, or in a cell with an unreachable corner, is an error naming it.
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
    parasitic = np.column_stack([nominal.coords[:, :2], np.degrees(nominal.coords[:, 5])])
    for i, name in enumerate(CSV_PARASITIC):
        out[name] = parasitic[:, i] + looked_up[:, 3 + i]
    out["status"] = controller_status(robot, nominal, zab, d)
    for c in poses.columns:
        if c not in out.columns and c not in ("z", "alpha", "beta"):
            out[c] = poses[c].to_numpy()
    return out


def grid_extent(grid: dict[str, np.ndarray]) -> str:
    """``z 370..430, alpha -10..10, beta -10..10`` (mm, deg)."""
    return ", ".join(f"{a} {grid[a][0]:g}..{grid[a][-1]:g}" for a in AXES)
