"""Is a point set in the unit robot.yaml is in? Distances between measured points against
robot.yaml's, with the likely unit named when they do not fit.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..errors import PrrucalError
from ..model.robot import Robot, unknown_name
from .tables import column_number, row_lines

if TYPE_CHECKING:
    import pandas as pd

UNITS = {"mm": 1.0, "m": 1000.0, "in": 25.4}
"""Millimetres per unit of the tracker file."""


def unit_scale(units: str) -> float:
    """Millimetres per ``units`` (mm, m or in); error for anything else."""
    key = str(units).strip().casefold()
    if key not in UNITS:
        raise PrrucalError(f"unknown length unit '{units}' (use mm, m or in)")
    return UNITS[key]


def _points(points: pd.DataFrame | Mapping[str, np.ndarray]
            ) -> tuple[list[str], np.ndarray, list[int | None], int | None]:
    """Names, (M, 3) coordinates, lines and the target column of base-reference points."""
    if not isinstance(points, Mapping):  # a table of rows
        names = [str(n) for n in points["target"].tolist()]
        xyz = points[["x", "y", "z"]].to_numpy(dtype=float).reshape(-1, 3)
        return names, xyz, list(row_lines(points)), column_number(points, "target")
    names = [str(n) for n in points]
    xyz = np.array([np.asarray(points[n], dtype=float) for n in names]).reshape(-1, 3)
    return names, xyz, [None] * len(names), None


def _unit_hint(ratio: float, spread: float, units: str) -> str | None:
    """The unit the file is probably in, if the distance ratio is explained by one."""
    assumed = units.strip().casefold()
    for unit, mm in UNITS.items():
        if unit == assumed or assumed not in UNITS:
            continue
        expected = UNITS[assumed] / mm
        if abs(ratio / expected - 1) < 0.02 and spread < 0.02:
            return unit
    return None


def check_units(points: pd.DataFrame | Mapping[str, np.ndarray], robot: Robot,
                path: str | Path | None = None, tol: float = 0.5,
                units: str = "mm") -> None:
    """Compare pairwise distances of measured base references with robot.yaml.

    ``points`` are base-reference rows (``target,x,y,z``, mm) or a mapping name → (3,).
    Unknown names are an error; distances off by more than ``tol`` mm are an error naming the
    likely unit of the file (read as ``units``), or asking whether robot.yaml is the right one.
    """
    names, xyz, lines, tcol = _points(points)
    known = list(robot.base_references)
    for name, line in zip(names, lines, strict=True):
        if name not in robot.base_references:
            raise PrrucalError(unknown_name("base reference", name, known), path, line, tcol)
    if len(names) < 2:
        return
    ref = np.array([robot.base_references[n] for n in names], dtype=float)
    i, j = np.triu_indices(len(names), k=1)
    measured = np.linalg.norm(xyz[i] - xyz[j], axis=1)
    nominal = np.linalg.norm(ref[i] - ref[j], axis=1)
    dev = measured - nominal
    if np.abs(dev).max() <= tol:
        return
    line = lines[0]
    ok = nominal > 1e-9
    ratios = measured[ok] / nominal[ok]
    if ratios.size and np.all(ratios > 0):
        ratio = float(np.median(ratios))
        spread = float(np.abs(ratios / ratio - 1).max())
        unit = _unit_hint(ratio, spread, units)
        if unit is not None:
            raise PrrucalError(_unit_message("base references", ratio, unit, units), path, line)
    k = int(np.argmax(np.abs(dev)))
    raise PrrucalError(f"base references {names[i[k]]}–{names[j[k]]} are {measured[k]:.3f} mm "
                       f"apart, robot.yaml says {nominal[k]:.3f} mm (tolerance {tol:g} mm): "
                       f"wrong robot file, or mislabelled base references?", path, line)


def _unit_message(what: str, ratio: float, unit: str, units: str) -> str:
    how = (f"{ratio:.4g} times farther apart" if ratio > 1
           else f"{1 / ratio:.4g} times closer together")
    return (f"{what} are {how} than in robot.yaml: the tracker file looks like it is in "
            f"{unit}, not {units} (use --units {unit})")


def target_unit(grid: np.ndarray, robot: Robot, units: str = "mm") -> tuple[float, str] | None:
    """(ratio, likely unit) when the distances between targets of one pose (``grid``
    (N, K, 3) in ``robot.target_names`` order, NaN where missing) against robot.yaml's are
    explained by a unit conversion; else None."""
    names = robot.target_names
    if len(names) < 2 or not grid.size:
        return None
    i, j = np.triu_indices(len(names), k=1)
    nominal = np.linalg.norm(robot.target_array[i] - robot.target_array[j], axis=1)
    ratios = np.linalg.norm(grid[:, i] - grid[:, j], axis=2) / np.where(nominal > 0,
                                                                           nominal, np.nan)
    ratios = ratios[np.isfinite(ratios) & (ratios > 0)]
    if not ratios.size:
        return None
    ratio = float(np.median(ratios))
    unit = _unit_hint(ratio, float(np.median(np.abs(ratios / ratio - 1))), units)
    return None if unit is None else (ratio, unit)


def check_target_units(poses: pd.DataFrame, robot: Robot, path: str | Path | None = None,
                       units: str = "mm") -> None:
    """Error if distances between targets of the same pose reveal a wrong length unit.

    Works without base references; only a ratio explained by a unit conversion is an error.
    """
    names = robot.target_names
    if len(names) < 2 or poses.empty:
        return
    import pandas as pd  # here: only import's tracker tables come here

    codes, _ = pd.factorize(poses["pose_id"])
    slot = np.array([names.index(t) for t in poses["target"].tolist()])
    grid = np.full((codes.max() + 1, len(names), 3), np.nan)
    grid[codes, slot] = poses[["x", "y", "z"]].to_numpy(dtype=float)
    found = target_unit(grid, robot, units)
    if found is not None:
        raise PrrucalError(_unit_message("targets of the same pose", *found, units), path,
                           row_lines(poses)[0])
