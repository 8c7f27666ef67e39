"""Fast start: help, --version and import prrucal load none of the heavy libraries."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from importlib.metadata import version
from pathlib import Path

from helpers_cli import ok, run

from prrucal.cli import app

HEAVY = ("numpy", "pandas", "scipy", "matplotlib", "distributed")
ROOT = Path(__file__).resolve().parent.parent

# In a fresh interpreter: run the CLI's main() for each argument list, then report which of
# the heavy modules had been imported after each.
PROBE = """
import json, sys
from prrucal.cli import main
seen = dict()
for args in json.loads(sys.argv[1]):
    sys.argv = ["prrucal", *args]
    try:
        main()
    except SystemExit:
        pass
    seen[" ".join(args)] = [m for m in HEAVY if m in sys.modules]
print(json.dumps(seen), file=sys.stderr)
""".replace("HEAVY", repr(HEAVY))


def _loaded_after(arg_lists: list[list[str]]) -> dict[str, list[str]]:
    proc = subprocess.run([sys.executable, "-c", PROBE, json.dumps(arg_lists)],
                          capture_output=True, text=True, timeout=60)
    return json.loads(proc.stderr.strip().splitlines()[-1])


def test_help_and_version_import_no_heavy_module():
    commands = sorted(c.name or c.callback.__name__ for c in app.registered_commands)
    assert {"ik", "identify", "study", "demo"} <= set(commands)
    arg_lists = [["--help"], ["--version"], *([c, "--help"] for c in commands)]
    seen = _loaded_after(arg_lists)
    assert set(seen) == {" ".join(a) for a in arg_lists}  # every one was probed
    assert seen == {k: [] for k in seen}


def test_ik_and_fk_load_neither_pandas_nor_scipy(tmp_path):
    # the same probe on commands that do work: they must load numpy (else the probe proves
    # nothing), and their small tables need neither pandas nor scipy (docs: performance)
    robot = str(ROOT / "sample_data" / "robot.yaml")
    setpoints = str(tmp_path / "setpoints.csv")
    seen = _loaded_after([["ik", "--robot", robot, str(ROOT / "sample_data" / "poses.csv"),
                           "-o", setpoints],
                          ["fk", "--robot", robot, setpoints, "-o", str(tmp_path / "fk.csv")]])
    assert len(seen) == 2
    assert (tmp_path / "fk.csv").read_text().startswith("pose_id,x,y,z")
    for loaded in seen.values():
        assert loaded == ["numpy"]


def test_plan_check_and_identify_load_neither_pandas_nor_scipy(tmp_path):
    """The planner's table and the fit's measurement file go through numpy columns (the
    measurements are made first, by other processes: import reads tracker files with
    pandas)."""
    robot = str(ROOT / "sample_data" / "robot.yaml")
    files = {k: str(tmp_path / f"{k}.csv") for k in ("poses", "sp", "tracker", "meas")}
    ok(run("plan", "--robot", robot, "--count", "15", "--validation", "2", "-o",
           files["poses"]))
    ok(run("ik", "--robot", robot, files["poses"], "-o", files["sp"]))
    ok(run("simulate", "--robot", robot, files["sp"], "-o", files["tracker"]))
    ok(run("import", files["tracker"], "--setpoints", files["sp"], "--robot", robot, "-o",
           files["meas"]))
    seen = _loaded_after([["check", robot],
                          ["plan", "--robot", robot, "--count", "12", "-o", files["poses"]],
                          ["identify", "--robot", robot, files["meas"], "--set",
                           "calibration", "--allow-unconverged", "-o",
                           str(tmp_path / "cal.yaml")]])
    assert len(seen) == 3
    assert (tmp_path / "cal.yaml").read_text().startswith("format: prrucal-calibration/1")
    for loaded in seen.values():
        assert loaded == ["numpy"]


def test_import_prrucal_is_light():
    code = (f"import sys, prrucal; print([m for m in {HEAVY!r} if m in sys.modules]); "
            "print(len(prrucal.__all__))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, timeout=60).stdout.split("\n")
    assert out[0] == "[]"
    assert int(out[1]) > 10


def test_version_is_the_package_version():
    declared = re.search(r'^version = "([^"]+)"', (ROOT / "pyproject.toml").read_text(),
                         re.MULTILINE).group(1)
    assert version("prrucal") == declared
    assert ok(run("--version")).stdout == f"prrucal {declared}\n"
