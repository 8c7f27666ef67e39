"""robot.yaml → a validated nominal description of the 3-PRRU manipulator (README: "robot.yaml").

Lengths in mm; angles in the file in degrees, in a :class:`Robot` in radians.
"""

from __future__ import annotations

import dataclasses
import difflib
import hashlib
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import PrrucalError
from ..io import Marks, load_yaml, read_text
from ..numbers import LENGTH

BASE = "base"
"""The reserved ``pose_id`` of base-reference rows."""
BASE_PREFIX = "base-"
"""``base-<tag>`` (any case): the base references measured again (README)."""

LIMB_AZIMUTHS = np.radians([0.0, 120.0, 240.0])
"""φ_i of limbs 1..3 about z of {A} (README: "The machine and its frames")."""

KEYS: dict[tuple, tuple[str, ...]] = {
    (): ("name", "geometry", "limits", "targets", "base_references", "tracker", "tracker_noise",
         "tolerances", "base_reference_sigma", "acceptance"),
    ("geometry",): ("base_radius", "platform_radius", "link1", "link2", "reference_height"),
    ("limits",): ("actuator", "z", "tilt", "u_joint", "condition"),
    ("tracker",): ("position", "acceptance_angle", "noise"),
    ("tracker", "noise"): ("range", "angle", "azimuth", "elevation", "orientation"),
    ("tolerances",): ("length", "angle"),
    ("acceptance",): ("rms", "max"),
}
"""The keys robot.yaml may have, per mapping; anything else is refused (with a close match)."""
TARGET_KEYS = ("position", "normal", "six_dof", "orientation", "acceptance_angle")
"""The keys of a target given as a mapping ``NAME: {position: [...], …}``."""


@dataclass(frozen=True)
class TrackerNoise:
    """1-sigma tracker noise: ``range`` along the beam (mm), ``azimuth`` and ``elevation``
    encoder angles (rad); ``angle`` alone is the shorthand for both (and, given both, their
    RMS)."""

    range: float
    angle: float | None = None
    azimuth: float | None = None
    elevation: float | None = None
    orientation: float | None = None
    """A 6-D probe's orientation noise (rad, 1-sigma per axis), if given."""

    def __post_init__(self) -> None:
        if self.azimuth is None or self.elevation is None:
            if self.angle is None:
                raise ValueError("TrackerNoise needs angle, or azimuth and elevation")
            object.__setattr__(self, "azimuth", self.angle)
            object.__setattr__(self, "elevation", self.angle)
        elif self.angle is None:
            object.__setattr__(self, "angle",
                               math.sqrt((self.azimuth**2 + self.elevation**2) / 2))

    def spec(self) -> str:
        """The command-line form ``range=MM,angle=URAD`` (or ``azimuth=…,elevation=…``;
        ``,orientation=URAD`` when given)."""
        tail = "" if self.orientation is None else f",orientation={self.orientation * 1e6:g}"
        if self.azimuth == self.elevation:
            return f"range={self.range:g},angle={self.angle * 1e6:g}{tail}"
        return (f"range={self.range:g},azimuth={self.azimuth * 1e6:g},"
                f"elevation={self.elevation * 1e6:g}{tail}")


def base_set(pose_id: str) -> str | None:
    """The canonical base-reference set of ``pose_id`` (``base`` or ``base-<tag>`` in lower
    case), or None for a pose."""
    if "b" not in pose_id and "B" not in pose_id:  # the only characters folding to a 'b'
        return None
    key = pose_id.strip().casefold()
    if key == BASE or (key.startswith(BASE_PREFIX) and len(key) > len(BASE_PREFIX)):
        return key
    return None


def unknown_name(kind: str, name: str, known: Sequence[str]) -> str:
    """Message for a name missing from robot.yaml, with a close match if there is one."""
    close = difflib.get_close_matches(name, list(known), n=1, cutoff=0.6)
    hint = f" — did you mean '{close[0]}'?" if close else ""
    return f"unknown {kind} '{name}' (robot.yaml has {', '.join(known)}){hint}"


@dataclass(frozen=True)
class Tolerances:
    """1-sigma manufacturing tolerance of every geometric parameter (robot.yaml
    ``tolerances``): ``length`` (mm) and ``angle`` (rad; mrad in the file)."""

    length: float
    angle: float


@dataclass(frozen=True)
class Acceptance:
    """The machine's acceptance limits (robot.yaml ``acceptance``, mm): RMS and largest 3-D
    error of the held-out targets in {A}, either or both (the report's verdict)."""

    rms: float | None = None
    max: float | None = None


