"""Test helpers: Measurements from the independent POE machine or from a known Model.

Kept small on purpose; the simulator and the error model are the library's, the plumbing
(exact base references, a fourth target, held-out errors) is here.
"""

from __future__ import annotations

import dataclasses
import hashlib

import numpy as np
import pandas as pd

from prrucal.fit.identifiability import reference_poses
from prrucal.measurement.measurements import Measurements, from_table
from prrucal.model import error_model as em
from prrucal.model import kinematics as kin
from prrucal.model.robot import Robot
from prrucal.virtual.simulate import VirtualMachine, simulate_tracker

T4 = np.array([0.0, 0.0, 60.0])
"""A fourth target in {B}, off the plane of T1..T3."""


def with_t4(robot: Robot) -> Robot:
    """``robot`` with target T4 added; another robot description, so another sha256."""
    sha = hashlib.sha256(f"{robot.sha256}+T4".encode()).hexdigest()
    return dataclasses.replace(robot, targets={**robot.targets, "T4": T4}, sha256=sha)


def setpoints(robot: Robot, n: int, seed: int) -> np.ndarray:
    """Nominal-IK setpoints d (n,3) of n random reachable poses (reference_poses)."""
    zab = reference_poses(robot, n, seed)
    return kin.inverse(kin.Model.nominal(robot), *zab.T).d


def _to_tracker(tracker: np.ndarray, p: np.ndarray) -> np.ndarray:
    return p @ tracker[:3, :3].T + tracker[:3, 3]


def machine_measurements(robot: Robot, machine: VirtualMachine, d: np.ndarray,
                         rng: np.random.Generator, noise: float = 0.01,
                         exact_base: bool = True) -> Measurements:
    """Simulated tracker rows → measurement table → Measurements (via ``from_table``).

    ``exact_base`` replaces the (noisy) base-reference rows by their exact tracker positions.
    """
    ids = [f"P{k:03d}" for k in range(len(d))]
    rows = simulate_tracker(robot, machine, d, ids, rng, noise)
    if exact_base:
        base = rows["pose_id"] == "base"
        rows.loc[base, ["x", "y", "z"]] = _to_tracker(machine.tracker,
                                                      robot.base_reference_array)
    sp = pd.DataFrame(d, columns=["d1", "d2", "d3"]).assign(pose_id=ids)
    table = rows.merge(sp, on="pose_id", how="left")
    return from_table(table, robot)


def model_measurements(robot: Robot, model: kin.Model, d: np.ndarray,
                       rng: np.random.Generator, noise: float,
                       tracker: np.ndarray | None = None) -> Measurements:
    """Targets predicted by ``model`` (error_model.predict) + Gaussian noise; exact base refs."""
    tracker = np.eye(4) if tracker is None else tracker
    pos = em.predict(model, d, robot.target_array, jacobian=False).positions
    pts = _to_tracker(tracker, pos) + rng.normal(0.0, noise, pos.shape)
    base = dict(zip(robot.base_references,
                    _to_tracker(tracker, robot.base_reference_array)))
    return Measurements([f"P{k:03d}" for k in range(len(d))], d, pts,
                        np.ones(pts.shape[:2], bool), base)


def held_out_errors(model: kin.Model, machine: VirtualMachine, d: np.ndarray,
                    ) -> tuple[float, float]:
    """(target RMS mm, orientation RMS deg) of ``model`` against the machine's true poses.

    All of the robot's targets, in {A}; orientation error = angle of R_modelᵀ·R_true.
    """
    T_true, ok = machine.forward(d)
    assert ok.all()
    fk = kin.forward(model, d)
    targets = model.robot.target_array
    p_true = em.target_positions(T_true, targets)
    p_model = em.target_positions(fk.T, targets)
    pos_rms = float(np.sqrt(np.mean(np.sum((p_model - p_true) ** 2, axis=-1))))
    Rd = np.einsum("nji,njk->nik", fk.T[:, :3, :3], T_true[:, :3, :3])
    ang = np.arccos(np.clip((np.trace(Rd, axis1=1, axis2=2) - 1) / 2, -1.0, 1.0))
    return pos_rms, float(np.degrees(np.sqrt(np.mean(ang**2))))
