"""The drift check between base-reference sets, judged against their noise (docs: Tracker
files, drift).

Each set is fitted to robot.yaml on its own and two sets are compared at the drift points
(:func:`prrucal.measurement.registration.base_drift`). What noise alone explains: a set's
fit is a small rigid motion ξ = (δω, δv) of {A}, the least-squares solution of
δv + δω × a_k = ε_k over its references a_k, so Cov ξ = L C Lᵀ (L the pseudo-inverse, C
the references' covariance, in {A}); at a drift point q two fits differ by J_q (ξ₁ − ξ₂),
J_q = [−[q]× I], covariance Σ_q = J_q (Σ₁ + Σ₂) J_qᵀ. The limit is the displacement that
noise exceeds with probability at most :data:`ALPHA`: |x|² ≤ λmax(Σ_q) · χ²₃, Bonferroni
over the drift points and the pairs of sets, so

    limit = max_q √(λmax(Σ_q) · χ²₃⁻¹(1 − ALPHA / (points · pairs)))

(conservative: a drift-free session is refused less often than ALPHA). A set of fewer than
three references is compared point by point: Σ = its point's covariance plus the fitted
set's image there. The references' covariance is, in this order: the base rows' own
``sx,sy,sz`` (their scatter, e.g. ``--duplicates mean``), robot.yaml
``base_reference_sigma``, robot.yaml ``tracker.noise`` (the beam from ``tracker.position``),
the isotropic default. ``--max-drift`` is an absolute
upper bound: the limit used is the smaller of the two.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..model.robot import Robot
from .noise import DEFAULT_NOISE, beam_origin, point_covariance
from .registration import Drift, base_drift, drift_points, register_sets

ALPHA = 1e-3
"""Probability that noise alone exceeds the limit (a test at 99.9 %)."""
MAX_DRIFT = 0.5
"""Default absolute upper bound (mm) of the drift between base-reference sets."""


@dataclass
class DriftCheck:
    """The drift found between base-reference sets and the limit it was judged by."""

    sets: int
    drift: Drift
    limit: float
    """mm: the smaller of the noise's limit and ``max_drift``."""
    noise_limit: float
    max_drift: float
    test: str

    @property
    def passed(self) -> bool:
        return self.drift.displacement <= self.limit

    def note(self) -> dict[str, Any]:
        """The ``drift`` note of the measurement table."""
        return {"sets": [self.drift.first, self.drift.second],
                "displacement": round(self.drift.displacement, 6),
                "at": self.drift.where or None, "limit": round(self.limit, 6),
                "max_drift": self.max_drift, "test": self.test, "passed": self.passed,
                "compared": self.sets}


def _skew(q: np.ndarray) -> np.ndarray:
    """(M,3,3) cross-product matrices of points (M,3)."""
    z = np.zeros(len(q))
    return np.stack([np.stack([z, -q[:, 2], q[:, 1]], -1), np.stack([q[:, 2], z, -q[:, 0]], -1),
                     np.stack([-q[:, 1], q[:, 0], z], -1)], axis=1)


def _jacobian(q: np.ndarray) -> np.ndarray:
    """(M,3,6) δp = J (δω; δv) = δv + δω × q = [−[q]× I] ξ."""
    return np.concatenate([-_skew(q), np.broadcast_to(np.eye(3), (len(q), 3, 3))], axis=2)


def _motion_covariance(A: np.ndarray, C: np.ndarray) -> np.ndarray:
    """(6,6) covariance of the least-squares rigid motion fitted to references A (K,3) of
    covariances C (K,3,3) (all in {A})."""
    J = _jacobian(A).reshape(-1, 6)
    L = np.linalg.pinv(J)
    big = np.zeros((3 * len(A), 3 * len(A)))
    for k in range(len(A)):
        big[3 * k:3 * k + 3, 3 * k:3 * k + 3] = C[k]
    return L @ big @ L.T


