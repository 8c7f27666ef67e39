"""Figures of a given pose set: the observability index O1 and the condition number of its scaled
identification matrix, over the targets the tracker sees.
"""

from __future__ import annotations

import numpy as np

from ..errors import PrrucalError
from ..fit import identifiability as idf
from ..measurement.visibility import visible_targets
from ..model.robot import Robot
from . import design as ds
from .plan import _condition, _index, _registration


def _set_spectrum(robot: Robot, zab: np.ndarray, kind: str,
                  registration: bool | None) -> np.ndarray:
    """Singular values of the scaled identification matrix of poses zab (N,3), over the
    targets the tracker sees."""
    zab = np.atleast_2d(np.asarray(zab, float))
    if zab.ndim != 2 or zab.shape[1] != 3 or zab.shape[0] == 0:
        raise PrrucalError(f"poses must be an (N, 3) array of z, α, β; got shape {zab.shape}")
    if kind not in idf.MODELS:
        raise PrrucalError(f"unknown model '{kind}' (choose {' or '.join(idf.MODELS)})")
    identified = _registration(robot, registration)
    J, _, T, ok = ds.rows(robot, zab, kind, identified)
    if not identified:  # the parameters' matrix: REG.* are the base references' business
        J = J[..., :-6]
    if not ok.all():
        raise PrrucalError(f"{int((~ok).sum())} of {ok.size} poses are not reachable "
                           f"(first: pose {int(np.flatnonzero(~ok)[0]) + 1})")
    J = J * visible_targets(robot, T)[..., None, None]
    return ds.singular_values(J.reshape(J.shape[0], -1, J.shape[-1]),
                              np.zeros((0, J.shape[-1])))


def observability(robot: Robot, zab: np.ndarray, kind: str = "complete",
                  registration: bool | None = None) -> float:
    """O1 of a pose set zab (N,3): z (mm), α, β (rad); 0 when the set is rank deficient."""
    zab = np.atleast_2d(np.asarray(zab, float))
    return _index(_set_spectrum(robot, zab, kind, registration), zab.shape[0], 1.0)


def condition(robot: Robot, zab: np.ndarray, kind: str = "complete",
              registration: bool | None = None) -> float:
    """Condition number of the scaled identification matrix of a pose set zab (N,3)."""
    return _condition(_set_spectrum(robot, zab, kind, registration))
