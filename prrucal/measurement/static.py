"""The tracker's noise from a static run (``prrucal noise``; README: Tracker files).

A static run is one or more fixed SMRs shot repeatedly. Shots are grouped by position (a
shot joins the first group whose first shot is within :data:`GROUP_RADIUS` mm; groups with
fewer than :data:`MIN_SHOTS` shots are left out). Per group, with its mean m seen from the
tracker at ``origin`` (export frame; z is the vertical, as in
:mod:`prrucal.measurement.noise`): distance ρ, elevation e, beam b, horizontal h and
vertical v across it. Each shot's deviation from m splits into range (·b, mm), azimuth
(·h / (ρ cos e), rad) and elevation (·v / ρ, rad). The 1-sigma values are the standard
deviations about each group's mean, pooled: √(Σ dev² / Σ (n − 1)) — not of successive
differences, which shots at a high rate (correlated) make too small. ``angle`` is the RMS of
azimuth and elevation.

Drift: ``max``, the largest distance between a group's mean and the mean of a window of
``max(10, n/10)`` consecutive shots of it (mm); ``per_hour``, the largest rate of a
straight-line fit of position against the time stamps (mm/h), None without time stamps.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import PrrucalError
from ..model.orientation import quaternion_matrix
from .encoding import read_any_text
from .layout import readings
from .orientation import has_quaternions, pooled_sigma, quaternions
from .vendor import hours

GROUP_RADIUS = 1.0
MIN_SHOTS = 10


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
                "orientation": None if self.orientation is None else self.orientation * 1e6,
                "tracker_noise": self.spec()}

    def summary(self) -> list[str]:
        out = [f"{self.points} shots of {self.targets} fixed target(s), mean distance "
               f"{self.distance:.0f} mm",
               f"1-sigma: range {self.range * 1e3:.2f} µm, azimuth {self.azimuth * 1e6:.2f} "
               f"µrad, elevation {self.elevation * 1e6:.2f} µrad (angle "
               f"{self.angle * 1e6:.2f} µrad)",
               f"drift: largest displacement of the running mean {self.drift_max * 1e3:.1f} µm"
               + ("" if self.drift_per_hour is None
                  else f", {self.drift_per_hour * 1e3:.1f} µm per hour"),
               *([] if self.orientation is None else [
                   f"orientation (6-D probe) 1-sigma per axis: {self.orientation * 1e6:.1f} µrad "
                   "(robot.yaml tracker.noise.orientation)"]),
               f"use: --tracker-noise {self.spec()}"]
        if self.left_out:
            out.append(f"{self.left_out} shot(s) in groups of fewer than {MIN_SHOTS} left out")
        return out


def group_shots(xyz: np.ndarray, radius: float = GROUP_RADIUS) -> np.ndarray:
    """Group index of each shot (M,3): the first group whose first shot is within
    ``radius``, else a new one."""
    leaders: list[np.ndarray] = []
    out = np.empty(len(xyz), dtype=int)
    for m, p in enumerate(xyz):
        d = np.linalg.norm(np.array(leaders) - p, axis=1) if leaders else np.empty(0)
        hit = np.flatnonzero(d <= radius)
        if hit.size:
            out[m] = hit[0]
        else:
            leaders.append(p)
            out[m] = len(leaders) - 1
    return out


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
    group's shots (n,3) in file order, with their times (hours) or None."""
    n = len(points)
    w = max(MIN_SHOTS, n // 10)
    c = np.cumsum(np.vstack([np.zeros(3), points]), axis=0)
    window = (c[w:] - c[:-w]) / w
    largest = float(np.linalg.norm(window - points.mean(axis=0), axis=1).max())
    if t is None or not np.isfinite(t).all() or np.ptp(t) <= 0:
        return largest, None
    slope = np.polyfit(t - t.mean(), points - points.mean(axis=0), 1)[0]
    return largest, float(np.linalg.norm(slope))


def static_noise(xyz: np.ndarray, origin: np.ndarray, times: np.ndarray | None = None,
                 rotations: np.ndarray | None = None) -> StaticNoise:
    """The noise of a static run: shots (M,3) mm, tracker at ``origin``, times in hours,
    a 6-D probe's orientations (M,3,3; NaN where a shot has none) if any."""
    groups = group_shots(xyz)
    counts = np.bincount(groups)
    kept = np.flatnonzero(counts >= MIN_SHOTS)
    if not kept.size:
        raise PrrucalError(f"no fixed target shot {MIN_SHOTS} times or more (shots within "
                           f"{GROUP_RADIUS:g} mm of each other form one target)")
    sums, dof, dist, drift, rate = np.zeros(3), 0, [], 0.0, []
    for g in kept:
        pts = xyz[groups == g]
        mean = pts.mean(axis=0)
        rho, cos_e, b, h, v = _axes(mean, origin)
        dev = pts - mean
        parts = np.stack([dev @ b, dev @ h / (rho * cos_e), dev @ v / rho], axis=1)
        sums += (parts**2).sum(axis=0)
        dof += len(pts) - 1
        dist.append(rho)
        d_max, d_rate = _drift(pts, None if times is None else times[groups == g])
        drift = max(drift, d_max)
        rate.append(d_rate)
    sigma = np.sqrt(sums / dof)
    per_hour = None if any(r is None for r in rate) else float(max(rate))
    return StaticNoise(int(counts[kept].sum()), int(kept.size), float(np.mean(dist)),
                       float(sigma[0]), float(sigma[1]), float(sigma[2]), drift, per_hour,
                       int(len(xyz) - counts[kept].sum()),
                       None if rotations is None else pooled_sigma(
                           [rotations[groups == g] for g in kept], MIN_SHOTS))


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


def read_static(path: str | Path, origin: np.ndarray, units: str | None = None
                ) -> StaticNoise:
    """:func:`static_noise` of a static-run export in any layout ``import`` reads."""
    path = str(path)
    text, _ = read_any_text(path)
    found, _ = readings(path, text, units=units)
    points = found[0].points
    times = None
    if "time" in points.extra.columns:
        times = hours(points.extra["time"].astype(str).tolist())
    q = quaternions(points.extra, path) if has_quaternions(points.extra) else None
    return static_noise(points.xyz, np.asarray(origin, float), times,
                        None if q is None else quaternion_matrix(q))
