"""prrucal: kinematic calibration of a 3-PRRU parallel manipulator measured with a laser tracker.

The Python API is the names in ``__all__``: the library functions the CLI commands call,
loaded on first use (PEP 562) so that ``import prrucal`` stays light. Units are mm and
radians in memory (tables read from or written to files use degrees, as the CLI does).
Each exported function runs under :func:`prrucal.api.entry_point`: BLAS on one thread (as the
CLI; ``prrucal.api.BLAS_THREADS`` changes it) and a sentence (:class:`PrrucalError`) for an
argument of the wrong kind; ``__wrapped__`` is the library function itself.

No exported name is also a module or stage package (``prrucal.plan`` is the planning
stage): ``identify`` is exported as ``identify_errors``, ``validate`` as
``validate_calibration``, ``plan`` as ``plan_poses``, ``check`` as ``check_robot``.
The stages (model, measurement, fit, plan, deliver, virtual, cli) are described in their
own ``__init__.py``.
"""
# ruff: noqa: F401  (the TYPE_CHECKING imports are the exported names, for static tools)

from __future__ import annotations

import importlib
import inspect
from typing import TYPE_CHECKING, Any

_EXPORTS: dict[str, tuple[str, str]] = {
    # robot.yaml
    "Robot": ("model.robot", "Robot"),
    "load_robot": ("model.robot", "load_robot"),
    "sample_robot_path": ("model.robot", "sample_robot_path"),
    "check_robot": ("plan.check", "check"),
    # kinematics of a model (nominal: Model.nominal(robot); calibrated: Calibration.model)
    "Model": ("model.kinematics", "Model"),
    "inverse": ("model.kinematics", "inverse"),
    "forward": ("model.kinematics", "forward"),
    "ik_table": ("plan.poses", "ik_table"),
    "fk_table": ("plan.poses", "fk_table"),
    # the workflow
    "plan_poses": ("plan.plan", "plan_poses"),
    "write_poses": ("api", "write_poses"),
    "write_setpoints": ("api", "write_setpoints"),
    "make_machine": ("virtual.simulate", "make_machine"),
    "simulate_tracker": ("virtual.simulate", "simulate_tracker"),
    "measure": ("virtual.simulate", "measurements_of"),
    "write_tracker": ("api", "write_tracker"),
    "TrackerNoise": ("model.robot", "TrackerNoise"),
    "parse_tracker_noise": ("measurement.noise", "parse_tracker_noise"),
    "noise_model": ("measurement.noise", "noise_model"),
    "import_tracker": ("measurement.tracker", "import_tracker"),
    "write_measurements": ("api", "write_measurements"),
    "tracker_noise_of": ("measurement.static", "read_static"),
    "Measurements": ("measurement.measurements", "Measurements"),
    "read_measurements": ("api", "read_measurements"),
    "measurement_weights": ("api", "measurement_weights"),
    "identify_errors": ("fit.identify", "identify"),
    "Calibration": ("fit.calibration", "Calibration"),
    "calibration_of": ("api", "calibration_of"),
    "default_prior": ("fit.identifiability", "default_prior"),
    "save_calibration": ("api", "save_calibration"),
    "load_calibration": ("fit.calibration", "load_calibration"),
    "validate_calibration": ("deliver.validate", "validate"),
    "validation_figures": ("deliver.validate", "to_json"),
    "parse_grid": ("deliver.compensate", "parse_grid"),
    "grid_table": ("deliver.compensate", "grid_table"),
    "compensation_table": ("deliver.compensate", "compensation_table"),
    "write_compensation": ("api", "write_compensation"),
    "write_report": ("api", "write_report"),
    # the Monte Carlo study
    "StudyConfig": ("virtual.study", "StudyConfig"),
    "run_study": ("virtual.study", "run_study"),
    "summarise": ("virtual.study", "summarise"),
    "PrrucalError": ("errors", "PrrucalError"),
}

if TYPE_CHECKING:  # the same names, for type checkers, IDEs and the docs' reference (griffe)
    from .api import (
        calibration_of,
        measurement_weights,
        read_measurements,
        save_calibration,
        write_compensation,
        write_measurements,
        write_poses,
        write_report,
        write_setpoints,
        write_tracker,
    )
    from .deliver.compensate import compensation_table, grid_table, parse_grid
    from .deliver.validate import to_json as validation_figures
    from .deliver.validate import validate as validate_calibration
    from .errors import PrrucalError
    from .fit.calibration import Calibration, load_calibration
    from .fit.identifiability import default_prior
    from .fit.identify import identify as identify_errors
    from .measurement.measurements import Measurements
    from .measurement.noise import noise_model, parse_tracker_noise
    from .measurement.static import read_static as tracker_noise_of
    from .measurement.tracker import import_tracker
    from .model.kinematics import Model, forward, inverse
    from .model.robot import Robot, TrackerNoise, load_robot, sample_robot_path
    from .plan.check import check as check_robot
    from .plan.plan import plan_poses
    from .plan.poses import fk_table, ik_table
    from .virtual.simulate import make_machine, simulate_tracker
    from .virtual.simulate import measurements_of as measure
    from .virtual.study import StudyConfig, run_study, summarise


__all__ = ["__version__", *_EXPORTS]

def __getattr__(name: str) -> Any:
    """Load an exported name from its module on first use, and keep it."""
    if name == "__version__":
        from importlib.metadata import version

        value: Any = version("prrucal")
    elif name in _EXPORTS:
        module, attr = _EXPORTS[name]
        value = getattr(importlib.import_module(f"{__name__}.{module}"), attr)
        if inspect.isfunction(value):
            from .api import entry_point

            value = entry_point(value, name)
    else:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
