"""Held-out accuracy of ``identify`` against an exact-parameterisation floor (issues 14, 10).

Machines from the independent POE simulator (seeds ``--machines``, none used by the tests),
sample robot (3 targets), 60 random calibration poses and 50 held-out ones. The held-out
figure is the RMS distance of the calibrated model's targets from the machine's true targets,
in {A}, over the held-out poses. The *floor* (see :func:`floor_fit`) knows more than any
estimator can: the exact registration, the true noise model, and the structural set.

- isotropic σ = 0.01 mm per coordinate, exact base references: identify (defaults) vs floor;
  also the share of parameters *identified*, and that each has its standard error within the
  tolerance, and ``converged``;
- spherical tracker noise range 5 µm / angle 6 µrad on targets and base references: weighted
  (``--tracker-noise``) vs unweighted identify, and the weighted floor;
- the same plus 0.02 mm noise on each actuator reading: weighted least squares vs the
  errors-in-variables fit (``--actuator-noise 0.02``).

    OPENBLAS_NUM_THREADS=1 python bench/accuracy.py [--machines 300 301 302 303]
"""

from __future__ import annotations

import argparse
import dataclasses
import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np

import prrucal.fit.identify as ident
from prrucal.fit.identifiability import reference_poses
from prrucal.measurement.measurements import Measurements
from prrucal.measurement.noise import TrackerNoise, point_covariance
from prrucal.measurement.weights import measurement_weights
from prrucal.model import error_model as em
from prrucal.model import kinematics as kin
from prrucal.model.robot import load_robot
from prrucal.virtual.simulate import make_machine

SAMPLE = os.path.join(os.path.dirname(__file__), "..", "sample_data", "robot.yaml")


def measure(robot, machine, d, rng, sigma=0.0, noise=None) -> Measurements:
    """Tracker points of the machine's targets and base references, with isotropic noise
    ``sigma`` (base references exact) or spherical ``noise`` (on every point)."""
    T, ok = machine.forward(d)
    assert ok.all()
    R, t = machine.tracker[:3, :3], machine.tracker[:3, 3]
    pts = em.target_positions(T, robot.target_array) @ R.T + t
    base = robot.base_reference_array @ R.T + t
    if noise is not None:
        flat = np.vstack([pts.reshape(-1, 3), base])
        L = np.linalg.cholesky(point_covariance(flat, np.zeros(3), noise))
        flat = flat + np.einsum("nij,nj->ni", L, rng.normal(size=flat.shape))
        pts, base = flat[:-len(base)].reshape(pts.shape), flat[-len(base):]
    else:
        pts = pts + rng.normal(0.0, sigma, pts.shape)
    return Measurements([f"P{k:03d}" for k in range(len(d))], d, pts,
                        np.ones(pts.shape[:2], bool), dict(zip(robot.base_references, base)))


def held_out_base(res, machine, d) -> float:
    """RMS (mm) of the calibrated targets against the true ones in {A} (base-frame error
    included)."""
    T, _ = machine.forward(d)
    tgt = res.model.robot.target_array
    p_model = em.target_positions(kin.forward(res.model, d).T, tgt)
    return float(np.sqrt(np.mean(np.sum((p_model - em.target_positions(T, tgt)) ** 2, -1))))


def held_out(res, machine, d) -> float:
    """RMS (mm) of the calibrated prediction, mapped to the tracker by the calibration's
    registration, against the true target positions in the tracker: what a held-out check in
    the same set-up sees without its own noise (a base-frame error cancels)."""
    T, _ = machine.forward(d)
    tgt = res.model.robot.target_array
    p_true = em.target_positions(T, tgt) @ machine.tracker[:3, :3].T + machine.tracker[:3, 3]
    p_model = res.registration.to_tracker(em.target_positions(kin.forward(res.model, d).T, tgt))
    return float(np.sqrt(np.mean(np.sum((p_model - p_true) ** 2, axis=-1))))


