"""Laser-tracker logs → the measurement table (DESIGN §6, §8).

Two input formats are read: the generic ``pose_id,target,x,y,z`` CSV and the SpatialAnalyzer
point export (``//`` comment lines, then ``Collection,Group,Point,X,Y,Z``, maybe more columns,
which are ignored). SA mapping: Group = pose_id and Point = target; group ``base`` (any case)
holds the base references. ``pattern`` overrides the mapping for the other groups: a regex
with named groups ``pose`` and ``target`` that must match ``Group.Point`` in full.
"""

from __future__ import annotations

import difflib
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from .errors import PrrucalError
from .io import read_text
from .registration import off_fit_notes, register_base
from .robot import Robot
from .tables import (
    BASE,
    MEASUREMENT_COLUMNS,
    LineNumbers,
    check_unique,
    column_number,
    detect_separator,
    first_content_line,
    read_setpoints,
    read_table,
    row_lines,
)

UNITS = {"mm": 1.0, "m": 1000.0, "in": 25.4}
"""Millimetres per unit of the tracker file."""
TRACKER_COLUMNS = ["pose_id", "target", "x", "y", "z"]
SA_COLUMNS = ["Group", "Point", "X", "Y", "Z"]
"""Required SpatialAnalyzer columns (``Collection`` and any others are ignored)."""
FORMATS = ("auto", "generic", "sa")


def unit_scale(units: str) -> float:
    """Millimetres per ``units`` (mm, m or in); error for anything else."""
    key = str(units).strip().casefold()
    if key not in UNITS:
        raise PrrucalError(f"unknown length unit '{units}' (use mm, m or in)")
    return UNITS[key]


def detect_format(text: str) -> str:
    """``sa`` if the text starts with ``//`` lines or has a ``Collection`` column or both
    ``Group`` and ``Point`` columns, else ``generic``."""
    lines = text.split("\n")
    start = first_content_line(lines, None)
    if start == len(lines):
        return "generic"
    head = lines[start]
    if head.lstrip().startswith("//"):
        return "sa"
    names = [h.strip().strip('"').casefold() for h in head.split(detect_separator(head))]
    return "sa" if "collection" in names or {"group", "point"} <= set(names) else "generic"


def _compile(pattern: str) -> re.Pattern[str]:
    """The ``pattern`` regex, checked for the named groups ``pose`` and ``target``."""
    try:
        rx = re.compile(pattern)
    except (re.error, TypeError) as exc:
        raise PrrucalError(f"invalid pattern {pattern!r}: {exc}") from None
    if not {"pose", "target"} <= set(rx.groupindex):
        raise PrrucalError(f"pattern {pattern!r} needs named groups (?P<pose>...) and "
                           f"(?P<target>...)")
    return rx


def _map_sa(df: pd.DataFrame, path: str, pattern: str | None) -> pd.DataFrame:
    """SA rows → pose_id, target, x, y, z (still in file units)."""
    rx = _compile(pattern) if pattern is not None else None
    lines = row_lines(df)
    gcol, pcol = column_number(df, "Group"), column_number(df, "Point")
    poses, targets = [], []
    pairs = zip(lines, df["Group"].tolist(), df["Point"].tolist(), strict=True)
    for line, group, point in pairs:
        if not group:
            raise PrrucalError("empty Group", path, line, gcol)
        if not point:
            raise PrrucalError("empty Point", path, line, pcol)
        if group.casefold() == BASE:
            pose, target = BASE, point
        elif rx is None:
            pose, target = group, point
        else:
            m = rx.fullmatch(f"{group}.{point}")
            if m is None or not m["pose"] or not m["target"]:
                raise PrrucalError(f"'{group}.{point}' does not match the pattern "
                                   f"{pattern!r}", path, line, gcol)
            pose, target = m["pose"].strip(), m["target"].strip()
        poses.append(BASE if pose.casefold() == BASE else pose)
        targets.append(target)
    out = pd.DataFrame({"pose_id": poses, "target": targets, "x": df["X"].to_numpy(),
                        "y": df["Y"].to_numpy(), "z": df["Z"].to_numpy()})
    out.attrs.update(path=path, lines=LineNumbers(lines), header_line=df.attrs.get("header_line"),
                     columns={"pose_id": gcol, "target": pcol, "x": column_number(df, "X"),
                              "y": column_number(df, "Y"), "z": column_number(df, "Z")})
    return out


