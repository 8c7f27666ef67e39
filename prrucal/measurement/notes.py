"""The note lines a measurement table may open with: ``# KEY: {JSON object}`` (what
``import`` found about the file, e.g. ``drift``); other leading ``#`` lines are comments."""

from __future__ import annotations

import re
from typing import Any

from ..errors import PrrucalError

NOTE_PREFIX = "# "
"""A measurement table may open with lines ``# KEY: {JSON object}`` (what ``import`` found
about the file, e.g. ``drift``), read back into ``tables.Columns.notes``."""
_NOTE = re.compile(r"# ([A-Za-z_][A-Za-z0-9_]*): *(\{.*)")


def read_notes(text: str, path: str) -> dict[str, Any]:
    """The leading :data:`NOTE_PREFIX` lines of ``text``: key → parsed JSON value."""
    import json

    notes: dict[str, Any] = {}
    for number, line in enumerate(text.split("\n"), start=1):
        if not line.startswith("#"):
            if line.strip():
                break
            continue
        found = _NOTE.fullmatch(line.rstrip())
        if found is None:
            continue  # a comment
        try:
            notes[found.group(1)] = json.loads(found.group(2), parse_constant=_no_constant)
        except ValueError as exc:
            raise PrrucalError(f"unreadable note line: {exc}", path, number) from None
    return notes


def _no_constant(name: str) -> float:
    raise ValueError(f"{name} is not a number")


def note_lines(notes: dict[str, Any]) -> list[str]:
    """The :data:`NOTE_PREFIX` lines of ``notes`` (one compact JSON value each)."""
    import json

    return [f"{NOTE_PREFIX}{key}: {json.dumps(value, allow_nan=False, sort_keys=True)}"
            for key, value in notes.items()]
