"""Measurement planning (prrucal.plan.plan): feasibility, D-optimality, refusal, determinism,
spread.

Tracker visibility, --accuracy, the I-optimal criterion and --repeat: test_plan_tracker.py.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pandas as pd
import pytest

from prrucal.errors import PrrucalError
from prrucal.fit import identifiability as idf
from prrucal.model import kinematics as kin
from prrucal.model.robot import Robot, load_robot, sample_robot_path
from prrucal.plan.observability import condition, observability
from prrucal.plan.plan import PlanReport, plan_poses


@pytest.fixture(scope="module")
def robot() -> Robot:
    return load_robot(sample_robot_path())


@pytest.fixture(scope="module")
def tight(robot: Robot) -> Robot:
    """The sample robot with a short stroke and U-joint limits: part of the box is infeasible."""
    return dataclasses.replace(robot, actuator_limits=(50.0, 190.0),
                               u_joint_limit=np.radians(16.0), sha256="test-plan-tight")


@pytest.fixture(scope="module")
def planned(robot: Robot) -> tuple[pd.DataFrame, PlanReport]:
    return plan_poses(robot, 30, validation=12, kind="complete", seed=3, criterion="d")


def _zab(df: pd.DataFrame) -> np.ndarray:
    return np.column_stack([df["z"], np.radians(df["alpha"]), np.radians(df["beta"])])


def test_table_layout(planned) -> None:
    df, report = planned
    assert list(df.columns) == ["pose_id", "z", "alpha", "beta", "set", "targets"]
    cal, val = df[df["set"] == "calibration"], df[df["set"] == "validation"]
    assert len(cal) == 30 and len(val) == 12
    assert cal["pose_id"].iloc[0] == "C001" and val["pose_id"].iloc[-1] == "V012"
    assert df["pose_id"].is_unique
    assert report.count == 30 and report.validation == 12 and report.rank == report.parameters


def test_poses_feasible_and_in_limits(planned, robot: Robot) -> None:
    df, _ = planned
    assert kin.inverse(kin.Model.nominal(robot), *_zab(df).T).ok.all()
    tilt = np.degrees(robot.tilt) + 1e-9
    assert df["z"].between(*robot.z_limits).all()
    assert (df["alpha"].abs() <= tilt).all() and (df["beta"].abs() <= tilt).all()


def test_feasible_with_stroke_and_u_joint_limits(tight: Robot) -> None:
    model = kin.Model.nominal(tight)
    box = idf.reference_poses(dataclasses.replace(tight, actuator_limits=(0.0, 1e3),
                                                  u_joint_limit=None), 400)
    assert not kin.inverse(model, *box.T).ok.all()  # the limits do cut the box
    df, report = plan_poses(tight, 20, validation=8, seed=1, pool=600)
    res = kin.inverse(model, *_zab(df).T)
    assert res.ok.all()
    assert np.all(res.condition < tight.max_condition)
    assert report.rank == report.parameters


def test_index_beats_random_sets(planned, robot: Robot) -> None:
    df, report = planned
    assert report.index > report.random_index_mean
    assert report.index > report.random_index_max
    cal = df[df["set"] == "calibration"]
    assert observability(robot, _zab(cal)) == pytest.approx(report.index, rel=1e-9)
    assert report.condition == pytest.approx(condition(robot, _zab(cal)), rel=1e-6)
    assert report.condition < report.random_condition_median


def test_observability_zero_when_rank_deficient(robot: Robot) -> None:
    zab = np.array([[400.0, 0.0, 0.0], [410.0, 0.1, 0.0]])
    assert observability(robot, zab) == 0.0
    with pytest.raises(PrrucalError, match="not reachable"):
        observability(robot, np.array([[400.0, 1.2, 1.2]]))


@pytest.mark.parametrize("kind", ["complete", "u-ignored"])
def test_too_few_poses_refused_with_needed_count(robot: Robot, kind: str) -> None:
    _, report = plan_poses(robot, 12, kind=kind, seed=0, pool=500)
    need = report.full_rank_count
    per_pose = 6  # a rigid platform: at most 6 independent rows per pose
    assert -(-report.parameters // per_pose) <= need <= 12
    with pytest.raises(PrrucalError, match=rf"at least {need} calibration poses"):
        plan_poses(robot, need - 1, kind=kind, seed=0, pool=500)
    _, small = plan_poses(robot, need, kind=kind, seed=0, pool=500)
    assert small.rank == small.parameters


def test_full_rank_count_by_model(robot: Robot) -> None:
    _, complete = plan_poses(robot, 12, kind="complete", pool=500)
    _, ignored = plan_poses(robot, 12, kind="u-ignored", pool=500)
    assert ignored.parameters < complete.parameters
    assert ignored.full_rank_count <= complete.full_rank_count


def test_deterministic_for_seed(robot: Robot) -> None:
    a, ra = plan_poses(robot, 15, validation=5, seed=11, pool=400)
    b, rb = plan_poses(robot, 15, validation=5, seed=11, pool=400)
    c, _ = plan_poses(robot, 15, validation=5, seed=12, pool=400)
    pd.testing.assert_frame_equal(a, b)
    assert ra == rb
    assert not np.allclose(a[["z", "alpha", "beta"]].to_numpy(),
                           c[["z", "alpha", "beta"]].to_numpy())


def test_calibration_and_validation_disjoint(planned) -> None:
    df, _ = planned
    cal = _zab(df[df["set"] == "calibration"])
    val = _zab(df[df["set"] == "validation"])
    gap = np.linalg.norm(cal[:, None] - val[None], axis=2)
    assert gap.min() > 1e-9


def test_validation_spread(planned, robot: Robot) -> None:
    df, _ = planned
    val = df[df["set"] == "validation"]
    for col in ("alpha", "beta"):
        assert (val[col] > 0.5 * np.degrees(robot.tilt)).any()
        assert (val[col] < -0.5 * np.degrees(robot.tilt)).any()
    lo, hi = robot.z_limits
    assert val["z"].min() < lo + 0.25 * (hi - lo) and val["z"].max() > hi - 0.25 * (hi - lo)


def test_progress_reaches_total(robot: Robot) -> None:
    calls: list[tuple[int, int]] = []
    plan_poses(robot, 12, validation=2, pool=300, progress=lambda d, t: calls.append((d, t)))
    done = [d for d, _ in calls]
    assert done == sorted(done) and calls[-1][0] == calls[-1][1]


def test_bad_arguments(robot: Robot) -> None:
    with pytest.raises(PrrucalError, match="unknown model"):
        plan_poses(robot, 10, kind="perfect")
    with pytest.raises(PrrucalError, match="at least 1"):
        plan_poses(robot, 0)
    with pytest.raises(PrrucalError, match="feasible candidates"):
        plan_poses(robot, 200, validation=200, pool=100)


def test_candidates_rows_as_from_their_poses(robot: Robot) -> None:
    """The candidates' IK, kept from sampling, is that of their (z, α, β), and their rows are
    those design.rows computes from the poses alone."""
    from prrucal.plan import design as ds
    from prrucal.plan.plan import _sample

    zab, coords, joints = _sample(robot, np.random.default_rng(2), 150)
    ik = kin.inverse(kin.Model.nominal(robot), *zab.T)
    assert ik.ok.all() and np.array_equal(ik.coords, coords) and np.array_equal(ik.joints, joints)
    J, positions, T, _ = ds.rows(robot, zab, "complete", False)
    for got, want in zip(ds.pose_rows(robot, coords, joints, "complete", False),
                         (J, positions, T)):
        assert np.allclose(got, want, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("registration", [False, True])
def test_workspace_matrix_from_the_workspace_jacobian(robot: Robot, registration: bool) -> None:
    """M from the shared workspace rows = mean JᵀJ of uncertainty.workspace_jacobian (in {A}
    without the registration: REG.* columns zero), scaled as the rows."""
    from prrucal.fit import uncertainty as unc
    from prrucal.plan import design as ds

    model = kin.Model.nominal(robot)
    J_w, names = ds.workspace_rows(robot, "complete", registration)
    _, scale, sel = ds.columns(model, "complete", registration)
    J = unc.workspace_jacobian(model, names, robot, ds.WORKSPACE_POSES,
                               registration=registration) * scale[sel]
    M = ds.workspace(robot, "complete", registration, J_w, names)
    assert np.allclose(M, np.einsum("pil,pim->lm", J, J) / J.shape[0], rtol=1e-12, atol=0)


@pytest.mark.parametrize("rows, columns", [(9, 54), (12, 5)])
def test_compressed_blocks_keep_each_candidates_information(rows: int, columns: int) -> None:
    """Blocks with the rows of unseen targets zero (and blocks taller than wide): the
    compressed ones have as few rows as the fullest block needs and the same BᵀB."""
    from prrucal.plan import design as ds

    rng = np.random.default_rng(6)
    blocks = rng.standard_normal((40, rows, columns))
    seen = rng.random((40, rows // 3)) < 0.6
    seen[0] = [True] * (rows // 3 - 1) + [False]  # the fullest block misses one target
    seen[:, -1] = False
    blocks *= np.repeat(seen, 3, axis=1)[..., None]
    out = ds.compress(blocks)
    expected_rows = min(columns, int(np.repeat(seen, 3, axis=1).sum(axis=1).max()))
    assert out.shape == (40, expected_rows, columns)
    np.testing.assert_allclose(np.einsum("nri,nrj->nij", out, out),
                               np.einsum("nri,nrj->nij", blocks, blocks), atol=1e-12)
