"""Laser-tracker logs → the measurement table (README: Tracker files).

Input files, recognised from their content (``fmt`` ``auto``) or forced (``sa``, ``generic``):

- **generic CSV** with a header row: ``pose_id,target,x,y,z``; or one name column (``target``,
  ``point``, ``name``, …, else the first column) with ``x,y,z``, as other tracker programs
  export. Extra columns are kept.
- **SpatialAnalyzer export with a header row**: ``Collection,Group,Point,X,Y,Z`` (``Target``
  or ``Name`` for ``Point``; ``Collection`` optional; other columns dropped).
- **SpatialAnalyzer export as SA writes it**, without a header row
(:mod:`prrucal.measurement.sa_export`).

Optional 1-sigma columns ``sx,sy,sz`` (or SA's ``Ux,Uy,Uz``) become ``sx,sy,sz`` in mm.

Names → pose and target: with pose_id/target columns as they are; with Group and Point
(Target), Group = pose and Point = target; a single name is split by ``pattern``, default
:data:`DEFAULT_PATTERN` (at the last ``_`` or ``.``: ``P012_T1`` → P012, T1). ``pattern`` is
a regex with named groups ``pose`` and ``target`` matched in full against the single name,
or against ``Group.Point``. A pose (group) ``base`` or ``base-<tag>`` (any case) holds base
references; see :func:`check_drift`.
"""

from __future__ import annotations

import re
from collections.abc import Collection, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from ..errors import PrrucalError
from ..io import read_text
from ..model.robot import BASE, Robot, base_set, unknown_name
from .registration import Drift, base_drift, off_fit_notes, register_sets, set_arrays
from .sa_export import (
    Comments,
    has_number,
    is_data_line,
    parse_columns,
    read_comments,
    read_rows,
)
from .tables import (
    MEASUREMENT_COLUMNS,
    SIGMA_COLUMNS,
    LineNumbers,
    check_unique,
    column_number,
    detect_separator,
    first_content_line,
    is_base,
    read_setpoints,
    read_table,
    row_lines,
)
from .units import UNITS, check_target_units, check_units, unit_scale

TRACKER_COLUMNS = ["pose_id", "target", "x", "y", "z"]
FORMATS = ("auto", "generic", "sa")
DEFAULT_PATTERN = r"(?P<pose>.+)[_.](?P<target>[^_.]+)"
"""Single point names: pose, then ``_`` or ``.``, then the target (split at the last one)."""
_DEFAULT = re.compile(DEFAULT_PATTERN)
NAME_HEADERS = ("target", "point", "name", "point name", "point_name", "pointname",
                "point id", "point_id", "id", "label")
"""Header names of the name column of a single-name table, in order of preference."""
SIGMA_HEADERS = (("sx", "sy", "sz"), ("ux", "uy", "uz"))
MAX_DRIFT = 0.05
"""Default tolerance (mm) of the drift check between base-reference sets."""


def _header(text: str) -> list[str] | None:
    """The header fields (stripped), or None if the file has no header row (its first line
    is data: it holds a number)."""
    lines = text.split("\n")
    start = first_content_line(lines, "//")
    if start == len(lines) or is_data_line(lines[start]) or has_number(lines[start]):
        return None
    head = lines[start]
    return [h.strip().strip('"').strip() for h in head.split(detect_separator(head))]


def detect_format(text: str) -> str:
    """``sa`` for a headerless export (or one with a space-separated header) or a header with
    ``Collection`` or ``Group``, else ``generic``."""
    names = _header(text)
    if names is None or _spaced_header(text.split("\n")) is not None:
        return "sa" if text.strip("\n\r\t /") else "generic"
    return "sa" if {"collection", "group"} & {n.casefold() for n in names} else "generic"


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


def _split_name(name: str, rx: re.Pattern[str]) -> tuple[str, str] | None:
    m = rx.fullmatch(name)
    if m is None or not (m["pose"] or "").strip() or not (m["target"] or "").strip():
        return None
    return m["pose"].strip(), m["target"].strip()


