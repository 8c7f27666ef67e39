"""`prrucal demo` as a user runs it with its output redirected, in an empty folder: a short
summary, copyable commands, its files kept in ./prrucal-demo, the reports where it says.

The run is the session fixture ``demo_run`` (conftest.py), shared with the report tests.
"""

from __future__ import annotations

import json
import shlex
from pathlib import Path

import pytest
import yaml
from helpers_cli import error_line, run

from prrucal.errors import PrrucalError
from prrucal.virtual import demo as dm


def test_demo_prints_at_most_40_lines_and_reports_that_exist(demo_run):
    work, res = demo_run
    lines = (res.stdout + res.stderr).splitlines()
    assert len(lines) <= 40, len(lines)
    assert not res.stdout  # the steps' tables only with --verbose
    reports = [line.split(": ", 1)[1] for line in lines if line.startswith("report")]
    assert len(reports) == 2
    for path in reports:  # the printed paths exist, in the kept folder
        assert Path(path).is_file() and Path(path).parent == work.resolve(), path
    assert (work / dm.MARKER).is_file()


def test_demo_refuses_a_folder_it_did_not_write(tmp_path):
    (tmp_path / "mine.txt").write_text("not the demo's\n")
    with pytest.raises(PrrucalError, match="--workdir DIR"):
        dm.prepare(tmp_path)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mine.txt"]  # nothing written
    line = error_line(run("demo", "--workdir", tmp_path))  # one line, exit 1
    assert str(tmp_path) in line and "not empty" in line
    (tmp_path / "file").write_text("x")
    with pytest.raises(PrrucalError, match="is a file"):
        dm.prepare(tmp_path / "file")
    # the hint, followed: a new folder, or one the demo wrote, is taken
    dm.prepare(tmp_path / "new")
    (tmp_path / "new" / "poses.csv").write_text("left from a run\n")
    dm.prepare(tmp_path / "new")
    assert (tmp_path / "new" / "robot.yaml").is_file()


def test_printed_commands_are_whole_lines_that_parse_back(demo_run):
    _, res = demo_run
    printed = [line[2:] for line in res.stderr.splitlines() if line.startswith("$ ")]
    expected = [["prrucal", *args] for _, args in dm.steps()]
    assert [shlex.split(line) for line in printed] == expected
    assert any(len(line) > 100 for line in printed)   # long enough to have wrapped at 80


def test_work_folder_is_printed_whole_and_quoted(demo_run):
    work, res = demo_run
    line = next(line for line in res.stderr.splitlines() if line.startswith("The commands run"))
    assert shlex.split(line.removeprefix("The commands run in ").removesuffix(
        " (--verbose prints their output):")) == [str(work.resolve())]


def test_the_demo_re_measures_the_same_machine_after_compensation(demo_run):
    work, res = demo_run
    for name in ("corrected.csv", "tracker-after.csv", "after.csv", "truth.yaml",
                 "validation-after.json", dm.REPORT_AFTER):
        assert (work / name).is_file(), name
    steps = [args for _, args in dm.steps()]
    assert steps[-4][steps[-4].index("--machine"):][:2] == ["--machine", "truth.yaml"]
    assert "--commanded" in steps[-2] and "--commanded" in steps[-1]
    after = json.loads((work / "validation-after.json").read_text())
    assert after["mode"] == "commanded" and after["before"] is None
    assert f"{after['after']['rms']:.4f}" in res.stderr  # in the summary
    # fresh noise: the two tracker files differ, the base references only by noise
    before = (work / "tracker.csv").read_text().splitlines()
    after = (work / "tracker-after.csv").read_text().splitlines()
    base = [(b, a) for b, a in zip(before, after) if b.startswith("base,")]
    assert len(base) == 3 and all(b != a for b, a in base)
    for b, a in base:
        gap = [abs(float(x) - float(y)) for x, y in zip(b.split(",")[2:], a.split(",")[2:])]
        assert max(gap) < 0.1   # same tracker pose, σ = 0.01 mm noise


def test_every_step_leaves_its_file_and_the_models_improve(demo_run):
    work, res = demo_run
    for name in ("poses.csv", "setpoints.csv", "tracker.csv", "measurements.csv",
                 "cal-complete.yaml", "cal-u-ignored.yaml", "validation-complete.json",
                 "validation-u-ignored.json", "compensation.yaml"):
        assert (work / name).is_file(), name
    for kind in ("complete", "u-ignored"):
        v = json.loads((work / f"validation-{kind}.json").read_text())
        assert v["after"]["rms"] < v["before"]["rms"]
    assert yaml.safe_load((work / "compensation.yaml").read_text())["counts"]["nodes"] > 0
    assert "summary" in res.stderr
    assert not [p.name for p in work.iterdir() if p.name.endswith(".tmp")]
