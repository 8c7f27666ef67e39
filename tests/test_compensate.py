"""prrucal.deliver.compensate: grid parsing, the compensation table, and driving it on a machine."""

from __future__ import annotations

import csv
import datetime as dt
import hashlib
import io

import numpy as np
import pandas as pd
import pytest
import yaml
from helpers_cli import SAMPLE, error_line, ok, run
from scipy.interpolate import RegularGridInterpolator

from prrucal.deliver import compensate as co
from prrucal.deliver import controller
from prrucal.deliver.interpolation import TableGrid
from prrucal.errors import PrrucalError
from prrucal.fit import calibration as calmod
from prrucal.fit.calibration import Calibration
from prrucal.fit.identifiability import reference_poses
from prrucal.fit.identify import identify
from prrucal.io import write_text
from prrucal.measurement.measurements import from_table
from prrucal.measurement.registration import Registration
from prrucal.model import kinematics as kin
from prrucal.model.robot import load_robot, sample_robot_path
from prrucal.virtual.simulate import make_machine, simulate_tracker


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
    loaded = yaml.safe_load(text)
    body = text[text.index("\nnodes:") + 1:]
    assert loaded.pop("nodes_sha256") == hashlib.sha256(body.encode()).hexdigest()
    assert loaded == table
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

    # the held parameters are absorbed by the estimated ones only to first order: on these
    # noise-free data the fit leaves ~0.03 µm RMS, so the pose is right to ~0.1 µm, ~1 µrad
    got = reached("corrected")
    np.testing.assert_allclose(got[:, 2], cmd[:, 0], atol=1e-3)
    np.testing.assert_allclose(got[:, 3:5], cmd[:, 1:], atol=1e-5)
    np.testing.assert_allclose(got[:, :2], para[:, :2], atol=1e-3)
    np.testing.assert_allclose(got[:, 5], para[:, 2], atol=1e-5)
    raw = reached("nominal")
    assert np.abs(raw[:, 2] - cmd[:, 0]).max() > 0.1  # uncompensated: visibly off
    assert table["calibration"]["sha256"] == hashlib.sha256(path.read_bytes()).hexdigest()


# ---------------------------------------------------------------- trilinear look-up


def test_trilinear_matches_scipy_and_reproduces_linear_functions():
    rng = np.random.default_rng(3)
    axes = (np.array([360.0, 380.0, 430.0]), np.array([-10.0, 0.0, 5.0, 10.0]),
            np.array([-8.0, 8.0]))
    values = rng.normal(size=(3, 4, 2, 2))
    table = TableGrid(axes, values)
    pts = np.column_stack([rng.uniform(a[0], a[-1], 300) for a in axes])
    reference = RegularGridInterpolator(axes, values)(pts)
    np.testing.assert_allclose(table(pts), reference, rtol=0, atol=1e-12)
    nodes = co.grid_nodes(dict(zip(co.AXES, axes)))
    np.testing.assert_array_equal(table(nodes), values.reshape(-1, 2))
    coef = np.array([0.3, -2.0, 0.7])
    linear = TableGrid(axes, (nodes @ coef).reshape(3, 4, 2, 1))
    np.testing.assert_allclose(linear(pts)[:, 0], pts @ coef, atol=1e-10)


def test_trilinear_outside_and_holes():
    axes = (np.array([0.0, 1.0, 2.0]), np.array([0.0, 1.0]), np.array([5.0]))
    values = np.arange(6, dtype=float).reshape(3, 2, 1, 1)
    values[2, 1, 0, 0] = np.nan  # a node without a value spoils only the cells it belongs to
    table = TableGrid(axes, values)
    got = table(np.array([[0.5, 0.5, 5.0], [1.5, 0.5, 5.0], [1.0, 0.5, 5.0], [2.5, 0.5, 5.0],
                          [0.5, 0.5, 5.1], [2.0, 0.0, 5.0]]))[:, 0]
    assert got[0] == pytest.approx((0 + 1 + 2 + 3) / 4)
    assert np.isnan(got[1])                      # cell with the hole
    assert got[2] == pytest.approx((2 + 3) / 2)  # on the face, the hole has weight 0
    assert np.isnan(got[3]) and np.isnan(got[4])  # outside z; beta is a single value
    assert got[5] == 4.0
    assert table.inside(np.array([[2.0, 1.0, 5.0], [2.1, 1.0, 5.0]])).tolist() == [True, False]


# ---------------------------------------------------------------- interpolation error


