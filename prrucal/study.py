"""The paper's question by Monte Carlo: how much do U-joint defects matter after calibration?

Each trial draws two virtual machines (independent POE simulator, same seed, so the same
errors but for the U joints): one with U-joint defects and one with perfect U joints. Each
is measured on N calibration poses and identified with the complete and with the u-ignored
model; both models are then checked on held-out poses. The held-out error is the 3-D
distance between the model's predicted target positions, mapped into the tracker frame by
the calibration's registration, and the machine's true (noise-free) target positions there:
what a perfect tracker would report.
"""

from __future__ import annotations

from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass

import numpy as np
import pandas as pd
from threadpoolctl import threadpool_limits

from . import error_model as em
from . import identify as ident
from . import kinematics as kin
from . import simulate as sim
from .identifiability import MODELS, reference_poses
from .measurements import Measurements
from .registration import Registration, register_base
from .robot import Robot
from .validate import predict_setpoints

MACHINES = ("with U defects", "perfect U joints")
HELD_OUT = 50


@dataclass(frozen=True)
class StudyConfig:
    trials: int = 20
    seed: int = 0
    poses: int = 60
    noise: float = 0.01
    solver: str = "tls"
    u_scale: float = 1.0
    """Scale of the U-joint defects (1: ~0.08 mm and ~1 mrad)."""


def _measure(robot: Robot, machine: sim.VirtualMachine, d: np.ndarray,
             rng: np.random.Generator, noise: float) -> Measurements:
    """Simulated measurements of ``machine`` at setpoints d (base references included)."""
    ids = [f"P{k:03d}" for k in range(d.shape[0])]
    rows = sim.simulate_tracker(robot, machine, d, ids, rng, noise)
    base = rows[rows["pose_id"] == "base"]
    pts = rows[rows["pose_id"] != "base"][["x", "y", "z"]].to_numpy(float)
    k = len(robot.targets)
    return Measurements(ids, d, pts.reshape(-1, k, 3), np.ones((d.shape[0], k), bool),
                        {r.target: np.array([r.x, r.y, r.z]) for r in base.itertuples()})


def held_out_rms(model: kin.Model, reg: Registration, machine: sim.VirtualMachine,
                 d: np.ndarray) -> float:
    """RMS 3-D error (mm) of ``model`` against the true target positions, tracker frame
    (NaN if the model has no pose for some setpoint)."""
    T_true, _ = machine.forward(d)
    true = em.target_positions(T_true, model.robot.target_array) @ machine.tracker[:3, :3].T \
        + machine.tracker[:3, 3]
    pred = predict_setpoints(model, d, reg, "model").positions
    return float(np.sqrt(np.mean(np.sum((pred - true) ** 2, axis=-1))))


def run_trial(robot: Robot, config: StudyConfig, trial: int) -> list[dict]:
    """One trial: both machines × both models → rows of held-out RMS before/after."""
    with threadpool_limits(limits=1, user_api="blas"):  # small matrices: threads only cost
        return _trial(robot, config, trial)


def _trial(robot: Robot, config: StudyConfig, trial: int) -> list[dict]:
    nominal = kin.Model.nominal(robot)
    zab = reference_poses(robot, config.poses + HELD_OUT, seed=10_000 + trial)
    d = kin.inverse(nominal, *zab.T).d
    d_cal, d_val = d[:config.poses], d[config.poses:]
    rows = []
    for machine_kind in MACHINES:
        rng = np.random.default_rng([config.seed, trial])
        base = sim.ErrorSizes()
        sizes = sim.ErrorSizes(u_distance=base.u_distance * config.u_scale,
                               u_angle=base.u_angle * config.u_scale)
        machine = sim.make_machine(robot, rng, u_defects=machine_kind == MACHINES[0],
                                   sizes=sizes)
        meas = _measure(robot, machine, d_cal, rng, config.noise)
        before_reg = register_base(robot, meas.base)
        for kind in MODELS:
            res = ident.identify(robot, meas, kind, config.solver)
            reg = before_reg or res.registration
            rows.append({
                "trial": trial, "machine": machine_kind, "model": kind,
                "before": held_out_rms(nominal, reg, machine, d_val),
                "after": held_out_rms(res.model, res.registration, machine, d_val),
                "fit_rms": res.after.rms, "identified": len(res.identified),
            })
    return rows


def run_study(robot: Robot, config: StudyConfig, jobs: int = 1,
              progress: Callable[[int, int], None] | None = None) -> pd.DataFrame:
    """All trials (in ``jobs`` processes); one row per trial, machine and model."""
    rows: list[dict] = []
    trials = range(config.trials)
    if jobs <= 1:
        for k in trials:
            rows += run_trial(robot, config, k)
            if progress:
                progress(k + 1, config.trials)
    else:
        with ProcessPoolExecutor(max_workers=jobs) as pool:
            futures = [pool.submit(run_trial, robot, config, k) for k in trials]
            for done, f in enumerate(futures, 1):
                rows += f.result()
                if progress:
                    progress(done, config.trials)
    return pd.DataFrame(rows)


def summarise(trials: pd.DataFrame) -> pd.DataFrame:
    """Mean ± std over trials of held-out RMS before/after (mm) and improvement (%)."""
    t = trials.assign(improvement=100.0 * (1.0 - trials["after"] / trials["before"]))
    g = t.groupby(["machine", "model"], sort=False)
    out = g.agg(trials=("trial", "count"),
                before_mean=("before", "mean"), before_std=("before", "std"),
                after_mean=("after", "mean"), after_std=("after", "std"),
                improvement_mean=("improvement", "mean"), improvement_std=("improvement", "std"))
    return out.reset_index()
