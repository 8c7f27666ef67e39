"""The fast paths of issue 22 against independent references (no timing here: the benches
print figures, tests check results)."""

from __future__ import annotations

import numpy as np
import pytest
import yaml
from scipy.spatial.transform import Rotation

from prrucal.errors import PrrucalError
from prrucal.fit import identifiability as idf
from prrucal.fit import identify as ident
from prrucal.fit import steps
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
    F_t = np.moveaxis(F[:, :3], 0, -1).copy()  # batch last, rows 0..2
    np.testing.assert_allclose(lb.homogeneous(lb.post_multiply_t(F_t.copy(), kind, value)),
                               expected, atol=1e-12)
    np.testing.assert_allclose(lb.homogeneous(lb.post_multiply_t(F_t.copy(), kind, 0.7)),
                               F @ lb.elementary(kind, np.full(20, 0.7)), atol=1e-12)


def _element_by_element(elements, params, joints):
    """The limb chain the plain way: every elementary transform a 4 × 4 product, each
    twist (w; p × w) or (0; t) from the frame just after it."""
    n = joints.shape[0]
    F = np.tile(np.eye(4), (n, 1, 1))
    J_joint, J_eps = np.zeros((n, 6, lb.N_JOINTS)), np.zeros((n, 6, lb.PARAMS_PER_LIMB))
    for el in elements:
        value = np.full(n, el.fixed if el.param is None else el.sign * params[el.param])
        if el.joint is not None:
            value = value + joints[:, el.joint]
        F = F @ lb.elementary(el.kind, value)
        axis, rotation = lb.AXES[el.kind]
        w = F[:, :3, axis]
        twist = (np.hstack([w, np.cross(F[:, :3, 3], w)]) if rotation
                 else np.hstack([np.zeros_like(w), w]))
        if el.joint is not None:
            J_joint[:, :, el.joint] = twist
        if el.param is not None:
            J_eps[:, :, el.param] += el.sign * twist
    return F, J_joint, J_eps


@pytest.mark.parametrize("limb", [0, 1, 2])
def test_chain_batch_last_is_the_matrix_product(limb: int) -> None:
    """chain (by columns, batch last inside) against every elementary transform as a 4 × 4
    product; without the parameter twists (constant runs multiplied first) the same pose."""
    from prrucal.model.robot import load_robot, sample_robot_path

    rng = np.random.default_rng(11)
    model = kin.Model.nominal(load_robot(sample_robot_path()))
    params = model.limb_params(limb) + rng.normal(size=lb.PARAMS_PER_LIMB) * 0.01
    joints = rng.uniform(-1.0, 1.0, (30, lb.N_JOINTS)) * np.array([100, 1, 1, 1, 1])
    T, J_joint, J_eps = lb.chain(lb.limb_elements(limb), params, joints)
    F, J_joint_ref, J_eps_ref = _element_by_element(lb.limb_elements(limb), params, joints)
    np.testing.assert_allclose(T, F, atol=1e-11)
    np.testing.assert_allclose(J_joint, J_joint_ref, atol=1e-11)
    np.testing.assert_allclose(J_eps, J_eps_ref, atol=1e-11)
    T_plain, J_plain, none = lb.chain(lb.limb_elements(limb), params, joints, False)
    assert none is None
    np.testing.assert_allclose(T_plain, T, atol=1e-11)
    np.testing.assert_allclose(J_plain, J_joint, atol=1e-11)


