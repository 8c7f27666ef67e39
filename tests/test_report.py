"""prrucal report: the HTML page built from the demo's data, parsed and rendered."""

from __future__ import annotations

import html
import json
import math
import re
import shutil
import subprocess
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest
import yaml
from helpers_cli import error_line, ok, run

from prrucal.deliver import report as rp
from prrucal.deliver import report_parameters
from prrucal.fit.calibration import drift_fields, load_calibration
from prrucal.model.robot import load_robot

PLOTS = ("plot-residuals", "plot-histograms", "plot-workspace", "plot-parameters")


class Page(HTMLParser):
    """Figures (id → number of <svg> inside), table cells by row header id, all tags seen."""

    def __init__(self) -> None:
        super().__init__()
        self.figures: dict[str, int] = {}
        self.rows: dict[str, list[tuple[str | None, str]]] = {}
        self.tags: list[tuple[str, dict[str, str | None]]] = []
        self.text: list[str] = []
        self._figure: str | None = None
        self._row: str | None = None
        self._cell: dict[str, str | None] | None = None

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        self.tags.append((tag, a))
        if tag == "figure":
            self._figure = a.get("id")
            self.figures[self._figure] = 0
        elif tag == "svg" and self._figure is not None:
            self.figures[self._figure] += 1
        elif tag == "th" and a.get("id"):
            self._row = a["id"]
            self.rows[self._row] = []
        elif tag == "td" and self._row is not None:
            self._cell = a
            self.rows[self._row].append((a.get("data-value"), ""))
        elif tag == "tr":
            self._row = None

    def handle_endtag(self, tag):
        if tag == "figure":
            self._figure = None
        elif tag == "td":
            self._cell = None

    def handle_data(self, data):
        self.text.append(data)
        if self._cell is not None and self._row is not None:
            value, text = self.rows[self._row][-1]
            self.rows[self._row][-1] = (value, text + data)


@pytest.fixture(scope="module")
def demo(demo_run) -> Path:
    """The demo's folder (one run for the session, see conftest.py)."""
    return demo_run[0]


def test_the_demo_says_where_the_report_is(demo_run):
    work, res = demo_run
    assert f"report: {(work / 'report.html').resolve()}" in res.stderr


def parse(path: Path) -> Page:
    page = Page()
    page.feed(path.read_text(encoding="utf-8"))
    return page


def validate_json(work: Path, subset: str) -> dict:
    res = ok(run("validate", "--robot", work / "robot.yaml", "-c", work / "cal-complete.yaml",
                 work / "measurements.csv", "--set", subset, "--json", "--in-sample"))
    return json.loads(res.stdout)


def test_demo_report_has_every_plot_and_is_self_contained(demo):
    page = parse(demo / "report.html")
    assert all(page.figures.get(p) == 1 for p in PLOTS), page.figures
    assert sum(n for n in page.figures.values()) >= 4
    for tag, attrs in page.tags:  # nothing fetched, nothing run
        assert tag not in ("script", "link", "iframe", "img", "object")
        for key in ("src", "href"):
            value = attrs.get(key) or ""
            assert not value or value.startswith("#"), (tag, attrs)
    text = (demo / "report.html").read_text()
    assert "url(http" not in text and "@import" not in text
    assert "&amp;" not in text and "&#x27;" not in " ".join(page.text)  # escaped once
    assert "@page{size:A4" in text


@pytest.mark.parametrize("key, subset", [("held-out", "validation"),
                                         ("calibration", "calibration")])
def test_report_figures_equal_validate_json(demo, key, subset):
    expected = validate_json(demo, subset)
    rows = parse(demo / "report.html").rows
    for model in ("before", "after"):
        cells = rows[f"{key}-{model}"]
        assert cells[1][1] == str(expected[model]["points"])
        for (value, text), stat in zip(cells[2:5], ("rms", "mean", "max")):
            assert float(value) == expected[model][stat]
            assert text == f"{expected[model][stat]:.4f}"
    improvement = rows[f"{key}-after"][5][1]
    assert improvement == f"{expected['improvement_percent']:.1f} %"
    predicted, ratio = rows[f"{key}-after"][6:8]
    assert float(predicted[0]) == expected["predicted"]["rms"]
    assert ratio[1] == f"{expected['ratio']:.2f}"


