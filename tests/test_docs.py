"""The docs site: every Guide block runs, the command reference lists every option of every
command, robot.yaml's reference has every key, and the built site renders in a browser."""

from __future__ import annotations

import importlib
import importlib.util
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

import prrucal
from prrucal.model.robot import KEYS, TARGET_KEYS, load_robot

ROOT = Path(__file__).resolve().parent.parent
DOCS = ROOT / "docs"
MAIN = "import sys; from prrucal.cli import main; sys.argv[0] = 'prrucal'; main()"
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")


def blocks(page: str, *langs: str) -> list[tuple[str, str]]:
    """(language, code) of the fenced blocks of a docs page, in order."""
    text = (DOCS / page).read_text(encoding="utf-8")
    return [(m[0], m[1]) for m in re.findall(r"```(\w+)\n(.*?)```", text, re.S) if m[0] in langs]


def hook():
    spec = importlib.util.spec_from_file_location("cli_reference",
                                                  DOCS / "hooks" / "cli_reference.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def shims(folder: Path) -> dict[str, str]:
    """An environment whose ``prrucal`` and ``python`` are this tree's, as after pip install."""
    folder.mkdir()
    (folder / "prrucal").write_text(f'#!/bin/sh\nexec "{sys.executable}" -c "{MAIN}" "$@"\n')
    (folder / "python").write_text(f'#!/bin/sh\nexec "{sys.executable}" "$@"\n')
    for f in folder.iterdir():
        f.chmod(0o755)
    return {**os.environ, "PATH": f"{folder}{os.pathsep}{os.environ['PATH']}",
            "PYTHONPATH": str(ROOT)}


@pytest.fixture(scope="module")
def campaign(tmp_path_factory):
    """The Guide's blocks, run in order in one empty folder (shell by bash -e, Python by the
    interpreter): (folder, [(language, code, completed process)])."""
    tmp = tmp_path_factory.mktemp("guide")
    env = shims(tmp / "bin")
    work = tmp / "campaign"
    work.mkdir()
    runs = []
    for lang, code in blocks("guide.md", "bash", "python"):
        args = ["bash", "-e", "-c", code] if lang == "bash" else [sys.executable, "-c", code]
        proc = subprocess.run(args, cwd=work, env=env, capture_output=True, text=True,
                              timeout=600)
        runs.append((lang, code, proc))
        if proc.returncode != 0:
            break
    return work, runs


def test_every_guide_block_runs(campaign):
    work, runs = campaign
    for lang, code, proc in runs:
        assert proc.returncode == 0, f"{lang} block failed:\n{code}\n{proc.stderr[-2000:]}"
    assert len(runs) == len(blocks("guide.md", "bash", "python")) >= 10
    for name in ("cal.yaml", "cal-u.yaml", "compensation.yaml", "after.csv", "report.html"):
        assert (work / name).exists(), name


def test_guide_drift_check_compares_the_two_sets(campaign):
    _, runs = campaign
    drift = next(p for lang, code, p in runs if "base-end" in code)
    assert re.search(r"2 base-reference sets \(base, base-end\): largest displacement",
                     drift.stderr)


def test_guide_python_block_prints_the_validated_figure(campaign):
    work, runs = campaign
    printed = runs[-1][2].stdout
    rms, predicted = map(float, re.findall(r"(\d+\.\d+) mm", printed))
    res = subprocess.run([sys.executable, "-c", MAIN, "validate", "--robot", "robot.yaml",
                          "--calibration", "cal.yaml", "measurements.csv", "--set",
                          "validation", "--json"], cwd=work, capture_output=True, text=True,
                         env={**os.environ, "PYTHONPATH": str(ROOT)}, check=True)
    import json

    figures = json.loads(res.stdout)
    assert rms == pytest.approx(figures["after"]["rms"], abs=6e-5)
    assert predicted == pytest.approx(figures["predicted"]["rms"], abs=6e-5)


def test_command_reference_lists_every_option_of_every_command():
    """From the app itself: each command's section has each of its options' spellings."""
    ref = hook()
    text = ref.reference()
    sections = dict(zip(re.findall(r"^## `([^`]+)`", text, re.M),
                        re.split(r"^## `[^`]+`", text, flags=re.M)[1:]))
    commands = ref.commands()
    assert len(commands) >= 13 and {"prrucal import", "prrucal identify"} <= set(sections)
    for title, cmd, ctx in commands:
        for param in cmd.get_params(ctx):
            if param.param_type_name == "argument":  # by the name --help shows for it
                assert f"`{param.get_help_record(ctx)[0]}`" in sections[title], title
                continue
            for opt in (*param.opts, *param.secondary_opts):
                assert re.search(rf"`[^`]*{re.escape(opt)}\b", sections[title]), (title, opt)
    assert "<!-- prrucal-commands -->" in (DOCS / "commands.md").read_text()


def _key_table() -> dict[str, str]:
    """Rows of the robot.yaml key table: key → required column."""
    text = (DOCS / "robot-yaml.md").read_text()
    start = text.index("| key | required | unit | meaning |")
    rows = {}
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
    return out - {"targets", "base_references"} | {"targets.NAME", "base_references.NAME"} | {
        f"targets.NAME.{k}" for k in TARGET_KEYS}


def test_robot_yaml_reference_documents_every_key_and_no_other():
    rows = _key_table()
    assert set(rows) == _leaf_keys()
    required = {k for k, r in rows.items() if r.startswith("yes")}
    assert required == {"name", "targets.NAME", "base_references.NAME"} | {
        f"geometry.{k}" for k in KEYS[("geometry",)]} | {
        f"limits.{k}" for k in ("actuator", "z", "tilt")}


def test_robot_yaml_examples_load(tmp_path):
    """The sample block is sample_data/robot.yaml (same values), the minimal one loads, and
    so do the optional keys on top of it."""
    yamls = [code for _, code in blocks("robot-yaml.md", "yaml")]
    sample = next(b for b in yamls if b.startswith("name: demo"))
    (tmp_path / "a.yaml").write_text(sample)
    assert load_robot(tmp_path / "a.yaml").sha256 == load_robot(
        ROOT / "sample_data" / "robot.yaml").sha256
    minimal = next(b for b in yamls if b.startswith("name: minimal"))
    (tmp_path / "m.yaml").write_text(minimal)
    assert load_robot(tmp_path / "m.yaml").tracker is None
    optional = next(b for b in yamls if "u_joint" in b)
    base = "".join(line + "\n" for line in minimal.splitlines() if not line.startswith("limits"))
    (tmp_path / "b.yaml").write_text(base + optional)
    robot = load_robot(tmp_path / "b.yaml")
    assert robot.tracker.acceptance_angle == pytest.approx(np.radians(30))
    assert robot.max_condition == 500


def test_every_page_is_in_the_nav_and_every_file_path_exists():
    config = yaml.safe_load((ROOT / "mkdocs.yml").read_text())

    def pages(nav):
        for item in nav:
            value = next(iter(item.values()))
            yield from (pages(value) if isinstance(value, list) else [value])

    listed = set(pages(config["nav"]))
    assert listed == {p.name for p in DOCS.glob("*.md")}
    for page in DOCS.glob("*.md"):
        text = page.read_text()
        for outside in ("../", "shared/", "DESIGN", "METHOD", "STYLE.md"):
            assert outside not in text, (page.name, outside)
        named = set(re.findall(r"`((?:prrucal|tests|bench|sample_data)/[\w./-]+\.\w+)`", text))
        assert sorted(p for p in named if not (ROOT / p).exists()) == [], page.name


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    """The site as ``mkdocs build --strict`` builds it (skipped without the docs extra)."""
    pytest.importorskip("mkdocs")
    pytest.importorskip("material")
    pytest.importorskip("mkdocstrings")
    out = tmp_path_factory.mktemp("site")
    proc = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "-q", "-d",
                           str(out)], cwd=ROOT, capture_output=True, text=True, timeout=600,
                          env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert proc.returncode == 0, proc.stderr
    return out


