"""The readings of a tracker export (README: Tracker files): every way its lines can be read.

Input files, recognised from their content (``fmt`` ``auto``) or forced (``sa``, ``generic``):

- **generic CSV** with a header row: ``pose_id,target,x,y,z``; or one name column (``target``,
  ``point``, ``name``, …, else the first column) with ``x,y,z``, as other tracker programs
  export; or no name column at all (Leica's CSV: ``X  [mm],Y  [mm],Z  [mm],…``, see
  :mod:`prrucal.measurement.vendor`). Extra columns are kept.
- **SpatialAnalyzer export with a header row**: ``Collection,Group,Point,X,Y,Z`` (``Target``
  or ``Name`` for ``Point``; ``Collection`` optional; other columns dropped).
- **SpatialAnalyzer export as SA writes it**, without a header row
  (:mod:`prrucal.measurement.sa_export`), separated by commas, semicolons or white space;
  ``fmt`` ``sa`` reads the first line as data even when it looks like a header.

A file can often be read in more than one way: 0 to 3 name fields before X Y Z (numbers
that look like names, or names that look like numbers), and with three name fields the pose
in the Group and the target in the Point (SA's default) or the pose in the Collection and
the target in the Group (the Point then being SA's own number). :func:`readings` lists them,
the usual one first; ``import`` keeps the one that fits robot.yaml, the setpoints and the
geometry (:mod:`prrucal.measurement.tracker`).

Names → pose and target: with pose_id/target columns as they are; with Group and Point
(Target), Group = pose and Point = target; a single name is split by ``pattern``, default
:data:`DEFAULT_PATTERN` (at the last ``_`` or ``.``: ``P012_T1`` → P012, T1). ``pattern`` is
a regex with named groups ``pose`` and ``target`` matched in full against the single name,
or against ``Group.Point``. A pose (group) ``base`` or ``base-<tag>`` (any case) holds base
references. Names that give no pose (``1``, ``2``… as SA numbers points) leave the reading to
assignment by position (:mod:`prrucal.measurement.assign`).
"""

from __future__ import annotations

import re
from collections.abc import Collection, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd

from ..errors import PrrucalError
from ..io import DECIMAL_NUMBER
from ..model.robot import base_set
from ..numbers import COORDINATE
from .assign import Points
from .orientation import quaternions
from .sa_export import (
    Comments,
    data_lines,
    has_number,
    is_data_line,
    name_counts,
    parse_columns,
    read_comments,
    read_rows,
)
from .tables import (
    ENVIRONMENT_COLUMNS,
    QUATERNION_COLUMNS,
    SIGMA_COLUMNS,
    LineNumbers,
    column_number,
    detect_separator,
    first_content_line,
    read_table,
    row_lines,
)
from .units import UNITS, unit_scale
from .vendor import U95_COLUMNS, is_reflector, iso_times, read_header

TRACKER_COLUMNS = ["pose_id", "target", "x", "y", "z"]
FORMATS = ("auto", "generic", "sa")
DEFAULT_PATTERN = r"(?P<pose>.+)[_.](?P<target>[^_.]+)"
"""Single point names: pose, then ``_`` or ``.``, then the target (split at the last one)."""
_DEFAULT = re.compile(DEFAULT_PATTERN)
NAME_HEADERS = ("target", "point", "name", "point name", "point_name", "pointname",
                "point id", "point_id", "id", "label")
"""Header names of the name column of a single-name table, in order of preference."""
SIGMA_HEADERS = (("sx", "sy", "sz"), ("ux", "uy", "uz"))
CARRIED = ("time", *ENVIRONMENT_COLUMNS)
"""Columns carried into the measurement table where the export has them."""
FIELD_WORDS = {3: ("collection", "group", "point"), 2: ("group", "point")}
"""``--names`` words of the name fields, by their number."""
_TIME = re.compile(r"\d{1,4}[/.-]\d{1,2}[/.-]\d{1,4}[ T]\d{1,2}:\d{2}:\d{2}(?:\.\d+)?"
                   r"(?:\s*[AP]M)?|\b\d{1,2}:\d{2}:\d{2}(?:\.\d+)?", re.IGNORECASE)


