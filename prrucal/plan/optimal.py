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
REFRESH updates (D: after each accepted swap), so rounding does not accumulate. The exchange
bounds every candidate's gain from the current set's scores and evaluates it exactly only
where the bound can beat the best one (_best_bounded): the same choice as evaluating all.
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
"""Rank updates (greedy steps; two per accepted I swap) between exact recomputations of the
rank-updated scores."""
BOUND_TOL = 1e-9
"""Relative slack of an upper bound against an exact gain (rounding): _best_bounded."""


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


STACK_BLOCK = 256
"""Matrices per block of :func:`_inv_spd` and :func:`_logdet_spd`: a block's (r, r, block)
arrays stay in the processor's cache (about twice as fast as the whole stack at once)."""


def _by_blocks(fn: Callable[[np.ndarray], np.ndarray], S: np.ndarray) -> np.ndarray:
    """fn of a stack (n, r, r), :data:`STACK_BLOCK` matrices at a time."""
    if S.shape[0] <= STACK_BLOCK:
        return fn(S)
    first = fn(S[:STACK_BLOCK])
    out = np.empty((S.shape[0], *first.shape[1:]))
    out[:STACK_BLOCK] = first
    for s in range(STACK_BLOCK, S.shape[0], STACK_BLOCK):
        out[s:s + STACK_BLOCK] = fn(S[s:s + STACK_BLOCK])
    return out


def _inv_spd(S: np.ndarray) -> np.ndarray:
    """S⁻¹ of a stack (n, r, r) of symmetric positive definite matrices.

    Gauss–Jordan sweeps on the pivots in turn (stable without pivoting for SPD): sweeping
    pivot k maps a_kk → −1/a_kk, a_ik → a_ik/a_kk, a_ij → a_ij − a_ik·a_kj/a_kk; after all
    of them the matrix is −S⁻¹. Vectorised over the stack ((r, r, n) layout), by blocks.
    """
    return _by_blocks(_inv_spd_block, S)


def _inv_spd_block(S: np.ndarray) -> np.ndarray:
    A = np.ascontiguousarray(S.transpose(1, 2, 0))
    outer = np.empty_like(A)
    for k in range(A.shape[0]):
        d = 1.0 / A[k, k]
        col = A[:, k] * d
        A -= np.multiply(col[:, None], A[None, k], out=outer)
        A[:, k], A[k, :], A[k, k] = col, col, -d
    return -A.transpose(2, 0, 1)


FRESH_BELOW = 1e-8
"""An information matrix whose smallest eigenvalue is below this fraction of its largest (a
set that does not yet determine every unknown: the ridge holds the rest) is ill-conditioned:
the Woodbury updates of its huge G_c would cancel, and rounding would choose the poses."""


def _ill_conditioned(A: np.ndarray) -> bool:
    """λ_min(A) < FRESH_BELOW·λ_max(A) (A symmetric)."""
    lam = np.linalg.eigvalsh(A)
    return bool(lam[0] < FRESH_BELOW * lam[-1])


def _logdet_spd(S: np.ndarray) -> np.ndarray:
    """log |det| of a stack (n, r, r) of symmetric positive (semi)definite matrices: 2·Σ log
    L_jj of their Cholesky factors, computed a column at a time over the stack ((r, r, n)
    layout, by blocks; 3× LAPACK's per-matrix slogdet on a stack of small matrices). A matrix
    that rounding has left indefinite goes to slogdet."""
    out = _by_blocks(_logdet_block, S)
    bad = ~np.isfinite(out)
    if bad.any():
        out[bad] = np.linalg.slogdet(S[bad])[1]
    return out


def _logdet_block(S: np.ndarray) -> np.ndarray:
    A = np.ascontiguousarray(S.transpose(1, 2, 0))
    L = np.zeros_like(A)
    out = np.zeros(A.shape[2])
    with np.errstate(invalid="ignore", divide="ignore"):
        for j in range(A.shape[0]):
            row = L[j, :j]
            ljj = np.sqrt(A[j, j] - np.einsum("kn,kn->n", row, row))
            L[j + 1:, j] = (A[j + 1:, j] - np.einsum("ikn,kn->in", L[j + 1:, :j], row)) / ljj
            L[j, j] = ljj
            out += np.log(ljj)
    return 2.0 * out


