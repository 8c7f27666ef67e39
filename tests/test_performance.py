"""The fast paths of issue 22 against independent references (no timing here: the benches
print figures, tests check results)."""

from __future__ import annotations

import numpy as np
import pytest
import yaml
from scipy.spatial.transform import Rotation

from prrucal.fit import identifiability as idf
from prrucal.fit import identify as ident
from prrucal.io import dump_yaml
from prrucal.model import error_model as em
from prrucal.model import kinematics as kin
from prrucal.model import limb as lb


@pytest.mark.parametrize("size", [0.0, 1e-9, 1e-4, 0.3, 2.5])
def test_rotvec_matrix_matches_scipy(size: float) -> None:
    w = np.random.default_rng(1).normal(size=(50, 3)) * size
    np.testing.assert_allclose(kin.rotvec_matrix(w), Rotation.from_rotvec(w).as_matrix(),
                               atol=1e-15)
    np.testing.assert_allclose(kin.rotvec_matrix(w[0]), Rotation.from_rotvec(w[0]).as_matrix(),
                               atol=1e-15)


def test_euler_angles_match_scipy_and_invert_euler_matrix() -> None:
    angles = np.random.default_rng(2).uniform(-1.5, 1.5, (200, 3))
    R = Rotation.from_euler("XYZ", angles).as_matrix()
    np.testing.assert_allclose(kin.euler_angles(R), angles, atol=1e-12)
    np.testing.assert_allclose(kin.euler_angles(R), Rotation.from_matrix(R).as_euler("XYZ"),
                               atol=1e-12)


@pytest.mark.parametrize("kind", sorted(lb.AXES))
def test_post_multiply_is_the_matrix_product(kind: str) -> None:
    rng = np.random.default_rng(3)
    F = np.tile(np.eye(4), (20, 1, 1))
    F[:, :3, :3] = Rotation.random(20, random_state=4).as_matrix()
    F[:, :3, 3] = rng.normal(size=(20, 3)) * 100
    value = rng.normal(size=20)
    expected = F @ lb.elementary(kind, value)
    np.testing.assert_allclose(lb.post_multiply(F.copy(), kind, value), expected, atol=1e-12)
    np.testing.assert_allclose(lb.post_multiply(F.copy(), kind, 0.7),
                               F @ lb.elementary(kind, np.full(20, 0.7)), atol=1e-12)


