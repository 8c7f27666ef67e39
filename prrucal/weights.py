"""Weights of the identification (DESIGN §10): the covariance of each measured point.

Two sources, in this order: the point's own ``sx,sy,sz`` columns (tracker frame, mm,
:func:`prrucal.noise.diagonal_covariance`), else the spherical-instrument model of the
tracker (:func:`prrucal.noise.point_covariance`) with the beam from the tracker-frame origin
(where the instrument stands) to the point. Without either, there are no weights: every
coordinate counts alike with one noise level estimated from the residuals.

The identification whitens a residual r (in {A}) of a point with covariance C (tracker
frame) by W_A = W·R, where WᵀW = C⁻¹ and R is the registration's rotation {A} → tracker,
so that W_A·r has unit covariance.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import PrrucalError
from .measurements import Measurements
from .noise import TrackerNoise, diagonal_covariance, point_covariance, whitening
from .registration import base_label, base_sets


@dataclass
class Weights:
    """Whitening matrices W (WᵀW = C⁻¹, tracker frame) of the measured points."""

    description: str
    targets: np.ndarray
    """(N,K,3,3), the identity where a target was not measured."""
    base: dict[str, np.ndarray]
    """Per measured base reference with a noise model or its own sx,sy,sz: (3,3), keyed as
    :func:`prrucal.registration.base_points` labels them."""


def _whitening(points: np.ndarray, sigmas: np.ndarray | None, noise: TrackerNoise | None,
               ) -> np.ndarray:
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
        W[~has] = whitening(point_covariance(points[~has], np.zeros(3), noise))
    return W


def measurement_weights(meas: Measurements, noise: TrackerNoise | None) -> Weights | None:
    """The points' whitening from their sx,sy,sz columns and/or ``noise``; None when neither
    is given (then the fit is unweighted)."""
    given = meas.sigmas is not None and bool(np.isfinite(meas.sigmas[meas.mask]).any())
    if not given and noise is None:
        return None
    sig = meas.sigmas[meas.mask] if meas.sigmas is not None else None
    W = np.broadcast_to(np.eye(3), (*meas.mask.shape, 3, 3)).copy()
    W[meas.mask] = _whitening(meas.points[meas.mask], sig, noise)
    labels, pts, sig_b = [], [], []
    for k, (set_name, points) in enumerate(base_sets(meas.base).items()):
        sig = meas.base_sigmas.get(set_name, {})
        for n, y in points.items():
            s = np.asarray(sig.get(n, np.full(3, np.nan)), float)
            if noise is not None or np.isfinite(s).all():
                labels.append(base_label(k, set_name, n))
                pts.append(y)
                sig_b.append(s)
    Wb = _whitening(np.array(pts), np.array(sig_b), noise) if labels else []
    parts = []
    if given:
        parts.append("per-point sx,sy,sz")
    if noise is not None:
        parts.append(f"tracker noise {noise.spec()} (range mm, angle µrad; spherical, from "
                     "the tracker-frame origin)")
    return Weights(" + ".join(parts), W, dict(zip(labels, Wb)))
