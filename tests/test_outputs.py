"""What the user keeps (issue 20 items 3, 4, 7): an -o that is an input is refused before
anything is read, write errors name the output, outputs follow the umask."""

from __future__ import annotations

import os
import stat
import time
import tracemalloc
from pathlib import Path

import pytest
from helpers_cli import calibrated_folder, error_line, ok, run

from prrucal.errors import PrrucalError
from prrucal.io import load_yaml, write_text


@pytest.fixture(scope="module")
def folder(tmp_path_factory) -> Path:
    return calibrated_folder(tmp_path_factory.mktemp("outputs"), delivered=True)


R = ("-r", "robot.yaml")
CASES = [  # (command line, the input -o names)
    (("check", "robot.yaml"), "robot.yaml"),
    (("ik", "poses.csv", *R), "poses.csv"),
    (("ik", "poses.csv", *R), "robot.yaml"),
    (("ik", "poses.csv", *R, "--compensation", "comp.yaml"), "comp.yaml"),
    (("fk", "setpoints.csv", *R, "-c", "cal.yaml"), "cal.yaml"),
    (("plan", *R, "--count", "10"), "robot.yaml"),
    (("simulate", "setpoints.csv", *R), "setpoints.csv"),
    (("simulate", "setpoints.csv", *R, "--machine", "truth.yaml"), "truth.yaml"),
    (("import", "tracker.csv", "--setpoints", "setpoints.csv", *R), "tracker.csv"),
    (("identify", "measurements.csv", *R), "measurements.csv"),
    (("validate", "measurements.csv", *R, "-c", "cal.yaml"), "cal.yaml"),
    (("compensate", *R, "-c", "cal.yaml", "poses.csv"), "poses.csv"),
    (("report", "measurements.csv", *R, "-c", "cal.yaml"), "measurements.csv"),
    (("study", *R, "--trials", "2"), "robot.yaml"),
]


def snapshot(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in folder.iterdir() if p.is_file()}


@pytest.mark.parametrize(("args", "target"), CASES)
def test_an_output_that_is_an_input_is_refused_by_identity(folder, monkeypatch, args, target):
    """-o names the input through a symbolic link: another spelling, the same file."""
    monkeypatch.chdir(folder)
    link = Path(f"link-{target}")
    if not link.exists():
        link.symlink_to(target)
    before = snapshot(folder)
    line = error_line(run(*args, "-o", link), code=2)
    assert "is the input file" in line and target in line
    assert snapshot(folder) == before


def test_a_hard_link_is_the_same_file_and_truth_is_checked_too(folder, monkeypatch):
    monkeypatch.chdir(folder)
    if not Path("hard-setpoints.csv").exists():
        os.link("setpoints.csv", "hard-setpoints.csv")
    before = snapshot(folder)
    error_line(run("fk", "setpoints.csv", *R, "-o", "hard-setpoints.csv"), code=2)
    line = error_line(run("simulate", "setpoints.csv", *R, "--truth", "robot.yaml",
                          "-o", "x.csv"), code=2)
    assert "robot.yaml" in line
    assert snapshot(folder) == before


@pytest.mark.skipif(not Path("/dev/full").exists(), reason="needs /dev/full")
@pytest.mark.parametrize("args", [("check", "robot.yaml", "--json"),
                                  ("ik", "poses.csv", *R),
                                  ("compensate", *R, "-c", "cal.yaml", "poses.csv")])
def test_disk_full_names_the_output(folder, monkeypatch, args):
    monkeypatch.chdir(folder)
    line = error_line(run(*args, "-o", "/dev/full"))
    assert "/dev/full: cannot write the output (disk full)" in line


@pytest.mark.parametrize(("umask", "mode"), [(0o022, 0o644), (0o027, 0o640), (0o077, 0o600)])
def test_outputs_follow_the_umask(tmp_path, umask, mode):
    old = os.umask(umask)
    try:
        write_text(tmp_path / "a.txt", "x\n")
        write_text(tmp_path / "a.txt", "y\n")  # replaced: the same rule
        assert stat.S_IMODE((tmp_path / "a.txt").stat().st_mode) == mode
    finally:
        os.umask(old)
    assert (tmp_path / "a.txt").read_text() == "y\n"
    assert [p.name for p in tmp_path.iterdir()] == ["a.txt"]  # no temporary file left


