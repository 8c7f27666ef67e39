"""Weights of the identification (README): the covariance of each measured point.

Two sources, in this order: the point's own ``sx,sy,sz`` columns (tracker frame, mm,
:func:`prrucal.measurement.noise.diagonal_covariance`), else the spherical-instrument model of the
tracker (:func:`prrucal.measurement.noise.point_covariance`) with the beam from
:func:`prrucal.measurement.noise.beam_origin` to the point: robot.yaml ``tracker.position``
mapped through the base registration, else the export frame's origin. Without either,
there are no weights: every coordinate counts alike with one noise level estimated from
the residuals.

The identification whitens a residual r (in {A}) of a point with covariance C (tracker
frame) by W_A = W·R, where WᵀW = C⁻¹ and R is the registration's rotation {A} → tracker,
so that W_A·r has unit covariance.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import PrrucalError
from ..model.robot import Robot
from .measurements import Measurements
from .noise import TrackerNoise, beam_origin, diagonal_covariance, point_covariance, whitening
from .registration import base_label, base_sets, register_base


@dataclass
class Weights:
    """Whitening matrices W (WᵀW = C⁻¹, tracker frame) of the measured points."""

    description: str
    targets: np.ndarray
    """(N,K,3,3), the identity where a target was not measured."""
    base: dict[str, np.ndarray]
    """Per measured base reference with a noise model or its own sx,sy,sz: (3,3), keyed as
    :func:`prrucal.measurement.registration.base_points` labels them."""


def _whitening(points: np.ndarray, sigmas: np.ndarray | None, noise: TrackerNoise | None,
               origin: np.ndarray) -> np.ndarray:
    """(M,3,3) whitening of points (M,3): their sx,sy,sz where finite, else ``noise``."""
    has = np.zeros(len(points), bool) if sigmas is None else np.isfinite(sigmas).all(axis=1)
    W = np.zeros((len(points), 3, 3))
    if has.any():
        W[has] = whitening(diagonal_covariance(sigmas[has]))
    if (~has).any():
        if noise is None:
            raise PrrucalError(f"{int((~has).sum())} point(s) have no sx,sy,sz: give all of "
                               "them, or a tracker noise model (--tracker-noise or robot.yaml "
                               "tracker.noise)")
        W[~has] = whitening(point_covariance(points[~has], origin, noise))
    return W


def measurement_weights(meas: Measurements, noise: TrackerNoise | None,
                        robot: Robot | None = None) -> Weights | None:
    """The points' whitening from their sx,sy,sz columns and/or ``noise``; None when neither
    is given (then the fit is unweighted). With ``robot``, the beam starts at its
    ``tracker.position`` mapped through the base registration, if both exist."""
    origin, where = np.zeros(3), "the tracker-frame origin"
    if robot is not None:
        reg = register_base(robot, meas.base)
        origin, where = beam_origin(robot, None if reg is None else reg.R,
                                    None if reg is None else reg.t)
    given = meas.sigmas is not None and bool(np.isfinite(meas.sigmas[meas.mask]).any())
    if not given and noise is None:
        return None
    sig = meas.sigmas[meas.mask] if meas.sigmas is not None else None
    W = np.broadcast_to(np.eye(3), (*meas.mask.shape, 3, 3)).copy()
    W[meas.mask] = _whitening(meas.points[meas.mask], sig, noise, origin)
    labels, pts, sig_b = [], [], []
    for k, (set_name, points) in enumerate(base_sets(meas.base).items()):
        sig = meas.base_sigmas.get(set_name, {})
        for n, y in points.items():
            s = np.asarray(sig.get(n, np.full(3, np.nan)), float)
            if noise is not None or np.isfinite(s).all():
                labels.append(base_label(k, set_name, n))
                pts.append(y)
                sig_b.append(s)
    Wb = _whitening(np.array(pts), np.array(sig_b), noise, origin) if labels else []
    parts = []
    if given:
        parts.append("per-point sx,sy,sz")
    if noise is not None:
        parts.append(f"tracker noise {noise.spec()} (range mm, angles µrad; spherical, beam "
                     f"from {where})")
    return Weights(" + ".join(parts), W, dict(zip(labels, Wb)))


# ---------------------------------------------------------------- actuator noise


def covariances(W: np.ndarray) -> np.ndarray:
    """(…,3,3) covariances C = W⁻¹W⁻ᵀ of whitening matrices W (…,3,3)."""
    Wi = np.linalg.inv(W)
    return Wi @ np.swapaxes(Wi, -1, -2)


def with_actuator_noise(C: np.ndarray, J_d: np.ndarray, sigma: float) -> np.ndarray:
    """(…,3,3) point covariances C plus the effect of actuator noise: + σ²·J_d·J_dᵀ, with J_d
    (…,3,3) the point's derivative by the three setpoints (a marginal, per point)."""
    return C + sigma**2 * J_d @ np.swapaxes(J_d, -1, -2)


def pose_whitening(C: np.ndarray, J_d: np.ndarray, mask: np.ndarray, sigma: float,
                   ) -> np.ndarray:
    """(N,3K,3K) whitening of each pose's stacked residuals under actuator noise.

    A pose's K points share its three setpoints; with setpoint noise σ (mm, each actuator)
    the stacked residual (3K,) has covariance blockdiag(C_k) + σ²·A·Aᵀ, A (3K,3) = the
    stacked J_d (the effective-variance, first-order errors-in-variables model). Points not
    in ``mask`` get an identity block and no coupling, so their (zero) rows stay zero.
    """
    N, K = mask.shape
    blocks = np.where(mask[..., None, None], C, np.eye(3))
    A = np.where(mask[..., None, None], J_d, 0.0).reshape(N, 3 * K, 3)
    full = np.zeros((N, K, 3, K, 3))
    full[:, np.arange(K), :, np.arange(K), :] = np.swapaxes(blocks, 0, 1)
    full = full.reshape(N, 3 * K, 3 * K) + sigma**2 * A @ np.swapaxes(A, 1, 2)
    return np.linalg.inv(np.linalg.cholesky(full))
