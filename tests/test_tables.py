"""CSV tables: every bad input is a PrrucalError located at the right line and column."""

from __future__ import annotations

import io
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from prrucal.errors import PrrucalError
from prrucal.measurement import tables
from prrucal.measurement.tables import (
    Columns,
    pose_columns,
    read_measurements,
    read_poses,
    read_setpoints,
    read_table,
    setpoint_columns,
    write_table,
)

POSES = "pose_id,z,alpha,beta\nP1,400,0,0\nP2,410,5,-5\n"


def put(tmp_path: Path, text: str | bytes, name: str = "t.csv") -> Path:
    path = tmp_path / name
    path.write_bytes(text if isinstance(text, bytes) else text.encode())
    return path


def fails(fn, *args, line=None, column=None, match: str = "") -> PrrucalError:
    with pytest.raises(PrrucalError) as info:
        fn(*args)
    err = info.value
    assert (err.line, err.column) == (line, column), str(err)
    assert match in err.message, str(err)
    return err


def test_reads_poses(tmp_path):
    df = read_poses(put(tmp_path, POSES))
    assert df["pose_id"].tolist() == ["P1", "P2"]
    assert df["z"].dtype == float and df["beta"].tolist() == [0.0, -5.0]
    assert list(df.attrs["lines"]) == [2, 3]


def test_empty_file(tmp_path):
    err = fails(read_poses, put(tmp_path, ""), match="empty file")
    assert str(err).startswith(str(tmp_path / "t.csv") + ": ")


def test_blank_file(tmp_path):
    fails(read_poses, put(tmp_path, " \n\n  \n"), match="empty file")


def test_header_only(tmp_path):
    fails(read_poses, put(tmp_path, "pose_id,z,alpha,beta\n"), line=1, match="only a header")


def test_missing_column(tmp_path):
    err = fails(read_poses, put(tmp_path, "pose_id,z,alpha\nP1,1,2\n"), line=1,
                match="missing column 'beta'")
    assert "found: pose_id, z, alpha" in err.message


def test_misspelled_column(tmp_path):
    fails(read_poses, put(tmp_path, "pose id,z,alpha,beta\nP1,1,2,3\n"), line=1, column=1,
          match="missing column 'pose_id' (found 'pose id' — misspelled?)")


def test_duplicate_column(tmp_path):
    fails(read_poses, put(tmp_path, "pose_id,z,z,alpha,beta\nP1,1,1,2,3\n"), line=1, column=3,
          match="duplicate column 'z'")


def test_duplicate_column_by_case(tmp_path):
    fails(read_poses, put(tmp_path, "pose_id,Z,alpha,beta,z \nP1,1,2,3,4\n"), line=1,
          column=5, match="duplicate column 'z'")


def test_case_insensitive_header_and_whitespace(tmp_path):
    df = read_poses(put(tmp_path, " Pose_ID , Z ,alpha, beta \n  P1 ,  400 , 1 ,2\n"))
    assert list(df.columns) == ["pose_id", "z", "alpha", "beta"]
    assert df.loc[0, "pose_id"] == "P1" and df.loc[0, "z"] == 400.0


@pytest.mark.parametrize("bad", ["4o0", "1_000", "0x10", "\u0661\u0662", "1.2.3", "--1"])
def test_non_numeric(tmp_path, bad):
    fails(read_poses, put(tmp_path, POSES + f"P3,{bad},0,0\n"), line=4, column=2,
          match=f"{bad!r} in numeric column 'z' is not a number")


def test_decimal_comma_hint(tmp_path):
    fails(read_poses, put(tmp_path, "pose_id;z;alpha;beta\nP1;400,5;0;0\n"), line=2, column=2,
          match="decimal comma")


@pytest.mark.parametrize("bad", ["nan", "NaN", "inf", "-inf", "Infinity", "1e999"])
def test_non_finite(tmp_path, bad):
    fails(read_poses, put(tmp_path, POSES + f"P3,400,{bad},0\n"), line=4, column=3,
          match=f"'{bad}' in numeric column 'alpha'")


def test_empty_cell(tmp_path):
    fails(read_poses, put(tmp_path, POSES + "P3,400,1,\n"), line=4, column=4,
          match="empty value in numeric column 'beta'")


def test_empty_pose_id(tmp_path):
    fails(read_poses, put(tmp_path, POSES + " ,400,1,1\n"), line=4, column=1,
          match="empty pose_id")


def test_too_many_fields(tmp_path):
    fails(read_poses, put(tmp_path, POSES + "P3,400,1,1,7\n"), line=4, column=5,
          match="line has 5 fields, the header has 4")


