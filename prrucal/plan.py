"""Measurement planning (``prrucal plan``): D-optimal calibration poses and spread validation poses.

Candidates are sampled in the feasible workspace (robot limits, actuator stroke, U-joint
limits, conditioning: ``inverse(...).ok``). The calibration set maximises the observability
index O1 = (Π σ_i)^(1/L) / √m of the scaled identification matrix — the same columns, scaling
and structurally identifiable set that ``identify`` uses; σ_i are its L singular values and m
the number of poses (Sun & Hollerbach's O1, i.e. D-optimality). Selection is greedy on
log det(ΦᵀΦ + ridge·I) followed by a Fedorov-style exchange pass. Validation poses are a
farthest-point (maximin) selection in normalised (z, α, β) among the remaining candidates.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pandas as pd

from . import error_model as em
from . import identifiability as idf
from . import kinematics as kin
from .errors import PrrucalError
from .robot import Robot

Progress = Callable[[int, int], None]

POOL_SIZE = 2000
"""Random feasible candidates (in addition to the box grid)."""
GRID_LEVELS = 5
"""Levels per axis of the (z, α, β) box grid added to the pool (corners, edges, faces)."""
RANDOM_SETS = 20
"""Random feasible sets the chosen set is compared with."""
EXCHANGE_PASSES = 3
"""At most this many exchange sweeps over the chosen set."""
RIDGE = 1e-10
"""Ridge of the information matrix, relative to the mean information of one pose."""
GAIN_TOL = 1e-9
"""A swap must raise log det by more than this to be accepted."""
REFRESH = 8
"""Greedy steps between exact recomputations of the rank-updated scores."""
SINGULAR = 1e-7
"""A set whose σ_min / σ_max is below this counts as rank deficient (O1 = 0, cond = inf)."""


@dataclass
class PlanReport:
    """How good the planned calibration set is, next to random feasible sets of the same size."""

    kind: str
    count: int
    validation: int
    parameters: int
    """L: structurally identifiable unknowns of the model (columns of the index)."""
    candidates: int
    """Feasible candidate poses the sets were chosen from."""
    index: float
    """O1 of the chosen calibration set."""
    random_index_mean: float
    random_index_max: float
    condition: float
    """Condition number of the chosen set's scaled identification matrix."""
    random_condition_median: float
    full_rank_count: int
    """Smallest N (greedy order) whose poses give the model full rank."""
    rank: int
    swaps: int
    """Poses replaced by the exchange pass."""
    seed: int


@dataclass
class _Problem:
    """Per-candidate blocks of the scaled identification matrix over the identifiable columns."""

    zab: np.ndarray
    """(n,3) z (mm), α, β (rad)."""
    blocks: np.ndarray
    """(n, 3K, L) rows of Φ_s for each candidate pose."""


def _registration(robot: Robot, registration: bool | None) -> bool:
    """Whether the tracker registration is identified (fewer than 3 base references)."""
    return len(robot.base_references) < 3 if registration is None else bool(registration)


def _blocks(robot: Robot, zab: np.ndarray, kind: str, registration: bool,
            ) -> tuple[np.ndarray, np.ndarray]:
    """Scaled Φ blocks (n, 3K, L) at reachable poses zab and the reachability mask (n,)."""
    model = kin.Model.nominal(robot)
    idx = idf.candidate_parameters(model, kind)
    scale = idf.column_scale(model, idx, registration)
    sel = idf.structural_identifiability(robot, kind, registration).identified
    ik = kin.inverse(model, *np.asarray(zab, float).T)
    ok = ik.ok
    n_rows = 3 * len(robot.targets)
    if not ok.any():
        return np.zeros((0, n_rows, sel.size)), ok
    M = em.platform_error_matrix(model, ik.coords[ok], ik.joints[ok])
    positions = em.target_positions(kin.pose_matrix(ik.coords[ok]), robot.target_array)
    J = idf.scaled_columns(em.target_error_matrix(M, positions), positions, idx, scale,
                           registration)[..., sel]
    return J.reshape(J.shape[0], n_rows, sel.size), ok


def _compress(blocks: np.ndarray) -> np.ndarray:
    """Equivalent blocks with fewer rows: S·Vᵀ of each block's SVD, null rows dropped."""
    _, s, Vt = np.linalg.svd(blocks, full_matrices=False)
    keep = max(int(np.max(np.sum(s > 1e-12 * s[:, :1], axis=1))), 1)
    return s[:, :keep, None] * Vt[:, :keep]


