"""The measurement table as arrays: setpoints, target points, base references."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from ..errors import PrrucalError
from ..model.robot import BASE, Robot, base_set
from .orientation import probe_orientations
from .tables import SIGMA_COLUMNS, Columns, column_number, is_base, numeric_columns, row_lines

if TYPE_CHECKING:
    import pandas as pd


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
    flagged: np.ndarray | None = None
    """(N,K) True where the table's ``flag`` column marks the point (``off-shape``), or
    None without that column: identify's outlier test starts without them."""
    orientations: np.ndarray | None = None
    """(N,K,3,3) a 6-D probe's measured R_TP (tracker frame) from ``q0..q3``, NaN where not
    measured, or None without those columns."""

    @property
    def orientation_mask(self) -> np.ndarray:
        """(N,K) the measured points that have an orientation too (6-D)."""
        if self.orientations is None:
            return np.zeros(self.mask.shape, bool)
        return self.mask & np.isfinite(self.orientations).all(axis=(2, 3))

    @property
    def n_poses(self) -> int:
        return len(self.pose_ids)

MIN_SIGMA, MAX_SIGMA = 1e-6, 1e3
"""Accepted per-point 1-sigma sx, sy, sz (mm): below 1 nm the weights overflow the solver,
above 1 m a point means nothing."""


def _located(table: pd.DataFrame | Columns, bad: np.ndarray, column: str, message: str,
             path: str) -> PrrucalError:
    """The error at the first row of ``table`` flagged in ``bad``, with its file line/column."""
    line = row_lines(table)[int(np.flatnonzero(bad)[0])]
    return PrrucalError(message, path, line, column_number(table, column))


def _base_sets(pose_ids: list[str], targets: list[str], values: np.ndarray,
               ) -> dict[str, dict[str, np.ndarray]]:
    """Set → name → row of ``values`` for base-reference rows, ``base`` first."""
    names = [base_set(p) for p in pose_ids]
    order = sorted(dict.fromkeys(names), key=lambda s: s != BASE)
    out: dict[str, dict[str, np.ndarray]] = {s: {} for s in order}
    for s, t, v in zip(names, targets, values, strict=True):
        out[s][t] = v
    return out


def _check_sigmas(table: pd.DataFrame | Columns, path: str) -> None:
    """A given 1-sigma must lie in MIN_SIGMA..MAX_SIGMA; empty (NaN) is "not given"."""
    for c in SIGMA_COLUMNS:
        v = np.asarray(table[c], dtype=float)
        bad = (v < MIN_SIGMA) | (v > MAX_SIGMA)  # NaN compares False: empty passes
        if bad.any():
            raise _located(table, bad, c, f"{c} must be a positive 1-sigma (mm) within "
                           f"{MIN_SIGMA:g}..{MAX_SIGMA:g}, or empty", path)


