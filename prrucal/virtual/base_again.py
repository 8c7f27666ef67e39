"""The base references measured again at the end of a virtual session: the second set
(``pose_id`` ``base-<tag>``) that ``import``'s drift check compares with the first.

Between the two sets the tracker may have drifted: a rigid translation of the instrument by
``drift_mm`` in a random direction, so every later point moves by that much in the tracker
frame (docs: Simulation, drift).
"""

from __future__ import annotations

import re

import numpy as np

from ..errors import PrrucalError
from ..model.robot import BASE_PREFIX, Robot

TAG = re.compile(r"[A-Za-z0-9][A-Za-z0-9-]{0,31}")
"""A set's tag: letters, digits and '-', at most 32 characters (``base-end``, ``base-2``)."""


def set_name(tag: str) -> str:
    """``base-<tag>``; a tag :data:`TAG` does not match raises :class:`PrrucalError`."""
    if not TAG.fullmatch(tag):
        raise PrrucalError(f"base-reference set tag {tag!r}: give 1 to 32 letters, digits "
                           "or '-' (not starting with '-'), e.g. end")
    return BASE_PREFIX + tag


def moved_references(robot: Robot, tracker: np.ndarray, rng: np.random.Generator,
                     drift_mm: float = 0.0) -> np.ndarray:
    """(K, 3) robot.yaml's base references in the tracker frame (``tracker`` maps {A} to
    it), all moved by ``drift_mm`` along one random unit direction drawn from ``rng``; the
    caller adds the fresh noise."""
    xyz = robot.base_reference_array @ tracker[:3, :3].T + tracker[:3, 3]
    direction = rng.standard_normal(3)
    return xyz + drift_mm * direction / np.linalg.norm(direction)
