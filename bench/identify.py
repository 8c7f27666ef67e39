"""Wall time of ``prrucal.fit.identify.identify`` versus the number of poses.

Sample robot (3 targets), an independent POE virtual machine with the default errors,
tracker noise σ = 0.01 mm, complete model, TLS. Goal: ≤ 2 s for 200 poses on 2 cores.

    python bench/identify.py [--poses 50 100 200 400] [--repeat 3] [--blas-threads N]

``--blas-threads`` (default 1, as the CLI runs) sets OPENBLAS_NUM_THREADS / OMP_NUM_THREADS
before numpy is imported (the matrices here are small; BLAS threads cost more than they save).
"""

from __future__ import annotations

import argparse
import os
import sys
import time

GOAL = {200: 2.0}
"""Goal wall time (s) by pose count (2 cores)."""


def _args() -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--poses", type=int, nargs="+", default=[50, 100, 200, 400])
    ap.add_argument("--repeat", type=int, default=3, help="timed runs per size (median shown)")
    ap.add_argument("--blas-threads", type=int, default=1)
    ap.add_argument("--seed", type=int, default=1)
    return ap.parse_args()


def main() -> int:
    args = _args()
    if args.blas_threads is not None:
        for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
            os.environ[var] = str(args.blas_threads)
    import numpy as np
    import pandas as pd

    from prrucal.fit.identifiability import reference_poses
    from prrucal.fit.identify import identify
    from prrucal.measurement.measurements import from_table
    from prrucal.model import kinematics as kin
    from prrucal.model.robot import load_robot, sample_robot_path
    from prrucal.virtual.simulate import make_machine, simulate_tracker

    robot = load_robot(sample_robot_path())
    rng = np.random.default_rng(args.seed)
    machine = make_machine(robot, rng)
    nominal = kin.Model.nominal(robot)
    threads = os.environ.get("OPENBLAS_NUM_THREADS", "default")
    print(f"identify: sample robot, {len(robot.targets)} targets, POE machine, σ = 0.01 mm, "
          f"complete, tls; {os.cpu_count()} CPUs, OPENBLAS_NUM_THREADS={threads}, "
          f"median of {args.repeat}")
    print(f"{'poses':>6} {'equations':>9} {'rank':>5} {'iter':>5} {'rms after':>10} "
          f"{'median s':>9} {'min s':>7}  goal")
    for n in args.poses:
        zab = reference_poses(robot, n, args.seed + n)
        d = kin.inverse(nominal, *zab.T).d
        ids = [f"P{k:04d}" for k in range(n)]
        rows = simulate_tracker(robot, machine, d, ids, rng, 0.01)
        sp = pd.DataFrame(d, columns=["d1", "d2", "d3"]).assign(pose_id=ids)
        meas = from_table(rows.merge(sp, on="pose_id", how="left"), robot)
        times = []
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            result = identify(robot, meas, "complete", "tls")
            times.append(time.perf_counter() - t0)
        med = float(np.median(times))
        goal = GOAL.get(n)
        verdict = "" if goal is None else f"≤ {goal:.1f} s: {'met' if med <= goal else 'MISSED'}"
        print(f"{n:6d} {result.equations:9d} {result.rank:5d} {result.iterations:5d} "
              f"{result.after.rms:10.4f} {med:9.3f} {min(times):7.3f}  {verdict}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
