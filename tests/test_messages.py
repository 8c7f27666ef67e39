"""Messages in plain words, option help without type noise, nothing pointing outside."""

from __future__ import annotations

from pathlib import Path

import pytest
from helpers_cli import calibrated_folder, error_line, ok, run

from prrucal.cli import app
from prrucal.deliver.compensate import parse_grid
from prrucal.errors import PrrucalError

COMMANDS = sorted(c.name or c.callback.__name__.rstrip("_") for c in app.registered_commands)


@pytest.mark.parametrize("command", [None, *COMMANDS])
def test_help_shows_no_bool_metavar_and_no_outside_file(command):
    text = ok(run(*([command] if command else []), "--help")).stdout
    assert "<bool>" not in text
    assert "DESIGN" not in text and "METHOD" not in text and "shared" not in text
    assert "Usage: " in text


def test_every_command_has_a_short_one_line_summary():
    text = ok(run("--help")).stdout
    listed = text[text.index("Commands:"):].splitlines()[1:]
    assert {line.split()[0] for line in listed if line.strip()} >= set(COMMANDS)
    assert not [line for line in listed if line.rstrip().endswith("...")]


def test_grid_with_two_fields_says_what_is_wanted():
    with pytest.raises(PrrucalError) as info:
        parse_grid("z=410:490,alpha=0,beta=0")
    assert str(info.value) == ("grid: 'z=410:490' has 2 numbers after '='; give "
                               "z=start:stop:step (three) or z=value (one)")


@pytest.fixture(scope="module")
def folder(tmp_path_factory) -> Path:
    return calibrated_folder(tmp_path_factory.mktemp("messages"))


def test_pose_status_in_plain_words(folder, monkeypatch):
    """A measured pose whose setpoints put the platform above limits.z (d = 170 mm, z ≈ 455)."""
    monkeypatch.chdir(folder)
    lines = Path("measurements.csv").read_text().splitlines()
    pose = [line.split(",") for line in lines if line.startswith("C001,")]
    extra = [",".join(["V003", f[1], "170", "170", "170", *f[5:]]) for f in pose]
    Path("meas2.csv").write_text("\n".join(lines + extra) + "\n")
    out = ok(run("validate", "--robot", "robot.yaml", "-c", "cal.yaml", "meas2.csv")).stdout
    assert "warning: pose V003: outside the workspace limits (calibrated model)" in out, out
    assert "warning: pose V003: outside the workspace limits (nominal model)" in out, out
    assert "workspace_limit" not in out


def test_unreachable_poses_are_counted_in_words(folder, monkeypatch):
    monkeypatch.chdir(folder)
    res = ok(run("ik", "--robot", "robot.yaml", "-", input="pose_id,z,alpha,beta\n"
                 "A,455,0,0\nB,400,0,0\nC,400,30,0\n"))
    assert "2 of 3 poses are not reachable (reachable=false): 2 outside the workspace " \
           "limits (see the status column)" in res.stderr


def test_calibration_refusal_is_one_line(folder, monkeypatch):
    monkeypatch.chdir(folder)
    Path("r2.yaml").write_text(Path("robot.yaml").read_text().replace("tilt: 15.0",
                                                                      "tilt: 14.0"))
    message = error_line(run("ik", "--robot", "r2.yaml", "-c", "cal.yaml", "-",
                             input="pose_id,z,alpha,beta\nA,400,0,0\n"))
    assert "in limits.tilt (14 in r2.yaml, 15 in the calibration)" in message


def test_grid_example_in_the_help_lies_inside_the_sample_limits():
    import re

    import numpy as np

    from prrucal.deliver.compensate import grid_nodes
    from prrucal.model.robot import load_robot, sample_robot_path

    text = " ".join(ok(run("compensate", "--help")).stdout.split())
    robot = load_robot(sample_robot_path())
    nodes = grid_nodes(parse_grid(re.search(r'grid "([^"]+)"', text).group(1)))
    assert robot.z_limits[0] <= nodes[:, 0].min() <= nodes[:, 0].max() <= robot.z_limits[1]
    assert np.radians(np.abs(nodes[:, 1:]).max()) <= robot.tilt
