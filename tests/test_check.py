"""`prrucal check`: a robot it has never seen, workspace figures, base-reference figures."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest
from helpers_cli import SAMPLE, error_line, ok, run

from prrucal.measurement.registration import rigid_fit
from prrucal.model import kinematics as kin
from prrucal.model.robot import load_robot
from prrucal.plan import check as ck

UNSEEN = """\
# a robot prrucal has never seen: larger base, smaller platform, four targets and references
name: bench-rig
geometry:
  base_radius: 250
  platform_radius: 120
  link1: 300
  link2: 50
  reference_height: 450
limits:
  actuator: [20, 320]
  z: [410, 490]
  tilt: 12
targets:
  T1: [60, 0, 25]
  T2: [0, 60, 25]
  T3: [-60, 0, 25]
  T4: [0, -60, 25]
base_references:
  R1: [350, 0, 0]
  R2: [0, 350, 0]
  R3: [-350, 0, 0]
  R4: [0, -350, 0]
"""


@pytest.fixture
def unseen(tmp_path):
    path = tmp_path / "bench.yaml"
    path.write_text(UNSEEN)
    return path


def test_unseen_robot_exits_0_and_reports_identifiable_parameters(unseen):
    out = ok(run("check", unseen)).stdout
    assert "robot 'bench-rig': 4 targets, 4 base references" in out
    assert "reachable " in out and "condition " in out
    assert "identifiable, complete model:" in out and "identifiable, u-ignored model:" in out
    assert "not identifiable" in out and "absorbed by" in out
    assert "base references: 4, largest distance 700.0 mm" in out  # 2 × 350, opposite nests
    data = json.loads(ok(run("check", unseen, "--json")).stdout)
    for kind, total in (("complete", 60), ("u-ignored", 54)):
        m = data["identifiability"][kind]
        assert not set(m["identified"]) & set(m["unidentifiable"])
        assert len(m["identified"]) + len(m["unidentifiable"]) == total
        assert 40 <= len(m["identified"]) < total
        assert not any(n.startswith("REG.") for n in m["identified"])  # 4 references fix {A}
        u_defects = {n for n in m["identified"] + list(m["unidentifiable"]) if ".U." in n}
        assert len(u_defects) == (6 if kind == "complete" else 0)   # U.a, U.alpha per limb


def test_sample_robot_unidentifiable_set(tmp_path):
    """The mechanism's known gaps on the sample robot: R1.alpha, U.alpha, B.rx, B.ry per limb
    (one per dependent pair; the rest of the 60 identifiable, see the README)."""
    data = json.loads(ok(run("check", SAMPLE, "--json")).stdout)["identifiability"]
    assert sorted(data["complete"]["unidentifiable"]) == sorted(
        f"L{i}.{p}" for i in (1, 2, 3) for p in ("R1.alpha", "U.alpha", "B.rx", "B.ry"))
    assert len(data["u-ignored"]["identified"]) == 45


def test_fewer_than_three_references_identify_the_registration(tmp_path):
    text = UNSEEN.replace("  R3: [-350, 0, 0]\n  R4: [0, -350, 0]\n", "")
    (tmp_path / "two.yaml").write_text(text)
    out = ok(run("check", tmp_path / "two.yaml")).stdout
    assert "2 base reference(s): the tracker registration is identified" in out
    data = json.loads(ok(run("check", tmp_path / "two.yaml", "--json")).stdout)
    names = data["identifiability"]["complete"]
    assert any(n.startswith("REG.") for n in names["identified"] + list(names["unidentifiable"]))
    assert data["base_references"]["rotation_mrad"] is None


def test_workspace_counts_poses_independently(unseen):
    """Fraction reachable and actuator range against a direct count on the same grid."""
    robot = load_robot(unseen)
    narrow = dataclasses.replace(robot, actuator_limits=(80.0, 180.0))
    ws = ck.workspace(narrow)
    z = np.linspace(*robot.z_limits, ck.GRID[0])
    a = np.linspace(-robot.tilt, robot.tilt, ck.GRID[1])
    Z, A, B = np.meshgrid(z, a, a, indexing="ij")
    res = kin.inverse(kin.Model.nominal(robot), Z.ravel(), A.ravel(), B.ravel())
    inside = np.all((res.d >= 80.0) & (res.d <= 180.0), axis=1)   # wide robot: all else ok
    assert res.ok.all()
    assert ws.poses == Z.size and ws.reachable == int(inside.sum())
    assert 0 < ws.fraction < 1
    assert ws.status == {"actuator_limit": int((~inside).sum())}
    assert ws.actuator_used == pytest.approx((res.d[inside].min(), res.d[inside].max()))
    assert 80.0 <= ws.actuator_used[0] < ws.actuator_used[1] <= 180.0
    assert ws.condition_median <= ws.condition_max == pytest.approx(res.condition[inside].max())


def test_nothing_reachable_is_an_error(tmp_path):
    (tmp_path / "r.yaml").write_text(UNSEEN.replace("actuator: [20, 320]",
                                                    "actuator: [300, 320]"))
    message = error_line(run("check", tmp_path / "r.yaml"))
    assert "no pose within limits.z and limits.tilt is reachable (actuator_limit 1521)" in message


def test_reference_frame_figure_matches_monte_carlo(unseen):
    """1-sigma target error from the references' fit vs repeated noisy rigid fits."""
    robot = load_robot(unseen)
    refs = ck.references(robot)
    rng = np.random.default_rng(4)
    p = robot.base_reference_array
    q = robot.target_array + np.array([0.0, 0.0, robot.reference_height])
    err, rot = [], []
    for _ in range(3000):
        R, t, _ = rigid_fit(p, p + rng.normal(0, ck.DEFAULT_SIGMA, p.shape))
        err.append(np.sum((q @ R.T + t - q) ** 2, axis=1).mean())
        rot.append(np.linalg.norm([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]]) / 2)
    assert refs.at_platform == pytest.approx(math.sqrt(np.mean(err)), rel=0.05)
    assert refs.flatness == pytest.approx(1.0)
    # the worst-axis figure lies between the RMS per axis and the total rotation RMS
    total = math.sqrt(np.mean(np.square(rot)))
    assert total / math.sqrt(3) < refs.rotation < total


