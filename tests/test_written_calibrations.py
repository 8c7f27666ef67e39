"""What identify writes, every reader reads: fits over random, planned and minimal pose sets of
hidden machines (the independent simulator, geometric errors), with and without the prior;
each calibration written, read back and used by fk, ik, validate and compensate (the report
reads it with the same loader)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pandas as pd
import pytest
from helpers_sim import machine_measurements

from prrucal.deliver import compensate as comp
from prrucal.deliver.validate import validate
from prrucal.errors import PrrucalError
from prrucal.fit import calibration as cal
from prrucal.fit.identifiability import default_prior, reference_poses
from prrucal.fit.identify import identify
from prrucal.io import dump_yaml
from prrucal.model import kinematics as kin
from prrucal.model.robot import Robot, load_robot, sample_robot_path
from prrucal.plan import poses as poses_mod
from prrucal.plan.plan import plan_poses
from prrucal.virtual import simulate as sim

FITS, CHUNKS = 200, 4
"""Fits in all, in chunks (test cases the suite's workers share)."""
GRID = {"z": np.array([365.0, 435.0]), "alpha": np.array([-14.0, 14.0]),
        "beta": np.array([-14.0, 14.0])}
"""The compensation grid: the corners of the robot's limits (mm, deg)."""


@pytest.fixture(scope="module")
def robot() -> Robot:
    return load_robot(sample_robot_path())


@pytest.fixture(scope="module")
def pose_sets(robot: Robot) -> list[tuple[str, np.ndarray]]:
    """(kind, (z, α, β) in mm, rad): the fewest poses plan accepts, a planned set, random
    sets of 12–16 poses."""
    out = []
    for n in (9, 12):
        zab = plan_poses(robot, n, pool=300)[0][["z", "alpha", "beta"]].to_numpy(float)
        out.append((f"planned {n}", np.column_stack([zab[:, 0], np.radians(zab[:, 1:])])))
    for n, seed in ((12, 1), (12, 2), (14, 3), (16, 4)):
        out.append((f"random {n}", reference_poses(robot, n, seed)))
    assert all(kin.inverse(kin.Model.nominal(robot), *zab.T).ok.all() for _, zab in out)
    return out


def _readers(robot: Robot, calib: cal.Calibration, meas) -> None:
    """fk, ik (both with the covariance), validate and compensate on ``calib``."""
    cov = (calib.covariance, calib.covariance_names)
    corners = np.array(np.meshgrid(*GRID.values(), indexing="ij")).reshape(3, -1).T
    poses = pd.DataFrame({"pose_id": [f"C{k}" for k in range(len(corners))],
                          "z": corners[:, 0], "alpha": corners[:, 1], "beta": corners[:, 2]})
    ik = poses_mod.ik_table(calib.model, poses, cov)
    assert (np.asarray(ik["status"]) == "ok").all()
    sp = pd.DataFrame({"pose_id": ik["pose_id"], **{f"d{i}": ik[f"d{i}"] for i in (1, 2, 3)}})
    fk = poses_mod.fk_table(calib.model, sp, cov)
    assert (np.asarray(fk["status"]) == "ok").all()
    assert np.isfinite(np.asarray(fk["sx"], float)).all()
    validate(robot, calib, meas)
    _compensate(robot, calib)


def _compensate(robot: Robot, calib: cal.Calibration) -> None:
    comp.check_reachable(comp.grid_table(robot, calib, GRID), robot, False)


def _reachable(calib: cal.Calibration) -> None:
    """What compensate refuses a model for, quickly: a grid node it cannot reach."""
    corners = np.array(np.meshgrid(*GRID.values(), indexing="ij")).reshape(3, -1).T
    assert kin.inverse(calib.model, corners[:, 0], *np.radians(corners[:, 1:]).T).ok.all()


@pytest.mark.parametrize("chunk", range(CHUNKS))
def test_every_written_calibration_is_read(robot, pose_sets, tmp_path, chunk):
    """FITS fits; each either refused by identify (nothing written) or written and then
    read: every one by the readers' loader (:func:`~prrucal.fit.calibration.from_data`, what
    load_calibration does after parsing the YAML) and its model's IK at the compensation
    grid's nodes (compensate refuses a model that cannot reach one), every tenth written to
    a file and used by fk, ik, validate and compensate. Most are written (a refusal here would be a
    needless one). The property needs that many draws (a runaway value was seen in 1 of
    30 fits): 200 fits of 9–16 poses, ~0.2 s of CPU each (outlier screening in every tenth),
    ~50 s in all, in CHUNKS cases the suite's workers share."""
    priors = (None, default_prior(robot))
    written = refused = 0
    for trial in range(chunk, FITS, CHUNKS):
        rng = np.random.default_rng(trial)
        kind, zab = pose_sets[trial % len(pose_sets)]
        machine = sim.make_machine(robot, rng)
        d = kin.inverse(kin.Model.nominal(robot), *zab.T).d
        meas = machine_measurements(robot, machine, d, rng, 0.01, exact_base=False)
        try:
            res = identify(robot, meas, prior=priors[trial // len(pose_sets) % 2],
                           outliers=trial % 10 == 0)
            data = cal.to_dict(res, robot)
        except PrrucalError as exc:
            assert "determine only" in str(exc), (kind, exc)  # too few poses: plan's hint
            refused += 1
            continue
        written += 1
        if trial % 10:
            _reachable(cal.from_data(data, {}, "cal.yaml", robot))
            continue
        path = tmp_path / "cal.yaml"
        path.write_text(dump_yaml(data))
        _readers(robot, cal.load_calibration(path, robot), meas)
    assert written >= 0.9 * FITS / CHUNKS, (written, refused)


def test_check_says_when_there_is_no_prior(robot):
    """Without robot.yaml tolerances, check says that identify fits without a prior (and
    how to give one); with them it says nothing of it."""
    from prrucal.plan.check import check

    bare = dataclasses.replace(robot, tolerances=None)
    assert any("no 'tolerances'" in n and "minimum norm" in n for n in check(bare).notes)
    assert not any("tolerances" in n for n in check(robot).notes)