def test_report_names_the_summary_and_parameters(demo):
    robot = load_robot(demo / "robot.yaml")
    page = parse(demo / "report.html")
    text = " ".join(page.text)
    held_out = validate_json(demo, "validation")["after"]["rms"]
    assert f"held-out RMS {held_out:.4f} mm" in text
    assert robot.sha256 in text and "complete / tls" in text
    cal = yaml.safe_load((demo / "cal-complete.yaml").read_text())
    unidentifiable = list(cal["unidentifiable"])
    assert unidentifiable and all(name in text for name in unidentifiable)
    assert "ISO 9283" in text and "no setpoint repeats" in text.lower()
    assert "trilinear" in text and "max error (mm)" in text
    assert "this calibration's (to 1e-6 mm)" in text


def compensation_cells(path: Path) -> dict[str, float]:
    """The report's recomputed interpolation figures (data-value of their cells)."""
    html = path.read_text()
    section = html[html.index("<h2>Compensation table</h2>"):].split("</table>")[0]
    return {k: float(v) for k, v in re.findall(
        r'<td>(max|RMS) error \(mm\)</td><td class="num" data-value="([^"]+)"', section)}


def test_report_recomputes_the_compensation_table_and_reads_it_strictly(demo, tmp_path):
    """The interpolation error is recomputed from the nodes (read as ik --compensation reads
    them) against the calibration: it equals what compensate computed on its own nodes, an
    edited header is not repeated, a CSV table gives the same, a damaged one is refused."""
    table = (demo / "compensation.yaml").read_text()
    check = yaml.safe_load(table)["interpolation"]
    shown = compensation_cells(demo / "report.html")
    assert shown["max"] == pytest.approx(check["max"], rel=1e-9, abs=1e-12)
    assert shown["RMS"] == pytest.approx(check["rms"], rel=1e-9, abs=1e-12)
    args = ("report", "--robot", demo / "robot.yaml", "-c", demo / "cal-complete.yaml",
            demo / "measurements.csv", "--compensation")
    edited = tmp_path / "edited.yaml"  # the header claims a better interpolation
    edited.write_text(table.replace(f"  max: {check['max']!r}", "  max: 1.0e-09", 1))
    assert edited.read_text() != table
    ok(run(*args, edited, "-o", tmp_path / "e.html"))
    assert compensation_cells(tmp_path / "e.html") == shown
    flat = tmp_path / "c.csv"
    ok(run("compensate", "--robot", demo / "robot.yaml", "-c", demo / "cal-complete.yaml",
           "-o", flat))
    ok(run(*args, flat, "-o", tmp_path / "c.html"))
    assert compensation_cells(tmp_path / "c.html") == pytest.approx(shown, rel=1e-9)
    damaged = tmp_path / "damaged.yaml"  # a node changed: its checksum fails
    damaged.write_text(table.replace("offset: {d1: ", "offset: {d1: 1", 1))
    line = error_line(run(*args, damaged, "-o", tmp_path / "d.html"))
    assert "damaged.yaml" in line and "nodes_sha256" in line
    assert not (tmp_path / "d.html").exists()


def test_parameter_kinds():
    kind = report_parameters.parameter_kind
    assert kind({"status": "identified", "std_error": 0.01}) == "measured"
    assert kind({"status": "identified", "std_error": None}) == "held"
    assert kind({"status": "combination", "std_error": 0.3}) == "combination"
    for status in ("held", "unidentifiable", "held at nominal (u-ignored)",
                   "passive offset (never identified)"):
        assert kind({"status": status, "std_error": None}) == "held"


def test_held_and_combination_parameters_are_labelled(demo):
    """What the data do not determine alone is never shown as a measured value with a σ, nor
    drawn: the figure has the identified parameters only; each combination is in the table
    of what is known, whose combination is better determined than the parameter alone."""
    cal = yaml.safe_load((demo / "cal-complete.yaml").read_text())
    text = (demo / "report.html").read_text()
    rows = {r["name"]: r for r in cal["parameters"] if "passive" not in r.get("held_because", "")}
    kinds = {k: [n for n, r in rows.items() if r["status"] == k]
             for k in ("identified", "combination", "held")}
    assert kinds["combination"] and kinds["held"]  # the demo has both
    for name in kinds["combination"] + kinds["held"]:
        cells = text[text.index(f"<td>{name}</td>"):].split("</tr>")[0]
        assert "<td>—</td>" in cells, name  # no standard error shown
    assert text.count("0 (held)") == len(kinds["held"])
    if kinds["identified"]:
        figure = text[text.index('id="plot-parameters"'):].split("</figure>")[0]
        assert f"The {len(kinds['identified'])} identified deviations" in figure
        assert f"{len(kinds['combination'])} parameters known only in combinations" in figure
        for name in kinds["combination"]:  # not drawn
            assert f">{name}<" not in figure, name
    known = text[text.index('<table class="known">'):].split("</table>")[0]
    for name in kinds["combination"]:
        cells = known[known.index(f"<td>{name}</td>"):].split("</tr>")[0]
        sigma = float(re.findall(r"<td>([0-9.]+)</td>", cells)[-1])
        own = rows[name]["std_error_data"] * (math.pi / 180 * 1e3 if rows[name]["unit"] == "deg"
                                              else 1.0)
        assert sigma <= own * 1.0001 + 1e-4, name
    absorbers = text[text.index('<table class="absorb">'):].split("</table>")[0]
    for name in cal["unidentifiable"]:
        assert f"<td>{name}</td><td>held</td>" in absorbers


