"""Compensation table (README: File formats): corrected setpoints for a controller.

For each node (z, α, β) — a grid or the poses of a poses CSV — the table holds the nominal
setpoints (IK of the nominal model), the corrected setpoints (IK of the calibrated model for
the same (z, α, β), exactly ``inverse(calibration.model, …).d``), the offsets
``corrected = nominal + offset`` and the calibrated model's parasitic x, y, γ (the pose the
platform really takes). Nodes where either model has no IK, or an actuator is beyond its
limits, go to a separate ``unreachable`` list with the reason; nodes outside the z or tilt
limits are computed all the same and carry ``outside_limits: true``. Lengths mm, angles deg.

Grid order: z slowest, β fastest (``for z: for alpha: for beta``); every node keeps its
``index`` in that order, so the gaps left by unreachable nodes are visible.

On a grid the table states its **interpolation error** (:func:`interpolation_error`): how far
the trilinear interpolation of the node offsets (what a controller does,
:mod:`prrucal.deliver.controller`) is from the exact offsets between the nodes; :func:`refine`
halves
grid steps until it is small enough. :func:`dumps` writes the YAML, :func:`dumps_csv` the
flat table.
"""

from __future__ import annotations

import datetime as dt
import hashlib
import math
import re
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import PrrucalError
from ..fit.calibration import Calibration
from ..io import load_yaml
from ..model import kinematics as kin
from ..model.robot import Robot
from ..numbers import ANGLE, COORDINATE
from .interpolation import TableGrid
from .table_text import (  # noqa: F401  (the table as text: re-exported)
    csv_columns,
    csv_row,
    dumps,
    dumps_csv,
    output_format,
)

FORMAT = "prrucal-compensation/1"
AXES = ("z", "alpha", "beta")
"""Grid axes, slowest first: z (mm), alpha and beta (deg)."""
MAX_NODES = 100_000
CHECK_CAP = 3000
"""At most this many check points of each kind (cell centres, midpoints along each axis)."""
RANDOM_POINTS = 500
"""Random check points inside the grid."""
CHUNK = 10_000
"""Poses per IK batch (bounds the memory of the Newton systems)."""
USABLE = ("ok", "workspace_limit")
"""IK statuses of a node the table lists (outside the z/tilt limits: computed and marked)."""
GRID_DECIMALS = 9
"""Grid values are rounded to this many decimals (removes start + k·step float noise)."""
_NUMBER = r"[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?"
_AXIS = re.compile(r"\s*(?P<name>[A-Za-z_]\w*)\s*=\s*(?P<spec>.*?)\s*")


# ---------------------------------------------------------------- grid


def _value(text: str, what: str, part: str) -> float:
    if not re.fullmatch(_NUMBER, text.strip()) or not math.isfinite(float(text)):
        raise PrrucalError(f"grid: {what} {text.strip()!r} in '{part}' is not a number")
    return float(text)


def axis_values(start: float, stop: float, step: float) -> np.ndarray:
    """start, start + k·step, … up to stop; stop included when on the grid (within 1e-9·step).

    Values are rounded to :data:`GRID_DECIMALS` decimals.
    """
    n = math.floor((stop - start) / step + 1e-9) + 1
    values = np.round(start + step * np.arange(n), GRID_DECIMALS)
    if abs(values[-1] - stop) <= 1e-9 * step:
        values[-1] = stop
    return values