@dataclass(frozen=True)
class Tracker:
    """Where the laser tracker stands and how it sees (robot.yaml ``tracker``)."""

    position: np.ndarray | None = None
    """Tracker position in {A} (mm), for planning and simulation."""
    acceptance_angle: float | None = None
    """SMR acceptance half-angle (rad): a target is visible when its nest axis points within it."""
    noise: TrackerNoise | None = None
    """1-sigma instrument noise (range mm, angle rad)."""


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
    """Legacy ``tracker_noise`` key: isotropic 1-sigma per coordinate (mm), informative."""
    target_normals: dict[str, np.ndarray] = field(default_factory=dict)
    """Unit nest axes in {B} of the targets that give a ``normal`` (others: always visible)."""
    tracker: Tracker | None = None
    tolerances: Tolerances | None = None
    """The prior ``identify`` uses by default; not part of the robot's identity (sha256)."""
    target_acceptance: dict[str, float] = field(default_factory=dict)
    """Targets' own acceptance half-angles (rad; a 6-D probe's cone), where given: instead of
    ``tracker.acceptance_angle`` for them."""
    probes: dict[str, np.ndarray | None] = field(default_factory=dict)
    """6-D probes (targets with ``six_dof: true``): name → the probe frame's orientation in
    {B} (3×3, from ``orientation: [rx, ry, rz]``, deg, XYZ), or None when unknown."""
    base_reference_sigma: float | None = None
    """The base references' 1-sigma per coordinate as measured (mm; e.g. averaged shots), for
    ``plan`` (``--base-noise`` overrides it); not part of the robot's identity."""
    acceptance: Acceptance | None = None
    """The report's acceptance limits; not part of the robot's identity (sha256)."""
    sha256: str = ""
    """sha256 of :func:`canonical` content (numbers and names; comments and layout do not count)."""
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


def _as_text_hint(value: Any) -> str:
    """Why YAML read a number as text: an exponent without a decimal point or sign."""
    try:
        float(value)
    except (TypeError, ValueError):
        return ""
    return " (YAML reads this as text: write exponents with a point and a sign, e.g. 2.5e+2)"


def _where(marks: Marks, key: tuple) -> tuple[int | None, int | None]:
    while key and key not in marks:
        key = key[:-1]
    return marks.get(key, (None, None))


MAX_NUMBER = 1e6
"""Largest |number| of robot.yaml: mm (1 km) or deg; beyond, it means nothing here."""
MAX_CONDITION = 1e12
MAX_POINTS = 1000
"""Most targets (and most base references) a robot.yaml may list."""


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
            raise self.fail(key, f"must be a number, got {value!r}" + _as_text_hint(value))
        if not math.isfinite(value):
            raise self.fail(key, "must be finite")
        bound = MAX_CONDITION if key == ("limits", "condition") else MAX_NUMBER
        if abs(value) > bound:
            raise self.fail(key, f"must be within ±{bound:g} (mm, deg), got {value:g}")
        if positive and value <= 0:
            raise self.fail(key, f"must be > 0, got {value}")
        return float(value)

    def vector(self, key: tuple, size: int) -> np.ndarray:
        value = self.get(key)
        if not isinstance(value, list) or len(value) != size:
            raise self.fail(key, f"must be a list of {size} numbers")
        return np.array([self.number((*key, i)) for i in range(size)])

    def known_keys(self, key: tuple, allowed: tuple[str, ...]) -> None:
        """Refuse a key of the mapping at ``key`` that is not in ``allowed`` (did you mean …?)."""
        node = self.get(key, required=False) if key else self.data
        if not isinstance(node, dict):
            return
        for k in node:
            if k not in allowed:
                close = difflib.get_close_matches(str(k), allowed, n=1)
                hint = f"; did you mean '{close[0]}'?" if close else \
                    f" (known keys: {', '.join(allowed)})"
                raise self.fail((*key, k), f"unknown key{hint}")

    def points(self, key: tuple, with_normals: bool = False
               ) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
        """Named points ``name: [x, y, z]`` or ``name: {position: [...], normal: [...]}``."""
        value = self.get(key)
        if not isinstance(value, dict) or not value:
            raise self.fail(key, "must be a non-empty mapping name: [x, y, z]")
        if len(value) > MAX_POINTS:
            raise self.fail(key, f"{len(value):,} points: at most {MAX_POINTS:,} are accepted")
        out, normals = {}, {}
        for name in value:
            if not isinstance(name, str) or not name.strip() or "," in name:
                raise self.fail((*key, name), "point names must be non-empty text without commas")
            if base_set(name) is not None:  # any case, as in the tables
                raise self.fail((*key, name), "'base' and 'base-…' are reserved for "
                                              "base-reference rows")
            if with_normals and isinstance(value[name], dict):
                self.known_keys((*key, name), TARGET_KEYS)
                out[name] = self.vector((*key, name, "position"), 3)
                if "normal" in value[name]:
                    n = self.vector((*key, name, "normal"), 3)
                    if np.linalg.norm(n) < 1e-9:
                        raise self.fail((*key, name, "normal"), "must not be the zero vector")
                    normals[name] = n / np.linalg.norm(n)
            else:
                out[name] = self.vector((*key, name), 3)
        return out, normals


