"""`prrucal demo`: the whole workflow on the sample robot, command by command.

check → plan → ik → simulate (base references again at the end) → import (drift check) →
identify (complete, u-ignored) → validate →
compensate → report → corrected setpoints measured again on the
same virtual machine (``simulate --machine``) and compared with the commanded poses
(``validate --commanded``, ``report --commanded``); the summary then drives random poses with
nominal and corrected setpoints on that machine to show what the user gains. The files stay
in the work folder (``./prrucal-demo`` unless ``--workdir``), marked by :data:`MARKER`.
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import PrrucalError
from ..fit.calibration import load_calibration
from ..model import kinematics as kin
from ..model.robot import load_robot, sample_robot_path
from .truth import load_machine

SEED = 7
"""Seed of the virtual machine (and its tracker noise) used by the demo."""
SEED_AFTER = 8
"""Seed of the tracker noise when the same machine is measured after compensation."""
ACCEPT = "0.05,0.15"
"""The acceptance limits the demo's reports judge by: held-out RMS and max 3-D error (mm)."""
TRACKER_NOISE = "range=0.005,angle=6"
"""The virtual tracker's 1-sigma noise: 5 µm along the beam, 6 µrad across it (a laser tracker
with an interferometer or ADM, 2–3 m away: 12–18 µm across the beam)."""
REPORT = "report.html"
REPORT_AFTER = "report-after.html"
FOLDER = "prrucal-demo"
"""The work folder when no ``--workdir`` is given (in the current folder)."""
MARKER = ".prrucal-demo"
"""The file that marks a folder the demo wrote (it may write there again)."""


def steps() -> list[tuple[str, list[str]]]:
    """(what it does, prrucal arguments) of each step, run in the work folder."""
    r = ["--robot", "robot.yaml"]
    return [
        ("check the robot description before measuring", ["check", "robot.yaml"]),
        ("plan 40 calibration and 20 validation poses",
         ["plan", *r, "--count", "40", "--validation", "20", "--seed", "1",
          "--tracker-noise", TRACKER_NOISE, "-o", "poses.csv"]),
        ("setpoints of the nominal model", ["ik", *r, "poses.csv", "-o", "setpoints.csv"]),
        ("measure a virtual machine with a virtual tracker, the base references again at "
         "the end", ["simulate", *r, "setpoints.csv", "--seed", str(SEED), "--tracker-noise",
                     TRACKER_NOISE, "--base-again", "end", "--truth", "truth.yaml", "-o",
                     "tracker.csv"]),
        ("join tracker points with setpoints, check the drift between the base sets",
         ["import", "tracker.csv", "--setpoints", "setpoints.csv", *r, "--tracker-noise",
          TRACKER_NOISE, "-o", "measurements.csv"]),
        ("identify, complete model",
         ["identify", *r, "measurements.csv", "--set", "calibration", "--tracker-noise",
          TRACKER_NOISE, "-o", "cal-complete.yaml"]),
        ("identify, U joints assumed perfect",
         ["identify", *r, "measurements.csv", "--set", "calibration", "--model", "u-ignored",
          "--tracker-noise", TRACKER_NOISE, "-o", "cal-u-ignored.yaml"]),
        ("validate the complete model on the held-out poses",
         ["validate", *r, "--calibration", "cal-complete.yaml", "measurements.csv",
          "--set", "validation", "-o", "validation-complete.json"]),
        ("validate the u-ignored model on the held-out poses",
         ["validate", *r, "--calibration", "cal-u-ignored.yaml", "measurements.csv",
          "--set", "validation", "-o", "validation-u-ignored.json"]),
        ("compensation table for the controller, over the robot's limits",
         ["compensate", *r, "--calibration", "cal-complete.yaml", "--planned", "poses.csv",
          "-o", "compensation.yaml"]),
        ("calibration report (HTML), with acceptance limits",
         ["report", *r, "--calibration", "cal-complete.yaml", "measurements.csv",
          "--compensation", "compensation.yaml", "--accept", ACCEPT, "-o", REPORT]),
        ("corrected setpoints of the calibrated model",
         ["ik", *r, "--calibration", "cal-complete.yaml", "poses.csv", "-o", "corrected.csv"]),
        ("drive them on the same virtual machine, measure again (fresh tracker noise)",
         ["simulate", *r, "corrected.csv", "--machine", "truth.yaml", "--seed", str(SEED_AFTER),
          "--tracker-noise", TRACKER_NOISE, "-o", "tracker-after.csv"]),
        ("join the new tracker points with the corrected setpoints",
         ["import", "tracker-after.csv", "--setpoints", "corrected.csv", *r, "-o",
          "after.csv"]),
        ("achieved errors: measured after compensation vs the commanded poses",
         ["validate", *r, "--calibration", "cal-complete.yaml", "after.csv",
          "--commanded", "poses.csv", "-o", "validation-after.json"]),
        ("report of the verification run after compensation (HTML)",
         ["report", *r, "--calibration", "cal-complete.yaml", "after.csv",
          "--commanded", "poses.csv", "--accept", ACCEPT, "-o", REPORT_AFTER]),
    ]


