"""SpatialAnalyzer ASCII point exports as SA writes them (README): no column-header row.

What SA's export dialog can put in the file, and how it is read:

- ``//`` comment lines (SA version and working frame; axis comments such as
  ``// Cartesian, X Y Z, mm``; sometimes a column list such as
  ``// Collection, Group, Target, X, Y, Z, Ux, Uy, Uz``). An axis comment naming a length
  unit gives the file's unit (:func:`read_comments`); a cylindrical or spherical export is
  refused. A column list fixes the number of name fields and where ``Ux, Uy, Uz`` are.
- each data line: 1 to 3 name fields (Collection Group Target, Group Target, Target), then
  X Y Z, then anything (tolerances, uncertainties, time stamps with spaces or slashes,
  offsets, comments), all ignored unless a column list names ``Ux Uy Uz`` (or ``sx sy sz``).
- separator: semicolon, comma (spaces around either allowed) or white space, the same on
  every line; a line with a semicolon that splits it into names and three numbers is
  semicolon-separated; a line with a comma is comma-separated unless only white space
  splits it into names and three numbers (a comment holding a comma).
- numbers fixed or scientific (``1.5``, ``-1.234567890123E+03``).

The number of name fields is the one (1, 2 or 3) for which the most lines have three
numbers after it; on a tie (names that look like numbers, e.g. SA's auto-numbered targets
``1``, ``2``, or trailing numbers) the one whose last name field is one of robot.yaml's
names on most lines, then the fewest. A column list settles it. Every line must have three
numbers there, so a line with two numbers, a name holding the separator or a line with a
different layout is an error naming its line. :func:`name_counts` lists every count that
fits all lines (0 to 3: no names at all is a layout too), for ``import`` to try each against
the geometry.
"""

from __future__ import annotations

import math
import re
from collections.abc import Collection, Sequence
from dataclasses import dataclass

import numpy as np

from ..errors import PrrucalError
from ..io import DECIMAL_NUMBER

COMMENT = "//"
MAX_NAMES = 3
NAME_WORDS = {"collection", "group", "target", "point", "name", "point name", "target name",
              "pointname", "id", "point id", "label"}
"""Column-list words that may precede X (the name fields)."""
SIGMA_WORDS = (("ux", "uy", "uz"), ("sx", "sy", "sz"))
UNIT_WORDS = {
    "mm": "mm", "millimeter": "mm", "millimeters": "mm", "millimetre": "mm",
    "millimetres": "mm", "cm": "cm", "centimeter": "cm", "centimeters": "cm",
    "centimetre": "cm", "centimetres": "cm", "m": "m", "meter": "m", "meters": "m",
    "metre": "m", "metres": "m", "in": "in", "inch": "in", "inches": "in", "ft": "ft",
    "foot": "ft", "feet": "ft", "yd": "yd", "yard": "yd", "yards": "yd", "um": "um",
    "micron": "um", "microns": "um",
}
_NOT_CARTESIAN = re.compile(r"\b(cylindric\w*|spheric\w*|theta|phi)\b", re.IGNORECASE)
_AXIS = re.compile(r"\b(cartesian|units?|x\W+y\W+z)\b", re.IGNORECASE)
_BRACKETS = re.compile(r"\s*[(\[][^()\[\]]*[)\]]")
"""A bracketed suffix such as ``(mm)`` in ``X (mm)``."""


@dataclass
class Columns:
    """A column list: how many name fields precede X, and the offsets of Ux Uy Uz from X."""

    names: int
    sigma_offsets: tuple[int, int, int] | None
    line: int | None
    """The comment line it came from (None: given on the command line)."""


@dataclass
class Comments:
    """What the ``//`` lines say."""

    unit: str | None = None
    unit_line: int | None = None
    columns: Columns | None = None


