"""Time and peak memory of a large campaign's import and identify, as whole processes.

Random reachable poses (``--poses``, default 39 000: about 100 000 visible target points with
the sample robot's tracker) go through ``ik`` and ``simulate`` into a tracker CSV; then
``prrucal import`` and ``prrucal identify --tracker-noise`` run as their own processes and
each one's wall time, CPU time (user + system: less inflated by other work on the
machine than wall time) and peak resident memory (``os.wait4``'s usage of the child; this
process stays small, as a child's peak counts from its parent's size) are printed,
beside ``python -c "import numpy"`` (N) of the same run. Goal (issue 22): 100 000 points
identified in ≤ 30 s and ≤ 700 MB.

    python bench/large.py [--poses 39000] [--keep DIR]
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

MAIN = "import sys; from prrucal.cli import main; sys.argv[0] = 'prrucal'; main()"
NOISE = "range=0.005,angle=6"


def run(args: list[str], env: dict[str, str], cwd: Path) -> tuple[float, float, float]:
    """(wall seconds, CPU seconds, peak MB) of ``python ARGS`` (a failure stops the bench)."""
    start = time.perf_counter()
    pid = subprocess.Popen([sys.executable, *args], env=env, cwd=cwd,
                           stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    _, status, usage = os.wait4(pid.pid, 0)
    seconds = time.perf_counter() - start
    if status != 0:
        raise SystemExit(f"failed: python {' '.join(args)}\n{pid.stderr.read()}")
    return seconds, usage.ru_utime + usage.ru_stime, usage.ru_maxrss / 1024


def write_poses(path: Path, n: int) -> None:
    """n reachable (z, α, β) poses spread over the sample robot's limits (deg in the file)."""
    import numpy as np

    from prrucal.fit.identifiability import reference_poses
    from prrucal.model.robot import load_robot, sample_robot_path

    zab = reference_poses(load_robot(sample_robot_path()), n, 5)
    lines = ["pose_id,z,alpha,beta"] + [
        f"P{k:05d},{z:.4f},{np.degrees(a):.5f},{np.degrees(b):.5f}"
        for k, (z, a, b) in enumerate(zab)]
    path.write_text("\n".join(lines) + "\n")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--poses", type=int, default=39000)
    ap.add_argument("--keep", type=Path, help="keep the files in this folder")
    ap.add_argument("--write-poses", type=Path, help=argparse.SUPPRESS)
    opts = ap.parse_args()
    if opts.write_poses:  # in a process of its own (see below)
        write_poses(opts.write_poses, opts.poses)
        return
    env = {**os.environ, "PYTHONPATH": str(ROOT), "OPENBLAS_NUM_THREADS": "1"}
    r = ["--robot", "robot.yaml"]
    with tempfile.TemporaryDirectory(prefix="prrucal-large-") as tmp:
        work = opts.keep or Path(tmp)
        work.mkdir(parents=True, exist_ok=True)
        from prrucal.model.robot import sample_robot_path

        shutil.copy(sample_robot_path(), work / "robot.yaml")
        # not in this process: a child's peak memory (ru_maxrss) starts at its parent's size
        run([__file__, "--poses", str(opts.poses), "--write-poses", str(work / "poses.csv")],
            env, work)
        run(["-c", MAIN, "ik", *r, "poses.csv", "-o", "setpoints.csv"], env, work)
        run(["-c", MAIN, "simulate", *r, "setpoints.csv", "--seed", "7", "--tracker-noise",
             NOISE, "-o", "tracker.csv"], env, work)
        points = (work / "tracker.csv").read_text().count("\n") - 1
        unit = run(["-c", "import numpy"], env, work)[0]
        steps = {
            "import": ["import", "tracker.csv", "--setpoints", "setpoints.csv", *r, "-o",
                       "measurements.csv"],
            "identify": ["identify", *r, "measurements.csv", "--tracker-noise", NOISE, "-o",
                         "cal.yaml"],
        }
        print(f"{opts.poses} poses, {points} tracker points; {os.cpu_count()} CPUs, load "
              f"average {' '.join(f'{x:.1f}' for x in os.getloadavg())}; "
              f"python -c 'import numpy' (N) {unit:.2f} s")
        for name, args in steps.items():
            seconds, cpu, mb = run(["-c", MAIN, *args], env, work)
            print(f"  {name:9s} {seconds:7.1f} s wall ({seconds / unit:5.0f} N), {cpu:7.1f} s CPU, "
                  f"peak {mb:6.0f} MB")


if __name__ == "__main__":
    main()
