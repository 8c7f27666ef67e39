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

import signal
from collections.abc import Callable, Iterable
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd
from threadpoolctl import threadpool_limits

from ..deliver.validate import predict_setpoints
from ..errors import PrrucalError
from ..fit import identify as ident
from ..fit.identifiability import MODELS, Sizes, reference_poses
from ..measurement.registration import Registration, register_base
from ..model import error_model as em
from ..model import kinematics as kin
from ..model.robot import Robot
from . import simulate as sim

MACHINES = ("with U defects", "perfect U joints")
HELD_OUT = 50
CONNECT_TIMEOUT = 5.0
"""Seconds to wait for a Dask scheduler before giving up."""
Progress = Callable[[int, int], None]


@dataclass(frozen=True)
class StudyConfig:
    trials: int = 20
    seed: int = 0
    poses: int = 60
    noise: float = 0.01
    solver: str = "tls"
    u_scale: float = 1.0
    """Scale of the U-joint defects (1: ~0.08 mm and ~1 mrad)."""
    prior: Sizes | None = None
    """The identification's prior (``identify``'s default is robot.yaml ``tolerances``:
    :func:`~prrucal.fit.identifiability.prior_option`); None: none."""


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
        meas = sim.measurements_of(robot, machine, d_cal, rng, config.noise)
        before_reg = register_base(robot, meas.base)
        for kind in MODELS:
            res = ident.identify(robot, meas, kind, config.solver, prior=config.prior)
            reg = before_reg or res.registration
            rows.append({
                "trial": trial, "machine": machine_kind, "model": kind,
                "before": held_out_rms(nominal, reg, machine, d_val),
                "after": held_out_rms(res.model, res.registration, machine, d_val),
                "fit_rms": res.after.rms, "estimated": len(res.estimated),
            })
    return rows


def run_study(robot: Robot, config: StudyConfig, jobs: int = 1, progress: Progress | None = None,
              scheduler: str | None = None) -> pd.DataFrame:
    """What ``prrucal study`` runs: is modelling the U joints' defects worth it? Every trial
    draws a virtual machine, measures it, identifies it with each model and scores the
    held-out error.

    The trials run here (``jobs`` 1), in ``jobs`` local processes, or on the Dask cluster
    whose scheduler is at ``scheduler`` (e.g. ``tcp://host:8786``). Each trial is seeded by
    its index, so the rows are the same wherever they were computed. ``progress(done,
    total)`` is called after each trial; on an exception (e.g. KeyboardInterrupt) the trials
    not yet started are cancelled.

    :returns: a DataFrame, one row per trial, machine and model, in trial order (held-out RMS
        before and after, mm), for :func:`summarise`.
    """
    trials = range(config.trials)
    if scheduler is not None:
        with connect(scheduler) as client:
            futures = [client.submit(run_trial, robot, config, k, pure=False) for k in trials]
            return _collect((f.result() for f in futures), config.trials, progress)
    if jobs <= 1:
        return _collect((run_trial(robot, config, k) for k in trials), config.trials, progress)
    pool = ProcessPoolExecutor(max_workers=jobs, initializer=_ignore_interrupts)
    try:
        futures = [pool.submit(run_trial, robot, config, k) for k in trials]
        return _collect((f.result() for f in futures), config.trials, progress)
    finally:
        pool.shutdown(cancel_futures=True)  # waits for the running trials only


def _collect(results: Iterable[list[dict]], total: int,
             progress: Progress | None) -> pd.DataFrame:
    rows: list[dict] = []
    for done, trial_rows in enumerate(results, 1):
        rows += trial_rows
        if progress:
            progress(done, total)
    return pd.DataFrame(rows)


def _ignore_interrupts() -> None:
    """Worker processes leave Ctrl-C (SIGINT to the whole process group) to the parent."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def connect(address: str, timeout: float | None = None) -> Any:
    """A ``distributed.Client`` of the scheduler at ``address`` (the optional extra
    ``prrucal[distributed]``); :class:`PrrucalError` if missing or not reachable in
    ``timeout`` s (default CONNECT_TIMEOUT)."""
    try:
        from distributed import Client
    except ImportError:
        raise PrrucalError("a Dask scheduler needs the optional package 'distributed': "
                           "pip install 'prrucal[distributed]'") from None
    wait = CONNECT_TIMEOUT if timeout is None else timeout
    try:
        return Client(address, timeout=wait, set_as_default=False)
    except Exception as exc:  # OSError (refused, timed out), ValueError (bad address), …
        raise PrrucalError(f"cannot reach the Dask scheduler at {address} within {wait:g} s "
                           f"({type(exc).__name__}: {exc})") from None


def summarise(trials: pd.DataFrame) -> pd.DataFrame:
    """The study's table: mean ± std over the trials of the held-out RMS before and after (mm)
    and the improvement (%), per machine kind and model.

    :returns: a DataFrame, one row per (machine, model).
    """
    t = trials.assign(improvement=100.0 * (1.0 - trials["after"] / trials["before"]))
    g = t.groupby(["machine", "model"], sort=False)
    out = g.agg(trials=("trial", "count"),
                before_mean=("before", "mean"), before_std=("before", "std"),
                after_mean=("after", "mean"), after_std=("after", "std"),
                improvement_mean=("improvement", "mean"), improvement_std=("improvement", "std"))
    return out.reset_index()
