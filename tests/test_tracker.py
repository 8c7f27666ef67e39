"""Tracker logs, units, the base registration and building the measurement table."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from prrucal.errors import PrrucalError
from prrucal.measurement.registration import rigid_fit
from prrucal.measurement.tables import read_measurements, read_setpoints, write_table
from prrucal.measurement.tracker import (
    ImportReport,
    build_measurements,
    check_units,
    detect_format,
    import_tracker,
    read_tracker,
)
from prrucal.model import kinematics as kin
from prrucal.model.robot import Robot, load_robot, sample_robot_path

RNG_SEED = 7


@pytest.fixture(scope="module")
def robot() -> Robot:
    return load_robot(sample_robot_path())


def put(tmp_path: Path, text: str | bytes, name: str = "t.csv") -> Path:
    path = tmp_path / name
    path.write_bytes(text if isinstance(text, bytes) else text.encode())
    return path


def fails(fn, *args, line=None, column=None, match: str = "", **kw) -> PrrucalError:
    with pytest.raises(PrrucalError) as info:
        fn(*args, **kw)
    err = info.value
    assert (err.line, err.column) == (line, column), str(err)
    assert match in err.message, str(err)
    return err


def simulated(robot: Robot, n_poses: int = 4, seed: int = RNG_SEED
              ) -> tuple[pd.DataFrame, pd.DataFrame]:
    """A tracker table (mm, arbitrary tracker frame) and matching setpoints."""
    rng = np.random.default_rng(seed)
    R_ta = Rotation.from_euler("xyz", rng.uniform(-1, 1, 3)).as_matrix()
    t_ta = rng.uniform(-2000, 2000, 3)
    rows = [("base", n, *(R_ta @ p + t_ta)) for n, p in robot.base_references.items()]
    ids = [f"P{k:03d}" for k in range(1, n_poses + 1)]
    zab = np.column_stack([rng.uniform(370, 430, n_poses), rng.uniform(-0.15, 0.15, n_poses),
                           rng.uniform(-0.15, 0.15, n_poses)])
    ik = kin.inverse(kin.Model.nominal(robot), *zab.T)  # setpoints that give these poses
    T = kin.pose_matrix(ik.coords)
    for pid, Tk in zip(ids, T, strict=True):
        for name, b in robot.targets.items():
            rows.append((pid, name, *(R_ta @ (Tk[:3, :3] @ b + Tk[:3, 3]) + t_ta)))
    tracker = pd.DataFrame(rows, columns=["pose_id", "target", "x", "y", "z"])
    d = ik.d
    setpoints = pd.DataFrame({"pose_id": ids, "d1": d[:, 0], "d2": d[:, 1], "d3": d[:, 2]})
    return tracker, setpoints


def to_sa(tracker: pd.DataFrame, scale: float = 1e-3) -> str:
    """SpatialAnalyzer export of a tracker table: // header, spaced commas, a time column."""
    out = ["// SpatialAnalyzer point export", "// Units: meters", "",
           "Collection , Group , Point , X , Y , Z , Time"]
    for k, r in enumerate(tracker.itertuples()):
        group = "Base" if r.pose_id == "base" else r.pose_id
        x, y, z = (v * scale for v in (r.x, r.y, r.z))
        out.append(f"A , {group} , {r.target} , {x:.15e} , {y:.15e} , {z:.15f} , 12:00:{k:02d}")
    return "\r\n".join(out) + "\r\n"


# --- reading ------------------------------------------------------------------------------

GENERIC = "pose_id,target,x,y,z\nBASE,BR1,1,2,3\nP1,T1,0.5,0,-1\n"


def test_generic_and_units(tmp_path):
    path = put(tmp_path, GENERIC)
    df = read_tracker(path)
    assert df["pose_id"].tolist() == ["base", "P1"]
    assert df.loc[1, "x"] == 0.5
    np.testing.assert_allclose(read_tracker(path, units="m")[["x", "y", "z"]],
                               df[["x", "y", "z"]] * 1000)
    np.testing.assert_allclose(read_tracker(path, units="in")[["x", "y", "z"]],
                               df[["x", "y", "z"]] * 25.4)


def test_unknown_unit(tmp_path):
    fails(read_tracker, put(tmp_path, GENERIC), units="ft", match="unknown length unit 'ft'")


def test_unknown_format(tmp_path):
    fails(read_tracker, put(tmp_path, GENERIC), fmt="leica", match="unknown tracker format")


