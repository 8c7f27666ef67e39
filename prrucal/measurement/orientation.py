"""A 6-D probe's orientation in the tables: the quaternion columns ``q0,q1,q2,q3``.

Scalar first, (q0, q1, q2, q3) = (cos θ/2, sin θ/2·u): the rotation R_TP from the tracker
frame to the probe's frame, a probe axis v_P pointing along R_TP·v_P in the tracker frame
(Leica's ``Q0..Q3`` of a T-Mac are in this convention). A row gives all four or none (then it
is a 3-D point); a given quaternion must have unit norm within QUATERNION_TOL and is
normalised.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ..errors import PrrucalError
from ..model.orientation import mean_rotation, quaternion_matrix, rotation_log
from ..model.robot import Robot
from .tables import QUATERNION_COLUMNS, Columns, column_number, numeric_columns, row_lines

if TYPE_CHECKING:
    import pandas as pd

QUATERNION_TOL = 1e-3
"""Largest accepted | ‖q‖ − 1 |: a quaternion written with 4 decimals is within 2e-4; beyond
1e-3 the four numbers are not a rotation (a wrong column, a scaled export)."""


def has_quaternions(table: pd.DataFrame | Columns) -> bool:
    """Does the table have all four quaternion columns?"""
    return all(c in table.columns for c in QUATERNION_COLUMNS)


def quaternions(table: pd.DataFrame | Columns, path: str) -> np.ndarray | None:
    """(rows, 4) unit quaternions of a table's ``q0..q3`` (NaN rows where empty), or None
    without those columns; a row with some but not all four, or off unit norm, is refused
    at its line and column."""
    if not has_quaternions(table):
        present = [c for c in QUATERNION_COLUMNS if c in table.columns]
        if present:
            missing = [c for c in QUATERNION_COLUMNS if c not in table.columns]
            line = (table.header_line if isinstance(table, Columns)
                    else table.attrs.get("header_line"))
            raise PrrucalError(f"column {present[0]} without {', '.join(missing)}: an "
                               "orientation needs all four of q0,q1,q2,q3", path, line,
                               column_number(table, present[0]))
        return None
    q = numeric_columns(table, QUATERNION_COLUMNS).astype(float)
    given = np.isfinite(q)
    partial = given.any(axis=1) & ~given.all(axis=1)
    if partial.any():
        k = int(np.flatnonzero(partial)[0])
        col = QUATERNION_COLUMNS[int(np.flatnonzero(~given[k])[0])]
        raise PrrucalError(f"{col} is empty but other quaternion cells of the row are not: "
                           "give q0,q1,q2,q3 all four, or none (a 3-D point)", path,
                           row_lines(table)[k], column_number(table, col))
    norm = np.linalg.norm(q, axis=1)
    bad = given.all(axis=1) & ~(np.abs(norm - 1.0) <= QUATERNION_TOL)
    if bad.any():
        k = int(np.flatnonzero(bad)[0])
        raise PrrucalError(f"q0..q3 = {', '.join(f'{v:g}' for v in q[k])} has norm "
                           f"{norm[k]:.6g}: a unit quaternion (scalar first) is expected "
                           f"(norm 1 within {QUATERNION_TOL:g})", path, row_lines(table)[k],
                           column_number(table, QUATERNION_COLUMNS[0]))
    return q / norm[:, None]


def probe_orientations(table: pd.DataFrame | Columns, robot: Robot, path: str,
                       rows: np.ndarray, at: tuple[np.ndarray, np.ndarray],
                       shape: tuple[int, int]) -> np.ndarray | None:
    """(N,K,3,3) R_TP of the pose ``rows`` of a table placed ``at`` (pose, target) indices,
    NaN where not given; None without orientations. A target that is not a 6-D probe of
    robot.yaml must not carry one."""
    q = quaternions(table, path)
    if q is None:
        return None
    given = np.isfinite(q).all(axis=1) & rows
    targets = np.asarray(table["target"], dtype=object)
    bad = given & ~np.isin(targets, list(robot.probes))
    if bad.any():
        k = int(np.flatnonzero(bad)[0])
        raise PrrucalError(f"target '{targets[k]}' has an orientation (q0..q3) but is not a "
                           "6-D probe in robot.yaml (give it six_dof: true), or clear its "
                           "q0..q3", path, row_lines(table)[k],
                           column_number(table, QUATERNION_COLUMNS[0]))
    out = np.full((*shape, 3, 3), np.nan)
    out[at] = quaternion_matrix(q[rows])
    return out


def pooled_sigma(groups: list[np.ndarray], minimum: int) -> float | None:
    """The orientation 1-sigma per axis (rad) of fixed probes' shots, rotations (n,3,3) per
    group (NaN rows: shots without orientation, left out): the rotation vectors of the shots
    about each group's chordal mean, pooled, √(Σ‖e‖² / (3·Σ(n − 1))); None when no group
    has ``minimum`` oriented shots."""
    ss, dof = 0.0, 0
    for R in groups:
        R = R[np.isfinite(R).all(axis=(1, 2))]
        if len(R) < minimum:
            continue
        e = rotation_log(np.swapaxes(mean_rotation(R), -1, -2) @ R)
        ss, dof = ss + float(np.sum(e**2)), dof + len(R) - 1
    return float(np.sqrt(ss / (3 * dof))) if dof else None
