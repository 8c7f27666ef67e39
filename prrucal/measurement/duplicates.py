"""Repeated shots of one (pose, target) or base reference (``import --duplicates``; README).

``refuse`` (the default): an error naming both lines. ``last``: the last shot in file order
is kept. ``mean``: the shots' mean, at the first shot's line, with the mean's 1-sigma
``sx,sy,sz``: the shots' own ``sx,sy,sz`` (root mean square) divided by √n where they all
have them, else the noise model's (robot.yaml ``tracker.noise``, the covariance's diagonal at
the mean point, beam from the export frame's origin) divided by √n, else the shots' own
standard deviation (n − 1) divided by √n. Other columns: the first shot's.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from ..model.robot import Robot
from .noise import point_covariance
from .tables import SIGMA_COLUMNS, LineNumbers, row_lines

DUPLICATES = ("refuse", "mean", "last")
KEY = ["pose_id", "target"]


def combine_duplicates(df: pd.DataFrame, how: str, robot: Robot, path: str
                       ) -> tuple[pd.DataFrame, int]:
    """(``df`` with repeated shots combined by ``how``, number of rows removed)."""
    dup = df.duplicated(subset=KEY, keep=False).to_numpy()
    if how == "refuse" or not dup.any():
        return df, 0
    lines = np.asarray(row_lines(df))
    if how == "last":
        keep = ~df.duplicated(subset=KEY, keep="last").to_numpy()
        out = df[keep].reset_index(drop=True)
        out.attrs = {**df.attrs, "lines": LineNumbers(lines[keep].tolist())}
        return out, int((~keep).sum())
    codes = df.groupby(KEY, sort=False).ngroup().to_numpy()
    n = np.bincount(codes).astype(float)
    first = np.unique(codes, return_index=True)[1]  # each group's first shot
    xyz = df[["x", "y", "z"]].to_numpy(dtype=float)
    mean = np.stack([np.bincount(codes, xyz[:, a]) for a in range(3)], axis=1) / n[:, None]
    out = df.iloc[first].reset_index(drop=True)
    out[["x", "y", "z"]] = mean
    out[list(SIGMA_COLUMNS)] = _sigmas(df, codes, n, xyz, mean, robot)
    out.attrs = {**df.attrs, "lines": LineNumbers(lines[first].tolist())}
    return out, int(len(df) - len(out))


def _sigmas(df: pd.DataFrame, codes: np.ndarray, n: np.ndarray, xyz: np.ndarray,
            mean: np.ndarray, robot: Robot) -> np.ndarray:
    """(G,3) 1-sigma of each group's mean (module docstring)."""
    given = (df[list(SIGMA_COLUMNS)].to_numpy(dtype=float) if set(SIGMA_COLUMNS) <= set(df)
             else np.full(xyz.shape, np.nan))
    out = np.full(mean.shape, np.nan)
    has = np.bincount(codes, ~np.isfinite(given).all(axis=1), len(n)) == 0
    if has.any():
        rms = np.sqrt(np.stack([np.bincount(codes, np.nan_to_num(given[:, a]) ** 2)
                                for a in range(3)], axis=1) / n[:, None])
        out[has] = rms[has] / np.sqrt(n[has, None])
    rest = ~has & (n > 1)
    noise = robot.tracker.noise if robot.tracker is not None else None
    if rest.any() and noise is not None:
        cov = point_covariance(mean[rest], np.zeros(3), noise)
        out[rest] = np.sqrt(np.diagonal(cov, axis1=1, axis2=2) / n[rest, None])
    elif rest.any():
        dev = xyz - mean[codes]
        var = np.stack([np.bincount(codes, dev[:, a] ** 2) for a in range(3)], axis=1)
        out[rest] = np.sqrt(var[rest] / (n[rest, None] - 1) / n[rest, None])
    return out