def _best_bounded(bound: np.ndarray, exact: Callable[[np.ndarray], np.ndarray],
                  ) -> tuple[int, float]:
    """(index, value) of the largest exact gain, given upper bounds ``bound`` (n,) of them.

    Only the candidates whose bound reaches the exact gain g of the best-bounded one (less
    BOUND_TOL of it, for rounding) can beat it: ``exact(indices)`` is evaluated on those.
    """
    top = int(np.argmax(bound))
    if bound[top] == -np.inf:  # no candidate left
        return top, -np.inf
    reach = exact(np.array([top]))[0]
    pick = np.flatnonzero(bound >= reach - BOUND_TOL * abs(reach))
    gain = exact(pick)
    k = int(np.argmax(gain))
    return int(pick[k]), float(gain[k])


# ---------------------------------------------------------------- D-optimality


def d_greedy(blocks: np.ndarray, steps: int, ridge: float, start: list[int] | None = None,
             tick: Tick = None) -> list[int]:
    """Add, one at a time, the candidate with the largest log det(I + G_c), G_c = B_c·A⁻¹·B_cᵀ.

    That is the increase of log det(A) when candidate c is added. After adding s,
    G_c ← G_c − X_c·(I + G_s)⁻¹·X_cᵀ with X_c = B_c·A⁻¹·B_sᵀ (Woodbury), except while A is
    ill-conditioned (:func:`_ill_conditioned`): G is then computed from scratch at each step.
    """
    chosen = list(start or [])
    taken = np.zeros(blocks.shape[0], bool)
    taken[chosen] = True
    eye = np.eye(blocks.shape[1])
    A = info(blocks, np.array(chosen, int), ridge)
    G = np.zeros(0)
    since = REFRESH  # rank updates since G was computed from scratch
    for _ in range(min(steps, int((~taken).sum()))):
        if since >= REFRESH:
            P = _whiten(blocks, A)
            G, since = _gram(P, P), 0
        gain = _logdet_spd(eye + G)
        gain[taken] = -np.inf
        best = int(np.argmax(gain))
        A_next = A + blocks[best].T @ blocks[best]
        if _ill_conditioned(A_next):
            since = REFRESH
        else:
            X = _cross(blocks, np.linalg.solve(A, blocks[best].T))
            G = G - (X @ np.linalg.inv(eye + X[best])) @ X.transpose(0, 2, 1)
            since += 1
        A = A_next
        chosen.append(best)
        taken[best] = True
        if tick:
            tick()
    return chosen


def d_exchange(blocks: np.ndarray, chosen: list[int], ridge: float, tick: Tick = None,
               ) -> tuple[list[int], int]:
    """Replace each chosen pose by the unchosen one that raises log det A most, if any.

    Swapping i out and c in changes log det A by log det(I − G_i) + log det(S_c + X_c·K·X_cᵀ)
    with S_c = I + G_c, X_c = B_c·A⁻¹·B_iᵀ, K = (I − G_i)⁻¹ (determinant lemma, Schur
    complement). log det(S + Y) ≤ log det S + trace(S⁻¹·Y) (log(1 + μ) ≤ μ) bounds the
    second term from the set's S_c⁻¹; exact values only where the bound can win
    (_best_bounded). The set's G is recomputed after each accepted swap.
    """
    state: dict = {}
    eye = np.eye(blocks.shape[1])

    def best_swap(current: list[int], slot: int, taken: np.ndarray) -> int | None:
        if state.get("set") != current:
            P = _whiten(blocks, info(blocks, np.array(current), ridge))
            S = eye + _gram(P, P)
            state.update(set=list(current), P=P, S=S, S_inv=_inv_spd(S),
                         base=_logdet_spd(S))
        P, S, i = state["P"], state["S"], current[slot]
        D = 2.0 * eye - S[i]  # I − G_i
        X = _cross(P, P[i].T)
        XK = X @ np.linalg.inv(D)
        bound = state["base"] + np.einsum("nij,nij->n", state["S_inv"] @ XK, X)
        bound[taken] = -np.inf
        best, gain = _best_bounded(bound, lambda c: np.linalg.slogdet(
            S[c] + XK[c] @ X[c].transpose(0, 2, 1))[1])
        return best if np.linalg.slogdet(D)[1] + gain > GAIN_TOL else None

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
#
# For a set with covariance C, every candidate c keeps G_c = B_c·C·B_cᵀ and
# H_c = B_c·C·M·C·B_cᵀ (n, r, r); adding c lowers trace(M·C) by trace((I + G_c)⁻¹·H_c).
# A change C' = C − V·K·Vᵀ (V = C·B_sᵀ: K = (I + G_s)⁻¹ adds s, K = −(I − G_s)⁻¹ removes it)
# updates them with one thin product B·[V, C·M·V − ½·V·K·Z] (Z = Vᵀ·M·V, 2r columns) instead
# of B·C and B·C·M (L columns each).


