"""The drift check follows the noise: base references measured again at the end, judged at
99.9 % against what their noise explains, with ``--max-drift`` an absolute upper bound; the
result travels in the measurement table as the ``drift`` note.

The base references here are drawn in this file: exact tracker positions plus independent
Gaussian noise of the isotropic 0.01 mm the sample robot's noise model assumes (it has a
tracker section without a noise model), not by the simulator.
"""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
from helpers_cli import SAMPLE, error_line, ok, run
from helpers_sim import setpoints as nominal_setpoints
from scipy.stats import chi2

from prrucal.errors import PrrucalError
from prrucal.measurement.drift import ALPHA, check_sets, chi2_3_beyond
from prrucal.measurement.noise import DEFAULT_NOISE
from prrucal.measurement.registration import drift_points
from prrucal.measurement.tables import measurement_columns, write_table
from prrucal.measurement.tracker import import_tracker
from prrucal.model.robot import Robot, load_robot
from prrucal.virtual.simulate import make_machine, simulate_tracker

NAMES = list(load_robot(SAMPLE).base_references)


@pytest.fixture(scope="module")
def robot() -> Robot:
    return load_robot(SAMPLE)


@pytest.fixture(scope="module")
def campaign(robot):
    """Target rows of one session (12 poses) and the exact base references' tracker
    positions."""
    rng = np.random.default_rng(5)
    machine = make_machine(robot, rng)
    d = nominal_setpoints(robot, 12, 5)
    ids = [f"P{k}" for k in range(12)]
    rows = simulate_tracker(robot, machine, d, ids, rng, DEFAULT_NOISE)
    exact = robot.base_reference_array @ machine.tracker[:3, :3].T + machine.tracker[:3, 3]
    sp = pd.DataFrame(d, columns=["d1", "d2", "d3"]).assign(pose_id=ids)
    return rows[rows.pose_id != "base"], exact, sp[["pose_id", "d1", "d2", "d3"]]


def write_session(tmp_path, campaign, rng, shift=(0.0, 0.0, 0.0)):
    poses, exact, sp = campaign
    names = list(poses.columns)
    sets = []
    for tag, moved in (("base", np.zeros(3)), ("base-end", np.asarray(shift))):
        xyz = exact + rng.normal(0.0, DEFAULT_NOISE, exact.shape) + moved
        sets.append(pd.DataFrame({"pose_id": tag, "target": NAMES,
                                  "x": xyz[:, 0], "y": xyz[:, 1], "z": xyz[:, 2]}))
    table = pd.concat([sets[0], poses, sets[1]], ignore_index=True)[names]
    write_table(table, tmp_path / "tracker.csv")
    write_table(sp, tmp_path / "sp.csv")
    return tmp_path / "tracker.csv", tmp_path / "sp.csv"


def test_forty_sessions_in_which_nothing_moved(robot, campaign, tmp_path):
    rng = np.random.default_rng(2024)
    refused = 0
    for _ in range(40):
        tr, sp = write_session(tmp_path, campaign, rng)
        try:
            import_tracker(tr, sp, robot)
        except PrrucalError as exc:
            assert "moved or drifted" in exc.message
            refused += 1
    assert refused <= 1


def test_every_reference_moved_by_0_2_mm_is_refused(robot, campaign, tmp_path):
    rng = np.random.default_rng(7)
    for shift in ((0.2, 0, 0), (0, 0.2, 0), (0, 0, 0.2), (0.2 / np.sqrt(3),) * 3):
        tr, sp = write_session(tmp_path, campaign, rng, shift)
        with pytest.raises(PrrucalError, match="their noise explains"):
            import_tracker(tr, sp, robot)


