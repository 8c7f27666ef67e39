"""The measurement table as arrays: setpoints, target points, base references."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from ..errors import PrrucalError
from ..model.robot import BASE, Robot, base_set
from .tables import SIGMA_COLUMNS, LineNumbers, column_number, is_base, row_lines


class BaseReferences(dict):
    """Measured base references of the first set, name → (3,) mm, tracker frame.

    ``sets`` holds every set (``base`` first, then ``base-<tag>`` in file order), each
    name → (3,); :func:`prrucal.measurement.registration.register_base` fits all of them jointly.
    """

    def __init__(self, sets: dict[str, dict[str, np.ndarray]] | None = None) -> None:
        sets = dict(sets or {})
        super().__init__(next(iter(sets.values()), {}))
        self.sets = sets


@dataclass
class Measurements:
    """Measured target points per pose, in the tracker frame (mm).

    ``points`` (N,K,3) follows ``robot.target_names``; missing targets are NaN with
    ``mask`` False. ``base`` holds the measured base references by name (the first set;
    ``base.sets`` all of them). ``sigmas`` (N,K,3) are per-point 1-sigma (mm, tracker frame)
    from the table's ``sx,sy,sz``, NaN where not given, or None without those columns;
    ``base_sigmas`` likewise per set and name.
    """

    pose_ids: list[str]
    d: np.ndarray
    points: np.ndarray
    mask: np.ndarray
    base: dict[str, np.ndarray]
    sigmas: np.ndarray | None = None
    base_sigmas: dict[str, dict[str, np.ndarray]] = field(default_factory=dict)

    @property
    def n_poses(self) -> int:
        return len(self.pose_ids)

MIN_SIGMA, MAX_SIGMA = 1e-6, 1e3
"""Accepted per-point 1-sigma sx, sy, sz (mm): below 1 nm the weights overflow the solver,
above 1 m a point means nothing."""


def _located(df: pd.DataFrame, bad: np.ndarray, column: str, message: str,
             path: str) -> PrrucalError:
    """The error at the first row of ``df`` flagged in ``bad``, with its file line/column."""
    line = row_lines(df)[int(np.flatnonzero(bad)[0])]
    return PrrucalError(message, path, line, column_number(df, column))


def _base_sets(rows: pd.DataFrame, columns: list[str]) -> dict[str, dict[str, np.ndarray]]:
    """Set → name → values of ``columns`` for the base-reference rows, ``base`` first."""
    names = [base_set(str(p)) for p in rows["pose_id"].tolist()]
    order = sorted(dict.fromkeys(names), key=lambda s: s != BASE)
    values = rows[columns].to_numpy(float)
    targets = rows["target"].tolist()
    out: dict[str, dict[str, np.ndarray]] = {s: {} for s in order}
    for s, t, v in zip(names, targets, values, strict=True):
        out[s][t] = v
    return out


def from_table(df: pd.DataFrame, robot: Robot, path: str = "measurements") -> Measurements:
    """Arrays from a measurement table with columns pose_id,target,d1,d2,d3,x,y,z
    (optionally sx,sy,sz); base-reference rows have pose_id ``base`` or ``base-<tag>``."""
    names = robot.target_names
    base_rows_mask = is_base(df["pose_id"].tolist())
    targets = df["target"].to_numpy(dtype=object)
    bad = base_rows_mask & ~np.isin(targets, list(robot.base_references))
    if bad.any():
        raise _located(df, bad, "target", f"base reference '{targets[bad][0]}' is not in "
                       f"robot.yaml (known: {', '.join(robot.base_references)})", path)
    bad = ~base_rows_mask & ~np.isin(targets, names)
    if bad.any():
        raise _located(df, bad, "target", f"target '{targets[bad][0]}' is not in robot.yaml "
                       f"(known: {', '.join(names)})", path)
    has_sigmas = all(c in df.columns for c in SIGMA_COLUMNS)
    if has_sigmas:
        for c in SIGMA_COLUMNS:  # empty (NaN) is "not given"; a given 1-sigma must be > 0
            v = df[c].to_numpy(float)
            bad = (v < MIN_SIGMA) | (v > MAX_SIGMA)  # NaN compares False: empty passes
            if bad.any():
                raise _located(df, bad, c, f"{c} must be a positive 1-sigma (mm) within "
                               f"{MIN_SIGMA:g}..{MAX_SIGMA:g}, or empty", path)
    base_rows = df[base_rows_mask]
    base = BaseReferences(_base_sets(base_rows, ["x", "y", "z"]))
    base_sigmas = _base_sets(base_rows, list(SIGMA_COLUMNS)) if has_sigmas else {}
    rows = df[~base_rows_mask]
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
    sigmas = None
    if has_sigmas:
        sigmas = np.full_like(points, np.nan)
        sigmas[pi, ti] = rows[list(SIGMA_COLUMNS)].to_numpy(float)
    spread = np.abs(setp - d[pi]).max(axis=1) if len(pi) else np.zeros(0)
    bad = np.zeros(len(df), bool)
    bad[np.flatnonzero(~base_rows_mask)[spread > 1e-9]] = True
    if bad.any():
        raise _located(df, bad, "d1", f"pose '{df['pose_id'].to_numpy()[bad][0]}' has rows "
                       "with different setpoints d1..d3", path)
    return Measurements(pose_ids, d, points, np.isfinite(points).all(axis=2), base, sigmas,
                        base_sigmas)


def table_sets(df: pd.DataFrame) -> list[str]:
    """The table's non-empty ``set`` values over its pose rows (base references have none)."""
    if "set" not in df.columns:
        return []
    poses = ~is_base(df["pose_id"].tolist())
    return sorted(set(df.loc[poses, "set"].astype(str)) - {"", "nan"})


def select_set(df: pd.DataFrame, subset: str | None, path: str = "measurements",
               require_set: bool = False) -> pd.DataFrame:
    """The rows of one ``set`` (``--set NAME``) and every base reference; ``all`` or None
    keeps every row. With ``require_set``, a table of more than one set must name one
    (identify never mixes validation poses into a fit by default). Kept rows keep their
    file line numbers, so later errors still point into the file."""
    sets = table_sets(df)
    if subset is None and require_set and len(sets) > 1:
        raise PrrucalError(f"the table has a 'set' column ({', '.join(sets)}): give "
                           "--set NAME to fit those poses, or --set all", path)
    if subset is None or subset == "all":
        return df
    if "set" not in df.columns:
        raise PrrucalError(f"--set {subset}: the table has no 'set' column", path)
    base = is_base(df["pose_id"].tolist())
    keep = base | (df["set"].astype(str) == subset).to_numpy()
    if not (keep & ~base).any():
        raise PrrucalError(f"--set {subset}: no poses in that set (sets: "
                           f"{', '.join(sets) or 'none'})", path)
    lines = [n for n, k in zip(row_lines(df), keep) if k]
    out = df[keep].reset_index(drop=True)
    out.attrs["lines"] = LineNumbers(lines)
    return out