def exact_offsets(robot, model, zab):
    args = (zab[:, 0], np.radians(zab[:, 1]), np.radians(zab[:, 2]))
    return kin.inverse(model, *args).d - kin.inverse(kin.Model.nominal(robot), *args).d


def node_offsets(table):
    """Node offsets (n_z, n_α, n_β, 3) from the written nodes, and the axes from the header."""
    g = table["grid"]
    axes = tuple(np.linspace(g[a]["start"], g[a]["stop"], g[a]["count"]) for a in co.AXES)
    values = np.full((len(table["nodes"]) + len(table["unreachable"]), 3), np.nan)
    for n in table["nodes"]:
        values[n["index"]] = [n["offset"][f"d{i}"] for i in (1, 2, 3)]
    return axes, values.reshape(*(a.size for a in axes), 3)


def independent_error(robot, cal, table, n=600, seed=5):
    """Max |interpolated − exact offset| at random poses in the grid (scipy's interpolator)."""
    axes, values = node_offsets(table)
    rng = np.random.default_rng(seed)
    zab = np.column_stack([rng.uniform(a[0], a[-1], n) for a in axes])
    e = RegularGridInterpolator(axes, values)(zab) - exact_offsets(robot, cal.model, zab)
    return float(np.abs(e).max()), float(np.sqrt(np.mean(e**2)))


@pytest.mark.parametrize("spec", ["z=370:430:30,alpha=-10:10:10,beta=-10:10:10",
                                  "z=360:440:20,alpha=-15:15:5,beta=-15:15:7.5"])
def test_stated_interpolation_error_agrees_with_brute_force(robot, cal, spec):
    table = yaml.safe_load(co.dumps(co.grid_table(robot, cal, co.parse_grid(spec))))
    check = table["interpolation"]
    assert check["method"] == "trilinear" and check["points"] > 500
    worst, rms = independent_error(robot, cal, table)
    assert worst > 1e-5  # the grid is coarse enough to matter
    assert 0.5 <= check["max"] / worst <= 2.0
    assert 0.5 <= check["rms"] / rms <= 2.0


def test_max_interpolation_error_refines_until_it_holds(robot, cal):
    start = co.parse_grid("z=370:430:30,alpha=-10:10:10,beta=-10:10:10")
    table = yaml.safe_load(co.dumps(co.grid_table(robot, cal, start, max_error=0.001)))
    check, g = table["interpolation"], table["grid"]
    assert check["max"] <= 0.001 and check["tolerance"] == 0.001
    assert check["refined_from"] == {"z": 30.0, "alpha": 10.0, "beta": 10.0}
    steps = [g[a]["step"] for a in co.AXES]
    assert steps != [30.0, 10.0, 10.0] and all(s in (30.0, 15.0, 10.0, 5.0, 2.5) for s in steps)
    for a in co.AXES:  # the header's steps are the nodes' spacing, ends unchanged
        values = sorted({n[a] for n in table["nodes"]})
        assert np.diff(values) == pytest.approx(g[a]["step"])
        assert (values[0], values[-1]) == (start[a][0], start[a][-1])
    worst, _ = independent_error(robot, cal, table, n=1500, seed=8)
    assert worst <= 0.0015


def test_refinement_halves_the_axis_that_helps_most(robot, cal):
    grid = co.parse_grid("z=370:430:30,alpha=-10:10:10,beta=-10:10:10")
    check = co.refine(robot, cal, grid)[2]
    gains = {}
    for a in co.AXES:
        finer = co.halve(grid, a)
        gains[a] = independent_error(robot, cal, co.compensation_table(
            robot, cal, co.grid_nodes(finer), grid=finer), n=400)[0]
    assert max(check["along"], key=check["along"].get) == min(gains, key=gains.get)


def test_unreachable_tolerance_is_an_error(robot, cal, monkeypatch):
    monkeypatch.setattr(co, "MAX_NODES", 400)
    with pytest.raises(PrrucalError, match="not reached within 400 nodes"):
        co.grid_table(robot, cal, co.parse_grid("z=400,alpha=-10:10:10,beta=-10:10:10"),
                      max_error=1e-9)


