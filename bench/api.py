"""The Python API's example against the same campaign run as CLI commands (wall time).

The example is the first Python block of docs/api.md (plan 40 + 20 poses, a virtual
machine, identify, validate); the CLI runs the same steps on the same sizes (plan, ik,
simulate, import, identify, validate), each a whole process as a user types it. Runs
alternate so that machine load hits both alike; the medians and their ratio are printed
(the goal: API ≤ 1.2 × CLI).

    python bench/api.py [--runs 3]
"""

from __future__ import annotations

import argparse
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
MAIN = "import sys; from prrucal.cli import main; sys.argv[0] = 'prrucal'; main()"
STEPS = [
    "plan --robot {robot} --count 40 --validation 20 --seed 1 -o poses.csv",
    "ik --robot {robot} poses.csv -o setpoints.csv",
    "simulate --robot {robot} setpoints.csv --seed 3 --noise 0.01 -o tracker.csv",
    "import tracker.csv --setpoints setpoints.csv --robot {robot} -o measurements.csv",
    "identify --robot {robot} measurements.csv --set calibration -o cal.yaml",
    "validate --robot {robot} --calibration cal.yaml measurements.csv --set validation",
]


def example() -> str:
    """The first ```python block of docs/api.md."""
    text = (ROOT / "docs" / "api.md").read_text(encoding="utf-8")
    return re.search(r"```python\n(.*?)```", text, re.DOTALL).group(1)


def timed(commands: list[list[str]], cwd: Path, env: dict[str, str]) -> float:
    start = time.perf_counter()
    for args in commands:
        subprocess.run(args, cwd=cwd, env=env, check=True, capture_output=True)
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=3)
    runs = parser.parse_args().runs
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    robot = ROOT / "prrucal" / "sample_data" / "robot.yaml"
    cli = [[sys.executable, "-c", MAIN, *step.format(robot=robot).split()] for step in STEPS]
    api = [[sys.executable, "-c", example()]]
    times: dict[str, list[float]] = {"api": [], "cli": []}
    for _ in range(runs):
        for name, commands in (("api", api), ("cli", cli)):
            with tempfile.TemporaryDirectory() as folder:
                times[name].append(timed(commands, Path(folder), env))
    a, c = (statistics.median(times[k]) for k in ("api", "cli"))
    print(f"API example {a:.2f} s, CLI steps {c:.2f} s (median of {runs}); ratio {a / c:.2f}")


if __name__ == "__main__":
    main()