def floor_fit(robot, meas, noise):
    """The floor: least squares on the structural set (which reproduces these machines to
    ~5e-5 mm), no outlier test, no status logic, weighted by the true covariance when
    ``noise`` (same data, same base references)."""
    weights = None if noise is None else measurement_weights(meas, noise)
    return ident.identify(robot, meas, "complete", "ls", outliers=False, weights=weights)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--machines", type=int, nargs="+", default=[300, 301, 302, 303])
    args = ap.parse_args()
    robot = load_robot(SAMPLE)
    zab = reference_poses(robot, 110, 777)
    d = kin.inverse(kin.Model.nominal(robot), *zab.T).d
    cal, val = d[:60], d[60:]
    noise = TrackerNoise(0.005, 6e-6)
    print("machine  | σ=0.01: ours  floor  ratio ident  SE-ok conv | spherical: unweighted "
          "weighted floor_w  gain%  ratio_w  χ²/dof  in{A}: unw wtd")
    gains, ratios, ratios_w, base_u, base_w = [], [], [], [], []
    for seed in args.machines:
        machine = make_machine(robot, np.random.default_rng(seed))
        meas = measure(robot, machine, cal, np.random.default_rng(seed + 1000), 0.01)
        res = ident.identify(robot, meas)
        ours, floor = held_out(res, machine, val), held_out(
            floor_fit(robot, meas, None), machine, val)
        tol = {n: (res.tolerance.angle if res.model.catalogue[[p.name for p in
               res.model.catalogue].index(n)].is_angle else res.tolerance.length)
               for n in res.identified}
        se_ok = all(res.std_errors[n] <= tol[n] for n in res.identified)
        meas_s = measure(robot, machine, cal, np.random.default_rng(seed + 2000), noise=noise)
        W = measurement_weights(meas_s, noise)
        ures = ident.identify(robot, meas_s)
        unw = held_out(ures, machine, val)
        base_u.append(held_out_base(ures, machine, val))
        wres = ident.identify(robot, meas_s, weights=W)
        wtd = held_out(wres, machine, val)
        base_w.append(held_out_base(wres, machine, val))
        flw = held_out(floor_fit(robot, meas_s, noise), machine, val)
        gains.append(1 - wtd / unw)
        ratios.append(ours / floor)
        ratios_w.append(wtd / flw)
        print(f"{seed:8d} | {ours * 1e3:10.2f} {floor * 1e3:6.2f} {ours / floor:6.2f} "
              f"{len(res.identified):3d}/{len(res.estimated)} {se_ok!s:5} {res.converged!s:5}"
              f"| {unw * 1e3:10.2f} {wtd * 1e3:8.2f} {flw * 1e3:7.2f} {100 * gains[-1]:6.1f} "
              f"{wtd / flw:7.2f} {wres.chi2_dof:7.3f} {base_u[-1] * 1e3:7.2f} "
              f"{base_w[-1] * 1e3:5.2f}")
    print(f"(µm) mean ratio ours/floor {np.mean(ratios):.2f} (max {np.max(ratios):.2f}); "
          f"weighted vs unweighted: mean gain {100 * np.mean(gains):.1f} %; "
          f"weighted/floor mean {np.mean(ratios_w):.2f} (max {np.max(ratios_w):.2f}); "
          f"in {{A}} mean unweighted {np.mean(base_u) * 1e3:.1f}, weighted "
          f"{np.mean(base_w) * 1e3:.1f}")
    eiv_block(robot, machines=args.machines, cal=cal, val=val, noise=noise)


def eiv_block(robot, machines, cal, val, noise, sigma_d: float = 0.02) -> None:
    """Setpoints read with σ_d per actuator (the machine goes to d + δd, the file says d),
    spherical tracker noise: weighted least squares vs errors in variables."""
    print(f"actuator noise {sigma_d} mm | LS: held-out χ²/dof | EIV: held-out χ²/dof")
    ls_all, eiv_all = [], []
    for seed in machines:
        machine = make_machine(robot, np.random.default_rng(seed))
        rng = np.random.default_rng(seed + 3000)
        meas = measure(robot, machine, cal + rng.normal(0.0, sigma_d, cal.shape), rng,
                       noise=noise)
        meas = dataclasses.replace(meas, d=cal)
        W = measurement_weights(meas, noise)
        ls = ident.identify(robot, meas, weights=W)
        eiv = ident.identify(robot, meas, weights=W, actuator_noise=sigma_d)
        ls_all.append(held_out(ls, machine, val))
        eiv_all.append(held_out(eiv, machine, val))
        print(f"{seed:8d} | {ls_all[-1] * 1e3:8.2f} {ls.chi2_dof:7.3f} | "
              f"{eiv_all[-1] * 1e3:8.2f} {eiv.chi2_dof:7.3f}")
    print(f"(µm) mean LS {np.mean(ls_all) * 1e3:.2f}, EIV {np.mean(eiv_all) * 1e3:.2f} "
          f"({100 * (1 - np.mean(eiv_all) / np.mean(ls_all)):.1f} % lower)")


if __name__ == "__main__":
    main()
