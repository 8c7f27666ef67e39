"""robot.yaml: strict keys with did-you-mean, the tracker section, target normals, identity."""

from __future__ import annotations

import math

import numpy as np
import pytest

from prrucal.errors import PrrucalError
from prrucal.model.robot import KEYS, canonical, differences, load_robot

SAMPLE = """\
name: demo
geometry: {base_radius: 200.0, platform_radius: 150.0, link1: 250.0, link2: 40.0,
           reference_height: 400.0}
limits:   {actuator: [20.0, 280.0], z: [360.0, 440.0], tilt: 15.0}
targets:          {T1: [50.0, 86.6025, 30.0], T2: [-100.0, 0.0, 30.0], T3: [50.0, -86.6025, 30.0]}
base_references:  {BR1: [300.0, 0.0, 0.0], BR2: [-150.0, 259.8076, 0], BR3: [-150, -259.8076, 0]}
"""

BLOCK = """\
# the same robot, block style, keys in another order, other number spellings
base_references:
  BR3: [-150, -259.8076, 0]
  BR2: [-150, 259.8076, 0]
  BR1: [3.0e+2, 0, 0]
name: demo
limits:
  tilt: 15
  z: [360, 440]     # mm
  actuator: [20, 280]
geometry:
  reference_height: 400
  link2: 40
  link1: 250
  platform_radius: 150
  base_radius: 200
targets:
  T1: {position: [50, 86.6025, 30]}
  T2: [-100, 0, 30]
  T3: [50, -86.6025, 30]
"""


def load(tmp_path, text: str, name: str = "robot.yaml"):
    path = tmp_path / name
    path.write_text(text)
    return load_robot(path)


def refused(tmp_path, text: str) -> PrrucalError:
    with pytest.raises(PrrucalError) as info:
        load(tmp_path, text)
    return info.value


@pytest.mark.parametrize("text, key, hint, line", [
    (SAMPLE.replace("tilt: 15.0}", "tilt: 15.0, conditon: 30}"), "limits.conditon",
     "did you mean 'condition'?", 4),
    (SAMPLE + "tracker_nosie: 0.02\n", "tracker_nosie", "did you mean 'tracker_noise'?", 7),
    (SAMPLE.replace("link2: 40.0", "link_2: 40.0"), "geometry.link_2", "did you mean", 2),
    (SAMPLE + "tracker: {position: [2000, 0, 600], noise: {rnage: 0.005, angle: 6}}\n",
     "tracker.noise.rnage", "did you mean 'range'?", 7),
    (SAMPLE + "tracker: {acceptance: 30}\n", "tracker.acceptance",
     "did you mean 'acceptance_angle'?", 7),
    (SAMPLE.replace("T2: [-100.0, 0.0, 30.0]",
                    "T2: {position: [-100, 0, 30], normall: [0, 0, 1]}"),
     "targets.T2.normall", "did you mean 'normal'?", 5),
    (SAMPLE + "colour: red\n", "colour", "known keys: name, geometry", 7),
])
def test_unknown_key_is_refused_with_a_close_match(tmp_path, text, key, hint, line):
    exc = refused(tmp_path, text)
    message = str(exc)
    assert f"'{key}': unknown key" in message, message
    assert hint in message, message
    assert exc.line == line, message


def test_every_known_key_is_accepted(tmp_path):
    text = SAMPLE.replace("tilt: 15.0}", "tilt: 15.0, u_joint: 40, condition: 500}") + (
        "tracker_noise: 0.01\n"
        "tracker: {position: [2200.0, 600.0, 700.0], acceptance_angle: 30.0,"
        " noise: {range: 0.005, angle: 6.0}}\n"
        "tolerances: {length: 0.5, angle: 2.0}\n"
        "base_reference_sigma: 0.002\n"
        "acceptance: {rms: 0.05, max: 0.15}\n")
    robot = load(tmp_path, text)
    covered = {("name",), ("geometry",), ("limits",), ("targets",), ("base_references",),
               ("tracker",), ("tracker_noise",), ("tolerances",), ("base_reference_sigma",),
               ("acceptance",)}
    assert set(KEYS[()]) == {k[0] for k in covered}
    assert robot.max_condition == 500
    assert robot.u_joint_limit == pytest.approx(math.radians(40))
    assert robot.tracker_noise == 0.01
    assert robot.base_reference_sigma == 0.002
    assert (robot.tolerances.length, robot.tolerances.angle) == pytest.approx((0.5, 2e-3))
    assert (robot.acceptance.rms, robot.acceptance.max) == (0.05, 0.15)
    only_rms = load(tmp_path, SAMPLE + "acceptance: {rms: 0.05}\n")
    assert (only_rms.acceptance.rms, only_rms.acceptance.max) == (0.05, None)
    assert only_rms.sha256 == load(tmp_path, SAMPLE).sha256  # not part of the identity


@pytest.mark.parametrize("text, message", [
    ("acceptance: 0.05", "must be a mapping"), ("acceptance: {}", "must be a mapping"),
    ("acceptance: {rms: -1}", "must be > 0"), ("acceptance: {rms: 0.2, max: 0.1}", "below rms"),
    ("acceptance: {rms: 0.05, mean: 0.1}", "unknown key")])