def read_tracker(path: str | Path, fmt: str = "auto", units: str = "mm",
                 pattern: str | None = None) -> pd.DataFrame:
    """A tracker log as ``pose_id,target,x,y,z`` in mm, tracker frame.

    ``fmt`` is ``generic``, ``sa`` or ``auto``; ``units`` the file's length unit (mm, m, in).
    Generic files keep their extra columns (as text); SA extra columns are dropped.
    Duplicate (pose_id, target) rows are an error naming both lines.
    """
    scale = unit_scale(units)
    if fmt not in FORMATS:
        raise PrrucalError(f"unknown tracker format '{fmt}' (use auto, generic or sa)")
    path = str(path)
    text = read_text(path)
    kind = detect_format(text) if fmt == "auto" else fmt
    if kind == "sa":
        raw = read_table(path, SA_COLUMNS, SA_COLUMNS[2:], text=text, skip_prefix="//")
        df = _map_sa(raw, path, pattern)
    else:
        if pattern is not None:
            raise PrrucalError("a pose/target pattern applies to SpatialAnalyzer exports "
                               "only; this file is a generic pose_id,target,x,y,z table", path)
        df = read_table(path, TRACKER_COLUMNS, TRACKER_COLUMNS[2:], text=text)
    if scale != 1.0:
        for c in ("x", "y", "z"):
            df[c] = df[c].to_numpy() * scale
    check_unique(df, ["pose_id", "target"], path)
    return df


def _unknown(kind: str, name: str, known: Sequence[str]) -> str:
    """Message for a name missing from robot.yaml, with a close match if there is one."""
    close = difflib.get_close_matches(name, list(known), n=1, cutoff=0.6)
    hint = f" — did you mean '{close[0]}'?" if close else ""
    return f"unknown {kind} '{name}' (robot.yaml has {', '.join(known)}){hint}"


def _points(points: pd.DataFrame | Mapping[str, np.ndarray]
            ) -> tuple[list[str], np.ndarray, list[int | None], int | None]:
    """Names, (M, 3) coordinates, lines and the target column of base-reference points."""
    if isinstance(points, pd.DataFrame):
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
            raise PrrucalError(_unknown("base reference", name, known), path, line, tcol)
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


def check_target_units(poses: pd.DataFrame, robot: Robot, path: str | Path | None = None,
                       units: str = "mm") -> None:
    """Error if distances between targets of the same pose reveal a wrong length unit.

    Works without base references; only a ratio explained by a unit conversion is an error.
    """
    names = robot.target_names
    if len(names) < 2 or poses.empty:
        return
    codes, _ = pd.factorize(poses["pose_id"])
    slot = np.array([names.index(t) for t in poses["target"].tolist()])
    grid = np.full((codes.max() + 1, len(names), 3), np.nan)
    grid[codes, slot] = poses[["x", "y", "z"]].to_numpy(dtype=float)
    i, j = np.triu_indices(len(names), k=1)
    nominal = np.linalg.norm(robot.target_array[i] - robot.target_array[j], axis=1)
    ratios = np.linalg.norm(grid[:, i] - grid[:, j], axis=2) / np.where(nominal > 0,
                                                                           nominal, np.nan)
    ratios = ratios[np.isfinite(ratios) & (ratios > 0)]
    if not ratios.size:
        return
    ratio = float(np.median(ratios))
    unit = _unit_hint(ratio, float(np.median(np.abs(ratios / ratio - 1))), units)
    if unit is not None:
        raise PrrucalError(_unit_message("targets of the same pose", ratio, unit, units), path,
                           row_lines(poses)[0])