def test_too_few_fields(tmp_path):
    fails(read_poses, put(tmp_path, POSES + "P3,400,1\n"), line=4,
          match="line has 3 fields, the header has 4")


def test_duplicate_key(tmp_path):
    err = fails(read_poses, put(tmp_path, POSES + "P1,420,0,0\n"), line=4, column=1,
                match="duplicate pose_id 'P1'")
    assert "line 2" in err.message


def test_duplicate_measurement_key(tmp_path):
    text = "pose_id,target,d1,d2,d3,x,y,z\nP1,T1,1,2,3,4,5,6\nP1,T2,1,2,3,4,5,6\n" \
           "P1,T1,1,2,3,4,5,6\n"
    err = fails(read_measurements, put(tmp_path, text), line=4, column=1,
                match="duplicate (pose_id, target) ('P1', 'T1')")
    assert "also on line 2" in err.message


@pytest.mark.parametrize("sep", [";", "\t"])
def test_other_separators(tmp_path, sep):
    df = read_poses(put(tmp_path, POSES.replace(",", sep)))
    expected = read_poses(put(tmp_path, POSES, "c.csv"))
    pd.testing.assert_frame_equal(df, expected)


def test_bom_and_crlf(tmp_path):
    df = read_poses(put(tmp_path, b"\xef\xbb\xbf" + POSES.replace("\n", "\r\n").encode()))
    assert list(df.columns) == ["pose_id", "z", "alpha", "beta"]
    assert df["pose_id"].tolist() == ["P1", "P2"]
    fails(read_poses, put(tmp_path, b"\xef\xbb\xbf" + b"pose_id,z,alpha,beta\r\nP1,x,0,0\r\n"),
          line=2, column=2, match="'x'")


def test_ids_stay_text(tmp_path):
    df = read_setpoints(put(tmp_path, "pose_id,d1,d2,d3\n007,1,2,3\n1e3,1,2,3\n"))
    assert df["pose_id"].tolist() == ["007", "1e3"]


def test_extra_columns_kept(tmp_path):
    df = read_poses(put(tmp_path, "pose_id,z,alpha,beta,set\nP1,400,0,0,007\n"))
    assert df.loc[0, "set"] == "007"


def test_setpoints_ik_columns_numeric(tmp_path):
    df = read_setpoints(put(tmp_path, "pose_id,d1,d2,d3,x,y,gamma,reachable\n"
                                      "P1,1,2,3,0.1,0.2,0.3,true\n"))
    assert df["gamma"].dtype == float and df.loc[0, "reachable"] == "true"


def ik_like(faults: dict[tuple[int, str], str] | None = None) -> tuple[str, list[int]]:
    """Setpoints as ik writes them, 11 rows (every 4th unreachable, its x, y, γ empty), blank
    lines, padded and non-ASCII cells; ``faults`` replace (row, column) cells. Returns the
    text and each row's file line."""
    head = ["pose_id", "d1", "d2", "d3", "x", "y", "gamma", "reachable", "set"]
    text, lines = ",".join(head) + "\n\n", []
    for i in range(11):
        reach = i % 4 != 3
        cells = dict(zip(head, [f"P{i}", f" {i}.5 ", str(2 * i), f"-{i}",
                                f"0.{i}" if reach else "", f"{i}e-3" if reach else "",
                                f"-{i}" if reach else "", str(reach).lower(), f"é{i}"],
                         strict=True))
        cells.update({c: v for (row, c), v in (faults or {}).items() if row == i})
        lines.append(text.count("\n") + 1)
        text += ",".join(cells[c] for c in head) + "\n" + ("\n" if i == 5 else "")
    return text, lines


def test_blocks_read_as_one(tmp_path, monkeypatch):
    text, lines = ik_like()
    whole = setpoint_columns(put(tmp_path, text))
    monkeypatch.setattr(tables, "READ_BLOCK", 3)
    blocks = setpoint_columns(put(tmp_path, text))
    assert list(blocks.lines) == list(whole.lines) == lines
    assert lines[:3] == [3, 4, 5] and lines[6] == 10  # blank lines after the header, row 5
    assert (blocks.columns, blocks.numbers, blocks.header_line) == (
        whole.columns, whole.numbers, whole.header_line)
    for name in whole.columns:
        assert blocks[name].dtype == whole[name].dtype
        np.testing.assert_array_equal(blocks[name], whole[name])
    assert blocks["d1"][10] == 10.5 and np.isnan(blocks["x"][7]) and blocks["set"][9] == "é9"


