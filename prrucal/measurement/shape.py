"""Rigid-shape check of every measured pose (README: Tracker files, the geometry check).

The platform is rigid: at each pose the measured targets must be robot.yaml's targets ({B})
moved by one proper rigid motion. Per pose, the least-squares fit (Kabsch) of robot.yaml's
targets to the measured ones gives a misfit (largest distance, mm) and the platform's
rotation; with the base registration R ({A} → tracker) the platform's rotation in {A} is
Rᵀ·R_fit, which may not turn further than ``√2·limits.tilt + 5°`` from the identity (α and β
within the tilt limit, γ parasitic). Without a registration the poses are compared with the
orientation most of them share, within twice that. A pose beyond either bound is refused;
when exchanging two of its names makes it fit (and there is something to compare its
orientation with: a registration or other poses), the message names the pose and both
targets. A pose whose misfit is above the tolerance otherwise is data, not a reason to
refuse: its target(s) that may be off (those whose removal leaves the rest within the
tolerance, else all) are flagged ``off-shape`` for identify's outlier test, up to
:data:`FLAG_MAX` mm; beyond, the pose is refused. With two targets only their distance is
checked.
"""

from __future__ import annotations

from itertools import combinations

import numpy as np
import pandas as pd

from ..errors import PrrucalError
from ..model.robot import Robot
from .registration import batch_rigid_fit
from .tables import column_number, row_lines

MARGIN = np.radians(5.0)
"""Allowance (rad) for the parasitic rotation γ and the tracker's tilt."""


