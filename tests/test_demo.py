"""`prrucal demo` as a user runs it with its output redirected: copyable commands, step 7."""

from __future__ import annotations

import os
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

from prrucal import demo as dm

LONG = "a folder with spaces and a rather long name that would wrap/at eighty columns"


@pytest.fixture(scope="module")
def demo_run(tmp_path_factory):
    """The installed console script, stdout and stderr redirected to files (no terminal)."""
    work = tmp_path_factory.mktemp("demo") / LONG
    exe = Path(sys.executable).with_name("prrucal")
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "prrucal.cli"]
    env = {k: v for k, v in os.environ.items() if k not in ("COLUMNS", "LINES")}
    res = subprocess.run([*cmd, "demo", "--workdir", str(work)], capture_output=True, text=True,
                         timeout=300, env=env)
    assert res.returncode == 0, res.stderr
    return work, res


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
