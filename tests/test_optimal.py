"""Optimal design (prrucal.plan.optimal): every rank update, bound and shortcut against the
direct computation (inverses and determinants of the information matrices themselves), and
the greedy and exchange against brute-force versions that evaluate every candidate directly.
"""

from __future__ import annotations

import numpy as np
import pytest

from prrucal.plan import optimal as opt

N, R, L = 30, 3, 7


@pytest.fixture(scope="module")
def problem() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Random blocks (N, R, L), shared information (L, L) and a rank-deficient M (L, L)."""
    rng = np.random.default_rng(5)
    blocks = rng.standard_normal((N, R, L)) * rng.uniform(0.2, 2.0, (N, 1, 1))
    F = rng.standard_normal((L, L - 2))
    ridge = 0.05 * np.eye(L) + 0.01 * (F @ F.T)
    return blocks, ridge, F @ F.T


def _info(blocks: np.ndarray, ridge: np.ndarray, chosen) -> np.ndarray:
    B = blocks[list(chosen)].reshape(-1, L)
    return B.T @ B + ridge


def _trace(problem, chosen) -> float:
    """trace(M·A⁻¹) of a set, directly."""
    blocks, ridge, M = problem
    return float(np.trace(M @ np.linalg.inv(_info(blocks, ridge, chosen))))


def _logdet(problem, chosen) -> float:
    blocks, ridge, _ = problem
    return float(np.linalg.slogdet(_info(blocks, ridge, chosen))[1])


def _direct_state(problem, chosen) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """G_c = B_c·C·B_cᵀ, H_c = B_c·C·M·C·B_cᵀ and C of a set, from the inverse itself."""
    blocks, ridge, M = problem
    C = np.linalg.inv(_info(blocks, ridge, chosen))
    G = np.array([b @ C @ b.T for b in blocks])
    H = np.array([b @ C @ M @ C @ b.T for b in blocks])
    return G, H, C


@pytest.mark.parametrize("spread", [1.0, 1e7])
def test_inv_spd_is_the_inverse(spread: float) -> None:
    """Against LAPACK's inverse, to the accuracy the condition number allows."""
    rng = np.random.default_rng(1)
    Q = np.linalg.qr(rng.standard_normal((50, 6, 6)))[0]
    S = Q @ (np.geomspace(1.0, spread, 6)[:, None] * Q.transpose(0, 2, 1))
    ref = np.linalg.inv(S)
    err = np.abs(opt._inv_spd(S) - ref).max(axis=(1, 2)) / np.abs(ref).max(axis=(1, 2))
    assert np.all(err < 1e-14 * spread + 1e-14)


@pytest.mark.parametrize("spread", [1.0, 1e7])
def test_logdet_spd_is_the_sum_of_log_eigenvalues(spread: float) -> None:
    """log det from the stacked Cholesky = Σ log λ of the eigenvalues the matrices were
    built from, to the accuracy the condition number allows (κ·ε: LAPACK's slogdet is
    off by as much)."""
    rng = np.random.default_rng(2)
    lam = np.geomspace(1.0, spread, 9) * rng.uniform(0.5, 2.0, (40, 1))
    Q = np.linalg.qr(rng.standard_normal((40, 9, 9)))[0]
    S = Q @ (lam[:, :, None] * Q.transpose(0, 2, 1))
    np.testing.assert_allclose(opt._logdet_spd(S), np.log(lam).sum(axis=1), rtol=0,
                               atol=1e-15 * spread + 1e-13)


def test_i_state_from_scratch(problem) -> None:
    blocks, ridge, M = problem
    chosen = [0, 3, 4, 9]
    G, H, C = opt._i_state(blocks, _info(blocks, ridge, chosen), M)
    G0, H0, C0 = _direct_state(problem, chosen)
    assert np.allclose(G, G0) and np.allclose(H, H0) and np.allclose(C, C0)


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_rank_update_adds_and_removes_a_candidate(problem, sign: float) -> None:
    """_i_change + _i_update against G, H and C of the changed set computed directly."""
    blocks, _, M = problem
    chosen, s = [0, 3, 4, 9], 12 if sign > 0 else 4
    _, _, C = _direct_state(problem, chosen)
    V, K, X, E, T = opt._i_change(blocks, C, M, s, sign)
    G, H = opt._i_update(*_direct_state(problem, chosen)[:2], X, E, T)
    after = [*chosen, s] if sign > 0 else [c for c in chosen if c != s]
    G1, H1, C1 = _direct_state(problem, after)
    assert np.allclose(C - V @ K @ V.T, C1)
    assert np.allclose(G, G1) and np.allclose(H, H1)


def test_i_gains_are_the_trace_decrease(problem) -> None:
    chosen = [1, 2, 7]
    G, H, _ = _direct_state(problem, chosen)
    gains = opt._i_gains(G, H)
    direct = [_trace(problem, chosen) - _trace(problem, [*chosen, c]) for c in range(N)]
    assert np.allclose(gains, direct, rtol=1e-9)