def _base_name(name: str) -> tuple[str, str] | None:
    """A base-reference name split by the default rule (``base_A1``) whatever the pattern."""
    pair = _split_name(name, _DEFAULT)
    return pair if pair is not None and base_set(pair[0]) is not None else None


def _no_match(name: str, pattern: str | None) -> str:
    if pattern is None:
        return (f"point name '{name}' has no pose part: name the points POSE_TARGET (e.g. "
                f"P012_T1, base_A1) or give --pattern with groups 'pose' and 'target'")
    return f"'{name}' does not match the pattern {pattern!r}"


def map_names(names: Sequence[tuple[str, ...]], lines: Sequence[int], path: str,
              pattern: str | None, columns: Sequence[int | None]) -> tuple[list[str], list[str]]:
    """Pose ids and targets from the name fields of each row (see the module docstring);
    ``columns`` are the file columns of the name fields, for errors."""
    single = _compile(pattern or DEFAULT_PATTERN)
    grouped = _compile(pattern) if pattern is not None else None
    labels = ("Collection", "Group", "Point")[-len(columns):] if len(columns) > 1 else (
        "point name",)
    poses, targets = [], []
    for fields, line in zip(names, lines, strict=True):
        if not all(fields):
            j = fields.index("")
            raise PrrucalError(f"empty {labels[j]}", path, line, columns[j])
        if len(fields) == 1:
            shown = fields[0]
            pair = _split_name(shown, single) or _base_name(shown)
        elif base_set(fields[-2]) is not None or grouped is None:
            shown, pair = "", (fields[-2], fields[-1])
        else:
            shown = f"{fields[-2]}.{fields[-1]}"
            pair = _split_name(shown, grouped)
        if pair is None:
            raise PrrucalError(_no_match(shown, pattern), path, line,
                               columns[-2] if len(columns) > 1 else columns[0])
        poses.append(base_set(pair[0]) or pair[0])
        targets.append(pair[1])
    return poses, targets


def _file_unit(notes: Comments, units: str | None, path: str) -> str:
    """The tracker file's unit: its axis comment's, else ``units``, else mm."""
    if units is not None:
        unit_scale(units)
    if notes.unit is None:
        return units or "mm"
    if notes.unit not in UNITS:
        raise PrrucalError(f"the file's coordinates are in {notes.unit}; prrucal reads mm, m "
                           "or in: export them in one of those", path, notes.unit_line)
    if units is not None and UNITS[notes.unit] != unit_scale(units):
        raise PrrucalError(f"the file says its coordinates are in {notes.unit}, but --units "
                           f"is {units}: leave --units out or correct it", path,
                           notes.unit_line)
    return notes.unit


def _sigma_headers(header: Sequence[str]) -> list[str]:
    """The header's spelling of sx,sy,sz (or Ux,Uy,Uz) if all three are present."""
    folded = [h.casefold() for h in header]
    for words in SIGMA_HEADERS:
        if all(w in folded for w in words):
            return [header[folded.index(w)] for w in words]
    return []


def _checked_sigmas(df: pd.DataFrame, sig: Sequence[str], path: str) -> pd.DataFrame:
    """``df``, after checking that its uncertainty columns ``sig`` are > 0 where given
    (identify weights by them; a zero one would have infinite weight)."""
    for c in sig:
        bad = np.flatnonzero(df[c].to_numpy(dtype=float) <= 0)
        if bad.size:
            value = df[c].iloc[bad[0]]
            raise PrrucalError(f"{'negative' if value < 0 else 'zero'} uncertainty {value:g} "
                               f"in column '{c}' (a 1-sigma must be > 0; leave the cell empty "
                               "where unknown)", path, row_lines(df)[bad[0]],
                               column_number(df, c))
    return df


