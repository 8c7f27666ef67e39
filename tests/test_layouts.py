"""The world's files (issue 19): eight export layouts of one hidden machine's measurement.

The layouts copy public exports' spellings (SpatialAnalyzer 2024 with Collection/Group/
numbered point and time stamps, SA numbered-only, space-separated numbered, numbers only,
Leica CSV in cp1252, semicolon CRLF without header, the generic and the SA forms). The
measurement is the simulator's (a random machine, spherical tracker noise, targets hidden
by the nests' acceptance angle), base references coplanar on one plate. Every layout either
imports to the generic file's table or is refused; with ``--assign position`` every one
imports to it. No layout is ever misread with exit 0.
"""

from __future__ import annotations

import codecs
import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from prrucal.errors import PrrucalError
from prrucal.measurement.tables import write_table
from prrucal.measurement.tracker import import_tracker
from prrucal.model import kinematics as kin
from prrucal.model.robot import Robot, TrackerNoise, load_robot, sample_robot_path
from prrucal.virtual.simulate import make_machine, simulate_tracker

CORE = ["pose_id", "target", "d1", "d2", "d3", "x", "y", "z"]
NOISE = TrackerNoise(range=0.005, angle=6e-6)


@pytest.fixture(scope="module")
def robot() -> Robot:
    return load_robot(sample_robot_path())


def spread_setpoints(robot: Robot) -> np.ndarray:
    """Nominal-IK setpoints of 12 poses whose targets stay ≥ 5 mm from any other pose's
    (a plan's poses; by position, closer poses cannot be told apart and are refused)."""
    r = np.random.default_rng(190)
    z = r.uniform(365, 435, 12)
    a, b = np.radians(r.uniform(-12, 12, 12)), np.radians(r.uniform(-12, 12, 12))
    res = kin.inverse(kin.Model.nominal(robot), z, a, b)
    assert res.ok.all()
    return res.d


@pytest.fixture(scope="module")
def world(robot, tmp_path_factory) -> tuple[Path, pd.DataFrame, pd.DataFrame]:
    """(folder, tracker rows in measurement order rounded to µm, setpoints), files written."""
    rng = np.random.default_rng(19)
    d = spread_setpoints(robot)
    ids = [f"P{k:03d}" for k in range(1, len(d) + 1)]
    machine = make_machine(robot, rng)
    rows = simulate_tracker(robot, machine, d, ids, rng, tracker_noise=NOISE)
    rows[["x", "y", "z"]] = rows[["x", "y", "z"]].round(6)
    assert np.ptp(rows.loc[rows.pose_id == "base", "z"]) < 1e3  # one plate: coplanar refs
    folder = tmp_path_factory.mktemp("world")
    sp = pd.DataFrame({"pose_id": ids, "d1": d[:, 0], "d2": d[:, 1], "d3": d[:, 2]})
    write_table(sp, folder / "sp.csv", float_format="%.17g")
    write_table(rows, folder / "generic.csv", float_format="%.6f")
    return folder, rows, sp


def _xyz(r, fmt: str = "{:.6f}", sep: str = ",  ") -> str:
    return sep.join(fmt.format(v) for v in (r.x, r.y, r.z))


def sa_2024(rows: pd.DataFrame) -> str:
    """Collection = pose, Group = target, Point = SA's own number, then a time stamp."""
    out = []
    for k, r in enumerate(rows.itertuples(), start=1):
        coll = "Base" if r.pose_id == "base" else r.pose_id
        out.append(f"{coll},  {r.target},  {k},  {_xyz(r)},  02/12/25 16:{k // 60:02d}:"
                   f"{k % 60:02d}")
    return "\n".join(out) + "\n"


def numbered(rows: pd.DataFrame, sep: str) -> str:
    return "\n".join(f"{k}{sep}{_xyz(r, sep=sep)}" for k, r in
                     enumerate(rows.itertuples(), start=1)) + "\n"


def numbers_only(rows: pd.DataFrame) -> str:
    return "\n".join(_xyz(r, "{:.9e}", " ") for r in rows.itertuples()) + "\n"


