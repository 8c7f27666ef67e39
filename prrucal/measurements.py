"""The measurement table (DESIGN §8) as arrays: setpoints, target points, base references."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from .errors import PrrucalError
from .robot import Robot
from .tables import column_number, row_lines


@dataclass
class Measurements:
    """Measured target points per pose, in the tracker frame (mm).

    ``points`` (N,K,3) follows ``robot.target_names``; missing targets are NaN with
    ``mask`` False. ``base`` holds the measured base references by name.
    """

    pose_ids: list[str]
    d: np.ndarray
    points: np.ndarray
    mask: np.ndarray
    base: dict[str, np.ndarray]

    @property
    def n_poses(self) -> int:
        return len(self.pose_ids)



def _located(df: pd.DataFrame, bad: np.ndarray, column: str, message: str,
             path: str) -> PrrucalError:
    """The error at the first row of ``df`` flagged in ``bad``, with its file line/column."""
    line = row_lines(df)[int(np.flatnonzero(bad)[0])]
    return PrrucalError(message, path, line, column_number(df, column))


def from_table(df: pd.DataFrame, robot: Robot, path: str = "measurements") -> Measurements:
    """Arrays from a measurement table with columns pose_id,target,d1,d2,d3,x,y,z."""
    names = robot.target_names
    is_base = (df["pose_id"] == "base").to_numpy()
    targets = df["target"].to_numpy(dtype=object)
    bad = is_base & ~np.isin(targets, list(robot.base_references))
    if bad.any():
        raise _located(df, bad, "target", f"base reference '{targets[bad][0]}' is not in "
                       f"robot.yaml (known: {', '.join(robot.base_references)})", path)
    bad = ~is_base & ~np.isin(targets, names)
    if bad.any():
        raise _located(df, bad, "target", f"target '{targets[bad][0]}' is not in robot.yaml "
                       f"(known: {', '.join(names)})", path)
    base_rows = df[is_base]
    base = {r.target: np.array([r.x, r.y, r.z], float) for r in base_rows.itertuples()}
    rows = df[~is_base]
    pose_ids = list(dict.fromkeys(rows["pose_id"]))
    if not pose_ids:
        raise PrrucalError("no measured poses (only base references)", path)
    index = {p: k for k, p in enumerate(pose_ids)}
    d = np.full((len(pose_ids), 3), np.nan)
    points = np.full((len(pose_ids), len(names), 3), np.nan)
    col = {t: k for k, t in enumerate(names)}
    pi = rows["pose_id"].map(index).to_numpy()
    ti = rows["target"].map(col).to_numpy()
    setp = rows[["d1", "d2", "d3"]].to_numpy(float)
    d[pi] = setp
    points[pi, ti] = rows[["x", "y", "z"]].to_numpy(float)
    spread = np.abs(setp - d[pi]).max(axis=1) if len(pi) else np.zeros(0)
    bad = np.zeros(len(df), bool)
    bad[np.flatnonzero(~is_base)[spread > 1e-9]] = True
    if bad.any():
        raise _located(df, bad, "d1", f"pose '{df['pose_id'].to_numpy()[bad][0]}' has rows "
                       "with different setpoints d1..d3", path)
    return Measurements(pose_ids, d, points, np.isfinite(points).all(axis=2), base)
