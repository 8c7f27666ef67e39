"""The command line, command by command, on small data (DESIGN §8–9, README "Workflow").

Most runs are in-process (``typer.testing.CliRunner``); a real shell-like pipe
``prrucal plan … | prrucal ik -`` runs the installed console script.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest
import yaml
from helpers_cli import SAMPLE, error_line, ok, run, run_main


def read_csv(path: Path | str) -> pd.DataFrame:
    text_columns = {"pose_id": str, "target": str, "set": str, "reachable": str,
                    "status": str}
    return pd.read_csv(path, dtype=text_columns, keep_default_na=False)


def read_csv_text(text: str) -> pd.DataFrame:
    import io

    return read_csv(io.StringIO(text))


def numeric(df: pd.DataFrame, columns: list[str]) -> np.ndarray:
    return df[columns].replace("", np.nan).to_numpy(dtype=float)


# ---------------------------------------------------------------- the workflow, once


@pytest.fixture(scope="module")
def flow(tmp_path_factory):
    """plan (12 + 4) → ik → simulate (--truth) → import → identify, in one folder."""
    d = tmp_path_factory.mktemp("flow")
    f = SimpleNamespace(dir=d, robot=d / "robot.yaml", poses=d / "poses.csv",
                        setpoints=d / "setpoints.csv", tracker=d / "tracker.csv",
                        truth=d / "truth.yaml", meas=d / "measurements.csv",
                        cal=d / "cal.yaml")
    shutil.copy(SAMPLE, f.robot)
    f.plan = ok(run("plan", "--robot", f.robot, "--count", 12, "--validation", 4,
                    "--seed", 1, "-o", f.poses))
    ok(run("ik", "--robot", f.robot, f.poses, "-o", f.setpoints))
    ok(run("simulate", "--robot", f.robot, f.setpoints, "--seed", 3, "--truth", f.truth,
           "-o", f.tracker))
    f.imported = ok(run("import", f.tracker, "--setpoints", f.setpoints, "--robot", f.robot,
                        "-o", f.meas))
    f.identified = ok(run("identify", "--robot", f.robot, f.meas, "--set", "calibration",
                          "-o", f.cal))
    return f


def test_plan_writes_poses_with_set_column(flow):
    poses = read_csv(flow.poses)
    assert list(poses.columns[:4]) == ["pose_id", "z", "alpha", "beta"]
    assert "set" in poses.columns
    assert len(poses) == 16
    assert poses["set"].value_counts().to_dict() == {"calibration": 12, "validation": 4}
    assert poses["pose_id"].is_unique
    assert flow.plan.stdout == ""  # -o given: nothing on stdout; the report is on stderr
    assert "plan" in flow.plan.stderr


def test_plan_piped_into_ik_via_stdin(flow):
    planned = ok(run("plan", "--robot", flow.robot, "--count", 10, "--seed", 2))
    poses = read_csv_text(planned.stdout)
    assert len(poses) == 10 and set(poses["set"]) == {"calibration"}
    sp = read_csv_text(ok(run("ik", "--robot", flow.robot, "-", input=planned.stdout)).stdout)
    assert sp["pose_id"].tolist() == poses["pose_id"].tolist()
    assert {"d1", "d2", "d3", "x", "y", "gamma", "reachable", "status"} <= set(sp.columns)
    assert sp["set"].tolist() == poses["set"].tolist()  # carried through
    assert (sp["reachable"] == "true").all()  # planned poses are feasible


def _console_script() -> list[str]:
    exe = Path(sys.executable).with_name("prrucal")
    return [str(exe)] if exe.exists() else [sys.executable, "-m", "prrucal.cli"]


def test_real_pipe_plan_into_ik(flow):
    """The installed console script in a real pipe: plan | ik --robot R -."""
    cmd = _console_script()
    env = {**os.environ, "COLUMNS": "100"}
    plan = subprocess.Popen([*cmd, "plan", "--robot", str(flow.robot), "--count", "12",
                             "--seed", "4"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            env=env)
    ik = subprocess.run([*cmd, "ik", "--robot", str(flow.robot), "-"], stdin=plan.stdout,
                        capture_output=True, text=True, env=env, timeout=120)
    plan.stdout.close()
    plan_err = plan.stderr.read().decode()
    plan.stderr.close()
    assert plan.wait(timeout=120) == 0, plan_err
    assert ik.returncode == 0, ik.stderr
    assert "Traceback" not in ik.stderr + plan_err
    sp = read_csv_text(ik.stdout)
    assert len(sp) == 12 and (sp["reachable"] == "true").all()


# ---------------------------------------------------------------- ik / fk


def test_ik_then_fk_round_trip(flow):
    sp = read_csv(flow.setpoints)
    poses = read_csv(flow.poses)
    assert sp["pose_id"].tolist() == poses["pose_id"].tolist()
    assert sp["set"].tolist() == poses["set"].tolist()
    fk_out = flow.dir / "fk.csv"
    ok(run("fk", "--robot", flow.robot, flow.setpoints, "-o", fk_out))
    back = read_csv(fk_out)
    assert list(back.columns[:7]) == ["pose_id", "x", "y", "z", "alpha", "beta", "gamma"]
    assert back["pose_id"].tolist() == poses["pose_id"].tolist()
    assert (back["status"] == "ok").all()
    np.testing.assert_allclose(numeric(back, ["z", "alpha", "beta"]),
                               numeric(poses, ["z", "alpha", "beta"]), atol=1e-6, rtol=0)
    # fk also recovers the parasitic motion ik predicted
    np.testing.assert_allclose(numeric(back, ["x", "y", "gamma"]),
                               numeric(sp, ["x", "y", "gamma"]), atol=1e-6, rtol=0)


def test_ik_keeps_unreachable_poses(tmp_path):
    poses = tmp_path / "poses.csv"
    poses.write_text("pose_id,z,alpha,beta\nP1,400,0,0\nFAR,1000,0,0\nP3,410,5,-5\n"
                     "TILT,400,89,0\nP5,380,-5,5\n")
    result = ok(run("ik", "--robot", SAMPLE, poses))
    sp = read_csv_text(result.stdout)
    assert sp["pose_id"].tolist() == ["P1", "FAR", "P3", "TILT", "P5"]  # none dropped, in order
    assert sp["reachable"].tolist() == ["true", "false", "true", "false", "true"]
    assert set(sp["status"][sp["reachable"] == "false"]) <= {
        "actuator_limit", "no_solution", "singular", "u_joint_limit", "not_converged",
        "other_assembly"}
    assert (sp["status"][sp["reachable"] == "true"] == "ok").all()
    assert "2 of 5 poses are not reachable" in result.stderr


def test_ik_flags_poses_outside_the_workspace_limits(tmp_path):
    poses = tmp_path / "poses.csv"
    poses.write_text("pose_id,z,alpha,beta\nIN,400,0,0\nA60,400,60,0\nA350,400,350,0\n")
    sp = read_csv_text(ok(run("ik", "--robot", SAMPLE, poses)).stdout)
    assert sp["pose_id"].tolist() == ["IN", "A60", "A350"]
    assert sp["reachable"].tolist() == ["true", "false", "false"]


# ---------------------------------------------------------------- simulate / import


def test_simulate_writes_tracker_csv_and_truth(flow):
    tr = read_csv(flow.tracker)
    assert list(tr.columns) == ["pose_id", "target", "x", "y", "z"]
    base = tr[tr["pose_id"] == "base"]
    assert sorted(base["target"]) == ["BR1", "BR2", "BR3"]
    points = tr[tr["pose_id"] != "base"]
    # the sample robot's tracker sees exactly the targets the plan listed at each pose
    listed = read_csv(flow.poses).set_index("pose_id")["targets"].str.split()
    seen = points.groupby("pose_id")["target"].apply(sorted)
    assert seen.to_dict() == {p: sorted(t) for p, t in listed.items()}
    assert len(points) < 16 * 3 and set(points["target"]) == {"T1", "T2", "T3"}
    truth = yaml.safe_load(flow.truth.read_text())
    assert isinstance(truth, dict) and truth


def test_import_writes_measurement_table(flow):
    m = read_csv(flow.meas)
    assert list(m.columns[:8]) == ["pose_id", "target", "d1", "d2", "d3", "x", "y", "z"]
    base = m[m["pose_id"] == "base"]
    assert len(base) == 3 and (base[["d1", "d2", "d3"]] == "").all().all()
    points = m[m["pose_id"] != "base"]
    assert len(points) == len(read_csv(flow.tracker)) - 3  # every measured point
    assert set(points["set"]) == {"calibration", "validation"}  # carried from the setpoints
    sp = read_csv(flow.setpoints).set_index("pose_id")
    np.testing.assert_allclose(numeric(points, ["d1", "d2", "d3"]),
                               sp.loc[points["pose_id"], ["d1", "d2", "d3"]].to_numpy(float),
                               rtol=0, atol=1e-9)
    assert f"{len(points)} target points in 16 poses" in flow.imported.stderr


def _sa_export(tracker: Path, path: Path) -> None:
    """The generic tracker CSV as a SpatialAnalyzer export in metres, spaced commas, Time."""
    tr = read_csv(tracker)
    lines = ["// SpatialAnalyzer point export", "// Units: meters",
             "Collection , Group , Point , X , Y , Z , Time"]
    for r in tr.itertuples():
        lines.append(f"Job1 , {r.pose_id} , {r.target} , {r.x / 1000:.9f} , "
                     f"{r.y / 1000:.9f} , {r.z / 1000:.9f} , 2024-05-01 10:00:00")
    path.write_text("\n".join(lines) + "\n")


@pytest.mark.parametrize("fmt", ["sa", "auto"])
def test_import_spatialanalyzer_export_matches_generic(flow, tmp_path, fmt):
    sa = tmp_path / "tracker_sa.txt"
    _sa_export(flow.tracker, sa)
    out = tmp_path / "meas_sa.csv"
    extra = ["--format", fmt] if fmt != "auto" else []
    ok(run("import", sa, "--setpoints", flow.setpoints, "--robot", flow.robot, "--units", "m",
           *extra, "-o", out))
    a, b = read_csv(out), read_csv(flow.meas)
    assert list(a.columns) == [*b.columns[:8], "time", *b.columns[8:]]  # SA's time stamps
    for c in ("pose_id", "target", "set"):
        assert a[c].tolist() == b[c].tolist()
    cols = ["d1", "d2", "d3", "x", "y", "z"]
    np.testing.assert_allclose(numeric(a, cols), numeric(b, cols), rtol=1e-9, atol=0)


# ---------------------------------------------------------------- identify


def _calibration(path: Path) -> dict:
    data = yaml.safe_load(path.read_text())
    assert data["format"].startswith("prrucal-calibration/")
    return data


def test_identify_writes_calibration_yaml(flow):
    data = _calibration(flow.cal)
    assert data["model"] == "complete" and data["solver"] == "tls"
    assert len(data["robot"]["sha256"]) == 64
    fit = data["fit"]
    assert fit["poses"] == 12
    assert fit["rms_after"] < fit["rms_before"]
    for key in ("rank", "condition_number", "max_before", "max_after"):
        assert key in fit
    names = {p["name"] for p in data["parameters"]}
    assert {"L1.P.offset", "L2.R2.a", "L3.U.alpha", "L1.U.a"} <= names
    for p in data["parameters"]:
        assert {"nominal", "deviation", "unit", "std_error", "status"} <= set(p)
        assert p["status"] in ("identified", "combination", "held")
        assert (p["std_error"] is None) == (p["status"] == "held")
        assert ("combination" in p) == (p["status"] == "combination")
    assert {"R", "t"} <= set(data["registration"])
    cov = data["covariance"]
    k = len(cov["names"])
    # the simulated base references are noisy: REG.* are nuisance unknowns with them as rows
    assert data["registration"]["base_references_as_observations"]
    assert k == sum(p["status"] != "held" for p in data["parameters"]) + 6
    assert cov["names"][-6:] == ["REG.rx", "REG.ry", "REG.rz", "REG.x", "REG.y", "REG.z"]
    assert np.array(cov["matrix"]).shape == (k, k)
    assert "identification" in flow.identified.stderr


def test_identify_u_ignored_ls_on_calibration_set(flow, tmp_path):
    out = tmp_path / "cal-u.yaml"
    ok(run("identify", "--robot", flow.robot, flow.meas, "--model", "u-ignored",
           "--solver", "ls", "--set", "calibration", "-o", out))
    data = _calibration(out)
    assert data["model"] == "u-ignored" and data["solver"] == "ls"
    assert data["fit"]["poses"] == 12  # only the calibration set
    u = {p["name"]: p for p in data["parameters"] if p["name"].split(".")[1] == "U"}
    assert u and all(p["deviation"] == 0 for p in u.values())  # perfect cross


def test_identify_options_separately(flow, tmp_path):
    """--model u-ignored, --solver ls and --set calibration, each on its own."""
    for option, check in ((["--model", "u-ignored"], ("model", "u-ignored")),
                          (["--solver", "ls"], ("solver", "ls"))):
        out = tmp_path / f"{option[1]}.yaml"
        ok(run("identify", "--robot", flow.robot, flow.meas, *option, "--set", "all",
               "-o", out))
        assert _calibration(out)[check[0]] == check[1]
    out = tmp_path / "set.yaml"
    ok(run("identify", "--robot", flow.robot, flow.meas, "--set", "calibration", "-o", out))
    assert _calibration(out)["fit"]["poses"] == 12


# ---------------------------------------------------------------- with the calibration


def test_ik_and_fk_with_calibration(flow, tmp_path):
    corrected = tmp_path / "corrected.csv"
    ok(run("ik", "--robot", flow.robot, "--calibration", flow.cal, flow.poses, "-o", corrected))
    nominal, cor = read_csv(flow.setpoints), read_csv(corrected)
    assert cor["pose_id"].tolist() == nominal["pose_id"].tolist()
    offset = numeric(cor, ["d1", "d2", "d3"]) - numeric(nominal, ["d1", "d2", "d3"])
    assert 1e-3 < np.abs(offset).max() < 10  # a real but small correction
    back = read_csv_text(ok(run("fk", "--robot", flow.robot, "-c", flow.cal, corrected)).stdout)
    np.testing.assert_allclose(numeric(back, ["z", "alpha", "beta"]),
                               numeric(read_csv(flow.poses), ["z", "alpha", "beta"]),
                               atol=1e-6, rtol=0)


def test_validate_json(flow, tmp_path):
    result = ok(run("validate", "--robot", flow.robot, "--calibration", flow.cal, flow.meas,
                    "--set", "validation", "--json"))
    data = json.loads(result.stdout)
    assert data["poses"] == 4
    for key in ("before", "after"):
        assert {"rms", "mean", "max"} <= set(data[key])
    assert data["after"]["rms"] < data["before"]["rms"]
    assert data["after"]["mean"] <= data["after"]["max"]
    assert data["poses_in_fit"] == 0
    out = tmp_path / "v.json"  # a .json output name selects JSON as well
    ok(run("validate", "--robot", flow.robot, "-c", flow.cal, flow.meas, "--in-sample",
           "-o", out))
    assert json.loads(out.read_text())["poses"] == 16


def test_identify_refuses_mixed_sets(flow, tmp_path):
    """A table with calibration and validation sets: identify needs --set (issue 14.3)."""
    out = tmp_path / "cal.yaml"
    line = error_line(run("identify", "--robot", flow.robot, flow.meas, "-o", out))
    assert "--set" in line and "calibration, validation" in line
    assert not out.exists()


def test_unknown_set_names_the_pose_sets(flow, tmp_path):
    line = error_line(run("identify", "--robot", flow.robot, flow.meas, "--set", "nosuch",
                          "-o", tmp_path / "cal.yaml"))
    assert "--set nosuch: no poses in that set (sets: calibration, validation)" in line


def test_calibration_records_its_poses(flow):
    """The calibration YAML names the fitted poses (the 12 of the calibration set) and the
    measurement file by its sha256 (computed here independently)."""
    data = _calibration(flow.cal)
    table = read_csv(flow.meas)
    expected = set(table.loc[table["set"] == "calibration", "pose_id"].astype(str))
    assert set(data["measurements"]["pose_ids"]) == expected
    assert data["measurements"]["sha256"] == hashlib.sha256(flow.meas.read_bytes()).hexdigest()
    assert data["fit"]["converged"] is True


def test_validate_refuses_fitted_poses(flow):
    """validate on the calibration's own poses: refused, unless --in-sample, whose JSON counts
    them in poses_in_fit."""
    args = ("validate", "--robot", flow.robot, "-c", flow.cal, flow.meas, "--json")
    line = error_line(run(*args, "--set", "calibration"))
    assert "--in-sample" in line and "12 of the 12" in line
    data = json.loads(ok(run(*args, "--set", "calibration", "--in-sample")).stdout)
    assert data["poses_in_fit"] == data["poses"] == 12


def test_validate_text_report(flow):
    result = ok(run("validate", "--robot", flow.robot, "-c", flow.cal, flow.meas,
                    "--set", "validation"))
    assert "improvement" in result.stdout


def test_compensate_grid(flow, tmp_path):
    out = tmp_path / "comp.yaml"
    result = ok(run("compensate", "--robot", flow.robot, "--calibration", flow.cal,
                    "--grid", "z=380:420:40,alpha=-5:5:5,beta=0:0:1", "-o", out))
    data = yaml.safe_load(out.read_text())
    assert data["format"].startswith("prrucal-compensation/")
    assert data["counts"]["nodes"] == 2 * 3 * 1
    nodes = data["nodes"]
    assert len(nodes) + len(data.get("unreachable") or []) == 6
    assert [(n["z"], n["alpha"], n["beta"]) for n in nodes] == [
        (z, a, 0.0) for z in (380.0, 420.0) for a in (-5.0, 0.0, 5.0)]
    for n in nodes:
        for i in (1, 2, 3):
            d = f"d{i}"
            assert n["corrected"][d] == pytest.approx(n["nominal"][d] + n["offset"][d],
                                                      abs=1e-9)
        assert set(n["parasitic"]) == {"x", "y", "gamma"}
    assert "6 nodes" in result.stderr


def test_compensate_poses_csv(flow, tmp_path):
    out = tmp_path / "comp.yaml"
    ok(run("compensate", "--robot", flow.robot, "-c", flow.cal, flow.poses, "-o", out))
    data = yaml.safe_load(out.read_text())
    assert data["counts"]["nodes"] == 16
    assert len(data["nodes"]) + len(data.get("unreachable") or []) == 16
    # the corrected setpoints are exactly what 'ik --calibration' gives
    cor = read_csv_text(ok(run("ik", "--robot", flow.robot, "-c", flow.cal,
                               flow.poses)).stdout)
    first = data["nodes"][0]
    row = cor.iloc[0]
    for d in ("d1", "d2", "d3"):
        assert first["corrected"][d] == pytest.approx(float(row[d]), abs=1e-6)


def test_compensate_takes_poses_or_a_grid_not_both(flow, tmp_path):
    """Both: refused; neither: the default grid, over the robot's limits."""
    out = tmp_path / "comp.yaml"
    args = ["compensate", "--robot", flow.robot, "-c", flow.cal, "-o", out]
    line = error_line(run(*args, flow.poses, "--grid", "z=400,alpha=0,beta=0"), code=2)
    assert "--grid" in line
    assert not out.exists()
    ok(run(*args))
    assert yaml.safe_load(out.read_text())["coverage"]["limits_percent"] == pytest.approx(100)