def leica(rows: pd.DataFrame) -> bytes:
    head = ("X  [mm],Y  [mm],Z  [mm],U(95)  [mm],Target,Temperature  [°C],Pressure  [hPa],"
            "Humidity  [%],Time Stamp")
    body = [f"{_xyz(r, sep=',')},0.024,TMC 30-B #5320,{20 + k / 100:.2f},1013.2,41.5,"
            f"2025-02-12 16:{k // 60:02d}:{k % 60:02d}" for k, r in
            enumerate(rows.itertuples())]
    return ("\r\n".join([head, *body]) + "\r\n").encode("cp1252")


def semicolon(rows: pd.DataFrame) -> bytes:
    return "".join(f"P{k};{_xyz(r, '{:.6f}', ';')};;;;\r\n" for k, r in
                   enumerate(rows.itertuples(), start=1)).encode()


def sa_headed(rows: pd.DataFrame) -> str:
    out = ["// SpatialAnalyzer point export", "Collection,Group,Point,X,Y,Z"]
    out += [f"A,{'Base' if r.pose_id == 'base' else r.pose_id},{r.target},{_xyz(r, sep=',')}"
            for r in rows.itertuples()]
    return "\n".join(out) + "\n"


def sa_headerless(rows: pd.DataFrame) -> str:
    out = ["// SA 2024, working frame: World", "// Cartesian, X Y Z, mm"]
    out += [f"{'Base' if r.pose_id == 'base' else r.pose_id} {r.target} {_xyz(r, sep=' ')}"
            for r in rows.itertuples()]
    return "\n".join(out) + "\n"


LAYOUTS = {
    "sa-2024-collection-group-number": sa_2024,
    "sa-numbered": lambda rows: numbered(rows, ",  "),
    "spaces-numbered": lambda rows: numbered(rows, "  "),
    "numbers-only": numbers_only,
    "leica-cp1252": leica,
    "semicolon-crlf": semicolon,
    "sa-headed": sa_headed,
    "sa-headerless": sa_headerless,
}


def _write(folder: Path, name: str, content: str | bytes) -> Path:
    path = folder / f"{name}.txt"
    path.write_bytes(content if isinstance(content, bytes) else content.encode())
    return path


def _same_table(a: pd.DataFrame, b: pd.DataFrame) -> None:
    pd.testing.assert_frame_equal(a[CORE], b[CORE], rtol=0, atol=1e-9)


@pytest.mark.parametrize("name", LAYOUTS)
def test_every_layout_imports_to_the_generic_table(world, robot, name):
    """Refusing a layout would be allowed (never misreading it is what matters), but each of
    these has one reading that fits, so each must import, by its names, to the same table."""
    folder, rows, _ = world
    generic, _ = import_tracker(folder / "generic.csv", folder / "sp.csv", robot)
    path = _write(folder, name, LAYOUTS[name](rows))
    table, _ = import_tracker(path, folder / "sp.csv", robot)
    _same_table(table, generic)


@pytest.mark.parametrize("name", LAYOUTS)
def test_every_layout_imports_by_position(world, robot, name):
    folder, rows, _ = world
    generic, _ = import_tracker(folder / "generic.csv", folder / "sp.csv", robot)
    path = _write(folder, name, LAYOUTS[name](rows))
    table, report = import_tracker(path, folder / "sp.csv", robot, assign="position")
    _same_table(table, generic)
    assert "source_name" in table.columns
    assert any("by position" in n for n in report.notes)


def test_the_silent_misread_now_reads_collection_as_pose(world, robot):
    """SA 2024's Collection/Group/number layout was read with X = the point number."""
    folder, rows, _ = world
    generic, _ = import_tracker(folder / "generic.csv", folder / "sp.csv", robot)
    path = _write(folder, "sa2024", sa_2024(rows))
    table, report = import_tracker(path, folder / "sp.csv", robot)
    _same_table(table, generic)
    assert table["time"].iloc[0] == "2025-02-12T16:00:01"
    assert any("pose = Collection, target = Group" in n for n in report.notes)


def test_leica_carries_environment_and_uncertainty(world, robot):
    folder, rows, _ = world
    path = _write(folder, "leica", leica(rows))
    table, report = import_tracker(path, folder / "sp.csv", robot)
    assert {"temperature", "pressure", "humidity", "time", "reflector"} <= set(table.columns)
    np.testing.assert_allclose(table[["sx", "sy", "sz"]], 0.012)  # U(95) / 2
    assert any("cp1252" in n for n in report.notes)
    assert any("U(95)" in n for n in report.notes)


