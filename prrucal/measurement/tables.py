"""The project's CSV tables (README: File formats): strict reading with located errors, and writing.

Every reader raises :class:`PrrucalError` with ``file:line:column`` (1-based; the header is
line 1 unless preceded by blank or ``//`` lines) and never lets a csv/pandas/numpy error out.

Conventions shared by all tables:

- the separator is detected from the header line: comma, semicolon or tab;
- header names and cells are stripped of surrounding whitespace; the columns prrucal knows
  (:data:`KNOWN_COLUMNS`, the required ones) are matched case-insensitively and renamed to
  their canonical spelling (``SET`` is ``set``); extra columns are kept as text;
- every number is finite and within its column's physical range (:data:`COLUMN_RANGES`,
  the number policy of :mod:`prrucal.numbers`), refused with its cell named;
- ``pose_id`` and ``target`` stay text (``007`` stays ``007``); a ``pose_id`` spelled ``base``
  or ``base-<tag>`` in any case is a reserved base-reference set and becomes lower case;
- rows whose fields are all blank are skipped; trailing blank fields beyond the header and
  columns with neither a name nor data (a trailing separator) are ignored.

:func:`read_columns` returns :class:`Columns` (numpy only: the small tables of ``ik``, ``fk``
and ``compensate`` do not pay for pandas' import); :func:`read_table` its DataFrame, which
carries ``attrs``: ``path``, ``lines`` (:class:`LineNumbers`, the file line of each row),
``columns`` (name → 1-based column number) and ``header_line``.
"""

from __future__ import annotations

import csv
import dataclasses
import io as _io
import math
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..errors import PrrucalError
from ..io import DECIMAL_NUMBER, atomic_write, read_text
from ..model.robot import base_set
from ..numbers import ANGLE, ANY_NUMBER, COORDINATE, NOISE, Range
from .headers import (  # noqa: F401  (SIGMA_COLUMNS, KNOWN_COLUMNS: re-exported)
    KNOWN_COLUMNS,
    QUATERNION_COLUMNS,
    SIGMA_COLUMNS,
    canonical_names,
    match_required,
    named_columns,
)
from .notes import NOTE_PREFIX, note_lines, read_notes  # noqa: F401  (re-exported)

if TYPE_CHECKING:
    import pandas as pd

STRING_COLUMNS = ("pose_id", "target")
SEPARATORS = (",", ";", "\t")
COLUMN_RANGES: dict[str, Range] = {
    **dict.fromkeys(("d1", "d2", "d3", "x", "y", "z"), COORDINATE),
    **dict.fromkeys(("alpha", "beta", "gamma"), ANGLE),
    **dict.fromkeys(SIGMA_COLUMNS, NOISE),
}
"""The physical range of a numeric column (in the file's unit); any other numeric column
holds a finite number within :data:`ANY_NUMBER`."""
_NONFINITE = re.compile(r"[+-]?(?:nan|inf|infinity)", re.IGNORECASE)
_DECIMAL_COMMA = re.compile(r"[+-]?\d*,\d+")

AllowEmpty = Callable[[dict[str, str], str], bool]
"""``allow_empty(row, column)``: may this numeric cell be empty? ``row`` maps names → text."""


class LineNumbers(tuple):
    """The file line of each row: immutable, so ``DataFrame.attrs`` copies it for free."""

    __slots__ = ()

    def __deepcopy__(self, memo: dict) -> LineNumbers:
        return self