def test_nodes_outside_the_limits_are_marked(robot, cal):
    g = co.parse_grid("z=340:440:50,alpha=-20:20:10,beta=0")
    table = co.grid_table(robot, cal, g)
    lo, hi = robot.z_limits
    tilt = np.degrees(robot.tilt)
    for n in table["nodes"] + table["unreachable"]:
        expected = not (lo <= n["z"] <= hi and abs(n["alpha"]) <= tilt)
        assert n["outside_limits"] is expected
    assert table["counts"]["outside_limits"] == sum(
        n["outside_limits"] for n in table["nodes"] + table["unreachable"]) == 9
    assert "9 outside the robot's limits" in co.summary_lines(table)[0]


# ---------------------------------------------------------------- CSV and the CLI


def test_csv_rows_equal_the_yaml_nodes(robot, cal):
    zab = np.array([[400.0, 0.0, 0.0], [1000.0, 0.0, 0.0], [380.0, 5.0, -2.5]])
    table = co.compensation_table(robot, cal, zab, pose_ids=["a,b", "far", "007"], source="p")
    rows = list(csv.DictReader(io.StringIO(co.dumps_csv(table))))
    doc = yaml.safe_load(co.dumps(table))
    assert [r["pose_id"] for r in rows] == ["a,b", "far", "007"]
    for node in doc["nodes"]:
        row = rows[node["index"]]
        assert row["reachable"] == "true" and row["reason"] == ""
        assert row["outside_limits"] == str(node["outside_limits"]).lower()
        for key in ("z", "alpha", "beta"):
            assert float(row[key]) == node[key]
        for group in ("nominal", "corrected", "offset"):
            for i in (1, 2, 3):
                assert float(row[f"{group}_d{i}"]) == node[group][f"d{i}"]
        for key in ("x", "y", "gamma"):
            assert float(row[key]) == node["parasitic"][key]
    (far,) = doc["unreachable"]
    assert rows[1]["reachable"] == "false" and rows[1]["reason"] == far["reason"]
    assert rows[1]["offset_d1"] == ""


@pytest.mark.parametrize("fmt, output, expected", [
    (None, None, "yaml"), (None, "t.csv", "csv"), (None, "t.YAML", "yaml"),
    ("csv", None, "csv"), ("csv", "-", "csv"), ("csv", "t.txt", "csv"), ("yaml", "t.yml", "yaml"),
    ("csv", "t.yaml", "contradicts"), ("yaml", "t.csv", "contradicts"), ("json", None, "yaml or"),
])
def test_output_format(fmt, output, expected):
    if expected in ("yaml", "csv"):
        assert co.output_format(fmt, output) == expected
    else:
        with pytest.raises(PrrucalError, match=expected):
            co.output_format(fmt, output)


@pytest.fixture
def files(robot, cal, tmp_path):
    """A calibration file of the deviated model and a grid compensation in CSV and YAML."""
    path = tmp_path / "cal.yaml"
    path.write_text(yaml.safe_dump({
        "format": calmod.FORMAT, "robot": {"sha256": robot.sha256}, "model": "complete",
        "registration": {"R": np.eye(3).tolist(), "t": [0.0, 0.0, 0.0]},
        "parameters": [{"name": p.name, "deviation": float(np.degrees(v) if p.unit == "rad"
                                                           else v)}
                       for p, v in zip(cal.model.catalogue, cal.model.deviation)]}))
    return path