def _i_state(blocks: np.ndarray, A: np.ndarray, M: np.ndarray,
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(G, H, C = A⁻¹) of a set with information A, from scratch.

    W with Wᵀ·A·W = I and Wᵀ·M·W = diag(λ) (A = L·Lᵀ, L⁻¹·M·L⁻ᵀ = U·diag(λ)·Uᵀ,
    W = L⁻ᵀ·U): C = W·Wᵀ and C·M·C = W·diag(λ)·Wᵀ, so with P_c = B_c·W, G_c = P_c·P_cᵀ
    and H_c = P_c·diag(λ)·P_cᵀ (one product B·W for all candidates).
    """
    L_inv = np.linalg.inv(np.linalg.cholesky(A))
    lam, U = np.linalg.eigh(L_inv @ M @ L_inv.T)
    W = L_inv.T @ U
    P = _cross(blocks, W)
    Pt = P.transpose(0, 2, 1)
    return P @ Pt, (P * lam) @ Pt, W @ W.T


def _i_change(blocks: np.ndarray, C: np.ndarray, M: np.ndarray, s: int, sign: float,
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(V, K, X = B·V, E = X·K, T = B·(C·M·V − ½·V·K·Z)) of adding (sign 1) or removing
    (sign −1) candidate s: C' = C − V·K·Vᵀ, V = C·B_sᵀ, K = sign·(I + sign·G_s)⁻¹."""
    V = C @ blocks[s].T
    MV = M @ V
    K = sign * np.linalg.inv(np.eye(V.shape[1]) + sign * (blocks[s] @ V))
    r = V.shape[1]
    XT = _cross(blocks, np.hstack([V, C @ MV - 0.5 * V @ K @ (V.T @ MV)]))
    X = XT[..., :r]
    return V, K, X, X @ K, XT[..., r:]


def _i_update(G: np.ndarray, H: np.ndarray, X: np.ndarray, E: np.ndarray, T: np.ndarray,
              ) -> tuple[np.ndarray, np.ndarray]:
    """G' = G − E·Xᵀ and H' = H − E·Tᵀ − T·Eᵀ after C' = C − V·K·Vᵀ (X, E, T of _i_change).

    B_c·C' = B_c·C − X_c·K·Vᵀ, so G'_c = G_c − X_c·K·X_cᵀ and, with Y_c = B_c·C·M·V,
    H'_c = H_c − E_c·Y_cᵀ − Y_c·E_cᵀ + E_c·Z·E_cᵀ, which is the form given (T = Y − ½·E·Z).
    """
    F = E @ T.transpose(0, 2, 1)
    return G - E @ X.transpose(0, 2, 1), H - F - F.transpose(0, 2, 1)


def _i_gains(G: np.ndarray, H: np.ndarray) -> np.ndarray:
    """Decrease of trace(M·C) when each candidate c is added (n,): trace((I + G_c)⁻¹·H_c).

    C' = C − Q_cᵀ·(I + G_c)⁻¹·Q_c with Q_c = B_c·C, so trace(M·C') = trace(M·C) −
    trace((I + G_c)⁻¹·Q_c·M·Q_cᵀ) and Q_c·M·Q_cᵀ = H_c.
    """
    return np.einsum("nij,nij->n", _inv_spd(G + np.eye(G.shape[1])), H)


def _add(C: np.ndarray, B: np.ndarray) -> np.ndarray:
    """(A + BᵀB)⁻¹ from C = A⁻¹ (Woodbury)."""
    Q = B @ C
    return C - Q.T @ np.linalg.solve(np.eye(B.shape[0]) + Q @ B.T, Q)


def i_greedy(blocks: np.ndarray, steps: int, ridge: float, M: np.ndarray,
             start: list[int], tick: Tick = None) -> list[int]:
    """Add, one at a time, the candidate that lowers trace(M·C) most.

    ``start`` must already be of full rank (C is then well defined). G, H and C are
    rank-updated (_i_update) and recomputed from scratch every REFRESH steps.
    """
    chosen = list(start)
    taken = np.zeros(blocks.shape[0], bool)
    taken[chosen] = True
    for step in range(min(steps, int((~taken).sum()))):
        if step % REFRESH == 0:
            G, H, C = _i_state(blocks, info(blocks, np.array(chosen, int), ridge), M)
        gain = _i_gains(G, H)
        gain[taken] = -np.inf
        best = int(np.argmax(gain))
        V, K, X, E, T = _i_change(blocks, C, M, best, 1.0)
        G, H = _i_update(G, H, X, E, T)
        C = C - V @ K @ V.T
        chosen.append(best)
        taken[best] = True
        if tick:
            tick()
    return chosen


def i_exchange(blocks: np.ndarray, chosen: list[int], ridge: float, M: np.ndarray,
               tick: Tick = None) -> tuple[list[int], int]:
    """Replace each chosen pose by the unchosen one that lowers trace(M·C) most, if any.

    Removing i raises trace(M·C) by trace((I − G_i)⁻¹·H_i) and turns G, H into G°, H°
    (_i_update). As G° ⪰ G, trace((I + G°_c)⁻¹·H°_c) ≤ trace((I + G_c)⁻¹·H°_c), a bound
    for every candidate from the current set's (I + G_c)⁻¹; exact gains only where it can
    win (_best_bounded). An accepted swap rank-updates the set's G, H and C (removal, then
    addition); they are recomputed from scratch after REFRESH such updates.
    """
    state: dict = {"set": None}

    def settle(current: list[int], G: np.ndarray, H: np.ndarray, C: np.ndarray,
               updates: int) -> None:
        S_inv = np.ascontiguousarray(_inv_spd(G + np.eye(G.shape[1])))
        state.update(set=list(current), G=G, H=H, C=C, trace=float(np.sum(M * C)),
                     updates=updates, S_inv=S_inv, gain=np.einsum("nij,nij->n", S_inv, H))

    def best_swap(current: list[int], slot: int, taken: np.ndarray) -> int | None:
        if state["set"] != current:
            settle(current, *_i_state(blocks, info(blocks, np.array(current), ridge), M), 0)
        G, H, S_inv, i = state["G"], state["H"], state["S_inv"], current[slot]
        V, K, X, E, T = _i_change(blocks, state["C"], M, i, -1.0)
        # trace(S⁻¹·H°) = trace(S⁻¹·H) − 2·⟨S⁻¹·E, T⟩ (H° = H − E·Tᵀ − T·Eᵀ)
        bound = state["gain"] - 2.0 * np.einsum("nij,nij->n", S_inv @ E, T)
        bound[taken] = -np.inf
        best, gain = _best_bounded(bound, lambda c: _i_gains(*_i_update(
            G[c], H[c], X[c], E[c], T[c])))
        loss = -float(np.sum(K * H[i]))  # trace((I − G_i)⁻¹·H_i), K = −(I − G_i)⁻¹
        if loss - gain >= -state["trace"] * GAIN_TOL:
            return None
        if state["updates"] + 2 > REFRESH:
            state["set"] = None  # recomputed at the next call
            return best
        G, H = _i_update(G, H, X, E, T)
        C = state["C"] - V @ K @ V.T
        V, K, X, E, T = _i_change(blocks, C, M, best, 1.0)
        settle([best if k == slot else c for k, c in enumerate(current)], *_i_update(
            G, H, X, E, T), C - V @ K @ V.T, state["updates"] + 2)
        return best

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