@dataclass
class ImportReport:
    """What ``build_measurements`` found, for the user (nothing here stops the import)."""

    n_poses: int
    """Poses with at least one measured target."""
    n_points: int
    """Measured target points (base references not counted)."""
    n_base_references: int
    poses_without_measurements: list[str] = field(default_factory=list)
    """Setpoint poses with no tracker rows, in setpoints order."""
    poses_missing_targets: dict[str, list[str]] = field(default_factory=dict)
    """Pose → robot targets not measured in it (poses with fewer than all targets)."""
    registration_residuals: dict[str, float] = field(default_factory=dict)
    """Base reference → rigid-fit residual (mm); empty if fewer than 3 base references."""
    rotation: np.ndarray | None = None
    """R of tracker ≈ R·{A} + t from the base references, if fitted."""
    translation: np.ndarray | None = None
    note: str = ""

    @property
    def registration_rms(self) -> float | None:
        r = np.array(list(self.registration_residuals.values()))
        return float(np.sqrt(np.mean(r**2))) if r.size else None

    def summary(self) -> list[str]:
        """Short human-readable lines."""
        out = [f"{self.n_points} target points in {self.n_poses} poses, "
               f"{self.n_base_references} base references"]
        if self.registration_residuals:
            worst = max(self.registration_residuals.values())
            out.append(f"base registration: rms {self.registration_rms:.4f} mm, "
                       f"max {worst:.4f} mm")
        if self.poses_without_measurements:
            out.append(f"{len(self.poses_without_measurements)} setpoint poses not measured: "
                       + _first_few(self.poses_without_measurements))
        if self.poses_missing_targets:
            out.append(f"{len(self.poses_missing_targets)} poses miss some targets: "
                       + _first_few(list(self.poses_missing_targets)))
        if self.note:
            out.append(self.note)
        return out


def _first_few(items: Sequence[str], n: int = 5) -> str:
    shown = ", ".join(items[:n])
    return shown + (f", … ({len(items) - n} more)" if len(items) > n else "")


def _check_targets(poses: pd.DataFrame, lines: np.ndarray, robot: Robot, path: str,
                   tcol: int | None) -> None:
    """Error at the first row whose target is not in robot.yaml."""
    for target, line in zip(poses["target"].tolist(), lines.tolist(), strict=True):
        if target not in robot.targets:
            raise PrrucalError(_unknown("target", str(target), robot.target_names), path,
                               line, tcol)


def _registration(base: pd.DataFrame, robot: Robot, tol: float) -> tuple[dict, Any, Any, str]:
    """Rigid fit of the measured base references, or a note why there is none."""
    names = [str(n) for n in base["target"].tolist()]
    xyz = base[["x", "y", "z"]].to_numpy(dtype=float)
    reg = register_base(robot, dict(zip(names, xyz, strict=True)))
    if reg is None:
        why = (f"{len(names)} base reference(s) measured (fewer than 3)" if len(names) < 3
               else "the measured base references are collinear")
        return {}, None, None, (f"{why}: the tracker-to-base transform will be identified "
                                "with the parameters")
    return reg.residuals, reg.R, reg.t, "; ".join(off_fit_notes(reg, tol))


