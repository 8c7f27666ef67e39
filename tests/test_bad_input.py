"""Bad input on the command line: one located line on stderr, exit 1, nothing left behind.

Every case checks: non-zero exit (1, never 70 = internal error), exactly one line
``prrucal: error: FILE:LINE:COLUMN: message`` on stderr naming the file (and line/column
where they apply), no traceback, and — since ``-o out/result`` is given — an empty output
folder afterwards (no result, no temporary file). The commands run in a fresh folder
holding good copies of every input, so messages name files by their short names.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest
from helpers_cli import SAMPLE, error_line, ok, run, run_main
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

ROBOT_TEXT = SAMPLE.read_text()
POSES = "pose_id,z,alpha,beta\nP1,400,0,0\nP2,410,5,-5\nP3,380,-8,3\n"
OUT = "out/result"


def located(message: str, file: str, line: int | None = None,
            column: int | None = None) -> None:
    """``message`` starts with ``prrucal: error: file[:line[:column]]: ``."""
    head = f"prrucal: error: {file}"
    rest = message[len(head):] if message.startswith(head) else None
    assert rest is not None, f"{message!r} does not name {file!r}"
    where = re.match(r"((?::\d+){0,2}): ", rest)
    assert where, message
    numbers = [int(n) for n in where.group(1).split(":")[1:]]
    if line is not None:
        assert numbers[:1] == [line], f"{message!r}: expected line {line}"
    if column is not None:
        assert numbers[1:2] == [column], f"{message!r}: expected column {column}"


def nothing_written(folder: Path = Path("out")) -> None:
    left = sorted(p.name for p in folder.iterdir())
    assert left == [], f"left behind in {folder}: {left}"


def bad(*args: object, file: str | None = None, line: int | None = None,
        column: int | None = None, has: tuple[str, ...] = (), output: bool = True,
        input: str | None = None, code: int = 1) -> str:
    """Run a command that must fail on bad input (``code`` 1) or a bad option (2); checks the
    message and the output folder."""
    runner = run if code == 1 else run_main
    result = runner(*args, *(["-o", OUT] if output else []), input=input)
    message = error_line(result, code)
    if file is not None:
        located(message, file, line, column)
    for text in has:
        assert text in message, f"{text!r} not in {message!r}"
    nothing_written()
    return message


def put(name: str, text: str | bytes) -> str:
    Path(name).write_bytes(text if isinstance(text, bytes) else text.encode())
    return name


# ---------------------------------------------------------------- good data, made once


@pytest.fixture(scope="module")
def good(tmp_path_factory) -> Path:
    """robot.yaml, poses, setpoints, tracker, measurements and a calibration (12 poses)."""
    d = tmp_path_factory.mktemp("good")
    shutil.copy(SAMPLE, d / "robot.yaml")
    here = Path.cwd()
    os.chdir(d)
    try:
        ok(run("plan", "--robot", "robot.yaml", "--count", 12, "--seed", 5, "-o", "poses.csv"))
        ok(run("ik", "--robot", "robot.yaml", "poses.csv", "-o", "setpoints.csv"))
        ok(run("simulate", "--robot", "robot.yaml", "setpoints.csv", "--seed", 1,
               "-o", "tracker.csv"))
        ok(run("import", "tracker.csv", "--setpoints", "setpoints.csv", "--robot",
               "robot.yaml", "-o", "measurements.csv"))
        ok(run("identify", "--robot", "robot.yaml", "measurements.csv", "-o", "cal.yaml"))
    finally:
        os.chdir(here)
    return d


@pytest.fixture
def ws(good, tmp_path, monkeypatch) -> Path:
    """A fresh working folder with copies of the good files and an empty ``out/``."""
    for p in good.iterdir():
        shutil.copy(p, tmp_path / p.name)
    (tmp_path / "out").mkdir()
    monkeypatch.chdir(tmp_path)
    return tmp_path


def tracker_lines() -> list[str]:
    return Path("tracker.csv").read_text().splitlines()


R = ("--robot", "robot.yaml")
IMPORT = ("import", "tracker.csv", "--setpoints", "setpoints.csv", *R)


# ---------------------------------------------------------------- CSV structure


@pytest.mark.parametrize("command", ["ik", "fk", "identify", "validate", "simulate",
                                     "import-tracker", "import-setpoints"])
def test_empty_file(ws, command):
    put("empty.csv", "")
    args = {"ik": ("ik", *R, "empty.csv"),
            "fk": ("fk", *R, "empty.csv"),
            "identify": ("identify", *R, "empty.csv"),
            "validate": ("validate", *R, "-c", "cal.yaml", "empty.csv"),
            "simulate": ("simulate", *R, "empty.csv"),
            "import-tracker": ("import", "empty.csv", "--setpoints", "setpoints.csv", *R),
            "import-setpoints": ("import", "tracker.csv", "--setpoints", "empty.csv", *R),
            }[command]
    bad(*args, file="empty.csv", has=("empty",))


def test_blank_lines_only(ws):
    put("blank.csv", "\n  \n\n")
    bad("ik", *R, "blank.csv", file="blank.csv", has=("empty",))


@pytest.mark.parametrize("command", ["ik", "identify", "import-tracker"])
def test_header_only(ws, command):
    headers = {"ik": "pose_id,z,alpha,beta\n",
               "identify": "pose_id,target,d1,d2,d3,x,y,z\n",
               "import-tracker": "pose_id,target,x,y,z\n"}
    put("header.csv", headers[command])
    args = {"ik": ("ik", *R, "header.csv"),
            "identify": ("identify", *R, "header.csv"),
            "import-tracker": ("import", "header.csv", "--setpoints", "setpoints.csv", *R),
            }[command]
    bad(*args, file="header.csv", line=1, has=("header",))


def test_missing_column(ws):
    put("poses2.csv", "pose_id,z,alpha\nP1,400,0\n")
    bad("ik", *R, "poses2.csv", file="poses2.csv", line=1, has=("'beta'",))


def test_missing_column_in_tracker_file(ws):
    lines = [",".join(line.split(",")[:4]) for line in tracker_lines()]  # drop z
    put("tracker2.csv", "\n".join(lines) + "\n")
    bad("import", "tracker2.csv", "--setpoints", "setpoints.csv", *R, file="tracker2.csv",
        line=1, has=("'z'",))


def test_misspelled_column(ws):
    put("poses2.csv", "pose_id,z,alpah,beta\nP1,400,0,0\n")
    bad("ik", *R, "poses2.csv", file="poses2.csv", line=1, column=3,
        has=("'alpha'", "'alpah'"))


def test_misspelled_column_in_measurements(ws):
    text = Path("measurements.csv").read_text().replace("target", "traget", 1)
    put("meas2.csv", text)
    bad("identify", *R, "meas2.csv", file="meas2.csv", line=1, column=2,
        has=("'target'", "'traget'"))


def test_extra_columns_are_accepted(ws):
    put("poses2.csv", "pose_id,operator,z,alpha,beta,note\nP1,ann,400,0,0,first\n"
                      "P2,bob,410,5,-5,\n")
    sp = ok(run("ik", *R, "poses2.csv")).stdout.splitlines()
    assert len(sp) == 3 and sp[1].startswith("P1,")
    put("sp2.csv", "pose_id,d1,d2,d3,comment\nS1,115,115,115,level\n")
    assert ok(run("fk", *R, "sp2.csv")).stdout.splitlines()[1].startswith("S1,")
    lines = tracker_lines()
    put("tracker2.csv", "\n".join([lines[0] + ",operator"]
                                  + [f"{line},ann" for line in lines[1:]]) + "\n")
    ok(run("import", "tracker2.csv", "--setpoints", "setpoints.csv", *R, "-o", "m2.csv"))
    header = Path("m2.csv").read_text().splitlines()[0].split(",")
    assert header[:8] == ["pose_id", "target", "d1", "d2", "d3", "x", "y", "z"]
    assert "operator" in header  # carried through


def test_row_with_too_many_fields(ws):
    put("poses2.csv", "pose_id,z,alpha,beta\nP1,400,0,0\nP2,400,0,0,7\n")
    bad("ik", *R, "poses2.csv", file="poses2.csv", line=3)


# ---------------------------------------------------------------- cells


def test_non_numeric_cell(ws):
    put("poses2.csv", "pose_id,z,alpha,beta\nP1,400,0,0\nP2,400,abc,0\n")
    bad("ik", *R, "poses2.csv", file="poses2.csv", line=3, column=3, has=("'abc'", "alpha"))


def test_decimal_comma_is_explained(ws):
    put("poses2.csv", "pose_id;z;alpha;beta\nP1;400;0,5;0\n")
    bad("ik", *R, "poses2.csv", file="poses2.csv", line=2, column=3, has=("decimal comma",))


def test_non_numeric_cell_in_tracker_file(ws):
    lines = tracker_lines()
    fields = lines[5].split(",")
    fields[3] = "12.3.4"
    lines[5] = ",".join(fields)
    put("tracker2.csv", "\n".join(lines) + "\n")
    bad("import", "tracker2.csv", "--setpoints", "setpoints.csv", *R, file="tracker2.csv",
        line=6, column=4, has=("'12.3.4'",))


@pytest.mark.parametrize("value", ["nan", "NaN", "inf", "-inf", "Infinity"])
def test_non_finite_cell_in_poses(ws, value):
    put("poses2.csv", f"pose_id,z,alpha,beta\nP1,400,0,0\nP2,400,0,{value}\n")
    bad("ik", *R, "poses2.csv", file="poses2.csv", line=3, column=4, has=("finite",))


@pytest.mark.parametrize("value", ["nan", "inf"])
def test_non_finite_cell_in_setpoints(ws, value):
    put("sp2.csv", f"pose_id,d1,d2,d3\nS1,115,{value},115\n")
    bad("fk", *R, "sp2.csv", file="sp2.csv", line=2, column=3, has=("finite",))


def test_nan_in_measurements(ws):
    lines = Path("measurements.csv").read_text().splitlines()
    fields = lines[6].split(",")
    fields[6] = "NaN"  # y
    lines[6] = ",".join(fields)
    put("meas2.csv", "\n".join(lines) + "\n")
    bad("validate", *R, "-c", "cal.yaml", "meas2.csv", file="meas2.csv", line=7, column=7,
        has=("finite",))


def test_empty_setpoint_cell_in_pose_row(ws):
    lines = Path("measurements.csv").read_text().splitlines()
    fields = lines[6].split(",")
    fields[2] = ""  # d1 of a pose row (only base rows may leave d1..d3 empty)
    lines[6] = ",".join(fields)
    put("meas2.csv", "\n".join(lines) + "\n")
    bad("identify", *R, "meas2.csv", file="meas2.csv", line=7, column=3, has=("empty",))


# ---------------------------------------------------------------- keys and names


def test_duplicate_pose_and_target_in_tracker_file(ws):
    lines = tracker_lines()
    put("tracker2.csv", "\n".join([*lines, lines[4]]) + "\n")
    bad(*IMPORT[:1], "tracker2.csv", *IMPORT[2:], file="tracker2.csv", line=len(lines) + 1,
        has=("duplicate", "line 5"))


def test_duplicate_pose_id_in_poses(ws):
    put("poses2.csv", "pose_id,z,alpha,beta\nP1,400,0,0\nP2,400,0,0\nP1,410,0,0\n")
    bad("ik", *R, "poses2.csv", file="poses2.csv", line=4, column=1,
        has=("'P1'", "line 2"))


def test_tracker_poses_without_setpoints(ws):
    lines = tracker_lines()
    put("tracker2.csv", "\n".join([*lines, "X999,T1,1,2,3", "X999,T2,4,5,6"]) + "\n")
    bad("import", "tracker2.csv", "--setpoints", "setpoints.csv", *R, file="tracker2.csv",
        line=len(lines) + 1, has=("X999", "setpoints.csv"))


def test_unknown_target_name(ws):
    lines = tracker_lines()
    f = lines[6].split(",")
    assert f[0] != "base"
    f[1] = target = "T9"
    lines[6] = ",".join(f)
    put("tracker2.csv", "\n".join(lines) + "\n")
    bad("import", "tracker2.csv", "--setpoints", "setpoints.csv", *R, file="tracker2.csv",
        line=7, column=2, has=(f"'{target}'", "T1"))


def test_unknown_base_reference_name(ws):
    lines = tracker_lines()
    assert lines[2].startswith("base,BR2,")
    lines[2] = lines[2].replace("base,BR2,", "base,B2,")
    put("tracker2.csv", "\n".join(lines) + "\n")
    bad("import", "tracker2.csv", "--setpoints", "setpoints.csv", *R, file="tracker2.csv",
        line=3, column=2, has=("'B2'",))


def test_reserved_pose_id_base_in_poses(ws):
    put("poses2.csv", "pose_id,z,alpha,beta\nBase,400,0,0\n")
    bad("ik", *R, "poses2.csv", file="poses2.csv", line=2, column=1, has=("base",))


# ---------------------------------------------------------------- separators, BOM, CRLF


def _poses_as(sep: str = ",", bom: bool = False, newline: str = "\n") -> bytes:
    text = newline.join(line.replace(",", sep) for line in POSES.splitlines()) + newline
    return ("\ufeff" if bom else "").encode() + text.encode()


@pytest.mark.parametrize("variant", ["semicolon", "tab", "bom", "crlf", "bom+crlf+semicolon",
                                     "spaces"])
def test_poses_variants_read_like_plain_csv(ws, variant):
    put("plain.csv", POSES)
    data = {"semicolon": _poses_as(";"), "tab": _poses_as("\t"), "bom": _poses_as(bom=True),
            "crlf": _poses_as(newline="\r\n"),
            "bom+crlf+semicolon": _poses_as(";", True, "\r\n"),
            "spaces": _poses_as(" , ")}[variant]
    put("variant.csv", data)
    expected = ok(run("ik", *R, "plain.csv")).stdout
    assert ok(run("ik", *R, "variant.csv")).stdout == expected


@pytest.mark.parametrize("variant", ["semicolon", "tab", "bom", "crlf"])
def test_tracker_variants_import_like_plain_csv(ws, variant):
    text = Path("tracker.csv").read_text()
    if variant == "semicolon":
        text = text.replace(",", ";")
    elif variant == "tab":
        text = text.replace(",", "\t")
    data = ("\ufeff" + text if variant == "bom" else
            text.replace("\n", "\r\n") if variant == "crlf" else text).encode()
    put("tracker2.csv", data)
    expected = ok(run(*IMPORT)).stdout
    assert ok(run("import", "tracker2.csv", *IMPORT[2:])).stdout == expected


@pytest.mark.parametrize("variant", ["bom", "crlf"])
def test_robot_yaml_with_bom_or_crlf_is_read(ws, variant):
    data = ("\ufeff" + ROBOT_TEXT if variant == "bom" else
            ROBOT_TEXT.replace("\n", "\r\n")).encode()
    put("robot2.yaml", data)
    expected = ok(run("ik", *R, "poses.csv")).stdout
    assert ok(run("ik", "--robot", "robot2.yaml", "poses.csv")).stdout == expected


# ---------------------------------------------------------------- units


def _scaled_tracker(factor: float, keep_base: bool = True) -> str:
    lines = tracker_lines()
    out = [lines[0]]
    for line in lines[1:]:
        f = line.split(",")
        if f[0] == "base" and not keep_base:
            continue
        out.append(",".join(f[:2] + [f"{float(v) * factor:.9f}" for v in f[2:]]))
    return "\n".join(out) + "\n"


@pytest.mark.parametrize("keep_base", [True, False], ids=["with-base", "without-base"])
def test_metres_file_read_as_millimetres(ws, keep_base):
    put("tracker_m.csv", _scaled_tracker(1e-3, keep_base))
    bad("import", "tracker_m.csv", "--setpoints", "setpoints.csv", *R, file="tracker_m.csv",
        has=("--units m",))
    # and with the right unit it is the same measurement table
    ok(run("import", "tracker_m.csv", "--setpoints", "setpoints.csv", *R, "--units", "m"))


def test_inch_file_read_as_millimetres(ws):
    put("tracker_in.csv", _scaled_tracker(1 / 25.4))
    bad("import", "tracker_in.csv", "--setpoints", "setpoints.csv", *R,
        file="tracker_in.csv", has=("--units in",))


def test_millimetre_file_read_as_metres(ws):
    bad(*IMPORT, "--units", "m", file="tracker.csv", has=("--units mm",))


# ---------------------------------------------------------------- robot.yaml


def _robot_variant(kind: str) -> str:
    t = ROBOT_TEXT
    return {
        "not-yaml": "name: demo\ngeometry: [1, 2\n  x: : :\n",
        "not-a-mapping": "- just\n- a list\n",
        "empty": "",
        "lacks-geometry": "\n".join(line for line in t.splitlines()
                                    if not line.startswith("geometry")) + "\n",
        "lacks-key": t.replace("link2: 40.0, ", ""),
        "negative-length": t.replace("link2: 40.0", "link2: -40.0"),
        "zero-radius": t.replace("base_radius: 200.0", "base_radius: 0"),
        "link1-too-short": t.replace("link1: 250.0", "link1: 30.0"),
        "inverted-z-limits": t.replace("z: [360.0, 440.0]", "z: [440.0, 360.0]"),
        "inverted-actuator-limits": t.replace("actuator: [20.0, 280.0]",
                                              "actuator: [280.0, 20.0]"),
        "string-for-number": t.replace("link1: 250.0", "link1: long"),
        "quoted-number": t.replace("tilt: 15.0", "tilt: '15'"),
        "short-vector": t.replace("position: [-100.0, 0.0, 30.0]", "position: [-100.0, 0.0]"),
        "nan": t.replace("platform_radius: 150.0", "platform_radius: .nan"),
        "collinear-references": t.replace("BR2: [-150.0, 259.8076, 0.0]", "BR2: [100.0, 0, 0]")
                                 .replace("BR3: [-150.0, -259.8076, 0.0]", "BR3: [0, 0, 0]"),
        "duplicate-key": t + "name: again\n",
    }[kind]


def _line(start: str) -> int:
    """Line number of the sample robot.yaml's line that starts (after indentation) with this."""
    return next(k for k, line in enumerate(ROBOT_TEXT.splitlines(), 1)
                if line.strip().startswith(start))


