"""``simulate --base-again TAG`` / ``--base-drift MM``: the base references measured again at
the end, and what ``import``, ``identify`` and the report make of the second set."""

from __future__ import annotations

import dataclasses
import re
import shlex

import numpy as np
import pandas as pd
import pytest
import yaml
from helpers_cli import SAMPLE, error_line, ok, run, run_main

from prrucal.measurement.tables import measurement_columns
from prrucal.model.robot import load_robot
from prrucal.virtual.simulate import make_machine, measure

POSES = SAMPLE.parent / "poses.csv"


@pytest.fixture(scope="module")
def many_refs():
    """The sample robot with 300 base references on a ring (statistics of the noise), its
    virtual machine and the reachable setpoints of the sample poses."""
    robot = load_robot(SAMPLE)
    phi = np.linspace(0, 2 * np.pi, 300, endpoint=False)
    refs = {f"R{k}": np.array([300 * np.cos(a), 300 * np.sin(a), 0.0])
            for k, a in enumerate(phi)}
    robot = dataclasses.replace(robot, base_references=refs)
    machine = make_machine(robot, np.random.default_rng(1))
    d, _, good = machine.inverse(np.full(4, robot.reference_height), np.zeros(4), np.zeros(4))
    assert good.all()
    return robot, machine, d


def _truth(robot, machine) -> np.ndarray:
    """The base references in the tracker frame, noise-free, computed here."""
    R, t = machine.tracker[:3, :3], machine.tracker[:3, 3]
    return np.array([R @ p + t for p in robot.base_references.values()])


def test_second_set_has_the_same_names_and_fresh_noise(many_refs):
    robot, machine, d = many_refs
    ids = ["P1", "P2", "P3", "P4"]
    got = measure(robot, machine, d, ids, np.random.default_rng(5), 0.02, base_again="end")
    assert list(got.later) == ["base-end"]
    assert list(got.later["base-end"]) == list(robot.base_references)
    truth = _truth(robot, machine)
    first = np.array(list(got.base.values())) - truth
    second = np.array(list(got.later["base-end"].values())) - truth
    for e in (first, second):  # each set carries the noise asked for ...
        assert abs(e.std() / 0.02 - 1) < 0.08
    # ... drawn afresh: the two sets' errors are uncorrelated (900 pairs: |r| < 0.12 at 4σ)
    assert abs(np.corrcoef(first.ravel(), second.ravel())[0, 1]) < 0.12
    # the rows before the second set are those of a run without it
    alone = measure(robot, machine, d, ids, np.random.default_rng(5), 0.02).rows()
    rows = got.rows()
    pd.testing.assert_frame_equal(rows.iloc[:len(alone)], alone)
    tail = rows.iloc[len(alone):]
    assert (tail.pose_id == "base-end").all() and len(tail) == len(robot.base_references)


def test_drift_moves_every_reference_by_one_vector_of_that_length(many_refs):
    robot, machine, d = many_refs
    got = measure(robot, machine, d, ["a", "b", "c", "e"], np.random.default_rng(2), 0.0,
                  base_again="2", base_drift=0.2)
    moved = np.array(list(got.later["base-2"].values())) - _truth(robot, machine)
    np.testing.assert_allclose(np.linalg.norm(moved, axis=1), 0.2, atol=1e-9)
    np.testing.assert_allclose(moved, np.broadcast_to(moved[0], moved.shape), atol=1e-9)


@pytest.fixture(scope="module")
def setpoints(tmp_path_factory):
    folder = tmp_path_factory.mktemp("base-again")
    ok(run("ik", "--robot", SAMPLE, POSES, "-o", folder / "setpoints.csv"))
    return folder / "setpoints.csv"


def _simulate(setpoints, out, *extra):
    return run("simulate", "--robot", SAMPLE, setpoints, "--seed", "3", *extra, "-o", out)


