"""Assignment by position (``import --assign position``; README: Tracker files).

Every point is matched, in measurement order, to a base reference or a (pose, target) by
where the nominal model puts it: base references at robot.yaml's positions in {A}, targets
at the nominal forward kinematics of the pose's setpoints, both mapped into the export frame
by a rigid frame found from the data. The frame is fitted to the points named as robot.yaml's
base references when there are at least three; otherwise each hypothesis is tried that the
first (or the last) points are the base references, or that the first points are the first
pose's targets, in every order, and the hypotheses that place every point are kept.

The matching rule, with ``tol`` mm (default :data:`POSITION_TOL`, about ten times the
nominal model's error on a machine within its tolerances and far below the targets'
spacing): a point is a base reference or an unmeasured target of the current or a later pose
(its pose becoming the current pose), else a repeated shot of a target of the current pose:
the nearest candidate within ``tol`` of the first of these two that has one. A point with no
candidate, or whose nearest candidate has a second one within ``tol`` less than ``tol/4``
farther (two poses too close together to tell apart), is refused with its line, unless
exactly one of those close candidates is of the current pose, or else of the next pose
(measurement order: poses are shot in the setpoints' order, a later pose returning to the
same place does not compete). A pose that got a point of another pose fails the rigid-shape
check that follows (:mod:`prrucal.measurement.shape`). A base reference shot again after the
first set goes into set ``base-2`` (then ``base-3``…).
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from itertools import permutations

import numpy as np
import pandas as pd

from ..errors import PrrucalError
from ..model import kinematics as kin
from ..model.robot import Robot
from .registration import rigid_fit
from .shape import pose_misfits
from .tables import LineNumbers

POSITION_TOL = 10.0
"""Default matching tolerance (mm)."""


@dataclass
class Points:
    """Points of an export in measurement order, mm, export frame."""

    xyz: np.ndarray
    lines: list[int]
    names: list[str]
    """The name as exported (empty if none)."""
    extra: pd.DataFrame
    """Carried columns (``time``, ``temperature``, ``sx``…), one row per point."""


@dataclass
class Slots:
    """What a point can be: base references then (pose, target) slots, positions in {A}."""

    labels: list[tuple[str, str]]
    """(pose_id or ``base``, target or reference name) per slot."""
    positions: np.ndarray
    """(S,3), NaN where the nominal forward kinematics failed."""
    pose: np.ndarray
    """(S,) pose index of a slot, -1 for base references."""


def nominal_slots(robot: Robot, setpoints: pd.DataFrame) -> Slots:
    """Base references and every pose's targets where the nominal model puts them ({A})."""
    d = setpoints[["d1", "d2", "d3"]].to_numpy(dtype=float)
    ids = setpoints["pose_id"].astype(str).tolist()
    res = kin.forward(kin.Model.nominal(robot), d)
    T = res.T
    targets = np.einsum("nij,kj->nki", T[:, :3, :3], robot.target_array) + T[:, None, :3, 3]
    targets[~res.solved] = np.nan
    names, k = robot.target_names, len(robot.target_names)
    labels = [("base", n) for n in robot.base_references]
    labels += [(p, t) for p in ids for t in names]
    pose = np.concatenate([np.full(len(robot.base_references), -1),
                           np.repeat(np.arange(len(ids)), k)])
    return Slots(labels, np.vstack([robot.base_reference_array, targets.reshape(-1, 3)]), pose)


@dataclass
class Failure:
    """Why a frame hypothesis could not place every point: the first :data:`MAX_ERRORS`
    points it could not place (measurement order) and why."""

    indices: list[int]
    messages: list[str]
    total: int = 0
    """Points placed in all (the likeliest frame places the most, then fits them best)."""
    rms: float = np.inf
    """RMS distance (mm) of the placed points from their slots."""

    def error(self, points: Points, path: str) -> PrrucalError:
        """One line: the first failure at its line, then the others with theirs."""
        first = f"by position: this point {self.messages[0]}"
        more = "; ".join(f"line {points.lines[i]}: {m}" for i, m in
                         zip(self.indices[1:], self.messages[1:], strict=True))
        if more:
            first += f" (also {more})"
        return PrrucalError(first, path, points.lines[self.indices[0]])


