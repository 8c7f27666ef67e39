"""The tracker's noise from a static run (``prrucal noise``; docs: Tracker files).

A static run is one or more fixed SMRs shot repeatedly. The export is read as ``import``
reads it (:func:`prrucal.measurement.layout.readings`, the same options; no reading puts
point numbers into a coordinate). Shots are grouped by position: one group per connected
set of occupied cells of side :data:`GROUP_RADIUS` mm, in O(M log M); groups with fewer
than :data:`MIN_SHOTS` shots are left out. Per group, with its mean m seen from the
tracker at ``origin`` (export frame; z is the vertical, as in
:mod:`prrucal.measurement.noise`): distance ρ, elevation e, beam b, horizontal h and
vertical v across it. Each shot's deviation from m splits into range (·b, mm), azimuth
(·h / (ρ cos e), rad) and elevation (·v / ρ, rad). The 1-sigma values are the standard
deviations about each group's mean, pooled: √(Σ dev² / Σ (n − 1)) — not of successive
differences, which shots at a high rate (correlated) make too small. ``angle`` is the RMS of
azimuth and elevation.

Drift: ``max``, the largest distance between a group's mean and the mean of a window of
``max(10, n/10)`` consecutive shots of it (mm); ``per_hour``, the largest rate of a
straight-line fit of position against the time stamps (mm/h), only from groups whose time
stamps span at least :data:`MIN_SPAN_S` seconds, else None ("n/a").

The result checks itself: a mean distance outside :data:`DISTANCE_RANGE` means a wrong
length unit (refused, naming ``--units``); a group whose drift is above
:data:`MOVING_MM` and :data:`MOVING_RATIO` times its shot-to-shot scatter
(√(mean |Δ|² / 2) of successive shots) was moving (a trajectory, not a fixed SMR) and is
left out and reported; a group whose shots are all identical (a frozen reading) is refused.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import PrrucalError
from ..model.orientation import quaternion_matrix
from .encoding import read_any_text
from .layout import Reading, readings
from .orientation import has_quaternions, pooled_sigma, quaternions
from .vendor import hours

GROUP_RADIUS = 1.0
MIN_SHOTS = 10
MIN_SPAN_S = 60.0
"""Shortest span of time stamps (s) a drift rate per hour is given from."""
DISTANCE_RANGE = (300.0, 80_000.0)
"""Mean distance (mm) of a static run from the tracker: outside, the unit is wrong."""
MOVING_MM, MOVING_RATIO = 0.1, 20.0
"""A group drifting more than both (mm, and times its shot-to-shot scatter) was moving."""


@dataclass
class StaticNoise:
    """What a static run says about the tracker (module docstring)."""

    points: int
    targets: int
    distance: float
    range: float
    azimuth: float
    elevation: float
    drift_max: float
    drift_per_hour: float | None
    left_out: int
    """Shots in groups smaller than MIN_SHOTS."""
    moving: list[str] = field(default_factory=list)
    """The groups left out as moving SMRs: where, how many shots, how far they moved."""
    notes: list[str] = field(default_factory=list)
    orientation: float | None = None
    """A 6-D probe's orientation 1-sigma per axis (rad), from the shots' q0..q3, or None."""

    @property
    def angle(self) -> float:
        return float(np.sqrt((self.azimuth**2 + self.elevation**2) / 2))

    def spec(self) -> str:
        """The ``--tracker-noise`` value (range mm, angles µrad, 2 significant digits)."""
        tail = "" if self.orientation is None else f",orientation={self.orientation * 1e6:.2g}"
        return (f"range={self.range:.2g},azimuth={self.azimuth * 1e6:.2g},"
                f"elevation={self.elevation * 1e6:.2g}{tail}")

    def to_json(self) -> dict[str, Any]:
        return {"points": self.points, "targets": self.targets, "distance": self.distance,
                "range": self.range, "azimuth": self.azimuth * 1e6,
                "elevation": self.elevation * 1e6, "angle": self.angle * 1e6,
                "drift": {"max": self.drift_max, "per_hour": self.drift_per_hour},
                "moving": self.moving, "left_out": self.left_out, "notes": self.notes,
                "orientation": None if self.orientation is None else self.orientation * 1e6,
                "tracker_noise": self.spec()}

    def summary(self) -> list[str]:
        rate = ("n/a (fewer than 60 s of time stamps)" if self.drift_per_hour is None
                else f"{self.drift_per_hour * 1e3:.1f} µm")
        out = [f"{self.points} shots of {self.targets} fixed target(s), mean distance "
               f"{self.distance:.0f} mm",
               f"1-sigma: range {self.range * 1e3:.2f} µm, azimuth {self.azimuth * 1e6:.2f} "
               f"µrad, elevation {self.elevation * 1e6:.2f} µrad (angle "
               f"{self.angle * 1e6:.2f} µrad)",
               f"drift: largest displacement of the running mean {self.drift_max * 1e3:.1f} µm"
               f", per hour {rate}",
               *([] if self.orientation is None else [
                   f"orientation (6-D probe) 1-sigma per axis: {self.orientation * 1e6:.1f} µrad "
                   "(robot.yaml tracker.noise.orientation)"]),
               f"use: --tracker-noise {self.spec()}"]
        if self.left_out:
            out.append(f"{self.left_out} shot(s) in groups of fewer than {MIN_SHOTS} left out")
        out += [f"left out, moving (not a fixed SMR): {m}" for m in self.moving]
        return out + self.notes


def group_shots(xyz: np.ndarray, radius: float = GROUP_RADIUS) -> np.ndarray:
    """Group index of each shot (M,3), in order of first appearance: the shots in one
    connected set of occupied grid cells of side ``radius`` (cells touching at a face, an
    edge or a corner). Sorting the cells makes it O(M log M)."""
    if not len(xyz):
        return np.zeros(0, dtype=int)
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    side = max(radius, float(np.ptp(xyz, axis=0).max()) / 1e6)  # at most 1e6 cells a side
    cell = np.floor((xyz - xyz.min(axis=0)) / side).astype(np.int64)
    span = cell.max(axis=0) + 3
    key, of_shot = np.unique(np.ravel_multi_index((cell + 1).T, span), return_inverse=True)
    of_shot = of_shot.ravel()
    cells = np.stack(np.unravel_index(key, span), axis=1) - 1
    rows, cols = [np.arange(len(cells))], [np.arange(len(cells))]
    for off in np.stack(np.meshgrid(*[[-1, 0, 1]] * 3, indexing="ij"), -1).reshape(-1, 3):
        k = np.ravel_multi_index((cells + 1 + off).T, span)
        at = np.clip(np.searchsorted(key, k), 0, len(key) - 1)
        hit = key[at] == k
        rows.append(np.flatnonzero(hit))
        cols.append(at[hit])
    r, c = np.concatenate(rows), np.concatenate(cols)
    graph = coo_matrix((np.ones(len(r)), (r, c)), shape=(len(cells), len(cells)))
    _, label = connected_components(graph, directed=False)
    _, first, group = np.unique(label[of_shot], return_index=True, return_inverse=True)
    rank = np.argsort(np.argsort(first))  # number the groups by their first shot
    return rank[group.ravel()]


def _axes(mean: np.ndarray, origin: np.ndarray) -> tuple[np.ndarray, ...]:
    """ρ, cos e, beam b, horizontal h and vertical v of a group mean (3,)."""
    beam = mean - origin
    rho = float(np.linalg.norm(beam))
    if rho < 1e-9:
        raise PrrucalError("a static target coincides with the tracker position "
                           "(give --tracker-position)")
    b = beam / rho
    h = np.array([-b[1], b[0], 0.0])
    cos_e = float(np.linalg.norm(h))
    if cos_e < 1e-6:
        raise PrrucalError("a static target is straight above or below the tracker: its "
                           "azimuth is undefined")
    h /= cos_e
    return np.float64(rho), np.float64(cos_e), b, h, np.cross(b, h)


def _drift(points: np.ndarray, t: np.ndarray | None) -> tuple[float, float | None]:
    """(largest displacement of a window mean from the mean, mm/h of a line fit) of one
    group's shots (n,3) in file order, with their times (hours) or None; no rate from
    fewer than MIN_SPAN_S seconds of time stamps."""
    n = len(points)
    w = max(MIN_SHOTS, n // 10)
    c = np.cumsum(np.vstack([np.zeros(3), points]), axis=0)
    window = (c[w:] - c[:-w]) / w
    largest = float(np.linalg.norm(window - points.mean(axis=0), axis=1).max())
    if t is None or not np.isfinite(t).all() or np.ptp(t) * 3600 < MIN_SPAN_S:
        return largest, None
    slope = np.polyfit(t - t.mean(), points - points.mean(axis=0), 1)[0]
    return largest, float(np.linalg.norm(slope))


def _where(mean: np.ndarray) -> str:
    return f"the target at {mean[0]:.1f}, {mean[1]:.1f}, {mean[2]:.1f}"


def _check_distance(distance: float) -> None:
    """A mean distance outside DISTANCE_RANGE: a wrong unit (or tracker position)."""
    lo, hi = DISTANCE_RANGE
    if lo <= distance <= hi:
        return
    unit = "m" if distance < lo else "mm"
    raise PrrucalError(f"the targets are {distance:.4g} (file units, read as mm) from the "
                       f"tracker on average, outside {lo / 1000:g}–{hi / 1000:g} m: the "
                       f"length unit is wrong (give --units {unit}), or the tracker is not "
                       "at the frame's origin (give --tracker-position X,Y,Z)")


def static_noise(xyz: np.ndarray, origin: np.ndarray, times: np.ndarray | None = None,
                 rotations: np.ndarray | None = None) -> StaticNoise:
    """The noise of a static run: shots (M,3) mm, tracker at ``origin``, times in hours,
    a 6-D probe's orientations (M,3,3; NaN where a shot has none) if any."""
    groups = group_shots(xyz)
    counts = np.bincount(groups)
    kept = np.flatnonzero(counts >= MIN_SHOTS)
    if not kept.size:
        raise PrrucalError(f"no fixed target shot {MIN_SHOTS} times or more (shots within "
                           f"{GROUP_RADIUS:g} mm of each other form one target; "
                           f"{len(xyz)} shots in {counts.size} places: a trajectory, not a "
                           "static run?)")
    order = np.argsort(groups, kind="stable")  # each group's shots in file order
    end = np.cumsum(counts)
    sums, dof, dist, drift, rate, moving, used = np.zeros(3), 0, [], 0.0, [], [], []
    for g in kept:
        mine = order[end[g] - counts[g]:end[g]]
        pts = xyz[mine]
        mean = pts.mean(axis=0)
        if not np.ptp(pts, axis=0).all():
            raise PrrucalError(f"{_where(mean)}: its {len(pts)} shots are identical in at "
                               "least one coordinate (a frozen reading, not a static run)")
        d_max, d_rate = _drift(pts, None if times is None else times[mine])
        step = float(np.sqrt(np.mean(np.sum(np.diff(pts, axis=0) ** 2, axis=1)) / 2))
        if d_max > MOVING_MM and d_max > MOVING_RATIO * step:
            moving.append(f"{_where(mean)}, {len(pts)} shots, its running mean moved "
                          f"{d_max:.3f} mm")
            continue
        rho, cos_e, b, h, v = _axes(mean, origin)
        dev = pts - mean
        parts = np.stack([dev @ b, dev @ h / (rho * cos_e), dev @ v / rho], axis=1)
        sums += (parts**2).sum(axis=0)
        dof += len(pts) - 1
        dist.append(rho)
        drift = max(drift, d_max)
        rate.append(d_rate)
        used.append(mine)
    if not dist:
        raise PrrucalError(f"every target was moving ({'; '.join(moving[:3])}): a "
                           "trajectory, not a static run of fixed SMRs")
    _check_distance(float(np.mean(dist)))
    sigma = np.sqrt(sums / dof)
    rates = [r for r in rate if r is not None]
    return StaticNoise(dof + len(dist), len(dist), float(np.mean(dist)), float(sigma[0]),
                       float(sigma[1]), float(sigma[2]), drift,
                       float(max(rates)) if rates else None,
                       int(len(xyz) - counts[kept].sum()), moving,
                       orientation=None if rotations is None else pooled_sigma(
                           [rotations[m] for m in used], MIN_SHOTS))