def test_cli_compensate_csv_and_ik_compensation(robot, files, tmp_path):
    R = ("--robot", SAMPLE, "-c", files)
    grid = "z=360:440:40,alpha=-15:15:7.5,beta=-15:15:7.5"
    res = ok(run("compensate", *R, "--grid", grid, "-o", tmp_path / "comp.yaml"))
    assert "outside the robot's limits" in res.stderr and "interpolation error" in res.stderr
    ok(run("compensate", *R, "--grid", grid, "-o", tmp_path / "comp.csv"))
    table = yaml.safe_load((tmp_path / "comp.yaml").read_text())
    flat = pd.read_csv(tmp_path / "comp.csv")
    assert len(flat) == len(table["nodes"]) == table["counts"]["nodes"]
    assert flat["offset_d2"].tolist() == [n["offset"]["d2"] for n in table["nodes"]]
    bad = error_line(run("compensate", *R, "--grid", grid, "--format", "csv",
                         "-o", tmp_path / "x.yaml"), 2)
    assert "contradicts" in bad and not (tmp_path / "x.yaml").exists()

    rng = np.random.default_rng(2)
    zab = np.column_stack([rng.uniform(360, 440, 40), rng.uniform(-15, 15, (40, 2))])
    poses = pd.DataFrame(zab, columns=["z", "alpha", "beta"]).assign(
        pose_id=[f"P{i}" for i in range(40)], set="x")
    poses[["pose_id", "z", "alpha", "beta", "set"]].to_csv(tmp_path / "p.csv", index=False)
    res = ok(run("ik", "--robot", SAMPLE, "--compensation", tmp_path / "comp.yaml",
                 tmp_path / "p.csv", "-o", tmp_path / "out.csv"))
    out = pd.read_csv(tmp_path / "out.csv")
    axes, offsets = node_offsets(table)
    nominal = kin.inverse(kin.Model.nominal(robot), zab[:, 0], *np.radians(zab[:, 1:]).T)
    expected = nominal.d + RegularGridInterpolator(axes, offsets)(zab)
    np.testing.assert_allclose(out[["d1", "d2", "d3"]].to_numpy(), expected, atol=1e-9)
    assert out["set"].tolist() == ["x"] * 40
    ok(run("ik", "--robot", SAMPLE, "--compensation", tmp_path / "comp.csv",
           tmp_path / "p.csv", "-o", tmp_path / "out2.csv"))  # the flat table: the same
    assert (tmp_path / "out2.csv").read_text() == (tmp_path / "out.csv").read_text()
    exact = kin.inverse(load_calibration_model(robot, files), *nominal.coords[:, 2:5].T).d
    assert np.abs(out[["d1", "d2", "d3"]].to_numpy() - exact).max() < 0.02  # a coarse table

    poses.loc[7, "z"] = 445.0
    poses[["pose_id", "z", "alpha", "beta"]].to_csv(tmp_path / "p.csv", index=False)
    line = error_line(run("ik", "--robot", SAMPLE, "--compensation", tmp_path / "comp.yaml",
                          tmp_path / "p.csv"))
    assert "p.csv:9:" in line and "P7" in line and "outside the grid" in line


def load_calibration_model(robot, path):
    return calmod.load_calibration(path, robot).model


def test_the_controller_reproduces_the_nodes(robot, cal, tmp_path):
    """At the nodes the look-up returns the table's corrected setpoints (a step of 10/3°)."""
    g = co.parse_grid("z=370:430:60,alpha=-10:10:3.3333333333333335,beta=-5:5:5")
    table = co.grid_table(robot, cal, g)
    path = tmp_path / "c.yaml"
    path.write_text(co.dumps(table))
    nodes = table["nodes"]
    poses = pd.DataFrame({"pose_id": [f"N{n['index']}" for n in nodes],
                          "z": [n["z"] for n in nodes], "alpha": [n["alpha"] for n in nodes],
                          "beta": [n["beta"] for n in nodes]})
    out = controller.interpolated_table(robot, controller.load_compensation(str(path), robot),
                                      poses)
    corrected = np.array([[n["corrected"][f"d{i}"] for i in (1, 2, 3)] for n in nodes])
    np.testing.assert_allclose(out[["d1", "d2", "d3"]].to_numpy(), corrected, atol=1e-9)
    gamma = np.array([n["parasitic"]["gamma"] for n in nodes])
    np.testing.assert_allclose(out["gamma"].to_numpy(), gamma, atol=1e-9)


def test_cli_refusals_are_one_line(files, tmp_path):
    R = ("--robot", SAMPLE, "-c", files)
    (tmp_path / "p.csv").write_text("pose_id,z,alpha,beta\nA,400,0,0\nB,410,5,-5\n")
    ok(run("compensate", *R, tmp_path / "p.csv", "-o", tmp_path / "poses.yaml"))
    line = error_line(run("ik", "--robot", SAMPLE, "--compensation", tmp_path / "poses.yaml",
                          tmp_path / "p.csv"))
    assert "list of poses" in line and "poses.yaml" in line
    line = error_line(run("compensate", *R, tmp_path / "p.csv",
                          "--max-interpolation-error", "0.001"), 2)
    assert "--max-interpolation-error needs a grid" in line
    line = error_line(run("ik", *R, "--compensation", tmp_path / "poses.yaml",
                          tmp_path / "p.csv"))
    assert "not both" in line


