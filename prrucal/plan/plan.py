"""Measurement planning (``prrucal plan``): optimal calibration poses the tracker can measure.

Candidates are sampled in the feasible workspace (robot limits, actuator stroke, U-joint
limits, conditioning: ``inverse(...).ok``). At each candidate the nominal pose (parasitic
motion included) decides which targets the tracker sees (:mod:`prrucal.measurement.visibility`);
only
those rows count, and a candidate that sees none is dropped. The rows are those of the scaled
identification matrix ``identify`` uses (same columns, scaling and structurally identifiable
set), whitened by the noise model, so C = (ΦᵀΦ)⁻¹ is the covariance of the unknowns. As in
``identify``, the system also has the rows every pose set shares: with base references the
six registration terms REG.* are nuisance unknowns fixed by the base references' rows (their
noise is the base-frame uncertainty), and with a prior (robot.yaml ``tolerances``, as the
``identify`` command uses them) one row per parameter. The predicted figure, and the
I-criterion, is what ``validate`` measures: the targets' error in {A} as the base references
define it (through the calibration's registration when there are none).

Two criteria (:mod:`prrucal.plan.optimal`): D-optimality (log det ΦᵀΦ; Sun & Hollerbach's
O1 = (Π σ_i)^(1/L)/√m of the scaled matrix) and I-optimality (the predicted workspace RMS
√trace(M·C), M = mean J_wᵀJ_w of the target rows over workspace poses; D-optimal up to full
rank, then greedy and exchange on the RMS). Validation poses are a farthest-point (maximin)
selection in normalised (z, α, β) among the remaining candidates; repeated poses (ISO 9283)
are a few more spread ones, visited in changing order.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from ..errors import PrrucalError
from ..fit import identifiability as idf
from ..fit import uncertainty as unc
from ..measurement.tables import Columns
from ..measurement.visibility import acceptance_angles, nest_angles, normals_array, visible_targets
from ..model import kinematics as kin
from ..model.robot import Robot
from . import design as ds
from . import optimal as opt
from . import probes as pr

if TYPE_CHECKING:
    import pandas as pd

Progress = Callable[[int, int], None]
Noise = unc.Noise

CRITERIA = ("d", "i")
"""D-optimal (log det) or I-optimal (predicted workspace RMS)."""
POOL_SIZE = 2000
"""Random feasible candidates (in addition to the box grid)."""
GRID_LEVELS = 5
"""Levels per axis of the (z, α, β) box grid added to the pool (corners, edges, faces)."""
RANDOM_SETS = 20
"""Random feasible sets the chosen set is compared with."""
RIDGE = 1e-10
"""Ridge of the information matrix, relative to the mean information of one pose."""
SINGULAR = 1e-7
"""A set whose σ_min / σ_max is below this counts as rank deficient (O1 = 0, cond = inf)."""
MAX_POSES = 200
"""``--accuracy`` looks for N up to this many calibration poses."""
CHUNK = 10
"""``--accuracy`` extends the greedy order by this many poses at a time."""
EDGE_MARGIN = np.radians(1.0)
"""Candidates where a nest axis is within this of the acceptance cone's edge are skipped: a
small geometric error of the real machine (or of the nest) would decide whether it is seen."""
REPEAT_POSES = 5
"""Distinct poses visited repeatedly by ``repeat`` (ISO 9283 uses five)."""


@dataclass
class PlanReport:
    """How good the planned calibration set is, next to random feasible sets of the same size."""

    kind: str
    criterion: str
    count: int
    validation: int
    repeat: int
    """Visits of each repeated pose (0: none)."""
    parameters: int
    """L: structurally identifiable unknowns of the model (columns of the index)."""
    candidates: int
    """Feasible candidate poses (at least one target visible) the sets were chosen from."""
    reachable: int
    """Reachable candidate poses sampled, before visibility."""
    visible: dict[str, int]
    """Per target: of the ``reachable`` candidates, how many see it."""
    index: float
    """O1 of the chosen calibration set."""
    random_index_mean: float
    random_index_max: float
    condition: float
    """Condition number of the chosen set's scaled identification matrix."""
    random_condition_median: float
    predicted_rms: float
    """Predicted held-out target RMS over the workspace (mm) of the chosen set, what validate
    measures (the criterion of ``accuracy``): in {A} as the base references define it, their
    noise included; without base references through the calibration's registration."""
    predicted_p95: float
    """95th percentile of the same points' predicted 3-D 1-sigma (mm)."""
    predicted_tracker_rms: float | None
    """The RMS through the calibration's registration (the base-frame error cancels: only
    in a check without moving the tracker or re-measuring the base); None: no base references."""
    random_rms_median: float
    noise: str
    """The noise model the prediction assumes."""
    full_rank_count: int
    """Smallest N (greedy order) whose poses give the model full rank."""
    rank: int
    swaps: int
    """Poses replaced by the exchange pass."""
    seed: int
    accuracy: float | None = None
    """Requested predicted RMS (mm), when the count was chosen for it."""
    curve: list[tuple[int, float]] = field(default_factory=list)
    """(N, predicted RMS mm) along the greedy order, with ``accuracy``."""