def test_numbers_only_needs_no_names(world, robot):
    folder, rows, _ = world
    generic, _ = import_tracker(folder / "generic.csv", folder / "sp.csv", robot)
    table, _ = import_tracker(_write(folder, "nums", numbers_only(rows)), folder / "sp.csv",
                              robot)
    _same_table(table, generic)
    assert (table["source_name"] == "").all()


# --- swaps, units, ambiguity ------------------------------------------------------------


def _swapped(rows: pd.DataFrame, pose: str, a: str, b: str) -> pd.DataFrame:
    out = rows.copy()
    ia = out.index[(out.pose_id == pose) & (out.target == a)][0]
    ib = out.index[(out.pose_id == pose) & (out.target == b)][0]
    out.loc[[ia, ib], "target"] = [b, a]
    return out


def _full_pose(rows: pd.DataFrame, robot: Robot) -> str:
    counts = rows[rows.pose_id != "base"].groupby("pose_id").size()
    return str(counts[counts == len(robot.targets)].index[0])


def test_a_target_far_off_is_refused_naming_pose_and_target(world, robot, tmp_path):
    """One target of a pose 30 mm off (beyond the 10 mm position tolerance of the geometry
    check; a smaller offset is flagged off-shape, tests/test_outliers.py): refused, naming
    the pose, the target and about 30 mm (the nominal model is within ~1 mm of the
    simulated machine)."""
    folder, rows, _ = world
    pose = _full_pose(rows, robot)
    bent = rows.copy()
    at = bent.index[(bent.pose_id == pose) & (bent.target == "T2")][0]
    bent.loc[at, "z"] += 30.0
    write_table(bent, tmp_path / "bent.csv", float_format="%.6f")
    with pytest.raises(PrrucalError) as info:
        import_tracker(tmp_path / "bent.csv", folder / "sp.csv", robot)
    found = re.search(rf"pose {pose}: target T2 is ([0-9.]+) mm from where the nominal model "
                      "puts it", info.value.message)
    assert found and 27 < float(found[1]) < 33, info.value.message


def test_a_swapped_pair_of_nests_is_refused_naming_pose_and_both(world, robot, tmp_path):
    folder, rows, _ = world
    pose = _full_pose(rows, robot)
    write_table(_swapped(rows, pose, "T1", "T3"), tmp_path / "swap.csv", float_format="%.6f")
    with pytest.raises(PrrucalError) as info:
        import_tracker(tmp_path / "swap.csv", folder / "sp.csv", robot)
    assert f"pose {pose}: targets T1 and T3 look exchanged" in info.value.message
    generic, _ = import_tracker(folder / "generic.csv", folder / "sp.csv", robot)
    fixed, _ = import_tracker(tmp_path / "swap.csv", folder / "sp.csv", robot,
                              assign="position")
    _same_table(fixed, generic)


def test_targets_in_another_unit_are_named(world, robot, tmp_path):
    folder, rows, _ = world
    bad = rows.copy()
    poses = bad.pose_id != "base"
    bad.loc[poses, ["x", "y", "z"]] = bad.loc[poses, ["x", "y", "z"]] / 25.4
    write_table(bad, tmp_path / "inch.csv", float_format="%.9f")
    with pytest.raises(PrrucalError, match=r"targets of the same pose.*in in"):
        import_tracker(tmp_path / "inch.csv", folder / "sp.csv", robot)


def test_a_point_that_fits_nothing_is_refused_with_its_line(world, robot, tmp_path):
    folder, rows, _ = world
    bad = rows.copy()
    bad.loc[[5, 9], "x"] += 50.0
    path = _write(tmp_path, "stray", numbers_only(bad))
    with pytest.raises(PrrucalError) as info:
        import_tracker(path, folder / "sp.csv", robot)
    assert info.value.line == 6
    assert "matches no base reference or target" in info.value.message
    assert "(also line 10: matches no base reference" in info.value.message  # up to ten


def test_twin_poses_follow_measurement_order(world, robot, tmp_path):
    """Two setpoints rows at one pose: the shots go to the first, the twin is unmeasured."""
    _, rows, sp = world
    twin = pd.concat([sp.iloc[:1], sp.iloc[:1].assign(pose_id="P999"), sp.iloc[1:]])
    write_table(twin, tmp_path / "sp.csv", float_format="%.17g")
    path = _write(tmp_path, "nums", numbers_only(rows))
    table, report = import_tracker(path, tmp_path / "sp.csv", robot)
    assert "P999" not in set(table.pose_id)
    assert report.poses_without_measurements == ["P999"]


