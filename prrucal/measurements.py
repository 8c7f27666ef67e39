"""The measurement table (DESIGN §8) as arrays: setpoints, target points, base references."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from .errors import PrrucalError
from .robot import Robot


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

    def subset(self, rows: np.ndarray) -> Measurements:
        """The poses selected by index array or boolean mask ``rows``."""
        idx = np.arange(self.n_poses)[rows]
        return Measurements([self.pose_ids[k] for k in idx], self.d[idx], self.points[idx],
                            self.mask[idx], dict(self.base))


def from_table(df: pd.DataFrame, robot: Robot, path: str = "measurements") -> Measurements:
    """Arrays from a measurement table with columns pose_id,target,d1,d2,d3,x,y,z."""
    names = robot.target_names
    base_rows = df[df["pose_id"] == "base"]
    unknown = sorted(set(base_rows["target"]) - set(robot.base_references))
    if unknown:
        raise PrrucalError(f"base reference '{unknown[0]}' is not in robot.yaml "
                           f"(known: {', '.join(robot.base_references)})", path)
    base = {r.target: np.array([r.x, r.y, r.z], float) for r in base_rows.itertuples()}
    rows = df[df["pose_id"] != "base"]
    unknown = sorted(set(rows["target"]) - set(names))
    if unknown:
        raise PrrucalError(f"target '{unknown[0]}' is not in robot.yaml "
                           f"(known: {', '.join(names)})", path)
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
    if np.any(spread > 1e-9):
        bad = rows["pose_id"].to_numpy()[spread > 1e-9][0]
        raise PrrucalError(f"pose '{bad}' has rows with different setpoints d1..d3", path)
    return Measurements(pose_ids, d, points, np.isfinite(points).all(axis=2), base)