def _tokens(text: str) -> list[str]:
    """Comma-separated (or, without commas, white-space separated) words, lower case."""
    text = text.strip()
    if ":" in text.split(",")[0]:
        head, _, rest = text.partition(":")
        text = rest if head.strip().casefold() in ("columns", "fields", "format") else text
    text = _BRACKETS.sub("", text)
    if "," in text:
        return [" ".join(p.split()).casefold() for p in text.split(",") if p.strip()]
    words = text.casefold().split()
    out: list[str] = []
    for w in words:  # "Point Name", "Point ID": one column
        if out and f"{out[-1]} {w}" in NAME_WORDS:
            out[-1] = f"{out[-1]} {w}"
        else:
            out.append(w)
    return out


def parse_columns(text: str, line: int | None = None, path: str | None = None,
                  strict: bool = False) -> Columns | None:
    """A column list (``Group, Target, X, Y, Z, Ux, Uy, Uz, …``), or None if ``text`` is not
    one (``strict``: an error instead)."""
    tokens = _tokens(text)
    at = [i for i in range(len(tokens) - 2) if tokens[i:i + 3] == ["x", "y", "z"]]
    names = tokens[:at[0]] if at else []
    if not at or not 1 <= len(names) <= MAX_NAMES or not set(names) <= NAME_WORDS:
        if strict:
            raise PrrucalError(f"column list {text!r}: expected 1 to {MAX_NAMES} name columns "
                               f"({', '.join(sorted(NAME_WORDS))}) then X, Y, Z", path, line)
        return None
    sigma = None
    for words in SIGMA_WORDS:
        if all(w in tokens for w in words):
            sigma = tuple(tokens.index(w) - at[0] for w in words)
    return Columns(len(names), sigma, line)


def _unit_in(text: str) -> str | None:
    """The length unit an axis or units comment names, if any: a comma-separated field that
    is a unit word, or ends with one (``Units: mm``, ``X Y Z in inches``), or one in
    brackets (``X (mm)``)."""
    fields = re.split(r"[,;]", text) + re.findall(r"[(\[]\s*(\w+)\s*[)\]]", text)
    for f in fields:
        words = re.split(r"[\s:=]+", f.strip().strip("()[]").strip())
        for word in {f.strip().casefold(), words[-1].casefold()}:
            if word in UNIT_WORDS:
                return UNIT_WORDS[word]
    return None


def read_comments(lines: Sequence[str], path: str) -> Comments:
    """Unit and column list from the ``//`` lines; error for non-Cartesian coordinates or
    two different units."""
    out = Comments()
    for number, raw in enumerate(lines, start=1):
        stripped = raw.strip()
        if not stripped.startswith(COMMENT):
            continue
        text = stripped[len(COMMENT):]
        word = _NOT_CARTESIAN.search(text)
        if word:
            raise PrrucalError(f"not a Cartesian export ('{word[1]}'): prrucal reads X Y Z "
                               "only; export the points again with the Cartesian coordinate "
                               "system", path, number)
        columns = parse_columns(text, number, path)
        if columns is not None and out.columns is None:
            out.columns = columns
        unit = _unit_in(text) if columns is not None or _AXIS.search(text) else None
        if unit is not None and out.unit is not None and unit != out.unit:
            raise PrrucalError(f"the comments name two units, {out.unit} (line "
                               f"{out.unit_line}) and {unit}", path, number)
        if unit is not None:
            out.unit, out.unit_line = unit, number
    return out


def _is_number(text: str) -> bool:
    try:  # float() first: names fail it fast; it also takes '1_0' and 'nan', the regex not
        value = float(text)
    except ValueError:
        return False
    return math.isfinite(value) and DECIMAL_NUMBER.fullmatch(text) is not None


def _xyz_start(fields: list[str], limit: int = MAX_NAMES) -> int | None:
    """The first index (up to ``limit``) where three numbers follow, else None."""
    for k in range(min(limit, len(fields) - 3) + 1):
        if all(_is_number(f) for f in fields[k:k + 3]):
            return k
    return None


def _fields(line: str, sep: str | None) -> list[str]:
    """Fields split at ``sep`` (None: any white space), stripped of spaces and quotes."""
    return [f.strip().strip('"').strip() for f in line.split(sep)]


