"""Option values of the form ``key=NUMBER,key=NUMBER`` (e.g. ``range=0.005,angle=6``)."""

from __future__ import annotations

import math
from typing import Any

from .errors import PrrucalError
from .io import DECIMAL_NUMBER
from .numbers import UNIT_RANGES


def parse_fields(text: str, option: str, keys: tuple[str, ...], form: str,
                 example: str) -> dict[str, float]:
    """Every key of ``keys`` exactly once, each a positive finite number (keys: any case)
    within the range of the unit ``form`` gives it (:data:`~prrucal.numbers.UNIT_RANGES`).

    ``form`` is the expected form for messages (``range=MM,angle=URAD``), ``example`` one.
    """
    units = dict(part.partition("=")[::2] for part in form.split(","))
    fields: dict[str, float] = {}
    for part in text.split(","):
        key, sep, value = part.partition("=")
        key = key.strip().lower()
        if not sep or key not in keys or key in fields:
            raise PrrucalError(f"{option} '{text}': expected {form} (e.g. {example})")
        if not DECIMAL_NUMBER.fullmatch(value.strip()):
            raise PrrucalError(f"{option} '{text}': '{value.strip()}' is not a number")
        fields[key] = float(value)
        if not (math.isfinite(fields[key]) and fields[key] > 0):
            raise PrrucalError(f"{option} '{text}': {key} must be a positive number")
        allowed = UNIT_RANGES.get(units.get(key, ""))
        if allowed is not None:
            allowed.check(fields[key], f"{option} {key}")
    if set(fields) != set(keys):
        raise PrrucalError(f"{option} '{text}': give every field of {form}")
    return fields


MAX_PATTERN = 200
"""Longest user regex (``import --pattern``) accepted, in characters."""


def _sre() -> Any:
    """CPython's regex parser (``re._parser``; ``sre_parse`` before Python 3.11)."""
    try:
        from re import _parser  # type: ignore[attr-defined]
    except ImportError:  # Python 3.10
        import sre_parse as _parser
    return _parser


def _repeats(items: Any, inside: bool) -> str | None:
    """The first construct of a parsed regex that can backtrack exponentially: a repeat or
    an alternation inside a repeat (``(a+)+``, ``(a|a)*``), or None."""
    sre = _sre()
    repeat = {sre.MAX_REPEAT, sre.MIN_REPEAT, getattr(sre, "POSSESSIVE_REPEAT", None)}
    for op, av in items:
        if op in repeat:
            _, high, body = av
            if inside and high > 1:
                return "a quantifier inside a quantified group"
            found = _repeats(body, inside or high > 1)
        elif op is sre.BRANCH:
            if inside:
                return "an alternation inside a quantified group"
            found = next((f for b in av[1] if (f := _repeats(b, inside))), None)
        elif op in (sre.SUBPATTERN, sre.ATOMIC_GROUP if hasattr(sre, "ATOMIC_GROUP") else None):
            found = _repeats(av[-1], inside)
        elif op in (sre.ASSERT, sre.ASSERT_NOT):
            found = _repeats(av[1], inside)
        else:
            found = None
        if found:
            return found
    return None


def safe_pattern(text: str, option: str = "--pattern") -> str:
    """``text`` if it is a regex that runs in time linear-ish in the name's length; refused
    when it can backtrack catastrophically (nested quantifiers, a quantified alternation) or
    is longer than :data:`MAX_PATTERN`."""
    import re

    sre = _sre()
    if len(text) > MAX_PATTERN:
        raise PrrucalError(f"{option}: {len(text)} characters; at most {MAX_PATTERN}")
    try:
        parsed = sre.parse(text)
    except re.error as exc:
        raise PrrucalError(f"{option} '{text}' is not a valid regex ({exc})") from None
    why = _repeats(parsed, False)
    if why:
        raise PrrucalError(f"{option} '{text}' has {why}, which can take exponential time "
                           "(catastrophic backtracking): refused; write it without nesting, "
                           r"e.g. '(?P<pose>[^_]+)_(?P<target>\w+)'")
    return text