def _kabsch(src: np.ndarray, dst: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Batch proper rigid fit ``dst ≈ R·src + t`` for src (K,3), dst (n,K,3)
    (:func:`~prrucal.measurement.registration.batch_rigid_fit`): (R (n,3,3), misfit (n,) =
    largest point distance, mm)."""
    R, t, _ = batch_rigid_fit(src, dst)
    fitted = np.einsum("nij,kj->nki", R, src) + t[:, None]
    return R, np.linalg.norm(dst - fitted, axis=2).max(axis=1)


def _angle(R: np.ndarray) -> np.ndarray:
    """Rotation angle (rad) of each R (…,3,3)."""
    return np.arccos(np.clip((np.trace(R, axis1=-2, axis2=-1) - 1) / 2, -1.0, 1.0))


def _grid(poses: pd.DataFrame, names: list[str]) -> tuple[list[str], np.ndarray, np.ndarray]:
    """Pose ids, (N,K,3) points (NaN where not measured) and the row of each (N,K) (-1)."""
    codes, ids = pd.factorize(poses["pose_id"].astype(str))
    slot = np.array([names.index(t) for t in poses["target"].tolist()], dtype=int)
    grid = np.full((len(ids), len(names), 3), np.nan)
    grid[codes, slot] = poses[["x", "y", "z"]].to_numpy(dtype=float)
    rows = np.full((len(ids), len(names)), -1)
    rows[codes, slot] = np.arange(len(poses))
    return list(ids), grid, rows


def _fits(grid: np.ndarray, nominal: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per pose: rotation (N,3,3, NaN if < 3 targets or collinear), misfit (N,) and which
    poses were fitted; poses are batched by the set of targets they have."""
    seen = np.isfinite(grid[:, :, 0])
    R, misfit = np.full((len(grid), 3, 3), np.nan), np.zeros(len(grid))
    for pattern in np.unique(seen, axis=0):
        k = np.flatnonzero(pattern)
        if k.size < 2:
            continue
        group = np.flatnonzero((seen == pattern).all(axis=1))
        if k.size == 2 or np.linalg.matrix_rank(nominal[k] - nominal[k].mean(0), 1e-6) < 2:
            gap = np.linalg.norm(grid[group][:, k[0]] - grid[group][:, k[1]], axis=1)
            misfit[group] = np.abs(gap - np.linalg.norm(nominal[k[0]] - nominal[k[1]]))
            continue
        R[group], misfit[group] = _kabsch(nominal[k], grid[group][:, k])
    return R, misfit, np.isfinite(R[:, 0, 0])


def pose_misfits(grid: np.ndarray, nominal: np.ndarray) -> np.ndarray:
    """(N,) rigid-shape misfit (mm) of each pose's points (N,K,3, NaN where not measured)."""
    return _fits(grid, nominal)[1]


def _off(R: np.ndarray, fitted: np.ndarray, reference: np.ndarray | None, bound: float
         ) -> np.ndarray:
    """Poses whose platform rotation is beyond ``bound`` from {A} (``reference``: the
    registration's R) or, without one, beyond 2·bound from the orientation most share."""
    off = np.zeros(len(R), bool)
    if not fitted.any():
        return off
    Rf = R[fitted]
    if reference is not None:
        off[fitted] = _angle(reference.T @ Rf) > bound
        return off
    rel = _angle(np.einsum("aji,bjk->abik", Rf, Rf))
    best = int(np.argmax((rel <= 2 * bound).sum(axis=1)))
    off[fitted] = rel[best] > 2 * bound
    return off


def _swap(points: np.ndarray, nominal: np.ndarray, reference: np.ndarray | None,
          bound: float, tol: float) -> tuple[int, int] | None:
    """The two target slots whose exchange makes one pose's points (K,3) fit, if any."""
    for i, j in combinations(np.flatnonzero(np.isfinite(points[:, 0])), 2):
        trial = points.copy()
        trial[[i, j]] = trial[[j, i]]
        R, misfit, fitted = _fits(trial[None], nominal)
        if misfit[0] <= tol and not _off(R, fitted, reference, bound)[0]:
            return int(i), int(j)
    return None


FLAG = "off-shape"
"""The ``flag`` of a target kept although off its pose's rigid shape."""
FLAG_MAX = 10.0
"""Misfit (mm) up to which an off-shape target is flagged; beyond, the pose is refused."""


def _suspects(points: np.ndarray, nominal: np.ndarray, tol: float) -> list[int]:
    """The target slots of one pose (K,3) that may be off: those whose removal leaves the
    others within ``tol`` of the rigid shape, else every measured one."""
    seen = np.flatnonzero(np.isfinite(points[:, 0]))
    fits = []
    for k in seen:
        rest = points.copy()
        rest[k] = np.nan
        fits.append(_fits(rest[None], nominal)[1][0] <= tol)
    return [int(k) for k, ok in zip(seen, fits, strict=True) if ok] or seen.tolist()


def check_shapes(poses: pd.DataFrame, robot: Robot, path: str,
                 registration: np.ndarray | None, tol: float) -> np.ndarray:
    """Rows of ``poses`` to flag off-shape (bool); refuses the first pose whose targets look
    exchanged, turned beyond the limits, or off by more than FLAG_MAX (module docstring).
    ``registration`` is R ({A} → tracker) or None, ``tol`` mm."""
    names = robot.target_names
    flags = np.zeros(len(poses), bool)
    if poses.empty or len(names) < 2:
        return flags
    ids, grid, rows = _grid(poses, names)
    nominal = robot.target_array
    bound = np.sqrt(2.0) * robot.tilt + MARGIN
    R, misfit, fitted = _fits(grid, nominal)
    turned = _off(R, fitted, registration, bound)
    compared = registration is not None or fitted.sum() > 1  # swaps need something to compare
    for n in np.flatnonzero((misfit > tol) | turned):
        line = row_lines(poses)[int(rows[n][rows[n] >= 0].min())]
        swap = _swap(grid[n], nominal, registration, bound, tol) if compared else None
        if swap is not None:
            a, b = names[swap[0]], names[swap[1]]
            raise PrrucalError(f"pose {ids[n]}: targets {a} and {b} look exchanged (with "
                               "their names swapped the pose fits robot.yaml's targets): "
                               "correct the names, or import with --assign position", path,
                               line, column_number(poses, "target"))
        if turned[n]:
            raise PrrucalError(f"pose {ids[n]}: the platform would be turned further than "
                               f"limits.tilt allows ({np.degrees(bound):.0f}° with the "
                               "parasitic rotation): mislabelled targets?", path, line)
        if misfit[n] > FLAG_MAX:
            raise PrrucalError(f"pose {ids[n]}: its targets do not match robot.yaml's target "
                               f"layout (misfit {misfit[n]:.3f} mm, more than {FLAG_MAX:g} "
                               "mm): mislabelled targets, a wrong unit or a misread column?",
                               path, line)
        flags[rows[n][_suspects(grid[n], nominal, tol)]] = True
    return flags
