"""SpatialAnalyzer exports as SA writes them (no header row), single-name tables, units from
axis comments, per-point uncertainties (DESIGN §10).

Every export here is written by :func:`sa_export` below from the same generic table; each
must import to the same table as the generic millimetre file.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from test_tracker import fails, put, reads_or_refuses, simulated

from prrucal.errors import PrrucalError
from prrucal.measurement.measurements import from_table
from prrucal.measurement.sa_export import parse_columns
from prrucal.measurement.tables import read_measurements, write_table
from prrucal.measurement.tracker import detect_format, import_tracker, read_tracker
from prrucal.model.robot import Robot, load_robot, sample_robot_path

MM = {"mm": 1.0, "m": 1000.0, "in": 25.4}
UNIT_WORD = {"mm": "mm", "m": "m", "in": "in"}
DIGITS = {"mm": 6, "m": 9, "in": 10}
"""Fixed decimals that keep the 6 decimals (mm) of the generic file to 1e-9 relative."""


@pytest.fixture(scope="module")
def robot() -> Robot:
    return load_robot(sample_robot_path())


@dataclass(frozen=True)
class Layout:
    """The options of SA's point export dialog, and how the file spells things."""

    names: str = "cgt"            # cgt: Collection Group Target; gt; t: Target alone
    sep: str = ","                # ",", ", ", " , ", " ", "\t", "   "
    numbers: str = "fixed"        # fixed or sci
    extra_digits: int = 0
    unit: str = "mm"
    version_comment: bool = True
    axis_comment: bool = True     # "// Cartesian, X Y Z, <unit>"
    column_list: bool = False     # "// Collection, Group, Target, X, Y, Z, …"
    trailing: tuple[str, ...] = ()  # of: tolerance, uncertainty, time, offsets, comment
    base_spelling: str = "Base"
    joiner: str = "_"             # target-only names: pose + joiner + target
    crlf: bool = False


TRAILING = ("tolerance", "uncertainty", "time", "offsets", "comment")


def _number(value: float, lay: Layout) -> str:
    if lay.numbers == "sci":
        return f"{value:.16e}"
    return f"{value:.{DIGITS[lay.unit] + lay.extra_digits}f}"


def _trailing(kind: str, sig: np.ndarray, k: int, lay: Layout) -> list[str]:
    if kind == "tolerance":
        return ["-0.050", "0.050"]
    if kind == "uncertainty":
        return [_number(s / MM[lay.unit], lay) for s in sig]
    if kind == "time":
        return [f"2026/12/15 10:{k // 60:02d}:{k % 60:02d}"]
    if kind == "offsets":
        return ["0.0000", "0.0000"]
    return ["re-shot after bump" if lay.sep.strip() else "re-shot"]


def _column_names(lay: Layout) -> list[str]:
    names = {"cgt": ["Collection", "Group", "Target"], "gt": ["Group", "Target"],
             "t": ["Target"]}[lay.names]
    more = {"tolerance": ["Tol-", "Tol+"], "uncertainty": ["Ux", "Uy", "Uz"],
            "time": ["Time"], "offsets": ["Planar Offset", "Radial Offset"],
            "comment": ["Comment"]}
    return names + ["X", "Y", "Z"] + [c for t in lay.trailing for c in more[t]]


def sa_export(tracker: pd.DataFrame, lay: Layout) -> str:
    """The tracker table (mm, maybe with sx,sy,sz) as SA's point export writes it."""
    out = []
    if lay.version_comment:
        out += ["// SpatialAnalyzer Version 2023.1.0404.1", "// Working Frame: Tracker 1"]
    if lay.axis_comment:
        out.append(f"// Cartesian, X Y Z, {UNIT_WORD[lay.unit]}")
    if lay.column_list:
        out.append("// " + ", ".join(_column_names(lay)))
    sig = (tracker[["sx", "sy", "sz"]].to_numpy(float) if "sx" in tracker
           else np.full((len(tracker), 3), 0.01))
    for k, r in enumerate(tracker.itertuples()):
        group = lay.base_spelling + r.pose_id[4:] if r.pose_id.startswith("base") else r.pose_id
        names = {"cgt": ["Job", group, r.target], "gt": [group, r.target],
                 "t": [f"{group}{lay.joiner}{r.target}"]}[lay.names]
        xyz = [_number(v / MM[lay.unit], lay) for v in (r.x, r.y, r.z)]
        fields = names + xyz + [f for t in lay.trailing for f in _trailing(t, sig[k], k, lay)]
        out.append(lay.sep.join(fields))
    end = "\r\n" if lay.crlf else "\n"
    return end.join(out) + end