def test_summary_shows_convergence_and_fields_it_does_not_know(demo):
    cal = yaml.safe_load((demo / "cal-complete.yaml").read_text())
    text = (demo / "report.html").read_text()
    assert cal["fit"]["converged"] is True
    assert f"<td>converged</td><td>yes ({cal['fit']['stop_reason']})</td>" in text
    words = " ".join(parse(demo / "report.html").text)
    for raw in (" True", " False", "None", "{'", "': "):  # no Python values for people
        assert raw not in words, raw
    assert "0.5 mm / 2 mrad" in words  # the prior in mm and mrad, not degrees
    cal["fit"]["new_figure"] = {"rms": 0.0123, "p95": 0.0234}
    cal["new_section"] = {"a": {"x": 1}, "note": "n" * 300, "b": 2.5}
    rows = rp.other_fields(cal)
    assert ["fit: new figure", "rms 0.0123, p95 0.0234"] in rows
    assert rp._flat({"ok": True, "n": None}) == "ok yes, n —"
    assert ["new section", "a (x 1); b 2.5"] in rows
    assert not [r for r in rows if r[0].startswith(("covariance", "parameters"))]


def table_lines(path: Path) -> list[str]:
    """The lines of a measurement table without its ``# prrucal`` note lines (the drift)."""
    return [line for line in path.read_text().splitlines() if not line.startswith("#")]


def test_poses_split_as_validate_sees_them(demo, tmp_path):
    """Another file (its sha256 differs) is all held out; without recorded pose ids and set
    column, all poses form one group."""
    lines = table_lines(demo / "measurements.csv")
    assert lines[0].endswith(",set")
    (tmp_path / "m.csv").write_text("\n".join(line.rsplit(",", 1)[0] for line in lines) + "\n")
    robot = load_robot(demo / "robot.yaml")
    calibration = load_calibration(demo / "cal-complete.yaml", robot)
    assert [g.key for g in rp.groups(robot, calibration, str(tmp_path / "m.csv"))] == [
        "held-out"]
    assert [g.key for g in rp.groups(robot, calibration, str(demo / "measurements.csv"))] == [
        "calibration", "held-out"]
    R = ("--robot", demo / "robot.yaml")
    cal = yaml.safe_load((demo / "cal-complete.yaml").read_text())
    del cal["measurements"]  # as an older calibration
    (tmp_path / "old.yaml").write_text(yaml.safe_dump(cal, sort_keys=False))
    res = ok(run("report", *R, "-c", tmp_path / "old.yaml", tmp_path / "m.csv",
                 "-o", tmp_path / "r.html"))
    assert "r.html" in res.stderr
    page = parse(tmp_path / "r.html")
    assert set(page.rows) == {"all-before", "all-after"}
    assert all(page.figures.get(p) == 1 for p in PLOTS)
    assert "RMS over all poses" in " ".join(page.text)


def test_report_draws_its_figures_with_matplotlib_as_text(demo):
    """Figures by matplotlib, text kept as text, one id per page, every axis with its unit."""
    text = (demo / "report.html").read_text()
    ids = re.findall(r' id="([^"]+)"', text)
    assert len(ids) == len(set(ids))  # one page, no id twice
    for fid in PLOTS:
        figure = text[text.index(f'<figure id="{fid}"'):].split("</figure>")[0]
        assert "<text" in figure and "<path" in figure
        assert re.search(r"\((mm|mrad|deg)\)", figure), fid


def test_bad_compensation_file_is_one_line(demo, tmp_path):
    (tmp_path / "c.yaml").write_text("format: something-else\n")
    line = error_line(run("report", "--robot", demo / "robot.yaml", "-c",
                          demo / "cal-complete.yaml", demo / "measurements.csv",
                          "--compensation", tmp_path / "c.yaml", "-o", tmp_path / "r.html"))
    assert "c.yaml" in line and "compensation" in line


CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")


def chromium(profile: Path, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu",
                           "--disable-background-networking", f"--user-data-dir={profile}",
                           *args], capture_output=True, text=True, timeout=120, check=True)


PROBE = """<script>addEventListener('load', () => {
  const column = document.body.getBoundingClientRect();
  const shown = e => { const r = e.getBoundingClientRect(); return r.width > 50 && r.height > 50; };
  const figures = [...document.querySelectorAll('figure')]
    .filter(f => [...f.querySelectorAll('svg')].some(shown)).map(f => f.id);
  const wide = [...document.body.querySelectorAll('*')].filter(e => {
    const r = e.getBoundingClientRect();
    return r.width > 0 && (r.right > column.right + 1 || r.left < column.left - 1);
  }).map(e => e.tagName + (e.id ? '#' + e.id : ''));
  const labels = [...document.querySelectorAll('figure g[id*="label-"]')]
    .filter(g => /-[xy]label-[0-9]+$/.test(g.id)).map(g => {
      const r = g.getBoundingClientRect();
      return {id: g.id, text: g.textContent.trim(), w: r.width, h: r.height}; });
  const axes = [...document.querySelectorAll('figure g[id]')]
    .filter(g => /-axes_[0-9]+$/.test(g.id)).length;
  const out = document.createElement('pre');
  out.id = 'probe';
  out.textContent = JSON.stringify({figures, wide: wide.slice(0, 5), nwide: wide.length,
                                    text: document.body.innerText, labels, axes});
  document.body.appendChild(out);
});</script>"""


def rendered(report: Path, tmp_path: Path) -> dict:
    """What Chromium shows of a report (1200 px wide window): the ids of the figures drawn
    at a visible size, the elements reaching beyond the text column, and the page's text as
    a reader sees it (innerText), measured in the page after it has loaded."""
    page = tmp_path / "probed.html"
    page.write_text(report.read_text().replace("</body>", PROBE + "</body>"))
    dom = chromium(tmp_path / "profile", "--window-size=1200,3000", "--virtual-time-budget=5000",
                   "--dump-dom", page.as_uri()).stdout
    probe = re.search(r'<pre id="probe">(.*?)</pre>', dom, re.S).group(1)
    return json.loads(html.unescape(probe))


@pytest.mark.skipif(CHROMIUM is None, reason="chromium is not installed")
def test_chromium_shows_the_held_out_rms_every_plot_and_nothing_beyond_the_column(demo, tmp_path):
    from PIL import Image  # the test extra's PNG reader (the report itself needs none)

    png = tmp_path / "page.png"
    chromium(tmp_path / "profile", f"--screenshot={png}", "--window-size=1200,3000",
             (demo / "report.html").as_uri())
    with Image.open(png) as image:
        pixels = np.asarray(image.convert("RGB"), dtype=float) / 255
    inked = (pixels < 0.9).any(axis=2)
    assert inked[:900].mean() > 0.02    # the first screen is not blank
    assert inked[900:].mean() > 0.02    # and the page goes on beyond it
    seen = rendered(demo / "report.html", tmp_path)
    held_out = validate_json(demo, "validation")["after"]["rms"]
    assert np.isfinite(held_out) and f"held-out RMS {held_out:.4f} mm" in seen["text"]
    figures = [f for f in seen["figures"] if f]
    assert len(figures) == len(set(figures)) >= len(PLOTS)  # every plot drawn, once
    assert set(PLOTS) <= set(figures)
    assert seen["nwide"] == 0, seen["wide"]
    # every axis (colour bars' long axis included) carries a visible label with its unit
    labelled = [a for a in seen["labels"] if a["text"]]
    assert len(labelled) >= seen["axes"] >= 2 * len(PLOTS), (len(labelled), seen["axes"])
    for a in labelled:
        assert re.search(r"\((mm|mrad|deg|count|id|name)\)", a["text"]), a
        assert a["w"] > 5 and a["h"] > 5, a  # drawn, not hidden


