"""Seeded mutations of every file kind through a command that reads it, and hostile values
of every numeric option: exit 0 with an output, or exit 1 (file) / 2 (option) with one line
and no output file; never 70, never a traceback; the inputs byte-identical; no inf or NaN in
any output. An accepted mutation is checked by an oracle of its kind, computed without
prrucal's code for that step: the nominal IK from scratch (tests/reference_geometry.py) for
ik, fk and a mutated robot; the input's own coordinates for import; counts and the order of
the statistics for validate and noise. For the compensation table, which the controller runs,
an accepted mutation must leave what ik --compensation commands unchanged."""

from __future__ import annotations

import contextlib
import csv
import io
import json
import os
import random
import re
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from helpers_cli import calibrated_folder, ok, run, run_main
from reference_geometry import reference_ik

from prrucal.model.robot import load_robot

NASTY = ["1e308", "-1e308", ".nan", "nan", ".inf", "inf", "1_0", "0x1F", "true", "'12.5'",
         "１２", "1" + "0" * 400, "0", "-1", "", "1e-200", "99999999", "[1, 2]", "{a: 1}",
         "*x", "&x 5"]


def mutate(text: str, rng: random.Random) -> str:
    """One random damage: a number replaced, a line cut, doubled, swapped or deleted, a
    truncation, a separator added, an alias bomb appended."""
    lines = text.splitlines(keepends=True)
    numbers = list(re.finditer(r"(?<![\w.])-?\d+(\.\d+)?(e[-+]?\d+)?(?![\w.])", text))
    kind = rng.randrange(8)
    if kind == 0 and numbers:
        m = rng.choice(numbers)
        return text[:m.start()] + rng.choice(NASTY) + text[m.end():]
    k = rng.randrange(len(lines))
    if kind == 1:
        return "".join([*lines[:k], lines[k], *lines[k:]])
    if kind == 2:
        j = rng.randrange(len(lines))
        lines[k], lines[j] = lines[j], lines[k]
        return "".join(lines)
    if kind == 3:
        return "".join(lines[:k] + lines[k + 1:])
    if kind == 4:
        return text[:rng.randrange(len(text))]
    if kind == 5:
        return "".join([*lines[:k], lines[k].rstrip("\n") + ",7\n", *lines[k + 1:]])
    if kind == 6:
        bomb = 'b0: &b0 ["x", "x", "x", "x", "x", "x", "x", "x"]\n' + "".join(
            f"b{i}: &b{i} [{', '.join([f'*b{i - 1}'] * 8)}]\n" for i in range(1, 9))
        return text + bomb
    return text.replace(",", ", ", 1) if rng.random() < 0.5 else text.replace(":", ": ", 1)


@pytest.fixture(scope="module")
def folder(tmp_path_factory) -> Path:
    f = calibrated_folder(tmp_path_factory.mktemp("fuzz"), delivered=True)
    here = Path.cwd()
    os.chdir(f)
    try:
        ok(run("compensate", "-r", "robot.yaml", "-c", "cal.yaml", "--grid",
               "z=380:420:20,alpha=-5:5:5,beta=-5:5:5", "-o", "comp.csv"))
        Path("few.csv").write_text("pose_id,z,alpha,beta\nA,400,0,0\nB,410,2.5,-2.5\n"
                                   "C,385,-4,1\n")
        rng = np.random.default_rng(11)  # a static run: two SMRs, 12 shots each
        shots = np.repeat([[1500.0, 200.0, 300.0], [2500.0, -400.0, 100.0]], 12, axis=0)
        shots += rng.normal(0.0, 0.01, shots.shape)
        Path("static.csv").write_text("X,Y,Z\n" + "".join(
            f"{x:.5f},{y:.5f},{z:.5f}\n" for x, y, z in shots))
        sa = [f"{p}.{t}, {x:.6f}, {y:.6f}, {z:.6f}" for p, t, x, y, z in _rows("tracker.csv")
              if p != "base"] + [f"base.{t}, {x:.6f}, {y:.6f}, {z:.6f}"
                                 for p, t, x, y, z in _rows("tracker.csv") if p == "base"]
        Path("sa.txt").write_text("// SA point export\n// Cartesian, X Y Z, mm\n"
                                  + "\n".join(sa) + "\n")
    finally:
        os.chdir(here)
    return f


