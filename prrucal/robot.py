"""robot.yaml → a validated nominal description of the 3-PRRU manipulator (DESIGN §1–3, §8).

Lengths in mm; angles in the file in degrees, in a :class:`Robot` in radians.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .errors import PrrucalError
from .io import Marks, load_yaml, read_text

LIMB_AZIMUTHS = np.radians([0.0, 120.0, 240.0])
"""φ_i of limbs 1..3 about z of {A} (DESIGN §2)."""


@dataclass(frozen=True)
class Robot:
    """Nominal geometry, limits and the gauge points (targets in {B}, base references in {A})."""

    name: str
    base_radius: float
    platform_radius: float
    link1: float
    link2: float
    reference_height: float
    actuator_limits: tuple[float, float]
    z_limits: tuple[float, float]
    tilt: float
    """Largest |α| and largest |β| (rad), each."""
    targets: dict[str, np.ndarray]
    base_references: dict[str, np.ndarray]
    u_joint_limit: float | None = None
    """Largest U-joint angle away from its reference value (rad), if given."""
    max_condition: float = 1e3
    """Poses whose wrench-matrix condition number exceeds this are near-singular."""
    tracker_noise: float | None = None
    sha256: str = ""
    source: str = ""

    @property
    def d_ref(self) -> float:
        """Actuator value at the reference pose: h − l2 − sqrt(l1² − (r1 − r2)²)."""
        dr = self.base_radius - self.platform_radius
        return self.reference_height - self.link2 - math.sqrt(self.link1**2 - dr**2)

    @property
    def target_names(self) -> list[str]:
        return list(self.targets)

    @property
    def target_array(self) -> np.ndarray:
        """Targets in {B}, (K, 3)."""
        return np.array([self.targets[k] for k in self.targets], dtype=float)

    @property
    def base_reference_array(self) -> np.ndarray:
        """Base references in {A}, (M, 3)."""
        return np.array([self.base_references[k] for k in self.base_references], dtype=float)


def _where(marks: Marks, key: tuple) -> tuple[int | None, int | None]:
    while key and key not in marks:
        key = key[:-1]
    return marks.get(key, (None, None))


class _Reader:
    """Typed access to the parsed YAML with errors that name the key and its position."""

    def __init__(self, data: Any, marks: Marks, path: str) -> None:
        self.data, self.marks, self.path = data, marks, path

    def fail(self, key: tuple, message: str) -> PrrucalError:
        line, col = _where(self.marks, key)
        name = ".".join(str(k) for k in key) or "document"
        return PrrucalError(f"'{name}': {message}", self.path, line, col)

    def get(self, key: tuple, required: bool = True) -> Any:
        node = self.data
        for i, k in enumerate(key):
            if isinstance(node, list) and isinstance(k, int):
                node = node[k]
                continue
            if not isinstance(node, dict):
                raise self.fail(key[:i], "must be a mapping")
            if k not in node:
                if not required:
                    return None
                raise self.fail(key, "missing required key")
            node = node[k]
        return node

    def number(self, key: tuple, required: bool = True, positive: bool = False) -> float | None:
        value = self.get(key, required)
        if value is None and not required:
            return None
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.fail(key, f"must be a number, got {value!r}")
        if not math.isfinite(value):
            raise self.fail(key, "must be finite")
        if positive and value <= 0:
            raise self.fail(key, f"must be > 0, got {value}")
        return float(value)

    def vector(self, key: tuple, size: int) -> np.ndarray:
        value = self.get(key)
        if not isinstance(value, list) or len(value) != size:
            raise self.fail(key, f"must be a list of {size} numbers")
        return np.array([self.number((*key, i)) for i in range(size)])

    def points(self, key: tuple) -> dict[str, np.ndarray]:
        value = self.get(key)
        if not isinstance(value, dict) or not value:
            raise self.fail(key, "must be a non-empty mapping name: [x, y, z]")
        out = {}
        for name in value:
            if not isinstance(name, str) or not name.strip() or "," in name:
                raise self.fail((*key, name), "point names must be non-empty text without commas")
            if name == "base":
                raise self.fail((*key, name), "'base' is reserved for base-reference rows")
            out[name] = self.vector((*key, name), 3)
        return out


def _check_spread(r: _Reader, key: tuple, pts: dict[str, np.ndarray], minimum: int) -> None:
    if len(pts) < minimum:
        return
    arr = np.array(list(pts.values()))
    if np.linalg.matrix_rank(arr - arr.mean(axis=0), tol=1e-6 * (1 + np.abs(arr).max())) < 2:
        raise r.fail(key, "points are collinear or coincide; they cannot define a frame")


def parse_robot(data: Any, marks: Marks, path: str, text: str = "") -> Robot:
    """Validate parsed robot.yaml data; raises :class:`PrrucalError` naming the bad key."""
    r = _Reader(data, marks, path)
    if not isinstance(data, dict):
        raise r.fail((), "robot.yaml must be a mapping with keys name, geometry, limits, "
                         "targets, base_references")
    name = r.get(("name",))
    if not isinstance(name, (str, int)) or not str(name).strip():
        raise r.fail(("name",), "must be a non-empty name")
    g = {k: r.number(("geometry", k), positive=True)
         for k in ("base_radius", "platform_radius", "link1", "link2", "reference_height")}
    if g["link1"] <= abs(g["base_radius"] - g["platform_radius"]):
        raise r.fail(("geometry", "link1"),
                     f"must exceed |base_radius − platform_radius| = "
                     f"{abs(g['base_radius'] - g['platform_radius'])}")
    act = r.vector(("limits", "actuator"), 2)
    zl = r.vector(("limits", "z"), 2)
    for key, lim in ((("limits", "actuator"), act), (("limits", "z"), zl)):
        if lim[0] >= lim[1]:
            raise r.fail(key, f"lower limit {lim[0]} must be below upper limit {lim[1]}")
    tilt = r.number(("limits", "tilt"))
    if not 0 < tilt < 60:
        raise r.fail(("limits", "tilt"), f"must be in (0, 60) degrees, got {tilt}")
    u_lim = r.number(("limits", "u_joint"), required=False, positive=True)
    cond = r.number(("limits", "condition"), required=False, positive=True)
    noise = r.number(("tracker_noise",), required=False, positive=True)
    targets = r.points(("targets",))
    refs = r.points(("base_references",))
    _check_spread(r, ("targets",), targets, 3)
    _check_spread(r, ("base_references",), refs, 3)
    robot = Robot(
        name=str(name), **g,
        actuator_limits=(float(act[0]), float(act[1])),
        z_limits=(float(zl[0]), float(zl[1])),
        tilt=math.radians(tilt),
        targets=targets, base_references=refs,
        u_joint_limit=None if u_lim is None else math.radians(u_lim),
        max_condition=1e3 if cond is None else cond,
        tracker_noise=noise,
        sha256=hashlib.sha256(text.encode()).hexdigest(),
        source=str(path),
    )
    if not robot.z_limits[0] < robot.reference_height < robot.z_limits[1]:
        raise r.fail(("geometry", "reference_height"), "must lie inside limits.z")
    return robot


def load_robot(path: str | Path) -> Robot:
    """Read and validate robot.yaml."""
    text = read_text(path)
    data, marks = load_yaml(path, text)
    return parse_robot(data, marks, str(path), text)


def sample_robot_path() -> Path:
    """The packaged sample robot.yaml."""
    return Path(__file__).parent / "sample_data" / "robot.yaml"