def test_a_pose_without_kinematics_is_listed_not_fatal(demo, tmp_path):
    lines = table_lines(demo / "measurements.csv")
    header = lines[0].split(",")
    out = [lines[0]]
    for line in lines[1:]:
        f = line.split(",")
        if f[0] == "V003":
            f[header.index("d1")] = "900"  # no assembly reaches this
        out.append(",".join(f))
    (tmp_path / "m.csv").write_text("\n".join(out) + "\n")
    ok(run("report", "--robot", demo / "robot.yaml", "-c", demo / "cal-complete.yaml",
           tmp_path / "m.csv", "-o", tmp_path / "r.html"))
    page = parse(tmp_path / "r.html")
    assert all(page.figures.get(p) == 1 for p in PLOTS)
    text = " ".join(page.text)
    assert "failed: 1 pose(s) " in text and "not in the statistics: V003" in text
    res = ok(run("validate", "--robot", demo / "robot.yaml", "-c", demo / "cal-complete.yaml",
                 tmp_path / "m.csv", "--json"))  # another file: every pose is held out
    expected = json.loads(res.stdout)["after"]
    assert page.rows["held-out-after"][1][1] == str(expected["points"])
    assert float(page.rows["held-out-after"][2][0]) == expected["rms"]


def test_a_named_base_reference_set_stays_in_every_group(demo, tmp_path):
    """Base references named ``base-<tag>`` (tables.is_base) are no pose: both groups keep
    them, and the figures equal those of the same file with the plain ``base`` name."""
    robot = load_robot(demo / "robot.yaml")
    cal = yaml.safe_load((demo / "cal-complete.yaml").read_text())
    del cal["measurements"]  # split by the set column
    (tmp_path / "old.yaml").write_text(yaml.safe_dump(cal, sort_keys=False))
    calibration = load_calibration(tmp_path / "old.yaml", robot)
    lines = (demo / "measurements.csv").read_text().splitlines()
    assert sum(line.startswith("base,") for line in lines) >= 3
    (tmp_path / "m.csv").write_text("\n".join(
        "Base-A," + line[5:] if line.startswith("base,") else line for line in lines) + "\n")
    plain = rp.groups(robot, calibration, str(demo / "measurements.csv"))
    named = rp.groups(robot, calibration, str(tmp_path / "m.csv"))
    assert [g.key for g in named] == [g.key for g in plain] == ["calibration", "held-out"]
    for a, b in zip(plain, named):
        assert b.figures["poses"] == a.figures["poses"]
        assert b.figures["after"]["rms"] == pytest.approx(a.figures["after"]["rms"], abs=1e-12)


# ---------------------------------------------------------------- sign-off


def section(html_text: str, start: str, end: str = "</section>") -> str:
    return html_text[html_text.index(start):].split(end)[0]


DRIFT = {"sets": ["base", "base-end"], "compared": 2, "displacement": 0.0123, "at": "BR2",
         "limit": 0.0456, "max_drift": 0.1, "test": "noise at 99.9 %", "passed": True}


def test_acceptance_verdict_drift_and_coverage_open_the_report(demo, tmp_path):
    """robot.yaml acceptance {rms: 0.05, max: 0.15}: the first section is the verdict with
    both limits and the held-out figures validate gives; the drift note of the measurement
    table goes through identify into the calibration and into the report; the compensation
    table's coverage is shown."""
    robot_yaml = tmp_path / "robot.yaml"
    robot_yaml.write_text((demo / "robot.yaml").read_text()
                          + "acceptance: {rms: 0.05, max: 0.15}\n")
    assert load_robot(robot_yaml).sha256 == load_robot(demo / "robot.yaml").sha256
    meas = tmp_path / "measurements.csv"
    meas.write_text(f"# drift: {json.dumps(DRIFT)}\n"
                    + "\n".join(table_lines(demo / "measurements.csv")) + "\n")
    R = ("--robot", robot_yaml)
    ok(run("identify", *R, meas, "--set", "calibration", "--tracker-noise",
           "range=0.005,angle=6", "-o", tmp_path / "cal.yaml"))
    cal = yaml.safe_load((tmp_path / "cal.yaml").read_text())
    assert cal["measurements"]["drift"] == DRIFT
    ok(run("report", *R, "-c", tmp_path / "cal.yaml", meas, "--compensation",
           demo / "compensation.yaml", "-o", tmp_path / "r.html"))
    text = (tmp_path / "r.html").read_text()
    body = text[text.index("<body>"):]
    assert body.index('<section id="verdict"') < body.index("<h2>Summary</h2>")
    verdict = section(text, '<section id="verdict"')
    expected = json.loads(ok(run("validate", *R, "-c", tmp_path / "cal.yaml", meas, "--set",
                                 "validation", "--json")).stdout)["after"]
    assert expected["rms"] <= 0.05 and expected["max"] <= 0.15
    assert "Verdict: ACCEPTED" in verdict and "held-out poses of measurements.csv" in verdict
    for limit, value in ((0.05, expected["rms"]), (0.15, expected["max"])):
        assert f'data-value="{limit!r}">{limit:.4f}<' in verdict
        assert f'data-value="{value!r}">{value:.4f}<' in verdict
    words = " ".join(parse(tmp_path / "r.html").text)
    assert ("2 base-reference sets compared (largest between base and base-end): largest "
            "displacement 0.0123 "
            "mm at BR2, limit 0.0456 mm (noise at 99.9 %)") in words and "passed" in words
    hostile = dict(DRIFT, test="x" * 500, extra={"a": 1}, sets=[{"a": 1}])
    assert drift_fields(hostile) == {k: v for k, v in DRIFT.items() if k not in ("test", "sets")}
    assert "the grid covers 100 % of the robot's limits" in words
    assert "20 of 20 poses of this file inside the grid" in words
    assert 'id="plot-coverage"' in text
    # --accept overrides robot.yaml: a tighter limit fails, and says which
    ok(run("report", *R, "-c", tmp_path / "cal.yaml", meas, "--accept", "0.01",
           "-o", tmp_path / "tight.html"))
    tight = section((tmp_path / "tight.html").read_text(), '<section id="verdict"')
    assert "Verdict: NOT ACCEPTED" in tight and "FAILS" in tight and "0.1500" not in tight


