"""What a calibration may hold: the one set of limits that ``identify`` writes within and
every reader of a calibration (fk, ik, validate, compensate, report) checks.

A deviation beyond :data:`MAX_DEVIATION` is not a geometric error but a wrong robot.yaml;
directions of the unknowns that the data barely determine (standard error above
:data:`WEAK_SE`, scaled to 1 mm / 1 mrad) take the minimum-norm value, and their variance is
stated at most :data:`WEAK_SIGMA`², so a written covariance stays within
:data:`MAX_VARIANCE`.
"""

from __future__ import annotations

import numpy as np

MAX_DEVIATION = {"mm": 50.0, "deg": 30.0}
"""Largest |deviation| of a parameter (a geometric error beyond this is not a calibration)."""
MAX_TRANSLATION = 1e7
"""mm: the largest registration translation (10 km)."""
MAX_VARIANCE = 1e6
"""Largest variance in the covariance (mm² or rad²): a standard error of 1 m or 1000 rad."""
PSD_TOL = 1e-8
"""Smallest eigenvalue accepted of the covariance's correlation matrix: −PSD_TOL (rounding)."""
WEAK_SE = 10.0
"""Without a prior, a direction of the scaled unknowns (1 mm, 1 mrad) whose standard error
exceeds this is barely determined by the data: its component is left at the minimum-norm
value (zero change from nominal) instead of following the noise."""
WEAK_SIGMA = 10.0
"""The stated 1-sigma of such a direction: its data standard error, at most this (scaled,
10 mm / 10 mrad; a fifth of :data:`MAX_DEVIATION`'s length)."""


def deviation_ok(value: float, unit: str) -> bool:
    """Whether a deviation (file units: mm or deg) is a finite number within the limit."""
    return bool(np.isfinite(value)) and abs(value) <= MAX_DEVIATION[unit]


def deviation_limit(unit: str) -> str:
    return f"±{MAX_DEVIATION[unit]:g} {unit}"