def test_nearly_collinear_references_are_flagged(tmp_path):
    text = UNSEEN.replace("R2: [0, 350, 0]", "R2: [0, 10, 0]").replace(
        "R4: [0, -350, 0]", "R4: [0, -10, 0]")
    (tmp_path / "r.yaml").write_text(text)
    out = ok(run("check", tmp_path / "r.yaml")).stdout
    assert "nearly collinear" in out


def test_spherical_noise_from_the_tracker_section(unseen, tmp_path):
    """A far tracker with angle noise gives a larger figure than a near one."""
    figures = []
    for x in (1500, 6000):
        (tmp_path / "t.yaml").write_text(UNSEEN + f"tracker: {{position: [{x}, 0, 600], "
                                                  "noise: {range: 0.005, angle: 6}}\n")
        refs = ck.references(load_robot(tmp_path / "t.yaml"))
        assert "tracker.noise" in refs.noise
        figures.append(refs.at_platform)
    assert figures[0] < figures[1]


def _with_tracker(normal_t1: str) -> str:
    """UNSEEN with a tracker on +x and T1 given a nest normal (T2..T4 without: always seen)."""
    return UNSEEN.replace("T1: [60, 0, 25]", f"T1: {{position: [60, 0, 25], normal: {normal_t1}}}"
                          ) + "tracker: {position: [3000, 0, 475], acceptance_angle: 30}\n"


@pytest.mark.parametrize("normal, expected", [
    ("[1, 0, 0]", 1.0),     # points at the tracker: tilt ≤ 12° (+ parasitic) stays within 30°
    ("[-1, 0, 0]", 0.0),    # points away from it
    ("[0, 0, 1]", 0.0),     # up: 90° from the horizontal beam
])
def test_visibility_per_target(tmp_path, normal, expected):
    (tmp_path / "t.yaml").write_text(_with_tracker(normal))
    data = json.loads(ok(run("check", tmp_path / "t.yaml", "--json")).stdout)["visibility"]
    assert data["per_target"]["T1"] == expected
    assert data["per_target"]["T2"] == data["per_target"]["T4"] == 1.0
    assert data["all_visible"] == expected and data["blind"] == 0.0


def test_visibility_in_between_and_without_a_tracker(tmp_path, unseen):
    """A nest 40° up from the beam is seen only at the poses that tilt it towards the tracker."""
    (tmp_path / "t.yaml").write_text(_with_tracker(f"[{math.cos(math.radians(40))}, 0, "
                                                   f"{math.sin(math.radians(40))}]"))
    out = ok(run("check", tmp_path / "t.yaml")).stdout
    data = json.loads(ok(run("check", tmp_path / "t.yaml", "--json")).stdout)["visibility"]
    assert 0.0 < data["per_target"]["T1"] < 0.5
    assert "visibility from the tracker at (3000, 0, 475) mm, acceptance 30°" in out
    assert "(no normal: always)" in out
    assert "visibility: not checked (robot.yaml has no tracker section" in \
        ok(run("check", unseen)).stdout


def test_close_identifiability_cut_is_noted(unseen):
    from prrucal.fit.identifiability import RANK_TOL

    data = json.loads(ok(run("check", unseen, "--json")).stdout)
    m = data["identifiability"]["complete"]
    weakest, held = m["weakest_identified"], m["strongest_held"]
    assert weakest[0] in m["identified"] and held[0] in m["unidentifiable"]
    assert weakest[1] > RANK_TOL > held[1] > RANK_TOL / ck.SOFT_CUT
    assert any(n.startswith("complete model: the cut between identifiable and not is close")
               and held[0] in n for n in data["notes"])
    sample = json.loads(ok(run("check", SAMPLE, "--json")).stdout)
    assert not any("the cut" in n for n in sample["notes"])
