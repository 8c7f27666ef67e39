"""Shared fixtures: the sample robot and a second, different geometry."""

from __future__ import annotations

import dataclasses
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from threadpoolctl import threadpool_limits

from prrucal.model.robot import Robot, load_robot

SAMPLE_ROBOT_YAML = Path(__file__).resolve().parent.parent / "sample_data" / "robot.yaml"


@pytest.fixture(scope="session", autouse=True)
def _single_threaded_blas():
    """As the CLI does: the matrices are small, and BLAS threads only contend for the cores."""
    with threadpool_limits(limits=1, user_api="blas"):
        yield


@pytest.fixture(scope="session")
def sample_robot() -> Robot:
    """sample_data/robot.yaml (DESIGN §8 values)."""
    return load_robot(SAMPLE_ROBOT_YAML)


@pytest.fixture(scope="session")
def other_robot(sample_robot: Robot) -> Robot:
    """r1 190, r2 145, l1 230, l2 45, h 380 (z ±40 mm, tilt 15°), gauge points scaled."""
    c, s = math.cos(math.radians(120.0)), math.sin(math.radians(120.0))
    return dataclasses.replace(
        sample_robot, name="other", base_radius=190.0, platform_radius=145.0, link1=230.0,
        link2=45.0, reference_height=380.0, actuator_limits=(10.0, 260.0),
        z_limits=(340.0, 420.0), tilt=math.radians(15.0),
        targets={"T1": np.array([60.0, 0.0, 25.0]), "T2": np.array([60.0 * c, 60.0 * s, 25.0]),
                 "T3": np.array([60.0 * c, -60.0 * s, 25.0])},
        base_references={"BR1": np.array([285.0, 0.0, 0.0]),
                         "BR2": np.array([285.0 * c, 285.0 * s, 0.0]),
                         "BR3": np.array([285.0 * c, -285.0 * s, 0.0])},
        sha256="", source="")


DEMO_FOLDER = "a folder with spaces and a rather long name that would wrap/at eighty columns"


@pytest.fixture(scope="session")
def demo_run(tmp_path_factory):
    """``prrucal demo`` run once by the installed console script with stdout and stderr
    redirected (no terminal), in an empty folder with a long name with spaces, as a user runs
    it (its files go to ./prrucal-demo): (folder, result)."""
    here = tmp_path_factory.mktemp("demo") / DEMO_FOLDER
    here.mkdir(parents=True)
    exe = Path(sys.executable).with_name("prrucal")
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "prrucal.cli"]
    env = {k: v for k, v in os.environ.items() if k not in ("COLUMNS", "LINES")}
    res = subprocess.run([*cmd, "demo"], capture_output=True, text=True, timeout=600, env=env,
                         cwd=here)
    work = here / "prrucal-demo"
    assert res.returncode == 0, res.stderr
    return work, res
