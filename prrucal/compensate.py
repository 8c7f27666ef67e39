"""Compensation table (DESIGN §8 "compensation YAML"): corrected setpoints for a controller.

For each node (z, α, β) — a grid or the poses of a poses CSV — the table holds the nominal
setpoints (IK of the nominal model), the corrected setpoints (IK of the calibrated model for
the same (z, α, β), exactly ``inverse(calibration.model, …).d``), the offsets
``corrected = nominal + offset`` and the calibrated model's parasitic x, y, γ (the pose the
platform really takes). Nodes where either model has no valid IK (status not ``ok``) go to a
separate ``unreachable`` list with the reason. Lengths mm, angles deg.

Grid order: z slowest, β fastest (``for z: for alpha: for beta``); every node keeps its
``index`` in that order, so the gaps left by unreachable nodes are visible.
"""

from __future__ import annotations

import datetime as dt
import hashlib
import json
import math
import re
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

from . import kinematics as kin
from .calibration import Calibration
from .errors import PrrucalError
from .io import dump_yaml
from .robot import Robot

FORMAT = "prrucal-compensation/1"
AXES = ("z", "alpha", "beta")
"""Grid axes, slowest first: z (mm), alpha and beta (deg)."""
MAX_NODES = 100_000
CHUNK = 10_000
"""Poses per IK batch (bounds the memory of the Newton systems)."""
GRID_DECIMALS = 9
"""Grid values are rounded to this many decimals (removes start + k·step float noise)."""
_NUMBER = r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?"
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
    if len(fields) == 1:
        v = _value(fields[0], "value", part.strip())
        return name, {"start": v, "stop": v, "step": 1.0}
    if len(fields) != 3:
        raise PrrucalError(f"grid: '{part.strip()}' has {len(fields)} numbers after '='; "
                           f"give {name}=start:stop:step (three) or {name}=value (one)")
    start, stop, step = (_value(f, w, part.strip()) for f, w in
                         zip(fields, ("start", "stop", "step"), strict=True))
    if step <= 0:
        raise PrrucalError(f"grid: step of {name} must be > 0, got {step:g}")
    if start > stop:
        raise PrrucalError(f"grid: start of {name} ({start:g}) is above its stop ({stop:g})")
    return name, {"start": start, "stop": stop, "step": step}


def parse_grid(text: str) -> dict[str, np.ndarray]:
    """``"z=350:410:30,alpha=-10:10:10,beta=-10:10:10"`` → {"z": …, "alpha": …, "beta": …}.

    Axes z (mm), alpha, beta (deg), each exactly once, separated by commas or semicolons;
    ``name=value`` is a single value. The stop is included when it falls on the grid
    (float rounding tolerated). At most :data:`MAX_NODES` nodes.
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


def _sha256(path: str) -> str | None:
    try:
        return hashlib.sha256(Path(path).read_bytes()).hexdigest()
    except OSError:
        return None


def _version() -> str | None:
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
                        _sha256(calibration.source), "model": calibration.kind,
                        "created": created},
        "created": dt.datetime.now(dt.timezone.utc).isoformat(timespec="seconds"),
        "prrucal_version": _version(),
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
           if s not in ("ok", "workspace_limit")]
    return "; ".join(bad)


def compensation_table(robot: Robot, calibration: Calibration, zab_deg: np.ndarray, *,
                       grid: dict[str, np.ndarray] | None = None,
                       pose_ids: list[str] | None = None,
                       source: str | None = None) -> dict[str, Any]:
    """Plain data for the compensation YAML at nodes ``zab_deg`` (N,3) = (z mm, α, β deg).

    Give ``grid`` (from :func:`parse_grid`, nodes from :func:`grid_nodes`) or ``pose_ids``
    and ``source`` (a poses CSV). Per reachable node: index, [pose_id], z, alpha, beta,
    ``nominal`` and ``corrected`` d1..d3 (full precision), ``offset`` = corrected − nominal,
    ``parasitic`` x, y (mm), gamma (deg) of the calibrated model. Nodes outside robot.yaml's
    limits are computed all the same and counted in ``counts.outside_limits``.
    """
    zab = np.atleast_2d(np.asarray(zab_deg, float))
    if zab.ndim != 2 or zab.shape[1] != 3 or zab.shape[0] == 0:
        raise PrrucalError(f"compensation needs nodes (N, 3) = z, alpha, beta; got "
                           f"{np.shape(zab_deg)}")
    if pose_ids is not None and len(pose_ids) != len(zab):
        raise PrrucalError(f"{len(pose_ids)} pose ids for {len(zab)} nodes")
    nominal = _inverse(kin.Model.nominal(robot), zab)
    corrected = _inverse(calibration.model, zab)
    usable = ("ok", "workspace_limit")  # outside limits: computed and counted, still listed
    reachable = np.isin(nominal.status, usable) & np.isin(corrected.status, usable)
    d_nom, d_cor = nominal.d.tolist(), corrected.d.tolist()
    offset = (corrected.d - nominal.d).tolist()
    xyg = np.column_stack([corrected.coords[:, :2], np.degrees(corrected.coords[:, 5])]).tolist()
    nodes, unreachable = [], []
    for k, (z, alpha, beta) in enumerate(zab.tolist()):
        node: dict[str, Any] = {"index": k}
        if pose_ids is not None:
            node["pose_id"] = str(pose_ids[k])
        node.update(z=z, alpha=alpha, beta=beta)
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
    else:
        header["poses"] = {"source": source, "count": len(zab)}
        header["order"] = "as in the poses file"
    header["counts"] = {"nodes": len(zab), "reachable": len(nodes),
                        "unreachable": len(unreachable),
                        "outside_limits": int(outside_limits(robot, zab).sum())}
    return {**header, "nodes": nodes, "unreachable": unreachable}


def _scalar(v: Any) -> str:
    """A YAML plain scalar as PyYAML's safe dumper writes it (floats round-trip exactly)."""
    if v is None or isinstance(v, bool):
        return {None: "null", True: "true", False: "false"}[v]
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if not math.isfinite(v):
            return ".nan" if math.isnan(v) else (".inf" if v > 0 else "-.inf")
        text = repr(v).lower()
        return text.replace("e", ".0e", 1) if "." not in text and "e" in text else text
    return json.dumps(str(v), ensure_ascii=False)


def _items(key: str, rows: list[dict[str, Any]]) -> list[str]:
    """Block list of mappings whose values are scalars or flat mappings (flow style)."""
    if not rows:
        return [f"{key}: []"]
    out = [f"{key}:"]
    for row in rows:
        for i, (k, v) in enumerate(row.items()):
            text = ("{" + ", ".join(f"{a}: {_scalar(b)}" for a, b in v.items()) + "}"
                    if isinstance(v, dict) else _scalar(v))
            out.append(f"{'- ' if i == 0 else '  '}{k}: {text}")
    return out


def dumps(table: dict[str, Any]) -> str:
    """YAML text of a compensation table.

    The header goes through the YAML dumper; the node lists are written directly (same layout
    and values, 20× faster for large grids).
    """
    header = {k: v for k, v in table.items() if k not in ("nodes", "unreachable")}
    lines = _items("nodes", table.get("nodes", [])) + _items("unreachable",
                                                             table.get("unreachable", []))
    return dump_yaml(header) + "\n".join(lines) + "\n"