def from_table(table: pd.DataFrame | Columns, robot: Robot, path: str = "measurements",
               ) -> Measurements:
    """Arrays from a measurement table (:class:`Columns` or DataFrame) with columns
    pose_id,target,d1,d2,d3,x,y,z (optionally sx,sy,sz, flag); base-reference rows have pose_id
    ``base`` or ``base-<tag>``."""
    names = robot.target_names
    ids = [str(p) for p in np.asarray(table["pose_id"]).tolist()]
    base_rows_mask = is_base(ids)
    targets = np.asarray(table["target"], dtype=object)
    bad = base_rows_mask & ~np.isin(targets, list(robot.base_references))
    if bad.any():
        raise _located(table, bad, "target", f"base reference '{targets[bad][0]}' is not in "
                       f"robot.yaml (known: {', '.join(robot.base_references)})", path)
    bad = ~base_rows_mask & ~np.isin(targets, names)
    if bad.any():
        raise _located(table, bad, "target", f"target '{targets[bad][0]}' is not in "
                       f"robot.yaml (known: {', '.join(names)})", path)
    has_sigmas = all(c in table.columns for c in SIGMA_COLUMNS)
    if has_sigmas:
        _check_sigmas(table, path)
    xyz = numeric_columns(table, ["x", "y", "z"])
    sig = numeric_columns(table, SIGMA_COLUMNS) if has_sigmas else None
    base_ids = [p for p, b in zip(ids, base_rows_mask, strict=True) if b]
    base_targets = targets[base_rows_mask].tolist()
    base = BaseReferences(_base_sets(base_ids, base_targets, xyz[base_rows_mask]))
    base_sigmas = (_base_sets(base_ids, base_targets, sig[base_rows_mask])
                   if sig is not None else {})
    rows = ~base_rows_mask
    row_ids = [p for p, r in zip(ids, rows, strict=True) if r]
    pose_ids = list(dict.fromkeys(row_ids))
    if not pose_ids:
        raise PrrucalError("no measured poses (only base references)", path)
    index = {p: k for k, p in enumerate(pose_ids)}
    col = {t: k for k, t in enumerate(names)}
    d = np.full((len(pose_ids), 3), np.nan)
    points = np.full((len(pose_ids), len(names), 3), np.nan)
    pi = np.array([index[p] for p in row_ids], dtype=int)
    ti = np.array([col[t] for t in targets[rows].tolist()], dtype=int)
    setp = numeric_columns(table, ["d1", "d2", "d3"])[rows]
    d[pi] = setp
    points[pi, ti] = xyz[rows]
    sigmas = None
    if sig is not None:
        sigmas = np.full_like(points, np.nan)
        sigmas[pi, ti] = sig[rows]
    flagged = None
    if "flag" in table.columns:
        cells = np.array([str(v).strip() if v is not None and v == v else ""
                          for v in np.asarray(table["flag"], dtype=object).tolist()])
        flagged = np.zeros(points.shape[:2], bool)
        flagged[pi, ti] = cells[rows] != ""
    spread = np.abs(setp - d[pi]).max(axis=1) if len(pi) else np.zeros(0)
    bad = np.zeros(len(ids), bool)
    bad[np.flatnonzero(rows)[spread > 1e-9]] = True
    if bad.any():
        raise _located(table, bad, "d1", f"pose '{np.asarray(ids)[bad][0]}' has rows "
                       "with different setpoints d1..d3", path)
    return Measurements(pose_ids, d, points, np.isfinite(points).all(axis=2), base, sigmas,
                        base_sigmas, flagged,
                        probe_orientations(table, robot, path, rows, (pi, ti),
                                           points.shape[:2]))


def _set_names(table: Columns) -> np.ndarray:
    """The ``set`` cell of every row as text (empty where blank)."""
    return np.array(["" if v is None or v != v else str(v) for v in table["set"].tolist()],
                    dtype=object)


def table_sets(table: Columns) -> list[str]:
    """The table's non-empty ``set`` values over its pose rows (base references have none)."""
    if "set" not in table:
        return []
    poses = ~is_base(table["pose_id"].tolist())
    return sorted(set(_set_names(table)[poses].tolist()) - {"", "nan"})


def select_set(table: Columns, subset: str | None, path: str = "measurements",
               require_set: bool = False) -> Columns:
    """The rows of one ``set`` (``--set NAME``) and every base reference; ``all`` or None
    keeps every row. With ``require_set``, a table of more than one set must name one
    (identify never mixes validation poses into a fit by default). Kept rows keep their
    file line numbers, so later errors still point into the file."""
    sets = table_sets(table)
    if subset is None and require_set and len(sets) > 1:
        raise PrrucalError(f"the table has a 'set' column ({', '.join(sets)}): give "
                           "--set NAME to fit those poses, or --set all", path)
    if subset is None or subset == "all":
        return table
    if "set" not in table:
        raise PrrucalError(f"--set {subset}: the table has no 'set' column", path)
    base = is_base(table["pose_id"].tolist())
    keep = base | (_set_names(table) == subset)
    if not (keep & ~base).any():
        raise PrrucalError(f"--set {subset}: no poses in that set (sets: "
                           f"{', '.join(sets) or 'none'})", path)
    return table.rows(keep)
