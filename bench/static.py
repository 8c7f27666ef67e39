"""Time of ``prrucal noise`` on SA static runs (reading, grouping and the estimate).

Three fixed SMRs shot in turn, exported as SA writes a static run (``//`` lines,
Collection, Group, numbered Point, X, Y, Z); the wall time of ``read_static`` (the whole
command but start-up and printing), median of 3. The goal: 20 000 shots in under 2 s.

    python bench/static.py [--shots 20000 1000000]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from prrucal.measurement.static import read_static

SMRS = np.array([[2900.0, 1200.0, -300.0], [-1800.0, 4700.0, 600.0], [2200.0, -1900.0, 100.0]])


def write_run(path: Path, shots: int, rng: np.random.Generator) -> None:
    """An SA export of ``shots`` shots of SMRS (5 µm noise per coordinate)."""
    xyz = SMRS[np.arange(shots) % len(SMRS)] + rng.normal(0, 0.005, (shots, 3))
    lines = ["// SpatialAnalyzer 2024.1 - ASCII export", "// Cartesian, X Y Z, mm"]
    lines += [f"Static,Group1,{k},{x:.5f},{y:.5f},{z:.5f}"
              for k, (x, y, z) in enumerate(xyz, start=1)]
    path.write_text("\n".join(lines) + "\n")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--shots", type=int, nargs="+", default=[20_000])
    opts = ap.parse_args()
    rng = np.random.default_rng(1)
    with tempfile.TemporaryDirectory() as tmp:
        for shots in opts.shots:
            path = Path(tmp) / f"static-{shots}.txt"
            write_run(path, shots, rng)
            times = []
            for _ in range(3):
                started = time.perf_counter()
                rep = read_static(path, np.zeros(3))
                times.append(time.perf_counter() - started)
            print(f"{shots:8d} shots: {statistics.median(times):6.2f} s (median of 3), "
                  f"{rep.targets} fixed targets, range {rep.range * 1e3:.2f} µm")


if __name__ == "__main__":
    main()
