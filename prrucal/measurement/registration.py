"""Registration: the tracker-to-base transform from the measured base references."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from ..errors import PrrucalError
from ..model import error_model as em
from ..model.robot import Robot

if TYPE_CHECKING:  # annotations only: the measurement table (pandas) loads when needed
    from ..model.kinematics import Model
    from .measurements import Measurements

GROSS_MADS = 10.0
"""Screening before the first fit: a residual this many robust σ above the median is gross."""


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
    """The largest displacement found between two base-reference sets, each fitted alone."""

    displacement: float
    """mm: the largest distance between the two fits' images of a drift point."""
    first: str
    second: str
    where: str = ""
    """The drift point where it is largest (a base reference, or a target at a pose)."""


EXACT_PAIRS = 64
"""Up to this many fitted sets every pair is compared; beyond, a double sweep (linear)."""


def drift_points(robot: Robot) -> tuple[np.ndarray, list[str]]:
    """Points of {A} (M,3) where base-reference sets are compared, and their labels: the base
    references, and every target at the reference pose and at the 8 corners of the limits
    (z at its limits, α and β at ±tilt; nominal pose with its parasitic x, y, γ)."""
    from ..model import kinematics as kin

    h, (z0, z1), tilt = robot.reference_height, robot.z_limits, robot.tilt
    poses = np.array([(h, 0.0, 0.0)] + [(z, a, b) for z in (z0, z1) for a in (-tilt, tilt)
                                         for b in (-tilt, tilt)])
    T = kin.pose_matrix(kin.parasitic(robot, poses[:, 1], poses[:, 2], poses[:, 0]))
    targets = np.einsum("pij,tj->pti", T[:, :3, :3], robot.target_array) + T[:, None, :3, 3]
    labels = list(robot.base_references) + [
        f"target {t} at z={z:g}, alpha={np.degrees(a):g}, beta={np.degrees(b):g}"
        for z, a, b in poses for t in robot.target_names]
    return np.concatenate([robot.base_reference_array, targets.reshape(-1, 3)]), labels


def set_arrays(robot: Robot, sets: Mapping[str, Mapping[str, np.ndarray]]) -> np.ndarray:
    """(N, K, 3) measured position of each robot.yaml base reference in each set; NaN where
    a set lacks it (names robot.yaml does not know are left out)."""
    slot = {n: k for k, n in enumerate(robot.base_references)}
    out = np.full((len(sets), len(slot), 3), np.nan)
    rows, cols, values = [], [], []
    for i, points in enumerate(sets.values()):
        for n, p in points.items():
            if n in slot:
                rows.append(i)
                cols.append(slot[n])
                values.append(p)
    if values:
        out[rows, cols] = np.vstack(values)
    return out


def _cofactor(X: np.ndarray) -> np.ndarray:
    """(N,3,3) cofactor matrices, cof(X) = det(X)·X⁻ᵀ (rows: crosses of X's other rows)."""
    a, b, c = X[:, 0], X[:, 1], X[:, 2]  # rows: cof rows are crosses of the other two
    return np.stack([np.cross(b, c), np.cross(c, a), np.cross(a, b)], axis=1)


def _polar(X: np.ndarray, iterations: int = 8) -> np.ndarray:
    """Orthogonal polar factor of nonsingular (N,3,3) matrices by the scaled Newton iteration
    X ← (ζX + X⁻ᵀ/ζ)/2, ζ = |det X|^(-1/3), X⁻ᵀ = cof(X)/det X written out (batched LAPACK
    costs some 20 µs a matrix)."""
    for _ in range(iterations):
        cof = _cofactor(X)
        det = (X * cof).sum(axis=(1, 2)) / 3
        zeta = np.abs(det) ** (-1 / 3)
        X = 0.5 * (zeta[:, None, None] * X + cof / (det * zeta)[:, None, None])
    return X


def _kabsch(H: np.ndarray) -> np.ndarray:
    """Kabsch rotations V·diag(1, 1, d)·Uᵀ of H = U S Vᵀ (N,3,3), d = det(V Uᵀ), without an
    SVD: H + cof(H)/‖H‖ has the singular vectors of H and, where H has rank 2 (coplanar
    references), the third singular value σ₁σ₂·d/‖H‖, so the orthogonal polar factor of its
    transpose is Kabsch's rotation. A full-rank H with det H < 0 (a reflection fits better)
    is not handled here: the caller leaves it to :func:`rigid_fit`."""
    norm = np.sqrt((H * H).sum(axis=(1, 2)))[:, None, None]
    return _polar(np.swapaxes(H + _cofactor(H) / norm, 1, 2))