def test_orthonormal_basis_and_left_null_space() -> None:
    from prrucal.model import closure as cl

    rng = np.random.default_rng(12)
    J = rng.normal(size=(6, 4, 50)) * np.array([1, 1, 1, 300, 300, 300])[:, None, None]
    Q, R, N = cl.orthonormal_t(J)
    np.testing.assert_allclose(np.einsum("ikn,kcn->icn", Q, R), J, atol=1e-10)
    assert np.all(np.tril(np.moveaxis(R, -1, 0), -1) == 0)
    basis = np.concatenate([np.moveaxis(Q, 1, 0), N])  # (6, 6, n): rows of an orthogonal
    np.testing.assert_allclose(np.einsum("akn,bkn->abn", basis, basis),
                               np.broadcast_to(np.eye(6)[:, :, None], (6, 6, 50)), atol=1e-13)
    y = rng.normal(size=(4, 50))
    np.testing.assert_allclose(np.einsum("kcn,cn->kn", R, cl.back_substitute(R, y)), y,
                               atol=1e-9)


def test_closure_step_solves_the_whole_newton_system() -> None:
    """The Newton step by eliminating each limb's joints equals the solve of the 18 × 18
    closure system [blockdiag(J_1, J_2, J_3) | −E]·(δq; δc) = −ρ."""
    from prrucal.model import closure as cl

    rng = np.random.default_rng(13)
    n = 20
    for nj, npose in ((4, 6), (5, 3)):
        J = rng.normal(size=(3, 6, nj, n))
        E = rng.normal(size=(6, npose, n))
        res = rng.normal(size=(3, 6, n))
        step = cl.closure_step(E, res, [cl.orthonormal_t(J_i) for J_i in J])
        A = np.zeros((n, 18, 18))
        for i in range(3):
            A[:, 6 * i:6 * i + 6, nj * i:nj * (i + 1)] = np.moveaxis(J[i], -1, 0)
            A[:, 6 * i:6 * i + 6, 3 * nj:] = -np.moveaxis(E, -1, 0)
        whole = np.linalg.solve(A, -np.moveaxis(res, -1, 0).reshape(n, 18, 1))[..., 0]
        np.testing.assert_allclose(step.T, whole, rtol=1e-8, atol=1e-10)


