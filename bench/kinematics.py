"""Throughput of batch inverse and forward kinematics (nominal and calibrated models).

    python bench/kinematics.py [--n 10000] [--repeat 3] [--seed 0]

10,000 random poses over the sample robot's workspace (z over its limits, |α|, |β| ≤ tilt);
each figure is the best of ``--repeat`` runs. Goals: ≥ 100,000 poses/s IK and ≥ 10,000
poses/s FK on 2 cores.
"""

from __future__ import annotations

import argparse
import os
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_limits

from prrucal.model import kinematics as kin
from prrucal.model import limb as lb
from prrucal.model.robot import load_robot

ROBOT_YAML = Path(__file__).resolve().parent.parent / "sample_data" / "robot.yaml"
GOAL_IK = 100_000.0
GOAL_FK = 10_000.0


def best_time(fn: Callable[[], kin.KinematicsResult], repeat: int,
              ) -> tuple[float, kin.KinematicsResult]:
    best, out = np.inf, None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=10_000)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()

    threadpool_limits(limits=1, user_api="blas")  # as the CLI runs
    robot = load_robot(ROBOT_YAML)
    rng = np.random.default_rng(args.seed)
    n = args.n
    z = rng.uniform(*robot.z_limits, n)
    alpha, beta = rng.uniform(-robot.tilt, robot.tilt, (2, n))

    nominal = kin.Model.nominal(robot)
    cat = lb.catalogue(robot)
    sigma = np.array([1e-3 if p.is_angle else 0.3 for p in cat])  # 0.3 mm / 1 mrad
    calibrated = nominal.with_deviation(rng.normal(size=len(cat)) * sigma)

    print(f"{n} poses, best of {args.repeat}, {os.cpu_count()} CPUs visible, "
          f"robot {robot.name!r}")
    for label, model in (("nominal", nominal), ("calibrated", calibrated)):
        t_ik, ik = best_time(lambda m=model: kin.inverse(m, z, alpha, beta), args.repeat)
        t_fk, fk = best_time(lambda m=model, d=ik.d: kin.forward(m, d), args.repeat)
        err = np.abs(fk.coords - ik.coords).max()
        print(f"{label:>10} IK {n / t_ik:>12,.0f} poses/s{_goal(label, n / t_ik, GOAL_IK)}"
              f"  ok {ik.ok.mean():.1%}")
        print(f"{label:>10} FK {n / t_fk:>12,.0f} poses/s{_goal(label, n / t_fk, GOAL_FK)}"
              f"  ok {fk.ok.mean():.1%}  max |FK(IK) − pose| {err:.1e}")


def _goal(label: str, rate: float, goal: float) -> str:
    """The issue's goals are for the nominal model."""
    if label != "nominal":
        return ""
    return f"  (goal ≥ {goal:,.0f}{'' if rate >= goal else ', MISSED'})"


if __name__ == "__main__":
    main()
