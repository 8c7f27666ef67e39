"""Start-up time of the CLI, before and after the lazy imports.

Whole-process wall time (fresh interpreter, imports, parsing, work, exit) of
``prrucal --help`` and of ``prrucal ik`` on one pose, median of ``--runs`` runs, for this
tree and for an older commit (default 1012d4d, the last one with eager imports), which is
extracted with ``git archive`` into a temporary folder and put first on PYTHONPATH. Runs
alternate between the two trees so that a change of machine load hits both alike.

    python bench/startup.py [--runs 9] [--before 1012d4d]
"""

from __future__ import annotations

import argparse
import io
import os
import statistics
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
MAIN = "import sys; from prrucal.cli import main; sys.argv[0] = 'prrucal'; main()"
WHERE = "import prrucal; print(prrucal.__file__)"


def extract(rev: str, folder: Path) -> Path:
    """The package of commit ``rev`` in ``folder``/prrucal."""
    tar = subprocess.run(["git", "-C", str(ROOT), "archive", rev, "prrucal"], check=True,
                         capture_output=True).stdout
    with tarfile.open(fileobj=io.BytesIO(tar)) as t:
        t.extractall(folder, filter="data")
    return folder


def wall(args: list[str], env: dict[str, str], cwd: Path) -> float:
    """Seconds from start to exit of ``prrucal ARGS``."""
    start = time.perf_counter()
    subprocess.run([sys.executable, "-c", MAIN, *args], env=env, cwd=cwd, check=True,
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - start


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=9)
    ap.add_argument("--before", default="1012d4d")
    opts = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="prrucal-startup-") as tmp:
        work = Path(tmp)
        trees = {f"before ({opts.before})": extract(opts.before, work / "before"),
                 "after (this tree)": ROOT}
        (work / "pose.csv").write_text("pose_id,z,alpha,beta\nP1,380,5,-5\n")
        envs = {}
        for label, tree in trees.items():
            env = {**os.environ, "PYTHONPATH": str(tree), "OPENBLAS_NUM_THREADS": "1"}
            found = subprocess.run([sys.executable, "-c", WHERE], env=env, cwd=work, text=True,
                                   capture_output=True, check=True).stdout.strip()
            assert Path(found).is_relative_to(tree), f"{label}: imported {found}"
            envs[label] = env
        cases = {
            "prrucal --help": lambda tree: ["--help"],
            "prrucal ik (one pose)": lambda tree: [
                "ik", "--robot", str(tree / "prrucal" / "sample_data" / "robot.yaml"),
                "pose.csv", "-o", "setpoints.csv"],
        }
        times: dict[tuple[str, str], list[float]] = {}
        for _ in range(opts.runs):
            for case, args in cases.items():
                for label, tree in trees.items():
                    times.setdefault((case, label), []).append(
                        wall(args(tree), envs[label], work))
    print(f"whole-process wall time, median of {opts.runs} runs (min–max), "
          f"{os.cpu_count()} CPUs, Python {sys.version.split()[0]}")
    for case in cases:
        for label in trees:
            t = times[(case, label)]
            print(f"  {case:24s} {label:20s} {statistics.median(t):6.3f} s "
                  f"({min(t):.3f}–{max(t):.3f})")


if __name__ == "__main__":
    main()
