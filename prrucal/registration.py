"""Registration (DESIGN §6): the tracker-to-base transform from the measured base references."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .robot import Robot
from .tracker import rigid_fit


@dataclass
class Registration:
    """Tracker frame from {A}: y_tracker = R·p_A + t."""

    R: np.ndarray
    t: np.ndarray
    identified: bool
    """True when fitted together with the parameters (fewer than 3 base references)."""
    residuals: dict[str, float] = field(default_factory=dict)
    """Per base reference: distance between measured and fitted position (mm)."""

    def to_base(self, points: np.ndarray) -> np.ndarray:
        """Tracker-frame points (…,3) → {A}."""
        return (points - self.t) @ self.R

    def to_tracker(self, points: np.ndarray) -> np.ndarray:
        return points @ self.R.T + self.t


def register_base(robot: Robot, base: dict[str, np.ndarray]) -> Registration | None:
    """Rigid fit of the measured base references, or None with fewer than 3 usable ones."""
    names = [n for n in robot.base_references if n in base]
    if len(names) < 3:
        return None
    src = np.array([robot.base_references[n] for n in names])
    dst = np.array([base[n] for n in names])
    centred = src - src.mean(axis=0)
    if np.linalg.matrix_rank(centred, tol=1e-6 * np.abs(centred).max()) < 2:
        return None
    R, t, res = rigid_fit(src, dst)
    return Registration(R, t, False, dict(zip(names, map(float, res))))


