"""The Python API against the CLI (wall time of whole processes, as a user runs them).

Two races, each run alternating so that machine load hits both alike; medians and ratios are
printed (the goal: API ≤ 1.2 × CLI):

- identify: a script that reads the measurement file, identifies and writes the calibration
  through the API, against ``prrucal identify … -o`` on the same file (the same work: the
  script writes what the command writes);
- the campaign: the first example of docs/api.md (the README's campaign in Python) against
  the README's commands (check, plan, ik, simulate, import, identify, validate, ik,
  compensate, report).

    python bench/api.py [--runs 3]
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
MAIN = "import sys; from prrucal.cli import main; sys.argv[0] = 'prrucal'; main()"
IDENTIFY = """
import prrucal
robot = prrucal.load_robot("robot.yaml")
measured = prrucal.read_measurements("measurements.csv", robot, set_name="calibration")
result = prrucal.identify_errors(robot, measured, prior=prrucal.default_prior(robot),
                                 weights=prrucal.measurement_weights(robot, measured))
prrucal.save_calibration(result, robot, "cal-api.yaml", "measurements.csv", "calibration")
"""


def example() -> str:
    """The first ```python block of docs/api.md."""
    text = (ROOT / "docs" / "api.md").read_text(encoding="utf-8")
    return re.search(r"```python\n(.*?)```", text, re.DOTALL).group(1)


def readme_commands() -> list[str]:
    """The lines of the README's ten-minute campaign (continuations joined)."""
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    block = text[text.index("```bash", text.index("## Ten minutes")) + 7:]
    block = block[:block.index("```")].replace("\\\n", " ")
    return [line for line in block.splitlines() if line and not line.startswith("#")]


def shell(line: str) -> list[str]:
    """A README line as a process: ``prrucal`` is this tree's CLI, ``python`` this
    interpreter."""
    import shlex

    args = shlex.split(line)
    if args[0] == "prrucal":
        return [sys.executable, "-c", MAIN, *args[1:]]
    return [sys.executable, *args[1:]]


def timed(commands: list[list[str]], cwd: Path, env: dict[str, str]) -> float:
    start = time.perf_counter()
    for args in commands:
        subprocess.run(args, cwd=cwd, env=env, check=True, capture_output=True)
    return time.perf_counter() - start


def race(name: str, sides: dict[str, list[list[str]]], prepare: Callable[[Path], None],
         runs: int, env: dict[str, str]) -> None:
    """Median wall time of each side over ``runs`` alternating runs, each in a fresh folder
    made by ``prepare``."""
    times: dict[str, list[float]] = {k: [] for k in sides}
    for _ in range(runs):
        for side, commands in sides.items():
            with tempfile.TemporaryDirectory() as folder:
                prepare(Path(folder))
                times[side].append(timed(commands, Path(folder), env))
    (a, api), (c, cli) = ((k, statistics.median(v)) for k, v in times.items())
    print(f"{name}: {a} {api:.2f} s, {c} {cli:.2f} s (median of {runs}); ratio "
          f"{api / cli:.2f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=3)
    runs = parser.parse_args().runs
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    with tempfile.TemporaryDirectory() as made:
        subprocess.run([sys.executable, "-c", example()], cwd=made, env=env, check=True,
                       capture_output=True)

        def inputs(folder: Path) -> None:
            for name in ("robot.yaml", "measurements.csv"):
                shutil.copy(Path(made) / name, folder / name)

        race("identify", {
            "API script": [[sys.executable, "-c", IDENTIFY]],
            "prrucal identify": [[sys.executable, "-c", MAIN, "identify", "--robot",
                                  "robot.yaml", "measurements.csv", "--set", "calibration",
                                  "-o", "cal.yaml"]],
        }, inputs, runs, env)
    race("campaign", {
        "API example": [[sys.executable, "-c", example()]],
        "README commands": [shell(line) for line in readme_commands()],
    }, lambda folder: None, runs, env)


if __name__ == "__main__":
    main()
