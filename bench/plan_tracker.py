"""Planning with a tracker: 30 planned poses against 30 random reachable ones (issue 21 item 7).

The sample robot with its tracker section (line of sight, acceptance cone) and the spherical
noise model (range 5 µm, angles 6 µrad). Hidden machines of the independent simulator
(make_machine: joint axes perturbed geometrically), measured with the tracker's noise, only
the targets it sees, base references measured with noise too. identify as the CLI runs it:
weighted by the noise model, robot.yaml tolerances as the prior. Held-out: what validate
measures in {A} through the base references, without the later measurement's own noise: the
3-D RMS of calibrated against true target positions in {A}, over the targets the tracker sees
at 200 random reachable poses.

    python bench/plan_tracker.py [--machines 3] [--count 30] [--random-sets 3]
"""

from __future__ import annotations

import argparse
import os


def _args() -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--machines", type=int, default=3)
    ap.add_argument("--count", type=int, default=30)
    ap.add_argument("--random-sets", type=int, default=3)
    ap.add_argument("--criterion", default="i")
    ap.add_argument("--exact-base", action="store_true",
                    help="base references without noise (the figure then has no base-frame "
                         "error, the part no pose choice can change)")
    return ap.parse_args()


def main() -> int:
    args = _args()
    for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[var] = "1"
    import numpy as np

    from prrucal.fit.identifiability import Sizes
    from prrucal.fit.identify import identify
    from prrucal.measurement.measurements import Measurements
    from prrucal.measurement.noise import TrackerNoise
    from prrucal.measurement.visibility import visible_targets
    from prrucal.measurement.weights import measurement_weights
    from prrucal.model import kinematics as kin
    from prrucal.model.robot import load_robot, sample_robot_path
    from prrucal.plan.plan import plan_poses
    from prrucal.virtual import simulate as sim

    robot = load_robot(sample_robot_path())
    noise = TrackerNoise(range=0.005, angle=6e-6)
    prior = Sizes(robot.tolerances.length, robot.tolerances.angle)
    nominal = kin.Model.nominal(robot)

    def random_visible(n, seed):
        """n random reachable poses at which the tracker sees at least one target."""
        rng = np.random.default_rng(seed)
        out = np.zeros((0, 3))
        while out.shape[0] < n:
            zab = np.column_stack([rng.uniform(*robot.z_limits, 4 * n),
                                   rng.uniform(-robot.tilt, robot.tilt, (4 * n, 2))])
            ik = kin.inverse(nominal, *zab.T)
            ok = ik.ok.copy()
            ok[ok] = visible_targets(robot, kin.pose_matrix(ik.coords[ok])).any(axis=1)
            out = np.vstack([out, zab[ok]])
        return out[:n]

    def measured(machine, zab, seed):
        d = kin.inverse(nominal, *zab.T).d
        m = sim.measure(robot, machine, d, [f"P{k:03d}" for k in range(len(d))],
                        np.random.default_rng(seed), 0.01, noise)
        keep = m.seen.any(axis=1)
        R, t = machine.tracker[:3, :3], machine.tracker[:3, 3]
        base = (dict(zip(robot.base_references, robot.base_reference_array @ R.T + t))
                if args.exact_base else m.base)
        return Measurements([p for p, k in zip(m.pose_ids, keep) if k], d[keep],
                            m.points[keep], m.seen[keep], base)

    held = random_visible(200, 999)
    d_held = kin.inverse(nominal, *held.T).d
    seen_held = visible_targets(robot, kin.pose_matrix(kin.inverse(nominal, *held.T).coords))

    def held_out(model, machine):
        T_true, _ = machine.forward(d_held)
        T = kin.forward(model, d_held).T
        tgt = robot.target_array
        p_true = np.einsum("nij,kj->nki", T_true[:, :3, :3], tgt) + T_true[:, None, :3, 3]
        p = np.einsum("nij,kj->nki", T[:, :3, :3], tgt) + T[:, None, :3, 3]
        e = np.sum((p - p_true) ** 2, axis=-1)[seen_held]
        return float(np.sqrt(np.mean(e)))

    def achieved(zab, seed0=2000):
        """Held-out per machine; the same noise seeds for every pose set, so the base
        references' noise (drawn first) is common to the sets compared."""
        out = []
        for k in range(args.machines):
            machine = sim.make_machine(robot, np.random.default_rng(1000 + k))
            meas = measured(machine, zab, seed0 + k)
            res = identify(robot, meas, weights=measurement_weights(meas, noise), prior=prior)
            out.append(held_out(res.model, machine))
        return np.array(out)

    df, rep = plan_poses(robot, args.count, criterion=args.criterion, noise=noise)
    zab = np.column_stack([df.z, np.radians(df.alpha), np.radians(df.beta)])
    planned = achieved(zab)
    print(f"planned ({args.criterion}): predicted {rep.predicted_rms * 1e3:.2f} µm "
          f"(through the calibration's registration "
          f"{(rep.predicted_tracker_rms or float('nan')) * 1e3:.2f}) "
          f"(random sets' median {rep.random_rms_median * 1e3:.2f}); held-out per machine "
          + ", ".join(f"{e * 1e3:.2f}" for e in planned) + f" µm, mean {planned.mean() * 1e3:.2f}")
    means = []
    for j in range(args.random_sets):
        e = achieved(random_visible(args.count, 4242 + j))
        means.append(e.mean())
        print(f"random set {j}: held-out " + ", ".join(f"{v * 1e3:.2f}" for v in e)
              + f" µm, mean {e.mean() * 1e3:.2f}", flush=True)
    print(f"planned/random (means over machines, random averaged over sets): "
          f"{planned.mean() / np.mean(means):.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