@dataclass
class Reading:
    """One way of reading an export: its points and, if the names give them, poses and
    targets."""

    label: str
    option: str
    """The options that pick this reading."""
    points: Points
    poses: list[str] | None
    targets: list[str] | None
    name_error: PrrucalError | None = None
    """Why the names give no poses and targets (then: assignment by position)."""
    columns: dict[str, int] = field(default_factory=dict)
    header_line: int | None = None
    notes: list[str] = field(default_factory=list)

    def frame(self) -> pd.DataFrame:
        """``pose_id,target,x,y,z[,sx,sy,sz][,carried…]`` with its location attrs."""
        if self.poses is None or self.targets is None:
            raise self.name_error or PrrucalError("the points have no names")
        xyz = self.points.xyz
        data: dict[str, Any] = {"pose_id": self.poses, "target": self.targets,
                                "x": xyz[:, 0], "y": xyz[:, 1], "z": xyz[:, 2]}
        for c in self.points.extra.columns:
            data.setdefault(str(c), self.points.extra[c].to_numpy())
        out = pd.DataFrame(data)
        out.attrs.update(path=self.points.extra.attrs.get("path", ""),
                         lines=LineNumbers(self.points.lines), header_line=self.header_line,
                         columns=dict(self.columns))
        return out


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
    """A base-reference name split by the default rule (``base_BR1``) whatever the pattern."""
    pair = _split_name(name, _DEFAULT)
    return pair if pair is not None and base_set(pair[0]) is not None else None


def _no_match(name: str, pattern: str | None) -> str:
    if pattern is None:
        return (f"point name '{name}' has no pose part: name the points POSE_TARGET (e.g. "
                f"P012_T1, base_BR1), give --pattern with groups 'pose' and 'target', or "
                f"import with --assign position")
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
            number = DECIMAL_NUMBER.fullmatch(shown) is not None  # never split at its point
            pair = None if number else _split_name(shown, single) or _base_name(shown)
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


def file_unit(notes: Comments, units: str | None, path: str, header_unit: str | None = None
              ) -> str:
    """The tracker file's unit: its axis comment's (or bracketed header's), else ``units``,
    else mm; a conflict is an error."""
    if units is not None:
        unit_scale(units)
    said, line = (notes.unit, notes.unit_line) if notes.unit is not None else (header_unit,
                                                                               None)
    if said is None:
        return units or "mm"
    if said not in UNITS:
        raise PrrucalError(f"the file's coordinates are in {said}; prrucal reads mm, m "
                           "or in: export them in one of those", path, line)
    if units is not None and UNITS[said] != unit_scale(units):
        raise PrrucalError(f"the file says its coordinates are in {said}, but --units "
                           f"is {units}: leave --units out or correct it", path, line)
    return said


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


def _spaced_header(lines: list[str]) -> int | None:
    """The index of a header row separated by spaces (``Group Target X Y Z …``), if any."""
    start = first_content_line(lines, "//")
    if start == len(lines) or any(c in lines[start] for c in ",;\t"):
        return None
    return start if parse_columns(lines[start]) is not None else None


def _pairs(k: int, pattern: str | None, names: str | None) -> list[tuple[int, ...]]:
    """Which name fields are (pose, target): the usual first, then the others to try."""
    if names is not None:
        words = FIELD_WORDS.get(k)
        picked = [w.strip().casefold() for w in names.split(",")]
        if words is None or len(picked) != 2 or not set(picked) <= set(words):
            allowed = " or ".join(",".join(p) for p in ([("group", "point"),
                                                        ("collection", "group")]))
            raise PrrucalError(f"--names {names!r}: with {k} name field(s) give the pose's "
                               f"and the target's field, e.g. {allowed}")
        return [tuple(words.index(w) for w in picked)]
    if k == 3 and pattern is None:
        return [(1, 2), (0, 1)]
    return [tuple(range(max(k - 2, 0), k))]


def _label(k: int, pair: tuple[int, ...]) -> tuple[str, str]:
    """(description, options) of a headerless reading."""
    if k == 0:
        return "no name fields, X Y Z first", "--columns X,Y,Z"
    words = FIELD_WORDS.get(k, ("point",))
    cols = ",".join(w.capitalize() for w in words) + ",X,Y,Z"
    if k == 1:
        return "1 name field (the point name)", f"--columns {cols}"
    what = f"pose = {words[pair[0]].capitalize()}, target = {words[pair[1]].capitalize()}"
    return (f"{k} name fields ({what})",
            f"--columns {cols} --names {words[pair[0]]},{words[pair[1]]}")


def _times(tails: Sequence[Sequence[str]], path: str, lines: Sequence[int]) -> list[str] | None:
    """ISO time stamps found in the trailing fields of headerless lines; None if there are
    none or they are not all read (trailing fields are otherwise ignored)."""
    found = [(_TIME.search(" ".join(t)) or None) for t in tails]
    if not any(found):
        return None
    try:
        return iso_times([m[0] if m else "" for m in found], path, lines, None)[0]
    except PrrucalError:
        return None