def _tracker_frame(poses: list[str], targets: list[str], xyz: np.ndarray,
                   sigmas: np.ndarray | None, lines: Sequence[int], path: str,
                   columns: dict[str, int | None], header_line: int | None = None,
                   extra: pd.DataFrame | None = None) -> pd.DataFrame:
    """The ``pose_id,target,x,y,z[,sx,sy,sz][,extra…]`` frame with its location attrs."""
    data: dict[str, Any] = {"pose_id": poses, "target": targets, "x": xyz[:, 0],
                            "y": xyz[:, 1], "z": xyz[:, 2]}
    if sigmas is not None:
        data.update(zip(SIGMA_COLUMNS, sigmas.T, strict=True))
    for c in [] if extra is None else extra.columns:
        if c not in data:
            data[str(c)] = extra[c].tolist()
    out = pd.DataFrame(data)
    out.attrs.update(path=path, lines=LineNumbers(lines), header_line=header_line,
                     columns={k: v for k, v in columns.items() if v is not None})
    return out


def _spaced_header(lines: list[str]) -> int | None:
    """The index of a header row separated by spaces (``Group Target X Y Z …``), if any."""
    start = first_content_line(lines, "//")
    if start == len(lines) or any(c in lines[start] for c in ",;\t"):
        return None
    return start if parse_columns(lines[start]) is not None else None


def _read_headerless(lines: list[str], path: str, pattern: str | None,
                     columns: str | None, notes: Comments,
                     known: Collection[str]) -> pd.DataFrame:
    """A SpatialAnalyzer export without a header row (see :mod:`prrucal.measurement.sa_export`)."""
    listed = (parse_columns(columns, path=path, strict=True) if columns is not None
              else notes.columns)
    rows = read_rows(lines, path, listed, known)
    k = rows.name_count
    poses, targets = map_names(rows.names, rows.lines, path, pattern, range(1, k + 1))
    cols = {"pose_id": max(k - 1, 1), "target": k, "x": k + 1, "y": k + 2, "z": k + 3}
    return _tracker_frame(poses, targets, rows.xyz, rows.sigmas, rows.lines, path, cols)


def _read_headed(path: str, text: str, header: list[str], pattern: str | None) -> pd.DataFrame:
    """A tracker table with a header row: generic, single-name or SA (Group, Point)."""
    sig = _sigma_headers(header)
    empty_sigma = (lambda row, col: col in sig) if sig else None
    names = {h.casefold() for h in header}
    if {"pose_id", "target"} <= names:
        if pattern is not None:
            raise PrrucalError("a pose/target pattern applies to SpatialAnalyzer exports and "
                               "single-name tables only; this file has pose_id and target "
                               "columns", path)
        df = _checked_sigmas(read_table(path, TRACKER_COLUMNS, TRACKER_COLUMNS[2:], text=text,
                                        skip_prefix="//", optional_numeric=sig,
                                        allow_empty=empty_sigma), sig, path)
        return df.rename(columns=dict(zip(sig, SIGMA_COLUMNS, strict=True))) if sig else df
    grouped = bool({"collection", "group"} & names)
    if grouped:
        point = next((h for h in ("Point", "Target", "Name") if h.casefold() in names),
                     "Point")
        required = ["Group", point, "X", "Y", "Z"]
    else:
        name = next((h for h in NAME_HEADERS if h in names), (header or [""])[0].casefold())
        if name in ("x", "y", "z", ""):
            name = "target"
        required = [name, "x", "y", "z"]
    raw = _checked_sigmas(read_table(path, required, required[-3:], text=text,
                                     skip_prefix="//", optional_numeric=sig,
                                     allow_empty=empty_sigma), sig, path)
    lines = row_lines(raw)
    fields = (list(zip(raw["Group"], raw[point], strict=True)) if grouped
              else [(n,) for n in raw[name]])
    name_columns = [column_number(raw, c) for c in required[:-3]]
    poses, targets = map_names(fields, lines, path, pattern, name_columns)
    xyz = raw[required[-3:]].to_numpy(dtype=float)
    sigmas = raw[sig].to_numpy(dtype=float) if sig else None
    cols = {"pose_id": column_number(raw, required[0]),
            "target": column_number(raw, required[1 if grouped else 0])}
    cols.update({c.lower(): column_number(raw, c) for c in required[-3:]})
    extra = None if grouped else raw.drop(columns=required + sig)
    return _tracker_frame(poses, targets, xyz, sigmas, lines, path, cols,
                          raw.attrs.get("header_line"), extra)


