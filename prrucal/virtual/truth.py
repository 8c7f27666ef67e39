"""The truth YAML of a virtual machine (``simulate --truth``, ``simulate --machine``): writing it
and reading it back, checked against robot.yaml.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ..errors import PrrucalError
from ..io import load_yaml
from ..model.robot import Robot
from .screws import xyz_angles
from .simulate import JOINTS, ErrorSizes, VirtualMachine, _nominal_lines

TRUTH_FORMAT = "prrucal virtual machine 1"
"""The ``format`` line of a truth YAML (``simulate --truth``; read back by ``--machine``)."""

UNITS = {"length": "mm", "angle": "deg"}
MAX_ERROR_SCALE = 100.0
"""Largest ``error_scale`` of a truth file (the tolerances against robot.yaml grow with it)."""
RIGID_TOL = 1e-9
"""Largest |RᵀR − I| entry and |direction| − 1 accepted in a truth file."""


def machine_truth(machine: VirtualMachine) -> dict[str, Any]:
    """Plain-Python description of the machine for a truth YAML (mm, degrees).

    Per limb: each joint's axis direction and point in {A} (reference configuration), the
    actuator offset, M_i, and the realised U defects (signed, see :meth:`VirtualMachine.u_defects`).
    Also the tracker pose ({A} in the tracker frame) as a matrix (the part read back), as
    position + XYZ Euler, and where the tracker stands in {A}. Floats are written exactly,
    so :func:`machine_from_truth` rebuilds the same machine.
    """
    dist, dev = machine.u_defects()
    limbs = {}
    for i in range(3):
        limbs[f"L{i + 1}"] = {
            "axes": {name: {"direction": _floats(machine.directions[i, j]),
                            "point": _floats(machine.points[i, j])}
                     for j, name in enumerate(JOINTS)},
            "actuator_offset": float(machine.offsets[i]),
            "home": [_floats(row) for row in machine.home[i]],
            "u_distance": float(dist[i]),
            "u_angle_deviation_deg": float(np.degrees(dev[i])),
        }
    tr = machine.tracker
    return {
        "format": TRUTH_FORMAT,
        "units": {"length": "mm", "angle": "deg"},
        "d_ref": float(machine.d_ref),
        "error_scale": float(machine.error_scale),
        "limbs": limbs,
        "tracker": {
            "matrix": [_floats(row) for row in tr],
            "position": _floats(tr[:3, 3]),
            "rotation_xyz_deg": _floats(np.degrees(xyz_angles(tr[:3, :3]))),
            "position_in_A": _floats(machine.tracker_position),
        },
    }


def _floats(a: np.ndarray) -> list[float]:
    return [float(v) for v in a]


class _Truth:
    """Typed access to a parsed truth YAML; errors name the file, line, column and key."""

    def __init__(self, data: Any, marks: dict, path: str) -> None:
        self.data, self.marks, self.path = data, marks, path

    def fail(self, key: tuple, message: str) -> PrrucalError:
        at = key
        while at and at not in self.marks:
            at = at[:-1]
        line, col = self.marks.get(at, (None, None))
        return PrrucalError(f"'{'.'.join(map(str, key)) or 'document'}': {message}",
                            self.path, line, col)

    def get(self, key: tuple) -> Any:
        node = self.data
        for i, k in enumerate(key):
            if not isinstance(node, dict):
                raise self.fail(key[:i], "must be a mapping")
            if k not in node:
                raise self.fail(key[:i + 1], "missing (a truth file from 'prrucal simulate "
                                             "--truth' has it)")
            node = node[k]
        return node

    def array(self, key: tuple, shape: tuple[int, ...]) -> np.ndarray:
        value = self.get(key)
        if not _numbers(value) or np.shape(value) != shape:
            what = "a number" if not shape else \
                f"{'×'.join(map(str, shape))} numbers" + (" (a list of rows)" if len(shape) > 1
                                                          else "")
            raise self.fail(key, f"must be {what}")
        out = np.array(value, dtype=float)
        if not np.all(np.isfinite(out)):
            raise self.fail(key, "must be finite")
        return out

    def rigid(self, key: tuple) -> np.ndarray:
        T = self.array(key, (4, 4))
        R = T[:3, :3]
        if np.abs(R.T @ R - np.eye(3)).max() > RIGID_TOL or np.linalg.det(R) < 0 \
                or np.any(T[3] != [0.0, 0.0, 0.0, 1.0]):
            raise self.fail(key, "is not a rigid transform (rotation, translation; last row "
                                 "0 0 0 1)")
        return T


def _numbers(value: Any) -> bool:
    """True for a number or nested lists of numbers (no booleans, no text)."""
    if isinstance(value, list):
        return all(_numbers(v) for v in value)
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def machine_from_truth(data: Any, marks: dict, path: str, robot: Robot) -> VirtualMachine:
    """The machine a truth YAML describes (see :func:`machine_truth`), checked against ``robot``.

    Refused: a wrong ``format``, missing or malformed keys, non-unit directions, non-rigid
    transforms, a ``d_ref`` other than the robot's, and joint lines or attachments farther
    from the robot's nominal ones than errors of the file's ``error_scale`` can explain (the
    machine was made for another robot.yaml).
    """
    r = _Truth(data, marks, path)
    if not isinstance(data, dict):
        raise r.fail((), "a truth file must be a mapping (from 'prrucal simulate --truth')")
    if data.get("format", TRUTH_FORMAT) != TRUTH_FORMAT:
        raise r.fail(("format",), f"expected '{TRUTH_FORMAT}', got {data['format']!r}")
    d_ref = float(r.array(("d_ref",), ()))
    if abs(d_ref - robot.d_ref) > 1e-9 * max(1.0, abs(robot.d_ref)):
        raise r.fail(("d_ref",), f"{d_ref:.6f} mm, but {_robot_label(robot)} gives "
                                 f"{robot.d_ref:.6f} mm: the machine was made for another "
                                 "robot geometry")
    if data.get("units", UNITS) != UNITS:
        raise r.fail(("units",), "must be {length: mm, angle: deg}")
    scale = float(r.array(("error_scale",), ()))
    if not 0 <= scale <= MAX_ERROR_SCALE:
        raise r.fail(("error_scale",), f"must be in 0..{MAX_ERROR_SCALE:g}, not {scale:g}")
    limbs = r.get(("limbs",))
    if not isinstance(limbs, dict) or set(limbs) != {"L1", "L2", "L3"}:
        raise r.fail(("limbs",), "must have exactly the limbs L1, L2, L3")
    dirs, pts, home = np.zeros((3, 5, 3)), np.zeros((3, 5, 3)), np.zeros((3, 4, 4))
    offsets = np.zeros(3)
    for i in range(3):
        limb = ("limbs", f"L{i + 1}")
        for j, name in enumerate(JOINTS):
            dirs[i, j] = r.array((*limb, "axes", name, "direction"), (3,))
            if abs(np.linalg.norm(dirs[i, j]) - 1.0) > RIGID_TOL:
                raise r.fail((*limb, "axes", name, "direction"), "must be a unit vector")
            pts[i, j] = r.array((*limb, "axes", name, "point"), (3,))
        offsets[i] = float(r.array((*limb, "actuator_offset"), ()))
        if abs(offsets[i]) > np.ptp(robot.actuator_limits):
            raise r.fail((*limb, "actuator_offset"), "is larger than the actuator range")
        home[i] = r.rigid((*limb, "home"))
    machine = VirtualMachine(d_ref=d_ref, directions=dirs, points=pts, home=home,
                             offsets=offsets, tracker=r.rigid(("tracker", "matrix")),
                             error_scale=scale)
    _check_near_nominal(r, machine, robot)
    machine.u_shift, machine.u_twist = machine.u_defects()
    return machine


def _robot_label(robot: Robot) -> str:
    return f"robot.yaml '{robot.name}'"


def _check_near_nominal(r: _Truth, machine: VirtualMachine, robot: Robot) -> None:
    """Each joint line within 10σ-sized errors (× max(1, error_scale)) of the nominal one."""
    k = max(1.0, machine.error_scale)
    sz = ErrorSizes()
    tol_angle, tol_point = 10 * k * sz.direction, 10 * k * sz.point + 1e-6
    dirs, pts = _nominal_lines(robot)
    for i in range(3):
        for j, name in enumerate(JOINTS):
            key = ("limbs", f"L{i + 1}", "axes", name)
            angle = np.arccos(np.clip(machine.directions[i, j] @ dirs[i, j], -1, 1))
            off = machine.points[i, j] - pts[i, j]
            dist = np.linalg.norm(off - (off @ dirs[i, j]) * dirs[i, j])
            if angle > tol_angle:
                raise r.fail((*key, "direction"), f"{np.degrees(angle):.3f}° from the nominal "
                             f"{name} axis of {_robot_label(robot)} (at most "
                             f"{np.degrees(tol_angle):.3f}°): made for another robot geometry")
            if dist > tol_point:
                raise r.fail((*key, "point"), f"{dist:.3f} mm from the nominal {name} line of "
                             f"{_robot_label(robot)} (at most {tol_point:.3f} mm): made for "
                             "another robot geometry")
        shift = np.linalg.norm(machine.home[i, :3, 3] - [0.0, 0.0, robot.reference_height])
        if shift > tol_point * np.sqrt(3):
            raise r.fail(("limbs", f"L{i + 1}", "home"), f"{shift:.3f} mm from the nominal "
                         f"attachment (0, 0, reference_height) of {_robot_label(robot)}: made "
                         "for another robot geometry")


def load_machine(path: str | Path, robot: Robot) -> VirtualMachine:
    """Read a truth YAML written by ``prrucal simulate --truth`` (:func:`machine_from_truth`)."""
    data, marks = load_yaml(path)
    return machine_from_truth(data, marks, str(path), robot)
