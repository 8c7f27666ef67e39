"""Laser-tracker logs → the measurement table (README: Tracker files).

How a file is read is :mod:`prrucal.measurement.layout`'s (generic, SpatialAnalyzer, Leica;
every possible reading of its lines); its encoding :mod:`prrucal.measurement.encoding`'s.
``import`` tries each reading against what is known, in this order, and keeps the one that
passes: the pose ids of the setpoints and robot.yaml's target and base-reference names
(:func:`build_measurements`), the base references' distances (:func:`check_units`), every
pose's rigid target layout (:func:`prrucal.measurement.shape.check_shapes`). Names that
give no poses or targets, or ``assign='position'``, place the points by position
(:mod:`prrucal.measurement.assign`). One reading passing is imported; none or several is an
error naming the readings and the options that pick one: no reading that fails the geometry
is ever written.
"""

from __future__ import annotations

from collections.abc import Collection, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from ..errors import PrrucalError
from ..model.robot import BASE, Robot, unknown_name
from .assign import POSITION_TOL, assign_by_position
from .drift import MAX_DRIFT, DriftCheck, check_sets
from .duplicates import DUPLICATES, combine_duplicates
from .encoding import read_any_text
from .geometry import (
    check_handedness,
    check_nominal,
    check_setpoints,
    check_sigmas,
    nominal_targets,
)
from .layout import (  # noqa: F401  (re-exported: the reading side's public names)
    DEFAULT_PATTERN,
    FORMATS,
    TRACKER_COLUMNS,
    Reading,
    detect_format,
    map_names,
    readings,
)
from .noise import beam_origin
from .registration import off_fit_notes, register_sets, set_arrays
from .shape import FLAG, check_shapes
from .static import MIN_SHOTS, group_shots
from .tables import (
    MEASUREMENT_COLUMNS,
    SIGMA_COLUMNS,
    LineNumbers,
    check_unique,
    column_number,
    is_base,
    read_setpoints,
    row_lines,
)
from .units import check_target_units, check_units

ASSIGN = ("names", "position")
STATIC_GROUPS, STATIC_SPREAD = 20, 0.5
"""A static run: at most this many fixed points, each shot MIN_SHOTS times or more within
this RMS spread (mm)."""


def read_tracker(path: str | Path, fmt: str = "auto", units: str | None = None,
                 pattern: str | None = None, columns: str | None = None,
                 known: Collection[str] = (), names: str | None = None) -> pd.DataFrame:
    """A tracker log as ``pose_id,target,x,y,z`` (+ ``sx,sy,sz``, carried columns) in mm,
    tracker frame, by its usual reading (:func:`prrucal.measurement.layout.readings`).

    ``fmt`` is ``generic`` (needs a header row), ``sa`` or ``auto``; ``units`` the file's
    length unit (mm, m, in; default the unit its axis comment or bracketed header names,
    else mm; a conflict is an error). ``columns`` names the fields of a headerless export
    like a column-list comment does; ``known`` target names help recognise its name fields;
    ``names`` picks the pose and target fields (``collection,group``). Duplicate (pose_id,
    target) rows are an error naming both lines. ``attrs``: ``units``, ``encoding``.
    """
    path = str(path)
    text, encoding = read_any_text(path)
    found, unit = readings(path, text, fmt, units, pattern, columns, known, names)
    df = found[0].frame()
    check_unique(df, ["pose_id", "target"], path)
    df.attrs.update(units=unit, encoding=encoding)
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
    drift: DriftCheck | None = None
    """The largest displacement between two sets after fitting each, and its limit (two or
    more sets)."""
    flagged: list[str] = field(default_factory=list)
    """``pose target`` of the points flagged off-shape (kept for identify's outlier test)."""
    notes: list[str] = field(default_factory=list)
    """How the file was read: encoding, reading, assignment, duplicates, beam origin."""

    @property
    def registration_rms(self) -> float | None:
        r = np.array(list(self.registration_residuals.values()))
        return float(np.sqrt(np.mean(r**2))) if r.size else None

    def table_notes(self) -> dict[str, Any]:
        """The measurement table's notes: ``drift`` with two or more base-reference sets."""
        return {} if self.drift is None else {"drift": self.drift.note()}

    def summary(self) -> list[str]:
        """Short human-readable lines."""
        out = [f"{self.n_points} target points in {self.n_poses} poses, "
               f"{self.n_base_references} base references"]
        if self.registration_residuals:
            worst = max(self.registration_residuals.values())
            out.append(f"base registration: rms {self.registration_rms:.4f} mm, "
                       f"max {worst:.4f} mm")
        if self.drift is not None:
            d = self.drift.drift
            out.append(f"{len(self.base_sets)} base-reference sets "
                       f"({_first_few(self.base_sets)}): largest displacement "
                       f"{d.displacement:.4f} mm ({d.first} vs {d.second}, at {d.where}; "
                       f"limit {self.drift.limit:.3f} mm: {self.drift.test}, at most "
                       f"--max-drift {self.drift.max_drift:g} mm)")
        if self.flagged:
            out.append(f"{len(self.flagged)} target point(s) off their pose's rigid shape, "
                       f"kept and flagged {FLAG} (identify's outlier test decides): "
                       + _first_few(self.flagged, 10))
        if self.poses_without_measurements:
            out.append(f"{len(self.poses_without_measurements)} setpoint poses not measured: "
                       + _first_few(self.poses_without_measurements))
        if self.poses_missing_targets:
            out.append(f"{len(self.poses_missing_targets)} poses miss some targets: "
                       + _first_few(list(self.poses_missing_targets)))
        if self.note:
            out.append(self.note)
        return out + self.notes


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