@dataclass(frozen=True)
class Columns:
    """A CSV table as columns in file order: name → float array (numeric columns) or object
    array of str, and where each row and column came from."""

    data: dict[str, np.ndarray]
    path: str = "-"
    lines: LineNumbers | None = None
    """The file line of each row (None: not from a file)."""
    header_line: int = 1
    numbers: dict[str, int] = field(default_factory=dict)
    """Name → 1-based file column."""
    notes: dict[str, Any] = field(default_factory=dict)
    """The file's :data:`NOTE_PREFIX` lines: key → JSON value (e.g. ``drift``)."""

    @property
    def columns(self) -> list[str]:
        return list(self.data)

    def __len__(self) -> int:
        return len(next(iter(self.data.values()))) if self.data else 0

    def __contains__(self, name: object) -> bool:
        return name in self.data

    def __getitem__(self, name: str) -> np.ndarray:
        return self.data[name]

    def numeric(self, names: Sequence[str]) -> np.ndarray:
        """(n, len(names)) floats of the named columns."""
        return numeric_columns(self, names)

    def rows(self, keep: np.ndarray) -> Columns:
        """The rows where ``keep`` is True, with their file lines."""
        lines = None if self.lines is None else LineNumbers(np.asarray(self.lines)[keep].tolist())
        return Columns({k: v[keep] for k, v in self.data.items()}, self.path, lines,
                       self.header_line, self.numbers, self.notes)

    def frame(self) -> pd.DataFrame:
        """The DataFrame, with ``attrs`` as :func:`read_table` gives them."""
        import pandas as pd

        df = pd.DataFrame(self.data)
        df.attrs.update(path=self.path, header_line=self.header_line,
                        columns=dict(self.numbers), notes=dict(self.notes))
        if self.lines is not None:
            df.attrs["lines"] = self.lines
        return df


@dataclass
class _Raw:
    """Split text: header fields, the data rows' (first) physical line numbers and their
    fields by row (csv module), or, where every line has one field per header field and no
    quotes, the data lines themselves (split by :func:`_block_columns`)."""

    header: list[str]
    header_line: int
    lines: list[int]
    rows: list[list[str]] | None = None
    data: list[str] | None = None
    sep: str = ","
    strip: bool = True
    """Whether the plain fields need stripping (the text has non-ASCII or blank characters)."""


def numeric_columns(table: Any, names: Sequence[str]) -> np.ndarray:
    """(n, len(names)) floats of the named columns of a :class:`Columns` or a DataFrame."""
    return np.column_stack([np.asarray(table[c], dtype=float) for c in names])


def is_base(pose_ids: Sequence[object]) -> np.ndarray:
    """Boolean mask of the rows that belong to a base-reference set."""
    return np.array([base_set(str(p)) is not None for p in pose_ids], dtype=bool)


def _show(text: str, limit: int = 40) -> str:
    """A cell's text for a message: quoted, shortened."""
    text = text if len(text) <= limit else text[: limit - 1] + "…"
    return repr(text)


def detect_separator(header_line: str) -> str:
    """The most frequent of ``,`` ``;`` tab in the header line (comma if none occurs)."""
    counts = [header_line.count(s) for s in SEPARATORS]
    best = int(np.argmax(counts))
    return SEPARATORS[best] if counts[best] else ","


def first_content_line(lines: list[str], skip_prefix: str | None) -> int:
    """Index of the header line: the first that is neither blank nor a ``skip_prefix`` line."""
    for i, line in enumerate(lines):
        stripped = line.strip()
        if stripped and not (skip_prefix and stripped.startswith(skip_prefix)):
            return i
    return len(lines)


def _split(text: str, path: str, skip_prefix: str | None) -> _Raw:
    """Header and rows of ``text`` with csv quoting rules; blank rows dropped."""
    lines = text.split("\n")
    start = first_content_line(lines, skip_prefix)
    if start == len(lines):
        what = "no header line (only comments)" if text.strip() else "empty file"
        raise PrrucalError(what, path)
    sep = detect_separator(lines[start])
    raw = _plain_split(text, lines, start, sep)
    if raw is not None:
        return raw
    records = _csv_records(lines, start, sep, path)
    if not records:
        raise PrrucalError("empty file (no header line)", path)
    header_line, header = records[0]
    return _Raw([h.strip() for h in header], header_line, [n for n, _ in records[1:]],
                rows=[r for _, r in records[1:]])


_BLANKS = " \t\x0b\x0c\x1c\x1d\x1e\x1f"
"""The ASCII characters str.strip() removes, besides the line breaks."""


def _plain_split(text: str, lines: list[str], start: int, sep: str) -> _Raw | None:
    """The fast path of :func:`_split`, by column, when the csv module would read each
    line as one record of plain fields (no quotes, no NUL, no field over its size limit) and
    every non-blank line has as many fields as the header; else None."""
    if '"' in text or "\0" in text or max(map(len, lines)) > csv.field_size_limit():
        return None
    body = [i for i in range(start, len(lines)) if lines[i].replace(sep, "").strip()]
    if not body:
        return None
    header = lines[body[0]].split(sep)
    data = [lines[i] for i in body[1:]]
    if any(line.count(sep) != len(header) - 1 for line in data):
        return None
    strip = not (text.isascii() and not any(c in text for c in _BLANKS if c != sep))
    return _Raw([h.strip() for h in header], body[0] + 1, [i + 1 for i in body[1:]],
                data=data, sep=sep, strip=strip)