def read_tracker(path: str | Path, fmt: str = "auto", units: str | None = None,
                 pattern: str | None = None, columns: str | None = None,
                 known: Collection[str] = ()) -> pd.DataFrame:
    """A tracker log as ``pose_id,target,x,y,z`` (+ ``sx,sy,sz``) in mm, tracker frame.

    ``fmt`` is ``generic`` (needs a header row), ``sa`` or ``auto`` (the layout is recognised
    from the content either way); ``units`` the file's length unit (mm, m, in; default the
    unit its axis comment names, else mm; a conflict is an error). ``columns`` names the
    fields of a headerless export like a column-list comment does (so does a header row
    separated by spaces); ``known`` target names help recognise its name fields
    (see :mod:`prrucal.measurement.sa_export`). Generic files keep their extra columns (as
    text). Duplicate
    (pose_id, target) rows are an error naming both lines. ``attrs['units']`` is the unit
    used.
    """
    if fmt not in FORMATS:
        raise PrrucalError(f"unknown tracker format '{fmt}' (use auto, generic or sa)")
    path = str(path)
    text = read_text(path)
    lines = text.split("\n")
    notes = read_comments(lines, path)
    unit = _file_unit(notes, units, path)
    header, spaced = _header(text), _spaced_header(lines)
    if spaced is not None:  # a "Group Target X Y Z" header row: read as a column list
        columns = columns or lines[spaced]
        lines, header = [*lines[:spaced], "", *lines[spaced + 1:]], None
    if header is None and text.strip():
        if fmt == "generic" and spaced is None:
            raise PrrucalError("no header row: this looks like a SpatialAnalyzer export (use "
                               "--format sa or auto)", path, first_content_line(lines, "//") + 1)
        df = _read_headerless(lines, path, pattern, columns, notes, known)
    else:
        if columns is not None:
            raise PrrucalError("--columns applies to exports without a header row; this file "
                               "has one", path)
        df = _read_headed(path, text, header or [], pattern)
    scale = unit_scale(unit)
    for c in ("x", "y", "z", *SIGMA_COLUMNS):
        if c in df.columns and scale != 1.0:
            df[c] = df[c].to_numpy(dtype=float) * scale
    check_unique(df, ["pose_id", "target"], path)
    df.attrs["units"] = unit
    return df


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
    base_sets: list[str] = field(default_factory=list)
    """The base-reference sets measured (``base``, ``base-<tag>``…)."""
    drift: Drift | None = None
    """The largest displacement between two sets after fitting each (two or more sets)."""
    max_drift: float = MAX_DRIFT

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
        if self.drift is not None:
            d = self.drift
            out.append(f"{len(self.base_sets)} base-reference sets "
                       f"({_first_few(self.base_sets)}): largest displacement "
                       f"{d.displacement:.4f} mm ({d.first} vs {d.second}, at {d.where}; "
                       f"limit {self.max_drift:g} mm)")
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
            raise PrrucalError(unknown_name("target", str(target), robot.target_names), path,
                               line, tcol)


def _sets(base: pd.DataFrame) -> dict[str, dict[str, np.ndarray]]:
    """Base rows → set → name → (3,), ``base`` first then the others in file order."""
    sets: dict[str, dict[str, np.ndarray]] = {}
    for pid, name, xyz in zip(base["pose_id"].tolist(), base["target"].tolist(),
                              base[["x", "y", "z"]].to_numpy(dtype=float), strict=True):
        sets.setdefault(str(pid), {})[str(name)] = xyz
    return dict(sorted(sets.items(), key=lambda kv: kv[0] != BASE))