def read(tmp_path: Path, tracker: pd.DataFrame, lay: Layout, fmt: str = "sa",
         name: str = "sa.txt") -> pd.DataFrame:
    path = put(tmp_path, sa_export(tracker, lay), name)
    return read_tracker(path, fmt=fmt, units=None if lay.axis_comment else lay.unit)


def with_sigmas(tracker: pd.DataFrame, seed: int = 5) -> pd.DataFrame:
    rng = np.random.default_rng(seed)
    s = np.round(rng.uniform(0.004, 0.03, (len(tracker), 3)), 6)
    return tracker.assign(sx=s[:, 0], sy=s[:, 1], sz=s[:, 2])


def assert_same(a: pd.DataFrame, b: pd.DataFrame, sigmas: bool = False) -> None:
    """Same names and coordinates to 1e-9 relative (and sx,sy,sz to 1e-6: the few digits
    printed of a small number)."""
    assert a["pose_id"].tolist() == b["pose_id"].tolist()
    assert a["target"].tolist() == b["target"].tolist()
    np.testing.assert_allclose(a[["x", "y", "z"]].to_numpy(float),
                               b[["x", "y", "z"]].to_numpy(float), rtol=1e-9, atol=0)
    if sigmas:
        np.testing.assert_allclose(a[["sx", "sy", "sz"]].to_numpy(float),
                                   b[["sx", "sy", "sz"]].to_numpy(float), rtol=1e-6, atol=0)
    assert sigmas or "sx" not in a.columns


# --- every layout imports to the generic table ----------------------------------------------

LAYOUTS = [Layout(names=n, sep=s) for n in ("cgt", "gt", "t") for s in (",", " , ", " ")]


@pytest.mark.parametrize("fmt", ["sa", "auto"])
@pytest.mark.parametrize("lay", LAYOUTS, ids=lambda x: f"{x.names}[{x.sep}]")
def test_layouts_import_like_the_generic_file(tmp_path, robot, lay, fmt):
    tracker, setpoints = simulated(robot)
    write_table(tracker, tmp_path / "gen.csv", float_format="%.6f")
    write_table(setpoints, tmp_path / "sp.csv")
    path = put(tmp_path, sa_export(pd.read_csv(tmp_path / "gen.csv", dtype={"pose_id": str}),
                                   lay), "sa.txt")
    assert detect_format(path.read_text()) == "sa"
    a, _ = import_tracker(tmp_path / "gen.csv", tmp_path / "sp.csv", robot)
    b, _ = import_tracker(path, tmp_path / "sp.csv", robot, fmt=fmt)
    pd.testing.assert_frame_equal(a, b, rtol=1e-9)


@pytest.mark.parametrize("lay", [
    Layout(numbers="sci", unit="m", sep="\t"),
    Layout(unit="in", axis_comment=False, version_comment=False, names="gt", sep="   "),
    Layout(trailing=TRAILING, sep=", ", crlf=True, base_spelling="BASE"),
    Layout(trailing=("time", "comment"), sep=" ", names="t", joiner="."),
    Layout(trailing=("tolerance", "uncertainty", "time"), column_list=True, unit="m"),
], ids=["sci-m-tab", "in-no-comments", "all-trailing-crlf", "time-comment-dot", "listed"])
def test_options_read_like_the_generic_file(tmp_path, robot, lay):
    tracker, _ = simulated(robot)
    write_table(tracker, tmp_path / "gen.csv", float_format="%.6f")
    generic = read_tracker(tmp_path / "gen.csv")
    back = read(tmp_path, generic, lay)
    assert_same(back.drop(columns=["sx", "sy", "sz"], errors="ignore"), generic)
    assert ("sx" in back.columns) == lay.column_list


