"""Trilinear interpolation error of the compensation table versus the grid steps.

Runs ``prrucal demo`` in a temporary folder, then on its complete-model calibration prints, for
grids over the sample robot's workspace (z 360…440 mm, α and β ±15°), the node count and the
``interpolation`` figures of ``compensate`` (µm), the grid ``--max-interpolation-error 0.001``
reaches and the time it takes, and the time of ``prrucal report`` on the demo's data.

    python bench/interpolation.py
"""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

STEPS = [(40, 15), (40, 10), (40, 7.5), (40, 5), (40, 2.5), (80, 5), (10, 5)]
"""(z step mm, α and β step deg) of the grids measured."""


def _grid(z: float, angle: float) -> str:
    return f"z=360:440:{z:g},alpha=-15:15:{angle:g},beta=-15:15:{angle:g}"


def main() -> None:
    from typer.main import get_command

    from prrucal.cli import app
    from prrucal.deliver import compensate as co
    from prrucal.fit.calibration import load_calibration
    from prrucal.model.robot import load_robot

    cli = get_command(app)
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        cli.main(["demo", "--workdir", str(work)], standalone_mode=False)
        robot = load_robot(work / "robot.yaml")
        cal = load_calibration(work / "cal-complete.yaml", robot)
        print("| z step (mm) | α, β step (deg) | nodes | max (µm) | RMS (µm) | along z | along α "
              "| along β (µm) |\n|---|---|---|---|---|---|---|---|")
        for z, angle in STEPS:
            grid, sol, c = co.refine(robot, cal, co.parse_grid(_grid(z, angle)))
            a = c["along"]
            print(f"| {z:g} | {angle:g} | {len(sol.zab)} | {c['max'] * 1e3:.2g} | "
                  f"{c['rms'] * 1e3:.2g} | {a['z'] * 1e3:.2g} | {a['alpha'] * 1e3:.2g} | "
                  f"{a['beta'] * 1e3:.2g} |")
        start = time.perf_counter()
        grid, sol, c = co.refine(robot, cal, co.parse_grid(_grid(40, 15)), 0.001)
        took = time.perf_counter() - start
        steps = ", ".join(f"{k} {v['step']:g}" for k, v in co.grid_header(grid).items())
        print(f"\n--max-interpolation-error 0.001 from {_grid(40, 15)}: steps {steps}, "
              f"{len(sol.zab)} nodes, max {c['max'] * 1e3:.2f} µm, {took:.2f} s")
        start = time.perf_counter()
        cli.main(["report", "--robot", str(work / "robot.yaml"), "--calibration",
                  str(work / "cal-complete.yaml"), str(work / "measurements.csv"),
                  "--compensation", str(work / "compensation.yaml"), "-o",
                  str(work / "r.html")], standalone_mode=False)
        print(f"prrucal report on the demo's data (in-process): "
              f"{time.perf_counter() - start:.1f} s")


if __name__ == "__main__":
    main()
