"""The state of an identification's iteration, and one step applied to it."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..measurement.registration import Registration
from ..model import error_model as em
from ..model import kinematics as kin


def apply_step(model: kin.Model, reg: Registration, idx: np.ndarray, step: np.ndarray,
               ) -> tuple[kin.Model, Registration]:
    """The model and registration after a step: parameter deviations ``idx``, then REG.*
    (when the step has them)."""
    dev = model.deviation.copy()
    dev[idx] += step[:idx.size]
    if step.size > idx.size:
        # measured in {A}: Rᵀ(y − t) = exp(δφ)·p + δt, so R ← R·exp(δφ), t ← t + R·δt
        dphi, dt = step[idx.size:idx.size + 3], step[idx.size + 3:]
        reg = Registration(reg.R @ kin.rotvec_matrix(dphi), reg.t + reg.R @ dt,
                           reg.identified, reg.residuals)
    return model.with_deviation(dev), reg


@dataclass
class State:
    """The iteration's current estimate and its linearisation."""

    model: kin.Model
    reg: Registration
    pred: em.Prediction
    r: np.ndarray
    """(N,K,3) residuals in {A}."""
    r_base: np.ndarray
    """(M,3) residuals of the base references in {A} (M = 0 unless they are rows)."""
    mounts: np.ndarray | None = None
    """The 6-D probes' mountings R_BP (J,3,3), predicted R_AP (N,J,3,3) and orientation
    residuals e (N,J,3; rad, zero where not measured): :mod:`prrucal.fit.probe_rows`."""
    R_AP: np.ndarray | None = None
    e: np.ndarray | None = None