def _table(path: str | Path) -> list[dict[str, str]]:
    """An independent reading of a CSV: note lines skipped, names and cells stripped, names
    lower case, blank rows skipped."""
    text = "\n".join(x for x in Path(path).read_text().splitlines()
                     if not x.startswith("# "))
    rows = [[c.strip() for c in r] for r in csv.reader(io.StringIO(text)) if any(
        c.strip() for c in r)]
    names = [n.lower() for n in rows[0]]
    return [dict(zip(names, r, strict=False)) for r in rows[1:]]


def _rows(path: str) -> list[tuple[str, str, float, float, float]]:
    return [(r["pose_id"], r["target"], float(r["x"]), float(r["y"]), float(r["z"]))
            for r in _table(path)]


def _nominal_d(robot: str, z: float, alpha: float, beta: float) -> np.ndarray:
    return reference_ik(load_robot(robot), z, np.radians(alpha), np.radians(beta))["d"][0]


def _ik_oracle(poses: str, robot: str, out: str) -> None:
    """Every reachable pose's d1..d3 are the from-scratch nominal IK of the file's z, α, β."""
    given = {r["pose_id"]: [float(r[k]) for k in ("z", "alpha", "beta")] for r in _table(poses)}
    checked = 0
    for r in _table(out):
        if r["reachable"] == "true":
            d = [float(r[k]) for k in ("d1", "d2", "d3")]
            assert np.allclose(d, _nominal_d(robot, *given[r["pose_id"]]), atol=1e-6), r
            checked += 1
    assert checked > 0


def _fk_oracle(setpoints: str, out: str) -> None:
    """Every solved pose gives back the file's d1..d3 through the from-scratch IK."""
    given = {r["pose_id"]: [float(r[k]) for k in ("d1", "d2", "d3")] for r in _table(setpoints)}
    for r in _table(out):
        if r["status"] == "ok":
            pose = [float(r[k]) for k in ("z", "alpha", "beta")]
            assert np.allclose(_nominal_d("robot.yaml", *pose), given[r["pose_id"]],
                               atol=1e-6), r


def _import_oracle(tracker: str, out: str) -> None:
    """Every point written is one of the export's, by (pose, target), with its coordinates."""
    given = {(p.lower() if p.lower() == "base" else p, t): (x, y, z)
             for p, t, x, y, z in _rows(tracker)}
    written = _rows(out)
    assert written
    for p, t, x, y, z in written:
        assert np.allclose((x, y, z), given[(p, t)], rtol=1e-9, atol=1e-9), (p, t)


def _sa_oracle(export: str, out: str) -> None:
    """As :func:`_import_oracle`, the export read as ``pose.target, x, y, z`` lines."""
    given = {}
    for line in Path(export).read_text().splitlines():
        cells = [c.strip() for c in line.split(",")]
        if line.startswith("//") or len(cells) < 4 or "." not in cells[0]:
            continue
        with contextlib.suppress(ValueError):
            given[tuple(cells[0].rsplit(".", 1))] = tuple(float(c) for c in cells[1:4])
    written = _rows(out)
    assert written
    for p, t, x, y, z in written:
        assert np.allclose((x, y, z), given[(p, t)], rtol=1e-9, atol=1e-9), (p, t)


def _validate_oracle(meas: str, out: str) -> None:
    """The points scored are the file's target rows; RMS between mean and max."""
    got = json.loads(Path(out).read_text())
    rows = [r for r in _table(meas) if not r["pose_id"].lower().startswith("base")]
    assert 0 < got["points"] <= len(rows)
    for k in ("before", "after"):
        assert got[k]["mean"] <= got[k]["rms"] * (1 + 1e-12) <= got[k]["max"] * (1 + 1e-9)


