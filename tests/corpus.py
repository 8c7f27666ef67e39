"""A corpus of realistic tracker files, generated (not committed): static runs in SA's name
styles, a trajectory, metres without a unit line, a frozen run, Leica Tracker Pilot CSVs
(apostrophe time stamps, per-axis U(95)), an unreadable time column.

Shots are drawn here in spherical coordinates about the tracker (range, azimuth,
elevation, independent Gaussian noise of :data:`SIGMA`), not with the project's noise
model. Each :class:`Sample` says what ``noise`` must do with it: read it (``static``) or
refuse it with a message part (``refuse``).
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from datetime import datetime, timedelta

import numpy as np

SIGMA = {"range": 0.005, "azimuth": 6e-6, "elevation": 4e-6}
"""1-sigma of the generated shots: mm, rad, rad."""
SMRS = ((3200.0, 0.4, -0.1), (5100.0, 2.2, 0.12), (2400.0, -1.0, 0.05))
"""(range mm, azimuth rad, elevation rad) of the fixed SMRs, tracker at the origin."""
T0 = datetime(2025, 2, 12, 16, 0, 0)


@dataclass
class Sample:
    name: str
    text: str
    static: bool
    """``noise`` reads it as a static run of fixed SMRs."""
    refuse: str = ""
    """A part of ``noise``'s refusal when not static."""
    shots: np.ndarray | None = None
    """(M,3) the generated shots (mm) of a static run."""
    seconds: float = 0.0
    """Time stamps' span (s), 0 without."""


def spherical(rng: np.random.Generator, n: int, smrs=SMRS) -> np.ndarray:
    """(len(smrs)·n, 3) shots, interleaved SMR by SMR (as a tracker cycles through them)."""
    out = np.empty((n, len(smrs), 3))
    for j, (rho, az, el) in enumerate(smrs):
        r = rho + rng.normal(0, SIGMA["range"], n)
        a = az + rng.normal(0, SIGMA["azimuth"], n)
        e = el + rng.normal(0, SIGMA["elevation"], n)
        out[:, j] = np.column_stack([r * np.cos(e) * np.cos(a), r * np.cos(e) * np.sin(a),
                                     r * np.sin(e)])
    return out.reshape(-1, 3)


def _sa_lines(xyz: np.ndarray, style: str, sep: str = ",", scale: float = 1.0) -> list[str]:
    """Headerless SA data lines in a name style: ``cgp`` (Collection, Group, numbered
    Point), ``gp`` (Group, numbered Point), ``p`` (numbered Point), ``none``."""
    out = []
    for k, (x, y, z) in enumerate(xyz * scale, start=1):
        names = {"cgp": ["Static", "Group1", str(k)], "gp": ["Group1", str(k)],
                 "p": [str(k)], "none": []}[style]
        out.append(sep.join([*names, f"{x:.6f}", f"{y:.6f}", f"{z:.6f}"]))
    return out


SA_HEAD = ["// SpatialAnalyzer 2024.1.0502.12 - ASCII export", "// Working frame: World",
           "// Cartesian, X Y Z, mm"]


def static_runs(seed: int = 1) -> Iterator[Sample]:
    """SA static runs as the Guide recommends exporting them: numbered points in every name
    style, with and without ``//`` lines, commas or white space."""
    rng = np.random.default_rng(seed)
    for style in ("cgp", "gp", "p", "none"):
        for head, sep in ((SA_HEAD, ","), ([], ","), (SA_HEAD[:1], " ")):
            xyz = spherical(rng, 200)
            text = "\n".join([*head, *_sa_lines(xyz, style, sep)]) + "\n"
            yield Sample(f"sa-{style}-{len(head)}-{'comma' if sep == ',' else 'space'}",
                         text, True, shots=xyz)


def leica_pilot(name: str, seed: int = 2, n: int = 150, every: float = 0.5, time_text=None,
                per_axis: bool = True) -> Sample:
    """A Leica Tracker Pilot CSV of a static run: no name column, bracketed units, per-axis
    U(95), apostrophe time stamps with milliseconds, a reflector column."""
    rng = np.random.default_rng(seed)
    xyz = spherical(rng, n)
    u95 = "U(95) X [mm],U(95) Y [mm],U(95) Z [mm]" if per_axis else "U(95) [mm]"
    rows = ["X [mm],Y [mm],Z [mm]," + u95 + ",Time Stamp,Target"]
    for k, (x, y, z) in enumerate(xyz):
        t = T0 + timedelta(seconds=every * k)
        stamp = (time_text(k) if time_text
                 else f"'{t:%d.%m.%Y %H:%M:%S}.{t.microsecond // 1000:03d}")
        u = "0.012,0.015,0.011" if per_axis else "0.02"
        rows.append(f"{x:.4f},{y:.4f},{z:.4f},{u},{stamp},RRR 1.5in #4711")
    return Sample(name, "\n".join(rows) + "\n", True, shots=xyz,
                  seconds=0.0 if time_text else every * (len(xyz) - 1))


def refused(seed: int = 3) -> Iterator[Sample]:
    """Files that are not static runs of fixed SMRs: ``noise`` must refuse them."""
    rng = np.random.default_rng(seed)
    xyz = spherical(rng, 100)
    yield Sample("metres-no-unit-line", "\n".join(_sa_lines(xyz, "p", scale=1e-3)) + "\n",
                 False, "--units m")
    path = np.cumsum(rng.normal(0, 0.02, (20_000, 3)), axis=0) + np.array([3000.0, 500.0, 200.0])
    yield Sample("trajectory-20000", "\n".join([*SA_HEAD, *_sa_lines(path, "gp")]) + "\n",
                 False, "moving")
    frozen = np.repeat(xyz[:1], 50, axis=0)
    yield Sample("frozen", "\n".join([*SA_HEAD, *_sa_lines(frozen, "cgp")]) + "\n", False,
                 "frozen")


def corpus() -> list[Sample]:
    """Every sample."""
    return [*static_runs(), leica_pilot("leica-pilot-axis"),
            leica_pilot("leica-pilot-one", per_axis=False),
            leica_pilot("leica-pilot-bad-time", time_text=lambda k: f"after {k} shots"),
            *refused()]