def split_line(line: str) -> tuple[str, list[str]]:
    """(separator, fields): commas if the line has any, unless only white space gives names
    then three numbers (a comment with a comma in a white-space export); white space
    otherwise, split at tabs alone when that gives names then three numbers (names with
    spaces in a tab-separated file); semicolons first when they give names then three
    numbers. The separator returned is ``;``, ``,`` or `` ``."""
    if ";" in line:
        fields = _fields(line, ";")
        if _xyz_start(fields) is not None:
            return ";", fields
    if "," in line:
        fields = _fields(line, ",")
        if _xyz_start(fields) is not None or _xyz_start(_fields(line, None)) is None:
            return ",", fields
    spaced = _fields(line, None)
    if "\t" in line:
        fields = _fields(line, "\t")
        if _xyz_start(fields) is not None:
            return " ", fields
    return " ", spaced


def has_number(line: str) -> bool:
    """Does any comma- or white-space-separated field of ``line`` hold a number?"""
    return any(_is_number(f) for sep in (",", ";", None) for f in _fields(line, sep))


def is_data_line(line: str) -> bool:
    """Does ``line`` hold (names and) three numbers, as an SA data line does?"""
    return _xyz_start(split_line(line)[1]) is not None


@dataclass
class Rows:
    """The data lines of a headerless export, in file units."""

    names: list[tuple[str, ...]]
    """Per line: the name fields (1 to 3)."""
    xyz: np.ndarray
    sigmas: np.ndarray | None
    """(M, 3) Ux Uy Uz where a column list names them (NaN where empty), else None."""
    lines: list[int]
    name_count: int
    tails: list[list[str]]
    """Per line: the fields after X Y Z (time stamps, tolerances…)."""


@dataclass
class DataLines:
    """The data lines of a headerless export, split once."""

    numbers: list[int]
    """File line numbers."""
    split: list[list[str]]
    sep: str
    numeric: np.ndarray
    """(M, MAX_NAMES + 3) bool: is field j of the line a number (False past its end)."""

    def valid(self, k: int) -> np.ndarray:
        """(M,) are there three numbers after ``k`` name fields?"""
        return self.numeric[:, k:k + 3].all(axis=1)


def _last_name(fields: list[str], k: int) -> str:
    """The target part of ``k`` name fields (a single name split at its last ``_`` or ``.``)."""
    return fields[k - 1] if k > 1 else re.split(r"[_.]", fields[0])[-1]


def _name_count(data: DataLines, columns: Columns | None, path: str,
                known: Collection[str]) -> int:
    """Number of name fields: the best-supported layout (several: the one whose last name
    field is a ``known`` name on most lines, then the fewest), or the column list's if every
    line fits it (else an error at the list)."""
    split = data.split
    support = [int(data.valid(k).sum()) for k in range(MAX_NAMES + 1)]
    best = max(support[1:])
    found = 0 if best == 0 and support[0] else 1 + support[1:].index(best)
    if not any(support):  # no line fits: its leading names, for the error message
        found = min(max(next((j for j, f in enumerate(split[0]) if _is_number(f)),
                             len(split[0])), 1), MAX_NAMES)
    elif found and known:
        tied = [k for k in range(1, MAX_NAMES + 1) if support[k] == best]
        hits = [sum(ok and _last_name(f, k) in known
                    for f, ok in zip(split, data.valid(k).tolist(), strict=True)) for k in tied]
        found = tied[hits.index(max(hits))]
    if columns is None or columns.names == found:
        return found
    if support[columns.names] == len(split):
        return columns.names
    where = "--columns" if columns.line is None else "the column list"
    raise PrrucalError(f"{where} gives {columns.names} name field(s) before X Y Z, the data "
                       f"lines have {found}", path, columns.line)


SEPARATOR_WORDS = {" ": "white space", ",": "commas", ";": "semicolons"}