def parse_position(text: str) -> np.ndarray:
    """``X,Y,Z`` (mm, finite numbers) of ``--tracker-position``."""
    parts = text.split(",")
    try:
        xyz = np.array([float(p) for p in parts])
    except ValueError:
        xyz = np.empty(0)
    if xyz.shape != (3,) or not np.isfinite(xyz).all():
        raise PrrucalError(f"--tracker-position '{text}': expected X,Y,Z in mm (e.g. "
                           "2200,600,700)")
    return xyz


def _one_run(found: list[Reading], path: str, origin: np.ndarray) -> StaticNoise:
    """The noise of the one reading (distinct coordinates) that is a static run; several
    that are: an error naming their options."""
    good, failed = [], []
    distinct: dict[bytes, Reading] = {}
    for r in found:  # readings that differ in their names only are one
        distinct.setdefault(r.points.xyz.tobytes(), r)
    for r in distinct.values():
        times = None
        if "time" in r.points.extra.columns:
            times = hours(r.points.extra["time"].astype(str).tolist())
        q = quaternions(r.points.extra, path) if has_quaternions(r.points.extra) else None
        try:
            good.append((r, static_noise(r.points.xyz, origin, times,
                                         None if q is None else quaternion_matrix(q))))
        except PrrucalError as exc:
            failed.append((r, exc))
    if len(good) == 1:
        rep = good[0][1]
        rep.notes += good[0][0].notes
        return rep
    if good:
        shown = "; ".join(f"{r.label} [{r.option}]" for r, _ in good)
        raise PrrucalError(f"the file reads as a static run in {len(good)} ways: {shown}: "
                           "pick one with its options", path)
    raise failed[0][1].located(path)


def read_static(path: str | Path, origin: np.ndarray, units: str | None = None,
                fmt: str = "auto", columns: str | None = None, names: str | None = None
                ) -> StaticNoise:
    """The tracker's noise from a static run (fixed SMRs shot repeatedly), as ``prrucal noise``
    estimates it, from an export in any layout ``import`` reads (``fmt``, ``columns``,
    ``names``: its options); ``origin`` (3,) mm is where the tracker stands in the file's
    frame. Every error names the file.

    :returns: a ``StaticNoise``: 1-sigma range (mm) and angles (µrad), drift, and
        ``tracker_noise``, the ``--tracker-noise`` text to use.
    """
    path = str(path)
    text, _ = read_any_text(path)
    try:
        found, _ = readings(path, text, fmt, units, None, columns, (), names)
    except PrrucalError as exc:
        raise exc.located(path) from None
    return _one_run(found, path, np.asarray(origin, float))