def _sigma_sets(base: pd.DataFrame) -> dict[str, dict[str, np.ndarray]]:
    """Base rows' sx,sy,sz as set → name → (3,) (empty without those columns)."""
    if not set(SIGMA_COLUMNS) <= set(base.columns):
        return {}
    sig = base[list(SIGMA_COLUMNS)].to_numpy(dtype=float)
    out: dict[str, dict[str, np.ndarray]] = {}
    for pid, name, s in zip(base["pose_id"].tolist(), base["target"].tolist(), sig,
                            strict=True):
        out.setdefault(str(pid), {})[str(name)] = s
    return out


def check_drift(base: pd.DataFrame, robot: Robot, path: str,
                max_drift: float = MAX_DRIFT) -> DriftCheck | None:
    """Compare the base-reference sets of a tracker table (docs: Tracker files).

    Each set (``base``, ``base-<tag>``) is fitted to robot.yaml on its own; a displacement
    beyond what their noise explains at 99.9 %, or beyond ``max_drift`` mm, is an error
    naming both sets, the displacement and the limit (:mod:`prrucal.measurement.drift`).
    """
    check = check_sets(robot, _sets(base), _sigma_sets(base), max_drift)
    if check is not None and not check.passed:
        d = check.drift
        first = base["pose_id"].tolist().index(d.second)
        bound = (f"--max-drift {max_drift:g} mm" if check.limit == max_drift
                 else f"the {check.limit:.3f} mm their noise explains: {check.test}")
        raise PrrucalError(f"base-reference sets '{d.first}' and '{d.second}' are "
                           f"{d.displacement:.3f} mm apart after fitting each to "
                           f"robot.yaml, at {d.where} (more than {bound}; judged at the base "
                           "references and the targets over the workspace): the tracker "
                           "moved or drifted between them", path, row_lines(base)[first],
                           column_number(base, "pose_id"))
    return check


