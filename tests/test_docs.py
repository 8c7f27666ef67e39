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


ISSUE = re.compile(r"\bissues? #?\d+|\bgh-\d+|\bpull request #?\d+", re.IGNORECASE)
STEP = re.compile(r"\bsteps? (\d+)", re.IGNORECASE)


def test_no_page_cites_an_issue_or_a_step_it_does_not_number():
    """A reader cannot look up an issue number, nor a "step 7" that the page itself does
    not number (a heading ``## 7.`` or a campaign comment ``# 7.``)."""
    for page in [*sorted(DOCS.glob("*.md")), ROOT / "README.md"]:
        text = page.read_text(encoding="utf-8")
        prose = re.sub(r"```.*?```|`[^`\n]*`", "", text, flags=re.DOTALL)  # not in code
        assert ISSUE.findall(text) == [], page.name
        assert re.findall(r"(?<![\w&/])#\d+\b", prose) == [], page.name
        numbered = set(re.findall(r"^\s*#+\s*(\d+)\.", text, re.MULTILINE))
        assert [n for n in STEP.findall(text) if n not in numbered] == [], page.name


def test_tracker_files_sample_exports_import_as_the_page_says(tmp_path):
    """The literal SA and Leica exports of the Tracker files page, saved as the software
    saves them (the Leica file in cp1252 with CRLF), import with the page's setpoints: the
    same 9 target points from both, the SA file's two base-reference sets compared, the
    Leica file's U(95), reflector and weather carried."""
    from prrucal.measurement.tracker import import_tracker

    text = (DOCS / "tracker-files.md").read_text(encoding="utf-8")
    setpoints, sa, leica = re.findall(r"```text\n(.*?)```",
                                      text[text.index("## Sample exports"):], re.DOTALL)
    (tmp_path / "setpoints.csv").write_text(setpoints)
    (tmp_path / "export.txt").write_text(sa)
    (tmp_path / "export.csv").write_bytes(leica.replace("\n", "\r\n").encode("cp1252"))
    robot = load_robot(ROOT / "sample_data" / "robot.yaml")
    tables = {}
    for name in ("export.txt", "export.csv"):
        table, report = import_tracker(tmp_path / name, tmp_path / "setpoints.csv", robot)
        poses = table[~table["pose_id"].str.startswith("base")]
        assert sorted(set(poses["pose_id"])) == ["P001", "P002", "P003"] and len(poses) == 9
        tables[name] = (poses.sort_values(["pose_id", "target"]), table, report)
    (sa_poses, sa_table, sa_report), (le_poses, le_table, _) = tables.values()
    np.testing.assert_array_equal(sa_poses[["x", "y", "z"]].to_numpy(float),
                                  le_poses[["x", "y", "z"]].to_numpy(float))
    assert sorted(set(sa_table["pose_id"])) == ["P001", "P002", "P003", "base", "base-end"]
    assert any("2 base-reference sets (base, base-end)" in line
               for line in sa_report.summary())
    np.testing.assert_allclose(le_table[["sx", "sy", "sz"]].to_numpy(float), 0.012)
    assert set(le_table["reflector"]) == {"TMC 30-B #5320"}
    assert {"temperature", "pressure", "humidity", "time"} <= set(le_table.columns)


def _svg_texts(svg: str) -> list[str]:
    return sorted(re.findall(r"<text[^>]*>([^<]+)</text>", svg))


def test_robot_yaml_page_shows_the_sample_machine_with_its_names():
    """The drawing is on the page, and names the slider axes, U centres, targets and base
    references of the sample with the sample's lengths."""
    page = (DOCS / "robot-yaml.md").read_text()
    assert re.search(r"!\[[^\]]+\]\(machine\.svg\)", page)
    texts = _svg_texts((DOCS / "machine.svg").read_text(encoding="utf-8"))
    robot = yaml.safe_load((ROOT / "sample_data" / "robot.yaml").read_text())
    g = robot["geometry"]
    for label in (f"r1 = {g['base_radius']:g}", f"r2 = {g['platform_radius']:g}",
                  f"l1 = {g['link1']:g}", f"l2 = {g['link2']:g}",
                  f"h = {g['reference_height']:g}", "A1", "A2", "A3", "B2", "B3",
                  *robot["targets"], "BR1"):
        assert any(label == t or label in t.split(", ") for t in texts), label
    assert not set(robot["base_references"]) & {"A1", "A2", "A3"}  # not the slider axes