def test_poses_too_close_to_tell_apart_are_refused_by_position(world, robot, tmp_path):
    """A pose skipped, the next one with a twin further on: its first shot fits both."""
    _, rows, sp = world
    skipped, nxt = sp.pose_id.iloc[1], sp.pose_id.iloc[2]
    twin = pd.concat([sp.iloc[:3], sp.iloc[2:3].assign(pose_id="P999"), sp.iloc[3:]])
    write_table(twin, tmp_path / "sp.csv", float_format="%.17g")
    shot = rows[rows.pose_id != skipped].reset_index(drop=True)
    path = _write(tmp_path, "nums", numbers_only(shot))
    with pytest.raises(PrrucalError) as info:
        import_tracker(path, tmp_path / "sp.csv", robot)
    first = int(np.flatnonzero(shot.pose_id == nxt)[0]) + 1
    assert info.value.line == first
    assert f"{nxt} T" in info.value.message and "P999 T" in info.value.message


# --- duplicates ---------------------------------------------------------------------------


def test_duplicates_mean_last_refuse(world, robot, tmp_path):
    folder, rows, _ = world
    extra = rows.iloc[[4]].copy()
    extra[["x", "y", "z"]] += 0.002
    both = pd.concat([rows, extra], ignore_index=True)
    write_table(both, tmp_path / "dup.csv", float_format="%.6f")
    with pytest.raises(PrrucalError, match="duplicate"):
        import_tracker(tmp_path / "dup.csv", folder / "sp.csv", robot)
    last, _ = import_tracker(tmp_path / "dup.csv", folder / "sp.csv", robot,
                             duplicates="last")
    mean, rep = import_tracker(tmp_path / "dup.csv", folder / "sp.csv", robot,
                               duplicates="mean")
    key = (rows.pose_id.iloc[4], rows.target.iloc[4])
    pick = lambda t: t[(t.pose_id == key[0]) & (t.target == key[1])]  # noqa: E731
    np.testing.assert_allclose(pick(last)[["x", "y", "z"]].to_numpy()[0],
                               extra[["x", "y", "z"]].to_numpy()[0])
    np.testing.assert_allclose(pick(mean)[["x", "y", "z"]].to_numpy()[0],
                               rows.iloc[4][["x", "y", "z"]].to_numpy(float) + 0.001)
    # the mean of two shots: the noise model's 1-sigma / √2 (robot.yaml tracker.noise)
    assert np.isfinite(pick(mean)[["sx", "sy", "sz"]].to_numpy()).all()
    assert any("repeated shots combined" in n for n in rep.notes)


# --- encodings --------------------------------------------------------------------------


@pytest.mark.parametrize("encoding,bom", [("utf-8", b""), ("utf-8", codecs.BOM_UTF8),
                                          ("utf-16-le", codecs.BOM_UTF16_LE),
                                          ("utf-16-be", codecs.BOM_UTF16_BE),
                                          ("cp1252", b"")])
def test_encodings_round_trip(world, robot, tmp_path, encoding, bom):
    folder, _, _ = world
    generic, _ = import_tracker(folder / "generic.csv", folder / "sp.csv", robot)
    text = (folder / "generic.csv").read_text().replace("\n", ",°\n")
    text = text.replace("pose_id,target,x,y,z,°", "pose_id,target,x,y,z,note")
    path = tmp_path / "enc.csv"
    path.write_bytes(bom + text.encode(encoding))
    table, report = import_tracker(path, folder / "sp.csv", robot)
    _same_table(table, generic)
    assert (table["note"] == "°").all()
    assert any(encoding in n for n in report.notes) == (encoding == "cp1252")


def test_an_undecodable_byte_is_refused_with_line_and_column(world, robot, tmp_path):
    folder, _, _ = world
    raw = (folder / "generic.csv").read_bytes().split(b"\n")
    raw[3] = raw[3][:5] + b"\x81" + raw[3][5:]
    (tmp_path / "bad.csv").write_bytes(b"\n".join(raw))
    with pytest.raises(PrrucalError) as info:
        import_tracker(tmp_path / "bad.csv", folder / "sp.csv", robot)
    assert (info.value.line, info.value.column) == (4, 6)
    assert "0x81" in info.value.message


