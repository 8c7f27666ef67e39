"""import --tracker-noise: the drift check's limit follows the tracker noise it is given."""

from __future__ import annotations

import json
from pathlib import Path

from helpers_cli import SAMPLE, error_line, ok, run, run_main


def _session(tmp_path: Path, drift: float) -> tuple[Path, Path]:
    poses = tmp_path / "poses.csv"
    ok(run("plan", "--robot", str(SAMPLE), "--count", "12", "--seed", "2", "-o", str(poses)))
    sp = tmp_path / "setpoints.csv"
    ok(run("ik", "--robot", str(SAMPLE), str(poses), "-o", str(sp)))
    tracker = tmp_path / "tracker.csv"
    ok(run("simulate", "--robot", str(SAMPLE), str(sp), "--seed", "5", "--tracker-noise",
           "range=0.005,angle=6", "--base-again", "end", "--base-drift", str(drift),
           "-o", str(tracker)))
    return tracker, sp


def _drift_note(path: Path) -> dict:
    first = path.read_text().splitlines()[0]
    assert first.startswith("# drift: ")
    return json.loads(first.partition(": ")[2])


def test_the_limit_follows_the_given_tracker_noise(tmp_path: Path) -> None:
    tracker, sp = _session(tmp_path, 0.0)
    limits = {}
    for angle in ("6", "30"):
        out = tmp_path / f"m{angle}.csv"
        ok(run("import", str(tracker), "--setpoints", str(sp), "--robot", str(SAMPLE),
               "--tracker-noise", f"range=0.005,angle={angle}", "-o", str(out)))
        note = _drift_note(out)
        assert note["passed"] and "--tracker-noise" in note["test"]
        limits[angle] = note["limit"]
    # across the beam at ~2.3 m: 6 µrad → 14 µm, 30 µrad → 69 µm; the range noise stays 5 µm
    assert 2.5 < limits["30"] / limits["6"] < 5.5


def test_a_bad_tracker_noise_is_an_option_error(tmp_path: Path) -> None:
    tracker, sp = _session(tmp_path, 0.0)
    res = run_main("import", str(tracker), "--setpoints", str(sp), "--robot", str(SAMPLE),
                   "--tracker-noise", "range=-1,angle=6", "-o", str(tmp_path / "m.csv"))
    assert "--tracker-noise" in error_line(res, code=2)
    assert not (tmp_path / "m.csv").exists()


def test_note_lines_as_the_contract_spells_them_and_comments_skipped(tmp_path: Path) -> None:
    from prrucal.measurement.tables import measurement_columns

    path = tmp_path / "m.csv"
    path.write_text("# exported by hand: 2026-12-01\n"
                    '# drift: {"displacement": 0.01, "at": "BR1", "sets": ["base", "base-end"],'
                    ' "limit": 0.1}\n'
                    "pose_id,target,d1,d2,d3,x,y,z\nbase,BR1,,,,1,2,3\nP1,T1,1,2,3,4,5,6\n")
    table = measurement_columns(path)
    assert table.notes == {"drift": {"displacement": 0.01, "at": "BR1",
                                     "sets": ["base", "base-end"], "limit": 0.1}}
    assert list(table.lines) == [4, 5]
