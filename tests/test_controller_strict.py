"""The compensation table reader is what the controller runs (issue 20 item 1): every
alteration of a table that changes what ik --compensation would command is refused at its
line, and what it commands is within the table's stated interpolation errors."""

from __future__ import annotations

import re

import numpy as np
import pandas as pd
import pytest

from prrucal.deliver import compensate as co
from prrucal.deliver import controller
from prrucal.errors import PrrucalError
from prrucal.fit.calibration import Calibration
from prrucal.measurement.registration import Registration
from prrucal.model import kinematics as kin

GRID = "z=370:430:30,alpha=-10:10:10,beta=-10:10:10"


@pytest.fixture(scope="module")
def cal(sample_robot):
    rng = np.random.default_rng(8)
    model = kin.Model.nominal(sample_robot)
    angle = np.array([p.is_angle for p in model.catalogue])
    dev = rng.normal(0, 1, angle.size) * np.where(angle, 5e-4, 0.05)  # mm, rad
    return Calibration(model=model.with_deviation(dev), registration=Registration(
        np.eye(3), np.zeros(3), False), kind="complete", source="cal.yaml",
        data={"created": "2024-01-01T00:00:00+00:00"})


@pytest.fixture(scope="module")
def table(sample_robot, cal):
    return co.grid_table(sample_robot, cal, co.parse_grid(GRID))


@pytest.fixture
def yaml_file(table, tmp_path):
    path = tmp_path / "comp.yaml"
    path.write_text(co.dumps(table))
    return path


@pytest.fixture
def csv_file(table, tmp_path):
    path = tmp_path / "comp.csv"
    path.write_text(co.dumps_csv(table))
    return path


def refused(path, robot, match: str = "") -> PrrucalError:
    with pytest.raises(PrrucalError) as info:
        controller.load_compensation(str(path), robot)
    assert match in str(info.value), str(info.value)
    return info.value


def edit(path, old: str, new: str, count: int = 1) -> None:
    text = path.read_text()
    assert old in text, old
    path.write_text(text.replace(old, new, count))


def first_offset(path) -> str:
    return re.search(r"offset: \{d1: ([-0-9.e]+)", path.read_text())[1]


# ---------------------------------------------------------------- YAML


def test_the_written_tables_load(sample_robot, yaml_file, csv_file):
    a = controller.load_compensation(str(yaml_file), sample_robot)
    b = controller.load_compensation(str(csv_file), sample_robot)
    np.testing.assert_array_equal(a.table.values, b.table.values)


@pytest.mark.parametrize("new", ["1000000.0", "1.0e+308", "'12.5'", "12_000.5", "0x1F",
                                 "true", "１２.５", ".nan", "null"])
def test_a_number_that_is_not_a_plain_decimal_is_refused(sample_robot, yaml_file, new):
    edit(yaml_file, f"offset: {{d1: {first_offset(yaml_file)}", f"offset: {{d1: {new}")
    err = refused(yaml_file, sample_robot)
    assert err.line is not None


def test_without_its_checksum_a_changed_offset_is_still_refused(sample_robot, yaml_file):
    text = re.sub(r"nodes_sha256: \w+\n", "", yaml_file.read_text())
    yaml_file.write_text(text)
    controller.load_compensation(str(yaml_file), sample_robot)  # an older table: accepted
    old = first_offset(yaml_file)
    edit(yaml_file, f"offset: {{d1: {old}", f"offset: {{d1: {float(old) + 1.0!r}")
    refused(yaml_file, sample_robot, "corrected − nominal")


def test_an_edited_node_is_refused_by_the_checksum(sample_robot, yaml_file):
    text = yaml_file.read_text()
    x = re.search(r"parasitic: \{x: ([-0-9.e]+)", text)[1]
    yaml_file.write_text(text.replace(f"x: {x}", f"x: {float(x) + 1e-6!r}", 1))
    refused(yaml_file, sample_robot, "nodes_sha256 differs")