def _parse_axis(part: str) -> tuple[str, dict[str, float]]:
    """``name=start:stop:step`` (or ``name=value``) → name and its definition."""
    m = _AXIS.fullmatch(part)
    if m is None:
        raise PrrucalError(f"grid: '{part.strip()}' is not name=start:stop:step")
    name, fields = m["name"].lower(), m["spec"].split(":")
    if name not in AXES:
        raise PrrucalError(f"grid: unknown axis '{m['name']}' in '{part.strip()}' "
                           f"(use {', '.join(AXES)})")
    allowed = COORDINATE if name == "z" else ANGLE
    if len(fields) == 1:
        v = allowed.check(_value(fields[0], "value", part.strip()), f"grid: {name}")
        return name, {"start": v, "stop": v, "step": 1.0}
    if len(fields) != 3:
        raise PrrucalError(f"grid: '{part.strip()}' has {len(fields)} numbers after '='; "
                           f"give {name}=start:stop:step (three) or {name}=value (one)")
    start, stop, step = (allowed.check(_value(f, w, part.strip()), f"grid: {w} of {name}")
                         for f, w in zip(fields, ("start", "stop", "step"), strict=True))
    if step <= 0:
        raise PrrucalError(f"grid: step of {name} must be > 0, got {step:g}")
    if start > stop:
        raise PrrucalError(f"grid: start of {name} ({start:g}) is above its stop ({stop:g})")
    return name, {"start": start, "stop": stop, "step": step}


def parse_grid(text: str) -> dict[str, np.ndarray]:
    """A ``--grid`` text: ``"z=350:410:30,alpha=-10:10:10,beta=-10:10:10"`` (start:stop:step,
    inclusive).

    Axes z (mm), alpha, beta (deg), each exactly once, separated by commas or semicolons;
    ``name=value`` is a single value. The stop is included when it falls on the grid
    (float rounding tolerated). At most :data:`MAX_NODES` nodes.

    :returns: {"z": values, "alpha": values, "beta": values} (mm, degrees), for
        :func:`grid_table`.
    """
    parts = [p for p in re.split(r"[,;]", text or "") if p.strip()]
    if not parts:
        raise PrrucalError("grid: empty (expected e.g. z=350:410:30,alpha=-10:10:10,"
                           "beta=-10:10:10)")
    spec: dict[str, dict[str, float]] = {}
    for part in parts:
        name, axis = _parse_axis(part)
        if name in spec:
            raise PrrucalError(f"grid: axis {name} is given twice")
        spec[name] = axis
    missing = [a for a in AXES if a not in spec]
    if missing:
        raise PrrucalError(f"grid: missing axis {', '.join(missing)} (every one of "
                           f"{', '.join(AXES)} is required)")
    spans = {a: (s["stop"] - s["start"]) / s["step"] for a, s in spec.items()}
    if not all(math.isfinite(v) and v < MAX_NODES for v in spans.values()):
        raise PrrucalError(f"grid: '{text.strip()}' has more than {MAX_NODES:,} nodes; "
                           "use larger steps")
    counts = {a: math.floor(v + 1e-9) + 1 for a, v in spans.items()}
    total = math.prod(counts.values())
    if total > MAX_NODES:
        raise PrrucalError(f"grid: {total:,} nodes ({' × '.join(str(counts[a]) for a in AXES)})"
                           f" exceeds the limit of {MAX_NODES:,}; use larger steps")
    return {a: axis_values(spec[a]["start"], spec[a]["stop"], spec[a]["step"]) for a in AXES}


DEFAULT_STEPS = {"z": 20.0, "alpha": 5.0, "beta": 5.0}
"""Largest steps (mm, deg) of the default grid, which spans the robot's limits."""


def default_grid(robot: Robot) -> dict[str, np.ndarray]:
    """The grid over robot.yaml's limits: z from limits.z, α and β over ±limits.tilt, each
    axis in equal steps no larger than :data:`DEFAULT_STEPS`."""
    return {a: np.round(np.linspace(lo, hi, math.ceil((hi - lo) / DEFAULT_STEPS[a] - 1e-9) + 1),
                        GRID_DECIMALS) for a, (lo, hi) in limit_spans(robot).items()}


def limit_spans(robot: Robot) -> dict[str, tuple[float, float]]:
    """The robot's limits per axis (mm, deg): z from limits.z, α and β ±limits.tilt."""
    tilt = math.degrees(robot.tilt)
    return {"z": robot.z_limits, "alpha": (-tilt, tilt), "beta": (-tilt, tilt)}