def build_measurements(tracker: pd.DataFrame, setpoints: pd.DataFrame, robot: Robot,
                       tracker_path: str | Path, setpoints_path: str | Path, *,
                       units: str = "mm", tol: float = 0.5, max_drift: float = MAX_DRIFT,
                       position_tol: float = POSITION_TOL) -> tuple[pd.DataFrame, ImportReport]:
    """Join tracker rows with setpoints by pose_id → the measurement table (README: File formats).

    Base rows (every set: ``base`` first, references in robot.yaml order) come first (empty
    d1..d3), then the pose rows in setpoints order, targets in robot.yaml order, whatever
    the tracker file's order; generic tracker extra columns and ``sx,sy,sz`` are carried
    through, and so is the setpoints' ``set`` column. Errors: duplicate (pose_id, target),
    unknown target or base reference, base distances off (see :func:`check_units`, per
    set), base-reference sets further apart than ``max_drift`` (see :func:`check_drift`),
    tracker poses without setpoints, no measured pose at all, a pose whose targets are not
    robot.yaml's rigid layout (:func:`prrucal.measurement.shape.check_shapes`, ``tol`` mm;
    off-shape targets are flagged), and the geometry checks of
    :mod:`prrucal.measurement.geometry` (``position_tol`` mm).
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
    check_setpoints(setpoints, index, robot, setpoints_path)
    check_sigmas(tracker, tracker_path)
    nominal = nominal_targets(robot, setpoints[["d1", "d2", "d3"]].to_numpy(dtype=float)[index],
                              poses["target"].astype(str).tolist())
    refs = [robot.base_references.get(str(n), np.full(3, np.nan)) for n in base["target"]]
    check_handedness(np.vstack([np.reshape(refs, (-1, 3)), nominal]),
                     np.vstack([base[["x", "y", "z"]].to_numpy(dtype=float),
                                poses[["x", "y", "z"]].to_numpy(dtype=float)]),
                     position_tol, tracker_path)
    report = _report(base, poses, sp_ids, robot, tol)
    flags = check_shapes(poses, robot, tracker_path, report.rotation, tol)
    check_nominal(poses, nominal, report.rotation, report.translation, position_tol,
                  tracker_path)
    if flags.any():
        poses = poses.assign(flag=np.where(flags, FLAG, ""))
        base = base.assign(flag="")
        report.flagged = [f"{p} {t}" for p, t in zip(poses["pose_id"][flags],
                                                     poses["target"][flags], strict=True)]
    table = _assemble(*_in_order(base, poses, index, robot), setpoints)
    report.drift = drift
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
    pose, measured = pd.factorize(poses["pose_id"].to_numpy(dtype=object), sort=False)
    target = pd.Index(robot.target_names).get_indexer(poses["target"].to_numpy(dtype=object))
    seen = np.zeros((len(measured), len(robot.targets)), bool)  # (pose, target) are unique
    seen[pose, target] = True
    missing = {str(measured[k]): [t for t, got in zip(robot.target_names, seen[k]) if not got]
               for k in np.flatnonzero(~seen.all(axis=1))}
    done = set(measured)
    unmeasured = [p for p in sp_ids if p not in done]
    sets = _sets(base)
    residuals, R, t, note = _registration(sets, robot, tol)
    return ImportReport(n_poses=len(measured), n_points=len(poses),
                        n_base_references=len(base), poses_without_measurements=unmeasured,
                        poses_missing_targets=missing, registration_residuals=residuals,
                        rotation=R, translation=t, note=note, base_sets=list(sets))


def import_tracker(tracker_path: str | Path, setpoints_path: str | Path, robot: Robot, *,
                   fmt: str = "auto", units: str | None = None, pattern: str | None = None,
                   columns: str | None = None, tol: float = 0.5,
                   max_drift: float = MAX_DRIFT, assign: str = "names",
                   duplicates: str = "refuse", names: str | None = None,
                   assign_tolerance: float = POSITION_TOL) -> tuple[pd.DataFrame, ImportReport]:
    """What ``prrucal import`` does: read a tracker export (generic CSV, SpatialAnalyzer, other
    vendors' layouts; the options are the command's) and the setpoints file it was measured
    with, and join them into the measurement table, keeping the one reading of the export
    that fits robot.yaml; the drift check between base-reference sets (``max_drift`` mm).

    Example: ``table, report = prrucal.import_tracker("export.txt", "setpoints.csv", robot)``.

    :returns: (table, report): the measurement table ``pose_id,target,d1,d2,d3,x,y,z,…``
        (tracker frame, mm) as a DataFrame, for :func:`write_measurements`, and an
        ``ImportReport`` (``.summary()``: the lines the command prints).
    """
    if assign not in ASSIGN:
        raise PrrucalError(f"--assign must be names or position, not '{assign}'")
    if duplicates not in DUPLICATES:
        raise PrrucalError(f"--duplicates must be {', '.join(DUPLICATES)}, not '{duplicates}'")
    path = str(tracker_path)
    text, encoding = read_any_text(path)
    found, unit = readings(path, text, fmt, units, pattern, columns,
                           {*robot.target_names, *robot.base_references}, names)
    setpoints = read_setpoints(setpoints_path)
    by_position = assign == "position" or all(r.poses is None for r in found)
    good, failed = [], []
    placed: dict[int, pd.DataFrame | PrrucalError] = {}  # readings share their points
    for r in found:
        try:
            good.append((r, *_attempt(r, by_position, setpoints, robot, path, setpoints_path,
                                      unit, tol, max_drift, duplicates, assign_tolerance,
                                      placed)))
        except PrrucalError as exc:
            failed.append((r, exc))
    try:
        table, report = _choose(good, failed, path)
    except PrrucalError as exc:  # a unit found wrong says more than the hint
        hint = None if "--units" in exc.message else _static_hint(found, path)
        raise hint or exc from None
    reading = next(r for r, *_ in good)
    report.notes += _notes(encoding, reading, len(found), by_position, robot, report)
    return table, report


def _static_hint(found: list[Reading], path: str) -> PrrucalError | None:
    """The error to give instead when the points are a few fixed targets shot many times:
    nearly all shots in at most STATIC_GROUPS groups of MIN_SHOTS or more, each far
    tighter (RMS spread) than STATIC_SPREAD mm and than 1 % of its distance to the next,
    and not frozen (no spread at all)."""
    xyz = found[0].points.xyz
    if not len(xyz):
        return None
    groups = group_shots(xyz)
    counts = np.bincount(groups)
    fixed = np.flatnonzero(counts >= MIN_SHOTS)
    if not fixed.size or fixed.size > STATIC_GROUPS or counts[fixed].sum() < 0.9 * len(xyz):
        return None
    means = np.array([xyz[groups == g].mean(axis=0) for g in fixed])
    spread = np.array([np.sqrt(((xyz[groups == g] - m) ** 2).sum(axis=1).mean())
                       for g, m in zip(fixed, means, strict=True)])
    apart = np.linalg.norm(means[:, None] - means[None], axis=2) + np.diag(np.full(len(means),
                                                                                  np.inf))
    if (spread > np.minimum(STATIC_SPREAD, 0.01 * apart.min(axis=1))).any() or not spread.all():
        return None
    return PrrucalError(f"this looks like a static run ({counts[fixed].sum()} shots of "
                        f"{fixed.size} fixed point(s)), not a calibration campaign: use "
                        f"`prrucal noise {path}`", path)


def _attempt(r: Reading, by_position: bool, setpoints: pd.DataFrame, robot: Robot,
             path: str, setpoints_path: str | Path, unit: str, tol: float,
             max_drift: float, duplicates: str, assign_tolerance: float,
             placed: dict[int, pd.DataFrame | PrrucalError],
             ) -> tuple[pd.DataFrame, ImportReport]:
    """The measurement table of one reading, or the error that rules it out; ``placed``
    keeps the assignment by position of each set of points (readings differing only in
    their names share one)."""
    if by_position:
        key = id(r.points)
        if key not in placed:
            try:
                placed[key] = assign_by_position(r.points, setpoints, robot, path,
                                                 assign_tolerance, tol)
            except PrrucalError as exc:
                placed[key] = exc
        if isinstance(placed[key], PrrucalError):
            raise placed[key]
        tracker = placed[key].copy()
        tracker.attrs = dict(placed[key].attrs)
    else:
        tracker = r.frame()
    tracker, combined = combine_duplicates(tracker, duplicates, robot, path)
    table, report = build_measurements(tracker, setpoints, robot, path, setpoints_path,
                                       units=unit, tol=tol, max_drift=max_drift,
                                       position_tol=assign_tolerance)
    if combined:
        report.notes.append(f"{combined} repeated shots combined (--duplicates "
                            f"{duplicates})")
    return table, report


def _same(a: pd.DataFrame, b: pd.DataFrame) -> bool:
    cols = ["pose_id", "target", "x", "y", "z"]
    return a[cols].equals(b[cols])


def _choose(good: list, failed: list, path: str) -> tuple[pd.DataFrame, ImportReport]:
    """The one reading that fits, or an error naming the readings and their options."""
    if good and all(_same(good[0][1], g[1]) for g in good[1:]):
        return good[0][1], good[0][2]
    if good:
        shown = "; ".join(f"{r.label} [{r.option}]" for r, *_ in good)
        raise PrrucalError(f"the file reads in {len(good)} ways that all fit robot.yaml and "
                           f"the setpoints: {shown}: pick one with its options", path)
    first = failed[0][1]
    if len(failed) == 1:
        raise first
    others = "; ".join(f"{r.label} [{r.option}]: {e.message}" for r, e in failed[1:])
    raise PrrucalError(f"{first.message} (read as {failed[0][0].label}; other readings "
                       f"tried, none fits: {others})", first.path or path, first.line,
                       first.column)


def _notes(encoding: str, reading: Reading, n: int, by_position: bool, robot: Robot,
           report: ImportReport) -> list[str]:
    """What the import report says about how the file was read."""
    out = []
    if encoding not in ("UTF-8", "UTF-8 (with BOM)"):
        out.append(f"read as {encoding} text")
    if n > 1:
        out.append(f"read as {reading.label} (the only reading of {n} that fits)")
    if by_position:
        out.append("points assigned to poses and targets by position (names kept in "
                   "source_name)")
    out += reading.notes
    _, where = beam_origin(robot, report.rotation, report.translation)
    out.append(f"beam origin for the noise model: {where}")
    return out