MAX_ERRORS = 10
"""Points reported (and tried past) before a frame hypothesis is given up."""


def _nearest(dist: np.ndarray, mask: np.ndarray, slots: Slots, near: np.ndarray, tol: float
             ) -> tuple[int | None, str]:
    """The nearest slot of ``mask`` within ``tol``; ambiguous (None, why) when a second one
    is within ``tol`` and less than ``tol/4`` farther; (None, "") when none is within.
    ``dist`` are the distances to the slots ``near`` (ascending indices), ``mask`` theirs."""
    d = np.where(mask & np.isfinite(dist), dist, np.inf)
    order = np.argsort(d, kind="stable")[:2]
    if not order.size or not d[order[0]] <= tol:
        return None, ""
    best = int(order[0])
    if len(order) > 1 and d[order[1]] <= min(tol, d[best] + tol / 4):
        a, b = (slots.labels[near[h]] for h in order)
        return None, (f"two candidates within {tol:g} mm, {d[order[0]]:.1f} and "
                      f"{d[order[1]]:.1f} mm away: {a[0]} {a[1]} and {b[0]} {b[1]}; "
                      "cannot tell which this point is")
    return int(near[best]), ""


def _candidate(point: np.ndarray, predicted: np.ndarray, near: np.ndarray, row: np.ndarray,
               slots: Slots, current: int, filled: np.ndarray, tol: float,
               ) -> tuple[int | None, str]:
    """The slot a point takes or None and why: a base reference or an unmeasured target of
    the current or a later pose, else a measured target of the current pose (a repeated
    shot); the nearest in the first of these that has one within ``tol``. ``row`` are the
    point's distances to the slots ``near``: every slot within 1.25·tol, all that the rule
    looks at (the nearest within tol, the others up to tol/4 farther)."""
    pose = slots.pose[near]
    tiers = ((pose < 0) | ((pose >= current) & ~filled[near]),
             (pose == current) & filled[near])
    for mask in tiers:
        slot, why = _nearest(row, mask, slots, near, tol)
        if why:  # two poses too close: the current or next one, in measurement order
            close = mask & (row <= np.nanmin(np.where(mask, row, np.inf)) + tol / 4)
            for p in (current, current + 1):
                step = close & (pose == p)
                if step.sum() == 1 and not (close & (pose < 0)).any():
                    return int(near[np.flatnonzero(step)[0]]), ""
        if slot is not None or why:
            return slot, why
    finite = np.linalg.norm(point - predicted, axis=1)  # a refusal: the nearest of all
    finite[~np.isfinite(finite)] = np.inf
    k = int(np.argmin(finite))
    nearest = (f" (nearest: {slots.labels[k][0]} {slots.labels[k][1]}, {finite[k]:.1f} mm)"
               if np.isfinite(finite[k]) else "")
    return None, (f"matches no base reference or target within {tol:g} mm of where the "
                  f"nominal model puts it{nearest}")


GRID_PAIRS = 500_000
"""(point, slot) pairs per block of :func:`within`: its memory, however dense the slots."""