ROBOT_CASES = {  # kind → (line, column, text in the message)
    "not-yaml": (3, 4, "YAML"),
    "not-a-mapping": (None, None, "mapping"),
    "empty": (None, None, "empty"),
    "lacks-geometry": (None, None, "geometry"),
    "lacks-key": (None, None, "link2"),
    "negative-length": (3, None, "link2"),
    "zero-radius": (3, None, "base_radius"),
    "link1-too-short": (3, None, "link1"),
    "inverted-z-limits": (4, None, "limits.z"),
    "inverted-actuator-limits": (4, None, "limits.actuator"),
    "string-for-number": (3, None, "link1"),
    "quoted-number": (4, None, "tilt"),
    "short-vector": (_line("T2:"), None, "targets.T2.position"),
    "nan": (3, None, "platform_radius"),
    "collinear-references": (_line("base_references:"), None, "base_references"),
    "duplicate-key": (len(ROBOT_TEXT.splitlines()) + 1, 1, "name"),
}


@pytest.mark.parametrize("kind", list(ROBOT_CASES))
def test_bad_robot_yaml(ws, kind):
    put("bad-robot.yaml", _robot_variant(kind))
    line, column, text = ROBOT_CASES[kind]
    bad("ik", "--robot", "bad-robot.yaml", "poses.csv", file="bad-robot.yaml", line=line,
        column=column, has=(text,))


