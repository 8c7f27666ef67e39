"""``identify`` against the by-hand fit: the same poses, the same unknowns, two ways.

The by-hand fit is what an engineer writes with prrucal's kinematics but without its error
model: ``scipy.optimize.least_squares`` (trust-region reflective) on the target residuals in
{A}, with the registration fixed by the base references, the numerical forward kinematics
at every evaluation, a two-point finite-difference Jacobian and scipy's default
tolerances. It estimates exactly the parameters that ``identify`` estimated, from nominal.

``identify`` is timed as the library call the CLI makes (``prrucal.fit.identify.identify``,
complete model, TLS): it also does more than the by-hand fit (base references as rows with
registration unknowns, outlier rounds, covariance, statuses). Both are timed in the same
process on the same data (sample robot, an independent POE machine, σ = 0.01 mm); the table
shows the median of ``--repeat`` runs, the final RMS of each (they must agree: the same
minimum), and the ratio. Goal (issue 22): at least 35×.

    python bench/by_hand.py [--poses 60] [--repeat 3] [--seed 1]
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # as the CLI runs (before numpy)

import numpy as np
from scipy.optimize import least_squares

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from prrucal.fit.identifiability import reference_poses
from prrucal.fit.identify import identify
from prrucal.measurement.measurements import Measurements
from prrucal.measurement.registration import register_base
from prrucal.model import error_model as em
from prrucal.model import kinematics as kin
from prrucal.model.robot import Robot, load_robot, sample_robot_path
from prrucal.virtual.simulate import make_machine, measurements_of

GOAL = 35.0
"""Issue 22: identify at least this many times faster than the by-hand fit."""


def by_hand(robot: Robot, meas: Measurements, names: list[str]) -> tuple[kin.Model, int]:
    """Least squares over ``names`` (scaled to mm, mrad) of |p_model − p_measured| in {A};
    returns the fitted model and the number of residual evaluations."""
    nominal = kin.Model.nominal(robot)
    cat = [p.name for p in nominal.catalogue]
    idx = np.array([cat.index(n) for n in names])
    scale = np.array([1.0 if nominal.catalogue[k].unit == "mm" else 1e-3 for k in idx])
    reg = register_base(robot, meas.base)
    measured = reg.to_base(meas.points)[meas.mask]
    targets = robot.target_array

    def residuals(x: np.ndarray) -> np.ndarray:
        dev = np.zeros(nominal.params.size)
        dev[idx] = x * scale
        pred = em.predict(nominal.with_deviation(dev), meas.d, targets, jacobian=False)
        return (pred.positions[meas.mask] - measured).ravel()

    fit = least_squares(residuals, np.zeros(idx.size), jac="2-point", method="trf")
    dev = np.zeros(nominal.params.size)
    dev[idx] = fit.x * scale
    return nominal.with_deviation(dev), int(fit.nfev + fit.njev * idx.size)


def rms_in_base(robot: Robot, model: kin.Model, meas: Measurements) -> float:
    """3-D RMS (mm) of the model's targets against the points, registered by the base."""
    reg = register_base(robot, meas.base)
    pred = em.predict(model, meas.d, robot.target_array, jacobian=False)
    e = pred.positions[meas.mask] - reg.to_base(meas.points)[meas.mask]
    return float(np.sqrt(np.mean(np.sum(e**2, axis=1))))


def timed(fn, repeat: int) -> tuple[float, object]:
    """Median wall time of ``fn()`` over ``repeat`` runs, and its last value."""
    times, out = [], None
    for _ in range(repeat):
        start = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times), out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--poses", type=int, default=60)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--seed", type=int, default=1)
    opts = ap.parse_args()
    robot = load_robot(sample_robot_path())
    rng = np.random.default_rng(opts.seed)
    machine = make_machine(robot, rng)
    zab = reference_poses(robot, opts.poses, opts.seed)
    d = kin.inverse(kin.Model.nominal(robot), *zab.T).d
    meas = measurements_of(robot, machine, d, rng, 0.01)
    t_id, result = timed(lambda: identify(robot, meas, "complete", "tls"), opts.repeat)
    names = [n for n in result.estimated if not n.startswith("REG.")]
    t_hand, (hand, evaluations) = timed(lambda: by_hand(robot, meas, names), opts.repeat)
    ratio = t_hand / t_id
    print(f"sample robot, {opts.poses} poses, {int(meas.mask.sum())} points, "
          f"{len(names)} parameters estimated; median of {opts.repeat}; "
          f"OPENBLAS_NUM_THREADS={os.environ['OPENBLAS_NUM_THREADS']}, "
          f"load {os.getloadavg()[0]:.1f}")
    print(f"{'fit':34s} {'seconds':>8s} {'RMS in {A} (mm)':>16s}")
    print(f"{'identify (complete, tls)':34s} {t_id:8.3f} "
          f"{rms_in_base(robot, result.model, meas):16.5f}")
    print(f"{'by hand (least_squares, FD, ' + str(evaluations) + ' FK)':34s} {t_hand:8.3f} "
          f"{rms_in_base(robot, hand, meas):16.5f}")
    print(f"identify is {ratio:.1f}× faster (goal ≥ {GOAL:.0f}×: "
          f"{'met' if ratio >= GOAL else 'MISSED'})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