def _named(reading: Reading, names: Sequence[tuple[str, ...]], path: str,
           pattern: str | None, columns: Sequence[int | None],
           known: Collection[str] = ()) -> Reading:
    """``reading`` with poses and targets from ``names`` (or the error that gives none;
    targets that are SA's running point numbers give none: assignment by position)."""
    if not names or not names[0]:
        reading.name_error = PrrucalError("the points have no names", path,
                                          reading.points.lines[0])
        return reading
    try:
        reading.poses, reading.targets = map_names(names, reading.points.lines, path,
                                                   pattern, columns)
    except PrrucalError as exc:
        reading.name_error = exc
        return reading
    if pattern is None and _numbered(reading.targets, known):
        reading.poses = reading.targets = None
        reading.name_error = PrrucalError("the targets are SA's point numbers, not names",
                                          path, reading.points.lines[0])
    return reading


def _numbered(targets: Sequence[str], known: Collection[str]) -> bool:
    """Are the target names SA's point numbers (integers counting up on at least half of
    the rows, not all robot.yaml's names)?"""
    if len(targets) < MIN_NUMBERED or not all(t.isdigit() for t in targets):
        return False
    if known and set(targets) <= set(known):
        return False
    values = np.array([int(t) for t in targets], dtype=float)
    return bool((np.diff(values) == 1).sum() >= len(values) / 2)


def _source(names: Sequence[tuple[str, ...]]) -> list[str]:
    return ["::".join(n) for n in names]


def _headerless(lines: list[str], path: str, pattern: str | None, columns: str | None,
                notes: Comments, known: Collection[str], names: str | None) -> list[Reading]:
    """Every reading of a SpatialAnalyzer export without a header row."""
    listed = (parse_columns(columns, path=path, strict=True) if columns is not None
              else notes.columns)
    out = []
    data = data_lines(lines, path)
    for n, k in enumerate(name_counts(lines, path, listed, known, data)):
        try:
            rows = read_rows(lines, path, listed, known, count=k, data=data)
        except PrrucalError:
            if n == 0:
                raise
            continue
        extra = pd.DataFrame(index=range(len(rows.lines)))
        if rows.sigmas is not None:
            extra[list(SIGMA_COLUMNS)] = rows.sigmas
        times = _times(rows.tails, path, rows.lines)
        if times is not None:
            extra["time"] = times
        extra.attrs["path"] = path
        for pair in _pairs(k, pattern, names):
            label, option = _label(k, pair)
            fields = [tuple(f[j] for j in pair) for f in rows.names]
            points = Points(rows.xyz, rows.lines, _source(rows.names), extra.copy())
            cols = {"pose_id": pair[0] + 1 if k > 1 else 1, "target": pair[-1] + 1 if k else 1,
                    "x": k + 1, "y": k + 2, "z": k + 3}
            out.append(_named(Reading(label, option, points, None, None, columns=cols),
                              fields, path, pattern, [j + 1 for j in pair], known))
    return out


def _canonical_text(text: str, path: str) -> tuple[str, list[str], str | None]:
    """The text with its header row's names made canonical (:mod:`vendor`), the names and
    the unit the header gives."""
    lines = text.split("\n")
    start = first_content_line(lines, "//")
    head = lines[start]
    sep = detect_separator(head)
    raw = [h.strip().strip('"').strip() for h in head.split(sep)]
    header = read_header(raw, path, start + 1)
    lines[start] = sep.join(header.names)
    return "\n".join(lines), header.names, header.unit