READ_BLOCK = 50_000
"""Data lines split into fields and converted at a time by :func:`read_columns` (plain
files): a million rows' fields are never all held as strings at once."""


def _block_columns(raw: _Raw, block: slice) -> list[list[str]]:
    """The fields of the data lines ``raw.data[block]``, by column."""
    n = len(raw.header)
    flat = raw.sep.join(raw.data[block]).split(raw.sep)  # type: ignore[index]
    columns = [flat[j::n] for j in range(n)]
    return [[f.strip() for f in c] for c in columns] if raw.strip else columns


def _csv_records(lines: list[str], start: int, sep: str, path: str,
                 ) -> list[tuple[int, list[str]]]:
    """(line, fields) of the non-blank records from ``start``, by the csv module."""
    reader = csv.reader(_io.StringIO("\n".join(lines[start:])), delimiter=sep,
                        skipinitialspace=True)
    records: list[tuple[int, list[str]]] = []
    last = 0
    try:
        for fields in reader:
            if "".join(fields).strip():
                records.append((start + last + 1, fields))
            last = reader.line_num
    except csv.Error as exc:
        raise PrrucalError(f"cannot split line into fields: {exc}", path,
                           start + last + 1) from None
    return records


def _fit_row(row: list[str], raw: _Raw, named: set[int], line: int, path: str) -> list[str]:
    """The row with exactly one field per header column, or a field-count error."""
    n = len(raw.header)
    if len(row) > n and not any(f.strip() for f in row[n:]):
        row = row[:n]
    elif len(row) < n and not any(j in named for j in range(len(row), n)):
        row = row + [""] * (n - len(row))
    if len(row) != n:
        column = n + 1 if len(row) > n else None
        raise PrrucalError(f"line has {len(row)} fields, the header has {n}", path, line,
                           column)
    for j, cell in enumerate(row):
        if j not in named and cell.strip():
            raise PrrucalError(f"value {_show(cell.strip())} in a column without a name",
                               path, line, j + 1)
    return [f.strip() for f in row]


def _bad_number(text: str, name: str) -> str:
    """Why ``text`` is not acceptable in numeric column ``name``."""
    if _NONFINITE.fullmatch(text):
        return f"{_show(text)} in numeric column '{name}' is not a finite number"
    if DECIMAL_NUMBER.fullmatch(text):
        return f"{_show(text)} in numeric column '{name}' is out of range"
    hint = " (decimal comma? use a point)" if _DECIMAL_COMMA.fullmatch(text) else ""
    return f"{_show(text)} in numeric column '{name}' is not a number{hint}"


def _numbers(values: list[str], name: str, column: int, ctx: _Context) -> np.ndarray:
    """Floats of one column's cells within the column's range (:data:`COLUMN_RANGES`);
    located errors for empty, non-numeric, non-finite or out-of-range cells."""
    out = _floats(values, name, column, ctx)
    allowed = COLUMN_RANGES.get(name, ANY_NUMBER)
    bad = allowed.first_bad(out)
    if bad is not None:
        raise PrrucalError(f"'{name}': {allowed.problem(float(out[bad]))}", ctx.path,
                           ctx.lines[bad], column)
    return out


