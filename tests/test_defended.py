"""The defects of a hostile fuzz, replayed: every one refused with exit 1 (bad file) or 2 (bad
option) and one ``prrucal: error:`` line naming the file or the option, quickly, no input
changed (docs/trust.md: numbers, bounded reads, options)."""

from __future__ import annotations

import os
import re
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from helpers_cli import calibrated_folder, error_line, ok, run, run_main

from prrucal.io import MAX_LINES_ENV
from prrucal.options import safe_pattern

R = ("-r", "robot.yaml")


@pytest.fixture(scope="module")
def folder(tmp_path_factory) -> Path:
    f = calibrated_folder(tmp_path_factory.mktemp("defended"), delivered=True)
    rng = np.random.default_rng(7)  # a static run: two SMRs shot 15 times each
    shots = np.repeat([[1500.0, 200.0, 300.0], [2500.0, -400.0, 100.0]], 15, axis=0)
    shots += rng.normal(0.0, 0.01, shots.shape)
    (f / "static.csv").write_text("X,Y,Z\n" + "".join(f"{x:.5f},{y:.5f},{z:.5f}\n"
                                                      for x, y, z in shots))
    return f


def snapshot(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in folder.iterdir() if p.is_file()}


def refused(args: tuple, code: int, names: str, input: str | None = None) -> str:
    """Run ``prrucal ARGS``: exit ``code`` with one error line naming ``names``, within 60 s,
    no file of the folder changed; returns the line."""
    before, started = snapshot(Path.cwd()), time.perf_counter()
    line = error_line((run_main if code == 2 else run)(*args, input=input), code)
    assert time.perf_counter() - started < 60
    assert names in line, line
    assert snapshot(Path.cwd()) == before
    return line


# ---------------------------------------------------------------- an output on an input


@pytest.mark.parametrize("spelling", ["same", "dot", "absolute", "symlink", "hardlink"])
@pytest.mark.parametrize("json_flag", [(), ("--json",)])
def test_noise_never_overwrites_its_static_run(folder, monkeypatch, spelling, json_flag):
    monkeypatch.chdir(folder)
    out = {"same": "static.csv", "dot": "./static.csv",
           "absolute": str(folder / "static.csv"), "symlink": "s-link.csv",
           "hardlink": "s-hard.csv"}[spelling]
    if spelling == "symlink" and not Path(out).exists():
        Path(out).symlink_to("static.csv")
    if spelling == "hardlink" and not Path(out).exists():
        os.link("static.csv", out)
    refused(("noise", "static.csv", *json_flag, "-o", out), 2, "is the input file")


@pytest.mark.parametrize(("truth", "output"), [("o.csv", "o.csv"), ("./o.csv", "o.csv"),
                                               ("o.csv", "{abs}/o.csv")])
def test_simulate_truth_and_output_on_one_file(folder, monkeypatch, truth, output):
    monkeypatch.chdir(folder)
    refused(("simulate", "setpoints.csv", *R, "--truth", truth, "-o",
             output.format(abs=folder)), 2, "--truth")
    assert not Path("o.csv").exists()


# ---------------------------------------------------------------- numbers that are not


@pytest.mark.parametrize("value", ["1e308", "-1e308"])
@pytest.mark.parametrize("axis", ["x", "y", "z"])
def test_a_tracker_coordinate_beyond_reach(folder, monkeypatch, value, axis):
    monkeypatch.chdir(folder)
    lines = Path("tracker.csv").read_text().splitlines()
    cells = lines[5].split(",")
    cells[2 + "xyz".index(axis)] = value
    Path("t-far.csv").write_text("\n".join([*lines[:5], ",".join(cells), *lines[6:]]) + "\n")
    line = refused(("import", "t-far.csv", "--setpoints", "setpoints.csv", *R, "-o",
                    "m-far.csv"), 1, "t-far.csv:6:")
    assert f"'{axis}'" in line and "outside" in line


@pytest.mark.parametrize("command", ["validate", "report"])
def test_1e308_in_a_measurement(folder, monkeypatch, command):
    monkeypatch.chdir(folder)
    lines = Path("measurements.csv").read_text().splitlines()
    k = next(i for i, r in enumerate(lines) if r.split(",")[0] not in ("pose_id", "base"))
    cells = lines[k].split(",")
    cells[5] = "1e308"
    Path("m-big.csv").write_text("\n".join([*lines[:k], ",".join(cells), *lines[k + 1:]])
                                 + "\n")
    extra = ("--json",) if command == "validate" else ()
    refused((command, "m-big.csv", *R, "-c", "cal.yaml", *extra, "-o", "out.txt"), 1,
            f"m-big.csv:{k + 1}:6: 'x'")