def _headed(path: str, text: str, pattern: str | None, names_opt: str | None
            ) -> tuple[list[Reading], str | None]:
    """The readings of a tracker table with a header row, and the header's unit."""
    text, header, unit = _canonical_text(text, path)
    sig = _sigma_headers(header)
    folded = [h.casefold() for h in header]
    numeric = [*sig, *(c for c in (*U95_COLUMNS, *ENVIRONMENT_COLUMNS, *QUATERNION_COLUMNS)
                       if c in folded)]
    raw = read_table(path, ["x", "y", "z"], ["x", "y", "z"], text=text, skip_prefix="//",
                     optional_numeric=numeric, allow_empty=lambda row, col: col in numeric)
    raw = _checked_sigmas(raw, [*sig, *(c for c in U95_COLUMNS if c in raw.columns)], path)
    quaternions(raw, path)  # all four or none, unit norm: refused here, at the export's line
    for c in raw.columns:
        if str(c).casefold() == "target" and is_reflector(raw[c].astype(str).tolist()):
            raw = raw.rename(columns={c: "reflector"})
    names = {str(c).casefold(): str(c) for c in raw.columns}
    points, notes = _points(raw, sig, path)
    base = Reading("the header row's columns", "--format generic", points, None, None,
                   header_line=raw.attrs.get("header_line"),
                   columns={c: column_number(raw, names[c]) for c in ("x", "y", "z")})
    base.notes += notes
    if {"pose_id", "target"} <= set(names):
        if pattern is not None:
            raise PrrucalError("a pose/target pattern applies to SpatialAnalyzer exports and "
                               "single-name tables only; this file has pose_id and target "
                               "columns", path)
        for c in ("pose_id", "target"):
            _no_empty(raw, names[c], path)
        base.poses = [base_set(p) or p for p in raw[names["pose_id"]].astype(str)]
        base.points.extra = base.points.extra.drop(columns=[names["pose_id"],
                                                            names["target"]])
        base.targets = raw[names["target"]].astype(str).tolist()
        base.columns.update(pose_id=column_number(raw, names["pose_id"]),
                            target=column_number(raw, names["target"]))
        return [base], unit
    if {"collection", "group"} & set(names):
        point = next((names[h] for h in ("point", "target", "name") if h in names), None)
        if point is None:  # read_table's error, with a misspelling hint
            read_table(path, ["Group", "Point", "x", "y", "z"], text=text, skip_prefix="//")
        fields = ["collection", "group"] if "collection" in names else ["group"]
        cols = [names[f] for f in fields] + [point]
        k = len(cols)
        rows = list(zip(*(raw[c].astype(str).tolist() for c in cols), strict=True))
        base.points.names = _source(rows)
        base.points.extra = base.points.extra.drop(columns=cols)
        out = []
        for pair in _pairs(k, pattern, names_opt):
            r = Reading(f"{k} name columns ({cols[pair[0]]} = pose, {cols[pair[1]]} = "
                        "target)", f"--names {','.join(FIELD_WORDS[k][j] for j in pair)}"
                        if k in FIELD_WORDS else "", base.points, None, None,
                        columns={**base.columns, "pose_id": column_number(raw, cols[pair[0]]),
                                 "target": column_number(raw, cols[pair[1]])},
                        header_line=base.header_line)
            out.append(_named(r, [tuple(f[j] for j in pair) for f in rows], path, pattern,
                              [column_number(raw, cols[j]) for j in pair]))
        return out, unit
    name = next((names[h] for h in NAME_HEADERS if h in names), None)
    if name is None and str(raw.columns[0]).casefold() not in ("x", "y", "z", "reflector",
                                                                *CARRIED):
        name = str(raw.columns[0])
    if name is None:
        base.name_error = PrrucalError("the points have no names", path,
                                       raw.attrs.get("header_line"))
        return [base], unit
    _no_empty(raw, name, path)
    base.points.names = raw[name].astype(str).tolist()
    base.points.extra = base.points.extra.drop(columns=[name])
    base.columns.update(pose_id=column_number(raw, name), target=column_number(raw, name))
    return [_named(base, [(n,) for n in base.points.names], path, pattern,
                   [column_number(raw, name)])], unit


def _no_empty(raw: pd.DataFrame, column: str, path: str) -> None:
    """Error at the first empty name cell."""
    empty = np.flatnonzero(raw[column].astype(str).str.strip() == "")
    if empty.size:
        raise PrrucalError(f"empty {column}", path, row_lines(raw)[empty[0]],
                           column_number(raw, column))


def _points(raw: pd.DataFrame, sig: Sequence[str], path: str) -> tuple[Points, list[str]]:
    """Coordinates and carried columns of a headed table: ``sx,sy,sz`` (U(95)/2 per axis,
    or of the one U(95), where only expanded uncertainties are given), ISO time stamps (an
    unreadable time column is left out, with a note), the environment, the rest as text;
    and the notes on how they were read."""
    lines = row_lines(raw)
    extra = raw.drop(columns=["x", "y", "z", *sig])
    notes = []
    per_axis = all(c in raw.columns for c in U95_COLUMNS[1:])
    if sig:
        extra[list(SIGMA_COLUMNS)] = raw[list(sig)].to_numpy(dtype=float)
    elif per_axis or "u95" in raw.columns:
        cols = list(U95_COLUMNS[1:]) if per_axis else ["u95"] * 3
        extra[list(SIGMA_COLUMNS)] = raw[cols].to_numpy(dtype=float) / 2.0
        notes.append(f"U(95) expanded uncertainties {'per axis ' if per_axis else ''}read as "
                     "1-sigma sx,sy,sz = U/2 (k = 2, GUM)")
    extra = extra.drop(columns=[c for c in U95_COLUMNS if c in extra.columns])
    if "time" in extra.columns:
        try:
            extra["time"] = iso_times(extra["time"].astype(str).tolist(), path, lines,
                                      column_number(raw, "time"))[0]
        except PrrucalError as exc:
            extra = extra.drop(columns=["time"])
            notes.append(f"time column left out: {exc}")
    extra.attrs = {"path": path}
    return Points(raw[["x", "y", "z"]].to_numpy(dtype=float), list(lines),
                  [""] * len(raw), extra.reset_index(drop=True)), notes


