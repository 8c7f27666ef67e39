"""Option values of the form ``key=NUMBER,key=NUMBER`` (e.g. ``range=0.005,angle=6``)."""

from __future__ import annotations

import math

from .errors import PrrucalError


def parse_fields(text: str, option: str, keys: tuple[str, ...], form: str,
                 example: str) -> dict[str, float]:
    """Every key of ``keys`` exactly once, each a positive finite number (keys: any case).

    ``form`` is the expected form for messages (``range=MM,angle=URAD``), ``example`` one.
    """
    fields: dict[str, float] = {}
    for part in text.split(","):
        key, sep, value = part.partition("=")
        key = key.strip().lower()
        if not sep or key not in keys or key in fields:
            raise PrrucalError(f"{option} '{text}': expected {form} (e.g. {example})")
        try:
            fields[key] = float(value)
        except ValueError:
            raise PrrucalError(f"{option} '{text}': '{value.strip()}' is not a number") from None
        if not (math.isfinite(fields[key]) and fields[key] > 0):
            raise PrrucalError(f"{option} '{text}': {key} must be a positive number")
    if set(fields) != set(keys):
        raise PrrucalError(f"{option} '{text}': give every field of {form}")
    return fields