def _tall(rows: int, cols: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.normal(size=(rows, cols)) * np.logspace(0, 4, cols)  # condition ~1e4


@pytest.mark.parametrize("condition", [1e2, 1e5, 1e9])
def test_triangular_by_blocks_keeps_singular_values_and_right_vectors(monkeypatch,
                                                                      condition) -> None:
    """Cholesky QR twice per block (Householder beyond its range), blocks stacked: the R of
    the whole matrix up to row signs."""
    monkeypatch.setattr(idf, "CHUNK_ROWS", 37)  # many blocks, a short last one
    rng = np.random.default_rng(5)
    A = rng.normal(size=(500, 8)) @ np.diag(np.logspace(0, np.log10(condition), 8))
    A = A @ np.linalg.qr(rng.normal(size=(8, 8)))[0]
    R = idf.reduced(A)
    assert R.shape == (8, 8)
    np.testing.assert_allclose(np.abs(R), np.abs(np.linalg.qr(A, mode="r")),
                               atol=1e-13 * condition * np.abs(R).max())
    _, s, Vt = np.linalg.svd(A, full_matrices=False)
    _, s_r, Vt_r = np.linalg.svd(R)
    np.testing.assert_allclose(s_r, s, rtol=1e-15 * condition)
    np.testing.assert_allclose(np.abs(np.sum(Vt * Vt_r, axis=1)), 1.0, atol=1e-14 * condition)
    np.testing.assert_allclose(idf.normal_inverse(R[:4, :4]),
                               np.linalg.inv(A[:, :4].T @ A[:, :4]), rtol=1e-6)


def test_block_r_falls_back_to_householder() -> None:
    A = _tall(50, 6, 1)
    A[:, 3] = 0.0  # a zero column: no Cholesky
    np.testing.assert_allclose(np.abs(idf.block_r(A)), np.abs(np.linalg.qr(A, mode="r")),
                               atol=1e-10)
    A = _tall(4, 6, 2)  # fewer rows than columns
    np.testing.assert_allclose(np.abs(idf.block_r(A)), np.abs(np.linalg.qr(A, mode="r")),
                               atol=1e-10)


@pytest.mark.parametrize("solver", ["ls", "tls"])
def test_solve_step_from_the_r_of_blocks_equals_the_whole_system(monkeypatch,
                                                                 solver: str) -> None:
    A = _tall(400, 6, 6)
    rng = np.random.default_rng(7)
    b = A @ rng.normal(size=6) + rng.normal(size=400) * 1e-3
    cols = np.array([0, 1, 2, 4, 5])
    whole = steps.solve_step(idf.reduced(A, cols, b), solver)
    monkeypatch.setattr(idf, "CHUNK_ROWS", 50)
    np.testing.assert_allclose(steps.solve_step(idf.reduced(A, cols, b), solver), whole,
                               rtol=1e-10)
    if solver == "ls":
        expected = np.linalg.lstsq(A[:, cols], b, rcond=None)[0]
    else:  # the docstring's formula on the whole system
        s_min = np.linalg.svd(A[:, cols], compute_uv=False)[-1]
        w = min(1.0, steps.TLS_MARGIN * s_min / np.linalg.norm(b))
        v = np.linalg.svd(np.column_stack([A[:, cols], w * b]), full_matrices=False)[2][-1]
        expected = -v[:-1] / (w * v[-1])
    np.testing.assert_allclose(whole, expected, rtol=1e-9)


def test_truncated_lstsq_drops_the_weak_direction() -> None:
    A = _tall(300, 5, 8)
    b = A @ np.ones(5)
    full = steps.truncated_lstsq(idf.reduced(A, None, b), 1e-12)
    np.testing.assert_allclose(full, np.ones(5), rtol=1e-8)
    U, s, Vt = np.linalg.svd(A, full_matrices=False)
    keep = s >= 1e-2 * s[0]
    expected = Vt[keep].T @ ((U[:, keep].T @ b) / s[keep])
    np.testing.assert_allclose(steps.truncated_lstsq(idf.reduced(A, None, b), 1e-2),
                               expected, rtol=1e-8)


def test_dump_yaml_round_trips_and_keeps_the_pure_python_text() -> None:
    data = {"model": "complete", "parameters": [{"name": "L1.P.a", "nominal": 0.0,
                                                  "deviation": -1.234e-05, "unit": "mm"}],
            "note": "σ 0.01 mm — µrad ≤ 1", "matrix": [[1.0, 2.5e-17], [-3.0, None]],
            "sha256": "ab" * 32, "flag": True}
    text = dump_yaml(data)
    assert yaml.safe_load(text) == data
    assert text == yaml.safe_dump(data, sort_keys=False, default_flow_style=None, width=100,
                                  allow_unicode=True)
    data["matrix"][1][1] = float("inf")  # never written: the number policy
    with pytest.raises(PrrucalError, match=r"'matrix\.1\.1' is not a finite number"):
        dump_yaml(data)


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


def test_platform_rows_are_the_whitened_target_jacobian() -> None:
    """T·M[:, idx] (T = W·P(p) per point, M the platform error matrix) against the target
    Jacobian itself, whitened, for unknowns in any order (a held one between)."""
    rng = np.random.default_rng(14)
    M, pos = rng.normal(size=(5, 6, 72)), rng.normal(size=(5, 2, 3)) * 100
    W = rng.normal(size=(5, 2, 3, 3))
    idx, scale = np.array([0, 5, 9, 70]), rng.uniform(1, 2, 10)
    cols = np.array([2, 0, 7, 1, 9, 4])  # parameters and registration terms mixed
    T = (W @ em.point_motion_matrix(pos)).reshape(5, 6, 6)
    got = idf.platform_rows(T, M, idx, scale, cols)
    J = idf.scaled_columns(em.target_error_matrix(M, pos), pos, idx, scale, True)
    np.testing.assert_allclose(got, (W @ J).reshape(5, 6, 10)[..., cols], rtol=1e-12,
                               atol=1e-9)


@pytest.mark.parametrize("mode", ["unweighted", "weighted", "actuator noise"])
def test_system_by_blocks_is_the_direct_system(monkeypatch, sample_robot, mode: str) -> None:
    """identify's rows, by blocks of poses from M (base references and prior first), against
    the whole system built from the target Jacobian as the whitening defines it."""
    from helpers_sim import machine_measurements, setpoints

    from prrucal.measurement.noise import TrackerNoise
    from prrucal.measurement.weights import measurement_weights, pose_whitening
    from prrucal.virtual.simulate import make_machine

    monkeypatch.setattr(ident, "CHUNK_ROWS", 40)  # several blocks
    machine = make_machine(sample_robot, np.random.default_rng(3))
    meas = machine_measurements(sample_robot, machine, setpoints(sample_robot, 25, 4),
                                np.random.default_rng(5), 0.01, exact_base=False)
    weights = None if mode == "unweighted" else measurement_weights(
        meas, TrackerNoise(range=0.005, angle=6e-6))
    pb = ident._Problem(sample_robot, meas, "complete", "tls", None, weights,
                        idf.Sizes(0.5, 2e-3), 0.02 if mode == "actuator noise" else None)
    st, mask, n = pb.first, meas.mask.copy(), len(pb.names)
    mask[3, 1] = mask[7, 0] = False
    sel = np.concatenate([np.arange(0, pb.idx.size, 2), pb.idx.size + np.arange(6)])
    got = np.vstack(list(pb.rows(st, mask, sel, sel)))
    J = st.pred.jacobian
    Phi = idf.scaled_columns(J, st.pred.positions, pb.idx, pb.scale, True, mask)
    if mode == "actuator noise":
        N, K = mask.shape
        full = np.zeros((N, K, 3, n))
        full[mask] = Phi
        W = pose_whitening(pb._point_cov_A(st), J[..., pb.setpoint_columns], mask, 0.02)
        keep = np.repeat(mask, 3, axis=1)
        A = np.einsum("nab,nbc->nac", W, full.reshape(N, 3 * K, n))[keep]
        b = np.einsum("nab,nb->na", W, np.where(mask[..., None], st.r, 0.0).reshape(N, -1))
        b = b[keep]
    else:
        W = pb._target_whitening(st, mask, pb.n_target(sel))
        A = (W @ Phi).reshape(-1, n)
        b = np.einsum("mij,mj->mi", W, st.r[mask]).ravel()
    first = got[:got.shape[0] - A.shape[0]]  # base references, then the prior rows
    np.testing.assert_allclose(got[first.shape[0]:, :-1], A[:, sel], rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(got[first.shape[0]:, -1], b, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(first[-(sel < pb.idx.size).sum():],
                               pb.prior_rows(st, sel, sel))
    R = idf.triangular(pb.rows(st, mask, sel, sel))
    np.testing.assert_allclose(np.abs(R), np.abs(np.linalg.qr(got, mode="r")),
                               atol=1e-9 * np.abs(R).max())


def test_forward_from_a_nearby_solution_is_forward() -> None:
    """Warm-started FK (a few Newton steps from the poses of a nearby model) finds the same
    poses as FK from the default start; without the condition, nothing is marked singular."""
    from prrucal.model.robot import load_robot, sample_robot_path

    robot = load_robot(sample_robot_path())
    model = kin.Model.nominal(robot)
    d = kin.inverse(model, *idf.reference_poses(robot, 40, 6).T).d
    d[3] = np.nan
    rng = np.random.default_rng(15)
    shifted = model.with_deviation(rng.normal(size=72) * 1e-3)
    near = kin.forward(model, d)
    cold, warm = kin.forward(shifted, d), kin.forward_from(shifted, d, near)
    np.testing.assert_array_equal(warm.status, cold.status)
    ok = cold.solved
    np.testing.assert_allclose(warm.coords[ok], cold.coords[ok], atol=1e-10)
    np.testing.assert_allclose(warm.joints[ok], cold.joints[ok], atol=1e-10)
    np.testing.assert_allclose(warm.condition[ok], cold.condition[ok], rtol=1e-9)
    quick = kin.forward_from(shifted, d, near, condition=False)
    assert np.all(np.isinf(quick.condition)) and "singular" not in set(quick.status)
    np.testing.assert_array_equal(quick.solved, cold.solved)


def test_within_finds_every_slot_in_the_ball(monkeypatch) -> None:
    from prrucal.measurement import assign as asg

    monkeypatch.setattr(asg, "GRID_PAIRS", 50)  # many blocks
    rng = np.random.default_rng(17)
    slots = rng.uniform(-30, 30, (400, 3))
    slots[::37] = np.nan  # no nominal pose there
    points = np.vstack([rng.uniform(-35, 35, (120, 3)), [[1e3, 0, 0]]])
    found = list(asg.within(points, slots, 4.0))
    assert len(found) == len(points)
    for p, (near, dist) in zip(points, found, strict=True):
        d = np.linalg.norm(slots - p, axis=1)
        expected = np.flatnonzero(d <= 4.0)
        np.testing.assert_array_equal(near, expected)
        np.testing.assert_array_equal(dist, d[expected])


def _place_all_pairs(xyz, slots, R, t, tol):
    """assign.place as it was: every point against every slot (M × S distances)."""
    from prrucal.measurement import assign as asg

    predicted = slots.positions @ R.T + t
    dist = np.linalg.norm(xyz[:, None, :] - predicted[None], axis=2)
    filled = np.zeros(len(slots.labels), bool)
    out, failed, current = [], [], -1
    every = np.arange(len(slots.labels))
    for m in range(len(xyz)):
        slot, why = asg._candidate(xyz[m], predicted, every, dist[m], slots, current, filled,
                                   tol)
        if slot is None:
            failed.append((m, why))
            if len(failed) == asg.MAX_ERRORS:
                break
            continue
        filled[slot] = True
        current = max(current, int(slots.pose[slot]))
        out.append(slot)
    return out, failed


@pytest.mark.parametrize("noise, tol, extra", [(0.05, 10.0, False), (0.05, 10.0, True),
                                              (1.0, 10.0, True), (3.0, 2.0, False)])
def test_place_by_neighbours_is_place_against_every_slot(monkeypatch, noise, tol,
                                                         extra) -> None:
    """The grid's candidates (slots within 1.25·tol) decide as all the slots do: the same
    slots, the same refusals (two candidates too close, nothing near)."""
    import pandas as pd

    from prrucal.measurement import assign as asg
    from prrucal.model.robot import load_robot, sample_robot_path

    monkeypatch.setattr(asg, "GRID_PAIRS", 500)
    robot = load_robot(sample_robot_path())
    rng = np.random.default_rng(18)
    d = kin.inverse(kin.Model.nominal(robot), *idf.reference_poses(robot, 80, 7).T).d
    sp = pd.DataFrame({"pose_id": [f"P{k}" for k in range(80)], "d1": d[:, 0],
                       "d2": d[:, 1], "d3": d[:, 2]})
    slots = asg.nominal_slots(robot, sp)
    shot = np.sort(rng.permutation(len(slots.labels))[:200])
    xyz = slots.positions[shot] + rng.normal(0, noise, (200, 3))
    if extra:
        xyz = np.vstack([xyz, xyz[:4] + 0.2, [[5e3, 0.0, 0.0]]])  # repeated shots, a stray
    got = asg.place(xyz, slots, np.eye(3), np.zeros(3), tol)
    out, failed = _place_all_pairs(xyz, slots, np.eye(3), np.zeros(3), tol)
    assert bool(failed) == extra or noise > 1.0
    if failed:
        assert isinstance(got, asg.Failure)
        assert list(zip(got.indices, got.messages, strict=True)) == failed
        assert got.total == len(out)
    else:
        assert got == out