def _floats(values: list[str], name: str, column: int, ctx: _Context) -> np.ndarray:
    """Floats of one column's cells; located errors for empty/non-numeric/non-finite cells."""
    empty = [i for i, text in enumerate(values) if not text] if "" in values else []
    fast = _fast_numbers([v for v in values if v] if empty else values)
    if fast is not None:  # only the empty cells can be wrong: the first of them
        for i in empty:
            if ctx.allow_empty is None or not ctx.allow_empty(ctx.row(i), name):
                raise PrrucalError(f"empty value in numeric column '{name}'", ctx.path,
                                   ctx.lines[i], column)
        if not empty:
            return fast
        out = np.full(len(values), np.nan)
        given = np.ones(len(values), bool)
        given[empty] = False
        out[given] = fast
        return out
    out = np.empty(len(values))
    for i, text in enumerate(values):
        if not text:
            if ctx.allow_empty is not None and ctx.allow_empty(ctx.row(i), name):
                out[i] = np.nan
                continue
            raise PrrucalError(f"empty value in numeric column '{name}'", ctx.path,
                               ctx.lines[i], column)
        value = float(text) if DECIMAL_NUMBER.fullmatch(text) else math.nan
        if not math.isfinite(value):
            raise PrrucalError(_bad_number(text, name), ctx.path, ctx.lines[i], column)
        out[i] = value
    return out


def _fast_numbers(values: list[str]) -> np.ndarray | None:
    """Vectorised conversion when every cell is a plain finite number, else None."""
    try:
        out = np.array(values, dtype=float)
    except ValueError:
        return None
    joined = "".join(values)
    if not np.isfinite(out).all() or "_" in joined or not joined.isascii():
        return None
    return out


@dataclass
class _Context:
    """What cell conversion needs to locate errors and consult ``allow_empty``."""

    path: str
    names: list[str]
    columns: list[list[str]]
    lines: list[int]
    allow_empty: AllowEmpty | None

    def row(self, i: int) -> dict[str, str]:
        return {name: column[i] for name, column in zip(self.names, self.columns, strict=True)}


def _texts(values: list[str], name: str, column: int, ctx: _Context) -> list[str]:
    """Text cells; ``pose_id``/``target`` must be non-empty, ``base`` is normalised."""
    if name in STRING_COLUMNS:
        for i, text in enumerate(values):
            if not text:
                raise PrrucalError(f"empty {name}", ctx.path, ctx.lines[i], column)
    if name == "pose_id":
        values = [base_set(v) or v for v in values]
    return values


def read_columns(
    path: str | Path,
    required: Sequence[str],
    numeric: Sequence[str] = (),
    key: Sequence[str] | None = None,
    optional_numeric: Sequence[str] = (),
    allow_empty: AllowEmpty | None = None,
    *,
    text: str | None = None,
    skip_prefix: str | None = None,
    drop: Sequence[str] = (),
) -> Columns:
    """Read a CSV table strictly (see the module docstring for the rules).

    ``required`` columns must be present; ``numeric`` (a subset) and any present
    ``optional_numeric`` columns are converted to finite floats (empty only where
    ``allow_empty(row, column)`` says so → NaN); ``key`` columns must be unique together.
    ``text`` is the file's content if already read; ``skip_prefix`` skips leading comment
    lines (``//`` for SpatialAnalyzer exports). ``drop`` names columns the caller will not
    use: ``allow_empty`` sees them, but they are neither checked nor returned.
    """
    path = str(path)
    raw = _split(read_text(path) if text is None else text, path, skip_prefix)
    named = named_columns(raw.header, raw.header_line, path)
    canonical = match_required(raw.header, raw.header_line, named, required, path)
    names = canonical_names(raw.header, raw.header_line, named, canonical, optional_numeric,
                            path)
    if not raw.lines:
        raise PrrucalError("no data rows (the file has only a header)", path, raw.header_line)
    dropped = set(drop)
    kept = [j for j in named if names[j] not in dropped]
    to_float = set(numeric) | (set(optional_numeric) & set(names))

    def convert(columns: list[list[str]], lines: list[int]) -> dict[str, np.ndarray]:
        return _converted(columns, lines, names, kept, to_float,
                          _Context(path, names, columns, lines, allow_empty))

    if raw.data is not None and len(named) == len(raw.header):
        data = _by_blocks(raw, convert)
    else:  # by row: field counts, unnamed columns
        named_set = set(named)
        rows = raw.rows if raw.rows is not None else [line.split(raw.sep) for line in raw.data]
        data = convert(list(map(list, zip(*[_fit_row(r, raw, named_set, line, path)
                                            for r, line in zip(rows, raw.lines, strict=True)]))),
                       raw.lines)
    table = Columns(data, path, LineNumbers(raw.lines), raw.header_line,
                    {names[j]: j + 1 for j in kept})
    if key:
        check_unique(table, key, path)
    return table