# --- by position: the same table whatever the names and the order within a pose -----------


@settings(max_examples=15, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(seed=st.integers(0, 2**32 - 1), names=st.sampled_from(["strip", "renumber", "keep"]),
       drop=st.floats(0.0, 0.3))
def test_shuffled_renumbered_stripped_give_the_same_table(world, robot, tmp_path, seed,
                                                         names, drop):
    folder, rows, _ = world
    rng = np.random.default_rng(seed)
    base, poses = rows[rows.pose_id == "base"], rows[rows.pose_id != "base"]
    poses = poses[rng.uniform(size=len(poses)) >= drop]  # targets the tracker missed
    parts = [base.sample(frac=1.0, random_state=rng.integers(2**31))]
    parts += [g.sample(frac=1.0, random_state=rng.integers(2**31))
              for _, g in poses.groupby("pose_id", sort=False)]
    shot = pd.concat(parts, ignore_index=True)
    write_table(shot, tmp_path / "named.csv", float_format="%.6f")
    expected, _ = import_tracker(tmp_path / "named.csv", folder / "sp.csv", robot)
    if names == "strip":
        text = numbers_only(shot)
    elif names == "renumber":
        labels = rng.permutation(len(shot)) + 1000
        text = "\n".join(f"{n},{_xyz(r, sep=',')}" for n, r in
                         zip(labels, shot.itertuples(), strict=True)) + "\n"
    else:
        text = sa_headless_names(shot)
    table, _ = import_tracker(_write(tmp_path, "pos", text), folder / "sp.csv", robot,
                              assign="position")
    _same_table(table, expected)


def sa_headless_names(rows: pd.DataFrame) -> str:
    return "\n".join(f"{r.pose_id}_{r.target} {_xyz(r, sep=' ')}"
                     for r in rows.itertuples()) + "\n"


def test_format_sa_forces_the_headerless_reading(world, robot, tmp_path):
    """A semicolon file whose first line has no number reads as data with --format sa."""
    folder, rows, _ = world
    text = "".join(f"{'base' if r.pose_id == 'base' else r.pose_id};{r.target};"
                   f"{_xyz(r, '{:.6f}', ';')}\r\n" for r in rows.itertuples())
    path = _write(tmp_path, "semi", text)
    generic, _ = import_tracker(folder / "generic.csv", folder / "sp.csv", robot)
    table, _ = import_tracker(path, folder / "sp.csv", robot, fmt="sa")
    _same_table(table, generic)


def test_calibration_records_the_environment(world, robot, tmp_path):
    from helpers_cli import ok, run

    from prrucal.io import load_yaml

    folder, rows, _ = world
    path = _write(tmp_path, "leica", leica(rows))
    common = ["--robot", sample_robot_path()]
    ok(run("import", path, "--setpoints", folder / "sp.csv", *common, "-o",
           tmp_path / "m.csv"))
    ok(run("identify", tmp_path / "m.csv", *common, "-o", tmp_path / "cal.yaml",
           "--model", "u-ignored", "--allow-unconverged"))  # 12 poses: the YAML is the point
    env = load_yaml(tmp_path / "cal.yaml")[0]["measurements"]["environment"]
    temps = 20 + np.arange(len(rows)) / 100
    assert env["temperature"]["min"] == pytest.approx(temps.min())
    assert env["temperature"]["max"] == pytest.approx(temps.max())
    assert env["pressure"] == {"mean": pytest.approx(1013.2), "min": 1013.2, "max": 1013.2}


def test_cli_import_says_how_it_read_the_file(world, tmp_path):
    from helpers_cli import ok, run

    folder, rows, _ = world
    path = _write(tmp_path, "nums", numbers_only(rows))
    out = ok(run("import", path, "--setpoints", folder / "sp.csv", "--robot",
                 sample_robot_path(), "-o", tmp_path / "m.csv"))
    assert "assigned to poses and targets by position" in out.stderr
    assert "beam origin for the noise model: robot.yaml tracker.position" in out.stderr
    bad = run("import", path, "--setpoints", folder / "sp.csv", "--robot",
              sample_robot_path(), "--duplicates", "often")
    assert bad.exit_code == 1 and "--duplicates must be" in bad.stderr