def _probes(r: _Reader) -> dict[str, np.ndarray | None]:
    """The targets with ``six_dof: true`` → their frame's orientation in {B} (``orientation:
    [rx, ry, rz]``, deg, intrinsic XYZ as R_AB) or None (unknown: identified with the fit)."""
    out: dict[str, np.ndarray | None] = {}
    for name, spec in r.get(("targets",)).items():
        if not isinstance(spec, dict):
            continue
        six = spec.get("six_dof", False)
        if not isinstance(six, bool):
            raise r.fail(("targets", name, "six_dof"), f"must be true or false, got {six!r}")
        if "orientation" in spec and not six:
            raise r.fail(("targets", name, "orientation"), "an orientation needs six_dof: true "
                         "(only a 6-D probe measures its orientation)")
        if six:
            angles = (r.vector(("targets", name, "orientation"), 3)
                      if "orientation" in spec else None)
            if angles is not None and np.abs(angles).max() > 360:
                raise r.fail(("targets", name, "orientation"), "angles must be within ±360 deg")
            out[name] = None if angles is None else _xyz_matrix(np.radians(angles))
    return out


def _acceptances(r: _Reader) -> dict[str, float]:
    """Targets' own ``acceptance_angle`` (deg, in (0, 90]) → rad."""
    out = {}
    for name, spec in r.get(("targets",)).items():
        if isinstance(spec, dict) and "acceptance_angle" in spec:
            key = ("targets", name, "acceptance_angle")
            value = r.number(key, positive=True)
            if value > 90:
                raise r.fail(key, f"must be in (0, 90] degrees, got {value}")
            out[name] = math.radians(value)
    return out


def _xyz_matrix(angles: np.ndarray) -> np.ndarray:
    """Rx(a)·Ry(b)·Rz(c) (rad), the convention of R_AB (DESIGN: frames)."""
    from scipy.spatial.transform import Rotation

    return Rotation.from_euler("XYZ", angles).as_matrix()


def _check_spread(r: _Reader, key: tuple, pts: dict[str, np.ndarray], minimum: int) -> None:
    if len(pts) < minimum:
        return
    arr = np.array(list(pts.values()))
    if np.linalg.matrix_rank(arr - arr.mean(axis=0), tol=1e-6 * (1 + np.abs(arr).max())) < 2:
        raise r.fail(key, "points are collinear or coincide; they cannot define a frame")


def _tracker(r: _Reader) -> Tracker | None:
    """The optional ``tracker`` section (position mm, acceptance_angle deg, noise mm / µrad)."""
    if r.get(("tracker",), required=False) is None:
        return None
    if not isinstance(r.get(("tracker",)), dict):
        raise r.fail(("tracker",), "must be a mapping with position, acceptance_angle, noise")
    pos = r.vector(("tracker", "position"), 3) if r.get(("tracker", "position"), False) \
        is not None else None
    acc = r.number(("tracker", "acceptance_angle"), required=False)
    if acc is not None and not 0 < acc <= 90:
        raise r.fail(("tracker", "acceptance_angle"), f"must be in (0, 90] degrees, got {acc}")
    noise = None
    if r.get(("tracker", "noise"), required=False) is not None:
        if not isinstance(r.get(("tracker", "noise")), dict):
            raise r.fail(("tracker", "noise"), "must be a mapping {range: MM, angle: URAD}")
        noise = _noise(r)
    return Tracker(position=pos, acceptance_angle=None if acc is None else math.radians(acc),
                   noise=noise)


