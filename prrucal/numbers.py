"""The number policy: every number prrucal reads, from a file or an option, is finite and
within a documented physical range (docs/trust.md, "Numbers"), checked where it is read and
the place named. Nothing that is not a number (inf, NaN, 1e308, a subnormal 1e-320) gets
into a computation, so none is ever written.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass
from typing import Any

from .errors import PrrucalError

TINY = sys.float_info.min
"""Smallest normal float (2.2e-308): a non-zero number below it in size (a subnormal such as
1e-320) means nothing in any unit and is refused."""


@dataclass(frozen=True)
class Range:
    """A closed interval ``[low, high]`` in ``unit``; ``zero``: 0 is accepted as well."""

    what: str
    low: float
    high: float
    unit: str
    zero: bool = False

    def problem(self, value: float) -> str | None:
        """Why ``value`` is not acceptable, or None."""
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            return f"{value!r} is not a number"
        if not math.isfinite(value):
            return f"{value:g} is not a finite number"
        if value != 0 and abs(value) < TINY:
            return f"{value:g} is too small to be a number (a subnormal float)"
        if self.zero and value == 0:
            return None
        if value <= 0 < self.low:
            return f"{value:g} is not a positive number ({self.what}: {self.span()})"
        if not self.low <= value <= self.high:
            return f"{value:g} is outside {self.span()} ({self.what})"
        return None

    def span(self) -> str:
        """The interval as text, e.g. ``1e-06..10 mm``."""
        return f"{self.low:g}..{self.high:g} {self.unit}".rstrip()

    def check(self, value: float, name: str, path: str | None = None,
              line: int | None = None, column: int | None = None) -> float:
        """``value`` as a float, or a :class:`PrrucalError` naming ``name`` (and the place)."""
        why = self.problem(value)
        if why is not None:
            raise PrrucalError(f"{name}: {why}", path, line, column)
        return float(value)

    def first_bad(self, values: Any) -> int | None:
        """Index of the first element of an array that :meth:`problem` refuses, or None
        (NaN, an empty cell, is left to the reader)."""
        import numpy as np

        a = np.asarray(values, dtype=float).ravel()
        size = np.abs(a)
        bad = np.isinf(a) | ((size < TINY) & (a != 0))
        inside = (a >= self.low) & (a <= self.high)
        bad |= ~np.isnan(a) & ~inside & ~(self.zero & (a == 0))
        hits = np.flatnonzero(bad)
        return int(hits[0]) if hits.size else None


LENGTH = Range("a length", 1e-3, 1e5, "mm")
"""A size of the machine (radius, link length), a grid step, a tolerance on a position."""
COORDINATE = Range("a coordinate", -1e6, 1e6, "mm", zero=True)
"""A position, an actuator value, a height: within 1 km of the origin (beyond any tracker)."""
NOISE = Range("a noise 1-sigma or tolerance", 1e-6, 10.0, "mm")
"""A 1-sigma of a length measurement (tracker noise, actuator noise, a tolerance)."""
NOISE_OR_ZERO = Range("a noise 1-sigma, or 0 for none", 1e-6, 10.0, "mm", zero=True)
ANGLE_NOISE = Range("an angle noise 1-sigma", 1e-3, 1e4, "µrad")
"""A 1-sigma of a tracker angle (µrad = µm/m)."""
ANGLE_SIZE = Range("an angle tolerance", 1e-6, 100.0, "mrad")
ANGLE = Range("an angle", -360.0, 360.0, "deg", zero=True)
"""An angle in a file or option (a tilt, an orientation)."""
SCALE = Range("a scale factor", 0.0, 100.0, "", zero=True)
DISPLACEMENT = Range("a displacement, or 0 for none", 1e-6, 100.0, "mm", zero=True)
"""A rigid displacement between measurements (a simulated tracker drift)."""
ANY_NUMBER = Range("a number", -1e300, 1e300, "", zero=True)
"""Any number of a file (a covariance, a condition number): finite, not a subnormal."""

UNIT_RANGES = {"MM": NOISE, "URAD": ANGLE_NOISE, "MRAD": ANGLE_SIZE}
"""The range of a ``key=VALUE`` option field by the unit its form names (range=MM)."""

MAX_SEED = 2**63 - 1
MAX_POSES = 100_000
"""Most poses a plan, a study trial or a table may hold (a campaign measures hundreds)."""
MAX_REPEAT = 100
"""Most visits of each repeated pose (ISO 9283 asks for 30)."""
MAX_TRIALS = 100_000
MAX_JOBS = 256


def first_non_finite(data: Any, key: str = "") -> str | None:
    """The key path (``fit.sigma``, ``nodes.3.x``) of the first non-finite float in plain
    data (mappings, lists, numbers), or None: what a writer checks before writing."""
    if isinstance(data, float):
        return None if math.isfinite(data) else (key or "value")
    if isinstance(data, dict):
        items: Any = data.items()
    elif isinstance(data, (list, tuple)):
        items = enumerate(data)
    else:
        return None
    for k, v in items:
        found = first_non_finite(v, f"{key}.{k}" if key else str(k))
        if found is not None:
            return found
    return None
