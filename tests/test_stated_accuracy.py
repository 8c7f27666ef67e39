"""The stated workspace accuracy of a calibration with the default prior (robot.yaml
tolerances) is the achieved one on hidden machines (independent simulator, geometric
errors): the prior's pull counts as an error only when the prior check fails."""

from __future__ import annotations

import numpy as np
import pytest
from helpers_sim import machine_measurements

from prrucal.fit import calibration as cal
from prrucal.fit.identifiability import default_prior, reference_poses
from prrucal.fit.identify import identify
from prrucal.model import error_model as em
from prrucal.model import kinematics as kin
from prrucal.model.robot import Robot, load_robot, sample_robot_path
from prrucal.plan.plan import plan_poses
from prrucal.virtual import simulate as sim

MACHINES = 12


@pytest.fixture(scope="module")
def robot() -> Robot:
    return load_robot(sample_robot_path())


def achieved_rms(model: kin.Model, machine: sim.VirtualMachine, zab: np.ndarray) -> float:
    """RMS 3-D target error (mm, {A}) of ``model`` against the machine over the poses ``zab``
    (nominal setpoints)."""
    d = kin.inverse(kin.Model.nominal(model.robot), *zab.T).d
    true = em.target_positions(machine.forward(d)[0], model.robot.target_array)
    pred = em.target_positions(kin.forward(model, d).T, model.robot.target_array)
    return float(np.sqrt(np.mean(np.sum((pred - true) ** 2, axis=-1))))


@pytest.mark.parametrize("count", [30, 60])
def test_stated_accuracy_is_achieved_with_the_prior(robot, count):
    """Planned poses (the sample's tracker sees part of the targets), targets and base
    references at 0.01 mm, 12 machines: RMS over them of the stated base-frame accuracy over
    the achieved one, over 200 workspace poses, within 0.8–1.25; no prior check fails."""
    plan = plan_poses(robot, count, pool=400)[0]
    zab = plan[["z", "alpha", "beta"]].to_numpy(float)
    d = kin.inverse(kin.Model.nominal(robot), zab[:, 0], *np.radians(zab[:, 1:]).T).d
    work = reference_poses(robot, 200, 99)
    stated, achieved = [], []
    for seed in range(MACHINES):
        machine = sim.make_machine(robot, np.random.default_rng(seed))
        meas = machine_measurements(robot, machine, d, np.random.default_rng(50 + seed), 0.01,
                                    exact_base=False)
        res = identify(robot, meas, prior=default_prior(robot))
        assert res.prior_check.warning() is None
        stated.append(cal.predicted_accuracy(res, robot)["base_frame"]["rms"])
        achieved.append(achieved_rms(res.model, machine, work))
    ratio = float(np.sqrt(np.mean(np.square(stated)) / np.mean(np.square(achieved))))
    assert 0.8 <= ratio <= 1.25, (stated, achieved)