def test_a_command_output_is_group_readable_under_022(folder, monkeypatch):
    monkeypatch.chdir(folder)
    old = os.umask(0o022)
    try:
        ok(run("ik", "poses.csv", *R, "-o", "sp-mode.csv"))
    finally:
        os.umask(old)
    assert stat.S_IMODE(Path("sp-mode.csv").stat().st_mode) == 0o644


# ---------------------------------------------------------------- YAML safety


def alias_bomb(levels: int = 9) -> str:
    text = 'a0: &a0 ["lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol"]\n'
    for k in range(1, levels):
        text += f"a{k}: &a{k} [{', '.join([f'*a{k - 1}'] * 9)}]\n"
    return text


def test_an_alias_bomb_is_refused_within_a_second_and_little_memory(tmp_path):
    path = tmp_path / "bomb.yaml"
    path.write_text(alias_bomb())
    tracemalloc.start()
    started = time.perf_counter()
    with pytest.raises(PrrucalError, match="alias bomb") as info:
        load_yaml(path)
    elapsed = time.perf_counter() - started
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert elapsed < 1.0 and peak < 50e6
    assert info.value.line is not None


def test_aliases_within_the_budget_still_work(tmp_path):
    path = tmp_path / "ok.yaml"
    path.write_text("a: &x [1.0, 2.0, 3.0]\nb: *x\n")
    assert load_yaml(path)[0] == {"a": [1.0, 2.0, 3.0], "b": [1.0, 2.0, 3.0]}


@pytest.mark.parametrize(("value", "match"), [
    ("1" + "0" * 400, "out of range"), ("0x1F", "not a decimal"), ("0o17", "must be a number"),
    ("012", "not a decimal"), ("1_000.5", "not a decimal"), ("1:30", "not a decimal"),
    ("1.0e+308", "is outside"), ("'250.0'", "must be a number"),
])
def test_robot_numbers_are_decimal_and_in_range(folder, tmp_path, value, match):
    text = (folder / "robot.yaml").read_text()
    assert "link1: 250.0" in text
    (tmp_path / "r.yaml").write_text(text.replace("link1: 250.0", f"link1: {value}"))
    line = error_line(run("check", tmp_path / "r.yaml"))
    assert match in line and ":" in line.split("r.yaml", 1)[1]


def test_a_duplicated_key_is_refused_in_every_yaml_file(folder, tmp_path):
    for name, key in (("robot.yaml", "name:"), ("cal.yaml", "model:"),
                      ("truth.yaml", "d_ref:"), ("comp.yaml", "units:")):
        text = (folder / name).read_text()
        line = next(x for x in text.splitlines() if x.startswith(key))
        (tmp_path / name).write_text(text + line + "\n")
    for args in (("check", tmp_path / "robot.yaml"),
                 ("fk", folder / "setpoints.csv", "-r", folder / "robot.yaml", "-c",
                  tmp_path / "cal.yaml"),
                 ("simulate", folder / "setpoints.csv", "-r", folder / "robot.yaml",
                  "--machine", tmp_path / "truth.yaml"),
                 ("ik", folder / "poses.csv", "-r", folder / "robot.yaml",
                  "--compensation", tmp_path / "comp.yaml")):
        assert "duplicate key" in error_line(run(*args))


def test_too_many_targets_are_refused_before_allocating(folder, tmp_path):
    text = (folder / "robot.yaml").read_text()
    many = "".join(f"  X{k}: [1.0, 2.0, 30.0]\n" for k in range(100_000))
    start = text.index("\n", text.index("\ntargets:") + 1) + 1  # after the 'targets:' line
    text = text[:start] + many + text[start:]
    (tmp_path / "r.yaml").write_text(text)
    line = error_line(run("ik", folder / "poses.csv", "-r", tmp_path / "r.yaml"))
    assert "'targets': 100,003 points: at most 1,000 are accepted" in line


def test_a_sigma_below_a_nanometre_is_refused(folder, tmp_path):
    lines = (folder / "measurements.csv").read_text().splitlines()
    header = lines[0] + ",sx,sy,sz"
    rows = [r + ",0.01,0.01,0.01" for r in lines[1:]]
    rows[5] = lines[6] + ",1e-200,0.01,0.01"
    (tmp_path / "m.csv").write_text("\n".join([header, *rows]) + "\n")
    line = error_line(run("identify", tmp_path / "m.csv", "-r", folder / "robot.yaml"))
    assert ":7:" in line and "'sx': 1e-200 is outside 1e-06..10 mm" in line