def _box(robot: Robot) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper corner of the (z, α, β) box."""
    lo = np.array([robot.z_limits[0], -robot.tilt, -robot.tilt])
    hi = np.array([robot.z_limits[1], robot.tilt, robot.tilt])
    return lo, hi


def _grid(robot: Robot) -> np.ndarray:
    """The (z, α, β) box grid: corners, edges, faces and interior at GRID_LEVELS per axis."""
    lo, hi = _box(robot)
    levels = np.linspace(0.0, 1.0, GRID_LEVELS)
    grid = np.stack(np.meshgrid(levels, levels, levels, indexing="ij"), -1).reshape(-1, 3)
    return lo + (hi - lo) * grid


def _candidates(robot: Robot, kind: str, registration: bool, rng: np.random.Generator,
                pool: int) -> _Problem:
    """Feasible candidates: the box grid plus uniform random poses until ``pool`` are reachable."""
    lo, hi = _box(robot)
    grid_blocks, ok = _blocks(robot, _grid(robot), kind, registration)
    zab, blocks, found = [_grid(robot)[ok]], [grid_blocks], 0
    for _ in range(20):
        raw = lo + (hi - lo) * rng.uniform(size=(pool, 3))
        b, ok = _blocks(robot, raw, kind, registration)
        zab.append(raw[ok][:pool - found])
        blocks.append(b[:pool - found])
        found += zab[-1].shape[0]
        if found >= pool:
            break
    zab_all = np.vstack(zab)
    if zab_all.shape[0] == 0:
        raise PrrucalError("no reachable pose in the workspace limits (z, tilt, actuator "
                           "stroke, U-joint and conditioning limits); check robot.yaml")
    return _Problem(zab_all, _compress(np.concatenate(blocks)))


def _ridge(problem: _Problem) -> float:
    """Ridge of the information matrix: RIDGE × the mean per-parameter information of a pose."""
    L = problem.blocks.shape[2]
    return RIDGE * float(np.mean(np.sum(problem.blocks**2, axis=(1, 2)))) / L


def _info(blocks: np.ndarray, chosen: np.ndarray, ridge: float) -> np.ndarray:
    """ΦᵀΦ + ridge·I of the chosen candidates."""
    B = blocks[chosen].reshape(-1, blocks.shape[2])
    return B.T @ B + ridge * np.eye(blocks.shape[2])


def _whiten(blocks: np.ndarray, A: np.ndarray) -> np.ndarray:
    """P_c = B_c·C⁻ᵀ for every candidate, with A = C·Cᵀ: P_c·P_cᵀ = B_c·A⁻¹·B_cᵀ."""
    C_inv = np.linalg.inv(np.linalg.cholesky(A))
    n, r, L = blocks.shape
    return (blocks.reshape(-1, L) @ C_inv.T).reshape(n, r, L)


def _gram(P: np.ndarray, Q: np.ndarray) -> np.ndarray:
    """P_c·Q_cᵀ for every candidate (n, r, r)."""
    return P @ Q.transpose(0, 2, 1)


def _greedy(problem: _Problem, steps: int, ridge: float, start: list[int] | None = None,
            tick: Callable[[], None] | None = None) -> list[int]:
    """Add, one at a time, the candidate with the largest log det(I + G_c), G_c = B_c·A⁻¹·B_cᵀ.

    That is the increase of log det(A), A = ΦᵀΦ + ridge·I, when candidate c is added. After
    adding s, G_c ← G_c − X_c·(I + G_s)⁻¹·X_cᵀ with X_c = B_c·A⁻¹·B_sᵀ (Woodbury); G is
    recomputed from scratch every REFRESH steps to keep rounding from accumulating.
    """
    blocks = problem.blocks
    chosen = list(start or [])
    taken = np.zeros(blocks.shape[0], bool)
    taken[chosen] = True
    eye = np.eye(blocks.shape[1])
    A = _info(blocks, np.array(chosen, int), ridge)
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


def _cross(blocks: np.ndarray, W: np.ndarray) -> np.ndarray:
    """B_c·W for every candidate (n, r, W.shape[1])."""
    n, r, L = blocks.shape
    return (blocks.reshape(-1, L) @ W).reshape(n, r, W.shape[1])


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


def _exchange(problem: _Problem, chosen: list[int], ridge: float,
              tick: Callable[[], None] | None = None) -> tuple[list[int], int]:
    """Fedorov-style exchange: replace each chosen pose by the best unchosen one if it helps."""
    chosen = list(chosen)
    blocks = problem.blocks
    taken = np.zeros(blocks.shape[0], bool)
    taken[chosen] = True
    swaps, sweeps = 0, 0
    P = _whiten(blocks, _info(blocks, np.array(chosen), ridge))
    G = _gram(P, P)
    for sweeps in range(1, EXCHANGE_PASSES + 1):  # noqa: B007
        improved = False
        for slot in range(len(chosen)):
            gain = _swap_gains(P, G, chosen[slot])
            gain[taken] = -np.inf
            best = int(np.argmax(gain))
            if gain[best] > GAIN_TOL:
                taken[chosen[slot]], taken[best] = False, True
                chosen[slot] = best
                swaps, improved = swaps + 1, True
                P = _whiten(blocks, _info(blocks, np.array(chosen), ridge))
                G = _gram(P, P)
            if tick:
                tick()
        if not improved:
            break
    if tick:
        for _ in range((EXCHANGE_PASSES - sweeps) * len(chosen)):
            tick()
    return chosen, swaps


def _singular_values(blocks: np.ndarray) -> np.ndarray:
    """Singular values of the stacked blocks (L,), zeros where the set has fewer rows."""
    L = blocks.shape[2]
    s = np.linalg.svd(blocks.reshape(-1, L), compute_uv=False)
    return np.concatenate([s, np.zeros(L - s.size)])


def _gram_singular_values(blocks: np.ndarray) -> np.ndarray:
    """Singular values from the L×L Gram matrix (fast; fine for condition numbers ≲ 1e7)."""
    B = blocks.reshape(-1, blocks.shape[2])
    return np.sqrt(np.clip(np.linalg.eigvalsh(B.T @ B), 0.0, None))[::-1]


def _index(s: np.ndarray, poses: int) -> float:
    """O1 = (Π σ_i)^(1/L) / √m from singular values s, m poses (0 when rank deficient)."""
    if s[-1] <= SINGULAR * s[0]:
        return 0.0
    return float(np.exp(np.mean(np.log(s))) / np.sqrt(poses))


def _condition(s: np.ndarray) -> float:
    """σ_max / σ_min (inf when rank deficient)."""
    return float(s[0] / s[-1]) if s[-1] > SINGULAR * s[0] else float("inf")


def _full_rank(blocks: np.ndarray) -> bool:
    """Whether identify would accept these poses (every identifiable pivot kept)."""
    L = blocks.shape[2]
    if blocks.shape[0] * blocks.shape[1] < L:
        return False
    return idf.analyse(blocks.reshape(-1, L), idf.DATA_RANK_TOL).rank == L


def _full_rank_count(problem: _Problem, order: list[int], start: int = 0) -> int | None:
    """Smallest prefix of ``order`` (longer than ``start``) that reaches full rank, or None."""
    rows_per_pose, L = problem.blocks.shape[1:]
    for k in range(max(start + 1, -(-L // rows_per_pose)), len(order) + 1):
        if _full_rank(problem.blocks[np.array(order[:k])]):
            return k
    return None


def _needed(problem: _Problem, order: list[int], ridge: float) -> int:
    """Full-rank count of the greedy order, extending the order as far as needed."""
    found = _full_rank_count(problem, order)
    chunk = max(5, len(order))
    while found is None and len(order) < problem.blocks.shape[0]:
        start = len(order)
        order = _greedy(problem, chunk, ridge, order)
        found = _full_rank_count(problem, order, start)
    if found is None:
        raise PrrucalError("no set of feasible poses makes the model fully identifiable; "
                           "widen the workspace limits or add targets")
    return found


def _normalised(robot: Robot, zab: np.ndarray) -> np.ndarray:
    """(z, α, β) mapped to [−1, 1]³ by the box limits."""
    lo, hi = _box(robot)
    return 2.0 * (zab - lo) / (hi - lo) - 1.0


def _spread(robot: Robot, zab: np.ndarray, free: np.ndarray, count: int) -> list[int]:
    """Farthest-point selection of ``count`` of the ``free`` candidates, from the centre out."""
    u = _normalised(robot, zab)
    avail = np.flatnonzero(free)
    if count <= 0:
        return []
    first = avail[int(np.argmin(np.sum(u[avail] ** 2, axis=1)))]
    out = [int(first)]
    dist = np.linalg.norm(u[avail] - u[first], axis=1)
    for _ in range(count - 1):
        k = int(np.argmax(dist))
        out.append(int(avail[k]))
        dist = np.minimum(dist, np.linalg.norm(u[avail] - u[avail[k]], axis=1))
    return out


def _random_sets(problem: _Problem, count: int, rng: np.random.Generator,
                 tick: Callable[[], None] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """O1 and condition number of RANDOM_SETS random feasible sets of ``count`` poses."""
    index, cond = np.zeros(RANDOM_SETS), np.zeros(RANDOM_SETS)
    for j in range(RANDOM_SETS):
        pick = rng.choice(problem.blocks.shape[0], count, replace=False)
        s = _gram_singular_values(problem.blocks[pick])
        index[j], cond[j] = _index(s, count), _condition(s)
        if tick:
            tick()
    return index, cond


def _table(zab: np.ndarray, chosen: list[int], validation: list[int]) -> pd.DataFrame:
    """``pose_id,z,alpha,beta,set`` (mm, degrees)."""
    width = max(3, len(str(max(len(chosen), len(validation)))))
    ids = [f"C{k + 1:0{width}d}" for k in range(len(chosen))] + \
          [f"V{k + 1:0{width}d}" for k in range(len(validation))]
    rows = zab[np.array(chosen + validation, int)]
    return pd.DataFrame({
        "pose_id": ids, "z": rows[:, 0], "alpha": np.degrees(rows[:, 1]),
        "beta": np.degrees(rows[:, 2]),
        "set": ["calibration"] * len(chosen) + ["validation"] * len(validation)})


def _check_counts(count: int, validation: int, kind: str) -> None:
    if kind not in idf.MODELS:
        raise PrrucalError(f"unknown model '{kind}' (choose {' or '.join(idf.MODELS)})")
    if count < 1:
        raise PrrucalError(f"the number of calibration poses must be at least 1, got {count}")
    if validation < 0:
        raise PrrucalError(f"the number of validation poses must be ≥ 0, got {validation}")


def plan_poses(robot: Robot, count: int, validation: int = 0, kind: str = "complete",
               seed: int = 0, progress: Progress | None = None, pool: int = POOL_SIZE,
               registration: bool | None = None) -> tuple[pd.DataFrame, PlanReport]:
    """Plan ``count`` D-optimal calibration poses and ``validation`` spread validation poses.

    ``registration`` (default: robot has fewer than 3 base references) adds the tracker
    registration to the unknowns, as ``identify`` does. Raises :class:`PrrucalError` when
    ``count`` is below the number of poses the model needs for full rank.
    """
    _check_counts(count, validation, kind)
    reg = _registration(robot, registration)
    rng = np.random.default_rng(seed)
    problem = _candidates(robot, kind, reg, rng, pool)
    n = problem.blocks.shape[0]
    if count + validation > n:
        raise PrrucalError(f"{count} + {validation} poses requested but only {n} feasible "
                           f"candidates; lower the counts")
    total = count + EXCHANGE_PASSES * count + RANDOM_SETS + 1
    done = [0]

    def tick() -> None:
        done[0] += 1
        if progress:
            progress(done[0], total)

    ridge = _ridge(problem)
    order = _greedy(problem, count, ridge, tick=tick)
    needed = _needed(problem, order, ridge)
    if count < needed:
        raise PrrucalError(f"the {kind} model needs at least {needed} calibration poses for "
                           f"full rank; {count} requested")
    chosen, swaps = _exchange(problem, order, ridge, tick)
    free = np.ones(n, bool)
    free[chosen] = False
    spread = _spread(robot, problem.zab, free, validation)
    rnd_index, rnd_cond = _random_sets(problem, count, rng, tick)
    sel = problem.blocks[np.array(chosen)]
    sv = _singular_values(sel)
    report = PlanReport(
        kind=kind, count=count, validation=validation, parameters=problem.blocks.shape[2],
        candidates=n, index=_index(sv, count), random_index_mean=float(rnd_index.mean()),
        random_index_max=float(rnd_index.max()), condition=_condition(sv),
        random_condition_median=float(np.median(rnd_cond)), full_rank_count=needed,
        rank=idf.analyse(sel.reshape(-1, sel.shape[2]), idf.DATA_RANK_TOL).rank,
        swaps=swaps, seed=seed)
    tick()
    return _table(problem.zab, chosen, spread), report


def _set_spectrum(robot: Robot, zab: np.ndarray, kind: str,
                  registration: bool | None) -> np.ndarray:
    """Singular values of the scaled identification matrix of poses zab (N,3)."""
    zab = np.atleast_2d(np.asarray(zab, float))
    if zab.ndim != 2 or zab.shape[1] != 3 or zab.shape[0] == 0:
        raise PrrucalError(f"poses must be an (N, 3) array of z, α, β; got shape {zab.shape}")
    if kind not in idf.MODELS:
        raise PrrucalError(f"unknown model '{kind}' (choose {' or '.join(idf.MODELS)})")
    blocks, ok = _blocks(robot, zab, kind, _registration(robot, registration))
    if not ok.all():
        raise PrrucalError(f"{int((~ok).sum())} of {ok.size} poses are not reachable "
                           f"(first: pose {int(np.flatnonzero(~ok)[0]) + 1})")
    return _singular_values(blocks)


def observability(robot: Robot, zab: np.ndarray, kind: str = "complete",
                  registration: bool | None = None) -> float:
    """O1 of a pose set zab (N,3): z (mm), α, β (rad); 0 when the set is rank deficient."""
    zab = np.atleast_2d(np.asarray(zab, float))
    return _index(_set_spectrum(robot, zab, kind, registration), zab.shape[0])


def condition(robot: Robot, zab: np.ndarray, kind: str = "complete",
              registration: bool | None = None) -> float:
    """Condition number of the scaled identification matrix of a pose set zab (N,3)."""
    return _condition(_set_spectrum(robot, zab, kind, registration))