def within(xyz: np.ndarray, positions: np.ndarray, radius: float,
           ) -> Iterator[tuple[np.ndarray, np.ndarray]]:
    """For each point of ``xyz`` (M,3) in order: the slots (ascending indices) of
    ``positions`` (S,3) within ``radius`` and their distances. A grid of cells of side
    ``radius`` finds them among the 27 cells around the point, by blocks of about GRID_PAIRS
    candidates: time and memory go with the points and their neighbours, never M × S."""
    ok = np.flatnonzero(np.isfinite(positions).all(axis=1))
    if not ok.size:
        for _ in range(len(xyz)):
            yield ok, np.zeros(0)
        return
    side = max(radius, np.ptp(positions[ok], axis=0).max() / 1e5)  # at most 1e5 cells a side
    cell = np.floor(positions[ok] / side).astype(np.int64)
    lo = cell.min(axis=0) - 1
    shape = cell.max(axis=0) - lo + 2
    key = np.ravel_multi_index((cell - lo).T, shape)
    order = np.argsort(key, kind="stable")
    key, ok = key[order], ok[order]
    home = np.floor(xyz / side).astype(np.int64) - lo
    first, count = [], []  # per neighbouring cell (27) and point: its slots in key order
    for off in np.stack(np.meshgrid(*[[-1, 0, 1]] * 3, indexing="ij"), -1).reshape(-1, 3):
        c = home + off
        inside = np.all((c >= 0) & (c < shape), axis=1)
        k = np.where(inside, np.ravel_multi_index(np.clip(c, 0, shape - 1).T, shape), -1)
        first.append(np.searchsorted(key, k, "left"))
        count.append(np.where(inside, np.searchsorted(key, k, "right") - first[-1], 0))
    first, count = np.array(first), np.array(count)
    block = np.cumsum(count.sum(axis=0)) // GRID_PAIRS
    for b in np.unique(block):
        rows = np.flatnonzero(block == b)
        n = count[:, rows].ravel()
        pts = np.repeat(np.tile(rows, len(first)), n)
        cand = ok[np.repeat(first[:, rows].ravel() - np.cumsum(n) + n, n) + np.arange(n.sum())]
        dist = np.linalg.norm(xyz[pts] - positions[cand], axis=1)
        keep = dist <= radius
        pts, cand, dist = pts[keep], cand[keep], dist[keep]
        by = np.lexsort((cand, pts))
        pts, cand, dist = pts[by], cand[by], dist[by]
        bounds = np.searchsorted(pts, np.append(rows, rows[-1] + 1))
        for m in range(len(rows)):
            yield cand[bounds[m]:bounds[m + 1]], dist[bounds[m]:bounds[m + 1]]


def place(xyz: np.ndarray, slots: Slots, R: np.ndarray, t: np.ndarray, tol: float,
          names: list[str] | None = None) -> list[int] | Failure:
    """Slot of every point for the frame ``tracker = R·a + t``, or the failures (a point
    that cannot be placed is skipped, up to :data:`MAX_ERRORS` of them); ``names``: each
    point's target or base-reference name, when its exported name is one."""
    predicted = slots.positions @ R.T + t
    filled = np.zeros(len(slots.labels), bool)
    slot_names = np.array([label[1] for label in slots.labels], dtype=object)
    out, at, gaps, current = [], [], [], -1
    failed = Failure([], [])
    for m, (near, row) in enumerate(within(xyz, predicted, 1.25 * tol)):
        if names is not None:
            keep = slot_names[near] == names[m]
            near, row = near[keep], row[keep]
        slot, why = _candidate(xyz[m], predicted, near, row, slots, current, filled, tol)
        if slot is None:
            failed.indices.append(m)
            failed.messages.append(why)
            if len(failed.indices) == MAX_ERRORS:
                break
            continue
        filled[slot] = True
        current = max(current, int(slots.pose[slot]))
        out.append(slot)
        at.append(m)
        gaps.append(row[np.searchsorted(near, slot)])
    if out:
        failed.total, failed.rms = len(out), float(np.sqrt(np.mean(np.square(gaps))))
    return failed if failed.indices else out


def _hypotheses(points: Points, robot: Robot, slots: Slots, tol: float
                ) -> list[tuple[np.ndarray, np.ndarray]]:
    """Candidate frames (R, t) fitted to named base references, else to the first/last
    points taken as base references or the first pose's targets in every order."""
    refs = robot.base_reference_array
    named = [i for i, n in enumerate(points.names) if n in robot.base_references]
    if len({points.names[i] for i in named}) >= 3:
        src = np.array([robot.base_references[points.names[i]] for i in named])
        R, t, _ = rigid_fit(src, points.xyz[named])
        return [(R, t)]
    trials = []
    nb, m = len(refs), len(points.xyz)
    if nb >= 3 and m >= nb:
        trials += [(refs[list(p)], points.xyz[:nb]) for p in permutations(range(nb))]
        trials += [(refs[list(p)], points.xyz[m - nb:]) for p in permutations(range(nb))]
    first = slots.positions[slots.pose == 0]
    k = len(first)
    if k >= 3 and m >= k and np.isfinite(first).all():
        trials += [(first[list(p)], points.xyz[:k]) for p in permutations(range(k))]
    out = []
    for src, dst in trials:
        try:
            R, t, res = rigid_fit(src, dst)
        except PrrucalError:
            continue
        if res.max() <= tol:
            out.append((R, t))
    return out