def test_export_order_does_not_matter(tmp_path, robot):
    """SA may sort by group and name: the table follows the setpoints and robot.yaml."""
    tracker, setpoints = simulated(robot)
    write_table(tracker, tmp_path / "gen.csv", float_format="%.6f")
    write_table(setpoints, tmp_path / "sp.csv")
    generic = read_tracker(tmp_path / "gen.csv")
    shuffled = generic.sample(frac=1.0, random_state=3).reset_index(drop=True)
    path = put(tmp_path, sa_export(shuffled, Layout(names="gt", sep=",")), "sa.txt")
    a, _ = import_tracker(tmp_path / "gen.csv", tmp_path / "sp.csv", robot)
    b, _ = import_tracker(path, tmp_path / "sp.csv", robot)
    pd.testing.assert_frame_equal(a, b, rtol=1e-9)


def test_uncertainties_carried_in_mm(tmp_path, robot):
    tracker, setpoints = simulated(robot)
    write_table(with_sigmas(tracker), tmp_path / "gen.csv", float_format="%.6f")
    write_table(setpoints, tmp_path / "sp.csv")
    generic = read_tracker(tmp_path / "gen.csv")
    assert list(generic.columns) == ["pose_id", "target", "x", "y", "z", "sx", "sy", "sz"]
    lay = Layout(trailing=("tolerance", "uncertainty", "time", "comment"), column_list=True,
                 unit="m", sep=" ")
    path = put(tmp_path, sa_export(generic, lay), "sa.txt")
    assert_same(read_tracker(path), generic, sigmas=True)
    a, _ = import_tracker(tmp_path / "gen.csv", tmp_path / "sp.csv", robot)
    b, _ = import_tracker(path, tmp_path / "sp.csv", robot)
    assert b["time"].str.fullmatch(r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d").all()  # ISO 8601
    pd.testing.assert_frame_equal(a, b.drop(columns="time"), rtol=1e-9)
    assert list(a.columns[8:11]) == ["sx", "sy", "sz"]
    write_table(b, tmp_path / "m.csv")
    meas = from_table(read_measurements(tmp_path / "m.csv"), robot)
    pose_rows = generic[generic.pose_id != "base"]
    first = pose_rows.iloc[0]
    k = robot.target_names.index(first.target)
    np.testing.assert_allclose(meas.sigmas[0, k], first[["sx", "sy", "sz"]].to_numpy(float),
                               rtol=1e-9)
    base_a1 = generic[(generic.pose_id == "base") & (generic.target == "BR1")]
    np.testing.assert_allclose(meas.base_sigmas["base"]["BR1"],
                               base_a1[["sx", "sy", "sz"]].to_numpy(float)[0], rtol=1e-9)


def test_no_uncertainty_columns_means_no_sigmas(tmp_path, robot):
    tracker, setpoints = simulated(robot)
    write_table(tracker, tmp_path / "gen.csv")
    write_table(setpoints, tmp_path / "sp.csv")
    table, _ = import_tracker(tmp_path / "gen.csv", tmp_path / "sp.csv", robot)
    assert "sx" not in table.columns
    assert from_table(table, robot).sigmas is None


def test_uncertainty_columns_given_on_the_command_line(tmp_path, robot):
    tracker, _ = simulated(robot)
    generic = with_sigmas(tracker)
    lay = Layout(trailing=("uncertainty", "time"), names="gt", sep=",")
    path = put(tmp_path, sa_export(generic, lay), "sa.txt")
    assert "sx" not in read_tracker(path).columns    # not located without a column list
    df = read_tracker(path, columns="Group,Target,X,Y,Z,Ux,Uy,Uz,Time")
    np.testing.assert_allclose(df[["sx", "sy", "sz"]], generic[["sx", "sy", "sz"]], rtol=1e-9)


# --- hypothesis: random choices of the export options round-trip -----------------------------

LAYOUT_STRATEGY = st.builds(
    Layout,
    names=st.sampled_from(["cgt", "gt", "t"]),
    sep=st.sampled_from([",", ", ", " , ", " ,", " ", "\t", "   "]),
    numbers=st.sampled_from(["fixed", "sci"]),
    extra_digits=st.integers(0, 4),
    unit=st.sampled_from(["mm", "m", "in"]),
    version_comment=st.booleans(),
    axis_comment=st.booleans(),
    column_list=st.booleans(),
    trailing=st.lists(st.sampled_from(TRAILING), unique=True).map(
        lambda t: tuple(x for x in TRAILING if x in t)),
    base_spelling=st.sampled_from(["base", "Base", "BASE"]),
    joiner=st.sampled_from(["_", "."]),
    crlf=st.booleans(),
)


@settings(max_examples=60, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(lay=LAYOUT_STRATEGY, fmt=st.sampled_from(["sa", "auto"]))
def test_random_layouts_round_trip(tmp_path, robot, lay, fmt):
    tracker, _ = simulated(robot, n_poses=3)
    write_table(with_sigmas(tracker), tmp_path / "gen.csv", float_format="%.6f")
    generic = read_tracker(tmp_path / "gen.csv")
    back = read(tmp_path, generic, lay, fmt)
    listed = lay.column_list and "uncertainty" in lay.trailing
    assert_same(back, generic if listed else generic.drop(columns=["sx", "sy", "sz"]),
                sigmas=listed)
    assert back.attrs["units"] == lay.unit


# --- single names, other vendors' tables -----------------------------------------------------

@pytest.mark.parametrize(("name", "pose", "target"), [
    ("P012_T1", "P012", "T1"), ("base_BR1", "base", "BR1"), ("base-end_BR1", "base-end", "BR1"),
    ("BASE-End.BR2", "base-end", "BR2"), ("cal_P012_T3", "cal_P012", "T3"), ("P7.T2", "P7", "T2"),
])
def test_default_split_of_single_names(tmp_path, name, pose, target):
    df = read_tracker(put(tmp_path, f"{name} 1.0 2.0 3.0\n"))
    assert (df.loc[0, "pose_id"], df.loc[0, "target"]) == (pose, target)


def test_single_name_without_pose_part(tmp_path):
    fails(read_tracker, put(tmp_path, "P1_T1 1 2 3\nT1 1 2 3\n"), line=2, column=1,
          match="point name 'T1' has no pose part")


def test_pattern_on_single_names(tmp_path):
    text = "// Cartesian, X Y Z, mm\nbase-BR1 1 2 3\nP012-T1 1 2 3\nP013-T2 1 2 3\n"
    df = read_tracker(put(tmp_path, text), pattern=r"(?P<pose>.+)-(?P<target>[^-]+)")
    assert df["pose_id"].tolist() == ["base", "P012", "P013"]
    assert df["target"].tolist() == ["BR1", "T1", "T2"]
    fails(read_tracker, put(tmp_path, text), pattern=r"(?P<pose>P\d+)-(?P<target>T\d)",
          line=2, column=1, match="'base-BR1' does not match the pattern")


@pytest.mark.parametrize("header", ["Point,X,Y,Z", "name;x;y;z", "Point ID,X,Y,Z",
                                    "label,X,Y,Z,sx,sy,sz"])
def test_generic_single_name_column(tmp_path, robot, header):
    tracker, setpoints = simulated(robot)
    sep = ";" if ";" in header else ","
    rows = [sep.join([f"{r.pose_id}_{r.target}", f"{r.x:.6f}", f"{r.y:.6f}", f"{r.z:.6f}"]
                     + (["0.01", "0.01", "0.02"] if "sx" in header else []))
            for r in tracker.itertuples()]
    path = put(tmp_path, "\n".join([header, *rows]) + "\n", "vendor.csv")
    write_table(tracker, tmp_path / "gen.csv", float_format="%.6f")
    write_table(setpoints, tmp_path / "sp.csv")
    a, _ = import_tracker(tmp_path / "gen.csv", tmp_path / "sp.csv", robot)
    b, _ = import_tracker(path, tmp_path / "sp.csv", robot, fmt="generic")
    pd.testing.assert_frame_equal(a, b.drop(columns=["sx", "sy", "sz"], errors="ignore"),
                                  rtol=1e-9)


def test_base_names_split_by_default_whatever_the_pattern(tmp_path):
    df = read_tracker(put(tmp_path, "base_BR1 1 2 3\nP012-T1 1 2 3\n"),
                      pattern=r"(?P<pose>P\d+)-(?P<target>T\d)")
    assert df["pose_id"].tolist() == ["base", "P012"]


def test_negative_sigma_in_a_table(tmp_path):
    fails(read_tracker, put(tmp_path, "Point,X,Y,Z,Ux,Uy,Uz\nP1_T1,1,2,3,0.1,-0.2,0\n"),
          line=2, column=6, match="negative uncertainty -0.2 in column 'Uy'")
    # a zero 1-sigma would have infinite weight in identify: refused here, with its place
    fails(read_tracker, put(tmp_path, "pose_id,target,x,y,z,sx,sy,sz\nP1,T1,1,2,3,0.1,,0\n"),
          line=2, column=8, match="'sz': 0 is not a positive number")


def test_group_and_name_columns(tmp_path):
    df = read_tracker(put(tmp_path, "Group,Name,X,Y,Z\nBase,BR1,1,2,3\nP1,T1,4,5,6\n"))
    assert df["pose_id"].tolist() == ["base", "P1"] and df["target"].tolist() == ["BR1", "T1"]


def test_generic_table_with_sigma_columns_in_metres(tmp_path):
    df = read_tracker(put(tmp_path, "pose_id,target,x,y,z,sx,sy,sz\nP1,T1,1,2,3,1e-5,2e-5,\n"),
                      units="m")
    np.testing.assert_allclose(df.loc[0, ["x", "y", "z", "sx", "sy"]].to_numpy(float),
                               [1000, 2000, 3000, 0.01, 0.02])
    assert np.isnan(df.loc[0, "sz"])


# --- units and coordinate systems -----------------------------------------------------------

@pytest.mark.parametrize(("comment", "unit"), [
    ("// Cartesian, X Y Z, mm", "mm"), ("// Cartesian, X Y Z, Meters", "m"),
    ("// Cartesian, X Y Z, in, deg", "in"), ("// Units: inches", "in"),
    ("// Cartesian X Y Z (m)", "m"), ("// Coordinates in Cartesian frame", "mm"),
    ("// X Y Z (Millimeters)", "mm"), ("// Length units = inches", "in"),
    ("// Cartesian, Linear units: m", "m"), ("// X Y Z in inches", "in"),
])
def test_unit_from_axis_comment(tmp_path, comment, unit):
    df = read_tracker(put(tmp_path, f"{comment}\nP1 T1 1 2 3\n"))
    assert df.attrs["units"] == unit and df.loc[0, "x"] == MM[unit]


def test_unit_conflict_is_an_error(tmp_path):
    path = put(tmp_path, "// SA 2023\n// Cartesian, X Y Z, m\nP1 T1 1 2 3\n")
    fails(read_tracker, path, units="mm", line=2, match="says its coordinates are in m, but "
          "--units is mm")
    assert read_tracker(path, units="m").loc[0, "x"] == 1000.0


def test_unsupported_unit_and_two_units(tmp_path):
    fails(read_tracker, put(tmp_path, "// Cartesian, X Y Z, feet\nP1 T1 1 2 3\n"), line=1,
          match="coordinates are in ft")
    fails(read_tracker, put(tmp_path, "// Cartesian, X Y Z, mm\n// Units: m\nP1 T1 1 2 3\n"),
          line=2, match="two units")


@pytest.mark.parametrize("comment", ["// Cylindrical, R Theta Z, mm, deg",
                                     "// Spherical, Theta Phi R, mm",
                                     "// Collection Group Target R Theta Z"])
def test_non_cartesian_export_refused(tmp_path, comment):
    fails(read_tracker, put(tmp_path, f"// SA\n{comment}\nP1 T1 1 2 3\n"), line=2,
          match="export the points again with the Cartesian coordinate system")


# --- broken and ambiguous files fail cleanly with file:line ----------------------------------

@pytest.mark.parametrize(("text", "line", "column", "match"), [
    ("P1 T1 1 2 3\nP1 T2 1 2\nP2 T1 1 2 3\n", 2, 3, "found 2 number(s)"),
    ("A,P1,T1,1,2,3\nA,P1,T2,1.5,2\nA,P2,T1,1,2,3\n", 2, 4, "found 2 number(s)"),
    ("A P1 T1 1 2 3\nA P 2 T1 1 2 3\nA P3 T1 1 2 3\n", 2, 4,
     "does a name contain the separator"),
    ("A,P1,T1,1,2,3\nA,P,2,T1,1,2,3\nA,P3,T1,1,2,3\n", 2, 4,
     "does a name contain the separator"),
    ("A,P1,T1,1,2,3\nA P2 T1 1 2 3\n", 2, None, "mixed separators"),
    ("P1 T1 1 2 3\nP1,T2,1,2,3\n", 2, None, "mixed separators"),
    ("1.0 2.0 3.0\n4 5 6\n", 1, None, "the points have no names"),
    ("// x\n\nA,P1,T1,1,2,3\nA,P1,T2,1,2,x3\n", 4, 4, "expected 3 name field(s)"),
    ("// Group, Target, X, Y, Z\nA,P1,T1,1,2,3\n", 1, None, "the column list gives 2"),
    ("A,P1,,1,2,3\n", 1, 3, "empty Point"),
    ("P1_T1 1 2 3\nP1_T1 4 5 6\n", 2, 1, "duplicate (pose_id, target)"),
    ("Job P1 T1 1 2\n", 1, 4, "found 2 number(s)"),
])
def test_broken_files_fail_with_the_line(tmp_path, text, line, column, match):
    err = fails(read_tracker, put(tmp_path, text), line=line, column=column, match=match)
    assert str(err).startswith(f"{tmp_path / 't.csv'}:{line}")


def test_generic_format_needs_a_header(tmp_path):
    fails(read_tracker, put(tmp_path, "// SA\nP1 T1 1 2 3\n"), fmt="generic", line=2,
          match="no header row")


def test_columns_option_errors(tmp_path):
    fails(read_tracker, put(tmp_path, "P1 T1 1 2 3\n"), columns="X,Y,Z",
          match="expected 1 to 3 name columns")
    fails(read_tracker, put(tmp_path, "pose_id,target,x,y,z\nP1,T1,1,2,3\n"),
          columns="Group,Target,X,Y,Z", match="--columns applies to exports without a header")


def test_bad_uncertainty_field(tmp_path):
    fails(read_tracker, put(tmp_path, "// Group Target X Y Z Ux Uy Uz\nP1 T1 1 2 3 0.1 -1 0\n"),
          line=2, column=7, match="'-1' is not an uncertainty")
    fails(read_tracker, put(tmp_path, "// Group Target X Y Z Ux Uy Uz\nP1 T1 1 2 3 0.1 0.1 0\n"),
          line=2, column=8, match="'0' is not an uncertainty (a number > 0)")


def test_numeric_target_names_with_a_column_list(tmp_path):
    text = "// Group, Target, X, Y, Z\nP1 1 10 20 30\nP1 2 11 21 31\n"
    df = read_tracker(put(tmp_path, text))
    assert df["target"].tolist() == ["1", "2"] and df["x"].tolist() == [10.0, 11.0]


def test_numeric_target_names_settled_by_the_robot(tmp_path):
    text = "P1 1 10 20 30 0.01 0.01 0.01\nP1 2 11 21 31 0.01 0.01 0.01\n"
    df = read_tracker(put(tmp_path, text), known={"1", "2", "3", "BR1"})
    assert df["pose_id"].tolist() == ["P1", "P1"] and df["target"].tolist() == ["1", "2"]
    assert df["x"].tolist() == [10.0, 11.0]
    fails(read_tracker, put(tmp_path, text), line=1, column=1, match="'P1' has no pose part")


def test_header_row_separated_by_spaces(tmp_path):
    text = "Group Target X Y Z Ux Uy Uz Time\nP1 T1 1 2 3 0.1 0.2 0.3 10:31:07\n"
    assert detect_format(text) == "sa"
    df = read_tracker(put(tmp_path, text), units="m")
    assert df.attrs["lines"] == (2,)
    np.testing.assert_allclose(df.loc[0, ["x", "sx", "sz"]].to_numpy(float), [1000, 100, 300])


def test_column_list_with_bracketed_units(tmp_path):
    text = "// Group, Target, X (m), Y (m), Z (m), Ux (m), Uy (m), Uz (m)\nP1,T1,1,2,3,1,1,2\n"
    df = read_tracker(put(tmp_path, text))
    assert df.attrs["units"] == "m"
    np.testing.assert_allclose(df.loc[0, ["x", "sz"]].to_numpy(float), [1000, 2000])


def test_quoted_names_and_tab_separated_names_with_spaces(tmp_path):
    df = read_tracker(put(tmp_path, '"Job 1","P1","T1",1,2,3\n'))
    assert (df.loc[0, "pose_id"], df.loc[0, "target"]) == ("P1", "T1")
    df = read_tracker(put(tmp_path, "Job 1\tPose 7\tT1\t1\t2\t3\t2026/12/15 10:31:07\n"))
    assert (df.loc[0, "pose_id"], df.loc[0, "x"]) == ("Pose 7", 1.0)


def test_parse_columns():
    cols = parse_columns(" Columns: Collection, Group, Target, X, Y, Z, Tol, Ux, Uy, Uz, Time")
    assert (cols.names, cols.sigma_offsets) == (3, (4, 5, 6))
    assert parse_columns("Cartesian, X Y Z, mm") is None
    assert parse_columns("Group Target X Y Z").names == 2
    assert parse_columns("Point Name X Y Z Ux Uy Uz").sigma_offsets == (3, 4, 5)
    with pytest.raises(PrrucalError, match="name columns"):
        parse_columns("R Theta Z", strict=True)


TOKENS = st.sampled_from(["P1", "T1", "BR1", "base", "base-end", "1", "-2.5", "3e2", "1e999",
                          ",", " ", "\t", "\n", "//", "// Cartesian, X Y Z, m", "_", ".",
                          "// Group Target X Y Z Ux Uy Uz", "nan", "x", "2026/12/15",
                          "Cylindrical", "\r\n"])


@settings(max_examples=200, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(tokens=st.lists(TOKENS, max_size=50), fmt=st.sampled_from(["auto", "sa"]),
       pattern=st.sampled_from([None, r"(?P<pose>[^.]*)\.(?P<target>.*)"]))
def test_fuzz_headerless(tmp_path, tokens, fmt, pattern):
    reads_or_refuses(put(tmp_path, "".join(tokens), "fuzz.txt"), fmt, pattern)


# --- the command line ------------------------------------------------------------------------

@pytest.mark.parametrize("fmt", ["sa", "auto"])
@pytest.mark.parametrize("lay", [
    Layout(names="cgt", sep=", ", unit="m", trailing=("time",)),
    Layout(names="gt", sep=" ", numbers="sci", trailing=("tolerance", "comment")),
    Layout(names="t", sep=",", unit="in", axis_comment=False),
], ids=["cgt-m", "gt-sci", "t-in"])
def test_cli_import_of_sa_layouts(tmp_path, robot, lay, fmt):
    from helpers_cli import ok, run

    from prrucal.model.robot import sample_robot_path

    tracker, setpoints = simulated(robot)
    write_table(tracker, tmp_path / "gen.csv", float_format="%.6f")
    write_table(setpoints, tmp_path / "sp.csv")
    generic = read_tracker(tmp_path / "gen.csv")
    path = put(tmp_path, sa_export(generic, lay), "sa.txt")
    common = ["--setpoints", tmp_path / "sp.csv", "--robot", sample_robot_path()]
    ok(run("import", tmp_path / "gen.csv", *common, "-o", tmp_path / "a.csv"))
    units = [] if lay.axis_comment else ["--units", lay.unit]
    ok(run("import", path, *common, "--format", fmt, *units, "-o", tmp_path / "b.csv"))
    a, b = read_measurements(tmp_path / "a.csv"), read_measurements(tmp_path / "b.csv")
    assert ("time" in b.columns) == ("time" in lay.trailing)  # time stamps carried
    pd.testing.assert_frame_equal(a, b.drop(columns=["time"], errors="ignore"), rtol=1e-9)


def test_cli_reads_a_headerless_export_from_stdin(tmp_path, robot):
    from helpers_cli import ok, run

    from prrucal.model.robot import sample_robot_path

    tracker, setpoints = simulated(robot)
    write_table(setpoints, tmp_path / "sp.csv")
    text = sa_export(tracker, Layout(names="t", sep=" ", unit="m", trailing=("time",)))
    result = ok(run("import", "-", "--setpoints", tmp_path / "sp.csv", "--robot",
                    sample_robot_path(), input=text))
    assert result.stdout.startswith("pose_id,target,d1,d2,d3,x,y,z,time\nbase,BR1,,,,")
    assert "12 target points in 4 poses, 3 base references" in result.stderr