def coverage(robot: Robot, grid: dict[str, np.ndarray],
             poses_zab: np.ndarray | None = None) -> dict[str, Any]:
    """Which share of the robot's limits the grid covers: per axis the covered range and its
    share of the limit's, ``limits_percent`` the share of the limits' volume (z × α × β);
    with poses (N, 3) = z mm, α, β deg, ``poses``: how many lie inside the grid (a
    controller can look them up) of how many."""
    out: dict[str, Any] = {"axes": {}}
    share = 1.0
    for a, (lo, hi) in limit_spans(robot).items():
        top, bottom = min(hi, float(grid[a][-1])), max(lo, float(grid[a][0]))
        part = max(0.0, top - bottom) / (hi - lo)
        share *= part
        out["axes"][a] = {"grid": [float(grid[a][0]), float(grid[a][-1])],
                          "limits": [float(lo), float(hi)], "percent": 100.0 * part}
    out["limits_percent"] = 100.0 * share
    if poses_zab is not None:
        inside = poses_inside(grid, poses_zab)
        out["poses"] = {"inside": int(inside.sum()), "of": len(inside)}
    return out


def poses_inside(grid: dict[str, np.ndarray], zab: np.ndarray) -> np.ndarray:
    """(N,) poses (z mm, α, β deg) inside the grid's box (to 1e-9 of a value)."""
    tol = 1e-9 * np.maximum(1.0, np.abs(zab))
    return np.all([(zab[:, k] >= grid[a][0] - tol[:, k]) & (zab[:, k] <= grid[a][-1] + tol[:, k])
                   for k, a in enumerate(AXES)], axis=0)


def coverage_lines(cov: dict[str, Any], poses: str = "planned poses") -> list[str]:
    """The coverage as text for people: the share of the limits, per axis, the poses."""
    axes = ", ".join(f"{a} {v['grid'][0]:g}..{v['grid'][1]:g} of {v['limits'][0]:g}.."
                     f"{v['limits'][1]:g} ({v['percent']:.0f} %)" for a, v in cov["axes"].items())
    lines = [f"the grid covers {cov['limits_percent']:.0f} % of the robot's limits ({axes}; "
             "mm, deg)"]
    if "poses" in cov:
        p = cov["poses"]
        lines.append(f"{p['inside']} of {p['of']} {poses} inside the grid"
                     + ("" if p["inside"] == p["of"] else
                        f": the controller cannot look up the other {p['of'] - p['inside']}"))
    return lines


def grid_nodes(grid: dict[str, np.ndarray]) -> np.ndarray:
    """(N,3) (z, α, β) of every node, z slowest and β fastest (C order)."""
    mesh = np.meshgrid(*(grid[a] for a in AXES), indexing="ij")
    return np.stack([m.ravel() for m in mesh], axis=1)


def grid_header(grid: dict[str, np.ndarray]) -> dict[str, Any]:
    """The grid definition for the YAML header: per axis start, stop, step, count."""
    out = {}
    for a in AXES:
        v = grid[a]
        step = float(v[1] - v[0]) if v.size > 1 else 0.0
        out[a] = {"start": float(v[0]), "stop": float(v[-1]), "step": round(step, 12),
                  "count": int(v.size)}
    return out


# ---------------------------------------------------------------- table


def _inverse(model: kin.Model, zab_deg: np.ndarray) -> kin.KinematicsResult:
    """IK in chunks of :data:`CHUNK` nodes; (z mm, α, β deg)."""
    parts = [kin.inverse(model, c[:, 0], np.radians(c[:, 1]), np.radians(c[:, 2]))
             for c in np.array_split(zab_deg, max(1, math.ceil(len(zab_deg) / CHUNK)))]
    return kin.KinematicsResult(*(np.concatenate([getattr(p, f) for p in parts]) for f in
                                  ("coords", "joints", "status", "condition")))