def batch_rigid_fit(src: np.ndarray, dst: np.ndarray) -> tuple[np.ndarray, np.ndarray,
                                                                 np.ndarray]:
    """Kabsch fit ``dst ≈ R·src + t`` of each set: src (K,3), dst (N,K,3) with NaN rows
    missing. Returns R (N,3,3), t (N,3) and (N,) whether the set could be fitted (3 or more
    references present, not collinear). R is the polar factor of Hᵀ, H = Σ (a − ā)(b − b̄)ᵀ
    (:func:`rigid_fit`'s rotation); where that is not a proper rotation (a reflection, or
    not converged), :func:`rigid_fit` itself."""
    present = np.isfinite(dst).all(axis=2)
    w = present.astype(float)
    safe = np.maximum(w.sum(axis=1), 1.0)[:, None]
    cs = w @ src / safe
    cd = (w[:, None] @ np.nan_to_num(dst))[:, 0] / safe
    a = (src[None] - cs[:, None]) * w[..., None]
    b = (np.nan_to_num(dst) - cd[:, None]) * w[..., None]
    codes = present.astype(np.int64) @ (1 << np.arange(present.shape[1], dtype=np.int64)) \
        if present.shape[1] < 63 else np.unique(present, axis=0, return_inverse=True)[1].ravel()
    fitted = np.zeros(len(dst), dtype=bool)
    for code in np.unique(codes):
        same = codes == code
        fitted[same] = _fittable(src[present[np.argmax(same)]])
    H = np.swapaxes(a, 1, 2) @ b
    R = np.tile(np.eye(3), (len(dst), 1, 1))
    R[fitted] = _kabsch(H[fitted])
    scale = (H * H).sum(axis=(1, 2)) ** 1.5
    off = np.abs(np.swapaxes(R, 1, 2) @ R - np.eye(3)).max(axis=(1, 2))
    bad = fitted & ((np.linalg.det(H) < -1e-9 * scale) | ~(off < 1e-9))
    for n in np.flatnonzero(bad):
        R[n] = rigid_fit(src[present[n]], dst[n, present[n]])[0]
    t = cd - (R @ cs[..., None])[..., 0]
    return R, t, fitted


def _fittable(points: np.ndarray) -> bool:
    """At least 3 points, not collinear (as :func:`register_sets` decides)."""
    if len(points) < 3:
        return False
    centred = points - points.mean(axis=0)
    return bool(np.linalg.matrix_rank(centred, tol=1e-6 * np.abs(centred).max()) >= 2)


def _gap(images: np.ndarray, i: int) -> tuple[np.ndarray, np.ndarray]:
    """Per set: the largest distance to set i over the drift points, and at which point."""
    d = np.linalg.norm(images - images[i], axis=2)
    return d.max(axis=1), d.argmax(axis=1)


def _widest(images: np.ndarray) -> tuple[float, int, int, int]:
    """(distance, i, j, point) of the two most distant sets (every pair up to
    :data:`EXACT_PAIRS` sets; beyond, the farthest set from the first, then the farthest
    from that one: at least half the largest distance, in linear time)."""
    if len(images) <= EXACT_PAIRS:
        d = np.linalg.norm(images[:, None] - images[None], axis=3)
        i, j, q = np.unravel_index(int(np.argmax(d)), d.shape)
        return float(d[i, j, q]), int(i), int(j), int(q)
    far = int(np.argmax(_gap(images, 0)[0]))
    dist, at = _gap(images, far)
    j = int(np.argmax(dist))
    return float(dist[j]), far, j, int(at[j])


def base_drift(robot: Robot, sets: Mapping[str, Mapping[str, np.ndarray]]) -> Drift | None:
    """Compare base-reference sets (set → name → (3,) mm); None with fewer than 2 sets.

    Each set with 3 non-collinear references is fitted to robot.yaml on its own
    (``y = R·a + t``, batched); two fitted sets differ by ``max_q |(R₁q + t₁) − (R₂q + t₂)|``
    over the :func:`drift_points` q (base references and targets over the workspace). A set
    too small to fit is compared point by point with the first fitted set's image of its
    references; without any fitted set, point by point with the first set where they share
    references. Linear in the number of sets beyond :data:`EXACT_PAIRS`.
    """
    if len(sets) < 2:
        return None
    names, P = list(sets), set_arrays(robot, sets)
    A = robot.base_reference_array
    R, t, fitted = batch_rigid_fit(A, P)
    q, labels = drift_points(robot)
    found: list[tuple[float, str, str, str]] = []
    idx = np.flatnonzero(fitted)
    if idx.size >= 2:
        images = np.swapaxes(R[idx] @ q.T, 1, 2) + t[idx, None]
        dist, i, j, at = _widest(images)
        found.append((dist, names[min(idx[i], idx[j])], names[max(idx[i], idx[j])], labels[at]))
    small = np.flatnonzero(~fitted)
    if small.size:
        ref = int(idx[0]) if idx.size else 0
        other = (A @ R[ref].T + t[ref])[None] if idx.size else P[ref][None]
        d = np.linalg.norm(P[small] - other, axis=2)  # NaN where not shared
        d[small == ref] = np.nan
        if np.isfinite(d).any():
            k, n = np.unravel_index(int(np.nanargmax(d)), d.shape)
            a, b = sorted((ref, int(small[k])))
            found.append((float(d[k, n]), names[a], names[b], list(robot.base_references)[n]))
    return Drift(*max(found)) if found else None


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


def initial_registration(model: Model, meas: Measurements) -> Registration:
    """Without base references: rigid fit of nominal target predictions to the measurements,
    repeated without the points that :func:`gross` flags (a gross error would tilt it)."""
    pred = em.predict(model, meas.d, model.robot.target_array, jacobian=False)
    src, dst = pred.positions[meas.mask], meas.points[meas.mask]
    R, t, res = rigid_fit(src, dst)
    keep = ~gross(res)
    if keep.sum() >= 3 and not keep.all():
        R, t, _ = rigid_fit(src[keep], dst[keep])
    return Registration(R, t, True)


def gross(e: np.ndarray) -> np.ndarray:
    """Residual norms far outside the bulk: above median + GROSS_MADS·1.4826·MAD.

    Used before any fit, where the residuals are the nominal model's errors (a broken beam
    or a wrong nest is many times larger than those).
    """
    med = np.median(e)
    return e > med + GROSS_MADS * 1.4826 * np.median(np.abs(e - med))
