"""Whole-process wall time of every step of the demo campaign, beside ``import numpy``.

Each step of ``prrucal demo`` (and ``fk`` on the nominal setpoints) runs as its own process
(fresh interpreter, imports, reading, work, writing, exit) in a work folder the demo filled
once. Every round runs, in turn, ``python -c "import numpy"`` (N, the unit of the issue's
goals), ``python -c "import prrucal.cli"`` (the CLI's import alone), every step, and the whole
``prrucal demo``; the table gives the median of ``--runs`` rounds in seconds and in N, so that
machine load hits the unit and the commands alike. Byte code is compiled first (an installed
package has it), whatever ``PYTHONDONTWRITEBYTECODE`` says.

    python bench/commands.py [--runs 5] [--no-demo] [--only ik,check]
"""

from __future__ import annotations

import argparse
import compileall
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from prrucal.virtual import demo  # noqa: E402

MAIN = "import sys; from prrucal.cli import main; sys.argv[0] = 'prrucal'; main()"
GOAL_N = {"ik": 5, "fk": 5, "import": 5, "validate": 5, "compensate": 5, "identify": 9,
          "check": 9, "plan": 15, "report": 20, "demo": 30, "simulate": None}
"""The goals, in multiples of N (the start-up of ``python -c 'import numpy'``); the report
draws its figures with matplotlib: 20 N."""


def cases() -> list[tuple[str, list[str]]]:
    """(label, python arguments) of the unit, the import alone, every step and the demo."""
    rows: list[tuple[str, list[str]]] = [
        ("python -c 'import numpy' (N)", ["-c", "import numpy"]),
        ("import prrucal.cli", ["-c", "import prrucal.cli"]),
    ]
    seen: dict[str, int] = {}
    for _, args in demo.steps():
        seen[args[0]] = seen.get(args[0], 0) + 1
        rows.append((f"{args[0]} #{seen[args[0]]}", ["-c", MAIN, *args]))
    rows.append(("fk #1", ["-c", MAIN, "fk", "--robot", "robot.yaml", "setpoints.csv",
                           "-o", "fk.csv"]))
    return rows


def wall(args: list[str], env: dict[str, str], cwd: Path) -> float:
    """Seconds from start to exit of ``python ARGS``; a failure stops the bench."""
    start = time.perf_counter()
    done = subprocess.run([sys.executable, *args], env=env, cwd=cwd, stdout=subprocess.DEVNULL,
                          stderr=subprocess.PIPE, text=True)
    seconds = time.perf_counter() - start
    if done.returncode != 0:
        raise SystemExit(f"failed ({done.returncode}): python {' '.join(args)}\n{done.stderr}")
    return seconds


def load() -> str:
    """The 1-, 5- and 15-minute load averages."""
    return " ".join(f"{x:.1f}" for x in os.getloadavg())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=5, help="rounds (the median is shown)")
    ap.add_argument("--no-demo", action="store_true", help="leave out the whole demo")
    ap.add_argument("--only", default="", help="comma-separated commands (e.g. ik,check)")
    opts = ap.parse_args()
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    env.update(PYTHONPATH=str(ROOT), OPENBLAS_NUM_THREADS="1")
    compileall.compile_dir(ROOT / "prrucal", quiet=1)  # as an installed package has them
    only = set(filter(None, opts.only.split(",")))
    rows = [(label, args) for label, args in cases()
            if not only or label.split(" #")[0] in only or not label[0].isalpha()
            or label.startswith(("python", "import prrucal"))]
    with tempfile.TemporaryDirectory(prefix="prrucal-bench-") as tmp:
        work = Path(tmp)
        wall(["-c", MAIN, "demo", "--workdir", str(work / "demo")], env, work)  # the files
        if not opts.no_demo and (not only or "demo" in only):
            rows.append(("demo (whole)", ["-c", MAIN, "demo", "--workdir", str(work / "d2")]))
        times: dict[str, list[float]] = {label: [] for label, _ in rows}
        before = load()
        for _ in range(opts.runs):
            for label, args in rows:
                times[label].append(wall(args, env, work / "demo"))
        after = load()
    unit = statistics.median(times[rows[0][0]])
    print(f"whole-process wall time, median of {opts.runs} rounds; {os.cpu_count()} CPUs, "
          f"Python {sys.version.split()[0]}, load average {before} before, {after} after")
    print(f"{'command':32s} {'seconds':>8s} {'(min-max)':>13s} {'x N':>6s} {'goal':>6s}")
    for label, _ in rows:
        t = times[label]
        goal = GOAL_N.get(label.split(" ")[0]) if " #" in label or "demo" in label else None
        mark = "" if goal is None else f"<= {goal}"
        print(f"{label:32s} {statistics.median(t):8.3f} {min(t):6.2f}-{max(t):<6.2f} "
              f"{statistics.median(t) / unit:6.1f} {mark:>6s}")


if __name__ == "__main__":
    main()