def file_sha256(path: str) -> str | None:
    """sha256 of a file's bytes (None for standard input or an unreadable file)."""
    try:
        return None if path == "-" else hashlib.sha256(Path(path).read_bytes()).hexdigest()
    except OSError:
        return None


def package_version() -> str | None:
    """The installed prrucal version, or None."""
    try:
        return metadata.version("prrucal")
    except metadata.PackageNotFoundError:
        return None


def provenance(robot: Robot, calibration: Calibration) -> dict[str, Any]:
    """Robot name/file/sha256, calibration file/sha256/kind, creation date (UTC), version."""
    created = calibration.data.get("created") if isinstance(calibration.data, dict) else None
    return {
        "robot": {"name": robot.name, "file": Path(robot.source).name if robot.source else None,
                  "sha256": robot.sha256 or None},
        "calibration": {"file": Path(calibration.source).name, "sha256":
                        file_sha256(calibration.source), "model": calibration.kind,
                        "created": created},
        "created": dt.datetime.now(dt.timezone.utc).isoformat(timespec="seconds"),
        "prrucal_version": package_version(),
    }


def _setpoints(v: list[float]) -> dict[str, float]:
    return dict(zip(("d1", "d2", "d3"), v, strict=True))


def outside_limits(robot: Robot, zab_deg: np.ndarray) -> np.ndarray:
    """(N,) nodes outside robot.yaml's z range or with |α| or |β| above the tilt limit."""
    coords = np.zeros((zab_deg.shape[0], 6))
    coords[:, 2], coords[:, 3:5] = zab_deg[:, 0], np.radians(zab_deg[:, 1:])
    return kin.outside_workspace(robot, coords)


def _reason(nominal: str, corrected: str) -> str:
    bad = [f"{label} IK: {s.replace('_', ' ')}" for label, s in
           (("nominal", nominal), ("calibrated", corrected))
           if s not in USABLE]
    return "; ".join(bad)


@dataclass
class Solutions:
    """Nominal and calibrated IK at nodes (N,3) = (z mm, α, β deg)."""

    zab: np.ndarray
    nominal: kin.KinematicsResult
    corrected: kin.KinematicsResult

    @classmethod
    def at(cls, robot: Robot, calibration: Calibration, zab: np.ndarray) -> Solutions:
        return cls(zab, _inverse(kin.Model.nominal(robot), zab),
                   _inverse(calibration.model, zab))

    @property
    def reachable(self) -> np.ndarray:
        """(N,) both models have an IK (nodes outside the z/tilt limits included)."""
        return np.isin(self.nominal.status, USABLE) & np.isin(self.corrected.status, USABLE)

    @property
    def offsets(self) -> np.ndarray:
        """(N,3) corrected − nominal d1..d3 (mm); NaN where not reachable."""
        return np.where(self.reachable[:, None], self.corrected.d - self.nominal.d, np.nan)

    @property
    def parasitic(self) -> np.ndarray:
        """(N,3) calibrated − nominal parasitic x, y (mm), gamma (deg); NaN where not
        reachable (the controller interpolates this and adds the nominal closed form)."""
        c, n = self.corrected.coords, self.nominal.coords
        dev = np.column_stack([c[:, :2] - n[:, :2], np.degrees(c[:, 5] - n[:, 5])])
        return np.where(self.reachable[:, None], dev, np.nan)


