"""Optimal experimental design on per-pose blocks of a (whitened, scaled) identification matrix.

Each candidate pose c contributes a block B_c (r × L) of rows; a set S has the information
A = Σ_{c∈S} B_cᵀ B_c + R and, with unit-variance (whitened) rows, the covariance
C = A⁻¹ of the L unknowns. Two criteria:

- **D-optimality**: maximise log det A (Sun & Hollerbach's O1 is its L-th root per pose).
- **I-optimality**: minimise trace(M·C), the mean squared prediction error over a workspace
  whose points have the rows J_w (M = mean J_wᵀ J_w); √trace(M·C) is the predicted RMS.

R is the information every set has: ridge·I for a number, else the (L, L) matrix given (a
prior, rows measured whatever the poses, such as base references).

Both are greedy (add the best candidate) followed by a Fedorov-style exchange (replace a
chosen pose by the best unchosen one while that helps). Rank-r updates use Woodbury's
identity and the matrix determinant lemma; C or the scores are recomputed from scratch every
REFRESH steps and after each accepted swap, so rounding does not accumulate.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

Tick = Callable[[], None] | None

EXCHANGE_PASSES = 3
"""At most this many exchange sweeps over the chosen set."""
GAIN_TOL = 1e-9
"""A D swap must raise log det by more than this; an I swap must lower trace(M·C) by more
than this fraction."""
REFRESH = 8
"""Greedy steps between exact recomputations of the rank-updated scores."""


def info(blocks: np.ndarray, chosen: np.ndarray, ridge: float | np.ndarray) -> np.ndarray:
    """ΦᵀΦ + R of the chosen candidates (R = ridge·I, or ``ridge`` itself when a matrix)."""
    B = blocks[np.asarray(chosen, int)].reshape(-1, blocks.shape[2])
    R = ridge if np.ndim(ridge) == 2 else ridge * np.eye(blocks.shape[2])
    return B.T @ B + R


def covariance(blocks: np.ndarray, chosen: np.ndarray, ridge: float) -> np.ndarray:
    """C = (ΦᵀΦ + ridge·I)⁻¹ of the chosen candidates (symmetrised)."""
    C = np.linalg.inv(info(blocks, chosen, ridge))
    return 0.5 * (C + C.T)


def predicted_rms(C: np.ndarray, M: np.ndarray) -> float:
    """√trace(M·C): RMS prediction error over the workspace that M describes."""
    return float(np.sqrt(max(float(np.sum(M * C)), 0.0)))


def _whiten(blocks: np.ndarray, A: np.ndarray) -> np.ndarray:
    """P_c = B_c·C⁻ᵀ for every candidate, with A = C·Cᵀ: P_c·P_cᵀ = B_c·A⁻¹·B_cᵀ."""
    C_inv = np.linalg.inv(np.linalg.cholesky(A))
    n, r, L = blocks.shape
    return (blocks.reshape(-1, L) @ C_inv.T).reshape(n, r, L)


def _gram(P: np.ndarray, Q: np.ndarray) -> np.ndarray:
    """P_c·Q_cᵀ for every candidate (n, r, r)."""
    return P @ Q.transpose(0, 2, 1)


def _cross(blocks: np.ndarray, W: np.ndarray) -> np.ndarray:
    """B_c·W for every candidate (n, r, W.shape[1])."""
    n, r, L = blocks.shape
    return (blocks.reshape(-1, L) @ W).reshape(n, r, W.shape[1])


# ---------------------------------------------------------------- D-optimality


def d_greedy(blocks: np.ndarray, steps: int, ridge: float, start: list[int] | None = None,
             tick: Tick = None) -> list[int]:
    """Add, one at a time, the candidate with the largest log det(I + G_c), G_c = B_c·A⁻¹·B_cᵀ.

    That is the increase of log det(A) when candidate c is added. After adding s,
    G_c ← G_c − X_c·(I + G_s)⁻¹·X_cᵀ with X_c = B_c·A⁻¹·B_sᵀ (Woodbury).
    """
    chosen = list(start or [])
    taken = np.zeros(blocks.shape[0], bool)
    taken[chosen] = True
    eye = np.eye(blocks.shape[1])
    A = info(blocks, np.array(chosen, int), ridge)
    G = np.zeros(0)
    for step in range(min(steps, int((~taken).sum()))):
        if step % REFRESH == 0:
            P = _whiten(blocks, A)
            G = _gram(P, P)
        gain = np.linalg.slogdet(eye + G)[1]
        gain[taken] = -np.inf
        best = int(np.argmax(gain))
        X = _cross(blocks, np.linalg.solve(A, blocks[best].T))
        G = G - X @ np.linalg.solve(eye + X[best], X.transpose(0, 2, 1))
        A = A + blocks[best].T @ blocks[best]
        chosen.append(best)
        taken[best] = True
        if tick:
            tick()
    return chosen


def _swap_gains(P: np.ndarray, G: np.ndarray, i: int) -> np.ndarray:
    """Change of log det(A) when candidate i leaves the set and each candidate c enters.

    det(A − B_iᵀB_i + B_cᵀB_c)/det(A) = det(I − G_ii)·det(I + G_cc + X_c (I − G_ii)⁻¹ X_cᵀ)
    with G = B·A⁻¹·Bᵀ blocks and X_c = B_c·A⁻¹·B_iᵀ (determinant lemma, Schur complement).
    """
    eye = np.eye(P.shape[1])
    D = eye - G[i]
    X = _cross(P, P[i].T)
    S = eye + G + X @ np.linalg.solve(D, X.transpose(0, 2, 1))
    return np.linalg.slogdet(D)[1] + np.linalg.slogdet(S)[1]


def d_exchange(blocks: np.ndarray, chosen: list[int], ridge: float, tick: Tick = None,
               ) -> tuple[list[int], int]:
    """Replace each chosen pose by the unchosen one that raises log det A most, if any."""
    state: dict = {}

    def best_swap(current: list[int], slot: int, taken: np.ndarray) -> int | None:
        if state.get("set") != current:
            P = _whiten(blocks, info(blocks, np.array(current), ridge))
            state.update(set=list(current), P=P, G=_gram(P, P))
        gain = _swap_gains(state["P"], state["G"], current[slot])
        gain[taken] = -np.inf
        best = int(np.argmax(gain))
        return best if gain[best] > GAIN_TOL else None

    return _exchange(blocks.shape[0], chosen, best_swap, tick)


def _exchange(n: int, chosen: list[int], best_swap: Callable[[list[int], int, np.ndarray],
                                                             int | None],
              tick: Tick) -> tuple[list[int], int]:
    """Fedorov-style sweeps over the chosen set (at most EXCHANGE_PASSES, until no swap
    helps): ``best_swap(chosen, slot, taken)`` names the candidate that should replace
    chosen[slot], or None. Returns the set and the number of swaps."""
    chosen = list(chosen)
    taken = np.zeros(n, bool)
    taken[chosen] = True
    swaps, sweeps = 0, 0
    for sweeps in range(1, EXCHANGE_PASSES + 1):  # noqa: B007
        improved = False
        for slot in range(len(chosen)):
            best = best_swap(chosen, slot, taken)
            if best is not None:
                taken[chosen[slot]], taken[best] = False, True
                chosen[slot] = best
                swaps, improved = swaps + 1, True
            if tick:
                tick()
        if not improved:
            break
    if tick:  # the sweeps not needed, so that progress reaches its end
        for _ in range((EXCHANGE_PASSES - sweeps) * len(chosen)):
            tick()
    return chosen, swaps


# ---------------------------------------------------------------- I-optimality


def _i_gains(blocks: np.ndarray, C: np.ndarray, M: np.ndarray) -> np.ndarray:
    """Decrease of trace(M·C) when each candidate c is added (n,).

    C' = C − Q_cᵀ (I + Q_c B_cᵀ)⁻¹ Q_c with Q_c = B_c·C, so the decrease is
    trace((I + Q_c B_cᵀ)⁻¹ · Q_c M Q_cᵀ).
    """
    Q = _cross(blocks, C)
    G = _gram(Q, blocks)
    H = _gram(_cross(Q, M), Q)
    eye = np.eye(blocks.shape[1])
    return np.trace(np.linalg.solve(eye + G, H), axis1=1, axis2=2)


def _add(C: np.ndarray, B: np.ndarray) -> np.ndarray:
    """(A + BᵀB)⁻¹ from C = A⁻¹ (Woodbury)."""
    Q = B @ C
    return C - Q.T @ np.linalg.solve(np.eye(B.shape[0]) + Q @ B.T, Q)


def _remove(C: np.ndarray, B: np.ndarray) -> np.ndarray:
    """(A − BᵀB)⁻¹ from C = A⁻¹ (Woodbury)."""
    Q = B @ C
    return C + Q.T @ np.linalg.solve(np.eye(B.shape[0]) - Q @ B.T, Q)


def i_greedy(blocks: np.ndarray, steps: int, ridge: float, M: np.ndarray,
             start: list[int], tick: Tick = None) -> list[int]:
    """Add, one at a time, the candidate that lowers trace(M·C) most.

    ``start`` must already be of full rank (C is then well defined).
    """
    chosen = list(start)
    taken = np.zeros(blocks.shape[0], bool)
    taken[chosen] = True
    C = covariance(blocks, np.array(chosen, int), ridge)
    for step in range(min(steps, int((~taken).sum()))):
        if step and step % REFRESH == 0:
            C = covariance(blocks, np.array(chosen, int), ridge)
        gain = _i_gains(blocks, C, M)
        gain[taken] = -np.inf
        best = int(np.argmax(gain))
        C = _add(C, blocks[best])
        chosen.append(best)
        taken[best] = True
        if tick:
            tick()
    return chosen


def i_exchange(blocks: np.ndarray, chosen: list[int], ridge: float, M: np.ndarray,
               tick: Tick = None) -> tuple[list[int], int]:
    """Replace each chosen pose by the unchosen one that lowers trace(M·C) most, if any."""
    state: dict = {}

    def best_swap(current: list[int], slot: int, taken: np.ndarray) -> int | None:
        if state.get("set") != current:
            state.update(set=list(current), C=covariance(blocks, np.array(current), ridge))
        C_out = _remove(state["C"], blocks[current[slot]])
        gain = _i_gains(blocks, C_out, M)
        gain[taken] = -np.inf
        best = int(np.argmax(gain))
        after = float(np.sum(M * C_out)) - gain[best]
        return best if after < float(np.sum(M * state["C"])) * (1 - GAIN_TOL) else None

    return _exchange(blocks.shape[0], chosen, best_swap, tick)


def prefix_rms(blocks: np.ndarray, order: list[int], ridge: float, M: np.ndarray,
               start: int) -> np.ndarray:
    """Predicted RMS √trace(M·C) of each prefix order[:k], k = start … len(order) (rank-updated)."""
    C = covariance(blocks, np.array(order[:start], int), ridge)
    out = [predicted_rms(C, M)]
    for k in range(start, len(order)):
        C = _add(C, blocks[order[k]])
        out.append(predicted_rms(C, M))
    return np.array(out)
