"""The project's CSV tables (README: File formats): strict reading with located errors, and writing.

Every reader raises :class:`PrrucalError` with ``file:line:column`` (1-based; the header is
line 1 unless preceded by blank or ``//`` lines) and never lets a csv/pandas/numpy error out.

Conventions shared by all tables:

- the separator is detected from the header line: comma, semicolon or tab;
- header names and cells are stripped of surrounding whitespace; required columns are matched
  case-insensitively and renamed to their canonical spelling; extra columns are kept as text;
- ``pose_id`` and ``target`` stay text (``007`` stays ``007``); a ``pose_id`` spelled ``base``
  or ``base-<tag>`` in any case is a reserved base-reference set and becomes lower case;
- rows whose fields are all blank are skipped; trailing blank fields beyond the header and
  columns with neither a name nor data (a trailing separator) are ignored.

The returned DataFrame carries ``attrs``: ``path``, ``lines`` (:class:`LineNumbers`, the file
line of each row), ``columns`` (name → 1-based column number) and ``header_line``.
"""

from __future__ import annotations

import csv
import difflib
import io as _io
import math
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from ..errors import PrrucalError
from ..io import atomic_write, read_text
from ..model.robot import base_set

SIGMA_COLUMNS = ("sx", "sy", "sz")
"""Optional per-point 1-sigma columns (tracker frame, mm)."""
STRING_COLUMNS = ("pose_id", "target")
SEPARATORS = (",", ";", "\t")
NUMBER = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?", re.ASCII)
_NONFINITE = re.compile(r"[+-]?(?:nan|inf|infinity)", re.IGNORECASE)
_DECIMAL_COMMA = re.compile(r"[+-]?\d*,\d+")

AllowEmpty = Callable[[dict[str, str], str], bool]
"""``allow_empty(row, column)``: may this numeric cell be empty? ``row`` maps names → text."""


class LineNumbers(tuple):
    """The file line of each row: immutable, so ``DataFrame.attrs`` copies it for free."""

    __slots__ = ()

    def __deepcopy__(self, memo: dict) -> LineNumbers:
        return self


@dataclass
class _Raw:
    """Split text: header fields, the data rows' (first) physical line numbers and their
    fields, by row (csv module) or, where every line has one field per header field, by
    column (stripped)."""

    header: list[str]
    header_line: int
    lines: list[int]
    rows: list[list[str]] | None = None
    columns: list[list[str]] | None = None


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
    flat = sep.join(data).split(sep) if data else []
    columns = [flat[j::len(header)] for j in range(len(header))]
    if not (text.isascii() and not any(c in text for c in _BLANKS if c != sep)):
        columns = [[f.strip() for f in col] for col in columns]
    return _Raw([h.strip() for h in header], body[0] + 1, [i + 1 for i in body[1:]],
                columns=columns)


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


def _check_header(raw: _Raw, path: str) -> list[int]:
    """Indices of named header columns; errors on duplicate names."""
    seen: dict[str, int] = {}
    named = []
    for j, name in enumerate(raw.header):
        if not name:
            continue
        if name in seen:
            raise PrrucalError(f"duplicate column '{name}' (also column {seen[name] + 1})",
                               path, raw.header_line, j + 1)
        seen[name] = j
        named.append(j)
    return named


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
    for j, field in enumerate(row):
        if j not in named and field.strip():
            raise PrrucalError(f"value {_show(field.strip())} in a column without a name",
                               path, line, j + 1)
    return [f.strip() for f in row]


def _match_required(raw: _Raw, named: list[int], required: Sequence[str],
                    path: str) -> dict[int, str]:
    """Map header index → canonical name for the required columns (case-insensitive)."""
    found: dict[int, str] = {}
    missing = []
    for name in required:
        hits = [j for j in named if raw.header[j].casefold() == name.casefold()]
        if len(hits) > 1:
            raise PrrucalError(f"duplicate column '{name}' (columns {hits[0] + 1} and "
                               f"{hits[1] + 1})", path, raw.header_line, hits[1] + 1)
        if hits:
            found[hits[0]] = name
        else:
            missing.append(name)
    if missing:
        _raise_missing(raw, [j for j in named if j not in found], missing, path)
    return found