def test_built_site_has_the_generated_reference_and_the_api(site):
    commands = (site / "commands" / "index.html").read_text()
    for title, cmd, ctx in hook().commands():
        for param in cmd.get_params(ctx):
            if param.param_type_name == "option":
                for opt in (*param.opts, *param.secondary_opts):
                    assert f"{opt}" in commands, (title, opt)
    api = (site / "api" / "index.html").read_text()
    documented = re.findall(r"^::: ([\w.]+)$", (DOCS / "api.md").read_text(), re.M)
    assert len(documented) >= 25
    for name in documented:
        assert f'id="{name}"' in api, name


@pytest.mark.skipif(CHROMIUM is None, reason="chromium is not installed")
def test_guide_renders_in_chromium_within_the_text_column(site, tmp_path):
    """What a reader sees: the Guide's text and the report screenshot, no line wider than
    the page (the measure runs in the page, its result is printed into the DOM)."""
    page = site / "guide" / "index.html"
    probe = ("<script>addEventListener('load',()=>{const w=document.documentElement.clientWidth;"
             "const wide=[...document.querySelectorAll('article p, article li, article h2')]"
             ".filter(e=>e.getBoundingClientRect().right>w+1).length;"
             "const img=[...document.images].filter(i=>i.complete&&i.naturalWidth>0).length;"
             "document.body.setAttribute('data-probe',`wide=${wide} images=${img}`)})</script>")
    html = page.read_text().replace("</body>", probe + "</body>")
    (page.parent / "probe.html").write_text(html)
    url = (page.parent / "probe.html").as_uri()
    dom = subprocess.run([CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu",
                          f"--user-data-dir={tmp_path / 'profile'}", "--window-size=1200,3000",
                          "--virtual-time-budget=5000", "--dump-dom", url],
                         capture_output=True, text=True, timeout=120, check=True).stdout
    probe_values = dict(re.findall(r"(\w+)=(\d+)", re.search(r'data-probe="([^"]*)"',
                                                             dom).group(1)))
    assert probe_values == {"wide": "0", "images": "1"}
    assert "The drift check" in dom and "Identify the geometric errors" in dom