def test_bad_acceptance_is_refused_at_its_key(tmp_path, text, message):
    with pytest.raises(PrrucalError, match=message) as exc:
        load(tmp_path, SAMPLE + text + "\n")
    assert "acceptance" in str(exc.value)


def test_tracker_section_units(tmp_path):
    robot = load(tmp_path, SAMPLE + "tracker: {position: [2200.0, 600.0, 700.0], "
                                    "acceptance_angle: 30.0, noise: {range: 0.005, angle: 6.0}}\n")
    t = robot.tracker
    np.testing.assert_array_equal(t.position, [2200.0, 600.0, 700.0])
    assert t.acceptance_angle == pytest.approx(math.pi / 6)
    assert t.noise.range == 0.005
    assert t.noise.angle == pytest.approx(6e-6)  # µrad in the file, rad in memory
    assert load(tmp_path, SAMPLE).tracker is None


@pytest.mark.parametrize("tracker, key", [
    ("{position: [100, 0, 300]}", "tracker.position"),           # inside the machine
    ("{acceptance_angle: 120}", "tracker.acceptance_angle"),
    ("{noise: {range: 0.005}}", "tracker.noise.angle"),
    ("{noise: {range: -1, angle: 6}}", "tracker.noise.range"),
    ("[1, 2, 3]", "tracker"),
])
def test_bad_tracker_section(tmp_path, tracker, key):
    message = str(refused(tmp_path, SAMPLE + f"tracker: {tracker}\n"))
    assert f"'{key}'" in message, message


def test_target_normals_long_and_short_form(tmp_path):
    text = SAMPLE.replace("T1: [50.0, 86.6025, 30.0]",
                          "T1: {position: [50.0, 86.6025, 30.0], normal: [0, 3, 4]}")
    robot = load(tmp_path, text)
    np.testing.assert_array_equal(robot.targets["T1"], [50.0, 86.6025, 30.0])
    np.testing.assert_allclose(robot.target_normals["T1"], [0, 0.6, 0.8])  # made unit
    assert set(robot.target_normals) == {"T1"}                    # T2, T3: short form
    zero = SAMPLE.replace("T1: [50.0, 86.6025, 30.0]",
                          "T1: {position: [50, 86, 30], normal: [0, 0, 0]}")
    assert "'targets.T1.normal'" in str(refused(tmp_path, zero))


def test_identity_ignores_comments_layout_order_and_number_spelling(tmp_path):
    a = load(tmp_path, SAMPLE, "a.yaml")
    b = load(tmp_path, BLOCK, "b.yaml")
    assert len(a.sha256) == 64
    assert a.sha256 == b.sha256
    assert differences(canonical(a), canonical(b)) == []


@pytest.mark.parametrize("old, new, key", [
    ("link1: 250.0", "link1: 250.001", "geometry.link1"),
    ("tilt: 15.0", "tilt: 14.0", "limits.tilt"),
    ("T2: [-100.0, 0.0, 30.0]", "T2: [-100.0, 0.0, 30.01]", "targets.T2"),
    ("name: demo", "name: demo2", "name"),
])
def test_identity_changes_with_any_value(tmp_path, old, new, key):
    a = load(tmp_path, SAMPLE, "a.yaml")
    b = load(tmp_path, SAMPLE.replace(old, new), "b.yaml")
    assert a.sha256 != b.sha256
    assert differences(canonical(a), canonical(b)) == [key]


def test_identity_of_added_optional_sections(tmp_path):
    a = load(tmp_path, SAMPLE, "a.yaml")
    b = load(tmp_path, SAMPLE + "tracker: {acceptance_angle: 30}\n", "b.yaml")
    c = load(tmp_path, SAMPLE.replace("T3: [50.0, -86.6025, 30.0]",
                                      "T3: {position: [50.0, -86.6025, 30.0], normal: [0, 0, 1]}"),
             "c.yaml")
    assert differences(canonical(a), canonical(b)) == ["tracker.acceptance_angle"]
    assert differences(canonical(a), canonical(c)) == ["targets.T3.normal"]
    assert len({a.sha256, b.sha256, c.sha256}) == 3


def test_default_condition_limit_equals_an_explicit_one(tmp_path):
    """The content is what the robot *is*: limits.condition 1000 is the default value."""
    a = load(tmp_path, SAMPLE, "a.yaml")
    b = load(tmp_path, SAMPLE.replace("tilt: 15.0}", "tilt: 15.0, condition: 1000}"), "b.yaml")
    assert a.sha256 == b.sha256


def test_exponent_that_yaml_reads_as_text_is_explained(tmp_path):
    message = str(refused(tmp_path, SAMPLE.replace("link1: 250.0", "link1: 2.5e2")))
    assert "'geometry.link1': must be a number, got '2.5e2' (YAML reads this as text" in message
    assert "(YAML" not in str(refused(tmp_path, SAMPLE.replace("link1: 250.0", "link1: long")))


@pytest.mark.parametrize("name", ["base", "Base", "base-end", "BASE-2"])
def test_reserved_point_names(tmp_path, name):
    message = str(refused(tmp_path, SAMPLE.replace("T2:", f"{name}:")))
    assert f"'targets.{name}'" in message and "reserved" in message, message