# ---------------------------------------------------------------- the robot.yaml check


@pytest.fixture(scope="module")
def other_robot(flow):
    """A copy of robot.yaml with one number changed: link2 40.0 → 40.5."""
    path = flow.dir / "other-robot.yaml"
    text = flow.robot.read_text()
    assert "link2: 40.0" in text
    path.write_text(text.replace("link2: 40.0", "link2: 40.5"))
    return path


@pytest.mark.parametrize("command", ["ik", "fk", "validate", "compensate"])
def test_calibration_for_another_robot_is_refused(flow, other_robot, tmp_path, command):
    out = tmp_path / "out.txt"
    common = ["--robot", other_robot, "--calibration", flow.cal, "-o", out]
    args = {"ik": ["ik", flow.poses, *common],
            "fk": ["fk", flow.setpoints, *common],
            "validate": ["validate", flow.meas, *common],
            "compensate": ["compensate", "--grid", "z=400,alpha=0,beta=0", *common]}[command]
    line = error_line(run(*args))
    assert str(flow.cal) in line
    assert "another robot.yaml" in line
    assert not out.exists()


# ---------------------------------------------------------------- study, demo


def test_study_small(tmp_path):
    out = tmp_path / "study.csv"
    result = ok(run("study", "--trials", 2, "--poses", 20, "-o", out))
    s = read_csv(out)
    assert len(s) == 4
    assert set(s["model"]) == {"complete", "u-ignored"}
    assert s["machine"].nunique() == 2
    assert len(set(zip(s["machine"], s["model"]))) == 4
    for c in ("before_mean", "after_mean", "improvement_mean"):
        assert c in s.columns and np.isfinite(s[c].astype(float)).all()
    assert (s["trials"].astype(int) == 2).all()
    assert "trials" in result.stderr


