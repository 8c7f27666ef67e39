"""Variance components: an unweighted fit estimates the noise of targets and of base
references apart when the references have the degrees of freedom (four of them here), and
what it states then holds: fk's uncertainty and validate's predicted error against hidden
machines (the independent simulator), targets at 0.01 mm and base references at 0.002 mm."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from helpers_sim import machine_measurements, setpoints

from prrucal.deliver.validate import to_json, validate
from prrucal.fit import calibration as cal
from prrucal.fit.identifiability import default_prior
from prrucal.fit.identify import identify
from prrucal.fit.uncertainty import pose_covariance, sigmas
from prrucal.measurement.measurements import Measurements
from prrucal.model import kinematics as kin
from prrucal.model.robot import Robot, canonical, content_sha256, load_robot, sample_robot_path
from prrucal.virtual import simulate as sim

TARGET_NOISE, BASE_NOISE = 0.01, 0.002
A4 = np.array([0.0, 300.0, 40.0])
"""A fourth base reference, {A} (mm): 3·4 − 6 = 6 degrees of freedom of their own."""


@pytest.fixture(scope="module")
def robot() -> Robot:
    return _with_references(load_robot(sample_robot_path()), A4=A4)


def _with_references(robot: Robot, **refs: np.ndarray | None) -> Robot:
    """``robot`` with base references added (an array) or removed (None)."""
    out = {**robot.base_references, **refs}
    r = dataclasses.replace(robot, base_references={k: v for k, v in out.items()
                                                    if v is not None})
    return dataclasses.replace(r, sha256=content_sha256(canonical(r)))


def _measured(robot: Robot, machine: sim.VirtualMachine, d: np.ndarray,
              rng: np.random.Generator, base_noise: float = BASE_NOISE) -> Measurements:
    """Targets at TARGET_NOISE; base references exact plus ``base_noise`` per coordinate."""
    meas = machine_measurements(robot, machine, d, rng, TARGET_NOISE)
    base = {n: p + rng.normal(0.0, base_noise, 3) for n, p in meas.base.items()}
    return dataclasses.replace(meas, base=base)


def test_base_references_get_their_own_sigma(robot):
    """Four references: a σ̂ of their own, said in the noise description and written;
    three: pooled, and said so."""
    machine = sim.make_machine(robot, np.random.default_rng(1))
    d = setpoints(robot, 30, 1)
    res = identify(robot, _measured(robot, machine, d, np.random.default_rng(2)))
    assert res.base_sigma is not None and res.sigma == pytest.approx(TARGET_NOISE, rel=0.15)
    assert "separately" in res.noise
    assert cal.to_dict(res, robot)["fit"]["sigma_base_references"] == res.base_sigma
    three = _with_references(robot, A4=None)
    res3 = identify(three, _measured(three, machine, d, np.random.default_rng(2)))
    assert res3.base_sigma is None and "pooled" in res3.noise


def test_stated_uncertainty_holds_with_precise_base_references(robot):
    """12 noise draws on hidden machines, 30 random calibration poses, 20 held out: the RMS
    z-score of fk's pose (x, y, z, α, β, γ against the machine's true pose, each over its
    stated 1-sigma) and validate's achieved/predicted RMS are both within 0.8–1.25; the base
    references' σ̂² averages to their true variance (12 × 6 degrees of freedom: ±17 %
    1-sigma, checked within ±50 %)."""
    d_all = setpoints(robot, 50, 7)
    d_cal, d_val = d_all[:30], d_all[30:]
    z, ratios, base_var = [], [], []
    for draw in range(12):
        rng = np.random.default_rng(100 + draw)
        machine = sim.make_machine(robot, np.random.default_rng(draw % 4))
        res = identify(robot, _measured(robot, machine, d_cal, rng), prior=default_prior(robot))
        base_var.append(res.base_sigma**2)
        calib = cal.from_data(cal.to_dict(res, robot), {}, "cal.yaml", robot)
        fk = kin.forward(calib.model, d_val)
        true = kin.pose_coords(machine.forward(d_val)[0])
        s = sigmas(pose_covariance(calib.model, calib.covariance, calib.covariance_names,
                                   d_val))
        err = fk.coords - true
        err[:, 3:] = (err[:, 3:] + np.pi) % (2 * np.pi) - np.pi
        z.append(err / s)
        val = to_json(validate(robot, calib, _measured(robot, machine, d_val, rng)))
        ratios.append(val["ratio"])
    z_rms = float(np.sqrt(np.mean(np.square(z))))
    ratio = float(np.sqrt(np.mean(np.square(ratios))))
    assert 0.8 <= z_rms <= 1.25, z_rms
    assert 0.8 <= ratio <= 1.25, ratio
    assert 0.5 <= np.mean(base_var) / BASE_NOISE**2 <= 1.5