def known_names(names: list[str], robot: Robot) -> list[str] | None:
    """Each point's name when every exported name ends (after SA's ``::`` fields) in one of
    robot.yaml's target or base-reference names (``1``, ``2``, ``3`` for targets so
    named), else None: then a point can only take a slot of that name."""
    last = [n.rsplit("::", 1)[-1] for n in names]
    known = {*robot.target_names, *robot.base_references}
    return last if last and all(n in known for n in last) else None


def _misfit(xyz: np.ndarray, slots: Slots, chosen: tuple[int, ...], robot: Robot) -> float:
    """The largest rigid-shape misfit (mm) over the poses of an assignment (the mean of
    repeated shots of a slot)."""
    chosen_arr = np.asarray(chosen)
    target = pd.Index(robot.target_names).get_indexer([slots.labels[s][1] for s in chosen])
    pose = slots.pose[chosen_arr]
    on = pose >= 0
    grid = np.full((int(pose.max(initial=-1)) + 1, len(robot.target_names), 3), 0.0)
    count = np.zeros(grid.shape[:2])
    np.add.at(grid, (pose[on], target[on]), xyz[on])
    np.add.at(count, (pose[on], target[on]), 1)
    grid = np.where(count[..., None] > 0, grid / np.maximum(count, 1)[..., None], np.nan)
    return float(pose_misfits(grid, robot.target_array).max(initial=0.0))


def assign_by_position(points: Points, setpoints: pd.DataFrame, robot: Robot, path: str,
                       tol: float = POSITION_TOL, shape_tol: float = 0.5) -> pd.DataFrame:
    """Tracker rows ``pose_id,target,x,y,z,source_name`` (+ carried columns) placed by
    position (module docstring); errors name the line of the point that fits nothing.
    Several assignments that place every point are told apart by the rigid shape
    (``shape_tol`` mm, as import's shape check)."""
    if not tol > 0:
        raise PrrucalError(f"--assign-tolerance must be > 0 mm, not {tol:g}")
    if not len(points.xyz):
        raise PrrucalError("no points to assign", path)
    slots = nominal_slots(robot, setpoints)
    frames = _hypotheses(points, robot, slots, tol)
    if not frames:
        raise PrrucalError("cannot find the export frame from the points: name at least "
                           "three base references as in robot.yaml, or shoot the base "
                           "references (or the first pose's targets) first", path,
                           points.lines[0])
    names = known_names(points.names, robot)
    results = [place(points.xyz, slots, R, t, tol, names) for R, t in frames]
    placed = {tuple(r) for r in results if not isinstance(r, Failure)}
    if not placed:  # the frame that places the most points, then fits them best
        best = min((r for r in results if isinstance(r, Failure)),
                   key=lambda f: (-f.total, f.rms))
        raise best.error(points, path)
    if len(placed) > 1:  # the rigid shape tells a scalene layout's assignments apart
        placed = {p for p in placed if _misfit(points.xyz, slots, p, robot) <= shape_tol}
    if len(placed) > 1:
        raise PrrucalError(f"by position: {len(placed)} different assignments fit every "
                           "point (a symmetric layout): name at least three base "
                           "references as in robot.yaml", path, points.lines[0])
    return _rows(points, slots, list(placed.pop()), path)


def _rows(points: Points, slots: Slots, chosen: list[int], path: str) -> pd.DataFrame:
    """The tracker frame of an assignment; repeated base references go to base-2, …"""
    seen: dict[str, int] = {}
    poses, targets = [], []
    for s in chosen:
        pose, target = slots.labels[s]
        if pose == "base":
            seen[target] = seen.get(target, 0) + 1
            pose = "base" if seen[target] == 1 else f"base-{seen[target]}"
        poses.append(pose)
        targets.append(target)
    out = pd.DataFrame({"pose_id": poses, "target": targets, "x": points.xyz[:, 0],
                        "y": points.xyz[:, 1], "z": points.xyz[:, 2],
                        "source_name": points.names})
    for c in points.extra.columns:
        out[c] = points.extra[c].to_numpy()
    out.attrs.update(path=path, lines=LineNumbers(points.lines), columns={})
    return out