def test_generic_bad_number(tmp_path):
    fails(read_tracker, put(tmp_path, GENERIC + "P1,T2,1,,3\n"), line=4, column=4,
          match="empty value in numeric column 'y'")


def test_duplicate_point(tmp_path):
    err = fails(read_tracker, put(tmp_path, GENERIC + "P2,T1,0,0,0\nP1,T1,1,1,1\n"), line=5,
                column=1, match="duplicate (pose_id, target) ('P1', 'T1')")
    assert "line 3" in err.message


@pytest.mark.parametrize("fmt", ["sa", "auto"])
def test_sa_matches_generic(tmp_path, robot, fmt):
    tracker, setpoints = simulated(robot)
    write_table(tracker, tmp_path / "gen.csv", float_format="%.17g")
    generic = read_tracker(tmp_path / "gen.csv")
    sa = read_tracker(put(tmp_path, to_sa(tracker), "sa.txt"), fmt=fmt, units="m")
    assert list(sa.columns) == ["pose_id", "target", "x", "y", "z", "time"]
    assert sa["time"].tolist() == [f"12:00:{k:02d}" for k in range(len(tracker))]
    assert sa["pose_id"].tolist() == generic["pose_id"].tolist()
    assert sa["target"].tolist() == generic["target"].tolist()
    np.testing.assert_allclose(sa[["x", "y", "z"]], generic[["x", "y", "z"]], rtol=1e-9)
    write_table(setpoints, tmp_path / "sp.csv")
    a, _ = import_tracker(tmp_path / "gen.csv", tmp_path / "sp.csv", robot)
    b, _ = import_tracker(tmp_path / "sa.txt", tmp_path / "sp.csv", robot, fmt=fmt, units="m")
    pd.testing.assert_frame_equal(a, b.drop(columns="time"), rtol=1e-9)


def test_detect_format():
    assert detect_format("// x\nCollection,Group,Point,X,Y,Z\n") == "sa"
    assert detect_format("\n collection ;group;point;x;y;z\n") == "sa"
    assert detect_format(GENERIC) == "generic"
    assert detect_format("") == "generic"


SA = ("// export\nCollection,Group,Point,X,Y,Z\nA,base,BR1,1,2,3\nA,Poses,P001_T1,1,2,3\n"
      "A,Poses,P002-T1,1,2,3\n")


def test_sa_pattern(tmp_path):
    path = put(tmp_path, SA.replace("P002-T1", "P002_T2"))
    df = read_tracker(path, pattern=r"Poses\.(?P<pose>P\d+)_(?P<target>T\d)")
    assert df["pose_id"].tolist() == ["base", "P001", "P002"]
    assert df["target"].tolist() == ["BR1", "T1", "T2"]
    assert list(df.attrs["lines"]) == [3, 4, 5]


def test_sa_pattern_no_match(tmp_path):
    fails(read_tracker, put(tmp_path, SA), line=5, column=2, match="'Poses.P002-T1' does not "
          "match", pattern=r"Poses\.(?P<pose>P\d+)_(?P<target>T\d)")


@pytest.mark.parametrize("pattern", ["(", r"(?P<pose>\w+)\.\w+"])
def test_bad_pattern(tmp_path, pattern):
    fails(read_tracker, put(tmp_path, SA), pattern=pattern, match="pattern")


def test_pattern_on_generic_file(tmp_path):
    fails(read_tracker, put(tmp_path, GENERIC), pattern=r"(?P<pose>.*)\.(?P<target>.*)",
          match="SpatialAnalyzer")


def test_sa_without_collection_column(tmp_path):
    df = read_tracker(put(tmp_path, "// x\nGroup;Point;X;Y;Z;RMS\nBASE;BR1;1;2;3;0.01\n"
                                    "P7;T1;1.5E+02;2;3;\n"), units="m")
    assert df["pose_id"].tolist() == ["base", "P7"] and df.loc[1, "x"] == 150000.0


def test_sa_missing_column(tmp_path):
    fails(read_tracker, put(tmp_path, "//x\nCollection,Group,Pont,X,Y,Z\nA,P1,T1,1,2,3\n"),
          line=2, column=3, match="missing column 'Point' (found 'Pont' — misspelled?)")


def test_sa_bad_number_line(tmp_path):
    fails(read_tracker, put(tmp_path, SA + "A,P3,T1,1,2,3.0.1\n"), line=6, column=6,
          match="'3.0.1'")


# --- rigid fit ----------------------------------------------------------------------------