@pytest.mark.parametrize("command", ["validate", "report"])
def test_a_nan_sigma_in_a_calibration(folder, monkeypatch, command):
    monkeypatch.chdir(folder)
    text = Path("cal.yaml").read_text()
    bad, n = re.subn(r"(?m)^(  sigma: ).*$", r"\1.nan", text, count=1)
    assert n == 1
    Path("c-nan.yaml").write_text(bad)
    line = refused((command, "measurements.csv", *R, "-c", "c-nan.yaml", "-o", "out.txt"),
                   1, "c-nan.yaml:")
    assert "'fit.sigma': nan is not a finite number" in line


@pytest.mark.parametrize("noise", ["nan", "inf", "1e308", "-1"])
def test_simulate_noise_that_is_no_number(folder, monkeypatch, noise):
    monkeypatch.chdir(folder)
    refused(("simulate", "setpoints.csv", *R, "--noise", noise, "-o", "t.csv"), 2,
            "'--noise'")


@pytest.mark.parametrize(("key", "spelling"), [("platform_radius", "1.0e-320"),
                                               ("link2", "-1.0e-320")])
def test_subnormal_robot_values(folder, monkeypatch, key, spelling):
    monkeypatch.chdir(folder)
    text = Path("robot.yaml").read_text()
    bad = re.sub(rf"{key}: [0-9.]+", f"{key}: {spelling}", text, count=1)
    Path("r-tiny.yaml").write_text(bad)
    line = refused(("check", "r-tiny.yaml"), 1, "r-tiny.yaml:")
    assert f"geometry.{key}" in line and "subnormal" in line


def test_a_subnormal_setpoint(folder, monkeypatch):
    monkeypatch.chdir(folder)
    Path("sp-tiny.csv").write_text("pose_id,d1,d2,d3\nA,1e-320,100,100\n")
    refused(("fk", "sp-tiny.csv", *R), 1, "sp-tiny.csv:2:2: 'd1'")


# ---------------------------------------------------------------- check


def _robot_scaled(factor: float) -> dict:
    data = yaml.safe_load(Path("robot.yaml").read_text())

    def scale(v):
        if isinstance(v, dict):
            return {k: (w if k in ("normal", "acceptance_angle", "tilt", "angle") else scale(w))
                    for k, w in v.items()}
        if isinstance(v, list):
            return [scale(w) for w in v]
        return v * factor if isinstance(v, float) else v
    return {k: scale(v) if k in ("geometry", "limits", "targets", "base_references",
                                 "tracker") else v for k, v in data.items()}


@pytest.mark.parametrize(("factor", "unit", "back"), [(1e-3, "metres", "1000"),
                                                      (1 / 25.4, "inches", "25.4")])
def test_check_warns_of_a_robot_in_metres_or_inches(folder, monkeypatch, factor, unit, back):
    monkeypatch.chdir(folder)
    Path("r-unit.yaml").write_text(yaml.safe_dump(_robot_scaled(factor)))
    res = run("check", "r-unit.yaml")
    assert res.exit_code in (0, 1)
    warning = [x for x in res.stderr.splitlines() if x.startswith("warning:")]
    assert warning and unit in warning[0] and f"by {back}" in warning[0]
    scaled = yaml.safe_load(Path("r-unit.yaml").read_text())["geometry"]
    assert f"{max(scaled.values()):g}" in warning[0]  # the largest length, as the file has it
    assert "warning:" not in ok(run("check", "robot.yaml")).stderr  # the mm one: none


def test_check_refuses_targets_a_micrometre_off_a_line(folder, monkeypatch):
    monkeypatch.chdir(folder)
    data = yaml.safe_load(Path("robot.yaml").read_text())
    t1, t2 = (np.array(data["targets"][k]["position"]) for k in ("T1", "T2"))
    off = (t1 + t2) / 2 + np.array([0.0, 0.0, 0.001])  # 1 µm off the T1-T2 line
    data["targets"]["T3"]["position"] = [float(v) for v in off]
    Path("r-line.yaml").write_text(yaml.safe_dump(data))
    line = refused(("check", "r-line.yaml"), 1, "r-line.yaml")
    assert "'targets'" in line and "line" in line


# ---------------------------------------------------------------- unbounded work