@pytest.mark.parametrize("command", ["plan", "fk", "identify", "import", "study"])
def test_bad_robot_yaml_in_other_commands(ws, command):
    put("bad-robot.yaml", _robot_variant("negative-length"))
    rb = ("--robot", "bad-robot.yaml")
    args = {"plan": ("plan", *rb, "--count", 12),
            "fk": ("fk", *rb, "setpoints.csv"),
            "identify": ("identify", *rb, "measurements.csv"),
            "import": ("import", "tracker.csv", "--setpoints", "setpoints.csv", *rb),
            "study": ("study", *rb, "--trials", 2, "--poses", 20)}[command]
    bad(*args, file="bad-robot.yaml", line=3, has=("link2",))


def test_robot_yaml_with_recursive_alias(ws):
    put("bad-robot.yaml", "name: &a [*a]\n")
    bad("ik", "--robot", "bad-robot.yaml", "poses.csv", file="bad-robot.yaml")


# ---------------------------------------------------------------- calibration YAML


@pytest.fixture
def other_robot(ws) -> str:
    return put("other.yaml", ROBOT_TEXT.replace("reference_height: 400.0",
                                                "reference_height: 400.5"))


@pytest.mark.parametrize("command", ["ik", "fk", "validate", "compensate"])
def test_calibration_for_another_robot(ws, other_robot, command):
    rb = ("--robot", other_robot, "-c", "cal.yaml")
    args = {"ik": ("ik", *rb, "poses.csv"), "fk": ("fk", *rb, "setpoints.csv"),
            "validate": ("validate", *rb, "measurements.csv"),
            "compensate": ("compensate", *rb, "--grid", "z=400,alpha=0,beta=0")}[command]
    bad(*args, file="cal.yaml", has=("another robot.yaml", "other.yaml"))


