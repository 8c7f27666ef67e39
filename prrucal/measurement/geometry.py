"""Geometry checks at import (docs: Tracker files, the geometry checks): what no real
campaign can give is refused, naming the pose or the line.

- a setpoint of a measured pose outside robot.yaml ``limits.actuator``;
- a per-point 1-sigma ``sx,sy,sz`` (or U(95)/2) outside :data:`prrucal.numbers.NOISE`;
- a left-handed export (mirrored, or two axes exchanged): every point (base references and
  targets at their poses' nominal positions) fits robot.yaml much better by a reflection
  than by any rigid motion;
- a pose whose targets are further than the position tolerance from where the nominal model
  puts them for its setpoints (two pose labels exchanged, the wrong setpoints file), in the
  frame of the base registration, else of the rigid fit of all targets to their nominal
  positions.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from ..errors import PrrucalError
from ..model import kinematics as kin
from ..model.robot import Robot
from ..numbers import NOISE
from .registration import rigid_fit
from .tables import SIGMA_COLUMNS, column_number, row_lines

MIRROR_RATIO = 3.0
"""A reflection fitting this many times better than a rigid motion: a left-handed export."""


def check_setpoints(setpoints: pd.DataFrame, index: np.ndarray, robot: Robot, path: str
                    ) -> None:
    """Refuse the first measured pose (``index`` into ``setpoints``) whose d1..d3 lie outside
    the actuator limits."""
    lo, hi = robot.actuator_limits
    d = setpoints[["d1", "d2", "d3"]].to_numpy(dtype=float)
    used = np.zeros(len(d), bool)
    used[np.unique(index)] = True
    bad = used[:, None] & ((d < lo) | (d > hi))
    if not bad.any():
        return
    k, j = (int(v[0]) for v in np.nonzero(bad))
    raise PrrucalError(f"pose {setpoints['pose_id'].iloc[k]}: d{j + 1} = {d[k, j]:g} mm is "
                       f"outside limits.actuator [{lo:g}, {hi:g}]: not a setpoint the "
                       "machine can have been driven to (wrong setpoints file or robot.yaml?)",
                       path, row_lines(setpoints)[k], column_number(setpoints, f"d{j + 1}"))


def check_sigmas(rows: pd.DataFrame, path: str) -> None:
    """Refuse the first per-point 1-sigma outside the noise range (empty is "not given")."""
    for c in SIGMA_COLUMNS:
        if c not in rows.columns:
            continue
        v = rows[c].to_numpy(dtype=float)
        bad = NOISE.first_bad(v)
        if bad is not None:
            raise PrrucalError(f"1-sigma {c} = {v[bad]:g} mm is outside {NOISE.span()} (for "
                               "U(95), twice that): not a tracker's uncertainty", path,
                               row_lines(rows)[bad], column_number(rows, c))


def nominal_targets(robot: Robot, d: np.ndarray, targets: list[str]) -> np.ndarray:
    """(M,3) nominal position in {A} of each target point (setpoints d (M,3), names);
    NaN where the nominal forward kinematics fails."""
    res = kin.forward(kin.Model.nominal(robot), d)
    slot = {n: k for k, n in enumerate(robot.target_names)}
    local = robot.target_array[[slot[t] for t in targets]]
    T = res.T
    out = np.einsum("mij,mj->mi", T[:, :3, :3], local) + T[:, :3, 3]
    out[~res.solved] = np.nan
    return out


def _rms(src: np.ndarray, dst: np.ndarray) -> float:
    return float(np.sqrt(np.mean(rigid_fit(src, dst)[2] ** 2)))


def check_handedness(nominal: np.ndarray, measured: np.ndarray, tol: float, path: str) -> None:
    """Refuse an export that a reflection fits MIRROR_RATIO times better than any rigid
    motion (points (M,3): nominal in {A}, measured in the export)."""
    ok = np.isfinite(nominal).all(axis=1)
    src, dst = nominal[ok], measured[ok]
    centred = src - src.mean(axis=0) if len(src) else src
    if len(src) < 4 or np.linalg.matrix_rank(centred, tol=1e-3 * np.abs(centred).max()) < 3:
        return
    proper = _rms(src, dst)
    mirrored = _rms(src * [1.0, 1.0, -1.0], dst)
    if proper > tol and mirrored * MIRROR_RATIO < proper:
        raise PrrucalError(f"the points fit robot.yaml only mirrored (rms {mirrored:.2f} mm "
                           f"mirrored, {proper:.1f} mm by the best rigid motion): a "
                           "left-handed export, or two axes exchanged (export X, Y, Z in a "
                           "right-handed frame)", path)


def check_nominal(poses: pd.DataFrame, nominal: np.ndarray, R: np.ndarray | None,
                  t: np.ndarray | None, tol: float, path: str) -> None:
    """Refuse the pose whose targets are furthest beyond ``tol`` mm from their nominal
    positions (M,3, {A}) mapped by the registration (R, t), or by the rigid fit of all
    targets without one."""
    measured = poses[["x", "y", "z"]].to_numpy(dtype=float)
    ok = np.isfinite(nominal).all(axis=1)
    if R is None or t is None:
        if ok.sum() < 3:
            return
        try:
            R, t, res = rigid_fit(nominal[ok], measured[ok])
            keep = np.flatnonzero(ok)[res <= max(tol, np.median(res) * 3)]
            R, t, _ = rigid_fit(nominal[keep], measured[keep])
        except PrrucalError:  # collinear or too few: nothing to judge by
            return
    gap = np.where(ok, np.linalg.norm(nominal @ R.T + t - measured, axis=1), 0.0)
    if not (gap > tol).any():
        return
    k = int(np.argmax(gap))
    pose = poses["pose_id"].iloc[k]
    raise PrrucalError(f"pose {pose}: target {poses['target'].iloc[k]} is {gap[k]:.1f} mm "
                       f"from where the nominal model puts it for the pose's setpoints (more "
                       f"than {tol:g} mm): pose labels exchanged, or the wrong setpoints "
                       "file?", path, row_lines(poses)[k], column_number(poses, "pose_id"))
