"""prrucal.compensate: grid parsing, the compensation table, and driving it on a machine."""

from __future__ import annotations

import datetime as dt
import hashlib

import numpy as np
import pandas as pd
import pytest
import yaml

from prrucal import calibration as calmod
from prrucal import compensate as co
from prrucal import kinematics as kin
from prrucal.calibration import Calibration
from prrucal.errors import PrrucalError
from prrucal.identifiability import reference_poses
from prrucal.identify import identify
from prrucal.io import write_text
from prrucal.measurements import from_table
from prrucal.registration import Registration
from prrucal.robot import load_robot, sample_robot_path
from prrucal.simulate import make_machine, simulate_tracker


@pytest.fixture(scope="module")
def robot():
    return load_robot(sample_robot_path())


def deviated(robot, seed: int = 0) -> kin.Model:
    rng = np.random.default_rng(seed)
    nominal = kin.Model.nominal(robot)
    size = np.array([0.0 if p.passive_offset else 1e-3 if p.is_angle else 0.2
                     for p in nominal.catalogue])
    return nominal.with_deviation(rng.normal(0.0, 1.0, size.size) * size)


@pytest.fixture
def cal(robot, tmp_path):
    path = tmp_path / "cal.yaml"
    path.write_text("stand-in calibration file\n")
    return Calibration(model=deviated(robot, 1), registration=Registration(
        np.eye(3), np.zeros(3), False), kind="complete", source=str(path),
        data={"created": "2024-01-01T00:00:00+00:00"})


# ---------------------------------------------------------------- grid


def test_parse_grid_example():
    g = co.parse_grid("z=350:410:30,alpha=-10:10:10,beta=-10:10:10")
    assert list(g) == ["z", "alpha", "beta"]
    assert g["z"].tolist() == [350.0, 380.0, 410.0]
    assert g["alpha"].tolist() == g["beta"].tolist() == [-10.0, 0.0, 10.0]


def test_parse_grid_inclusive_stop_and_forms():
    g = co.parse_grid(" beta = 5 ; Z=0:0.3:0.1; alpha=-1:1:0.7 ")
    assert g["z"].tolist() == [0.0, 0.1, 0.2, 0.3]  # float rounding tolerated, stop exact
    assert g["alpha"].tolist() == [-1.0, -0.3, 0.4]  # stop not on the grid: not included
    assert g["beta"].tolist() == [5.0]
    assert co.parse_grid("z=400:400:5,alpha=0:0:1,beta=0:2.5:2.5")["beta"].tolist() == [0, 2.5]


@pytest.mark.parametrize("text, message", [
    ("", "empty"),
    ("z=350:410:30,alpha=-10:10:10", "missing axis beta"),
    ("z=1:2:1,z=1:2:1,alpha=0,beta=0", "z is given twice"),
    ("z=1:2:1,gamma=0:1:1,beta=0", "unknown axis 'gamma'"),
    ("z=1:2,alpha=0,beta=0", "has 2 numbers after .=.; give z=start:stop:step .three."),
    ("z=1:2:1:4,alpha=0,beta=0", "has 4 numbers after"),
    ("z=a:2:1,alpha=0,beta=0", "start 'a'"),
    ("z=1:2:x,alpha=0,beta=0", "step 'x'"),
    ("z=1:2:1e999,alpha=0,beta=0", "not a number"),
    ("z=1:2:0,alpha=0,beta=0", "step of z must be > 0"),
    ("z=1:2:-1,alpha=0,beta=0", "step of z must be > 0"),
    ("z=3:2:1,alpha=0,beta=0", "start of z .* above its stop"),
    ("z 350,alpha=0,beta=0", "'z 350' is not name=start:stop:step"),
    ("z=0:1000:1,alpha=-10:10:0.1,beta=0:1:1", "exceeds the limit of 100,000"),
])
def test_parse_grid_errors(text, message):
    with pytest.raises(PrrucalError, match=message):
        co.parse_grid(text)


def test_grid_nodes_order():
    g = co.parse_grid("z=1:2:1,alpha=0:1:1,beta=0:2:1")
    nodes = co.grid_nodes(g)
    assert nodes.shape == (12, 3)
    assert nodes[:4].tolist() == [[1, 0, 0], [1, 0, 1], [1, 0, 2], [1, 1, 0]]
    assert nodes[-1].tolist() == [2, 1, 2]


# ---------------------------------------------------------------- table


def test_table_matches_inverse_kinematics(robot, cal):
    g = co.parse_grid("z=370:430:30,alpha=-10:10:10,beta=-10:10:10")
    zab = co.grid_nodes(g)
    table = co.compensation_table(robot, cal, zab, grid=g)
    args = (zab[:, 0], np.radians(zab[:, 1]), np.radians(zab[:, 2]))
    nom, cor = kin.inverse(kin.Model.nominal(robot), *args), kin.inverse(cal.model, *args)
    assert table["counts"] == {"nodes": 27, "reachable": 27, "unreachable": 0,
                               "outside_limits": 0}
    assert [n["index"] for n in table["nodes"]] == list(range(27))
    for k, node in enumerate(table["nodes"]):
        assert [node["z"], node["alpha"], node["beta"]] == zab[k].tolist()
        got = {key: np.array([node[key][f"d{i}"] for i in (1, 2, 3)])
               for key in ("nominal", "corrected", "offset")}
        assert np.array_equal(got["corrected"], cor.d[k])
        assert np.array_equal(got["nominal"], nom.d[k])
        assert np.array_equal(got["offset"], got["corrected"] - got["nominal"])
        p = node["parasitic"]
        assert [p["x"], p["y"], np.radians(p["gamma"])] == pytest.approx(
            cor.coords[k, [0, 1, 5]], abs=1e-12)
    assert max(abs(n["offset"]["d1"]) for n in table["nodes"]) > 0.05  # the model matters
    assert table["grid"]["z"] == {"start": 370.0, "stop": 430.0, "step": 30.0, "count": 3}
    assert "z slowest" in table["order"]
    assert "corrected = nominal + offset" in table["convention"]