@pytest.mark.parametrize(("old", "new", "match"), [
    ("z: {start: 370.0", "z: {start: 371.0", "is not stop"),
    ("step: 30.0", "step: 31.0", "is not stop"),
    ("step: 30.0", "step: 0.0", "is not stop"),
    ("step: 30.0", "step: -30.0", "is not stop"),
    ("count: 3}", "count: 4}", "is not stop"),
    ("units: {length: mm", "units: {length: m", "units must be"),
])
def test_a_header_that_disagrees_is_refused(sample_robot, yaml_file, old, new, match):
    edit(yaml_file, old, new)
    refused(yaml_file, sample_robot, match)


def test_a_shifted_grid_is_refused(sample_robot, yaml_file):
    """start and stop both shifted by 1 mm: a consistent header, but not the nodes' z."""
    text = yaml_file.read_text()
    text = text.replace("z: {start: 370.0, stop: 430.0", "z: {start: 371.0, stop: 431.0")
    yaml_file.write_text(re.sub(r"nodes_sha256: \w+\n", "", text))
    refused(yaml_file, sample_robot, "the grid says 371")


def test_nodes_moved_duplicated_or_missing_are_refused(sample_robot, yaml_file, tmp_path):
    text = re.sub(r"nodes_sha256: \w+\n", "", yaml_file.read_text())
    moved = text.replace("- index: 1\n  z: 370.0", "- index: 1\n  z: 371.0", 1)
    (tmp_path / "a.yaml").write_text(moved)
    refused(tmp_path / "a.yaml", sample_robot, "node 1 has z")
    swapped = text.replace("- index: 1\n", "- index: 0\n", 1)
    (tmp_path / "b.yaml").write_text(swapped)
    refused(tmp_path / "b.yaml", sample_robot, "node 0 is listed twice")
    start = text.index("- index: 1\n")
    cut = text[:start] + text[text.index("- index: 2\n"):]
    (tmp_path / "c.yaml").write_text(cut)
    refused(tmp_path / "c.yaml", sample_robot, "node 1 is missing")


def test_a_duplicated_nodes_key_or_nodes_as_a_mapping_are_refused(sample_robot, yaml_file,
                                                                   tmp_path):
    text = re.sub(r"nodes_sha256: \w+\n", "", yaml_file.read_text())
    nodes = text[text.index("\nnodes:"):text.index("\nunreachable:")]
    (tmp_path / "a.yaml").write_text(text.replace("\nunreachable:", nodes + "\nunreachable:"))
    refused(tmp_path / "a.yaml", sample_robot, "duplicate key 'nodes'")
    (tmp_path / "b.yaml").write_text(text[:text.index("\nnodes:")] + "\nnodes: {a: 1}\n"
                                     "unreachable: []\n")
    refused(tmp_path / "b.yaml", sample_robot, "'nodes' must be a list")


def test_a_yaml_alias_in_the_table_is_expanded_within_budget(sample_robot, tmp_path):
    bomb = "format: prrucal-compensation/1\na: &a [1, 1, 1, 1, 1, 1, 1, 1, 1, 1]\n"
    for k in range(1, 9):
        bomb += f"a{k}: &a{k} [{', '.join([f'*a{k - 1}' if k > 1 else '*a'] * 10)}]\n"
    (tmp_path / "b.yaml").write_text(bomb)
    refused(tmp_path / "b.yaml", sample_robot, "alias")


def test_corrected_setpoints_beyond_the_actuator_limits_are_refused(sample_robot, yaml_file):
    """corrected and offset both moved 1000 mm (consistent), checksum removed: the limits."""
    text = re.sub(r"nodes_sha256: \w+\n", "", yaml_file.read_text())
    m = re.search(r"corrected: \{d1: ([-0-9.e]+)(.*\n  offset: \{d1: )([-0-9.e]+)", text)
    text = text.replace(m[0], f"corrected: {{d1: {float(m[1]) + 1000!r}{m[2]}"
                              f"{float(m[3]) + 1000!r}", 1)
    yaml_file.write_text(text)
    refused(yaml_file, sample_robot, "beyond limits.actuator")


def test_a_table_for_another_robot_is_refused(other_robot, yaml_file):
    refused(yaml_file, other_robot, "another robot.yaml")


# ---------------------------------------------------------------- CSV


def csv_lines(path) -> list[str]:
    return path.read_text().splitlines()