@pytest.mark.parametrize("faults, row, column, match", [
    ({(9, "d1"): "zz", (1, "d3"): "inf"}, 9, 2, "'zz'"),  # the first column's, not block's
    ({(1, "d1"): "1e9", (9, "d1"): "zz"}, 9, 2, "'zz'"),  # a non-number before a range
    ({(1, "x"): "", (8, "d2"): "1e999"}, 8, 3, "out of range"),
    ({(2, "pose_id"): "P10"}, 10, 1, "duplicate pose_id"),
])
def test_blocks_find_the_first_error_as_one(tmp_path, monkeypatch, faults, row, column,
                                            match):
    text, lines = ik_like(faults)
    path = put(tmp_path, text)
    for block in (tables.READ_BLOCK, 3, 1):
        monkeypatch.setattr(tables, "READ_BLOCK", block)
        fails(setpoint_columns, path, line=lines[row], column=column, match=match)


def test_dropped_columns_are_not_read(tmp_path, monkeypatch):
    monkeypatch.setattr(tables, "READ_BLOCK", 4)
    text, _ = ik_like({(5, "x"): "zz", (6, "gamma"): "nan"})
    table = setpoint_columns(put(tmp_path, text), drop=("x", "gamma", "reachable"))
    assert table.columns == ["pose_id", "d1", "d2", "d3", "y", "set"]
    assert table.numbers == {"pose_id": 1, "d1": 2, "d2": 3, "d3": 4, "y": 6, "set": 9}
    assert np.isnan(table["y"][3])  # empty where the dropped 'reachable' is false
    text, lines = ik_like({(4, "set"): "a,b"})
    fails(setpoint_columns, put(tmp_path, text), ("x",), line=lines[4], column=10,
          match="10 fields, the header has 9")


def test_base_pose_reserved(tmp_path):
    fails(read_poses, put(tmp_path, POSES + "Base,400,0,0\n"), line=4, column=1,
          match="reserved")


def test_blank_lines_and_quotes_keep_line_numbers(tmp_path):
    text = '\npose_id,z,alpha,beta,note\n"P1",400,0,0,"two\nlines"\n\nP2,400,0,zz,x\n'
    fails(read_poses, put(tmp_path, text), line=6, column=4, match="'zz'")


def test_trailing_separators_ignored(tmp_path):
    df = read_poses(put(tmp_path, "pose_id,z,alpha,beta,\nP1,400,0,0,\nP2,400,0,0\n,,,,\n"))
    assert list(df.columns) == ["pose_id", "z", "alpha", "beta"] and len(df) == 2


def test_data_under_unnamed_column(tmp_path):
    fails(read_poses, put(tmp_path, "pose_id,z,alpha,beta,\nP1,400,0,0,9\n"), line=2,
          column=5, match="without a name")


def test_single_column_hint(tmp_path):
    fails(read_poses, put(tmp_path, "pose_id z alpha beta\nP1 1 2 3\n"), line=1,
          match="separate columns")


def test_measurements_base_rows(tmp_path):
    text = ("pose_id,target,d1,d2,d3,x,y,z,extra\nbase,BR1,,,,300,0,0,a\n"
            "P1,T1,1,2,3,4,5,6,b\n")
    df = read_measurements(put(tmp_path, text))
    assert np.isnan(df.loc[0, ["d1", "d2", "d3"]].to_numpy(dtype=float)).all()
    assert df.loc[1, "d3"] == 3.0 and df["extra"].tolist() == ["a", "b"]


def test_measurements_empty_actuator_outside_base(tmp_path):
    text = "pose_id,target,d1,d2,d3,x,y,z\nbase,BR1,,,,300,0,0\nP1,T1,1,,3,4,5,6\n"
    fails(read_measurements, put(tmp_path, text), line=3, column=4,
          match="empty value in numeric column 'd2'")


def test_measurements_base_needs_coordinates(tmp_path):
    text = "pose_id,target,d1,d2,d3,x,y,z\nbase,BR1,,,,300,,0\n"
    fails(read_measurements, put(tmp_path, text), line=2, column=7, match="'y'")


def test_write_read_round_trip(tmp_path):
    df = pd.DataFrame({"pose_id": ["base", "007"], "target": ["BR1", "T1"],
                       "d1": [np.nan, 1.25], "d2": [np.nan, 2.0], "d3": [np.nan, 1 / 3],
                       "x": [300.0, 1e-7], "y": [0.0, -2.5], "z": [0.0, 400.0],
                       "note": ["a,b", "c"]})
    path = tmp_path / "m.csv"
    write_table(df, path)
    raw = path.read_bytes()
    assert b"\r" not in raw and raw.startswith(b"pose_id,target,d1,d2,d3,x,y,z,note\nbase,BR1,,,,")
    back = read_measurements(path)
    assert back["pose_id"].tolist() == ["base", "007"] and back["note"].tolist() == ["a,b", "c"]
    np.testing.assert_allclose(back[["x", "y", "z"]], df[["x", "y", "z"]], rtol=1e-9)
    assert back.loc[1, "d3"] == pytest.approx(1 / 3, rel=1e-9)