DEV_ZERO = [("robot", ("ik", "poses.csv", "-r", "/dev/zero")),
            ("poses", ("ik", "/dev/zero", *R)),
            ("setpoints", ("fk", "/dev/zero", *R)),
            ("tracker", ("import", "/dev/zero", "--setpoints", "setpoints.csv", *R)),
            ("setpoints of import", ("import", "tracker.csv", "--setpoints", "/dev/zero", *R)),
            ("measurements", ("identify", "/dev/zero", *R)),
            ("calibration", ("validate", "measurements.csv", *R, "-c", "/dev/zero")),
            ("compensation", ("ik", "poses.csv", *R, "--compensation", "/dev/zero")),
            ("truth", ("simulate", "setpoints.csv", *R, "--machine", "/dev/zero")),
            ("static run", ("noise", "/dev/zero")),
            ("report", ("report", "/dev/zero", *R, "-c", "cal.yaml"))]


@pytest.mark.skipif(not Path("/dev/zero").exists(), reason="needs /dev/zero")
@pytest.mark.parametrize(("kind", "args"), DEV_ZERO, ids=[k for k, _ in DEV_ZERO])
def test_dev_zero_as_any_input_is_refused_at_once(folder, monkeypatch, kind, args):
    monkeypatch.chdir(folder)
    started = time.perf_counter()
    refused(args, 1, "/dev/zero: binary data")
    assert time.perf_counter() - started < 10


def test_an_endless_stdin_stops_at_the_line_limit(folder, monkeypatch):
    monkeypatch.chdir(folder)
    monkeypatch.setenv(MAX_LINES_ENV, "1000")
    text = "pose_id,z,alpha,beta\n" + "A,400,0,0\n" * 5000
    line = refused(("ik", "-", *R), 1, "more than the input limit of 1,000 lines", input=text)
    assert MAX_LINES_ENV in line
    monkeypatch.setenv(MAX_LINES_ENV, "10000")  # the hint, followed: read (then a duplicate)
    assert "limit" not in error_line(run("ik", "-", *R, input=text))


@pytest.mark.parametrize("args", [("plan", *R, "--count", "12", "--repeat", "1000000"),
                                  ("plan", *R, "--count", "1000000"),
                                  ("study", "--trials", "10000000"),
                                  ("study", "--poses", "1000000"),
                                  ("study", "--jobs", "100000")])
def test_counts_are_bounded(folder, monkeypatch, args):
    monkeypatch.chdir(folder)
    refused(args, 2, f"'{args[-2]}'")


@pytest.mark.parametrize("pattern", [r"(?P<pose>(a+)+)_(?P<target>\w+)",
                                     r"(?P<pose>(?:\w+\s?)*)_(?P<target>.*)",
                                     r"(?P<pose>(a|ab)*)c(?P<target>.*)"])
def test_a_catastrophic_pattern_is_refused_before_it_runs(folder, monkeypatch, pattern):
    monkeypatch.chdir(folder)
    refused(("import", "tracker.csv", "--setpoints", "setpoints.csv", *R, "--pattern",
             pattern), 2, "--pattern")


def test_a_linear_pattern_is_kept():
    for pattern in (r"(?P<pose>[^_]+)_(?P<target>\w+)", r"(?P<pose>P\d+)\.(?P<target>T\d)",
                    r"(?P<pose>C|V)(?P<target>T[1-3])"):
        assert safe_pattern(pattern) == pattern


# ---------------------------------------------------------------- options before work


@pytest.mark.parametrize("args", [("plan", *R, "--count", "12", "--seed", "-1"),
                                  ("simulate", "setpoints.csv", *R, "--seed", "-3"),
                                  ("study", "--seed", "-2")])
def test_negative_seeds(folder, monkeypatch, args):
    monkeypatch.chdir(folder)
    refused(args, 2, "'--seed'")


@pytest.mark.parametrize("noise", ["inf", "1e308", "1e-300", "nan"])
def test_plan_noise_that_is_no_noise(folder, monkeypatch, noise):
    monkeypatch.chdir(folder)
    refused(("plan", *R, "--count", "12", "--noise", noise), 2, "'--noise'")


@pytest.mark.parametrize("command", [("plan", *R, "--count", "12"),
                                     ("identify", "measurements.csv", *R),
                                     ("simulate", "setpoints.csv", *R)])
def test_tracker_noise_angle_1e308(folder, monkeypatch, command):
    monkeypatch.chdir(folder)
    line = refused((*command, "--tracker-noise", "range=0.005,angle=1e308"), 2,
                   "--tracker-noise angle")
    assert "outside" in line


@pytest.mark.parametrize("grid", ["z=360:1e308:1e307,alpha=0:0:1,beta=0:0:1",
                                  "z=400,alpha=-1e308:0:1e307,beta=0"])
def test_a_grid_beyond_any_machine(folder, monkeypatch, grid):
    monkeypatch.chdir(folder)
    refused(("compensate", *R, "-c", "cal.yaml", "--grid", grid), 2, "--grid")