def _cal_variant(kind: str) -> str:
    t = Path("cal.yaml").read_text()
    if kind == "not-yaml":
        return "format: prrucal-calibration/1\nparameters: [\n  {name: x\n"
    if kind == "binary":
        return "\x00\x01\x02"
    if kind == "a-list":
        return "- 1\n- 2\n"
    if kind == "a-poses-csv":
        return POSES
    if kind == "wrong-format":
        return t.replace("prrucal-calibration/1", "prrucal-compensation/1")
    if kind == "robot-yaml":
        return ROBOT_TEXT
    if kind == "truncated":  # cut in the middle of the parameter table
        a, b = t.index("\nparameters:"), t.find("\ncovariance:")
        return t[: (a + (b if b > a else len(t))) // 2].rsplit("\n", 3)[0] + "\n"
    if kind == "deviation-text":
        return re.sub(r"deviation: [^,}\n]+", "deviation: lots", t, count=1)
    if kind == "unknown-parameter":
        return t.replace("name: L1.P.offset", "name: L9.Q.offset", 1)
    if kind == "bad-rotation":
        return re.sub(r"R:\s*\n?\s*- \[", "R:\n  - [7.0, ", t, count=1)
    raise AssertionError(kind)


@pytest.mark.parametrize("kind", ["not-yaml", "binary", "a-list", "a-poses-csv",
                                  "wrong-format", "robot-yaml", "deviation-text",
                                  "unknown-parameter"])
def test_garbage_calibration_yaml(ws, kind):
    text = _cal_variant(kind)
    assert text != Path("cal.yaml").read_text()
    put("cal2.yaml", text)
    bad("ik", *R, "-c", "cal2.yaml", "poses.csv", file="cal2.yaml")


@pytest.mark.parametrize("kind", ["truncated", "no-parameters"])
def test_incomplete_calibration_yaml(ws, kind):
    text = Path("cal.yaml").read_text()
    if kind == "truncated":
        text = _cal_variant("truncated")
        assert "\nparameters:" in text and "\nregistration:" in text
    else:
        text = text[: text.index("\nparameters:")] + "\nparameters: []\n"
    put("cal2.yaml", text)
    bad("ik", *R, "-c", "cal2.yaml", "poses.csv", file="cal2.yaml", has=("parameter",))


def test_calibration_without_robot_sha256(ws):
    text = re.sub(r"(?m)^robot:(\n  .*)+$", "robot: 5", Path("cal.yaml").read_text(), count=1)
    assert "robot: 5" in text
    put("cal2.yaml", text)
    message = bad("ik", *R, "-c", "cal2.yaml", "poses.csv", file="cal2.yaml", has=("sha256",))
    assert "None" not in message and "another robot.yaml" not in message, message


def test_garbage_calibration_in_validate_and_compensate(ws):
    put("cal2.yaml", "::: not [ a calibration\n")
    bad("validate", *R, "-c", "cal2.yaml", "measurements.csv", file="cal2.yaml")
    bad("compensate", *R, "-c", "cal2.yaml", "--grid", "z=400,alpha=0,beta=0",
        file="cal2.yaml")


# ---------------------------------------------------------------- unreachable poses


def test_unreachable_poses_are_flagged_not_dropped(ws):
    put("poses2.csv", "pose_id,z,alpha,beta\nA,400,0,0\nLOW,100,0,0\nB,410,5,-5\n"
                      "HIGH,900,0,0\nSTEEP,400,85,0\nC,380,-5,5\n")
    result = ok(run("ik", *R, "poses2.csv", "-o", "sp2.csv"))
    rows = [line.split(",") for line in Path("sp2.csv").read_text().splitlines()]
    header = rows[0]
    ids = [r[0] for r in rows[1:]]
    reachable = [r[header.index("reachable")] for r in rows[1:]]
    assert ids == ["A", "LOW", "B", "HIGH", "STEEP", "C"]
    assert reachable == ["true", "false", "true", "false", "false", "true"]
    assert "3 of 6 poses are not reachable" in result.stderr
    # simulate refuses such setpoints by name, rather than measuring them
    bad("simulate", *R, "sp2.csv", file="sp2.csv", has=("reachable=false", "LOW"))


def test_fk_keeps_setpoints_without_a_pose(ws):
    put("sp2.csv", "pose_id,d1,d2,d3\nS1,115,115,115\nFAR,9000,0,0\nS3,120,110,118\n")
    result = ok(run("fk", *R, "sp2.csv"))
    rows = [line.split(",") for line in result.stdout.splitlines()]
    status = rows[0].index("status")
    assert [r[0] for r in rows[1:]] == ["S1", "FAR", "S3"]
    assert rows[2][status] != "ok" and rows[1][status] == "ok"


# ---------------------------------------------------------------- files and folders


@pytest.mark.parametrize("command", ["ik-poses", "ik-robot", "ik-calibration", "fk",
                                     "identify", "validate", "import-tracker",
                                     "import-setpoints", "simulate", "compensate-poses",
                                     "plan-robot"])
def test_nonexistent_input_file(ws, command):
    args = {"ik-poses": ("ik", *R, "missing.csv"),
            "ik-robot": ("ik", "--robot", "missing.csv", "poses.csv"),
            "ik-calibration": ("ik", *R, "-c", "missing.csv", "poses.csv"),
            "fk": ("fk", *R, "missing.csv"),
            "identify": ("identify", *R, "missing.csv"),
            "validate": ("validate", *R, "-c", "cal.yaml", "missing.csv"),
            "import-tracker": ("import", "missing.csv", "--setpoints", "setpoints.csv", *R),
            "import-setpoints": ("import", "tracker.csv", "--setpoints", "missing.csv", *R),
            "simulate": ("simulate", *R, "missing.csv"),
            "compensate-poses": ("compensate", *R, "-c", "cal.yaml", "missing.csv"),
            "plan-robot": ("plan", "--robot", "missing.csv", "--count", 12),
            }[command]
    bad(*args, file="missing.csv", has=("not found",))


def test_input_is_a_directory(ws):
    Path("adir").mkdir()
    bad("ik", *R, "adir", file="adir", has=("directory",))


@pytest.mark.parametrize("command", ["ik", "fk", "import", "identify", "validate",
                                     "compensate", "simulate", "study"])
def test_output_into_nonexistent_folder(ws, command):
    target = "nope/deeper/result.txt"
    args = {"ik": ("ik", *R, "poses.csv"), "fk": ("fk", *R, "setpoints.csv"),
            "import": IMPORT, "identify": ("identify", *R, "measurements.csv"),
            "validate": ("validate", *R, "-c", "cal.yaml", "measurements.csv", "--in-sample"),
            "compensate": ("compensate", *R, "-c", "cal.yaml", "--grid",
                           "z=400,alpha=0,beta=0"),
            "simulate": ("simulate", *R, "setpoints.csv"),
            "study": ("study", *R, "--trials", 2, "--poses", 20)}[command]
    before = sorted(p.name for p in Path(".").iterdir())
    message = error_line(run(*args, "-o", target))
    assert "nope/deeper" in message and "folder" in message, message
    assert not Path("nope").exists()
    assert sorted(p.name for p in Path(".").iterdir()) == before


def test_output_is_an_existing_directory(ws):
    Path("adir").mkdir()
    message = error_line(run("ik", *R, "poses.csv", "-o", "adir"))
    assert "adir" in message
    assert sorted(p.name for p in Path("adir").iterdir()) == []
    assert not [p for p in Path(".").iterdir() if p.name.endswith(".tmp")]


def test_output_empty_name(ws):
    result = run("ik", *R, "poses.csv", "-o", "")
    assert result.exit_code in (0, 1), result.stderr
    assert not [p for p in Path(".").iterdir() if p.name.endswith(".tmp")]


def test_simulate_leaves_no_truth_file_when_output_fails(ws):
    bad("simulate", *R, "setpoints.csv", "--truth", "out/truth.yaml", "-o",
        "nope/tracker.csv", output=False)


def test_message_shows_the_file_name_verbatim(ws):
    bad("ik", *R, "run:v:2.csv", file="run:v:2.csv", has=("not found",))


# ---------------------------------------------------------------- options


def test_model_bogus(ws):
    bad("identify", *R, "measurements.csv", "--model", "bogus", has=("bogus", "u-ignored"),
        code=2)
    bad("plan", *R, "--count", 12, "--model", "bogus", has=("bogus", "u-ignored"), code=2)


def test_solver_bogus(ws):
    bad("identify", *R, "measurements.csv", "--solver", "bogus", has=("bogus", "tls"), code=2)


def test_format_bogus(ws):
    bad(*IMPORT, "--format", "bogus", has=("bogus", "sa"))


def test_units_furlong(ws):
    bad(*IMPORT, "--units", "furlong", has=("furlong", "mm"))


def test_set_that_does_not_exist(ws):
    bad("identify", *R, "measurements.csv", "--set", "validation", file="measurements.csv",
        has=("set",))


@pytest.mark.parametrize("args", [["simulate", "setpoints.csv", "--noise", "-1"],
                                  ["simulate", "setpoints.csv", "--error-scale", "-2"],
                                  ["study", "--trials", "1"],
                                  ["plan", "--count", "0"],
                                  ["plan", "--count", "5", "--validation", "-1"],
                                  ["plan", "--count", "100000"]])
def test_bad_numeric_options(ws, args):
    code = 1 if args[-1] == "100000" else 2  # a count allowed, but more than the workspace has
    bad(args[0], *R, *args[1:], code=code)


def _few_poses(n: int) -> str:
    lines = Path("measurements.csv").read_text().splitlines()
    poses = []
    keep = [lines[0]]
    for line in lines[1:]:
        pid = line.split(",")[0]
        if pid != "base" and pid not in poses:
            poses.append(pid)
        if pid == "base" or pid in poses[:n]:
            keep.append(line)
    return "\n".join(keep) + "\n"


@pytest.mark.parametrize("model", ["complete", "u-ignored"])
def test_identify_with_too_few_poses(ws, model):
    put("few.csv", _few_poses(3))
    message = bad("identify", *R, "few.csv", "--model", model)
    more = re.search(r"(\d+) more pose", message)
    assert more and int(more.group(1)) >= 1, message


def test_identify_with_too_few_poses_names_the_file(ws):
    put("few.csv", _few_poses(3))
    bad("identify", *R, "few.csv", file="few.csv", has=("more pose",))


def test_identify_unreachable_setpoints_names_file_and_pose(ws):
    lines = Path("measurements.csv").read_text().splitlines()
    pid = lines[4].split(",")[0]
    out = []
    for line in lines:
        f = line.split(",")
        if f[0] == pid:
            f[2] = "9000"
        out.append(",".join(f))
    put("meas2.csv", "\n".join(out) + "\n")
    bad("identify", *R, "meas2.csv", file="meas2.csv", has=(pid,))


def test_simulate_unreachable_setpoints_names_the_file(ws):
    put("sp2.csv", "pose_id,d1,d2,d3\nS1,115,115,115\nFAR,9000,0,0\n")
    bad("simulate", *R, "sp2.csv", file="sp2.csv", has=("FAR",))


def test_identify_with_a_displaced_base_reference(ws):
    lines = Path("measurements.csv").read_text().splitlines()
    assert lines[1].startswith("base,BR1,")
    f = lines[1].split(",")
    f[5] = "5"
    lines[1] = ",".join(f)
    put("meas2.csv", "\n".join(lines) + "\n")
    bad("identify", *R, "meas2.csv", file="meas2.csv", has=("BR1",))


# ---------------------------------------------------------------- --grid


@pytest.mark.parametrize("grid", [
    "", " , ", "garbage", "z=1:2", "z=380:420:0,alpha=0,beta=0",
    "z=380:420:-10,alpha=0,beta=0", "z=420:380:10,alpha=0,beta=0",
    "z=380:420:10,alpha=0", "z=380:420:10,alpha=0,beta=0,gamma=0",
    "z=380:420:10,z=380:420:10,alpha=0,beta=0", "z=nan:420:10,alpha=0,beta=0",
    "z=380:inf:10,alpha=0,beta=0", "z=380:420:1e-9,alpha=0,beta=0",
    "z=380:420:10:5,alpha=0,beta=0", "z=380..420,alpha=0,beta=0", "z:380:420:10",
])
def test_grid_malformed(ws, grid):
    bad("compensate", *R, "-c", "cal.yaml", "--grid", grid, has=("--grid",), code=2)


def test_grid_with_an_overflowing_range(ws):
    bad("compensate", *R, "-c", "cal.yaml", "--grid", "z=-1e308:1e308:1e307,alpha=0,beta=0",
        has=("--grid",), code=2)


def test_grid_message_quotes_the_grid_verbatim(ws):
    bad("compensate", *R, "-c", "cal.yaml", "--grid", "z=a:b:c,alpha=0,beta=0",
        has=("z=a:b:c",), code=2)


@pytest.mark.parametrize("case", ["compensate", "validate"])
def test_no_python_warnings_on_stderr(ws, case):
    """Real process (pytest would capture the warnings): stderr has no Python warning."""
    if case == "compensate":
        args = ["compensate", *R, "-c", "cal.yaml", "--grid", "z=1e308:1e308:1,alpha=0,beta=0"]
    else:
        out = []
        for line in Path("measurements.csv").read_text().splitlines():
            f = line.split(",")
            if f[0] not in ("pose_id", "base"):
                f[5] = "1e300"
            out.append(",".join(f))
        put("meas2.csv", "\n".join(out) + "\n")
        args = ["validate", *R, "-c", "cal.yaml", "meas2.csv"]
    proc = subprocess.run([*_console_script(), *args], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode in (0, 1, 2), proc.stderr
    assert "Warning" not in proc.stderr, proc.stderr


# ---------------------------------------------------------------- stdin


def test_bad_table_on_stdin_is_named_dash(ws):
    bad("ik", *R, "-", input="pose_id,z,alpha,beta\nP1,400,x,0\n", file="-", line=2, column=3)
    bad("ik", *R, "-", input="", file="-", has=("empty",))


# ---------------------------------------------------------------- the real console script


def _console_script() -> list[str]:
    exe = Path(sys.executable).with_name("prrucal")
    return [str(exe)] if exe.exists() else [sys.executable, "-m", "prrucal.cli"]


@pytest.mark.parametrize("case", ["bad-cell", "bad-robot"])
def test_console_script_one_line_no_traceback(ws, case):
    if case == "bad-cell":
        put("poses2.csv", "pose_id,z,alpha,beta\nP1,400,0,0\nP2,400,oops,0\n")
        args, where = ["ik", "--robot", "robot.yaml", "poses2.csv"], "poses2.csv:3:3: "
    else:
        put("bad-robot.yaml", "geometry: {link1: [1, 2\n")
        args, where = ["ik", "--robot", "bad-robot.yaml", "poses.csv"], "bad-robot.yaml:"
    proc = subprocess.run([*_console_script(), *args, "-o", OUT], capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 1, proc.stderr
    assert "Traceback" not in proc.stderr
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith(f"prrucal: error: {where}"), proc.stderr
    assert proc.stdout == ""
    nothing_written()


# ---------------------------------------------------------------- random text


YAMLISH = "abcdefghijklmnopqrstuvwxyz_ABCT0123456789.,;:-+ \n\t{}[]#'\"&*!|>%@`"
CSVISH = "pose_idzalphbet0123456789.,;:-+eE \n\t\"'naifPTx_"


def _mutations(base: str, alphabet: str) -> st.SearchStrategy[str]:
    edit = st.tuples(st.integers(0, len(base)), st.integers(0, 8),
                     st.text(alphabet=alphabet, max_size=8))

    def apply(edits: list[tuple[int, int, str]]) -> str:
        s = base
        for pos, cut, ins in edits:
            pos = min(pos, len(s))
            s = s[:pos] + ins + s[pos + cut:]
        return s

    return st.lists(edit, min_size=1, max_size=4).map(apply)


def _random_text(base: str, alphabet: str) -> st.SearchStrategy[str]:
    return st.one_of(st.text(alphabet=alphabet, max_size=300), st.text(max_size=80),
                     _mutations(base, alphabet))


@pytest.fixture(scope="module")
def scratch():
    with tempfile.TemporaryDirectory(prefix="prrucal-fuzz-") as d:
        folder = Path(d)
        (folder / "poses.csv").write_text(POSES)
        yield folder


def _never_crashes(result) -> None:
    assert result.exception is None or isinstance(result.exception, SystemExit), (
        f"uncaught {result.exception!r}")
    assert result.exit_code in (0, 1), f"exit {result.exit_code}: {result.stderr}"
    assert "Traceback" not in result.stderr
    if result.exit_code == 1:
        lines = [line for line in result.stderr.splitlines() if line.strip()]
        assert len(lines) == 1 and lines[0].startswith("prrucal: error: "), result.stderr


@settings(max_examples=60, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(text=_random_text(ROBOT_TEXT, YAMLISH))
def test_random_robot_yaml_never_crashes(scratch, text):
    robot = scratch / "robot.yaml"
    robot.write_text(text, encoding="utf-8")
    _never_crashes(run("ik", "--robot", robot, scratch / "poses.csv"))


@settings(max_examples=60, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(text=_random_text(POSES, CSVISH))
def test_random_poses_csv_never_crashes(scratch, text):
    poses = scratch / "random.csv"
    poses.write_text(text, encoding="utf-8")
    _never_crashes(run("ik", "--robot", SAMPLE, poses))
    _never_crashes(run("fk", "--robot", SAMPLE, poses))
