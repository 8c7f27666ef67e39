"""Laser-tracker measurement noise: the spherical-instrument covariance of a point (README).

A tracker measures a range along its beam and two angles across it. With the beam's unit
direction b (from the tracker to the point, distance ρ), the 1-sigma noise ``range`` (mm) and
``angle`` (rad) give the point's covariance

    C = range² · b bᵀ + (angle · ρ)² · (I − b bᵀ)      (mm²)

and a residual r is whitened by W with Wᵀ W = C⁻¹, so that W r has unit covariance.
"""

from __future__ import annotations

import numpy as np

from ..errors import PrrucalError
from ..model.robot import Robot, TrackerNoise
from ..options import parse_fields


def parse_tracker_noise(text: str) -> TrackerNoise:
    """Parse ``range=MM,angle=URAD`` (both > 0; angle in µrad = µm/m)."""
    f = parse_fields(text, "--tracker-noise", ("range", "angle"), "range=MM,angle=URAD",
                     "range=0.005,angle=6")
    return TrackerNoise(range=f["range"], angle=f["angle"] * 1e-6)


def point_covariance(points: np.ndarray, origin: np.ndarray, noise: TrackerNoise) -> np.ndarray:
    """(N, 3, 3) covariance (mm²) of points (N, 3) seen from a tracker at ``origin`` (3,).

    Both in the same frame (usually the tracker's, whose origin is the instrument).
    """
    beam = np.asarray(points, float) - np.asarray(origin, float)
    rho = np.linalg.norm(beam, axis=1)
    if np.any(rho < 1e-9):
        raise PrrucalError("a point coincides with the tracker position")
    b = beam / rho[:, None]
    bb = b[:, :, None] * b[:, None, :]
    across = (noise.angle * rho) ** 2
    return noise.range**2 * bb + across[:, None, None] * (np.eye(3) - bb)


def diagonal_covariance(sigmas: np.ndarray) -> np.ndarray:
    """(N, 3, 3) covariance from per-point 1-sigma columns sx, sy, sz (N, 3), mm."""
    s = np.asarray(sigmas, float)
    if np.any(~np.isfinite(s)) or np.any(s <= 0):
        raise PrrucalError("per-point uncertainties sx, sy, sz must be positive numbers")
    return np.einsum("ni,ij->nij", s**2, np.eye(3))


def whitening(cov: np.ndarray) -> np.ndarray:
    """(N, 3, 3) W with Wᵀ W = C⁻¹ (W = L⁻¹ for the Cholesky factor C = L Lᵀ)."""
    L = np.linalg.cholesky(cov)
    return np.linalg.inv(L)


DEFAULT_NOISE = 0.01
"""Isotropic 1-sigma per coordinate (mm) when no noise model is chosen."""


def noise_model(robot: Robot, noise_mm: float | None = None,
                tracker_noise: TrackerNoise | None = None) -> tuple[float, TrackerNoise | None]:
    """(σ mm, spherical noise or None) of a measurement, as simulate, plan and identify take
    it: ``tracker_noise`` if given, else the isotropic ``noise_mm`` if given, else robot.yaml
    ``tracker.noise``, else isotropic :data:`DEFAULT_NOISE`. Both given is refused."""
    if noise_mm is not None and tracker_noise is not None:
        raise PrrucalError("give --noise (isotropic) or --tracker-noise (spherical), not both")
    if noise_mm is not None and noise_mm < 0:
        raise PrrucalError(f"--noise must be ≥ 0, got {noise_mm}")
    if tracker_noise is None and noise_mm is None and robot.tracker is not None:
        tracker_noise = robot.tracker.noise
    return (DEFAULT_NOISE if noise_mm is None else noise_mm), tracker_noise