@dataclass
class _Problem:
    """Per-candidate blocks of the whitened, scaled identification matrix (visible rows)."""

    zab: np.ndarray
    """(n,3) z (mm), α, β (rad)."""
    blocks: np.ndarray
    """(n, r, L) rows of Φ for each candidate pose, compressed (same Gram matrix)."""
    visible: np.ndarray
    """(n, K) targets the tracker sees."""
    reachable: int
    visible_counts: np.ndarray
    """(K,) candidates (reachable, before dropping the blind ones) that see each target."""
    workspace: np.ndarray
    """M (L, L): mean J_wᵀ J_w of the scaled target rows over workspace poses (mm² per unit²)."""
    workspace_rows: np.ndarray
    """J_w (P, 3, L): the unscaled target rows over the workspace poses, through the
    registration (design.workspace_rows)."""
    names: list[str]
    """The L unknowns."""
    unit: float
    """Typical noise σ per coordinate (mm): whitened rows × unit ≈ the scaled rows."""
    ridge: np.ndarray
    """(L, L) information every set has: base-reference rows, prior, a tiny ridge."""
    base_rows: np.ndarray
    """(r0, L) whitened rows of the base references (none without them): with ``blocks``
    they decide the rank."""
    n_par: int
    """Leading columns that are parameters (the rest: REG.* nuisance unknowns)."""
    data_ridge: np.ndarray
    """``ridge`` without the prior: the information of the shared data rows only."""


def _registration(robot: Robot, registration: bool | None) -> bool:
    """Whether the tracker registration is identified (fewer than 3 base references)."""
    return len(robot.base_references) < 3 if registration is None else bool(registration)


def _box(robot: Robot) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper corner of the (z, α, β) box: the limits less the workspace margin
    (uncertainty.workspace_margin), so the real machine stays inside them."""
    dz, dt = unc.workspace_margin(robot)
    dz = min(dz, 0.25 * (robot.z_limits[1] - robot.z_limits[0]))
    tilt = max(robot.tilt - dt, 0.5 * robot.tilt)
    lo = np.array([robot.z_limits[0] + dz, -tilt, -tilt])
    hi = np.array([robot.z_limits[1] - dz, tilt, tilt])
    return lo, hi


def _grid(robot: Robot) -> np.ndarray:
    """The (z, α, β) box grid: corners, edges, faces and interior at GRID_LEVELS per axis."""
    lo, hi = _box(robot)
    levels = np.linspace(0.0, 1.0, GRID_LEVELS)
    grid = np.stack(np.meshgrid(levels, levels, levels, indexing="ij"), -1).reshape(-1, 3)
    return lo + (hi - lo) * grid


def _solved(model: kin.Model, zab: np.ndarray, limit: int | None = None,
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The first ``limit`` (all: None) reachable poses of zab (n, 3), with their IK
    coordinates (n, 6) and joints (n, 3, 5)."""
    ik = kin.inverse(model, *zab.T)
    ok = np.flatnonzero(ik.ok)[:limit]
    return zab[ok], ik.coords[ok], ik.joints[ok]