def build_measurements(tracker: pd.DataFrame, setpoints: pd.DataFrame, robot: Robot,
                       tracker_path: str | Path, setpoints_path: str | Path, *,
                       units: str = "mm", tol: float = 0.5
                       ) -> tuple[pd.DataFrame, ImportReport]:
    """Join tracker rows with setpoints by pose_id → the measurement table (DESIGN §8).

    Base rows come first (empty d1..d3), then the pose rows, each in file order; generic
    tracker extra columns are carried through, and so is the setpoints' ``set`` column.
    Errors: duplicate (pose_id, target), unknown target or base reference, base
    distances off (see :func:`check_units`), tracker poses without setpoints, no measured
    pose at all.
    """
    tracker_path, setpoints_path = str(tracker_path), str(setpoints_path)
    check_unique(tracker, ["pose_id", "target"], tracker_path)
    lines = np.array(row_lines(tracker), dtype=int)
    is_base = tracker["pose_id"].to_numpy(dtype=object) == BASE
    base, poses = tracker[is_base], tracker[~is_base]
    base.attrs = {**tracker.attrs, "lines": LineNumbers(lines[is_base].tolist())}
    poses.attrs = {**tracker.attrs, "lines": LineNumbers(lines[~is_base].tolist())}
    check_units(base, robot, tracker_path, tol=tol, units=units)
    _check_targets(poses, lines[~is_base], robot, tracker_path,
                   column_number(tracker, "target"))
    check_target_units(poses, robot, tracker_path, units)
    if poses.empty:
        raise PrrucalError("no measured poses in the tracker file (only base references)",
                           tracker_path)
    sp_ids = setpoints["pose_id"].astype(str).tolist()
    index = pd.Index(sp_ids).get_indexer(poses["pose_id"].astype(str).tolist())
    if (index < 0).any():
        orphan = list(dict.fromkeys(poses["pose_id"].to_numpy(dtype=object)[index < 0]))
        raise PrrucalError(f"{len(orphan)} pose(s) have no setpoints in {setpoints_path}: "
                           f"{_first_few([str(p) for p in orphan])}", tracker_path,
                           int(lines[~is_base][index < 0][0]), column_number(tracker, "pose_id"))
    table = _assemble(base, poses, setpoints, index)
    return table, _report(base, poses, sp_ids, robot, tol)


def _assemble(base: pd.DataFrame, poses: pd.DataFrame, setpoints: pd.DataFrame,
              index: np.ndarray) -> pd.DataFrame:
    """Measurement rows: base first (NaN d1..d3), then poses with their setpoints."""
    d = setpoints[["d1", "d2", "d3"]].to_numpy(dtype=float)
    d_all = np.vstack([np.full((len(base), 3), np.nan), d[index]])
    both = pd.concat([base, poses], ignore_index=True)
    out = {"pose_id": both["pose_id"].astype(str).tolist(),
           "target": both["target"].astype(str).tolist(),
           "d1": d_all[:, 0], "d2": d_all[:, 1], "d3": d_all[:, 2],
           "x": both["x"].to_numpy(dtype=float), "y": both["y"].to_numpy(dtype=float),
           "z": both["z"].to_numpy(dtype=float)}
    for c in both.columns:
        if c not in MEASUREMENT_COLUMNS:
            out[str(c)] = both[c].tolist()
    if "set" in setpoints.columns and "set" not in out:
        # the calibration/validation split of 'prrucal plan' follows the poses
        out["set"] = [""] * len(base) + setpoints["set"].astype(str).to_numpy()[index].tolist()
    return pd.DataFrame(out)


def _report(base: pd.DataFrame, poses: pd.DataFrame, sp_ids: list[str], robot: Robot,
            tol: float) -> ImportReport:
    """Counts, gaps and the base registration of an import."""
    measured = poses.groupby("pose_id", sort=False)["target"].agg(set)
    missing = {str(p): [t for t in robot.target_names if t not in got]
               for p, got in measured.items() if len(got) < len(robot.targets)}
    unmeasured = [p for p in sp_ids if p not in measured.index]
    residuals, R, t, note = _registration(base, robot, tol)
    return ImportReport(n_poses=len(measured), n_points=len(poses),
                        n_base_references=len(base), poses_without_measurements=unmeasured,
                        poses_missing_targets=missing, registration_residuals=residuals,
                        rotation=R, translation=t, note=note)


def import_tracker(tracker_path: str | Path, setpoints_path: str | Path, robot: Robot, *,
                   fmt: str = "auto", units: str = "mm", pattern: str | None = None,
                   tol: float = 0.5) -> tuple[pd.DataFrame, ImportReport]:
    """Read a tracker log and a setpoints file and build the measurement table."""
    tracker = read_tracker(tracker_path, fmt=fmt, units=units, pattern=pattern)
    setpoints = read_setpoints(setpoints_path)
    return build_measurements(tracker, setpoints, robot, tracker_path, setpoints_path,
                              units=units, tol=tol)