MIN_NUMBERED = 3
"""Rows from which a column of consecutive integers is taken for point numbers."""


def numbered_axes(xyz: np.ndarray) -> list[int]:
    """The coordinates (0, 1, 2) of (M,3) that are point numbers, not lengths: integers
    that step by +1 from one row to the next on at least half of the rows (SA numbers its
    points 1, 2, 3…, restarting per group)."""
    if len(xyz) < MIN_NUMBERED:
        return []
    whole = np.all(xyz == np.round(xyz), axis=0)
    steps = (np.diff(xyz, axis=0) == 1).sum(axis=0)
    return [a for a in range(3) if whole[a] and steps[a] >= len(xyz) / 2]


def _no_point_numbers(found: list[Reading], path: str) -> list[Reading]:
    """The headerless readings in which no coordinate is a column of point numbers (a header
    row names its columns); none: an error."""
    kept = [r for r in found if not numbered_axes(r.points.xyz)]
    if kept or not found:
        return kept
    r = found[0]
    axis = "XYZ"[numbered_axes(r.points.xyz)[0]]
    raise PrrucalError(f"read as {r.label}, {axis} would be a column of consecutive integers "
                       "(point numbers), not a coordinate: export the points with their "
                       "names and X, Y, Z", path, r.points.lines[0])


def _within_reach(points: Points, path: str, unit: str) -> None:
    """Every coordinate, in mm, within the number policy's :data:`~prrucal.numbers.COORDINATE`
    range (a tracker's reach): refused naming the line."""
    bad = COORDINATE.first_bad(points.xyz)
    if bad is not None:
        row, axis = divmod(bad, 3)
        value = float(points.xyz.ravel()[bad])
        hint = "" if unit == "mm" or COORDINATE.problem(value / UNITS[unit]) else \
            f": the file looks like it is in mm, not {unit} (use --units mm)"
        raise PrrucalError(f"'{'xyz'[axis]}' in mm (file unit {unit}): "
                           f"{COORDINATE.problem(value)}{hint}", path, points.lines[row])


def readings(path: str, text: str, fmt: str = "auto", units: str | None = None,
             pattern: str | None = None, columns: str | None = None,
             known: Collection[str] = (), names: str | None = None
             ) -> tuple[list[Reading], str]:
    """Every reading of a tracker export's ``text`` (module docstring), the usual first, in
    mm; and the file's unit."""
    if fmt not in FORMATS:
        raise PrrucalError(f"unknown tracker format '{fmt}' (use auto, generic or sa)")
    lines = text.split("\n")
    notes = read_comments(lines, path)
    header, spaced = _header(text), _spaced_header(lines)
    if spaced is not None:  # a "Group Target X Y Z" header row: read as a column list
        columns = columns or lines[spaced]
        lines, header = [*lines[:spaced], "", *lines[spaced + 1:]], None
    if header is not None and fmt == "sa" and not {"collection", "group"} & {
            h.casefold() for h in header}:
        header = None  # --format sa: the first line is data
    if header is None and text.strip():
        if fmt == "generic" and spaced is None:
            raise PrrucalError("no header row: this looks like a SpatialAnalyzer export (use "
                               "--format sa or auto)", path, first_content_line(lines, "//") + 1)
        out = _no_point_numbers(_headerless(lines, path, pattern, columns, notes, known, names),
                                path)
        header_unit = None
    else:
        if columns is not None:
            raise PrrucalError("--columns applies to exports without a header row; this file "
                               "has one", path)
        if not text.strip():
            raise PrrucalError("empty file (no header line)", path)
        out, header_unit = _headed(path, text, pattern, names)
    unit = file_unit(notes, units, path, header_unit)
    scale = unit_scale(unit)
    for r in {id(r.points): r for r in out}.values():
        r.points.xyz = r.points.xyz * scale
        _within_reach(r.points, path, unit)
        for c in SIGMA_COLUMNS:
            if c in r.points.extra.columns:
                r.points.extra[c] = r.points.extra[c].to_numpy(dtype=float) * scale
    return out, unit
