"""The README: short, nothing outside the project, its campaign parses, its links exist."""

from __future__ import annotations

import json
import re
import shlex
from pathlib import Path

import numpy as np
import typer.main

from prrucal.cli import app
from prrucal.deliver.compensate import grid_nodes, parse_grid
from prrucal.model.robot import load_robot

ROOT = Path(__file__).resolve().parent.parent
README = (ROOT / "README.md").read_text(encoding="utf-8")


def _campaign() -> list[list[str]]:
    """The argument lists of the ten-minute campaign's ``prrucal`` lines."""
    start = README.index("## Ten minutes")
    block = README[README.index("```bash", start):]
    block = block[:block.index("```", 3)].replace("\\\n", " ")
    return [shlex.split(line) for line in block.splitlines() if line.startswith("prrucal ")]


def test_short():
    assert len(README) <= 15_000


def test_names_no_file_outside_the_project():
    for outside in ("../", "shared/", "DESIGN", "METHOD", "STYLE.md", "seed/"):
        assert outside not in README, outside


def test_every_file_and_link_it_names_exists():
    paths = set(re.findall(r"`((?:prrucal|tests|bench|sample_data|docs)/[\w./-]+)`", README))
    paths |= set(re.findall(r"\]\(((?:docs/)[\w./-]+)\)", README))
    assert {"docs/guide.md", "docs/report.png", "docs/tracker-files.md"} <= paths
    assert sorted(p for p in paths if not (ROOT / p).exists()) == []


def test_campaign_lines_parse_with_the_commands_options():
    """Each line of the campaign is a command of the app whose options it accepts (the
    Guide's test runs the same campaign in full)."""
    group = typer.main.get_command(app)
    root = group.context_class(group, info_name="prrucal")
    commands = _campaign()
    assert [a[1] for a in commands] == ["check", "plan", "ik", "simulate", "import",
                                         "identify", "validate", "ik", "compensate", "report"]
    for args in commands:
        cmd = group.get_command(root, args[1])
        cmd.make_context(args[1], args[2:], parent=root)  # raises on an unknown option


def test_commands_table_lists_every_command():
    names = {c.name or c.callback.__name__.rstrip("_") for c in app.registered_commands}
    listed = set(re.findall(r"^\| `([a-z]+)` \|", README, re.M))
    assert names <= listed


def test_example_grids_lie_inside_the_sample_limits():
    robot = load_robot(ROOT / "sample_data" / "robot.yaml")
    grids = re.findall(r'--grid "([^"]+)"', README)
    assert grids
    for text in grids:
        nodes = grid_nodes(parse_grid(text))
        assert nodes[:, 0].min() >= robot.z_limits[0] and nodes[:, 0].max() <= robot.z_limits[1]
        assert np.abs(np.radians(nodes[:, 1:])).max() <= robot.tilt


def test_its_figures_are_what_the_demo_writes(demo_run):
    """The held-out figures quoted under "What you get", from the demo's own validation
    file (what its validate step wrote), to the digits the README shows."""
    work, _ = demo_run
    figures = json.loads((work / "validation-complete.json").read_text())
    quoted = re.search(r"(\d+\.\d+) mm RMS nominal\s+against\s+(\d+\.\d+) mm calibrated\s+"
                       r"\((\d+\.\d+) mm predicted\)", README)
    assert quoted, "the README no longer quotes the demo's held-out figures"
    for shown, key in zip(quoted.groups(), ("before", "after", "predicted")):
        digits = len(shown.split(".")[1])
        assert float(shown) == round(figures[key]["rms"], digits), key