def test_help_is_one_screen_in_workflow_order_pointing_to_the_docs():
    app_module = importlib.import_module("prrucal.cli.app")  # the module, not the Typer app
    res = subprocess.run([sys.executable, "-c", MAIN, "--help"], capture_output=True,
                         text=True, env={**os.environ, "PYTHONPATH": str(ROOT), "COLUMNS": "80"},
                         check=True)
    lines = res.stdout.splitlines()
    assert len(lines) <= 40 and max(map(len, lines)) <= 80
    start = lines.index("Commands:") + 1
    end = lines.index("", start)  # the epilog follows the list
    listed = [line.split()[0] for line in lines[start:end]]
    registered = {c.name or c.callback.__name__.rstrip("_")
                  for c in app_module.app.registered_commands}
    assert set(listed) == registered and registered <= set(app_module.OVERVIEW)
    order = list(app_module.OVERVIEW)
    assert listed == sorted(listed, key=order.index)
    assert listed[:3] == ["check", "plan", "ik"]
    for name in listed:  # one line each, the overview's
        line = next(li for li in lines[start:end] if li.split()[:1] == [name])
        assert line.split(None, 1)[1] == app_module.OVERVIEW[name]
    assert "docs/guide.md" in res.stdout


def test_api_page_file_example_runs_in_the_guides_folder(campaign):
    """The API page's second example reads the Guide's measurement file, one set, weighted."""
    work, _ = campaign
    code = blocks("api.md", "python")[1][1]
    assert 'set_name="calibration"' in code
    proc = subprocess.run([sys.executable, "-c", code], cwd=work, capture_output=True,
                          text=True, timeout=300, env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert proc.returncode == 0, proc.stderr
    assert re.fullmatch(r"\d+ unknowns estimated, converged: True\n", proc.stdout)
    robot = load_robot(work / "robot.yaml")
    from prrucal.deliver.validate import to_json, validate
    from prrucal.fit.calibration import load_calibration

    held_out = prrucal.read_measurements(work / "measurements.csv", robot, set_name="validation")
    ours, cli = (to_json(validate(robot, load_calibration(work / name, robot), held_out))
                 for name in ("cal-python.yaml", "cal.yaml"))  # cal.yaml: the Guide's identify
    assert ours["after"]["rms"] == pytest.approx(cli["after"]["rms"], rel=0.05)