def compensation_table(robot: Robot, calibration: Calibration, zab_deg: np.ndarray, *,
                       grid: dict[str, np.ndarray] | None = None,
                       pose_ids: list[str] | None = None,
                       source: str | None = None,
                       solutions: Solutions | None = None,
                       interpolation: dict[str, Any] | None = None) -> dict[str, Any]:
    """The compensation table at nodes ``zab_deg`` (N, 3) = (z mm, α, β deg), as ``prrucal
    compensate POSES.csv`` computes it.

    Give ``grid`` (from :func:`parse_grid`, nodes from ``grid_nodes``) or ``pose_ids``
    and ``source`` (a poses CSV); ``solutions`` at these nodes when already computed, and
    the grid's ``interpolation`` check. Per reachable node: index, [pose_id], z, alpha, beta,
    ``outside_limits`` (z or tilt outside robot.yaml's limits: computed all the same),
    ``nominal`` and ``corrected`` d1..d3 (full precision), ``offset`` = corrected − nominal,
    ``parasitic`` x, y (mm), gamma (deg) of the calibrated model. Unreachable nodes carry
    index, [pose_id], z, alpha, beta, outside_limits, reason.

    :returns: the table as plain data, for :func:`write_compensation`.
    """
    zab = np.atleast_2d(np.asarray(zab_deg, float))
    if zab.ndim != 2 or zab.shape[1] != 3 or zab.shape[0] == 0:
        raise PrrucalError(f"compensation needs nodes (N, 3) = z, alpha, beta; got "
                           f"{np.shape(zab_deg)}")
    if pose_ids is not None and len(pose_ids) != len(zab):
        raise PrrucalError(f"{len(pose_ids)} pose ids for {len(zab)} nodes")
    sol = solutions if solutions is not None else Solutions.at(robot, calibration, zab)
    nominal, corrected, reachable = sol.nominal, sol.corrected, sol.reachable
    outside = outside_limits(robot, zab)
    d_nom, d_cor = nominal.d.tolist(), corrected.d.tolist()
    offset = (corrected.d - nominal.d).tolist()
    xyg = np.column_stack([corrected.coords[:, :2], np.degrees(corrected.coords[:, 5])]).tolist()
    nodes, unreachable = [], []
    for k, (z, alpha, beta) in enumerate(zab.tolist()):
        node: dict[str, Any] = {"index": k}
        if pose_ids is not None:
            node["pose_id"] = str(pose_ids[k])
        node.update(z=z, alpha=alpha, beta=beta, outside_limits=bool(outside[k]))
        if not reachable[k]:
            node["reason"] = _reason(nominal.status[k], corrected.status[k])
            unreachable.append(node)
            continue
        node.update(nominal=_setpoints(d_nom[k]), corrected=_setpoints(d_cor[k]),
                    offset=_setpoints(offset[k]),
                    parasitic=dict(zip(("x", "y", "gamma"), xyg[k], strict=True)))
        nodes.append(node)
    header: dict[str, Any] = {"format": FORMAT, **provenance(robot, calibration),
                              "units": {"length": "mm", "angle": "deg"},
                              "convention": "corrected = nominal + offset (actuator setpoints "
                                            "d1..d3); parasitic = calibrated model's x, y, "
                                            "gamma at the node"}
    if grid is not None:
        header["grid"] = grid_header(grid)
        header["order"] = "z slowest, beta fastest (for z: for alpha: for beta)"
        if interpolation is not None:
            header["interpolation"] = interpolation
    else:
        header["poses"] = {"source": source, "count": len(zab)}
        header["order"] = "as in the poses file"
    header["counts"] = {"nodes": len(zab), "reachable": len(nodes),
                        "unreachable": len(unreachable),
                        "outside_limits": int(outside.sum())}
    return {**header, "nodes": nodes, "unreachable": unreachable}


# ---------------------------------------------------------------- interpolation error


def offset_grid(grid: dict[str, np.ndarray], solutions: Solutions) -> TableGrid:
    """The table a controller interpolates: offsets d1..d3 at the grid nodes (NaN: none)."""
    shape = tuple(grid[a].size for a in AXES)
    return TableGrid(tuple(grid[a] for a in AXES), solutions.offsets.reshape(*shape, 3))