@pytest.mark.parametrize(("fix", "model"), [("*", "complete"), ("L*", "u-ignored")])
def test_a_fix_that_leaves_nothing_to_fit(folder, monkeypatch, fix, model):
    monkeypatch.chdir(folder)
    refused(("identify", "measurements.csv", *R, "--model", model, "--fix", fix, "-o",
             "c.yaml"), 2, "--fix")


# ---------------------------------------------------------------- headers in any case


def test_upper_case_headers_read_as_their_columns(folder, monkeypatch):
    """SET, POSE_ID, X…: the same calibration as the lower-case file (the oracle)."""
    monkeypatch.chdir(folder)
    lines = Path("measurements.csv").read_text().splitlines()
    Path("m-upper.csv").write_text("\n".join([lines[0].upper(), *lines[1:]]) + "\n")
    assert "SET" in lines[0].upper().split(",")
    ok(run("identify", "m-upper.csv", *R, "--set", "calibration", "-o", "c-up.yaml"))
    ok(run("identify", "measurements.csv", *R, "--set", "calibration", "-o", "c-low.yaml"))
    up, low = (yaml.safe_load(Path(n).read_text()) for n in ("c-up.yaml", "c-low.yaml"))
    assert up["parameters"] == low["parameters"]
    poses = Path("poses.csv").read_text().splitlines()
    Path("p-upper.csv").write_text("\n".join([poses[0].upper(), *poses[1:]]) + "\n")
    assert ok(run("ik", "p-upper.csv", *R)).stdout == ok(run("ik", "poses.csv", *R)).stdout


def test_one_column_twice_in_two_cases_is_refused(folder, monkeypatch):
    monkeypatch.chdir(folder)
    Path("p-twice.csv").write_text("pose_id,z,alpha,beta,set,SET\nA,400,0,0,x,y\n")
    line = refused(("ik", "p-twice.csv", *R), 1, "p-twice.csv:1:6")
    assert "duplicate column 'set'" in line


# ---------------------------------------------------------------- clearer refusals


def test_a_measurement_file_in_metres_names_the_unit(folder, monkeypatch):
    """Not "too few poses": the unit, and the import that fixes it."""
    monkeypatch.chdir(folder)
    lines = Path("measurements.csv").read_text().splitlines()
    out = [lines[0]]
    for row in lines[1:]:
        cells = row.split(",")
        if cells[0] == "base":
            continue  # no base references: nothing else tells the unit
        cells[5:8] = [f"{float(c) / 1000:.9f}" for c in cells[5:8]]
        out.append(",".join(cells))
    Path("m-metres.csv").write_text("\n".join(out) + "\n")
    for command in ("identify", "validate"):
        extra = ("-c", "cal.yaml") if command == "validate" else ()
        line = refused((command, "m-metres.csv", *R, *extra, "-o", "o.txt"), 1, "m-metres.csv")
        assert "in m, not mm" in line and "'prrucal import' again with --units m" in line


def test_a_diverged_fit_names_the_cell_of_its_worst_point(folder, monkeypatch):
    from prrucal.cli.fit_commands import _worst_cell
    from prrucal.errors import PrrucalError
    from prrucal.measurement.tables import measurement_columns

    monkeypatch.chdir(folder)
    lines = Path("measurements.csv").read_text().splitlines()
    k, row = next((k, r) for k, r in enumerate(lines) if r.startswith(("C003,T2", "C004,T2")))
    pose, target = row.split(",")[:2]
    exc = PrrucalError("identification diverged: forward kinematics fails at pose(s) C001 for "
                       f"every step length; largest residuals {pose}/{target} 4.2 mm, …")
    header = lines[0].split(",")
    assert _worst_cell(exc, measurement_columns("measurements.csv")) == (k + 1,
                                                                         header.index("x") + 1)


def test_noise_errors_name_the_file(folder, monkeypatch):
    monkeypatch.chdir(folder)
    Path("st-few.csv").write_text("X,Y,Z\n1,2,3\n1,2,3\n")
    refused(("noise", "st-few.csv"), 1, "st-few.csv")
    Path("st-bad.csv").write_text("X,Y\n1,2\n")
    refused(("noise", "st-bad.csv", "--json"), 1, "st-bad.csv:1")


def test_a_nul_byte_never_becomes_part_of_an_id(folder, monkeypatch):
    monkeypatch.chdir(folder)
    text = Path("tracker.csv").read_text().replace(",T1,", ",T\0 1,", 1)
    Path("t-nul.csv").write_text(text)
    refused(("import", "t-nul.csv", "--setpoints", "setpoints.csv", *R, "-o", "m.csv"), 1,
            "t-nul.csv: binary data (a NUL byte")