def _noise(r: _Reader) -> TrackerNoise:
    """``tracker.noise``: range (mm) and angle, or azimuth and elevation (µrad)."""
    key = ("tracker", "noise")
    given = r.get(key)
    rng = r.number((*key, "range"), positive=True)
    if "azimuth" in given or "elevation" in given:
        if "angle" in given:
            raise r.fail((*key, "angle"), "give angle, or azimuth and elevation, not both")
        az = r.number((*key, "azimuth"), positive=True)
        el = r.number((*key, "elevation"), positive=True)
        return TrackerNoise(range=rng, azimuth=az * 1e-6, elevation=el * 1e-6,
                            orientation=_orientation_noise(r))
    return TrackerNoise(range=rng, angle=r.number((*key, "angle"), positive=True) * 1e-6,
                        orientation=_orientation_noise(r))


MAX_ORIENTATION_NOISE = 0.1
"""Largest accepted ``tracker.noise.orientation`` (rad; 100 000 µrad = 5.7°)."""


def _orientation_noise(r: _Reader) -> float | None:
    """``tracker.noise.orientation`` (µrad, 1-sigma per axis of a 6-D probe) → rad."""
    key = ("tracker", "noise", "orientation")
    value = r.number(key, required=False, positive=True)
    if value is not None and value * 1e-6 > MAX_ORIENTATION_NOISE:
        raise r.fail(key, f"must be at most {MAX_ORIENTATION_NOISE * 1e6:g} µrad, got {value:g}")
    return None if value is None else value * 1e-6


def _tolerances(r: _Reader) -> Tolerances | None:
    """The optional ``tolerances: {length: MM, angle: MRAD}`` section (both > 0)."""
    if r.get(("tolerances",), required=False) is None:
        return None
    if not isinstance(r.get(("tolerances",)), dict):
        raise r.fail(("tolerances",), "must be a mapping {length: MM, angle: MRAD}")
    length = r.number(("tolerances", "length"), positive=True)
    angle = r.number(("tolerances", "angle"), positive=True)
    return Tolerances(length, angle * 1e-3)


def _acceptance(r: _Reader) -> Acceptance | None:
    """The optional ``acceptance: {rms: MM, max: MM}`` section (either or both, > 0)."""
    if r.get(("acceptance",), required=False) is None:
        return None
    if not isinstance(r.get(("acceptance",)), dict) or not r.get(("acceptance",)):
        raise r.fail(("acceptance",), "must be a mapping {rms: MM, max: MM} (either or both)")
    rms = r.number(("acceptance", "rms"), required=False, positive=True)
    top = r.number(("acceptance", "max"), required=False, positive=True)
    if rms is not None and top is not None and top < rms:
        raise r.fail(("acceptance", "max"), f"max {top:g} mm is below rms {rms:g} mm")
    return Acceptance(rms, top)


def _check_tracker_outside(r: _Reader, robot: Robot) -> None:
    """A tracker inside the machine's working volume cannot be right."""
    t = robot.tracker
    if t is None or t.position is None:
        return
    radius = max(robot.base_radius, robot.platform_radius) + robot.link1
    if math.hypot(t.position[0], t.position[1]) < radius and \
            -robot.link1 < t.position[2] < robot.z_limits[1] + robot.link2:
        raise r.fail(("tracker", "position"), f"{t.position.tolist()} lies inside the "
                     f"machine (within {radius:.0f} mm of its axis); give the tracker's place in "
                     "{A}, mm")


def canonical(robot: Robot) -> dict[str, Any]:
    """The robot's content as flat ``key: value`` (file units: mm, deg, µrad), for identity."""
    out: dict[str, Any] = {"name": robot.name}
    for k in KEYS[("geometry",)]:
        out[f"geometry.{k}"] = float(getattr(robot, k))
    out["limits.actuator"] = [float(v) for v in robot.actuator_limits]
    out["limits.z"] = [float(v) for v in robot.z_limits]
    out["limits.tilt"] = math.degrees(robot.tilt)
    if robot.u_joint_limit is not None:
        out["limits.u_joint"] = math.degrees(robot.u_joint_limit)
    out["limits.condition"] = float(robot.max_condition)
    for name, p in robot.targets.items():
        out[f"targets.{name}"] = [float(v) for v in p]
        if name in robot.target_normals:
            out[f"targets.{name}.normal"] = [float(v) for v in robot.target_normals[name]]
        if name in robot.target_acceptance:
            out[f"targets.{name}.acceptance_angle"] = math.degrees(robot.target_acceptance[name])
        if name in robot.probes:
            R = robot.probes[name]
            out[f"targets.{name}.six_dof"] = True
            if R is not None:
                out[f"targets.{name}.orientation"] = [float(v) for v in R.ravel()]
    for name, p in robot.base_references.items():
        out[f"base_references.{name}"] = [float(v) for v in p]
    t = robot.tracker
    if t is not None:
        if t.position is not None:
            out["tracker.position"] = [float(v) for v in t.position]
        if t.acceptance_angle is not None:
            out["tracker.acceptance_angle"] = math.degrees(t.acceptance_angle)
        if t.noise is not None:
            out["tracker.noise.range"] = t.noise.range
            if t.noise.azimuth == t.noise.elevation:
                out["tracker.noise.angle"] = t.noise.angle * 1e6
            else:
                out["tracker.noise.azimuth"] = t.noise.azimuth * 1e6
                out["tracker.noise.elevation"] = t.noise.elevation * 1e6
            if t.noise.orientation is not None:
                out["tracker.noise.orientation"] = t.noise.orientation * 1e6
    if robot.tracker_noise is not None:
        out["tracker_noise"] = robot.tracker_noise
    return {k: _rounded(v) for k, v in out.items()}