def test_machine_drawing_is_what_its_script_draws():
    """docs/machine.svg is docs/machine_drawing.py's drawing of the sample robot: the same
    labels; with the matplotlib version that drew it, the same file."""
    import matplotlib

    spec = importlib.util.spec_from_file_location("machine_drawing", DOCS / "machine_drawing.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    drawn = module.draw(load_robot(ROOT / "sample_data" / "robot.yaml"))
    committed = (DOCS / "machine.svg").read_text(encoding="utf-8")
    assert _svg_texts(drawn) == _svg_texts(committed)
    if f"Matplotlib v{matplotlib.__version__}," in committed:
        assert drawn == committed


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


def test_api_page_has_every_exported_name_under_that_name_and_no_raw_role(site):
    """One heading per exported callable, titled with the name a user imports (not the
    library's internal path); the docstrings' Sphinx roles became code or links."""
    api = (site / "api" / "index.html").read_text()
    headings = dict(re.findall(r'<h\d id="prrucal\.(\w+)"[^>]*>\s*<span class="doc '
                               r'doc-object-name[^"]*">([^<]+)</span>', api))
    names = [n for n in prrucal.__all__ if callable(getattr(prrucal, n))]
    assert len(names) >= 40
    assert {n: headings.get(n) for n in names} == {n: n for n in names}
    assert re.search(r'<a href="#prrucal\.identify_errors"><code>identify_errors</code></a>',
                     api)  # a role in a docstring, linked to the exported name's section
    for page in site.rglob("*.html"):
        raw = re.findall(r":(?:func|class|data|meth|attr|mod|exc|obj):", page.read_text())
        assert raw == [], page


def test_every_exported_function_says_what_it_returns():
    """A docstring of more than one line; a ``:returns:`` field unless it returns None."""
    import inspect

    for name in prrucal.__all__:
        obj = getattr(prrucal, name)
        if not inspect.isfunction(obj):
            continue
        func = getattr(obj, "__wrapped__", obj)
        doc = inspect.getdoc(func) or ""
        assert len(doc.splitlines()) > 1, name
        if inspect.signature(func).return_annotation not in ("None", None):
            assert ":returns:" in doc, name


def _probe(site: Path, page: str, measure: str, tmp_path: Path, width: int = 1200
           ) -> tuple[dict[str, str], str]:
    """What a reader sees: ``measure`` (JavaScript giving ``name=number`` text) run in the
    built page by headless Chromium once it has loaded; its values and the page's DOM."""
    html_page = site / page / "index.html"
    probe = ("<script>addEventListener('load',()=>{document.body.setAttribute('data-probe',"
             f"(()=>{{{measure}}})())}})</script>")
    html = html_page.read_text().replace("</body>", probe + "</body>")
    (html_page.parent / "probe.html").write_text(html)
    dom = subprocess.run([CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu",
                          f"--user-data-dir={tmp_path / 'profile'}",
                          f"--window-size={width},3000", "--virtual-time-budget=5000",
                          "--dump-dom", (html_page.parent / "probe.html").as_uri()],
                         capture_output=True, text=True, timeout=120, check=True).stdout
    values = re.search(r'data-probe="([^"]*)"', dom).group(1)
    return dict(re.findall(r"(\w+)=(\d+)", values)), dom


@pytest.mark.skipif(CHROMIUM is None, reason="chromium is not installed")
def test_guide_renders_in_chromium_within_the_text_column(site, tmp_path):
    """The Guide's text and the report screenshot, no line wider than the page."""
    values, dom = _probe(site, "guide", (
        "const w=document.documentElement.clientWidth;"
        "const wide=[...document.querySelectorAll('article p, article li, article h2')]"
        ".filter(e=>e.getBoundingClientRect().right>w+1).length;"
        "const img=[...document.images].filter(i=>i.complete&&i.naturalWidth>0).length;"
        "return `wide=${wide} images=${img}`;"), tmp_path)
    assert values == {"wide": "0", "images": "1"}
    assert "The drift check" in dom and "Identify the geometric errors" in dom


LAYOUT = ("const keys=[...document.querySelectorAll('article table td:first-child code')];"
          "const broken=keys.filter(c=>c.getClientRects().length>1).length;"
          "const pre=[...document.querySelectorAll('article pre > code')];"
          "const clipped=pre.filter(c=>c.scrollWidth>c.clientWidth+1).length;"
          "const img=[...document.images].filter(i=>i.complete&&i.naturalWidth>0).length;"
          "return `keys=${keys.length} broken=${broken} code=${pre.length} "
          "clipped=${clipped} images=${img}`;")


@pytest.mark.skipif(CHROMIUM is None, reason="chromium is not installed")
@pytest.mark.parametrize(("page", "images"), [("", 0), ("robot-yaml", 1), ("api", 0)])
def test_code_and_table_keys_fit_on_a_laptop_screen(site, tmp_path, page, images):
    """At 1440 px: no code block cut off (the workflow diagram on the home page, the API's
    examples), no name in a table's first column broken over two lines (robot.yaml's keys,
    the API's names), and the robot.yaml page shows the machine's drawing."""
    values, _ = _probe(site, page, LAYOUT, tmp_path, width=1440)
    assert int(values["code"]) >= 2 and values["clipped"] == "0", values
    assert values["broken"] == "0", values
    assert int(values["images"]) == images, values
    if page:
        assert int(values["keys"]) >= 15, values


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