Convert = Callable[[list[list[str]], list[int]], dict[str, np.ndarray]]


def _converted(columns: list[list[str]], lines: list[int], names: list[str],
               kept: list[int], to_float: set[str], ctx: _Context) -> dict[str, np.ndarray]:
    """The kept columns' cells as floats (``to_float``) or text, first error by column."""
    data: dict[str, np.ndarray] = {}
    for j in kept:
        name, values = names[j], columns[j]
        if name in to_float:
            data[name] = _numbers(values, name, j + 1, ctx)
        else:
            data[name] = np.array(_texts(values, name, j + 1, ctx), dtype=object)
    return data


def _by_blocks(raw: _Raw, convert: Convert) -> dict[str, np.ndarray]:
    """``convert`` over blocks of :data:`READ_BLOCK` data lines, joined. A faulty file is
    converted again in one block: its error is the one the whole columns give first."""
    starts = range(0, len(raw.lines), READ_BLOCK)
    error: PrrucalError | None = None
    try:
        parts = [convert(_block_columns(raw, slice(s, s + READ_BLOCK)),
                         raw.lines[s:s + READ_BLOCK]) for s in starts]
    except PrrucalError as exc:
        error = exc
    if error is not None:
        if len(starts) > 1:
            convert(_block_columns(raw, slice(None)), raw.lines)
        raise error
    if len(parts) == 1:
        return parts[0]
    return {name: np.concatenate([p[name] for p in parts]) for name in parts[0]}


def read_table(path: str | Path, required: Sequence[str], numeric: Sequence[str] = (),
               key: Sequence[str] | None = None, optional_numeric: Sequence[str] = (),
               allow_empty: AllowEmpty | None = None, *, text: str | None = None,
               skip_prefix: str | None = None) -> pd.DataFrame:
    """:func:`read_columns` as a DataFrame (with ``attrs``)."""
    return read_columns(path, required, numeric, key, optional_numeric, allow_empty,
                        text=text, skip_prefix=skip_prefix).frame()


def row_lines(table: pd.DataFrame | Columns) -> list[int]:
    """The file line of each row, or row number + 1 if unknown."""
    lines = table.lines if isinstance(table, Columns) else table.attrs.get("lines")
    if lines is None or len(lines) != len(table):
        return list(range(2, len(table) + 2))
    return list(lines)


def column_number(table: pd.DataFrame | Columns, name: str) -> int | None:
    """The 1-based file column of ``name``, if known."""
    numbers = table.numbers if isinstance(table, Columns) else table.attrs.get("columns", {})
    return numbers.get(name)


def check_unique(table: pd.DataFrame | Columns, key: Sequence[str], path: str | Path) -> None:
    """Error naming both lines if two rows share the same ``key`` values."""
    seen: dict[tuple, int] = {}
    values = zip(*(np.asarray(table[k]).tolist() for k in key), strict=True)
    for line, value in zip(row_lines(table), values, strict=True):
        if value in seen:
            label = key[0] if len(key) == 1 else "(" + ", ".join(key) + ")"
            shown = repr(value[0]) if len(key) == 1 else repr(value)
            raise PrrucalError(f"duplicate {label} {shown}: also on line {seen[value]}",
                               path, line, column_number(table, key[0]))
        seen[value] = line


def _no_base(table: Columns, path: str | Path) -> Columns:
    """Error if a pose table uses a reserved pose_id ``base`` or ``base-<tag>``."""
    hits = np.flatnonzero(is_base(table["pose_id"].tolist()))
    if hits.size:
        raise PrrucalError(f"pose_id '{table['pose_id'][hits[0]]}' is reserved for "
                           "base-reference rows", path, row_lines(table)[hits[0]],
                           column_number(table, "pose_id"))
    return table


def pose_columns(path: str | Path) -> Columns:
    """Poses CSV: ``pose_id,z,alpha,beta`` (mm, deg); extra columns (e.g. ``set``) kept."""
    table = read_columns(path, ["pose_id", "z", "alpha", "beta"], ["z", "alpha", "beta"],
                         key=["pose_id"])
    return _no_base(table, path)


