"""The Monte Carlo study: one trial's rows and what they must show."""

from __future__ import annotations

import io
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from helpers_cli import SAMPLE, error_line, ok, run
from rich.console import Console

from prrucal.cli import common as cli
from prrucal.virtual import study


def test_one_trial(sample_robot):
    rows = study.run_trial(sample_robot, study.StudyConfig(poses=30), trial=0)
    assert [(r["machine"], r["model"]) for r in rows] == [
        (m, k) for m in study.MACHINES for k in ("complete", "u-ignored")]
    for r in rows:
        # calibration removes most of the error; what is left is noise-level (σ = 0.01 mm)
        assert r["after"] < 0.05 * r["before"]
        assert r["after"] < 0.02
    # the two machines differ only by the U defects, which matter little before calibration
    with_u, perfect = rows[0]["before"], rows[2]["before"]
    assert with_u == pytest.approx(perfect, rel=0.02)


def test_summary_has_mean_and_spread(sample_robot):
    trials = study.run_study(sample_robot, study.StudyConfig(trials=2, poses=30))
    summary = study.summarise(trials)
    assert len(summary) == 4
    assert (summary["trials"] == 2).all()
    assert (summary["improvement_mean"] > 90).all()
    assert summary[["before_std", "after_std"]].notna().all().all()


# ---------------------------------------------------------------- where the trials run

STUDY = ("study", "--trials", "2", "--poses", "12", "--seed", "5")


def _table(tmp_path, name: str, *extra: object) -> str:
    out = tmp_path / name
    ok(run(*STUDY, *extra, "-o", out))
    return out.read_text()


def test_scheduler_gives_the_table_of_one_process(tmp_path):
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False,
                                  dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        with distributed.get_task_stream(client) as stream:
            on_cluster = _table(tmp_path, "cluster.csv", "--scheduler",
                                cluster.scheduler_address)
        ran = [t for t in stream.data if "run_trial" in str(t["key"])]
    assert len(ran) == 2  # the trials did run on the cluster
    assert on_cluster == _table(tmp_path, "local.csv", "--jobs", "1")
    assert len(on_cluster.splitlines()) == 5  # header + 2 machines × 2 models


def test_scheduler_unreachable_is_one_line(tmp_path, monkeypatch):
    pytest.importorskip("distributed")
    monkeypatch.setattr(study, "CONNECT_TIMEOUT", 0.5)
    line = error_line(run(*STUDY, "--scheduler", "tcp://127.0.0.1:1", "-o", tmp_path / "s.csv"))
    assert "cannot reach the Dask scheduler at tcp://127.0.0.1:1" in line
    assert list(tmp_path.iterdir()) == []


def test_scheduler_without_distributed_is_one_line(monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed → ImportError
    line = error_line(run(*STUDY, "--scheduler", "tcp://127.0.0.1:8786"))
    assert "pip install 'prrucal[distributed]'" in line


def test_jobs_and_scheduler_exclude_each_other():
    assert "not both" in error_line(run(*STUDY, "--jobs", "2", "--scheduler", "tcp://x:1"),
                                    code=2)


# ---------------------------------------------------------------- progress and Ctrl-C


@pytest.mark.parametrize("args", [
    ("study", "--trials", "3", "--poses", "12"),  # stopped after the first trial
    ("plan", "--robot", SAMPLE, "--count", "12", "--validation", "3"),
], ids=["study", "plan"])
def test_interrupt_from_progress_leaves_no_output(tmp_path, monkeypatch, args):
    calls = []

    def interrupted(self, done, total):  # Ctrl-C while the work reports its progress
        calls.append(done)
        raise KeyboardInterrupt

    monkeypatch.setattr(cli.LazyProgress, "__call__", interrupted)
    res = run(*args, "-o", tmp_path / "out.csv")
    assert calls == [1]
    assert res.exit_code == 130
    assert res.stderr == "prrucal: interrupted\n"
    assert list(tmp_path.iterdir()) == []  # no output, no temporary file


def _children(pid: int) -> list[str]:
    path = Path(f"/proc/{pid}/task/{pid}/children")
    return path.read_text().split() if path.exists() else []


@pytest.mark.skipif(not Path(f"/proc/{os.getpid()}/task/{os.getpid()}/children").exists(),
                    reason="needs /proc/PID/task/PID/children to see the worker processes")
def test_ctrl_c_stops_a_parallel_study(tmp_path):
    out = tmp_path / "study.csv"
    proc = subprocess.Popen(
        [sys.executable, "-c", "from prrucal.cli import main; main()", "study", "--trials",
         "200", "--poses", "12", "--jobs", "2", "-o", str(out)],
        stderr=subprocess.PIPE, text=True, start_new_session=True)
    deadline = time.monotonic() + 30
    while len(_children(proc.pid)) < 2 and time.monotonic() < deadline:
        time.sleep(0.05)  # until the worker processes run trials
    assert proc.poll() is None, proc.stderr.read()
    time.sleep(0.3)
    os.killpg(proc.pid, signal.SIGINT)  # what Ctrl-C does: the whole process group
    _, stderr = proc.communicate(timeout=30)
    assert proc.returncode == 130
    assert stderr == "prrucal: interrupted\n"  # no traceback from the workers either
    assert list(tmp_path.iterdir()) == []


def test_progress_shows_on_a_terminal_only(monkeypatch):
    screen = io.StringIO()
    monkeypatch.setattr(cli, "err", Console(file=screen, force_terminal=True, width=80))
    with cli.LazyProgress("trials") as progress:
        progress(1, 4)
    assert "trials" in screen.getvalue()
    with cli.LazyProgress("identifying", busy=True):  # shown before any report
        assert "identifying" in screen.getvalue()
    pipe = io.StringIO()
    monkeypatch.setattr(cli, "err", Console(file=pipe, width=80))
    with cli.LazyProgress("trials", busy=True) as progress:
        progress(1, 4)
    assert pipe.getvalue() == ""


def test_interrupted_demo_step_stops_the_demo(tmp_path, monkeypatch):
    def interrupted(self, done, total):  # Ctrl-C in the first step that reports progress
        raise KeyboardInterrupt

    monkeypatch.setattr(cli.LazyProgress, "__call__", interrupted)
    res = run("demo", "--workdir", tmp_path)
    assert res.exit_code == 130
    lines = [line for line in res.stderr.splitlines() if line.strip()]
    assert lines[-1] == "prrucal: interrupted"
    assert lines.count("prrucal: interrupted") == 1
    assert "error" not in res.stderr