def _rounded(value: Any) -> Any:
    """Numbers to 12 significant digits, so a value read back from text compares equal."""
    if isinstance(value, list):
        return [_rounded(v) for v in value]
    return float(f"{value:.12g}") if isinstance(value, float) else value


def content_sha256(content: dict[str, Any]) -> str:
    """sha256 of canonical content (sorted keys, compact JSON)."""
    return hashlib.sha256(json.dumps(content, sort_keys=True, separators=(",", ":"))
                          .encode()).hexdigest()


def differences(a: dict[str, Any], b: dict[str, Any]) -> list[str]:
    """Keys of two canonical contents whose values differ (or that only one has)."""
    return sorted(k for k in set(a) | set(b) if a.get(k) != b.get(k))


def parse_robot(data: Any, marks: Marks, path: str) -> Robot:
    """Validate parsed robot.yaml data; raises :class:`PrrucalError` naming the bad key."""
    r = _Reader(data, marks, path)
    if not isinstance(data, dict):
        raise r.fail((), "robot.yaml must be a mapping with keys name, geometry, limits, "
                         "targets, base_references")
    for key, allowed in KEYS.items():
        r.known_keys(key, allowed)
    name = r.get(("name",))
    if not isinstance(name, (str, int)) or not str(name).strip():
        raise r.fail(("name",), "must be a non-empty name")
    g = {k: r.number(("geometry", k), positive=True)
         for k in ("base_radius", "platform_radius", "link1", "link2", "reference_height")}
    for k, v in g.items():
        if LENGTH.problem(v) is not None:
            raise r.fail(("geometry", k), LENGTH.problem(v))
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
    targets, normals = r.points(("targets",), with_normals=True)
    refs, _ = r.points(("base_references",))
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
        target_normals=normals,
        tracker=_tracker(r),
        tolerances=_tolerances(r),
        probes=_probes(r),
        target_acceptance=_acceptances(r),
        base_reference_sigma=r.number(("base_reference_sigma",), required=False, positive=True),
        acceptance=_acceptance(r),
        source=str(path),
    )
    if not robot.z_limits[0] < robot.reference_height < robot.z_limits[1]:
        raise r.fail(("geometry", "reference_height"), "must lie inside limits.z")
    _check_tracker_outside(r, robot)
    return dataclasses.replace(robot, sha256=content_sha256(canonical(robot)))


def load_robot(path: str | Path) -> Robot:
    """Read and validate a robot.yaml (every key: the robot.yaml page), as ``--robot`` does.

    Example: ``robot = prrucal.load_robot("robot.yaml")``.

    :param path: the file; lengths mm, angles degrees.
    :returns: the :class:`Robot`, angles in radians; a bad file raises :class:`PrrucalError`
        with ``file:line:column``.
    """
    text = read_text(path)
    data, marks = load_yaml(path, text)
    return parse_robot(data, marks, str(path))


def sample_robot_path() -> Path:
    """The packaged sample robot.yaml (the README's and the Guide's machine).

    Example: ``robot = prrucal.load_robot(prrucal.sample_robot_path())``.

    :returns: its path.
    """
    return Path(__file__).parent.parent / "sample_data" / "robot.yaml"


def with_tracker_noise(robot: Robot, noise: TrackerNoise) -> Robot:
    """``robot`` with ``noise`` as its tracker's (``--tracker-noise`` over robot.yaml's)."""
    tracker = dataclasses.replace(robot.tracker or Tracker(), noise=noise)
    return dataclasses.replace(robot, tracker=tracker)
