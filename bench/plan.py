"""Planned poses on virtual machines: predicted against achieved held-out accuracy, I- against
D-optimal against random poses, and the planner's wall time.

Two robots with a tracker and nest normals (the sample robot, and a second geometry with the
tracker elsewhere), machines of the independent simulator (default errors), measured with
σ = 0.01 mm per coordinate and only the targets the virtual tracker sees; exact base
references (so the figure is the calibration's own, not the base registration's). Held-out:
3-D RMS of calibrated against true target positions in {A} at 300 random reachable poses.

    python bench/plan.py [--machines 10] [--accuracy 0.008]

The last rows: the sample robot with the spherical tracker model (range 5 µm, angles 6 µrad:
14 µm across the beam at 2.3 m), measured with it and identified weighted by it.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import time


def _args() -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--machines", type=int, default=10)
    ap.add_argument("--count", type=int, default=30)
    ap.add_argument("--accuracy", type=float, default=0.008)
    return ap.parse_args()


def main() -> int:
    args = _args()
    for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[var] = "1"
    import numpy as np

    from prrucal.errors import PrrucalError
    from prrucal.fit import identify as ident
    from prrucal.fit.identifiability import reference_poses
    from prrucal.measurement.measurements import Measurements
    from prrucal.measurement.noise import TrackerNoise
    from prrucal.measurement.weights import measurement_weights
    from prrucal.model import kinematics as kin
    from prrucal.model.robot import Tracker, load_robot, sample_robot_path
    from prrucal.plan.plan import plan_poses
    from prrucal.virtual import simulate as sim

    spherical = TrackerNoise(range=0.005, angle=6e-6)

    def robots():
        sample = load_robot(sample_robot_path())
        c, s = math.cos(math.radians(120.0)), math.sin(math.radians(120.0))
        normals = {"T1": [0.8, -0.25, 0.55], "T2": [0.85, -0.35, -0.25], "T3": [0.82, -0.55, 0.1]}
        other = dataclasses.replace(
            sample, name="second", base_radius=190.0, platform_radius=145.0, link1=230.0,
            link2=45.0, reference_height=380.0, actuator_limits=(10.0, 260.0),
            z_limits=(340.0, 420.0),
            targets={"T1": np.array([60.0, 0.0, 25.0]),
                     "T2": np.array([60.0 * c, 60.0 * s, 25.0]),
                     "T3": np.array([60.0 * c, -60.0 * s, 25.0])},
            base_references={"BR1": np.array([285.0, 0.0, 0.0]),
                             "BR2": np.array([285.0 * c, 285.0 * s, 0.0]),
                             "BR3": np.array([285.0 * c, -285.0 * s, 0.0])},
            target_normals={k: np.array(v) / np.linalg.norm(v) for k, v in normals.items()},
            tracker=Tracker(np.array([2400.0, -1000.0, 800.0]), math.radians(30.0)),
            sha256="bench-second")
        return sample, other

    def measured(robot, machine, zab, seed, noise):
        d = kin.inverse(kin.Model.nominal(robot), *zab.T).d
        m = sim.measure(robot, machine, d, [f"P{k:03d}" for k in range(len(d))],
                        np.random.default_rng(seed), 0.01,
                        noise if isinstance(noise, TrackerNoise) else None)
        R, t = machine.tracker[:3, :3], machine.tracker[:3, 3]
        keep = m.seen.any(axis=1)
        return Measurements([p for p, k in zip(m.pose_ids, keep) if k], d[keep],
                            m.points[keep], m.seen[keep],
                            dict(zip(robot.base_references,
                                     robot.base_reference_array @ R.T + t)))

    def held_out(robot, model, machine, d):
        T_true, _ = machine.forward(d)
        p_true = np.einsum("nij,kj->nki", T_true[:, :3, :3], robot.target_array) \
            + T_true[:, None, :3, 3]
        T = kin.forward(model, d).T
        p = np.einsum("nij,kj->nki", T[:, :3, :3], robot.target_array) + T[:, None, :3, 3]
        return float(np.sqrt(np.mean(np.sum((p - p_true) ** 2, axis=-1))))

    def calibrated(robot, machine, zab, seed, noise):
        meas = measured(robot, machine, zab, seed, noise)
        spherical_noise = noise if isinstance(noise, TrackerNoise) else None
        return ident.identify(robot, meas, weights=measurement_weights(meas, spherical_noise))

    print(f"{args.machines} machines per robot, only visible targets measured")
    print(f"{'robot':7s} {'set':14s} {'noise':9s} {'N':>3s} {'plan s':>6s} {'predicted':>9s} "
          f"{'achieved':>8s} {'max':>6s} {'ratio':>5s} {'>1.3x':>5s}   (µm; achieved: RMS over "
          f"the machines; >1.3x: machines above 1.3 × predicted)")
    sample, other = robots()
    cases = [(robot, noise, label, crit, count, acc)
             for robot in (sample, other) for noise in (0.01,)
             for label, crit, count, acc in (("I-optimal", "i", args.count, None),
                                             ("D-optimal", "d", args.count, None),
                                             ("I --accuracy", "i", None, args.accuracy),
                                             ("D --accuracy", "d", None, args.accuracy),
                                             ("random", None, args.count, None))]
    cases += [(sample, spherical, "I-optimal", "i", args.count, None),
              (sample, spherical, "I --accuracy", "i", None, args.accuracy)]
    for robot, noise, label, crit, count, acc in cases:
        held = kin.inverse(kin.Model.nominal(robot), *reference_poses(robot, 300, 999).T).d
        t0 = time.perf_counter()
        name = "tracker" if isinstance(noise, TrackerNoise) else f"σ {noise:g}"
        if crit is None:
            zab, predicted = reference_poses(robot, count, 4242), float("nan")
        else:
            try:
                df, rep = plan_poses(robot, count, criterion=crit, noise=noise, accuracy=acc)
            except PrrucalError as e:  # e.g. an accuracy below the base references' floor
                print(f"{robot.name:7s} {label:14s} {name:9s} refused: {e}", flush=True)
                continue
            zab = np.column_stack([df.z, np.radians(df.alpha), np.radians(df.beta)])
            predicted = rep.predicted_rms
        seconds = time.perf_counter() - t0
        machines = [sim.make_machine(robot, np.random.default_rng(1000 + k))
                    for k in range(args.machines)]
        e = np.array([held_out(robot, calibrated(robot, machine, zab, 2000 + k, noise).model,
                               machine, held) for k, machine in enumerate(machines)])
        rms = float(np.sqrt(np.mean(e**2)))
        print(f"{robot.name:7s} {label:14s} {name:9s} {len(zab):3d} {seconds:6.1f} "
              f"{predicted * 1e3:9.2f} {rms * 1e3:8.2f} {e.max() * 1e3:6.2f} "
              f"{rms / predicted:5.2f} {int(np.sum(e > 1.3 * predicted)):5d}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