def test_columns_are_the_frame_without_pandas(tmp_path):
    """pose_columns (numpy only) holds what read_poses' DataFrame holds, with the same line
    numbers, and writes the same bytes."""
    path = put(tmp_path, "pose_id,z,alpha,beta,set\n\nP1,400,0,0,a\n007,410.5,5,-5,\n")
    table, df = pose_columns(path), read_poses(path)
    assert isinstance(table, Columns) and table.columns == list(df.columns) == [
        "pose_id", "z", "alpha", "beta", "set"]
    assert table["pose_id"].tolist() == df["pose_id"].tolist() == ["P1", "007"]
    np.testing.assert_array_equal(table.numeric(["z", "alpha", "beta"]),
                                  df[["z", "alpha", "beta"]].to_numpy(float))
    assert list(table.lines) == list(df.attrs["lines"]) == [3, 4]
    assert table.numbers == df.attrs["columns"] and table.numbers["set"] == 5
    write_table(table, tmp_path / "a.csv")
    write_table(df, tmp_path / "b.csv")
    assert (tmp_path / "a.csv").read_bytes() == (tmp_path / "b.csv").read_bytes()
    fails(pose_columns, put(tmp_path, POSES + "P1,420,0,0\n"), line=4, column=1,
          match="duplicate pose_id 'P1': also on line 2")


def test_write_stdout(capsys):
    write_table(pd.DataFrame({"pose_id": ["P1"], "z": [400.5]}), "-")
    assert capsys.readouterr().out == "pose_id,z\nP1,400.5\n"


def test_read_stdin(monkeypatch):
    monkeypatch.setattr(sys, "stdin", io.TextIOWrapper(io.BytesIO(POSES.encode())))
    assert read_poses("-")["pose_id"].tolist() == ["P1", "P2"]
    monkeypatch.setattr(sys, "stdin", io.TextIOWrapper(io.BytesIO(b"pose_id,z\n")))
    fails(read_poses, "-", line=1, match="missing column")


def test_missing_file(tmp_path):
    fails(read_poses, tmp_path / "nope.csv", match="file not found")


ALPHABET = st.sampled_from(list(",;\t\n\r \"'#/") + list("pose_idzalphbetx") +
                           list("0123456789.-+eE") + ["nan", "inf", "base", "\ufeff", "\x00",
                                                      "pose_id", "target", "d1"])
TEXTS = st.one_of(st.text(max_size=200), st.lists(ALPHABET, max_size=80).map("".join))
HEADERS = st.sampled_from(["pose_id,z,alpha,beta\n", "pose_id;target;d1;d2;d3;x;y;z\n",
                           "pose_id,target,d1,d2,d3,x,y,z\n", ""])


@settings(max_examples=150, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(head=HEADERS, body=TEXTS)
def test_fuzz_only_prrucal_errors(tmp_path, head, body):
    path = tmp_path / "fuzz.csv"
    path.write_bytes((head + body).encode("utf-8", "surrogatepass"))
    for reader in (read_poses, read_measurements,
                   lambda p: read_table(p, ["pose_id"], key=["pose_id"])):
        try:
            df = reader(path)
        except PrrucalError as err:
            assert str(err)
        else:
            assert isinstance(df, pd.DataFrame) and len(df) > 0


def test_measurement_environment_columns_are_numbers_or_empty(tmp_path):
    """temperature, pressure, humidity: read as numbers (NaN where empty); text is refused
    where it stands, whichever command reads the file."""
    head = "pose_id,target,d1,d2,d3,x,y,z,temperature,pressure\n"
    good = put(tmp_path, head + "base,BR1,,,,1,2,3,20.5,\nC1,T1,1,2,3,4,5,6,,1013\n")
    table = read_measurements(good)
    assert table["temperature"].tolist()[0] == 20.5 and np.isnan(table["temperature"][1])
    assert table["pressure"].tolist()[1] == 1013.0
    bad = put(tmp_path, head + "base,BR1,,,,1,2,3,warm,1013\n", "bad.csv")
    fails(read_measurements, bad, line=2, column=9, match="temperature")