def test_rigid_fit_recovers_transform():
    rng = np.random.default_rng(1)
    R = Rotation.random(random_state=3).as_matrix()
    t = rng.uniform(-1000, 1000, 3)
    src = rng.uniform(-500, 500, (6, 3))
    R_fit, t_fit, res = rigid_fit(src, src @ R.T + t)
    np.testing.assert_allclose(R_fit, R, atol=1e-12)
    np.testing.assert_allclose(t_fit, t, atol=1e-9)
    assert res.shape == (6,) and res.max() < 1e-9


def test_rigid_fit_is_proper_for_mirrored_points():
    src = np.random.default_rng(2).normal(size=(5, 3))
    R, _, _ = rigid_fit(src, src * [1, 1, -1])
    assert np.linalg.det(R) == pytest.approx(1.0)


def test_rigid_fit_three_planar_points():
    src = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0]])
    R = Rotation.from_euler("z", 30, degrees=True).as_matrix()
    R_fit, _, res = rigid_fit(src, src @ R.T)
    np.testing.assert_allclose(R_fit, R, atol=1e-12)
    assert res.max() < 1e-12


@pytest.mark.parametrize("src", [np.zeros((2, 3)), np.outer(np.arange(4.0), [1, 2, 3])])
def test_rigid_fit_degenerate(src):
    with pytest.raises(PrrucalError, match=r"at least 3|collinear"):
        rigid_fit(src, src)


# --- units and base references ------------------------------------------------------------

def base_points(robot: Robot, factor: float = 1.0) -> dict[str, np.ndarray]:
    R = Rotation.from_euler("xyz", [0.3, -0.2, 1.0]).as_matrix()
    return {n: factor * (R @ p + [100.0, 200.0, 300.0]) for n, p in robot.base_references.items()}


@pytest.mark.parametrize(("true", "assumed"), [("m", "mm"), ("in", "mm"), ("mm", "m"),
                                               ("mm", "in"), ("m", "in"), ("in", "m")])
def test_check_units_names_the_unit(robot, true, assumed):
    mm = {"mm": 1.0, "m": 1000.0, "in": 25.4}
    points = base_points(robot, mm[assumed] / mm[true])
    fails(check_units, points, robot, "t.csv", units=assumed,
          match=f"looks like it is in {true}, not {assumed} (use --units {true})")


def test_check_units_passes(robot):
    check_units(base_points(robot), robot, "t.csv")


def test_check_units_wrong_robot(robot):
    fails(check_units, base_points(robot, 1.1), robot, "t.csv", match="wrong robot file")


def test_wrong_unit_detected_on_import(tmp_path, robot):
    tracker, setpoints = simulated(robot)
    write_table(tracker, tmp_path / "tr.csv")
    write_table(setpoints, tmp_path / "sp.csv")
    fails(import_tracker, tmp_path / "tr.csv", tmp_path / "sp.csv", robot, units="m", line=2,
          match="in mm, not m (use --units mm)")


def test_wrong_unit_detected_without_base_references(tmp_path, robot):
    tracker, setpoints = simulated(robot)
    tracker = tracker[tracker.pose_id != "base"].copy()
    tracker[["x", "y", "z"]] /= 25.4
    write_table(tracker, tmp_path / "tr.csv")
    write_table(setpoints, tmp_path / "sp.csv")
    fails(import_tracker, tmp_path / "tr.csv", tmp_path / "sp.csv", robot, line=2,
          match="targets of the same pose are 25.4 times closer together")


# --- building the measurement table -------------------------------------------------------

def files(tmp_path: Path, robot: Robot, edit=None) -> tuple[Path, Path]:
    tracker, setpoints = simulated(robot)
    if edit is not None:
        tracker, setpoints = edit(tracker, setpoints)
    write_table(tracker, tmp_path / "tr.csv")
    write_table(setpoints, tmp_path / "sp.csv")
    return tmp_path / "tr.csv", tmp_path / "sp.csv"


