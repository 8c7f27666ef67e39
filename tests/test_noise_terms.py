"""Noise model terms (DESIGN §11): azimuth and elevation, and where the beam starts."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from helpers_sim import machine_measurements, setpoints

from prrucal.errors import PrrucalError
from prrucal.measurement.noise import beam_origin, parse_tracker_noise, point_covariance
from prrucal.measurement.weights import measurement_weights
from prrucal.model.robot import TrackerNoise, canonical, load_robot, sample_robot_path
from prrucal.virtual.simulate import make_machine

SAMPLE = sample_robot_path()


def _robot_with(tmp_path, noise: str):
    anchor = "  acceptance_angle: 30.0"  # the sample's last tracker key: noise goes under it
    text = Path(SAMPLE).read_text()
    assert anchor in text
    text = text.replace(anchor, f"{anchor}\n  noise: {noise}", 1)
    path = tmp_path / "robot.yaml"
    path.write_text(text)
    return load_robot(path)


def test_robot_yaml_takes_azimuth_and_elevation(tmp_path):
    rb = _robot_with(tmp_path, "{range: 0.004, azimuth: 9.0, elevation: 3.0}")
    n = rb.tracker.noise
    assert (n.range, n.azimuth, n.elevation) == (0.004, pytest.approx(9e-6),
                                                 pytest.approx(3e-6))
    assert n.angle == pytest.approx(np.sqrt((81 + 9) / 2) * 1e-6)
    assert canonical(rb)["tracker.noise.azimuth"] == pytest.approx(9.0)
    same = _robot_with(tmp_path, "{range: 0.004, angle: 6.0}").tracker.noise
    assert same.azimuth == same.elevation == pytest.approx(6e-6)


@pytest.mark.parametrize("noise,match", [
    ("{range: 0.004, angle: 6, azimuth: 9, elevation: 3}", "not both"),
    ("{range: 0.004, azimuth: 9}", "elevation"),
    ("{range: 0.004, azimuth: 9, elevation: -3}", "elevation"),
])
def test_robot_yaml_refuses_mixed_or_incomplete_terms(tmp_path, noise, match):
    with pytest.raises(PrrucalError, match=match):
        _robot_with(tmp_path, noise)


def test_command_line_forms():
    assert parse_tracker_noise("range=0.005,azimuth=7,elevation=4") == TrackerNoise(
        range=0.005, azimuth=7e-6, elevation=4e-6)
    assert parse_tracker_noise("range=0.005,angle=6").azimuth == pytest.approx(6e-6)
    with pytest.raises(PrrucalError, match="range=MM,azimuth=URAD,elevation=URAD"):
        parse_tracker_noise("range=0.005,azimuth=7")


def test_azimuth_scaled_by_cos_elevation_elevation_not():
    """A point 60° up: horizontal across-beam σ = ρ·cos 60°·σ_az, vertical ρ·σ_el."""
    noise = TrackerNoise(range=0.001, azimuth=10e-6, elevation=10e-6)
    rho, e = 4000.0, np.radians(60.0)
    p = np.array([[rho * np.cos(e), 0.0, rho * np.sin(e)]])
    C = point_covariance(p, np.zeros(3), noise)[0]
    assert np.sqrt(C[1, 1]) == pytest.approx(rho * np.cos(e) * 10e-6)  # y: horizontal, across
    v = np.array([-np.sin(e), 0.0, np.cos(e)])  # vertical, across the beam
    assert np.sqrt(v @ C @ v) == pytest.approx(rho * 10e-6)


def test_beam_from_tracker_position_through_the_registration():
    rb = load_robot(SAMPLE)
    machine = make_machine(rb, np.random.default_rng(2))
    meas = machine_measurements(rb, machine, setpoints(rb, 5, 1), np.random.default_rng(0))
    noise = TrackerNoise(range=0.005, azimuth=8e-6, elevation=3e-6)
    W = measurement_weights(meas, noise, rb)
    origin, where = beam_origin(rb, machine.tracker[:3, :3], machine.tracker[:3, 3])
    assert "mapped through the base registration" in where
    np.testing.assert_allclose(origin, machine.tracker_position @ machine.tracker[:3, :3].T
                               + machine.tracker[:3, 3], atol=1e-6)
    np.testing.assert_allclose(origin, 0.0, atol=0.05)  # the simulator's frame: the instrument
    C = point_covariance(meas.points[0, :1], origin, noise)[0]
    np.testing.assert_allclose(W.targets[0, 0].T @ W.targets[0, 0], np.linalg.inv(C),
                               rtol=1e-6)
    assert "mapped through the base registration" in W.description
    shifted = dataclasses.replace(rb, tracker=None)
    assert "export frame's origin" in measurement_weights(meas, noise, shifted).description