@pytest.mark.parametrize("args", [["ik", "poses.csv"], ["ik", "--bogus"], ["bogus"]])
def test_usage_errors_are_one_line(args):
    """Option-parser errors of the installed command: one line, exit 2, no usage box."""
    res = subprocess.run([*_console_script(), *args], capture_output=True, text=True,
                         timeout=120)
    assert res.returncode == 2
    lines = [line for line in res.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("prrucal: error: "), res.stderr
    assert "--help" in lines[0]


def test_identify_unconverged_exits_non_zero(flow, tmp_path, monkeypatch):
    """An unconverged fit: exit 1 after the report, nothing written; --allow-unconverged
    writes it with converged: false and the reason (issue 14.2)."""
    import prrucal.fit.identify as ident

    monkeypatch.setattr(ident, "MAX_ITER", 1)
    out = tmp_path / "cal.yaml"
    args = ("identify", "--robot", flow.robot, flow.meas, "--set", "calibration", "-o", out)
    result = run(*args)
    assert result.exit_code == 1 and "Traceback" not in result.stderr
    assert result.stderr.strip().splitlines()[-1].startswith(
        "prrucal: error: the fit did not converge")
    assert not out.exists()
    ok(run(*args, "--allow-unconverged"))
    fit = _calibration(out)["fit"]
    assert fit["converged"] is False and "iteration limit" in fit["stop_reason"]


def test_identify_noise_prior_tolerance_options(flow, tmp_path):
    """--tracker-noise weights the fit (χ²/dof reported), --prior and --tolerance are
    recorded; identified ⇔ data standard error within the tolerance; the predicted accuracy
    over the workspace is written."""
    out = tmp_path / "cal.yaml"
    ok(run("identify", "--robot", flow.robot, flow.meas, "--set", "calibration",
           "--tracker-noise", "range=0.005,angle=6", "--prior", "length=1,angle=1",
           "--tolerance", "length=0.1,angle=0.2", "--actuator-noise", "0.002", "-o", out))
    data = _calibration(out)
    fit = data["fit"]
    assert "range=0.005,angle=6" in fit["noise_model"] and fit["chi2_per_dof"] > 0
    assert "actuator noise 0.002 mm" in fit["noise_model"]
    assert fit["prior"] == {"length": 1.0, "angle": pytest.approx(np.degrees(1e-3))}
    limit = {"mm": 0.1, "deg": np.degrees(0.2e-3)}
    for p in data["parameters"]:
        if p["status"] != "held":
            assert (p["std_error_data"] <= limit[p["unit"]]) == (p["status"] == "identified")
            assert p["std_error"] <= p["std_error_data"]  # the prior only adds information
    acc = data["predicted_accuracy"]["base_frame"]
    assert 0 < acc["rms"] <= acc["p95"] * 1.5 and acc["points"] > 0


@pytest.mark.parametrize("option", [("--prior", "length=x,angle=1"),
                                    ("--tolerance", "length=0.1"),
                                    ("--tracker-noise", "range=-1,angle=6"),
                                    ("--actuator-noise", "-1")])
def test_identify_bad_sizes_refused(flow, tmp_path, option):
    out = tmp_path / "cal.yaml"
    line = error_line(run_main("identify", "--robot", flow.robot, flow.meas, "--set",
                               "calibration", *option, "-o", out), code=2)
    assert option[0] in line and not out.exists()