def _raise_missing(raw: _Raw, spare: list[int], missing: list[str], path: str) -> None:
    """Error for missing columns, suggesting a misspelled present column if one is close."""
    spare_names = {raw.header[j].casefold(): j for j in spare}
    for name in missing:
        close = difflib.get_close_matches(name.casefold(), list(spare_names), n=1, cutoff=0.6)
        if close:
            j = spare_names[close[0]]
            raise PrrucalError(f"missing column '{name}' (found '{raw.header[j]}' — "
                               f"misspelled?)", path, raw.header_line, j + 1)
    names = ", ".join(f"'{m}'" for m in missing)
    present = ", ".join(h for h in raw.header if h) or "none"
    hint = ""
    if len([h for h in raw.header if h]) == 1:
        hint = "; separate columns with commas, semicolons or tabs"
    plural = "s" if len(missing) > 1 else ""
    raise PrrucalError(f"missing column{plural} {names} (found: {present}){hint}", path,
                       raw.header_line)


def _bad_number(text: str, name: str) -> str:
    """Why ``text`` is not acceptable in numeric column ``name``."""
    if _NONFINITE.fullmatch(text):
        return f"{_show(text)} in numeric column '{name}' is not a finite number"
    if NUMBER.fullmatch(text):
        return f"{_show(text)} in numeric column '{name}' is out of range"
    hint = " (decimal comma? use a point)" if _DECIMAL_COMMA.fullmatch(text) else ""
    return f"{_show(text)} in numeric column '{name}' is not a number{hint}"


def _numbers(values: list[str], name: str, column: int, ctx: _Context) -> np.ndarray:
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
        value = float(text) if NUMBER.fullmatch(text) else math.nan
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


def read_table(
    path: str | Path,
    required: Sequence[str],
    numeric: Sequence[str] = (),
    key: Sequence[str] | None = None,
    optional_numeric: Sequence[str] = (),
    allow_empty: AllowEmpty | None = None,
    *,
    text: str | None = None,
    skip_prefix: str | None = None,
) -> pd.DataFrame:
    """Read a CSV table strictly (see the module docstring for the rules).

    ``required`` columns must be present; ``numeric`` (a subset) and any present
    ``optional_numeric`` columns are converted to finite floats (empty only where
    ``allow_empty(row, column)`` says so → NaN); ``key`` columns must be unique together.
    ``text`` is the file's content if already read; ``skip_prefix`` skips leading comment
    lines (``//`` for SpatialAnalyzer exports).
    """
    path = str(path)
    raw = _split(read_text(path) if text is None else text, path, skip_prefix)
    named = _check_header(raw, path)
    canonical = _match_required(raw, named, required, path)
    names = [canonical.get(j, raw.header[j]) for j in range(len(raw.header))]
    if not raw.lines:
        raise PrrucalError("no data rows (the file has only a header)", path, raw.header_line)
    named_set = set(named)
    columns = raw.columns
    if columns is None or len(named) < len(raw.header):  # by row: counts, unnamed columns
        rows = raw.rows if raw.rows is not None else [list(r) for r in zip(*columns)]
        columns = list(map(list, zip(*[_fit_row(r, raw, named_set, line, path)
                                        for r, line in zip(rows, raw.lines, strict=True)])))
    ctx = _Context(path, names, columns, raw.lines, allow_empty)
    to_float = set(numeric) | (set(optional_numeric) & set(names))
    data: dict[str, object] = {}
    for j in named:
        convert = _numbers if names[j] in to_float else _texts
        data[names[j]] = convert(columns[j], names[j], j + 1, ctx)
    df = pd.DataFrame(data)
    df.attrs.update(path=path, lines=LineNumbers(raw.lines), header_line=raw.header_line,
                    columns={names[j]: j + 1 for j in named})
    if key:
        check_unique(df, key, path)
    return df


def row_lines(df: pd.DataFrame) -> list[int]:
    """The file line of each row (``attrs['lines']``), or row number + 1 if unknown."""
    lines = df.attrs.get("lines")
    if lines is None or len(lines) != len(df):
        return list(range(2, len(df) + 2))
    return list(lines)


def column_number(df: pd.DataFrame, name: str) -> int | None:
    """The 1-based file column of ``name``, if known."""
    return df.attrs.get("columns", {}).get(name)


