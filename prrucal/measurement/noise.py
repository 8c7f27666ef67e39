"""Laser-tracker measurement noise: the spherical-instrument covariance of a point (README).

A tracker measures a range along its beam and two encoder angles across it: azimuth about
the vertical and elevation above the horizontal. The vertical is the z axis of the frame
the points are given in (the tracker's own frame, or an export frame levelled like it).
With the beam's unit direction b (from the tracker to the point, distance ρ, elevation e),
h = z × b / |z × b| (horizontal, across the beam) and v = b × h, the 1-sigma noise
``range`` (mm), ``azimuth`` and ``elevation`` (rad) give the point's covariance

    C = range² · b bᵀ + (ρ · cos e · azimuth)² · h hᵀ + (ρ · elevation)² · v vᵀ   (mm²)

(``angle`` is the shorthand for azimuth = elevation). Straight above or below the tracker
(cos e < 1e-6) h is taken along x and the azimuth term is floored at cos e = 1e-6.

and a residual r is whitened by W with Wᵀ W = C⁻¹, so that W r has unit covariance.
"""

from __future__ import annotations

import numpy as np

from ..errors import PrrucalError
from ..model.robot import Robot, TrackerNoise
from ..options import parse_fields


def parse_tracker_noise(text: str) -> TrackerNoise:
    """The tracker's noise model from its ``--tracker-noise`` text: ``range=MM,angle=URAD`` or
    ``range=MM,azimuth=URAD,elevation=URAD`` (1-sigma, all > 0; µrad = µm/m), either
    with an optional ``orientation=URAD`` (a 6-D probe's, per axis).

    Example: ``prrucal.parse_tracker_noise("range=0.005,angle=6")``.

    :returns: a :class:`TrackerNoise` (range in mm, angles in rad).
    """
    parts = text.split(",")
    is_ori = [p.partition("=")[0].strip().lower() == "orientation" for p in parts]
    rest = ",".join(p for p, o in zip(parts, is_ori, strict=True) if not o)
    given = ",".join(p for p, o in zip(parts, is_ori, strict=True) if o)
    ori = None if not given else parse_fields(
        given, "--tracker-noise", ("orientation",), "orientation=URAD",
        "orientation=150")["orientation"] * 1e-6
    if "azimuth" in rest or "elevation" in rest:
        f = parse_fields(rest, "--tracker-noise", ("range", "azimuth", "elevation"),
                         "range=MM,azimuth=URAD,elevation=URAD",
                         "range=0.005,azimuth=6,elevation=4")
        return TrackerNoise(range=f["range"], azimuth=f["azimuth"] * 1e-6,
                            elevation=f["elevation"] * 1e-6, orientation=ori)
    f = parse_fields(rest, "--tracker-noise", ("range", "angle"),
                     "range=MM,angle=URAD", "range=0.005,angle=6")
    return TrackerNoise(range=f["range"], angle=f["angle"] * 1e-6, orientation=ori)


def point_covariance(points: np.ndarray, origin: np.ndarray, noise: TrackerNoise) -> np.ndarray:
    """(N, 3, 3) covariance (mm²) of points (N, 3) seen from a tracker at ``origin`` (3,).

    Both in the same frame, whose z is the tracker's vertical (module docstring).
    """
    beam = np.asarray(points, float) - np.asarray(origin, float)
    rho = np.linalg.norm(beam, axis=1)
    if np.any(rho < 1e-9):
        raise PrrucalError("a point coincides with the tracker position")
    b = beam / rho[:, None]
    h = np.stack([-b[:, 1], b[:, 0], np.zeros(len(b))], axis=1)
    cos_e = np.linalg.norm(h, axis=1)
    zenith = cos_e < 1e-6
    h[zenith] = [1.0, 0.0, 0.0]
    h /= np.linalg.norm(h, axis=1)[:, None]
    v = np.cross(b, h)
    sa = rho * np.maximum(cos_e, 1e-6) * noise.azimuth
    se = rho * noise.elevation
    outer = lambda u: u[:, :, None] * u[:, None, :]  # noqa: E731
    return (noise.range**2 * outer(b) + (sa**2)[:, None, None] * outer(h)
            + (se**2)[:, None, None] * outer(v))


def beam_origin(robot: Robot, R: np.ndarray | None, t: np.ndarray | None
                ) -> tuple[np.ndarray, str]:
    """Where the beam starts in the export frame, and a note saying which: robot.yaml
    ``tracker.position`` mapped by the registration (tracker = R·a + t), else the origin of
    the export frame (DESIGN §11)."""
    pos = None if robot.tracker is None else robot.tracker.position
    if pos is not None and R is not None and t is not None:
        return R @ pos + t, ("robot.yaml tracker.position mapped through the base "
                             "registration")
    why = ("robot.yaml has no tracker.position" if pos is None
           else "no base registration to map tracker.position")
    return np.zeros(3), (f"the export frame's origin ({why}): right when the points are "
                         "exported in the instrument's frame")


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
    """The noise of a measurement as ``simulate``, ``plan`` and ``identify`` choose it:
    ``tracker_noise`` if given, else the isotropic ``noise_mm`` if given, else robot.yaml
    ``tracker.noise``, else isotropic :data:`DEFAULT_NOISE`. Both given is refused.

    Example: ``sigma, tracker_noise = prrucal.noise_model(robot)``.

    :returns: (σ mm per coordinate, the spherical :class:`TrackerNoise` or None).
    """
    if noise_mm is not None and tracker_noise is not None:
        raise PrrucalError("give --noise (isotropic) or --tracker-noise (spherical), not both")
    if noise_mm is not None and noise_mm < 0:
        raise PrrucalError(f"--noise must be ≥ 0, got {noise_mm}")
    if tracker_noise is None and noise_mm is None and robot.tracker is not None:
        tracker_noise = robot.tracker.noise
    return (DEFAULT_NOISE if noise_mm is None else noise_mm), tracker_noise
