"""Vendor header spellings and carried columns (README: Tracker files).

Header names are read case-insensitively after removing a bracketed unit: ``X  [mm]``,
``X (m)`` → ``x`` in that unit (X, Y and Z must agree). Recognised besides the coordinates:

- ``Q0..Q3`` (a 6-D probe's orientation, e.g. Leica's T-Mac) → ``q0..q3``;
- ``U(95)`` (Leica's expanded uncertainty, k = 2 by GUM) → 1-sigma ``sx = sy = sz = U/2``;
  ``U(95) X``, ``U(95) Y``, ``U(95) Z`` per axis → ``sx, sy, sz = U/2``;
- ``Time Stamp``/``Timestamp``/``Time``/``Date Time`` → ``time``, written as ISO 8601 (a
  leading apostrophe, as Tracker Pilot writes ``'12.02.2025 16:38:29.120``, is dropped);
- ``Temperature`` (°C), ``Pressure`` (hPa or mbar), ``Humidity`` (%) → ``temperature``,
  ``pressure``, ``humidity``, carried into the measurement table;
- a ``Target`` column holding reflector types (``TMC 30-B #5320``, ``RRR 1.5in``) is Leica's
  reflector, not a point name → ``reflector``.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass
from datetime import datetime

import numpy as np

from ..errors import PrrucalError
from .sa_export import UNIT_WORDS
from .tables import QUATERNION_COLUMNS

_SUFFIX = re.compile(r"^(?P<name>.*?)\s*[\[(]\s*(?P<unit>[^\[\]()]*?)\s*[\])]\s*$")
_U95 = re.compile(r"^u\s*\(\s*95\s*\)$|^u95$")
_U95_AXIS = re.compile(r"^u\s*\(?\s*95\s*\)?\s*[-_ ]?\s*([xyz])$"
                       r"|^([xyz])\s*[-_ ]?\s*u\s*\(?\s*95\s*\)?$")
U95_COLUMNS = ("u95", "u95x", "u95y", "u95z")
"""Canonical names of Leica's expanded uncertainty: one for all axes, or one per axis."""
TIME_NAMES = {"time stamp", "timestamp", "time", "date time", "datetime", "date/time",
              "date_time", "time_stamp"}
ENVIRONMENT = {"temperature": ("temperature", "temp", "air temperature"),
               "pressure": ("pressure", "air pressure"),
               "humidity": ("humidity", "relative humidity", "rh")}
ENV_UNITS = {"temperature": {"", "°c", "c", "degc", "deg c"},
             "pressure": {"", "hpa", "mbar"}, "humidity": {"", "%", "%rh"}}
ENV_SHOWN = {"temperature": "°C", "pressure": "hPa", "humidity": "%"}
REFLECTOR = re.compile(r"#\s*\d+|\b(?:RRR|CCR|TBR|TMC|BRR|SMR|CER|RFI)\b", re.IGNORECASE)
TIME_FORMATS = ("%Y-%m-%d %H:%M:%S.%f", "%Y-%m-%d %H:%M:%S", "%Y-%m-%dT%H:%M:%S.%f",
                "%Y-%m-%dT%H:%M:%S", "%Y/%m/%d %H:%M:%S.%f", "%Y/%m/%d %H:%M:%S",
                "%m/%d/%y %H:%M:%S", "%m/%d/%Y %H:%M:%S",
                "%d.%m.%Y %H:%M:%S.%f", "%d.%m.%Y %H:%M:%S", "%d.%m.%y %H:%M:%S",
                "%m/%d/%Y %I:%M:%S %p",
                "%H:%M:%S.%f", "%H:%M:%S")
"""Time stamp layouts tried in order; slashed dates are month/day/year (SA's US default)."""


@dataclass
class Header:
    """A header row read: canonical names and what they say."""

    names: list[str]
    unit: str | None = None