def test_cli_writes_the_second_set_last_with_the_same_names(setpoints, tmp_path):
    ok(_simulate(setpoints, tmp_path / "t.csv", "--base-again", "end"))
    rows = pd.read_csv(tmp_path / "t.csv")
    first, last = rows[rows.pose_id == "base"], rows[rows.pose_id == "base-end"]
    assert list(first.target) == list(last.target) == list(load_robot(SAMPLE).base_references)
    assert list(rows.index[rows.pose_id == "base-end"]) == list(rows.index[-len(last):])
    gap = first[["x", "y", "z"]].to_numpy() - last[["x", "y", "z"]].to_numpy()
    assert 0 < np.abs(gap).max() < 0.1  # fresh noise (σ 0.01 mm), nothing moved


def test_import_refuses_a_drifted_session_naming_the_drift(setpoints, tmp_path):
    ok(_simulate(setpoints, tmp_path / "t.csv", "--base-again", "end", "--base-drift", "0.2"))
    line = error_line(run("import", tmp_path / "t.csv", "--setpoints", setpoints, "--robot",
                          SAMPLE, "-o", tmp_path / "m.csv"), 1)
    assert "'base' and 'base-end'" in line and "drifted" in line
    apart = float(re.search(r"are (\d+\.\d+) mm apart", line).group(1))
    assert abs(apart - 0.2) < 0.05  # the 0.2 mm asked for, give or take the noise
    assert not (tmp_path / "m.csv").exists()


def test_drift_options_are_checked_before_any_work(setpoints, tmp_path):
    line = error_line(run_main("simulate", "--robot", SAMPLE, setpoints, "--base-drift", "0.2",
                               "-o", tmp_path / "t.csv"), 2)
    assert "--base-again TAG" in line
    line = error_line(run_main("simulate", "--robot", SAMPLE, setpoints, "--base-again",
                               "end,2", "-o", tmp_path / "t.csv"), 2)
    assert "--base-again" in line
    error_line(run_main("simulate", "--robot", SAMPLE, setpoints, "--base-again", "end",
                        "--base-drift", "-1", "-o", tmp_path / "t.csv"), 2)
    assert not (tmp_path / "t.csv").exists()


def test_the_demo_checks_the_drift_and_carries_it_to_the_report(demo_run):
    """The demo measures the base references twice: its import passes the drift check, the
    calibration and the report carry the note's displacement and limit."""
    work, _ = demo_run
    rows = pd.read_csv(work / "tracker.csv")
    assert set(rows.pose_id[rows.pose_id.str.startswith("base")]) == {"base", "base-end"}
    note = measurement_columns(work / "measurements.csv").notes["drift"]
    assert note["compared"] == 2 and note["sets"] == ["base", "base-end"] and note["passed"] is True
    assert 0 < note["displacement"] < note["limit"] < 0.2
    cal = yaml.safe_load((work / "cal-complete.yaml").read_text())
    assert cal["measurements"]["drift"]["displacement"] == note["displacement"]
    assert cal["measurements"]["drift"]["limit"] == note["limit"]
    text = re.sub(r"<[^>]+>", " ", (work / "report.html").read_text())
    assert "2 base-reference sets compared (largest between base and base-end)" in text
    assert f"largest displacement {note['displacement']:.4f} mm" in text
    shown = re.search(r"base-end\): largest displacement [^;]*?, limit (\d+\.\d+) mm", text)
    assert shown, "the limit is not shown"
    assert float(shown.group(1)) == pytest.approx(note["limit"], rel=1e-3)
    assert "no drift check" not in text


def test_demo_verbose_prints_every_steps_output(tmp_path):
    from prrucal.virtual import demo as dm

    res = run_main("demo", "--workdir", tmp_path / "demo", "--verbose")
    assert res.exit_code == 0, res.stderr
    out = res.stdout + res.stderr
    for what, args in dm.steps():  # each step announced with its command
        assert f"# {what}\n$ prrucal {shlex.join(args)}\n" in out, what
    assert "2 base-reference sets (base, base-end): largest displacement" in out  # import's
    assert "3 targets, 3 base references" in res.stdout  # check's output, on stdout
    assert "residual RMS / max after" in out  # identify's table
    assert len(out.splitlines()) > 40  # more than the quiet demo's at most 40 lines