def test_a_grid_in_metres_or_with_unreachable_nodes_is_refused(robot, files, tmp_path):
    """Nothing reachable: refused even with --allow-unreachable, the unit named; some nodes
    unreachable: refused with where, unless --allow-unreachable."""
    R = ("--robot", SAMPLE, "-c", files)
    out = tmp_path / "comp.yaml"
    for extra in ((), ("--allow-unreachable",)):
        line = error_line(run("compensate", *R, "--grid", "z=0.45:0.56:0.05,alpha=-10:10:10,"
                              "beta=-10:10:10", *extra, "-o", out))
        assert "no node is reachable: 27 of 27" in line and "look like metres" in line
        assert not out.exists()
    grid = "z=400:1000:600,alpha=0,beta=0"  # z = 1000 mm is far out of reach
    line = error_line(run("compensate", *R, "--grid", grid, "-o", out))
    assert "1 of 2 node(s) unreachable (z 1000..1000" in line and "--allow-unreachable" in line
    assert not out.exists()
    ok(run("compensate", *R, "--grid", grid, "--allow-unreachable", "-o", out))
    table = yaml.safe_load(out.read_text())
    assert [n["z"] for n in table["unreachable"]] == [1000.0]


# ---------------------------------------------------------------- coverage


def test_the_default_grid_spans_the_limits_in_bounded_steps(robot):
    grid = co.default_grid(robot)
    tilt = np.degrees(robot.tilt)
    for axis, (lo, hi) in (("z", robot.z_limits), ("alpha", (-tilt, tilt)),
                           ("beta", (-tilt, tilt))):
        v = grid[axis]
        assert v[0] == pytest.approx(lo) and v[-1] == pytest.approx(hi)
        step = np.diff(v)
        assert np.allclose(step, step[0]) and step[0] <= co.DEFAULT_STEPS[axis] + 1e-9
        assert step[0] > co.DEFAULT_STEPS[axis] / 2  # not finer than needed
    assert co.coverage(robot, grid)["limits_percent"] == pytest.approx(100.0)


def test_coverage_is_the_share_of_the_limits_box_and_of_the_poses(robot):
    """The sample robot: z 360..440 mm, |α|, |β| ≤ 15°; a grid over z 370..430 and ±10°
    covers 60/80 · 20/30 · 20/30 of that box; poses count by where they lie."""
    grid = co.parse_grid("z=370:430:30,alpha=-10:10:10,beta=-10:10:10")
    poses = np.array([[400.0, 0.0, 0.0], [430.0, 10.0, -10.0], [440.0, 0.0, 0.0],
                      [400.0, 12.0, 0.0]])
    cov = co.coverage(robot, grid, poses)
    assert cov["limits_percent"] == pytest.approx(100 * (60 / 80) * (20 / 30) ** 2)
    assert cov["axes"]["z"]["percent"] == pytest.approx(75.0)
    assert cov["poses"] == {"inside": 2, "of": 4}
    lines = co.coverage_lines(cov)
    assert lines[0].startswith("the grid covers 33 % of the robot's limits")
    assert lines[1] == "2 of 4 planned poses inside the grid: the controller cannot look up " \
                       "the other 2"
    wider = co.parse_grid("z=300:500:100,alpha=-20:20:20,beta=-20:20:20")
    assert co.coverage(robot, wider)["limits_percent"] == pytest.approx(100.0)  # clipped


def test_cli_compensate_defaults_to_the_limits_and_warns_on_a_partial_grid(files, tmp_path):
    R = ("--robot", SAMPLE, "-c", files)
    (tmp_path / "p.csv").write_text("pose_id,z,alpha,beta\nA,400,0,0\nB,440,15,-15\n")
    res = ok(run("compensate", *R, "--planned", tmp_path / "p.csv", "-o", tmp_path / "a.yaml"))
    table = yaml.safe_load((tmp_path / "a.yaml").read_text())
    assert table["coverage"]["limits_percent"] == pytest.approx(100.0)
    assert table["coverage"]["poses"] == {"inside": 2, "of": 2}
    assert "warning" not in res.stderr and "2 of 2 planned poses inside the grid" in res.stderr
    ok(run("ik", "--robot", SAMPLE, "--compensation", tmp_path / "a.yaml", tmp_path / "p.csv"))
    res = ok(run("compensate", *R, "--grid", "z=370:430:30,alpha=-10:10:10,beta=-10:10:10",
                 "--planned", tmp_path / "p.csv", "-o", tmp_path / "b.yaml"))
    assert "warning: the grid covers 33 % of the robot's limits" in res.stderr
    assert "warning: 1 of 2 planned poses inside the grid" in res.stderr
    line = error_line(run("compensate", *R, tmp_path / "p.csv", "--planned", tmp_path / "p.csv"),
                      2)
    assert "not both" in line