def test_without_limits_the_report_says_none_were_given(demo):
    verdict = section((demo / "report.html").read_text().replace("--accept", ""),
                      '<section id="verdict"')
    assert "Verdict: ACCEPTED" in verdict  # the demo passes --accept 0.05,0.15
    from prrucal.deliver import acceptance as acc

    none = acc.judge(None, {"after": {"rms": 0.01, "max": 0.02}}, "x")
    assert none.accepted is None and "no acceptance limits were given" in none.reason
    assert none.word == "NO VERDICT"
    only_max = acc.judge(acc.Acceptance(None, 0.015), {"after": {"rms": 0.01, "max": 0.02}}, "x")
    assert only_max.accepted is False and only_max.checks == [("max", 0.015, 0.02, False)]
    assert only_max.reason == "a limit fails on the x"
    no_data = acc.judge(acc.Acceptance(0.05, None), None, "calibration poses")
    assert no_data.accepted is False and "no held-out point" in no_data.reason


@pytest.mark.parametrize("bad", ["x", "0", "-1", "0.1,0.05", "1,2,3", "nan", "inf"])
def test_a_bad_accept_option_is_exit_2_naming_it(demo, bad, tmp_path):
    res = run("report", "--robot", demo / "robot.yaml", "-c", demo / "cal-complete.yaml",
              demo / "measurements.csv", "--accept", bad, "-o", tmp_path / "r.html")
    assert res.exit_code == 2 and "--accept" in res.stderr and "Traceback" not in res.stderr
    assert not (tmp_path / "r.html").exists()


def test_a_bad_acceptance_in_robot_yaml_is_one_line(demo, tmp_path):
    bad = tmp_path / "robot.yaml"
    bad.write_text((demo / "robot.yaml").read_text() + "acceptance: {rms: 0.2, max: 0.1}\n")
    line = error_line(run("check", bad))
    assert "robot.yaml" in line and "acceptance.max" in line


def test_report_commanded_reports_the_verification_run(demo):
    """report --commanded: the demo's after-compensation measurement against the commanded
    poses, the figures of validate --commanded, achieved vs predicted per target, and no
    improvement figure (the nominal model at corrected setpoints is no 'before')."""
    expected = json.loads((demo / "validation-after.json").read_text())
    page = parse(demo / "report-after.html")
    text = (demo / "report-after.html").read_text()
    assert "<h2>After compensation</h2>" in text and "<th>improvement</th>" not in text
    cells = page.rows["after-after"]
    assert cells[0][1] == "achieved" and cells[1][1] == str(expected["after"]["points"])
    for (value, _), stat in zip(cells[2:5], ("rms", "mean", "max")):
        assert float(value) == expected["after"][stat]
    assert float(cells[5][0]) == expected["predicted"]["rms"]
    assert "after-before" not in page.rows
    targets = section(text, '<table class="targets">', "</table>")
    for name, t in expected["per_target"].items():
        assert f'data-value="{t["after"]["rms"]!r}"' in targets, name
    verdict = section(text, '<section id="verdict"')
    assert "verification poses (after compensation) of after.csv" in verdict