def test_i_exchange_bound_holds(problem) -> None:
    """The exchange's bound from the set's (I + G_c)⁻¹ is at least the gain of adding c once
    i is removed (computed directly on the set without i), and tight where c and i are
    unrelated."""
    blocks, _, M = problem
    chosen = [0, 3, 4, 9, 15]
    G, H, C = _direct_state(problem, chosen)
    S_inv = np.linalg.inv(G + np.eye(R))
    for i in chosen:
        _, _, _, E, T = opt._i_change(blocks, C, M, i, -1.0)
        bound = np.einsum("nij,nij->n", S_inv, H) - 2 * np.einsum("nij,nij->n", S_inv @ E, T)
        rest = [c for c in chosen if c != i]
        exact = np.array([_trace(problem, rest) - _trace(problem, [*rest, c]) for c in range(N)])
        assert np.all(bound >= exact * (1 - 1e-12) - 1e-15)
    assert np.max(bound - exact) > 0  # not trivially equal


def test_best_bounded_finds_the_exact_maximum() -> None:
    rng = np.random.default_rng(3)
    exact = rng.uniform(0, 1, 200)
    exact[[50, 120]] = 1.5  # a tie: the first index wins, as argmax over all
    bound = exact + rng.uniform(0, 0.02, 200)
    asked: list[int] = []

    def evaluate(c: np.ndarray) -> np.ndarray:
        asked.extend(c.tolist())
        return exact[c]

    assert opt._best_bounded(bound, evaluate) == (50, 1.5)
    assert len(set(asked)) < 10  # only where the bound reaches the best


def _brute_greedy(problem, start, steps, value) -> list[int]:
    """Add the candidate with the largest ``value(set + [c])``, each evaluated directly."""
    chosen = list(start)
    for _ in range(steps):
        free = [c for c in range(N) if c not in chosen]
        chosen.append(free[int(np.argmax([value(problem, [*chosen, c]) for c in free]))])
    return chosen


def _brute_exchange(problem, chosen, value, better) -> tuple[list[int], int]:
    """Fedorov sweeps, every swap evaluated directly: replace chosen[slot] by the unchosen
    candidate of the largest ``value``, if ``better(new, old)``."""
    chosen, swaps = list(chosen), 0
    for _ in range(opt.EXCHANGE_PASSES):
        improved = False
        for slot in range(len(chosen)):
            free = [c for c in range(N) if c not in chosen]
            trial = [[c if k == slot else x for k, x in enumerate(chosen)] for c in free]
            values = [value(problem, t) for t in trial]
            best = int(np.argmax(values))
            if better(values[best], value(problem, chosen)):
                chosen, swaps, improved = trial[best], swaps + 1, True
        if not improved:
            break
    return chosen, swaps


def _neg_trace(problem, chosen) -> float:
    return -_trace(problem, chosen)


def test_i_greedy_and_exchange_as_brute_force(problem) -> None:
    blocks, ridge, M = problem
    greedy = opt.i_greedy(blocks, 8, ridge, M, [0, 1])
    assert greedy == _brute_greedy(problem, [0, 1], 8, _neg_trace)
    start = list(range(10))  # a poor set: the exchange has work to do
    chosen, swaps = opt.i_exchange(blocks, start, ridge, M)
    expected, n_swaps = _brute_exchange(problem, start, _neg_trace,
                                        lambda new, old: -new < -old * (1 - opt.GAIN_TOL))
    assert (chosen, swaps) == (expected, n_swaps) and swaps > opt.REFRESH // 2


def test_d_greedy_and_exchange_as_brute_force(problem) -> None:
    blocks, ridge, _ = problem
    greedy = opt.d_greedy(blocks, 8, ridge, [0, 1])
    assert greedy == _brute_greedy(problem, [0, 1], 8, _logdet)
    start = list(range(10))
    chosen, swaps = opt.d_exchange(blocks, start, ridge)
    expected, n_swaps = _brute_exchange(problem, start, _logdet,
                                        lambda new, old: new - old > opt.GAIN_TOL)
    assert (chosen, swaps) == (expected, n_swaps) and swaps > 0


def test_prefix_rms_as_direct(problem) -> None:
    blocks, ridge, M = problem
    order = [0, 5, 2, 8, 11]
    rms = opt.prefix_rms(blocks, order, ridge, M, 2)
    assert np.allclose(rms, [np.sqrt(_trace(problem, order[:k])) for k in range(2, 6)])


def test_exchange_with_every_candidate_chosen_keeps_the_set(problem) -> None:
    blocks, ridge, M = problem
    every = list(range(N))
    assert opt.i_exchange(blocks, every, ridge, M) == (every, 0)
    assert opt.d_exchange(blocks, every, ridge) == (every, 0)


def test_d_greedy_from_a_nearly_singular_start_is_decided_by_the_geometry() -> None:
    """With a tiny ridge the first poses are chosen while the information is singular but
    for it (G_c ~ 1/ridge): the same blocks rotated within themselves (Q_c·B_c, the same
    information) must give the same order, which rank updates of that G did not (the
    rounding of their cancellation chose the poses)."""
    rng = np.random.default_rng(8)
    n, r, unknowns = 300, 4, 40
    blocks = rng.standard_normal((n, r, unknowns)) * rng.uniform(0.2, 2.0, (n, 1, 1))
    ridge = 1e-10 * float(np.mean(np.sum(blocks**2, axis=(1, 2)))) / unknowns
    Q = np.linalg.qr(rng.standard_normal((n, r, r)))[0]
    order = opt.d_greedy(blocks, 20, ridge)
    assert opt.d_greedy(Q @ blocks, 20, ridge) == order
    assert len(set(order)) == 20
