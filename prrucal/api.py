"""What the Python API adds to the library: the compositions the CLI commands make inline.

Reading a measurement file into arrays, a simulated measurement as :class:`Measurements`,
and a :class:`Calibration` straight from an identification result (no file round trip).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from . import calibration as cal
from . import simulate as sim
from . import tables
from .io import write_text
from .measurements import Measurements, from_table
from .noise import TrackerNoise
from .robot import Robot

if TYPE_CHECKING:
    from .identify import Result


def read_measurements(path: str | Path, robot: Robot) -> Measurements:
    """A measurement CSV (``pose_id,target,d1,d2,d3,x,y,z``, tracker frame, mm) as arrays."""
    return from_table(tables.read_measurements(path), robot, str(path))


def measure(robot: Robot, machine: sim.VirtualMachine, d: np.ndarray,
            rng: np.random.Generator | int | None = None, noise: float = 0.01,
            pose_ids: Sequence[Any] | None = None,
            tracker_noise: TrackerNoise | None = None) -> Measurements:
    """The virtual tracker's measurements of ``machine`` at setpoints d (N,3) mm, as
    :func:`simulate.measure` makes them (tracker frame; targets it cannot see are masked).

    Gaussian noise of σ = ``noise`` mm per coordinate, or the spherical ``tracker_noise``,
    drawn from ``rng`` (a Generator or a seed). Pose ids are P000, P001, … unless given.
    """
    d = np.atleast_2d(np.asarray(d, float))
    ids = [f"P{k:03d}" for k in range(d.shape[0])] if pose_ids is None else list(pose_ids)
    m = sim.measure(robot, machine, d, ids, np.random.default_rng(rng), noise, tracker_noise)
    return Measurements(m.pose_ids, d, m.points, m.seen, m.base)


def calibration_of(result: Result, robot: Robot, measurements: str = "") -> cal.Calibration:
    """The calibration of an identification result, as :func:`load_calibration` would read
    it back from the YAML that ``save_calibration`` writes (``source`` is ``<memory>``)."""
    return cal.Calibration(result.model, result.registration, result.kind, "<memory>",
                           cal.to_dict(result, robot, measurements))


def save_calibration(result: Result, robot: Robot, path: str | Path,
                     measurements: str = "") -> None:
    """Write the calibration YAML of ``result`` atomically (what ``prrucal identify`` writes)."""
    write_text(path, cal.dumps(result, robot, measurements))
