"""Time of the drift check between base-reference sets (``registration.base_drift``).

Sets of the sample robot's base references measured again and again (2 µm noise), one of
them moved by 0.4 mm; the median CPU time of 3 runs for each number of sets. Issue 22: 3 000
sets took 46–75 s before; the check is now linear in the sets.

    python bench/drift.py [--sets 3000 33000]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from prrucal.measurement.registration import base_drift
from prrucal.model.robot import load_robot, sample_robot_path


def sets_of(robot, count: int, rng: np.random.Generator) -> dict:
    """``count`` re-measured sets of the base references (a tracker pose), one moved."""
    theta = 1.1
    R = np.array([[np.cos(theta), -np.sin(theta), 0.0], [np.sin(theta), np.cos(theta), 0.0],
                  [0.0, 0.0, 1.0]])
    pts = {n: R @ p + np.array([2500.0, -300.0, 150.0]) for n, p in robot.base_references.items()}
    sets = {"base": pts} | {f"base-{k}": {n: p + rng.normal(0, 0.002, 3) for n, p in
                                          pts.items()} for k in range(count - 1)}
    sets[f"base-{count // 2}"] = {n: p + np.array([0.0, 0.0, 0.4]) for n, p in pts.items()}
    return sets


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sets", type=int, nargs="+", default=[3000, 33000])
    opts = ap.parse_args()
    robot = load_robot(sample_robot_path())
    rng = np.random.default_rng(2)
    for count in opts.sets:
        sets = sets_of(robot, count, rng)
        times = []
        for _ in range(3):
            started = time.process_time()
            drift = base_drift(robot, sets)
            times.append(time.process_time() - started)
        print(f"{count:6d} sets: {statistics.median(times):6.3f} s CPU (median of 3), largest "
              f"drift {drift.displacement:.3f} mm between {drift.first} and {drift.second}")


if __name__ == "__main__":
    main()