def check_unique(df: pd.DataFrame, key: Sequence[str], path: str | Path) -> None:
    """Error naming both lines if two rows share the same ``key`` values."""
    dup = np.flatnonzero(df.duplicated(subset=list(key), keep=False).to_numpy())
    if not dup.size:
        return
    lines = np.asarray(row_lines(df))[dup].tolist()
    seen: dict[tuple, int] = {}
    values = zip(*(df[k].to_numpy()[dup].tolist() for k in key), strict=True)
    for line, value in zip(lines, values, strict=True):
        if value in seen:
            label = key[0] if len(key) == 1 else "(" + ", ".join(key) + ")"
            shown = repr(value[0]) if len(key) == 1 else repr(value)
            raise PrrucalError(f"duplicate {label} {shown}: also on line {seen[value]}",
                               path, line, column_number(df, key[0]))
        seen[value] = line


def _no_base(df: pd.DataFrame, path: str | Path) -> pd.DataFrame:
    """Error if a pose table uses a reserved pose_id ``base`` or ``base-<tag>``."""
    hits = np.flatnonzero(is_base(df["pose_id"].tolist()))
    if hits.size:
        pid = df["pose_id"].iloc[hits[0]]
        raise PrrucalError(f"pose_id '{pid}' is reserved for base-reference rows", path,
                           row_lines(df)[hits[0]], column_number(df, "pose_id"))
    return df


def read_poses(path: str | Path) -> pd.DataFrame:
    """Poses CSV: ``pose_id,z,alpha,beta`` (mm, deg); extra columns (e.g. ``set``) kept."""
    df = read_table(path, ["pose_id", "z", "alpha", "beta"], ["z", "alpha", "beta"],
                    key=["pose_id"])
    return _no_base(df, path)


def read_setpoints(path: str | Path) -> pd.DataFrame:
    """Setpoints CSV: ``pose_id,d1,d2,d3`` (mm); ``x,y,gamma`` from ``ik`` read as numbers.

    Rows that ``ik`` marked ``reachable=false`` may have empty values (they stay NaN).
    """
    df = read_table(path, ["pose_id", "d1", "d2", "d3"], ["d1", "d2", "d3"],
                    key=["pose_id"], optional_numeric=["x", "y", "gamma"],
                    allow_empty=_unreachable_empty)
    return _no_base(df, path)


def _unreachable_empty(row: dict[str, str], column: str) -> bool:
    return row.get("reachable", "").strip().casefold() == "false"


def _base_actuators_empty(row: dict[str, str], column: str) -> bool:
    if column in SIGMA_COLUMNS:
        return True
    return column in ("d1", "d2", "d3") and base_set(row.get("pose_id", "")) is not None


MEASUREMENT_COLUMNS = ["pose_id", "target", "d1", "d2", "d3", "x", "y", "z"]


def read_measurements(path: str | Path) -> pd.DataFrame:
    """Measurement CSV: ``pose_id,target,d1,d2,d3,x,y,z``; base-reference rows (``base``,
    ``base-<tag>``) have empty d1..d3; optional ``sx,sy,sz`` (mm, empty where unknown)."""
    return read_table(path, MEASUREMENT_COLUMNS, MEASUREMENT_COLUMNS[2:],
                      key=["pose_id", "target"], optional_numeric=SIGMA_COLUMNS,
                      allow_empty=_base_actuators_empty)


def _cells(series: pd.Series, float_format: str) -> list[str]:
    """Text of a column's cells: floats formatted, NaN/None empty."""
    if pd.api.types.is_float_dtype(series.dtype):
        return ["" if math.isnan(v) else float_format % v for v in series.tolist()]
    return ["" if v is None or (isinstance(v, float) and math.isnan(v)) else str(v)
            for v in series.tolist()]


def write_table(df: pd.DataFrame, path: str | Path | None, float_format: str = "%.12g") -> None:
    """Write ``df`` as CSV (header, commas, ``\\n``) atomically; ``None``/``-``: stdout."""
    columns = [_cells(df[c], float_format) for c in df.columns]
    with atomic_write(path) as fh:
        writer = csv.writer(fh, lineterminator="\n")
        writer.writerow([str(c) for c in df.columns])
        writer.writerows(zip(*columns, strict=True))