def test_build_measurements(tmp_path, robot):
    def edit(tr, sp):
        tr = tr.drop(index=[4]).assign(extra="e")  # P001 loses T2
        sp = pd.concat([sp, pd.DataFrame({"pose_id": ["P999"], "d1": [1.0], "d2": [2.0],
                                          "d3": [3.0]})], ignore_index=True)
        return tr, sp
    tr, sp = files(tmp_path, robot, edit)
    table, report = import_tracker(tr, sp, robot)
    assert list(table.columns) == ["pose_id", "target", "d1", "d2", "d3", "x", "y", "z",
                                   "extra"]
    assert table["pose_id"].tolist()[:3] == ["base"] * 3
    assert np.isnan(table.loc[:2, ["d1", "d2", "d3"]].to_numpy(dtype=float)).all()
    setpoints = read_setpoints(sp).set_index("pose_id")
    p2 = table[table.pose_id == "P002"]
    np.testing.assert_allclose(p2[["d1", "d2", "d3"]].to_numpy(dtype=float),
                               np.tile(setpoints.loc["P002", ["d1", "d2", "d3"]], (3, 1)))
    assert isinstance(report, ImportReport)
    assert (report.n_poses, report.n_points, report.n_base_references) == (4, 11, 3)
    assert report.poses_without_measurements == ["P999"]
    assert report.poses_missing_targets == {"P001": ["T2"]}
    assert set(report.registration_residuals) == {"BR1", "BR2", "BR3"}
    assert report.registration_rms < 1e-6 and report.rotation is not None
    assert report.summary()
    write_table(table, tmp_path / "m.csv")
    back = read_measurements(tmp_path / "m.csv")
    pd.testing.assert_frame_equal(back[table.columns[:8]], table[table.columns[:8]],
                                  check_dtype=False, rtol=1e-9)


def test_few_base_references_note(tmp_path, robot):
    tr, sp = files(tmp_path, robot, lambda t, s: (t.drop(index=[0]), s))
    _, report = import_tracker(tr, sp, robot)
    assert report.registration_residuals == {} and report.rotation is None
    assert "identified with the parameters" in report.note


@pytest.mark.parametrize(("row", "name", "what"), [(5, "T7", "target"),
                                                  (1, "A9", "base reference")])
def test_unknown_target_or_base_reference(tmp_path, robot, row, name, what):
    def edit(tr, sp):
        tr = tr.copy()
        tr.loc[row, "target"] = name
        return tr, sp
    fails(import_tracker, *files(tmp_path, robot, edit), robot, line=row + 2, column=2,
          match=f"unknown {what} '{name}'")


def test_tracker_pose_without_setpoints(tmp_path, robot):
    tr, sp = files(tmp_path, robot, lambda t, s: (t, s.iloc[:2]))
    err = fails(import_tracker, tr, sp, robot, line=1 + 3 + 2 * 3 + 1, column=1,
                match="2 pose(s) have no setpoints")
    assert "P003, P004" in err.message and str(sp) in err.message


def test_duplicate_point_in_build(tmp_path, robot):
    tracker, setpoints = simulated(robot)
    tracker = pd.concat([tracker, tracker.iloc[[4]]], ignore_index=True)
    tracker.attrs = {"lines": list(range(2, len(tracker) + 2)), "columns": {"pose_id": 1}}
    err = fails(build_measurements, tracker, setpoints, robot, "tr.csv", "sp.csv",
                line=len(tracker) + 1, column=1, match="duplicate (pose_id, target)")
    assert "line 6" in err.message


def test_only_base_references(tmp_path, robot):
    tr, sp = files(tmp_path, robot, lambda t, s: (t.iloc[:3], s))
    fails(import_tracker, tr, sp, robot, match="no measured poses")


# --- fuzzing ------------------------------------------------------------------------------

ALPHABET = st.sampled_from(list(",;\t\n\r \"/") + list("CollectionGrupPXYZ") +
                           list("0123456789.-+eE") + ["//", "base", "T1", "BR1", "nan",
                                                      "Collection,Group,Point,X,Y,Z\n",
                                                      "pose_id,target,x,y,z\n"])
TEXTS = st.one_of(st.text(max_size=200), st.lists(ALPHABET, max_size=60).map("".join))


@settings(max_examples=150, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(text=TEXTS, fmt=st.sampled_from(["auto", "sa", "generic"]),
       pattern=st.sampled_from([None, r"(?P<pose>[^.]*)\.(?P<target>.*)", r"(?P<pose>P\d)"]))
def test_fuzz_read_tracker(tmp_path, text, fmt, pattern):
    reads_or_refuses(put(tmp_path, text.encode("utf-8", "surrogatepass"), "fuzz.txt"), fmt,
                     pattern)


def reads_or_refuses(path: Path, fmt: str, pattern: str | None) -> None:
    """Any file: a table of finite coordinates, or a PrrucalError with a message."""
    try:
        df = read_tracker(path, fmt=fmt, pattern=pattern)
    except PrrucalError as err:
        assert str(err)
    else:
        assert list(df.columns[:5]) == ["pose_id", "target", "x", "y", "z"]
        assert np.isfinite(df[["x", "y", "z"]].to_numpy(float)).all()