@pytest.mark.parametrize("mutate", [
    lambda f: [*f, "9"],                       # an extra field
    lambda f: f[:-1],                          # a missing field
    lambda f: [*f[:7], "1_0", *f[8:]],         # nominal_d1 with an underscore
    lambda f: [*f[:7], "nan", *f[8:]],
    lambda f: [*f[:7], "１２", *f[8:]],        # full-width digits
    lambda f: [*f[:1], str(float(f[1]) + 1.0), *f[2:]],  # z moved
    lambda f: [*f[:4], "yes", *f[5:]],         # reachable not true/false
])
def test_a_bad_csv_row_is_refused_at_its_line(sample_robot, csv_file, mutate):
    lines = csv_lines(csv_file)
    lines[3] = ",".join(mutate(lines[3].split(",")))  # the node of index 2, file line 4
    csv_file.write_text("\n".join(lines) + "\n")
    err = refused(csv_file, sample_robot)
    assert err.line in (1, 4) or "not evenly spaced" in str(err), str(err)


def test_a_shifted_csv_grid_is_refused_by_the_nominal_setpoints(sample_robot, csv_file):
    """Every z moved by 1 mm: an evenly spaced grid, but not this robot's nominal IK."""
    lines = csv_lines(csv_file)
    rows = [line.split(",") for line in lines[1:]]
    for r in rows:
        r[1] = repr(float(r[1]) + 1.0)
    csv_file.write_text("\n".join([lines[0]] + [",".join(r) for r in rows]) + "\n")
    refused(csv_file, sample_robot, "nominal IK")


def test_a_duplicated_csv_row_is_refused(sample_robot, csv_file):
    lines = csv_lines(csv_file)
    csv_file.write_text("\n".join([*lines[:3], lines[2], *lines[4:]]) + "\n")
    refused(csv_file, sample_robot, "listed twice")


# ---------------------------------------------------------------- what it commands


def test_status_comes_from_the_corrected_setpoints(sample_robot):
    zab = np.array([[400.0, 0.0, 0.0], [400.0, 0.0, 0.0], [1000.0, 0.0, 0.0]])
    nominal = kin.inverse(kin.Model.nominal(sample_robot), zab[:, 0], zab[:, 1], zab[:, 2])
    d = nominal.d.copy()
    d[1, 0] = sample_robot.actuator_limits[1] + 0.01
    status = controller.controller_status(sample_robot, nominal, zab, d)
    assert status.tolist()[:2] == ["ok", "actuator_limit"]
    assert status[2] == nominal.status[2] != "ok"


def test_parasitic_motion_within_the_stated_error(sample_robot, cal, table, yaml_file):
    """Random poses in the grid: the controller's x, y, γ against the calibrated model, within
    twice the stated max (the statement samples ~1000 points); interpolating x, y, γ
    themselves, as before, is far outside it."""
    comp = controller.load_compensation(str(yaml_file), sample_robot)
    rng = np.random.default_rng(3)
    zab = np.column_stack([rng.uniform(370, 430, 400), rng.uniform(-10, 10, 400),
                           rng.uniform(-10, 10, 400)])
    poses = pd.DataFrame({"pose_id": [f"P{k}" for k in range(400)], "z": zab[:, 0],
                          "alpha": zab[:, 1], "beta": zab[:, 2]})
    out = controller.interpolated_table(sample_robot, comp, poses)
    exact = kin.inverse(cal.model, zab[:, 0], *np.radians(zab[:, 1:]).T).coords
    exact = np.column_stack([exact[:, :2], np.degrees(exact[:, 5])])
    error = np.abs(out[["x", "y", "gamma"]].to_numpy() - exact)
    par = table["interpolation"]["parasitic"]
    assert error[:, :2].max() <= 2 * par["length"]["max"]
    assert error[:, 2].max() <= 2 * par["angle"]["max"]
    stated = max(par["length"]["max"], par["angle"]["max"])
    nodes = co.grid_nodes(co.parse_grid(GRID))
    at_nodes = kin.inverse(cal.model, nodes[:, 0], *np.radians(nodes[:, 1:]).T).coords
    values = np.column_stack([at_nodes[:, :2], np.degrees(at_nodes[:, 5])])
    linear = comp.table.__class__(comp.table.axes, values.reshape(3, 3, 3, 3))(zab)
    assert np.abs(linear - exact).max() > 10 * stated