def reference_covariance(robot: Robot, sets: Mapping[str, Mapping[str, np.ndarray]],
                         sigmas: Mapping[str, Mapping[str, np.ndarray]]
                         ) -> tuple[np.ndarray, str]:
    """(K,3,3) covariance (mm², in {A}) of each robot.yaml base reference as measured, the
    largest over the sets where per-point sigmas are given, and where it comes from."""
    names = list(robot.base_references)
    given = [[np.asarray(s[n], float) for s in sigmas.values() if n in s] for n in names]
    reg = register_sets(robot, sets)
    R = np.eye(3) if reg is None else reg.R
    if all(g and np.isfinite(g).all() for g in given):
        diag = np.array([np.max(g, axis=0) ** 2 for g in given])
        C = np.einsum("ji,kj,jl->kil", R, diag, R)  # Rᵀ diag R: tracker axes → {A}
        return C, "the base references' own sx,sy,sz"
    if robot.base_reference_sigma is not None:
        C = np.broadcast_to(robot.base_reference_sigma**2 * np.eye(3), (len(names), 3, 3))
        return C.copy(), "robot.yaml base_reference_sigma"
    if robot.tracker is not None and robot.tracker.noise is not None and reg is not None:
        origin, _ = beam_origin(robot, reg.R, reg.t)
        C = point_covariance(reg.to_tracker(robot.base_reference_array), origin,
                             robot.tracker.noise)
        return (np.einsum("ji,kjm,ml->kil", R, C, R),
                "the tracker's noise (--tracker-noise or robot.yaml tracker.noise)")
    C = np.broadcast_to(DEFAULT_NOISE**2 * np.eye(3), (len(names), 3, 3))
    return C.copy(), f"the default isotropic {DEFAULT_NOISE:g} mm"


def noise_limit(robot: Robot, sets: Mapping[str, Mapping[str, np.ndarray]], C: np.ndarray
                ) -> float:
    """The displacement (mm) noise exceeds with probability ALPHA at most (module
    docstring), for the sets present."""
    A, names = robot.base_reference_array, list(robot.base_references)
    q, _ = drift_points(robot)
    Jq = _jacobian(q)
    patterns = [tuple(k for k, n in enumerate(names) if n in points) for points in sets.values()]
    fitted = [p for p in patterns if len(p) >= 3]
    variance = 0.0
    for p in set(fitted) if len(fitted) >= 2 else ():
        S = Jq @ (2 * _motion_covariance(A[list(p)], C[list(p)])) @ np.swapaxes(Jq, 1, 2)
        variance = max(variance, float(np.linalg.eigvalsh(S)[:, -1].max()))
    if len(fitted) < len(patterns):  # point by point: two measurements of one reference
        variance = max(variance, 2 * float(np.linalg.eigvalsh(C)[:, -1].max()))
    pairs = max(len(sets) * (len(sets) - 1) // 2, 1)
    return float(np.sqrt(variance * chi2_3_beyond(ALPHA / (len(q) * pairs))))


def chi2_3_beyond(p: float) -> float:
    """x with P(χ²₃ > x) = p, by bisection on Q(x) = erfc(√(x/2)) + √(2x/π)·e^(−x/2) (no
    scipy.stats at import's start-up)."""
    lo, hi = 0.0, 1.0
    while _chi2_3_tail(hi) > p:
        hi *= 2
    for _ in range(100):
        mid = (lo + hi) / 2
        lo, hi = (mid, hi) if _chi2_3_tail(mid) > p else (lo, mid)
    return hi


def _chi2_3_tail(x: float) -> float:
    return math.erfc(math.sqrt(x / 2)) + math.sqrt(2 * x / math.pi) * math.exp(-x / 2)


def check_sets(robot: Robot, sets: Mapping[str, Mapping[str, np.ndarray]],
               sigmas: Mapping[str, Mapping[str, np.ndarray]], max_drift: float = MAX_DRIFT
               ) -> DriftCheck | None:
    """The drift between the sets (set → name → (3,) mm) against the noise's limit and
    ``max_drift``; None with fewer than two sets."""
    drift = base_drift(robot, sets)
    if drift is None:
        return None
    C, source = reference_covariance(robot, sets, sigmas)
    limit = noise_limit(robot, sets, C)
    test = (f"99.9 % (chi-square, 3 dof, Bonferroni over the drift points and pairs of "
            f"sets) from {source}")
    return DriftCheck(len(sets), drift, min(limit, max_drift), limit, max_drift, test)