def _layout_error(fields: list[str], k: int, sep: str) -> str:
    """Why a line does not have ``k`` name fields then X Y Z."""
    where = SEPARATOR_WORDS[sep]
    start = _xyz_start(fields, len(fields))
    if start is None:
        numbers = sum(_is_number(f) for f in fields[k:k + 3])
        return (f"expected {k} name field(s) then three numbers X Y Z (separated by {where}); "
                f"found {numbers} number(s) there")
    return (f"{start} name field(s) before X Y Z where the other lines have {k}: does a "
            f"name contain the separator ({where})?")


def data_lines(lines: Sequence[str], path: str) -> DataLines:
    """Line numbers, fields and the separator of the data lines (one separator for all),
    and which of their leading fields are numbers."""
    numbers, split, seps = [], [], []
    for number, raw in enumerate(lines, start=1):
        stripped = raw.strip()
        if not stripped or stripped.startswith(COMMENT):
            continue
        sep, fields = split_line(stripped)
        numbers.append(number)
        split.append(fields)
        seps.append(sep)
    if not split:
        raise PrrucalError("no data lines (only comments)", path)
    for number, sep in zip(numbers, seps, strict=True):
        if sep != seps[0]:
            raise PrrucalError(f"mixed separators: this line is not split like line "
                               f"{numbers[0]} ({SEPARATOR_WORDS[seps[0]]})", path, number)
    width = MAX_NAMES + 3
    numeric = np.array([[_is_number(f) for f in fields[:width]]
                        + [False] * (width - len(fields)) for fields in split], dtype=bool)
    return DataLines(numbers, split, seps[0], numeric.reshape(len(split), width))


def name_counts(lines: Sequence[str], path: str, columns: Columns | None = None,
                known: Collection[str] = (), data: DataLines | None = None) -> list[int]:
    """The numbers of name fields to try: the best-supported first (module docstring), then
    every other count (0 to 3) after which all lines have three numbers; a column list
    allows its own only. ``data``: the lines already split (:func:`data_lines`)."""
    data = data or data_lines(lines, path)
    best = _name_count(data, columns, path, known)
    if columns is not None:
        return [best]
    return [best] + [k for k in range(MAX_NAMES + 1) if k != best and data.valid(k).all()]


def read_rows(lines: Sequence[str], path: str, columns: Columns | None = None,
              known: Collection[str] = (), count: int | None = None,
              data: DataLines | None = None) -> Rows:
    """Parse the data lines (blank and ``//`` lines skipped) of a headerless export;
    ``known`` target names settle the number of name fields when names look like numbers;
    ``count`` forces it (0: no names); ``data``: the lines already split."""
    data = data or data_lines(lines, path)
    numbers, split, sep = data.numbers, data.split, data.sep
    k = _name_count(data, columns, path, known) if count is None else count
    bad = np.flatnonzero(~data.valid(k))
    if bad.size:
        fields = split[bad[0]]
        raise PrrucalError(_layout_error(fields, k, sep), path, numbers[bad[0]],
                           min(k, len(fields)) + 1)
    xyz = np.array([fields[k:k + 3] for fields in split], dtype=float).reshape(-1, 3)
    sigmas = None
    if columns is not None and columns.sigma_offsets is not None:
        sigmas = _sigmas(split, numbers, k, columns.sigma_offsets, path)
    return Rows([tuple(f[:k]) for f in split], xyz, sigmas, numbers, k,
                [f[k + 3:] for f in split])


def _sigmas(split: list[list[str]], numbers: list[int], k: int,
            offsets: tuple[int, int, int], path: str) -> np.ndarray:
    """Ux Uy Uz at ``k + offset``: numbers > 0, NaN where the field is empty or absent."""
    out = np.full((len(split), 3), np.nan)
    for i, (fields, number) in enumerate(zip(split, numbers, strict=True)):
        for a, off in enumerate(offsets):
            j = k + off
            text = fields[j] if j < len(fields) else ""
            if not text:
                continue
            if not _is_number(text) or float(text) <= 0:
                raise PrrucalError(f"{text!r} is not an uncertainty (a number > 0) in the "
                                   f"{'xyz'[a]} uncertainty field", path, number, j + 1)
            out[i, a] = float(text)
    return out
