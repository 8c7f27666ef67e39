"""Registration: the tracker-to-base transform from the measured base references."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from ..errors import PrrucalError
from ..model.robot import Robot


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
    """Rigid fit of the measured base references, or None with fewer than 3 usable ones.

    When ``base`` carries ``sets`` (a :class:`prrucal.measurement.measurements.BaseReferences`),
    every
    set is fitted jointly; see :func:`register_sets`.
    """
    return register_sets(robot, base_sets(base))


def register_sets(robot: Robot, sets: Mapping[str, Mapping[str, np.ndarray]]
                  ) -> Registration | None:
    """One rigid fit of all points of all base-reference sets (set → name → (3,) mm).

    None with fewer than 3 distinct usable references or collinear ones. Residuals are keyed
    by name for the first set and ``set/name`` for the others.
    """
    labels, src, dst = base_points(robot, sets)
    if not labels:
        return None
    src, dst = np.array(src, dtype=float), np.array(dst, dtype=float)
    unique = np.unique(src, axis=0)
    if len(unique) < 3:
        return None
    centred = unique - unique.mean(axis=0)
    if np.linalg.matrix_rank(centred, tol=1e-6 * np.abs(centred).max()) < 2:
        return None
    R, t, res = rigid_fit(src, dst)
    return Registration(R, t, False, dict(zip(labels, map(float, res))))


def base_sets(base: Mapping[str, np.ndarray]) -> Mapping[str, Mapping[str, np.ndarray]]:
    """The base-reference sets of measured ``base`` (one set ``base`` without ``sets``)."""
    return getattr(base, "sets", None) or {"base": base}


def base_label(k: int, set_name: str, name: str) -> str:
    """Label of base reference ``name`` in the k-th set: the name, ``set/name`` after the
    first set."""
    return name if k == 0 else f"{set_name}/{name}"


def base_points(robot: Robot, sets: Mapping[str, Mapping[str, np.ndarray]],
                ) -> tuple[list[str], list[np.ndarray], list[np.ndarray]]:
    """Labels (``name`` in the first set, ``set/name`` in the others), positions in {A}
    (robot.yaml) and measured tracker positions of every usable base-reference point."""
    labels, src, dst = [], [], []
    for k, (set_name, points) in enumerate(sets.items()):
        for n in robot.base_references:
            if n in points:
                labels.append(base_label(k, set_name, n))
                src.append(robot.base_references[n])
                dst.append(points[n])
    return labels, src, dst


@dataclass
class Drift:
    """The largest displacement between two base-reference sets after fitting each one."""

    displacement: float
    """mm: the largest distance between the two fits' images of a base reference."""
    first: str
    second: str


def base_drift(robot: Robot, sets: Mapping[str, Mapping[str, np.ndarray]]) -> Drift | None:
    """Compare base-reference sets (set → name → (3,) mm); None with fewer than 2 sets.

    Each set with 3 usable references is fitted to robot.yaml on its own (``y = R·a + t``);
    two fitted sets differ by ``max_a |(R₁a + t₁) − (R₂a + t₂)|`` over robot.yaml's base
    references ``a``. A set too small to fit is compared point by point with the first fitted
    set's image of its references. Without any fitted set the sets are compared point by
    point where they share a reference.
    """
    if len(sets) < 2:
        return None
    nominal = np.array(list(robot.base_references.values()), dtype=float)
    fits = {s: register_sets(robot, {s: p}) for s, p in sets.items()}
    fitted = [s for s, f in fits.items() if f is not None]
    images = {s: fits[s].to_tracker(nominal) for s in fitted}
    pairs = []
    for i, a in enumerate(fitted):
        pairs += [(float(np.linalg.norm(images[a] - images[b], axis=1).max()), a, b)
                  for b in fitted[i + 1:]]
    names = list(sets)
    for b in (s for s in names if fits[s] is None):
        for a in (fitted[:1] or [s for s in names if s != b]):
            pairs += _point_gaps(robot, sets, a, b, fits.get(a))
    return Drift(*max(pairs)) if pairs else None


def _point_gaps(robot: Robot, sets: Mapping[str, Mapping[str, np.ndarray]], a: str, b: str,
                fit: Registration | None) -> list[tuple[float, str, str]]:
    """Largest distance between set ``b``'s points and set ``a`` (its fit, or its points)."""
    shared = [n for n in sets[b] if n in robot.base_references and (fit or n in sets[a])]
    if not shared:
        return []
    measured = np.array([sets[b][n] for n in shared], dtype=float)
    if fit is not None:
        other = fit.to_tracker(np.array([robot.base_references[n] for n in shared]))
    else:
        other = np.array([sets[a][n] for n in shared], dtype=float)
    first, second = sorted((a, b), key=list(sets).index)
    return [(float(np.linalg.norm(measured - other, axis=1).max()), first, second)]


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
