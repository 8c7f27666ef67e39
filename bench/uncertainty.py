"""Is the propagated uncertainty honest? z-scores of ``fk --uncertainty`` on virtual machines.

For each machine (independent POE simulator, sample robot with its tracker and visibility):
``plan`` → ``ik`` → ``simulate --tracker-noise`` → ``import`` → ``identify --tracker-noise``
on the calibration poses, then on the held-out poses ``fk --calibration --uncertainty``
against the machine's true poses, and ``validate``'s achieved / predicted ratio. Printed per
machine and pooled:

- z RMS: RMS over held-out poses and the six coordinates of (fk − true) / s. Its expected
  value is 1, but one calibration's errors lie mostly along a few directions, so a single
  machine scatters widely around it; pooled over machines it should be near 1.
- whitened z²: the errors projected on the 48 leading eigenvectors of the pose covariance
  J·C·Jᵀ of all held-out poses, each divided by √λ; mean z² is χ²(48)/48 per machine
  (1 ± 0.2) when C is right.

    python bench/uncertainty.py [--machines 8] [--poses 40] [--held-out 30]
                                [--noise range=0.005,angle=6]

Needs the weighted identification (``identify --tracker-noise``, the covariance in the
calibration YAML). About 1 minute for 8 machines on the project's 2-core machine.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import tempfile
from pathlib import Path


def _args() -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--machines", type=int, default=8)
    ap.add_argument("--poses", type=int, default=40, help="calibration poses (plan --count)")
    ap.add_argument("--held-out", type=int, default=30, help="validation poses")
    ap.add_argument("--noise", default="range=0.005,angle=6", help="--tracker-noise")
    return ap.parse_args()


def main() -> int:
    args = _args()
    for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[var] = "1"
    import numpy as np
    import pandas as pd
    from typer.testing import CliRunner

    from prrucal.cli import app
    from prrucal.fit import uncertainty as unc
    from prrucal.fit.calibration import load_calibration
    from prrucal.model import kinematics as kin
    from prrucal.model.robot import load_robot, sample_robot_path
    from prrucal.plan.poses import POSE_SIGMAS
    from prrucal.virtual.truth import load_machine

    runner = CliRunner()
    folder = Path(tempfile.mkdtemp(prefix="prrucal-unc-"))
    shutil.copy(sample_robot_path(), folder / "robot.yaml")
    robot = load_robot(folder / "robot.yaml")
    rob = ["--robot", str(folder / "robot.yaml")]

    def run(*words: object) -> str:
        res = runner.invoke(app, [str(w) for w in words])
        if res.exit_code:
            raise SystemExit(f"prrucal {words[0]} failed: {res.stderr or res.output}")
        return res.stdout

    print(f"{args.machines} machines, {args.poses} calibration + {args.held_out} held-out "
          f"planned poses, tracker noise {args.noise}")
    print(f"{'machine':>8}{'z RMS':>8}{'whitened z²':>13}{'validate ratio':>16}")
    pooled, whitened, ratios = [], [], []
    for seed in range(1, args.machines + 1):
        f = {k: folder / f"{k}{seed}.{ext}" for k, ext in
             (("poses", "csv"), ("sp", "csv"), ("tracker", "csv"), ("truth", "yaml"),
              ("meas", "csv"), ("cal", "yaml"), ("val", "csv"), ("fk", "csv"))}
        run("plan", *rob, "--count", args.poses, "--validation", args.held_out, "--seed", seed,
            "-o", f["poses"])
        run("ik", *rob, f["poses"], "-o", f["sp"])
        run("simulate", *rob, f["sp"], "--seed", seed, "--tracker-noise", args.noise,
            "--truth", f["truth"], "-o", f["tracker"])
        run("import", f["tracker"], "--setpoints", f["sp"], *rob, "-o", f["meas"])
        run("identify", *rob, f["meas"], "--set", "calibration", "--tracker-noise", args.noise,
            "-o", f["cal"])
        sp = pd.read_csv(f["sp"], dtype={"pose_id": str, "set": str})
        sp[sp["set"] == "validation"][["pose_id", "d1", "d2", "d3"]].to_csv(f["val"],
                                                                            index=False)
        run("fk", *rob, "-c", f["cal"], "--uncertainty", f["val"], "-o", f["fk"])
        report = json.loads(run("validate", *rob, "-c", f["cal"], f["meas"], "--set",
                                "validation", "--json"))
        fk = pd.read_csv(f["fk"])
        d = pd.read_csv(f["val"])[["d1", "d2", "d3"]].to_numpy(float)
        true = kin.pose_coords(load_machine(f["truth"], robot).forward(d)[0])
        est = fk[["x", "y", "z", "alpha", "beta", "gamma"]].to_numpy(float)
        s = fk[list(POSE_SIGMAS)].to_numpy(float)
        est[:, 3:], s[:, 3:] = np.radians(est[:, 3:]), np.radians(s[:, 3:])
        err = est - true
        z = err / s
        cal = load_calibration(f["cal"], robot)
        J = unc.pose_jacobian(cal.model, kin.forward(cal.model, d), cal.covariance_names)
        J = J.reshape(-1, J.shape[-1])
        lam, U = np.linalg.eigh(J @ cal.covariance @ J.T)
        zw = err.ravel() @ U[:, -48:] / np.sqrt(lam[-48:])
        pooled.append(z)
        whitened.append(np.mean(zw**2))
        ratios.append(report["ratio"])
        print(f"{seed:>8}{np.sqrt(np.mean(z**2)):8.2f}{whitened[-1]:13.2f}{ratios[-1]:16.2f}")
    z = np.concatenate(pooled)
    print(f"{'pooled':>8}{np.sqrt(np.mean(z**2)):8.2f}{np.mean(whitened):13.2f}"
          f"{np.mean(ratios):16.2f}")
    print("pooled z RMS per coordinate (x y z α β γ):",
          " ".join(f"{v:.2f}" for v in np.sqrt(np.mean(z**2, axis=0))))
    shutil.rmtree(folder)
    return 0


if __name__ == "__main__":
    sys.exit(main())