def _noise_oracle(static: str, out: str) -> None:
    """The shots grouped by hand (within 1 mm of a group's first shot, 10 or more kept):
    their count, and the mean distance of the groups' means from the origin."""
    got = json.loads(Path(out).read_text())
    groups: list[list[np.ndarray]] = []
    for r in _table(static):
        shot = np.array([float(r[k]) for k in "xyz"])
        home = next((g for g in groups if np.linalg.norm(g[0] - shot) < 1.0), None)
        home.append(shot) if home is not None else groups.append([shot])
    kept = [np.mean(g, axis=0) for g in groups if len(g) >= 10]
    assert got["points"] == sum(len(g) for g in groups if len(g) >= 10)
    assert got["distance"] == pytest.approx(np.mean(np.linalg.norm(kept, axis=1)), rel=1e-9)


R = ("-r", "robot.yaml")
Oracle = Callable[[str, str], None] | None
KINDS: dict[str, tuple[str, tuple[str, ...], int, Oracle]] = {
    # file kind: (the file mutated, the command reading it, mutations, oracle(file, output))
    "robot": ("robot.yaml", ("ik", "few.csv", "-r", "{}"), 20,
              lambda f, out: _ik_oracle("few.csv", f, out)),
    "calibration": ("cal.yaml", ("ik", "few.csv", *R, "-c", "{}", "--uncertainty"), 20,
                    None),
    "compensation-yaml": ("comp.yaml", ("ik", "few.csv", *R, "--compensation", "{}"), 30,
                          None),
    "compensation-csv": ("comp.csv", ("ik", "few.csv", *R, "--compensation", "{}"), 30, None),
    "truth": ("truth.yaml", ("simulate", "setpoints.csv", *R, "--machine", "{}"), 15, None),
    "poses": ("poses.csv", ("ik", "{}", *R), 20,
              lambda f, out: _ik_oracle(f, "robot.yaml", out)),
    "setpoints": ("setpoints.csv", ("fk", "{}", *R), 15, _fk_oracle),
    "tracker": ("tracker.csv", ("import", "{}", "--setpoints", "setpoints.csv", *R), 15,
                _import_oracle),
    "sa-export": ("sa.txt", ("import", "{}", "--setpoints", "setpoints.csv", *R), 12,
                  _sa_oracle),
    "measurements": ("measurements.csv", ("validate", "{}", *R, "-c", "cal.yaml",
                                          "--in-sample", "--json"), 8, _validate_oracle),
    "static": ("static.csv", ("noise", "{}", "--json"), 15, _noise_oracle),
}
NOT_A_NUMBER = re.compile(r"(?<![\w.])[-+]?\.?(?:nan|inf|infinity)(?![\w.])", re.IGNORECASE)


@pytest.mark.parametrize("kind", list(KINDS))
def test_mutated_files_are_refused_in_one_line_or_read(folder, monkeypatch, kind):
    monkeypatch.chdir(folder)
    name, command, count, oracle = KINDS[kind]
    clean = ok(run(*[a.replace("{}", name) for a in command])).stdout
    original = Path(name).read_text()
    rng = random.Random(f"prrucal-{kind}")
    inputs = [p for p in Path().iterdir() if p.is_file()]
    before = {p.name: p.read_bytes() for p in inputs}
    outcomes = {0: 0, 1: 0}
    for k in range(count):
        mutated = Path(f"m{k}{Path(name).suffix}")
        mutated.write_text(mutate(original, rng))
        out = Path(f"out{k}.txt")
        args = [a.replace("{}", str(mutated)) for a in command]
        res = run(*args, "-o", out)
        assert res.exit_code in (0, 1), (kind, k, res.exit_code, res.stderr)
        assert "Traceback" not in res.stderr + res.stdout
        if res.exit_code == 1:
            lines = [x for x in res.stderr.splitlines() if x.strip()]
            assert len(lines) == 1 and lines[0].startswith("prrucal: error: "), res.stderr
            assert not out.exists(), (kind, k)
        else:
            assert not NOT_A_NUMBER.search(out.read_text()), (kind, k)
            if kind.startswith("compensation"):  # what the controller commands is unchanged
                assert out.read_text() == clean, (kind, k, mutated.read_text()[:2000])
            if oracle is not None:
                oracle(str(mutated), str(out))
        outcomes[res.exit_code] += 1
        out.unlink(missing_ok=True)
        mutated.unlink()
    assert {p.name: p.read_bytes() for p in inputs} == before
    assert outcomes[1] > 0  # the mutations do damage


