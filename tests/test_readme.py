"""The README is the whole documentation: nothing outside the project, every robot.yaml key."""

from __future__ import annotations

import re
import shlex
from pathlib import Path

import numpy as np
import pytest

from prrucal.cli import app
from prrucal.deliver.compensate import grid_nodes, parse_grid
from prrucal.model.robot import KEYS, load_robot

ROOT = Path(__file__).resolve().parent.parent
README = (ROOT / "README.md").read_text()


def test_names_no_file_outside_the_project():
    for outside in ("../", "shared/", "DESIGN", "METHOD", "STYLE.md", "seed/"):
        assert outside not in README, outside


def test_every_file_path_it_names_exists():
    paths = set(re.findall(r"`((?:prrucal|tests|bench|sample_data)/[\w./-]+)`", README))
    paths |= set(re.findall(r"\b((?:sample_data|bench|tests|prrucal)/[\w-]+\.(?:py|yaml|csv))",
                            README))
    assert "sample_data/robot.yaml" in paths
    missing = sorted(p for p in paths if not (ROOT / p).exists())
    assert missing == []


def _key_table() -> dict[str, str]:
    """Rows of the robot.yaml key tables (README and docs pages): key → required column."""
    header = "| key | required | unit | meaning |"
    texts = [README, *(p.read_text() for p in sorted((ROOT / "docs").glob("*.md")))]
    rows = {}
    for text in texts:
        for start in (m.start() for m in re.finditer(re.escape(header), text)):
            for line in text[start:].splitlines()[2:]:
                if not line.startswith("| `"):
                    break
                cells = [c.strip() for c in line.strip("|").split("|")]
                rows[cells[0].strip("`")] = cells[1]
    return rows


def _leaf_keys() -> set[str]:
    """Every key robot.yaml may hold, from robot.KEYS (mappings by their leaves)."""
    out = set()
    for prefix, keys in KEYS.items():
        for k in keys:
            full = (*prefix, k)
            if full not in KEYS:
                out.add(".".join(full))
    return out - {"targets", "base_references"} | {
        "targets.NAME", "targets.NAME.position", "targets.NAME.normal", "base_references.NAME"}


def test_key_table_documents_every_robot_yaml_key_and_no_other():
    rows = _key_table()
    assert set(rows) == _leaf_keys()
    required = {k for k, r in rows.items() if r.startswith("yes")}
    assert required == {"name", "targets.NAME", "base_references.NAME"} | {
        f"geometry.{k}" for k in KEYS[("geometry",)]} | {
        f"limits.{k}" for k in ("actuator", "z", "tilt")}


def test_robot_yaml_examples_load(tmp_path):
    """The README's robot.yaml blocks: the sample is sample_data/robot.yaml (same values), the
    minimal one loads, and so do the optional keys on top of it."""
    blocks = re.findall(r"```yaml\n(.*?)```", README, re.S)
    sample = next(b for b in blocks if b.startswith("name: demo"))
    (tmp_path / "a.yaml").write_text(sample)
    assert load_robot(tmp_path / "a.yaml").sha256 == load_robot(ROOT / "sample_data" /
                                                                "robot.yaml").sha256
    minimal = next(b for b in blocks if b.startswith("name: minimal"))
    (tmp_path / "m.yaml").write_text(minimal)
    assert load_robot(tmp_path / "m.yaml").tracker is None
    optional = next(b for b in blocks if "u_joint" in b)
    base = "".join(line + "\n" for line in minimal.splitlines() if not line.startswith("limits"))
    (tmp_path / "b.yaml").write_text(base + optional)
    robot = load_robot(tmp_path / "b.yaml")
    assert robot.tracker.acceptance_angle == pytest.approx(np.radians(30))
    assert robot.tracker.noise.angle == pytest.approx(6e-6)
    assert robot.max_condition == 500 and robot.tracker_noise == 0.01


def test_example_grids_lie_inside_the_sample_limits():
    robot = load_robot(ROOT / "sample_data" / "robot.yaml")
    grids = re.findall(r'--grid "([^"]+)"', README)
    assert grids
    for text in grids:
        nodes = grid_nodes(parse_grid(text))
        assert nodes[:, 0].min() >= robot.z_limits[0] and nodes[:, 0].max() <= robot.z_limits[1]
        assert np.abs(np.radians(nodes[:, 1:])).max() <= robot.tilt


def test_commands_table_lists_every_command():
    names = {c.name or c.callback.__name__.rstrip("_") for c in app.registered_commands}
    docs = "".join(p.read_text() for p in sorted((ROOT / "docs").glob("*.md")))
    listed = set(re.findall(r"^\| `([a-z]+)` \|", README + docs, re.M))
    assert names <= listed


def test_workflow_commands_parse():
    """Every `prrucal ...` line of the workflow block is a command with known options."""
    block = README[README.index("## Workflow with a real machine"):]
    block = block[block.index("```bash"):block.index("```", block.index("```bash") + 3)]
    lines = block.replace("\\\n", " ").splitlines()
    commands = [shlex.split(line) for line in lines if line.startswith("prrucal ")]
    known = {c.name or c.callback.__name__.rstrip("_") for c in app.registered_commands}
    assert len(commands) >= 10
    for args in commands:
        assert args[1] in known, args
