"""What the Python API adds to the library: the compositions the CLI commands make inline.

Reading a measurement file into arrays, a simulated measurement as :class:`Measurements`,
and a :class:`Calibration` straight from an identification result (no file round trip).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from .fit import calibration as cal
from .io import write_text
from .measurement import tables
from .measurement.measurements import Measurements, from_table
from .model.robot import Robot
from .virtual.simulate import measurements_of as measure

__all__ = ["calibration_of", "measure", "read_measurements", "save_calibration"]

if TYPE_CHECKING:
    from .fit.identify import Result


def read_measurements(path: str | Path, robot: Robot) -> Measurements:
    """A measurement CSV (``pose_id,target,d1,d2,d3,x,y,z``, tracker frame, mm) as arrays."""
    return from_table(tables.read_measurements(path), robot, str(path))


def calibration_of(result: Result, robot: Robot, measurements: str = "") -> cal.Calibration:
    """The calibration of an identification result, as :func:`load_calibration` would read
    it back from the YAML that ``save_calibration`` writes (``source`` is ``<memory>``)."""
    return cal.Calibration(result.model, result.registration, result.kind, "<memory>",
                           cal.to_dict(result, robot, measurements))


def save_calibration(result: Result, robot: Robot, path: str | Path,
                     measurements: str = "") -> None:
    """Write the calibration YAML of ``result`` atomically (what ``prrucal identify`` writes)."""
    write_text(path, cal.dumps(result, robot, measurements))
