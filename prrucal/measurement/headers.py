"""A CSV header matched to the columns prrucal knows: case-insensitively (``SET`` is
``set``, ``Pose_ID`` is ``pose_id``), duplicates refused, a misspelled required column named."""

from __future__ import annotations

import difflib
from collections.abc import Sequence

from ..errors import PrrucalError

SIGMA_COLUMNS = ("sx", "sy", "sz")
"""Optional per-point 1-sigma columns (tracker frame, mm)."""
QUATERNION_COLUMNS = ("q0", "q1", "q2", "q3")
"""Optional orientation of a 6-D probe's rows (unit quaternion, scalar first, tracker frame;
:mod:`prrucal.measurement.orientation`)."""
KNOWN_COLUMNS = ("pose_id", "target", "d1", "d2", "d3", "x", "y", "z", "alpha", "beta",
                 "gamma", "set", "flag", "targets", "reachable", "status", "condition",
                 *SIGMA_COLUMNS, "source_name", "time", "temperature", "pressure", "humidity",
                 *QUATERNION_COLUMNS)
"""Column names prrucal reads or writes: matched in any case."""


def named_columns(header: list[str], line: int, path: str) -> list[int]:
    """Indices of named header columns; errors on duplicate names."""
    seen: dict[str, int] = {}
    named = []
    for j, name in enumerate(header):
        if not name:
            continue
        if name in seen:
            raise PrrucalError(f"duplicate column '{name}' (also column {seen[name] + 1})",
                               path, line, j + 1)
        seen[name] = j
        named.append(j)
    return named


def match_required(header: list[str], line: int, named: list[int],
                   required: Sequence[str], path: str) -> dict[int, str]:
    """Map header index → canonical name for the required columns (case-insensitive)."""
    found: dict[int, str] = {}
    missing = []
    for name in required:
        hits = [j for j in named if header[j].casefold() == name.casefold()]
        if len(hits) > 1:
            raise PrrucalError(f"duplicate column '{name}' (columns {hits[0] + 1} and "
                               f"{hits[1] + 1})", path, line, hits[1] + 1)
        if hits:
            found[hits[0]] = name
        else:
            missing.append(name)
    if missing:
        _raise_missing(header, line, [j for j in named if j not in found], missing, path)
    return found


def canonical_names(header: list[str], line: int, named: list[int],
                    canonical: dict[int, str], optional: Sequence[str], path: str) -> list[str]:
    """Every header name, a known one (required, optional or :data:`KNOWN_COLUMNS`) in its
    canonical spelling; two columns of one name in different case are refused."""
    known = {n.casefold(): n for n in (*KNOWN_COLUMNS, *optional)}
    names = [canonical.get(j) or known.get(header[j].casefold(), header[j])
             for j in range(len(header))]
    seen: dict[str, int] = {}
    for j in named:
        if names[j] in seen:
            raise PrrucalError(f"duplicate column '{names[j]}' (columns {seen[names[j]] + 1} "
                               f"and {j + 1}, in any case)", path, line, j + 1)
        seen[names[j]] = j
    return names


def _raise_missing(header: list[str], line: int, spare: list[int], missing: list[str],
                   path: str) -> None:
    """Error for missing columns, suggesting a misspelled present column if one is close."""
    spare_names = {header[j].casefold(): j for j in spare}
    for name in missing:
        close = difflib.get_close_matches(name.casefold(), list(spare_names), n=1, cutoff=0.6)
        if close:
            j = spare_names[close[0]]
            raise PrrucalError(f"missing column '{name}' (found '{header[j]}' — "
                               f"misspelled?)", path, line, j + 1)
    names = ", ".join(f"'{m}'" for m in missing)
    present = ", ".join(h for h in header if h) or "none"
    hint = ""
    if len([h for h in header if h]) == 1:
        hint = "; separate columns with commas, semicolons or tabs"
    plural = "s" if len(missing) > 1 else ""
    raise PrrucalError(f"missing column{plural} {names} (found: {present}){hint}", path,
                       line)
