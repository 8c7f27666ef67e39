"""Registration (DESIGN §6): the tracker-to-base transform from the measured base references."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .errors import PrrucalError
from .robot import Robot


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


def off_fit_notes(reg: Registration, tol: float) -> list[str]:
    """A note for each base reference further than ``tol`` (mm) from the rigid fit."""
    return [f"base reference {name} is {res:.3f} mm off the rigid fit: check that nest"
            for name, res in reg.residuals.items() if res > tol]


def rigid_fit(src: np.ndarray, dst: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Least-squares proper rigid transform ``dst ≈ R·src + t`` (Kabsch, det R = +1).

    Returns ``(R, t, residuals)`` with the per-point distance residuals (M,).
    """
    src, dst = np.asarray(src, dtype=float), np.asarray(dst, dtype=float)
    if src.ndim != 2 or src.shape[1:] != (3,) or src.shape != dst.shape:
        raise PrrucalError(f"rigid fit needs two (M, 3) point sets of the same size, got "
                           f"{src.shape} and {dst.shape}")
    if len(src) < 3:
        raise PrrucalError(f"rigid fit needs at least 3 points, got {len(src)}")
    if not (np.isfinite(src).all() and np.isfinite(dst).all()):
        raise PrrucalError("rigid fit: points must be finite")
    cs, cd = src.mean(axis=0), dst.mean(axis=0)
    a, b = src - cs, dst - cd
    scale = max(1.0, float(np.abs(a).max()))
    if np.linalg.matrix_rank(a, tol=1e-9 * scale) < 2:
        raise PrrucalError("rigid fit: the points are collinear or coincide")
    u, _, vt = np.linalg.svd(a.T @ b)
    sign = np.sign(np.linalg.det(vt.T @ u.T)) or 1.0
    R = vt.T @ np.diag([1.0, 1.0, sign]) @ u.T
    t = cd - R @ cs
    residuals = np.linalg.norm(dst - (src @ R.T + t), axis=1)
    return R, t, residuals
