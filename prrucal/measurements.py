"""The measurement table (DESIGN §8) as arrays: setpoints, target points, base references."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from .errors import PrrucalError
from .robot import Robot
from .tables import column_number, row_lines

SIGMA_COLUMNS = ("sx", "sy", "sz")
"""Optional per-point 1-sigma columns (tracker frame, mm; DESIGN §10)."""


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
    sigmas: np.ndarray | None = None
    """(N,K,3) per-point 1-sigma ``sx,sy,sz`` (tracker frame, mm), NaN where not given; None
    when the table has no such columns."""
    base_sigmas: dict[str, np.ndarray] = field(default_factory=dict)
    """Per base reference: its ``sx,sy,sz`` where given."""

    @property
    def n_poses(self) -> int:
        return len(self.pose_ids)

def _located(df: pd.DataFrame, bad: np.ndarray, column: str, message: str,
             path: str) -> PrrucalError:
    """The error at the first row of ``df`` flagged in ``bad``, with its file line/column."""
    line = row_lines(df)[int(np.flatnonzero(bad)[0])]
    return PrrucalError(message, path, line, column_number(df, column))


def _sigma_columns(df: pd.DataFrame, path: str) -> np.ndarray | None:
    """(rows, 3) sx, sy, sz as numbers (NaN where empty), or None without those columns."""
    if not all(c in df.columns for c in SIGMA_COLUMNS):
        return None
    out = np.full((len(df), 3), np.nan)
    for j, c in enumerate(SIGMA_COLUMNS):
        text = df[c].astype(str).str.strip()
        empty = df[c].isna().to_numpy() | text.isin(["", "nan"]).to_numpy()
        values = pd.to_numeric(text.where(~empty), errors="coerce").to_numpy(float)
        bad = ~empty & ~(np.isfinite(values) & (values > 0))
        if bad.any():
            raise _located(df, bad, c, f"{c} must be a positive number (mm) or empty, got "
                           f"'{text.to_numpy()[bad][0]}'", path)
        out[:, j] = values
    partial = np.isnan(out).any(axis=1) & ~np.isnan(out).all(axis=1)
    if partial.any():
        raise _located(df, partial, SIGMA_COLUMNS[int(np.argmax(np.isnan(out[partial][0])))],
                       "give all of sx, sy, sz for a point, or none", path)
    return out


def from_table(df: pd.DataFrame, robot: Robot, path: str = "measurements") -> Measurements:
    """Arrays from a measurement table with columns pose_id,target,d1,d2,d3,x,y,z (and
    optionally sx,sy,sz)."""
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
    sig = _sigma_columns(df, path)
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
    sigmas, base_sigmas = None, {}
    if sig is not None:
        sigmas = np.full(points.shape, np.nan)
        sigmas[pi, ti] = sig[~is_base]
        base_sigmas = {t: s for t, s in zip(targets[is_base], sig[is_base])
                       if np.isfinite(s).all()}
    return Measurements(pose_ids, d, points, np.isfinite(points).all(axis=2), base, sigmas,
                        base_sigmas)