def _cap(points: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    if len(points) <= CHECK_CAP:
        return points
    return points[np.sort(rng.choice(len(points), CHECK_CAP, replace=False))]


def _midpoints(v: np.ndarray) -> np.ndarray:
    return (v[:-1] + v[1:]) / 2 if v.size > 1 else v


def check_points(grid: dict[str, np.ndarray], seed: int = 0) -> dict[str, np.ndarray]:
    """Points (M,3) between the nodes where the trilinear error is checked, by kind.

    ``centres``: the centre of every cell (where a smooth function's trilinear error
    peaks); ``along z`` / ``along alpha`` / ``along beta``: the midpoints of the grid lines
    along that axis (the error that halving that axis's step divides by about 4);
    ``random``: :data:`RANDOM_POINTS` points uniform in the grid's box. At most
    :data:`CHECK_CAP` of each kind (a random subset, fixed seed); none for a single node.
    """
    rng = np.random.default_rng(seed)
    axes = [grid[a] for a in AXES]
    if all(v.size == 1 for v in axes):  # a single node: nothing between nodes
        return {"centres": np.empty((0, 3))}
    out = {"centres": _cap(grid_nodes(dict(zip(AXES, map(_midpoints, axes)))), rng)}
    for k, a in enumerate(AXES):
        if axes[k].size > 1:
            along = {b: _midpoints(axes[j]) if j == k else axes[j] for j, b in enumerate(AXES)}
            out[f"along {a}"] = _cap(grid_nodes(along), rng)
    out["random"] = np.column_stack([rng.uniform(v[0], v[-1], RANDOM_POINTS) if v.size > 1
                                     else np.full(RANDOM_POINTS, v[0]) for v in axes])
    return out


def interpolation_error(robot: Robot, calibration: Calibration, grid: dict[str, np.ndarray],
                        solutions: Solutions, seed: int = 0) -> dict[str, Any]:
    """Trilinear error of the offsets at :func:`check_points`, against the exact IK there.

    e = trilinear(offset nodes) − (d_calibrated − d_nominal) at the point, per actuator (mm).
    ``rms`` = √(mean e²) over points and d1..d3, ``max`` = max |e|, ``points`` checked
    (points in a cell with an unreachable corner, or without an IK, are left out),
    ``along``: max |e| at the grid-line midpoints along each axis, ``max_at``: where max is.
    """
    table = offset_grid(grid, solutions)
    kinds = check_points(grid, seed)
    zab = np.concatenate(list(kinds.values()))
    at_points = Solutions.at(robot, calibration, zab)
    e = np.abs(table(zab) - at_points.offsets)
    valid = np.isfinite(e).all(axis=1)
    out: dict[str, Any] = {"method": "trilinear", "rms": None, "max": None,
                           "points": int(valid.sum())}
    if valid.any():
        k = int(np.flatnonzero(valid)[np.argmax(e[valid].max(axis=1))])
        out.update(rms=float(np.sqrt(np.mean(e[valid] ** 2))), max=float(e[valid].max()),
                   max_at=dict(zip(AXES, zab[k].tolist(), strict=True)))
    bounds = np.cumsum([0] + [len(v) for v in kinds.values()])
    out["along"] = {}
    for (kind, _), lo, hi in zip(kinds.items(), bounds[:-1], bounds[1:]):
        part = e[lo:hi][valid[lo:hi]]
        if kind.startswith("along "):
            out["along"][kind[6:]] = float(part.max()) if part.size else None
    out["parasitic"] = parasitic_error(grid, solutions, zab, at_points)
    out["checked_at"] = ("cell centres, grid-line midpoints along each axis and random "
                         "points inside the grid")
    out["of"] = ("the setpoint offsets d1..d3 (mm): trilinear value − exact (calibrated − "
                 "nominal IK) at the point")
    return out


def parasitic_error(grid: dict[str, np.ndarray], solutions: Solutions, zab: np.ndarray,
                    at_points: Solutions) -> dict[str, Any]:
    """Error of the controller's parasitic x, y, γ at the check points ``zab``: nominal
    closed form + trilinear(calibrated − nominal at the nodes) − calibrated model.

    ``length``: ``rms``, ``max`` of x and y (mm); ``angle``: of gamma (deg); ``components``:
    max |e| of each."""
    shape = tuple(grid[a].size for a in AXES)
    table = TableGrid(tuple(grid[a] for a in AXES), solutions.parasitic.reshape(*shape, 3))
    e = np.abs(table(zab) - at_points.parasitic)
    valid = np.isfinite(e).all(axis=1)
    if not valid.any():
        return {"length": None, "angle": None, "components": None}
    part = {key: {"rms": float(np.sqrt(np.mean(v**2))), "max": float(v.max()), "unit": unit}
            for key, v, unit in (("length", e[valid, :2], "mm"), ("angle", e[valid, 2], "deg"))}
    return {**part,
            "components": dict(zip(("x", "y", "gamma"), e[valid].max(axis=0).tolist(),
                                   strict=True)),
            "of": "parasitic x, y (mm), gamma (deg): nominal closed form + trilinear "
                  "deviation − calibrated model at the point"}


def halve(grid: dict[str, np.ndarray], axis: str) -> dict[str, np.ndarray]:
    """The grid with the step of ``axis`` halved (same first and last value)."""
    v = grid[axis]
    return {**grid, axis: np.round(np.linspace(v[0], v[-1], 2 * v.size - 1), GRID_DECIMALS)}


def _steps(grid: dict[str, np.ndarray]) -> str:
    return ", ".join(f"{a} {grid_header(grid)[a]['step']:g}" for a in AXES)


def refine(robot: Robot, calibration: Calibration, grid: dict[str, np.ndarray],
           max_error: float | None = None,
           ) -> tuple[dict[str, np.ndarray], Solutions, dict[str, Any]]:
    """Grid, node IK and interpolation check; with ``max_error`` (mm), the step of the axis
    with the largest error along it is halved until ``max`` ≤ max_error."""
    start = grid_header(grid)
    while True:
        sol = Solutions.at(robot, calibration, grid_nodes(grid))
        check = interpolation_error(robot, calibration, grid, sol)
        if max_error is None:
            return grid, sol, check
        if check["max"] is None:
            raise PrrucalError("--max-interpolation-error: the grid has no cell whose "
                               "corners are all reachable")
        if check["max"] <= max_error:
            check["tolerance"] = max_error
            check["refined_from"] = {a: start[a]["step"] for a in AXES}
            return grid, sol, check
        along = {a: v for a, v in check["along"].items() if v is not None}
        finer = halve(grid, max(along, key=along.get)) if along else None
        if finer is None or math.prod(v.size for v in finer.values()) > MAX_NODES:
            raise PrrucalError(f"--max-interpolation-error {max_error:g} mm is not reached "
                               f"within {MAX_NODES:,} nodes (steps {_steps(grid)}: max "
                               f"{check['max']:.3g} mm)")
        grid = finer


def grid_table(robot: Robot, calibration: Calibration, grid: dict[str, np.ndarray],
               max_error: float | None = None, planned: np.ndarray | None = None,
               ) -> dict[str, Any]:
    """What ``prrucal compensate --grid`` computes: the compensation table on a grid (from
    :func:`parse_grid`), the grid steps halved until the trilinear interpolation error of the
    offsets is at most ``max_error`` mm when given, with its ``interpolation`` check and its
    ``coverage`` of the robot's limits (and of the ``planned`` poses, (N, 3) z mm, α, β deg,
    when given).

    Example: ``prrucal.grid_table(robot, calibration, prrucal.parse_grid(
    "z=360:440:40,alpha=-15:15:7.5,beta=-15:15:7.5"))``.

    :returns: the table as plain data (nominal, corrected and offset d1..d3 in mm, parasitic
        x, y mm and gamma deg per node), for :func:`write_compensation`.
    """
    grid, sol, check = refine(robot, calibration, grid, max_error)
    table = compensation_table(robot, calibration, sol.zab, grid=grid, solutions=sol,
                               interpolation=check)
    table["coverage"] = coverage(robot, grid, planned)
    return table


# ---------------------------------------------------------------- reading


def load_table(path: str) -> dict[str, Any]:
    """A compensation YAML as plain data (safe YAML of :func:`prrucal.io.load_yaml`: no
    duplicate keys, aliases bounded, decimal numbers; checks the format line). The strict
    reader of what a controller runs is :func:`prrucal.deliver.controller.load_compensation`."""
    data, _ = load_yaml(path)
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise PrrucalError(f"not a prrucal compensation table (expected format: {FORMAT})",
                           path)
    return data


def _region(nodes: list[dict[str, Any]]) -> str:
    """``z 360..370, alpha -15..15, beta -15..-5`` of a list of nodes."""
    return ", ".join(f"{a} {min(n[a] for n in nodes):g}..{max(n[a] for n in nodes):g}"
                     for a in AXES)


def check_reachable(table: dict[str, Any], robot: Robot, allow_unreachable: bool) -> None:
    """Refuse a table with no reachable node, and (unless ``allow_unreachable``) one with
    any: how many, where (the region of the unreachable nodes) and why (the first reason)."""
    bad, n = table["unreachable"], len(table["nodes"]) + len(table["unreachable"])
    if not bad:
        return
    lo = robot.z_limits[0]
    metres = (" — its z values look like metres: z is in mm" if
              max(abs(b["z"]) for b in bad) * 100 < lo else "")
    what = f"{len(bad)} of {n} node(s) unreachable ({_region(bad)}; e.g. {bad[0]['reason']})"
    if not table["nodes"]:
        raise PrrucalError(f"no node is reachable: {what}{metres}; nothing written")
    if not allow_unreachable:
        raise PrrucalError(f"{what}{metres}; nothing written: choose nodes inside the "
                           "workspace, or --allow-unreachable to write the table with them "
                           "listed under 'unreachable'")


def summary_lines(table: dict[str, Any]) -> list[str]:
    """The stderr summary: node counts, nodes outside the limits, grid steps, interpolation."""
    c = table.get("counts", {})
    lines = [f"{c.get('nodes', '?')} nodes: {c.get('reachable', 0)} reachable, "
             f"{c.get('unreachable', 0)} unreachable (listed under 'unreachable'), "
             f"{c.get('outside_limits', 0)} outside the robot's limits (marked "
             f"outside_limits: true)"]
    if "grid" in table:
        lines.append("grid steps: " + ", ".join(f"{a} {table['grid'][a]['step']:g}"
                                                 for a in AXES) + " (mm, deg)")
    check = table.get("interpolation")
    if check is not None:
        lines.append("trilinear interpolation error of the offsets: " + (
            f"max {check['max']:.2g} mm, RMS {check['rms']:.2g} mm at {check['points']} "
            "points between the nodes" if check["max"] is not None else
            "not checked (no point between reachable nodes)"))
        par = check.get("parasitic") or {}
        if par.get("length") is not None:
            lines.append(f"interpolation error of the parasitic x, y: max "
                         f"{par['length']['max']:.2g} mm, RMS {par['length']['rms']:.2g} mm; "
                         f"gamma: max {par['angle']['max']:.2g}°, RMS "
                         f"{par['angle']['rms']:.2g}°")
    if "coverage" in table:
        cov = coverage_lines(table["coverage"])
        partial = table["coverage"]["limits_percent"] < 99.999 or any(
            "controller cannot" in line for line in cov)
        lines += [("warning: " if partial else "") + line for line in cov]
    return lines