def _registration(sets: dict[str, dict[str, np.ndarray]], robot: Robot, tol: float
                  ) -> tuple[dict, Any, Any, str]:
    """Rigid fit of all measured base references, or a note why there is none."""
    reg = register_sets(robot, sets)
    if reg is None:
        n = len({name for points in sets.values() for name in points})
        why = (f"{n} base reference(s) measured (fewer than 3)" if n < 3
               else "the measured base references are collinear")
        return {}, None, None, (f"{why}: the tracker-to-base transform will be identified "
                                "with the parameters")
    return reg.residuals, reg.R, reg.t, "; ".join(off_fit_notes(reg, tol))


def _suspect_sets(base: pd.DataFrame, robot: Robot, tol: float) -> list[str]:
    """The base-reference sets (file order) that :func:`check_units` may refuse: an unknown
    name, or two references whose distance is off robot.yaml's by more than ``tol`` mm
    (all sets at once: one call per set would be quadratic in their number)."""
    grouped = _sets(base)
    sets = {s: grouped[s] for s in dict.fromkeys(map(str, base["pose_id"]))}
    unknown = {s for s, points in sets.items() if set(points) - set(robot.base_references)}
    P, A = set_arrays(robot, sets), robot.base_reference_array
    i, j = np.triu_indices(len(A), k=1)
    dev = np.abs(np.linalg.norm(P[:, i] - P[:, j], axis=2) - np.linalg.norm(A[i] - A[j], axis=1))
    off = np.nan_to_num(dev, nan=0.0).max(axis=1, initial=0.0) > tol
    return [s for k, s in enumerate(sets) if s in unknown or off[k]]


def check_drift(base: pd.DataFrame, robot: Robot, path: str,
                max_drift: float = MAX_DRIFT) -> Drift | None:
    """Compare the base-reference sets of a tracker table (README).


    Each set (``base``, ``base-<tag>``) is fitted to robot.yaml on its own
    (:func:`prrucal.measurement.registration.base_drift`); beyond ``max_drift`` mm between two
    of them it is an error naming both and the displacement (the tracker moved or drifted).
    """
    drift = base_drift(robot, _sets(base))
    if drift is not None and drift.displacement > max_drift:
        first = base["pose_id"].tolist().index(drift.second)
        raise PrrucalError(f"base-reference sets '{drift.first}' and '{drift.second}' are "
                           f"{drift.displacement:.3f} mm apart after fitting each to "
                           f"robot.yaml, at {drift.where} (more than --max-drift "
                           f"{max_drift:g} mm, judged at the base references and the "
                           "targets over the workspace): the tracker "
                           "moved or drifted between them", path, row_lines(base)[first],
                           column_number(base, "pose_id"))
    return drift


