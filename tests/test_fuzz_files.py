"""Seeded mutations of every file kind through a command that reads it (issue 20 item 11):
exit 0 with an output, or exit 1 with one line and no output file; never 70, never a
traceback; the inputs byte-identical. For the compensation table, which the controller runs,
an accepted mutation must also leave what ik --compensation commands unchanged."""

from __future__ import annotations

import os
import random
import re
from pathlib import Path

import pytest
from helpers_cli import calibrated_folder, ok, run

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
    finally:
        os.chdir(here)
    return f


R = ("-r", "robot.yaml")
KINDS = {  # file kind: (the file mutated, the command reading it, mutations)
    "robot": ("robot.yaml", ("ik", "few.csv", "-r", "{}"), 20),
    "calibration": ("cal.yaml", ("ik", "few.csv", *R, "-c", "{}", "--uncertainty"), 20),
    "compensation-yaml": ("comp.yaml", ("ik", "few.csv", *R, "--compensation", "{}"), 30),
    "compensation-csv": ("comp.csv", ("ik", "few.csv", *R, "--compensation", "{}"), 30),
    "truth": ("truth.yaml", ("simulate", "setpoints.csv", *R, "--machine", "{}"), 15),
    "poses": ("poses.csv", ("ik", "{}", *R), 20),
    "setpoints": ("setpoints.csv", ("fk", "{}", *R), 15),
    "tracker": ("tracker.csv", ("import", "{}", "--setpoints", "setpoints.csv", *R), 15),
    "measurements": ("measurements.csv", ("validate", "{}", *R, "-c", "cal.yaml",
                                               "--in-sample"), 8),
}


@pytest.mark.parametrize("kind", list(KINDS))
def test_mutated_files_are_refused_in_one_line_or_read(folder, monkeypatch, kind):
    monkeypatch.chdir(folder)
    name, command, count = KINDS[kind]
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
            assert out.exists()
            if kind.startswith("compensation"):  # what the controller commands is unchanged
                assert out.read_text() == clean, (kind, k, mutated.read_text()[:2000])
        outcomes[res.exit_code] += 1
        out.unlink(missing_ok=True)
        mutated.unlink()
    assert {p.name: p.read_bytes() for p in inputs} == before
    assert outcomes[1] > 0  # the mutations do damage