def setpoint_columns(path: str | Path, drop: Sequence[str] = ()) -> Columns:
    """Setpoints CSV: ``pose_id,d1,d2,d3`` (mm); ``x,y,gamma`` from ``ik`` read as numbers.

    Rows that ``ik`` marked ``reachable=false`` may have empty values (they stay NaN).
    ``drop``: columns not read (see :func:`read_columns`).
    """
    table = read_columns(path, ["pose_id", "d1", "d2", "d3"], ["d1", "d2", "d3"],
                         key=["pose_id"], optional_numeric=["x", "y", "gamma"],
                         allow_empty=_unreachable_empty, drop=drop)
    return _no_base(table, path)


def read_poses(path: str | Path) -> pd.DataFrame:
    """:func:`pose_columns` as a DataFrame."""
    return pose_columns(path).frame()


def read_setpoints(path: str | Path) -> pd.DataFrame:
    """:func:`setpoint_columns` as a DataFrame."""
    return setpoint_columns(path).frame()


def _unreachable_empty(row: dict[str, str], column: str) -> bool:
    return row.get("reachable", "").strip().casefold() == "false"


ENVIRONMENT_COLUMNS = ("temperature", "pressure", "humidity")
"""Optional columns of a measurement table (°C, hPa, %; empty where not recorded), which
``identify`` summarises in the calibration."""


def _base_actuators_empty(row: dict[str, str], column: str) -> bool:
    if column in SIGMA_COLUMNS or column in ENVIRONMENT_COLUMNS or column in QUATERNION_COLUMNS:
        return True
    return column in ("d1", "d2", "d3") and base_set(row.get("pose_id", "")) is not None


MEASUREMENT_COLUMNS = ["pose_id", "target", "d1", "d2", "d3", "x", "y", "z"]


def measurement_columns(path: str | Path) -> Columns:
    """Measurement CSV: ``pose_id,target,d1,d2,d3,x,y,z``; base-reference rows (``base``,
    ``base-<tag>``) have empty d1..d3; optional ``sx,sy,sz`` (mm) and the
    :data:`ENVIRONMENT_COLUMNS` and a 6-D probe's ``q0,q1,q2,q3``, numbers or empty."""
    text = read_text(path)
    table = read_columns(path, MEASUREMENT_COLUMNS, MEASUREMENT_COLUMNS[2:],
                         key=["pose_id", "target"],
                         optional_numeric=(*SIGMA_COLUMNS, *ENVIRONMENT_COLUMNS,
                                           *QUATERNION_COLUMNS),
                         allow_empty=_base_actuators_empty, text=text, skip_prefix="#")
    return dataclasses.replace(table, notes=read_notes(text, str(path)))


def read_measurements(path: str | Path) -> pd.DataFrame:
    """:func:`measurement_columns` as a DataFrame."""
    return measurement_columns(path).frame()


def _cells(values: Any, float_format: str) -> list[str]:
    """Text of a column's cells: floats formatted, NaN/None empty; a non-finite float is
    never written (empty: no value)."""
    array = np.asarray(values)
    if array.dtype.kind == "f":
        return [float_format % v if math.isfinite(v) else "" for v in array.tolist()]
    return ["" if v is None or (isinstance(v, float) and math.isnan(v)) else str(v)
            for v in array.tolist()]


WRITE_BLOCK = 20_000
"""Rows formatted at a time by :func:`write_table` (a million rows' text is never held)."""


def write_table(table: pd.DataFrame | Columns, path: str | Path | None,
                float_format: str = "%.12g", notes: dict[str, Any] | None = None) -> None:
    """Write a table as CSV (header, commas, ``\\n``) atomically; ``None``/``-``: stdout.
    ``notes`` become leading :data:`NOTE_PREFIX` lines (measurement tables)."""
    arrays = [np.asarray(table[c]) for c in table.columns]
    rows = len(arrays[0]) if arrays else 0
    with atomic_write(path) as fh:
        for line in note_lines(notes or {}):
            fh.write(line + "\n")
        writer = csv.writer(fh, lineterminator="\n")
        writer.writerow([str(c) for c in table.columns])
        for start in range(0, rows, WRITE_BLOCK):  # the text of a block of rows at a time
            writer.writerows(zip(*(_cells(a[start:start + WRITE_BLOCK], float_format)
                                   for a in arrays), strict=True))
