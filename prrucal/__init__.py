"""prrucal: kinematic calibration of a 3-PRRU parallel manipulator measured with a laser tracker.

The Python API is the names in ``__all__``: the library functions the CLI commands call,
loaded on first use (PEP 562) so that ``import prrucal`` stays light. Units are mm and
radians in memory (tables read from or written to files use degrees, as the CLI does).

Names that equal a submodule (``identify``, ``validate``, ``plan``, ``simulate``,
``compensate``, ``calibration``) stay the submodules; their functions are exported as
``identify_errors``, ``validate_calibration``, ``plan_poses``, ``compensation_table``,
and ``check`` as ``check_robot``.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS: dict[str, tuple[str, str]] = {
    # robot.yaml
    "Robot": ("robot", "Robot"),
    "load_robot": ("robot", "load_robot"),
    "sample_robot_path": ("robot", "sample_robot_path"),
    "check_robot": ("check", "check"),
    # kinematics of a model (nominal: Model.nominal(robot); calibrated: Calibration.model)
    "Model": ("kinematics", "Model"),
    "inverse": ("kinematics", "inverse"),
    "forward": ("kinematics", "forward"),
    # the workflow
    "plan_poses": ("plan", "plan_poses"),
    "make_machine": ("simulate", "make_machine"),
    "simulate_tracker": ("simulate", "simulate_tracker"),
    "measure": ("api", "measure"),
    "import_tracker": ("tracker", "import_tracker"),
    "Measurements": ("measurements", "Measurements"),
    "read_measurements": ("api", "read_measurements"),
    "identify_errors": ("identify", "identify"),
    "Calibration": ("calibration", "Calibration"),
    "calibration_of": ("api", "calibration_of"),
    "save_calibration": ("api", "save_calibration"),
    "load_calibration": ("calibration", "load_calibration"),
    "validate_calibration": ("validate", "validate"),
    "validation_figures": ("validate", "to_json"),
    "parse_grid": ("compensate", "parse_grid"),
    "grid_table": ("compensate", "grid_table"),
    "compensation_table": ("compensate", "compensation_table"),
    # the Monte Carlo study
    "StudyConfig": ("study", "StudyConfig"),
    "run_study": ("study", "run_study"),
    "summarise": ("study", "summarise"),
    "PrrucalError": ("errors", "PrrucalError"),
}

__all__ = ["__version__", *_EXPORTS]

def __getattr__(name: str) -> Any:
    """Load an exported name from its module on first use, and keep it."""
    if name == "__version__":
        from importlib.metadata import version

        value: Any = version("prrucal")
    elif name in _EXPORTS:
        module, attr = _EXPORTS[name]
        value = getattr(importlib.import_module(f"{__name__}.{module}"), attr)
    else:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