HOSTILE = ["nan", "inf", "-inf", "1e308", "-1e308", "1.0e-320", "1e-300", "-1", "0", "abc",
           "99999999999999999999"]
OPTIONS = {  # command line, the option given a hostile value
    "plan --noise": (("plan", *R, "--count", "8"), "--noise"),
    "plan --accuracy": (("plan", *R), "--accuracy"),
    "plan --repeat": (("plan", *R, "--count", "8"), "--repeat"),
    "plan --seed": (("plan", *R, "--count", "8"), "--seed"),
    "simulate --noise": (("simulate", "setpoints.csv", *R), "--noise"),
    "simulate --error-scale": (("simulate", "setpoints.csv", *R), "--error-scale"),
    "simulate --seed": (("simulate", "setpoints.csv", *R), "--seed"),
    "study --trials": (("study", *R, "--poses", "20"), "--trials"),
    "study --noise": (("study", *R, "--trials", "2", "--poses", "20"), "--noise"),
    "identify --actuator-noise": (("identify", "measurements.csv", *R), "--actuator-noise"),
    "import --max-drift": (("import", "tracker.csv", "--setpoints", "setpoints.csv", *R),
                           "--max-drift"),
    "import --assign-tolerance": (("import", "tracker.csv", "--setpoints", "setpoints.csv",
                                   *R), "--assign-tolerance"),
    "compensate --max-interpolation-error": (("compensate", *R, "-c", "cal.yaml", "--grid",
                                              "z=380:420:20,alpha=-5:5:5,beta=-5:5:5"),
                                             "--max-interpolation-error"),
}
KEYED = {  # key=value options: the field given a hostile value
    "--tracker-noise": ("identify", "measurements.csv", *R),
    "--tolerance": ("identify", "measurements.csv", *R),
    "--prior": ("identify", "measurements.csv", *R),
}


@pytest.mark.parametrize("case", list(OPTIONS))
def test_hostile_option_values_are_refused_naming_the_option(folder, monkeypatch, case):
    """Each hostile value the policy refuses is refused as the options are parsed (exit 2,
    the option named, nothing written); the rest run and write only finite numbers."""
    monkeypatch.chdir(folder)
    command, option = OPTIONS[case]
    before = {p.name: p.read_bytes() for p in Path().iterdir() if p.is_file()}
    for value in HOSTILE:
        res = run_main(*command, option, value, "-o", "opt-out.txt")
        lines = [x for x in res.stderr.splitlines() if x.startswith("prrucal: ")]
        assert res.exit_code in (0, 1, 2), (case, value, res.stderr)
        if res.exit_code == 0:
            assert not NOT_A_NUMBER.search(Path("opt-out.txt").read_text()), (case, value)
            Path("opt-out.txt").unlink()
            continue
        assert len(lines) == 1 and lines[0].startswith("prrucal: error: "), res.stderr
        assert not Path("opt-out.txt").exists()
        if value in ("nan", "inf", "-inf", "1e308", "-1e308", "1.0e-320", "abc"):
            assert res.exit_code == 2 and option in lines[0], (case, value, lines[0])
    assert {p.name: p.read_bytes() for p in Path().iterdir() if p.is_file()} == before


@pytest.mark.parametrize("option", list(KEYED))
def test_hostile_fields_of_keyed_options(folder, monkeypatch, option):
    monkeypatch.chdir(folder)
    form = {"--tracker-noise": "range={},angle=6", "--tolerance": "length=0.05,angle={}",
            "--prior": "length={},angle=1"}[option]
    for value in [*HOSTILE, "１２"]:  # every one is refused: 0, negatives, non-ASCII digits
        res = run_main(*KEYED[option], option, form.format(value), "-o", "opt-out.txt")
        lines = [x for x in res.stderr.splitlines() if x.strip()]
        assert res.exit_code == 2 and len(lines) == 1 and option in lines[0], (
            option, value, res.stderr)
        assert not Path("opt-out.txt").exists()
