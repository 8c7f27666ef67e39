"""plan knows the base references' precision (robot.yaml base_reference_sigma, --base-noise):
against hidden machines (independent simulator) with the sample's tracker section, targets
at 0.01 mm and base references at 0.002 mm."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from helpers_cli import SAMPLE, error_line, ok, run, run_main
from helpers_sim import machine_measurements
from test_stated_accuracy import achieved_rms

from prrucal.fit.identifiability import default_prior, reference_poses
from prrucal.fit.identify import identify
from prrucal.measurement.measurements import Measurements
from prrucal.model import kinematics as kin
from prrucal.model.robot import Robot, load_robot, sample_robot_path
from prrucal.plan.plan import plan_poses
from prrucal.virtual import simulate as sim

TARGET_NOISE, BASE_NOISE = 0.01, 0.002
MACHINES = 6


@pytest.fixture(scope="module")
def robot() -> Robot:
    return dataclasses.replace(load_robot(sample_robot_path()), base_reference_sigma=BASE_NOISE)


def _measured(robot: Robot, machine: sim.VirtualMachine, d: np.ndarray,
              rng: np.random.Generator) -> Measurements:
    meas = machine_measurements(robot, machine, d, rng, TARGET_NOISE)
    return dataclasses.replace(meas, base={n: p + rng.normal(0.0, BASE_NOISE, 3)
                                           for n, p in meas.base.items()})


def _achieved(robot: Robot, zab: np.ndarray) -> list[float]:
    """Workspace RMS target error in {A} (mm) of the default fit (prior) on MACHINES hidden
    machines measured at the poses ``zab`` (mm, rad)."""
    d = kin.inverse(kin.Model.nominal(robot), *zab.T).d
    work = reference_poses(robot, 200, 99)
    out = []
    for seed in range(MACHINES):
        machine = sim.make_machine(robot, np.random.default_rng(seed))
        res = identify(robot, _measured(robot, machine, d, np.random.default_rng(70 + seed)),
                       prior=default_prior(robot))
        out.append(achieved_rms(res.model, machine, work))
    return out


def _zab(plan) -> np.ndarray:
    zab = plan[["z", "alpha", "beta"]].to_numpy(float)
    return np.column_stack([zab[:, 0], np.radians(zab[:, 1:])])


def test_planned_poses_no_worse_than_random(robot):
    """30 planned poses against 30 random reachable ones (the tracker sees what it sees):
    the planned set's mean achieved error is no larger."""
    planned = np.mean(_achieved(robot, _zab(plan_poses(robot, 30, pool=400)[0])))
    random = np.mean(_achieved(robot, reference_poses(robot, 30, 5)))
    assert planned <= random, (planned, random)


def test_accuracy_request_is_reached(robot):
    """plan --accuracy 0.008 with the base references' noise known: the RMS over the
    machines of the achieved error is at most 1.3 × the request (and the prediction is the
    plan's: within 0.8–1.25 of it)."""
    table, report = plan_poses(robot, None, accuracy=0.008, pool=400)
    assert report.predicted_rms <= 0.008
    achieved = float(np.sqrt(np.mean(np.square(_achieved(robot, _zab(table))))))
    assert achieved <= 1.3 * 0.008, (achieved, report.count)
    assert 0.8 <= report.predicted_rms / achieved <= 1.25, (report.predicted_rms, achieved)


def test_base_noise_option(tmp_path):
    """--base-noise is used (said in the report) and checked."""
    res = run("plan", "--count", "12", "--robot", str(SAMPLE), "--base-noise", "0.002", "-o",
              str(tmp_path / "p.csv"))
    ok(res)
    assert "base references σ = 0.002 mm" in " ".join(res.stderr.replace("│", " ").split())
    bad = run_main("plan", "--count", "12", "--robot", str(SAMPLE), "--base-noise", "-1")
    assert "base-noise" in error_line(bad, code=2)
