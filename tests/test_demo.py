"""`prrucal demo` as a user runs it with its output redirected: copyable commands, step 7.

The run is the session fixture ``demo_run`` (conftest.py), shared with the report tests.
"""

from __future__ import annotations

import json
import shlex

import yaml

from prrucal.virtual import demo as dm


def test_printed_commands_are_whole_lines_that_parse_back(demo_run):
    _, res = demo_run
    printed = [line[2:] for line in res.stderr.splitlines() if line.startswith("$ ")]
    expected = [["prrucal", *args] for _, args in dm.steps()]
    assert [shlex.split(line) for line in printed] == expected
    assert any(len(line) > 100 for line in printed)   # long enough to have wrapped at 80


def test_work_folder_is_printed_whole_and_quoted(demo_run):
    work, res = demo_run
    line = next(line for line in res.stderr.splitlines() if line.startswith("The commands run"))
    assert shlex.split(line.removeprefix("The commands run in ").removesuffix(":")) == [
        str(work.resolve())]


def test_step_7_re_measures_the_same_machine_and_prints_the_validate_table(demo_run):
    work, res = demo_run
    for name in ("corrected.csv", "tracker-after.csv", "after.csv", "truth.yaml"):
        assert (work / name).is_file(), name
    steps = [args for _, args in dm.steps()]
    assert steps[-3][steps[-3].index("--machine"):][:2] == ["--machine", "truth.yaml"]
    assert "--commanded" in steps[-1] and "-o" not in steps[-1]
    assert "achieved " in res.stdout and "per target" in res.stdout   # validate's table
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