def _canonical(name: str) -> tuple[str, str]:
    """(canonical name, bracketed unit or '') of one header field."""
    folded = " ".join(name.split()).casefold()
    unit = ""
    m = _SUFFIX.match(folded)
    if m and not _U95.match(folded) and not _U95_AXIS.match(folded):
        folded, unit = m["name"].strip(), m["unit"].strip()
    if _U95.match(folded.replace(" ", "")) or _U95.match(folded):
        return "u95", unit
    axis = _U95_AXIS.match(folded)
    if axis:
        return f"u95{axis[1] or axis[2]}", unit
    if folded in TIME_NAMES:
        return "time", unit
    for key, words in ENVIRONMENT.items():
        if folded in words:
            return key, unit
    if folded in ("x", "y", "z", *QUATERNION_COLUMNS):
        return folded, unit
    raw = _SUFFIX.match(name.strip()) if unit else None
    return (raw["name"].strip() if raw else name.strip()), unit


def read_header(fields: Sequence[str], path: str, line: int) -> Header:
    """Canonical names of a header row; the length unit of bracketed X Y Z."""
    out = Header([])
    units = {}
    for j, raw in enumerate(fields, start=1):
        name, unit = _canonical(raw)
        if name in ("x", "y", "z") and unit:
            word = UNIT_WORDS.get(unit)
            if word is None:
                raise PrrucalError(f"unknown length unit '{unit}' in column '{raw.strip()}'",
                                   path, line, j)
            units[name] = (word, j)
        elif name in ENV_UNITS and unit.casefold() not in ENV_UNITS[name]:
            raise PrrucalError(f"column '{raw.strip()}': prrucal reads {name} in "
                               f"{ENV_SHOWN[name]}, not {unit}", path, line, j)
        out.names.append(name)
    if len({u for u, _ in units.values()}) > 1:
        j = max(j for _, j in units.values())
        raise PrrucalError("X, Y and Z are in different units", path, line, j)
    if units:
        out.unit = next(iter(units.values()))[0]
    return out


def is_reflector(values: Sequence[str]) -> bool:
    """Do a ``Target`` column's cells name reflector types rather than points?"""
    filled = [v for v in values if v.strip()]
    return bool(filled) and all(REFLECTOR.search(v) for v in filled)


def iso_times(values: Sequence[str], path: str, lines: Sequence[int], column: int | None
              ) -> tuple[list[str], str]:
    """ISO 8601 text of time stamps (empty stays empty) and the layout read, by the first of
    :data:`TIME_FORMATS` that reads every cell; error at the first cell none reads."""
    cells = [" ".join(v.split()).lstrip("'") for v in values]  # Excel's text apostrophe
    filled = [c for c in cells if c]
    for fmt in TIME_FORMATS:
        try:
            parsed = {c: datetime.strptime(c, fmt) for c in set(filled)}
        except ValueError:
            continue
        date = "%Y" in fmt or "%y" in fmt
        shown = [parsed[c].isoformat() if date else parsed[c].time().isoformat() if c else ""
                 for c in cells]
        return [s if c else "" for s, c in zip(shown, cells, strict=True)], fmt
    bad = next((i for i, c in enumerate(cells)
                if c and not any(_reads(c, f) for f in TIME_FORMATS)), cells.index(filled[0]))
    raise PrrucalError(f"time stamp {cells[bad]!r} is not a date and time prrucal reads "
                       "(e.g. 2025-02-12 16:38:29)", path, lines[bad], column)


def _reads(text: str, fmt: str) -> bool:
    try:
        datetime.strptime(text, fmt)
    except ValueError:
        return False
    return True


def hours(iso: Sequence[str]) -> np.ndarray:
    """Hours since the first time stamp (NaN where empty) of ISO 8601 texts."""
    stamps = [None if not t else datetime.fromisoformat(t if "T" in t else f"2000-01-01T{t}")
              for t in iso]
    first = next((s for s in stamps if s is not None), None)
    return np.array([np.nan if s is None or first is None else
                     (s - first).total_seconds() / 3600 for s in stamps])