@dataclass
class Driven:
    """Task-coordinate errors (z mm, α and β deg) achieved on the virtual machine."""

    nominal_rms: np.ndarray
    corrected_rms: np.ndarray


def drive_compensated(workdir: Path, calibrations: Sequence[str] = ("cal-complete.yaml",),
                      n: int = 50) -> list[Driven]:
    """Command n random poses with nominal and with each calibration's setpoints on the demo
    machine (the one ``prrucal simulate --truth truth.yaml`` saved)."""
    robot = load_robot(workdir / "robot.yaml")
    machine = load_machine(workdir / "truth.yaml", robot)
    rng = np.random.default_rng(99)
    zab = np.column_stack([rng.uniform(*robot.z_limits, n),
                           rng.uniform(-robot.tilt, robot.tilt, (n, 2)) * 0.8])
    nominal = kin.inverse(kin.Model.nominal(robot), *zab.T)

    def errors(res: kin.KinematicsResult) -> np.ndarray:
        """(n, 3) achieved − commanded z, α, β (mm, deg); NaN where not driven."""
        out = np.full((n, 3), np.nan)
        T, reached = machine.forward(res.d[res.ok])
        out[np.flatnonzero(res.ok)[reached]] = kin.pose_coords(T[reached])[:, 2:5] - \
            zab[res.ok][reached]
        out[:, 1:] = np.degrees(out[:, 1:])
        return out

    def rms(err: np.ndarray, ok: np.ndarray) -> np.ndarray:
        return np.sqrt(np.mean(err[ok] ** 2, axis=0))

    before = errors(nominal)
    out = []
    for name in calibrations:
        corrected = kin.inverse(load_calibration(workdir / name, robot).model, *zab.T)
        after = errors(corrected)
        ok = np.isfinite(before).all(axis=1) & np.isfinite(after).all(axis=1)
        out.append(Driven(rms(before, ok), rms(after, ok)))
    return out


@dataclass
class Seen:
    """Target points of the measured poses: the plan's ``targets`` column, what the virtual
    tracker measured, and poses × targets."""

    planned: int
    measured: int
    total: int


def seen_points(workdir: Path) -> Seen:
    """Count the visible target points: plan (poses.csv) against measurement (measurements.csv)."""
    from ..measurement import tables

    poses = tables.pose_columns(workdir / "poses.csv")
    meas = tables.measurement_columns(workdir / "measurements.csv")
    planned = sum(len(str(t).split()) for t in poses["targets"].tolist())
    total = len(poses) * len(load_robot(workdir / "robot.yaml").targets)
    return Seen(planned, int((~tables.is_base(meas["pose_id"].tolist())).sum()), total)


def prepare(workdir: Path) -> None:
    """Create the work folder if needed, mark it as the demo's and copy the sample robot.yaml
    into it; refuse a file, or a folder with files the demo did not write (no marker)."""
    if workdir.exists() and not workdir.is_dir():
        raise PrrucalError(f"{workdir} is a file, not a folder: give another folder with "
                           "--workdir DIR")
    if workdir.is_dir() and any(workdir.iterdir()) and not (workdir / MARKER).exists():
        raise PrrucalError(f"{workdir} is not empty and not a folder prrucal demo wrote (no "
                           f"{MARKER} in it): give a new or empty folder with --workdir DIR")
    workdir.mkdir(parents=True, exist_ok=True)
    (workdir / MARKER).write_text("written by prrucal demo; it may overwrite its files here\n")
    shutil.copy(sample_robot_path(), workdir / "robot.yaml")


def run(workdir: Path, invoke: Callable[[list[str]], int],
        announce: Callable[[str, list[str]], None]) -> None:
    """Run every step through ``invoke`` (the CLI) in ``workdir`` (:func:`prepare` it
    first), announcing each command first."""
    here = Path.cwd()
    os.chdir(workdir)
    try:
        for what, args in steps():
            announce(what, args)
            if invoke(args) != 0:
                raise PrrucalError(f"demo step failed: prrucal {' '.join(args)} (in {workdir})")
    finally:
        os.chdir(here)
