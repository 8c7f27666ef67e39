"""Text of a tracker export whatever its encoding (README: Tracker files, encodings).

In this order: a UTF-16 byte-order mark → UTF-16; a UTF-8 BOM or valid UTF-8 → UTF-8;
otherwise Windows-1252 (cp1252, what Windows tracker software writes, e.g. ``°C``), said in
the import report. A byte that cp1252 does not define either (0x81, 0x8D, 0x8F, 0x90, 0x9D)
is refused with its line and column. Newlines are normalised to ``\\n``.
"""

from __future__ import annotations

import codecs
from pathlib import Path

from ..errors import PrrucalError
from ..io import read_bytes

FALLBACK = "cp1252"


def _where(raw: bytes, offset: int) -> tuple[int, int]:
    """(line, column) of byte ``offset``, both 1-based (column in bytes)."""
    line = raw.count(b"\n", 0, offset) + 1
    return line, offset - (raw.rfind(b"\n", 0, offset) + 1) + 1


def decode(raw: bytes, path: str) -> tuple[str, str]:
    """(text, encoding name) of ``raw`` by the rule of the module docstring."""
    if raw.startswith((codecs.BOM_UTF16_LE, codecs.BOM_UTF16_BE)):
        try:
            text, name = raw.decode("utf-16"), "UTF-16"
        except UnicodeDecodeError as exc:
            raise PrrucalError(f"not UTF-16 text although it starts with a UTF-16 mark "
                               f"(byte {exc.start})", path) from None
    else:
        try:
            text = raw.decode("utf-8-sig")
            name = "UTF-8 (with BOM)" if raw.startswith(codecs.BOM_UTF8) else "UTF-8"
        except UnicodeDecodeError:
            try:
                text, name = raw.decode(FALLBACK), FALLBACK
            except UnicodeDecodeError as exc:
                line, column = _where(raw, exc.start)
                raise PrrucalError(f"byte 0x{raw[exc.start]:02X} is neither UTF-8 nor "
                                   f"{FALLBACK} text: save the export as UTF-8", path, line,
                                   column) from None
    return text.lstrip("\ufeff").replace("\r\n", "\n").replace("\r", "\n"), name


def read_any_text(path: str | Path) -> tuple[str, str]:
    """(text, encoding name) of a tracker export (see the module docstring)."""
    return decode(read_bytes(path), str(path))