def build_measurements(tracker: pd.DataFrame, setpoints: pd.DataFrame, robot: Robot,
                       tracker_path: str | Path, setpoints_path: str | Path, *,
                       units: str = "mm", tol: float = 0.5, max_drift: float = MAX_DRIFT
                       ) -> tuple[pd.DataFrame, ImportReport]:
    """Join tracker rows with setpoints by pose_id → the measurement table (README: File formats).

    Base rows (every set: ``base`` first, references in robot.yaml order) come first (empty
    d1..d3), then the pose rows in setpoints order, targets in robot.yaml order, whatever
    the tracker file's order; generic tracker extra columns and ``sx,sy,sz`` are carried
    through, and so is the setpoints' ``set`` column. Errors: duplicate (pose_id, target),
    unknown target or base reference, base distances off (see :func:`check_units`, per
    set), base-reference sets further apart than ``max_drift`` (see :func:`check_drift`),
    tracker poses without setpoints, no measured pose at all.
    """
    tracker_path, setpoints_path = str(tracker_path), str(setpoints_path)
    if not max_drift >= 0:
        raise PrrucalError(f"--max-drift must be a length ≥ 0 mm, not {max_drift:g}")
    check_unique(tracker, ["pose_id", "target"], tracker_path)
    lines = np.array(row_lines(tracker), dtype=int)
    base_mask = is_base(tracker["pose_id"].tolist())
    base, poses = tracker[base_mask], tracker[~base_mask]
    base.attrs = {**tracker.attrs, "lines": LineNumbers(lines[base_mask].tolist())}
    poses.attrs = {**tracker.attrs, "lines": LineNumbers(lines[~base_mask].tolist())}
    for set_name in _suspect_sets(base, robot, tol):  # only these can fail check_units
        in_set = (base["pose_id"] == set_name).to_numpy()
        one = base[in_set]
        one.attrs = {**base.attrs, "lines": LineNumbers(lines[base_mask][in_set].tolist())}
        check_units(one, robot, tracker_path, tol=tol, units=units)
    drift = check_drift(base, robot, tracker_path, max_drift)
    _check_targets(poses, lines[~base_mask], robot, tracker_path,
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
                           int(lines[~base_mask][index < 0][0]),
                           column_number(tracker, "pose_id"))
    table = _assemble(*_in_order(base, poses, index, robot), setpoints)
    report = _report(base, poses, sp_ids, robot, tol)
    report.drift, report.max_drift = drift, max_drift
    return table, report


def _in_order(base: pd.DataFrame, poses: pd.DataFrame, index: np.ndarray, robot: Robot
              ) -> tuple[pd.DataFrame, pd.DataFrame, np.ndarray]:
    """Base rows by set (``base`` first, then as met) and robot.yaml order; pose rows in
    setpoints order (``index``), targets in robot.yaml order: the export's order is lost."""
    set_rank = {s: k for k, s in enumerate(_sets(base))}
    ref_rank = {n: k for k, n in enumerate(robot.base_references)}
    b = np.lexsort((base["target"].map(ref_rank).to_numpy(),
                    base["pose_id"].map(set_rank).to_numpy()))
    target_rank = {n: k for k, n in enumerate(robot.target_names)}
    p = np.lexsort((poses["target"].map(target_rank).to_numpy(), index))
    return base.iloc[b], poses.iloc[p], index[p]


def _assemble(base: pd.DataFrame, poses: pd.DataFrame, index: np.ndarray,
              setpoints: pd.DataFrame) -> pd.DataFrame:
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
        if c in SIGMA_COLUMNS:
            out[c] = both[c].to_numpy(dtype=float)
        elif c not in MEASUREMENT_COLUMNS:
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
    sets = _sets(base)
    residuals, R, t, note = _registration(sets, robot, tol)
    return ImportReport(n_poses=len(measured), n_points=len(poses),
                        n_base_references=len(base), poses_without_measurements=unmeasured,
                        poses_missing_targets=missing, registration_residuals=residuals,
                        rotation=R, translation=t, note=note, base_sets=list(sets))


def import_tracker(tracker_path: str | Path, setpoints_path: str | Path, robot: Robot, *,
                   fmt: str = "auto", units: str | None = None, pattern: str | None = None,
                   columns: str | None = None, tol: float = 0.5,
                   max_drift: float = MAX_DRIFT) -> tuple[pd.DataFrame, ImportReport]:
    """Read a tracker log and a setpoints file and build the measurement table."""
    tracker = read_tracker(tracker_path, fmt=fmt, units=units, pattern=pattern,
                           columns=columns,
                           known={*robot.target_names, *robot.base_references})
    setpoints = read_setpoints(setpoints_path)
    return build_measurements(tracker, setpoints, robot, tracker_path, setpoints_path,
                              units=tracker.attrs["units"], tol=tol, max_drift=max_drift)
