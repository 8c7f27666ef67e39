"""Shared helpers of the CLI tests: run prrucal in-process and check the outcome."""

from __future__ import annotations

import contextlib
import io
import os
import shutil
import sys
from pathlib import Path
from types import SimpleNamespace

from typer.testing import CliRunner

from prrucal.cli import app
from prrucal.cli.app import main

SAMPLE = Path(__file__).resolve().parent.parent / "sample_data" / "robot.yaml"
runner = CliRunner()


def run(*args: object, input: str | None = None):
    """Invoke ``prrucal ARGS`` in-process; Path arguments are passed as text."""
    return runner.invoke(app, [str(a) for a in args], input=input)


def run_main(*args: object, input: str | None = None) -> SimpleNamespace:
    """``prrucal ARGS`` through the console entry point itself, in-process: the option
    parser's errors are one line as the user sees them (CliRunner prints click's usage box
    instead). Returns ``exit_code``, ``stdout``, ``stderr``, ``exception`` (None)."""
    out, err = io.StringIO(), io.StringIO()
    stdin = io.TextIOWrapper(io.BytesIO((input or "").encode()), encoding="utf-8")
    saved = sys.argv, sys.stdin
    sys.argv, sys.stdin = ["prrucal", *map(str, args)], stdin
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            main()
        code = 0
    except SystemExit as exc:
        code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
    finally:
        sys.argv, sys.stdin = saved
    return SimpleNamespace(exit_code=code, stdout=out.getvalue(), stderr=err.getvalue(),
                           exception=None)


def ok(result):
    """Assert a successful run (exit 0, no uncaught exception); returns the result."""
    assert result.exception is None or isinstance(result.exception, SystemExit), (
        f"uncaught {result.exception!r}\n{result.stderr}")
    assert result.exit_code == 0, f"exit {result.exit_code}\nstderr: {result.stderr}"
    assert "Traceback" not in result.stderr
    return result


def error_line(result, code: int = 1) -> str:
    """Exit ``code`` (1: bad data, 2: bad option) with exactly one ``prrucal: error:`` line and
    no traceback; returns it."""
    assert result.exception is None or isinstance(result.exception, SystemExit), (
        f"uncaught {result.exception!r}")
    assert result.exit_code == code, f"exit {result.exit_code}\nstderr: {result.stderr}"
    assert "Traceback" not in result.stderr + result.stdout
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith("prrucal: error: "), lines[0]
    return lines[0]


def calibrated_folder(folder: Path, delivered: bool = False) -> Path:
    """Fill ``folder`` with the sample robot.yaml, poses, setpoints, tracker.csv,
    measurements.csv and cal.yaml (complete model, 12 simulated poses); with ``delivered``
    also comp.yaml (a 3×3×3 grid) and a virtual machine's truth.yaml (with t2.csv); returns it."""
    shutil.copy(SAMPLE, folder / "robot.yaml")
    r = ("--robot", "robot.yaml")
    here = Path.cwd()
    os.chdir(folder)
    try:
        ok(run("plan", *r, "--count", 12, "--seed", 5, "-o", "poses.csv"))
        ok(run("ik", *r, "poses.csv", "-o", "setpoints.csv"))
        ok(run("simulate", *r, "setpoints.csv", "--seed", 1, "-o", "tracker.csv"))
        ok(run("import", "tracker.csv", "--setpoints", "setpoints.csv", *r,
               "-o", "measurements.csv"))
        ok(run("identify", *r, "measurements.csv", "-o", "cal.yaml"))
        if delivered:
            ok(run("compensate", *r, "-c", "cal.yaml", "--grid",
                   "z=380:420:20,alpha=-5:5:5,beta=-5:5:5", "-o", "comp.yaml"))
            ok(run("simulate", "setpoints.csv", *r, "--truth", "truth.yaml", "-o", "t2.csv"))
    finally:
        os.chdir(here)
    return folder