def _sample(robot: Robot, rng: np.random.Generator, pool: int,
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The box grid plus uniform random poses, until ``pool`` random ones are reachable
    (as :func:`_solved`)."""
    lo, hi = _box(robot)
    model = kin.Model.nominal(robot)
    out, found = [_solved(model, _grid(robot))], 0
    for _ in range(20):
        out.append(_solved(model, lo + (hi - lo) * rng.uniform(size=(pool, 3)), pool - found))
        found += out[-1][0].shape[0]
        if found >= pool:
            break
    zab, coords, joints = (np.concatenate(part) for part in zip(*out))
    return zab, coords, joints


def _clear_of_edge(robot: Robot, T: np.ndarray) -> np.ndarray:
    """(n,) no nest axis within EDGE_MARGIN of the acceptance angle at the poses T (n, 4, 4)."""
    tr, acceptance = robot.tracker, acceptance_angles(robot)
    if tr is None or tr.position is None or acceptance is None:
        return np.ones(T.shape[0], bool)
    angle = nest_angles(T[:, :3, :3], T[:, :3, 3], robot.target_array, normals_array(robot),
                        tr.position)
    near = np.abs(np.nan_to_num(angle - acceptance, nan=np.inf)) < EDGE_MARGIN
    return ~near.any(axis=1)



def _candidates(robot: Robot, kind: str, registration: bool, noise: Noise,
                rng: np.random.Generator, pool: int, prior: idf.Sizes | None,
                base_noise: Noise) -> _Problem:
    """Feasible candidates that see at least one target, with their visible rows (the base
    references' whitened by ``base_noise``)."""
    zab, coords, joints = _sample(robot, rng, pool)
    if zab.shape[0] == 0:
        raise PrrucalError("no reachable pose in the workspace limits (z, tilt, actuator "
                           "stroke, U-joint and conditioning limits); check robot.yaml")
    J, positions, T = ds.pose_rows(robot, coords, joints, kind, registration)
    seen = visible_targets(robot, T)
    keep = seen.any(axis=1) & _clear_of_edge(robot, T)
    if not keep.any():
        raise PrrucalError("the tracker sees no target at any reachable pose (clear of the "
                           "acceptance cone's edge); check tracker.position, "
                           "tracker.acceptance_angle and the targets' normals")
    W, unit = ds.whitened(robot, J[keep], positions[keep], noise)
    W = (W * seen[keep][..., None, None]).reshape(W.shape[0], -1, W.shape[-1])
    if robot.probes:
        W = pr.with_orientation_rows(robot, W, seen[keep], coords[keep], joints[keep], kind,
                                     registration, noise)
    blocks = ds.compress(W)
    base_rows, weight = ds.shared(robot, kind, registration, base_noise, prior)
    L = blocks.shape[2]
    ridge = RIDGE * float(np.mean(np.sum(blocks**2, axis=(1, 2)))) / L
    J_w, names = ds.workspace_rows(robot, kind, registration)
    return _Problem(zab[keep], blocks, seen[keep], zab.shape[0], seen.sum(axis=0),
                    ds.workspace(robot, kind, registration, J_w, names), J_w, names, unit,
                    base_rows.T @ base_rows + np.diag(weight) + ridge * np.eye(L), base_rows,
                    L - 6 if base_rows.size else L, base_rows.T @ base_rows + ridge * np.eye(L))





def _parameter_rows(problem: _Problem, pick: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Blocks of the picked candidates over the parameter columns only, and no shared rows:
    the matrix whose O1 and condition number the report gives (as observability does)."""
    return problem.blocks[pick][..., :problem.n_par], np.zeros((0, problem.n_par))


def _index(s: np.ndarray, poses: int, unit: float) -> float:
    """O1 = (Π σ_i)^(1/L) / √m of the scaled matrix from the whitened singular values s
    (σ_i = unit·s_i, exact for isotropic noise), m poses (0 when rank deficient)."""
    if s[-1] <= SINGULAR * s[0]:
        return 0.0
    return float(unit * np.exp(np.mean(np.log(s))) / np.sqrt(poses))


def _condition(s: np.ndarray) -> float:
    """σ_max / σ_min (inf when rank deficient)."""
    return float(s[0] / s[-1]) if s[-1] > SINGULAR * s[0] else float("inf")



def _full_rank_count(problem: _Problem, order: list[int], start: int = 0) -> int | None:
    """Smallest prefix of ``order`` (longer than ``start``) that reaches full rank, or None."""
    rows_per_pose, L = problem.blocks.shape[1:]
    for k in range(max(start + 1, -(-L // rows_per_pose)), len(order) + 1):
        if ds.full_rank(problem.blocks[np.array(order[:k])], problem.unit, problem.base_rows):
            return k
    return None


def _needed(problem: _Problem) -> tuple[int, list[int]]:
    """Full-rank count of the D-greedy order, and that order (extended CHUNK at a time, so
    the result does not depend on how many poses are asked for). The order maximises the
    data's information (no prior, which would let it leave weak directions to the prior):
    identify needs the data alone to determine every unknown."""
    order: list[int] = []
    found = None
    while found is None and len(order) < problem.blocks.shape[0]:
        start = len(order)
        order = opt.d_greedy(problem.blocks, CHUNK, problem.data_ridge, order)
        found = _full_rank_count(problem, order, start)
    if found is None:
        raise PrrucalError("no set of feasible poses makes the model fully identifiable; "
                           "widen the workspace limits, add targets or move the tracker")
    return found, order[:found]


def _greedy(problem: _Problem, criterion: str, steps: int, order: list[int], needed: int,
            tick: opt.Tick = None) -> list[int]:
    """Extend ``order`` to ``steps`` poses: D-greedy, or I-greedy past the full-rank prefix."""
    if criterion == "d" or len(order) < needed:
        return opt.d_greedy(problem.blocks, steps - len(order), problem.ridge, order, tick)
    return opt.i_greedy(problem.blocks, steps - len(order), problem.ridge, problem.workspace,
                        order, tick)


def _exchange(problem: _Problem, criterion: str, chosen: list[int], tick: opt.Tick = None,
              ) -> tuple[list[int], int]:
    if criterion == "d":
        return opt.d_exchange(problem.blocks, chosen, problem.ridge, tick)
    return opt.i_exchange(problem.blocks, chosen, problem.ridge, problem.workspace, tick)


def _rms(problem: _Problem, chosen: list[int]) -> float:
    """Predicted workspace RMS (mm) of a set of candidates."""
    return opt.predicted_rms(opt.covariance(problem.blocks, np.array(chosen, int),
                                            problem.ridge), problem.workspace)


def _select(problem: _Problem, criterion: str, count: int, tick: opt.Tick,
            ) -> tuple[list[int], int, int]:
    """(chosen, swaps, full-rank count) of ``count`` poses."""
    needed, order = _needed(problem)
    if count < needed:
        raise PrrucalError(f"the model needs at least {needed} calibration poses for full "
                           f"rank with the targets the tracker sees; {count} requested")
    for _ in range(needed if tick else 0):
        tick()
    order = _greedy(problem, criterion, count, order, needed, tick)
    chosen, swaps = _exchange(problem, criterion, order, tick)
    if not ds.full_rank(problem.blocks[np.array(chosen)], problem.unit, problem.base_rows):
        return order, 0, needed  # the exchange traded a weak pivot for the criterion
    return chosen, swaps, needed


def _for_accuracy(problem: _Problem, criterion: str, accuracy: float,
                  floor: Callable[[], float],
                  ) -> tuple[list[int], int, int, list[tuple[int, float]]]:
    """Fewest poses whose predicted RMS is at most ``accuracy`` (mm): the greedy order's first
    prefix that reaches it, improved by the exchange, then shorter sets while they still do.

    Returns (chosen, swaps, full-rank count, curve of (N, predicted RMS) along the order).
    """
    bound = min(MAX_POSES, problem.blocks.shape[0])
    needed, order = _needed(problem)
    curve = opt.prefix_rms(problem.blocks, order, problem.ridge, problem.workspace, needed)
    while curve[-1] > accuracy and len(order) < bound:
        order = _greedy(problem, criterion, min(len(order) + CHUNK, bound), order, needed)
        curve = opt.prefix_rms(problem.blocks, order, problem.ridge, problem.workspace, needed)
    pairs = [(needed + k, float(r)) for k, r in enumerate(curve)]
    if curve[-1] > accuracy:
        base = floor()
        why = (f"; the base references' noise alone leaves {base:.4g} mm in {{A}}, which no "
               "pose set removes: measure them more precisely (repeated shots) or add "
               "references" if base > 0.5 * accuracy else "")
        raise PrrucalError(f"no set of up to {bound} calibration poses reaches a predicted "
                           f"accuracy of {accuracy:g} mm (best {curve[-1]:.4g} mm{why}); ask "
                           f"for less, or lower the noise (better tracker, closer placement)")
    count = needed + int(np.argmax(curve <= accuracy))
    chosen, swaps = order[:count], 0
    while count >= needed:
        trial, n_swaps = _exchange(problem, criterion, order[:count])
        if _rms(problem, trial) > accuracy or \
                not ds.full_rank(problem.blocks[np.array(trial)], problem.unit,
                               problem.base_rows):
            break
        chosen, swaps, count = trial, n_swaps, count - 1
    return chosen, swaps, needed, pairs[:len(chosen) - needed + 1]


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


def _repeated(robot: Robot, problem: _Problem, free: np.ndarray, visits: int) -> list[int]:
    """ISO 9283 style: REPEAT_POSES spread poses (seeing the most targets), each visited
    ``visits`` times. Cycle k visits them with the k-th (cyclically) of the strides coprime
    with their number (5 poses: 1, 2, 3, 4), so every cycle is a permutation and each pose
    is approached from a different pose in successive cycles."""
    if visits <= 0:
        return []
    seen = problem.visible.sum(axis=1)
    best = free & (seen == seen[free].max())
    count = min(REPEAT_POSES, int(best.sum()))
    poses = _spread(robot, problem.zab, best, count)
    strides = [s for s in range(1, count) if math.gcd(s, count) == 1] or [1]
    order = []
    for k in range(visits):
        stride = strides[k % len(strides)]
        order += [poses[(j * stride) % count] for j in range(count)]
    return order


def _predicted(robot: Robot, problem: _Problem, chosen: list[int], kind: str,
               registration: bool, noise: Noise, prior: idf.Sizes | None, base_noise: Noise,
               ) -> tuple[float, float, float | None]:
    """(RMS, p95 of what validate measures; RMS through the calibration's registration, None
    without base references) of uncertainty.design_covariance of the chosen poses, over the
    workspace points (problem.workspace_rows: uncertainty.workspace_jacobian)."""
    cov, names = unc.design_covariance(robot, poses=problem.zab[chosen],
                                       visible=problem.visible[chosen], noise=noise,
                                       kind=kind, base_references=not registration,
                                       prior=prior, base_noise=base_noise)
    J = problem.workspace_rows[..., [problem.names.index(n) for n in names]]
    if registration:
        rms, p95, _ = unc.accuracy(J, cov)
        return rms, p95, None
    rms, p95, _ = unc.accuracy(unc.in_frame(J, names), cov)
    return rms, p95, unc.accuracy(J, cov)[0]


def _random_sets(problem: _Problem, count: int, rng: np.random.Generator,
                 tick: opt.Tick = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """O1, condition number and predicted RMS of RANDOM_SETS random feasible sets."""
    index, cond, rms = np.zeros(RANDOM_SETS), np.zeros(RANDOM_SETS), np.zeros(RANDOM_SETS)
    for j in range(RANDOM_SETS):
        pick = rng.choice(problem.blocks.shape[0], count, replace=False)
        s = ds.gram_singular_values(*_parameter_rows(problem, pick))
        index[j], cond[j] = _index(s, count, problem.unit), _condition(s)
        rms[j] = _rms(problem, list(pick)) if np.isfinite(cond[j]) else np.inf
        if tick:
            tick()
    return index, cond, rms


def _ids(chosen: list[int], validation: list[int], repeated: list[int]) -> list[str]:
    """C001…, V001…, then R<pose>-<visit> for the repeated poses (in visiting order)."""
    width = max(3, len(str(max(len(chosen), len(validation)))))
    distinct = list(dict.fromkeys(repeated))
    digits = len(str(len(repeated) // max(len(distinct), 1)))
    ids = [f"C{k + 1:0{width}d}" for k in range(len(chosen))] + \
          [f"V{k + 1:0{width}d}" for k in range(len(validation))]
    visits: dict[int, int] = {}
    for c in repeated:
        visits[c] = visits.get(c, 0) + 1
        ids.append(f"R{distinct.index(c) + 1}-{visits[c]:0{digits}d}")
    return ids


def _table(robot: Robot, problem: _Problem, chosen: list[int], validation: list[int],
           repeated: list[int]) -> Columns:
    """``pose_id,z,alpha,beta,set,targets`` (mm, degrees; visible targets space-separated)."""
    pick = np.array(chosen + validation + repeated, int)
    rows = problem.zab[pick]
    names = np.array(robot.target_names)
    texts = {"pose_id": _ids(chosen, validation, repeated),
             "set": ["calibration"] * len(chosen) + ["validation"] * (len(validation)
                                                                      + len(repeated)),
             "targets": [" ".join(names[v]) for v in problem.visible[pick]]}
    return Columns({"pose_id": np.array(texts["pose_id"], dtype=object), "z": rows[:, 0],
                    "alpha": np.degrees(rows[:, 1]), "beta": np.degrees(rows[:, 2]),
                    "set": np.array(texts["set"], dtype=object),
                    "targets": np.array(texts["targets"], dtype=object)})


def _check(count: int | None, validation: int, kind: str, criterion: str,
           accuracy: float | None, repeat: int) -> None:
    if kind not in idf.MODELS:
        raise PrrucalError(f"unknown model '{kind}' (choose {' or '.join(idf.MODELS)})")
    if criterion not in CRITERIA:
        raise PrrucalError(f"unknown criterion '{criterion}' (choose d or i)")
    if (count is None) == (accuracy is None):
        raise PrrucalError("give either the number of calibration poses or the accuracy "
                           "they must reach, not both")
    if count is not None and count < 1:
        raise PrrucalError(f"the number of calibration poses must be at least 1, got {count}")
    if accuracy is not None and not (np.isfinite(accuracy) and accuracy > 0):
        raise PrrucalError(f"the accuracy must be a positive number of mm, got {accuracy}")
    if validation < 0:
        raise PrrucalError(f"the number of validation poses must be ≥ 0, got {validation}")
    if repeat < 0 or repeat == 1:
        raise PrrucalError(f"--repeat needs at least 2 visits per pose (or 0), got {repeat}")


def plan_poses(robot: Robot, count: int | None, validation: int = 0, kind: str = "complete",
               seed: int = 0, progress: Progress | None = None, pool: int = POOL_SIZE,
               registration: bool | None = None, criterion: str = "i",
               noise: Noise | None = None, accuracy: float | None = None, repeat: int = 0,
               prior: idf.Sizes | str | None = "robot", base_noise: float | None = None,
               ) -> tuple[pd.DataFrame, PlanReport]:
    """``prrucal plan``'s poses: ``count`` calibration poses (or the fewest that reach
    ``accuracy`` mm), ``validation`` held-out ones, ``repeat`` visits; the tracker sees them.

    :returns: (poses, report): ``pose_id,z,alpha,beta,set,targets`` (mm, degrees) as a
        DataFrame, and a ``PlanReport`` (predicted held-out RMS in mm, condition, …).
    """
    table, report = plan_table(robot, count, validation, kind, seed, progress, pool,
                               registration, criterion, noise, accuracy, repeat, prior,
                               base_noise)
    return table.frame(), report


def plan_table(robot: Robot, count: int | None, validation: int = 0, kind: str = "complete",
               seed: int = 0, progress: Progress | None = None, pool: int = POOL_SIZE,
               registration: bool | None = None, criterion: str = "i",
               noise: Noise | None = None, accuracy: float | None = None, repeat: int = 0,
               prior: idf.Sizes | str | None = "robot", base_noise: float | None = None,
               ) -> tuple[Columns, PlanReport]:
    """Plan calibration poses (``count`` of them, or the fewest whose predicted workspace RMS
    is at most ``accuracy`` mm), ``validation`` spread validation poses and ``repeat`` visits
    of REPEAT_POSES spread poses (ISO 9283; in the validation set, pose ids R<j>-<visit>).

    ``registration`` (default: robot has fewer than 3 base references) adds the tracker
    registration to the unknowns, as ``identify`` does. ``noise`` (default: robot.yaml
    ``tracker.noise``, else σ = 0.01 mm) weights the rows and sets the predicted RMS.
    ``prior``: the Gaussian prior the identification will use (default ``"robot"``: robot.yaml
    ``tolerances``, as the identify command; None: none). ``base_noise``: the base
    references' 1-sigma per coordinate (mm; default robot.yaml ``base_reference_sigma``, else
    ``noise``), for their rows, the {A} prediction and the accuracy floor.
    Raises :class:`PrrucalError` when ``count`` is below the number of poses the model needs
    for full rank, or when no N up to MAX_POSES reaches ``accuracy``.
    """
    _check(count, validation, kind, criterion, accuracy, repeat)
    noise = ds.resolve_noise(robot, noise)
    base = ds.resolve_base_noise(robot, noise, base_noise)
    rng = np.random.default_rng(seed)
    registration = _registration(robot, registration)
    if isinstance(prior, str):
        prior = idf.default_prior(robot)
    problem = _candidates(robot, kind, registration, noise, rng, pool, prior, base)
    n = problem.blocks.shape[0]
    extra = validation + (REPEAT_POSES if repeat else 0)
    if (count or 0) + extra > n:
        raise PrrucalError(f"{count} + {extra} poses requested but only {n} feasible "
                           f"candidates; lower the counts")
    curve: list[tuple[int, float]] = []
    if accuracy is not None:
        chosen, swaps, needed, curve = _for_accuracy(
            problem, criterion, accuracy,
            lambda: 0.0 if registration else ds.base_floor(robot, base))
        total, done = RANDOM_SETS + 1, [0]
    else:
        total, done = count * (1 + opt.EXCHANGE_PASSES) + RANDOM_SETS + 1, [0]

    def tick() -> None:
        done[0] += 1
        if progress:
            progress(done[0], total)

    if accuracy is None:
        chosen, swaps, needed = _select(problem, criterion, int(count), tick)
    free = np.ones(n, bool)
    free[chosen] = False
    spread = _spread(robot, problem.zab, free, validation)
    free[spread] = False
    repeated = _repeated(robot, problem, free, repeat)
    rnd_index, rnd_cond, rnd_rms = _random_sets(problem, len(chosen), rng, tick)
    sv = ds.singular_values(*_parameter_rows(problem, np.array(chosen)))
    rms, p95, tracker = _predicted(robot, problem, chosen, kind, registration, noise, prior,
                                   base)
    report = PlanReport(
        kind=kind, criterion=criterion, count=len(chosen), validation=validation,
        repeat=repeat, parameters=problem.n_par, candidates=n,
        reachable=problem.reachable,
        visible=dict(zip(robot.target_names, map(int, problem.visible_counts))),
        index=_index(sv, len(chosen), problem.unit), random_index_mean=float(rnd_index.mean()),
        random_index_max=float(rnd_index.max()), condition=_condition(sv),
        random_condition_median=float(np.median(rnd_cond)), predicted_rms=rms,
        predicted_p95=p95, predicted_tracker_rms=tracker,
        random_rms_median=float(np.median(rnd_rms)),
        noise=ds.describe_noise(noise) + ("" if base is noise or registration else
                                       f"; base references {ds.describe_noise(base)}"),
        full_rank_count=needed,
        rank=idf.analyse(problem.unit * ds.stacked(*_parameter_rows(problem, np.array(chosen))),
                         idf.DATA_RANK_TOL).rank,
        swaps=swaps, seed=seed, accuracy=accuracy, curve=curve)
    tick()
    return _table(robot, problem, chosen, spread, repeated), report