def test_provenance(robot, cal):
    table = co.compensation_table(robot, cal, [[400.0, 0.0, 0.0]], pose_ids=["H"],
                                  source="poses.csv")
    assert table["robot"] == {"name": "demo", "file": "robot.yaml", "sha256": robot.sha256}
    with open(cal.source, "rb") as fh:
        sha = hashlib.sha256(fh.read()).hexdigest()
    assert table["calibration"]["sha256"] == sha
    assert table["calibration"]["file"] == "cal.yaml"
    created = dt.datetime.fromisoformat(table["created"])
    assert created.utcoffset() == dt.timedelta(0)
    assert table["units"] == {"length": "mm", "angle": "deg"}
    assert table["poses"] == {"source": "poses.csv", "count": 1}
    assert table["nodes"][0]["pose_id"] == "H"
    assert "prrucal_version" in table


def test_unreachable_listed_with_reason(robot, cal):
    zab = np.array([[400.0, 0.0, 0.0], [1000.0, 0.0, 0.0], [400.0, 5.0, -5.0]])
    table = co.compensation_table(robot, cal, zab, pose_ids=["a", "far", "c"], source="p")
    assert [n["pose_id"] for n in table["nodes"]] == ["a", "c"]
    assert [n["index"] for n in table["nodes"]] == [0, 2]
    (bad,) = table["unreachable"]
    assert bad["pose_id"] == "far" and bad["index"] == 1 and bad["z"] == 1000.0
    assert "nominal IK" in bad["reason"] and "calibrated IK" in bad["reason"]
    assert table["counts"]["unreachable"] == 1 and table["counts"]["outside_limits"] == 1


def test_dumps_round_trip(robot, cal):
    zab = np.array([[400.0, 0.0, 0.0], [1000.0, 0.0, 0.0], [380.0, 1e-5, -2.5]])
    table = co.compensation_table(robot, cal, zab, pose_ids=["0:07 'x'", "far", "007"],
                                  source="poses.csv")
    text = co.dumps(table)
    assert yaml.safe_load(text) == table
    assert yaml.safe_load(co.dumps({**table, "nodes": []}))["nodes"] == []


def test_bad_nodes(robot, cal):
    with pytest.raises(PrrucalError, match="z, alpha, beta"):
        co.compensation_table(robot, cal, np.zeros((2, 2)))
    with pytest.raises(PrrucalError, match="pose ids"):
        co.compensation_table(robot, cal, np.zeros((2, 3)), pose_ids=["a"])


# ---------------------------------------------------------------- on the machine


def test_corrected_setpoints_drive_the_machine_to_the_commanded_pose(robot, tmp_path):
    """Identify a simulated machine (noise-free), compensate, command it: the pose is right."""
    rng = np.random.default_rng(11)
    machine = make_machine(robot, rng)
    nominal = kin.Model.nominal(robot)
    d = kin.inverse(nominal, *reference_poses(robot, 40, seed=4).T).d
    ids = [f"P{i:03d}" for i in range(len(d))]
    tr = simulate_tracker(robot, machine, d, ids, rng, noise_mm=0.0)
    sp = pd.DataFrame(d, columns=["d1", "d2", "d3"]).assign(pose_id=ids)
    result = identify(robot, from_table(tr.merge(sp, on="pose_id", how="left"), robot),
                      "complete", "ls")
    path = tmp_path / "cal.yaml"
    write_text(path, calmod.dumps(result, robot, "sim.csv"))
    cal = calmod.load_calibration(path, robot)

    g = co.parse_grid("z=370:430:30,alpha=-10:10:10,beta=-10:10:10")
    table = yaml.safe_load(co.dumps(co.compensation_table(robot, cal, co.grid_nodes(g), grid=g)))
    assert len(table["nodes"]) == 27
    nodes = table["nodes"]
    cmd = np.array([[n["z"], np.radians(n["alpha"]), np.radians(n["beta"])] for n in nodes])
    para = np.array([[n["parasitic"]["x"], n["parasitic"]["y"],
                      np.radians(n["parasitic"]["gamma"])] for n in nodes])

    def reached(key: str) -> np.ndarray:
        setp = np.array([[n[key][f"d{i}"] for i in (1, 2, 3)] for n in nodes])
        T, ok = machine.forward(setp)
        assert ok.all()
        angles = np.array([kin.pose_coords(T)[:, 3:]]).reshape(-1, 3)
        return np.column_stack([T[:, :3, 3], angles])

    got = reached("corrected")
    np.testing.assert_allclose(got[:, 2:5], cmd, atol=1e-7)
    np.testing.assert_allclose(got[:, [0, 1, 5]], para, atol=1e-7)
    raw = reached("nominal")
    assert np.abs(raw[:, 2] - cmd[:, 0]).max() > 0.1  # uncompensated: visibly off
    assert table["calibration"]["sha256"] == hashlib.sha256(path.read_bytes()).hexdigest()