def _kabsch_images(A: np.ndarray, B: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Images (N,M,3) of points q under the proper rigid fits B ≈ R·A + t, by batched SVD."""
    a, b = A - A.mean(axis=0), B - B.mean(axis=1, keepdims=True)
    u, _, vt = np.linalg.svd(np.einsum("ki,nkj->nij", a, b))
    sign = np.sign(np.linalg.det(np.swapaxes(vt, 1, 2) @ np.swapaxes(u, 1, 2)))
    D = np.tile(np.eye(3), (len(B), 1, 1))
    D[:, 2, 2] = sign
    R = np.swapaxes(vt, 1, 2) @ D @ np.swapaxes(u, 1, 2)
    t = B.mean(axis=1) - A.mean(axis=0) @ np.swapaxes(R, 1, 2)
    return np.einsum("nij,mj->nmi", R, q) + t[:, None]


def test_limit_against_an_independent_monte_carlo(robot):
    """The limit is conservative: two sets with the noise the check assumes exceed it less
    often than ALPHA, and it is not far above the Monte Carlo quantile of the same test
    (each set fitted by SVD here, displacements at the same drift points)."""
    rng = np.random.default_rng(0)
    A, names = robot.base_reference_array, list(robot.base_references)
    q, _ = drift_points(robot)
    exact = {s: dict(zip(names, A)) for s in ("base", "base-end")}
    limit = check_sets(robot, exact, {}).noise_limit
    images = [_kabsch_images(A, A + rng.normal(0, DEFAULT_NOISE, (20000, *A.shape)), q)
              for _ in range(2)]
    largest = np.linalg.norm(images[0] - images[1], axis=2).max(axis=1)
    assert (largest > limit).mean() <= ALPHA
    assert np.quantile(largest, 0.999) < limit < 2.5 * np.quantile(largest, 0.999)


def test_own_sigmas_set_the_limit(robot):
    A = robot.base_reference_array
    sets = {"base": dict(zip(list(robot.base_references), A)),
            "base-end": dict(zip(list(robot.base_references), A + np.array([0.03, 0, 0])))}
    small = {s: {n: np.full(3, 0.002) for n in pts} for s, pts in sets.items()}
    tight, loose = check_sets(robot, sets, small), check_sets(robot, sets, {})
    assert not tight.passed and loose.passed
    assert "own sx,sy,sz" in tight.test and tight.limit == pytest.approx(loose.limit / 5)
    # the point-by-point bound of one coordinate, for comparison: 2σ² · χ²₃ quantile
    assert loose.limit > np.sqrt(2 * DEFAULT_NOISE**2 * chi2.ppf(1 - ALPHA, 3))


def test_max_drift_is_an_upper_bound_and_the_note_is_written(robot, campaign, tmp_path):
    rng = np.random.default_rng(3)
    tr, sp = write_session(tmp_path, campaign, rng, (0.03, 0, 0))
    out = tmp_path / "m.csv"
    line = error_line(run("import", tr, "--setpoints", sp, "--robot", SAMPLE,
                          "--max-drift", "0.01", "-o", out))
    assert "more than --max-drift 0.01 mm" in line and not out.exists()
    ok(run("import", tr, "--setpoints", sp, "--robot", SAMPLE, "-o", out))
    note = measurement_columns(out).notes["drift"]
    assert note["compared"] == 2 and note["passed"] is True and note["max_drift"] == 0.5
    assert 0.02 < note["displacement"] < note["limit"] < 0.2
    assert note["at"] and "99.9 %" in note["test"]
    json.dumps(note, allow_nan=False)
    for cmd in (["identify", "--robot", SAMPLE, out, "-o", tmp_path / "cal.yaml"],):
        ok(run(*cmd))
    ok(run("validate", "--robot", SAMPLE, "--calibration", tmp_path / "cal.yaml", out,
           "--in-sample"))
    ok(run("report", "--robot", SAMPLE, "--calibration", tmp_path / "cal.yaml", out,
           "-o", tmp_path / "r.html"))


@pytest.mark.parametrize("p", [0.5, 1e-3, 1e-6, 1e-12])
def test_chi_square_quantile_against_scipy(p):
    assert chi2_3_beyond(p) == pytest.approx(chi2.isf(p, 3), rel=1e-9)


def test_base_reference_sigma_of_robot_yaml_sets_the_limit(robot):
    import dataclasses

    A = robot.base_reference_array
    sets = {s: dict(zip(NAMES, A)) for s in ("base", "base-end")}
    precise = dataclasses.replace(robot, base_reference_sigma=0.002)
    tight, loose = check_sets(precise, sets, {}), check_sets(robot, sets, {})
    assert "base_reference_sigma" in tight.test
    assert tight.noise_limit == pytest.approx(loose.noise_limit / 5)
