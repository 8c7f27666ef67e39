"""A calibration is bound to the robot's values, not to the text of its robot.yaml."""

from __future__ import annotations

import hashlib
import shutil
from pathlib import Path

import pytest
import yaml
from helpers_cli import SAMPLE, calibrated_folder, error_line, ok, run

from prrucal.errors import PrrucalError
from prrucal.fit.calibration import load_calibration
from prrucal.model.robot import canonical, load_robot

POSES = "pose_id,z,alpha,beta\nQ1,400,0,0\nQ2,410,5,-5\n"


@pytest.fixture(scope="module")
def made(tmp_path_factory) -> Path:
    """robot.yaml (the sample) and cal.yaml identified from 12 simulated poses."""
    return calibrated_folder(tmp_path_factory.mktemp("identity"))


@pytest.fixture
def ws(made, tmp_path, monkeypatch) -> Path:
    for name in ("robot.yaml", "cal.yaml"):
        shutil.copy(made / name, tmp_path / name)
    (tmp_path / "poses.csv").write_text(POSES)
    monkeypatch.chdir(tmp_path)
    return tmp_path


def test_calibration_records_the_robot_content(ws):
    block = yaml.safe_load(Path("cal.yaml").read_text())["robot"]
    robot = load_robot("robot.yaml")
    assert block["content"] == canonical(robot)
    assert block["content"]["geometry.link1"] == 250.0
    assert block["sha256"] == robot.sha256


def test_comment_and_layout_changes_keep_the_calibration(ws):
    text = SAMPLE.read_text()
    Path("robot.yaml").write_text("# measured on 2026-12-15, nests re-glued\n" + text
                                  .replace("tilt: 15.0}", "tilt: 15}   # deg"))
    out = ok(run("ik", "--robot", "robot.yaml", "-c", "cal.yaml", "poses.csv"))
    assert out.stdout.count("\n") == 3


def test_link1_changed_by_a_micrometre_is_refused_naming_robot_and_key(ws):
    Path("robot2.yaml").write_text(SAMPLE.read_text().replace("link1: 250.0", "link1: 250.001"))
    message = error_line(run("ik", "--robot", "robot2.yaml", "-c", "cal.yaml", "poses.csv"))
    assert message.startswith("prrucal: error: cal.yaml:"), message
    assert "robot 'demo'" in message and "robot2.yaml" in message, message
    assert message.endswith("in geometry.link1 (250.001 in robot2.yaml, 250 in the "
                            "calibration)"), message


def test_several_differences_are_all_named(ws):
    data = yaml.safe_load(SAMPLE.read_text())
    data["geometry"]["link2"] = 41.0
    data["targets"]["T4"] = [0, 0, 40]
    Path("robot2.yaml").write_text(yaml.safe_dump(data))
    with pytest.raises(PrrucalError) as info:
        load_calibration("cal.yaml", load_robot("robot2.yaml"))
    message = str(info.value)
    assert "geometry.link2 (41 in robot2.yaml, 40 in the calibration)" in message, message
    assert "targets.T4 ([0, 0, 40] in robot2.yaml, absent in the calibration)" in message, \
        message


def _old_style(text_sha: str) -> None:
    """Rewrite cal.yaml as an older prrucal wrote it: sha256 of the text, no content."""
    lines = Path("cal.yaml").read_text().splitlines(keepends=True)
    start = next(k for k, line in enumerate(lines) if line.startswith("robot:"))
    end = next(k for k in range(start + 1, len(lines)) if not lines[k].startswith(" "))
    block = ("robot:\n  name: demo\n  file: robot.yaml\n"
             f"  sha256: {text_sha}\n")
    Path("cal.yaml").write_text("".join(lines[:start]) + block + "".join(lines[end:]))


def test_old_calibration_loads_while_the_text_is_unchanged(ws):
    _old_style(hashlib.sha256(SAMPLE.read_text().encode()).hexdigest())
    assert "content" not in yaml.safe_load(Path("cal.yaml").read_text())["robot"]
    ok(run("ik", "--robot", "robot.yaml", "-c", "cal.yaml", "poses.csv"))
    Path("robot.yaml").write_text("# a comment\n" + SAMPLE.read_text())
    message = error_line(run("ik", "--robot", "robot.yaml", "-c", "cal.yaml", "poses.csv"))
    assert "older prrucal" in message and "'prrucal identify' again" in message, message