def _tall(rows: int, cols: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.normal(size=(rows, cols)) * np.logspace(0, 4, cols)  # condition ~1e4


def test_reduced_keeps_singular_values_and_right_vectors(monkeypatch) -> None:
    monkeypatch.setattr(idf, "CHUNK_ROWS", 37)  # many blocks, a short last one
    A = _tall(500, 8, 5)
    R = idf.reduced(A)
    assert R.shape == (8, 8)
    _, s, Vt = np.linalg.svd(A, full_matrices=False)
    _, s_r, Vt_r = np.linalg.svd(R)
    np.testing.assert_allclose(s_r, s, rtol=1e-12)
    np.testing.assert_allclose(np.abs(np.sum(Vt * Vt_r, axis=1)), 1.0, atol=1e-9)
    np.testing.assert_allclose(idf.normal_inverse(A), np.linalg.inv(A.T @ A), rtol=1e-6)
    cols = np.array([0, 3, 5])
    np.testing.assert_allclose(idf.normal_inverse(A, cols),
                               np.linalg.inv(A[:, cols].T @ A[:, cols]), rtol=1e-6)


@pytest.mark.parametrize("solver", ["ls", "tls"])
def test_solve_step_by_blocks_equals_the_whole_system(monkeypatch, solver: str) -> None:
    A = _tall(400, 6, 6)
    rng = np.random.default_rng(7)
    b = A @ rng.normal(size=6) + rng.normal(size=400) * 1e-3
    cols = np.array([0, 1, 2, 4, 5])
    whole = ident.solve_step(A, b, solver, cols)
    monkeypatch.setattr(idf, "CHUNK_ROWS", 50)
    np.testing.assert_allclose(ident.solve_step(A, b, solver, cols), whole, rtol=1e-10)
    if solver == "ls":
        expected = np.linalg.lstsq(A[:, cols], b, rcond=None)[0]
    else:  # the docstring's formula on the whole system
        s_min = np.linalg.svd(A[:, cols], compute_uv=False)[-1]
        w = min(1.0, ident.TLS_MARGIN * s_min / np.linalg.norm(b))
        v = np.linalg.svd(np.column_stack([A[:, cols], w * b]), full_matrices=False)[2][-1]
        expected = -v[:-1] / (w * v[-1])
    np.testing.assert_allclose(whole, expected, rtol=1e-9)


def test_truncated_lstsq_drops_the_weak_direction() -> None:
    A = _tall(300, 5, 8)
    b = A @ np.ones(5)
    full = ident._truncated_lstsq(A, b, 1e-12)
    np.testing.assert_allclose(full, np.ones(5), rtol=1e-8)
    U, s, Vt = np.linalg.svd(A, full_matrices=False)
    keep = s >= 1e-2 * s[0]
    expected = Vt[keep].T @ ((U[:, keep].T @ b) / s[keep])
    np.testing.assert_allclose(ident._truncated_lstsq(A, b, 1e-2), expected, rtol=1e-8)


def test_dump_yaml_round_trips_and_keeps_the_pure_python_text() -> None:
    data = {"model": "complete", "parameters": [{"name": "L1.P.a", "nominal": 0.0,
                                                  "deviation": -1.234e-05, "unit": "mm"}],
            "note": "σ 0.01 mm — µrad ≤ 1", "matrix": [[1.0, 2.5e-17], [float("inf"), None]],
            "sha256": "ab" * 32, "flag": True}
    text = dump_yaml(data)
    assert yaml.safe_load(text) == data
    assert text == yaml.safe_dump(data, sort_keys=False, default_flow_style=None, width=100,
                                  allow_unicode=True)


def test_close_pair_sweep_agrees_with_all_pairs() -> None:
    from prrucal.deliver.validate import _has_close_pair

    rng = np.random.default_rng(9)
    for trial in range(200):
        d = np.round(rng.uniform(0, 3, (rng.integers(2, 30), 3)), 1)
        tol = [0.0, 0.05, 0.1, 0.3][trial % 4]
        gaps = np.abs(d[:, None] - d[None]).max(axis=2) + np.eye(len(d)) * 1e9
        assert _has_close_pair(d, tol) == bool((gaps <= tol).any())


def test_scaled_columns_of_masked_points_by_blocks(monkeypatch) -> None:
    rng = np.random.default_rng(10)
    jac, pos = rng.normal(size=(7, 3, 3, 72)), rng.normal(size=(7, 3, 3))
    mask = rng.uniform(size=(7, 3)) < 0.6
    idx, scale = np.array([0, 5, 9, 70]), rng.uniform(1, 2, 10)
    monkeypatch.setattr(idf, "CHUNK_ROWS", 4)
    got = idf.scaled_columns(jac, pos, idx, scale, True, mask)
    expected = np.concatenate([jac[mask][..., idx], em.point_motion_matrix(pos[mask])],
                              axis=-1) * scale
    np.testing.assert_array_equal(got, expected)
    np.testing.assert_array_equal(idf.scaled_columns(jac, pos, idx, scale[:4], False),
                                  jac[..., idx] * scale[:4])


def test_platform_error_matrix_is_the_solve_of_the_projected_equations() -> None:
    from prrucal.model.robot import load_robot, sample_robot_path

    robot = load_robot(sample_robot_path())
    model = kin.Model.nominal(robot)
    zab = idf.reference_poses(robot, 30, 3)
    ik = kin.inverse(model, *zab.T)
    N, G, _ = em.projected_equations(model, ik.joints)
    np.testing.assert_allclose(em.platform_error_matrix(model, ik.coords, ik.joints),
                               np.linalg.solve(N, G), rtol=1e-9, atol=1e-12)
