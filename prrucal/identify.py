"""Identification (DESIGN §7, METHOD §5): identifiability, iterative TLS / LS, outliers.

Unknowns are parameter deviations δε in their units (mm, rad), scaled for the solvers to
typical sizes (1 mm, 1 mrad) so that lengths and angles are comparable.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
from scipy.spatial.transform import Rotation

from . import error_model as em
from . import kinematics as kin
from .errors import PrrucalError
from .identifiability import (
    DATA_RANK_TOL,
    analyse,
    candidate_parameters,
    column_scale,
    combinations,
    identification_system,
    structural_identifiability,
)
from .measurements import Measurements
from .registration import Registration, register_base, rigid_fit
from .robot import Robot
from .tracker import check_units

SOLVERS = ("tls", "ls")
ROBUST_SV = 1e-2
"""Robust start: singular values below this fraction of the largest are truncated."""
STEP_TOL = 1e-6
"""Iteration stops when the largest scaled step is below this (1 nm / 1 nrad)."""
MAX_ITER = 25
TLS_MARGIN = 0.1
"""TLS weighting: the data column is scaled to at most this fraction of σ_min(Φ_s)."""
MAX_ROUNDS = 6
"""Rounds of (iterate, exclude outliers, widen the identified set)."""
MAX_SCALED_STD = 1.0
"""Widening: a data pivot joins when its standard error is below 1 mm / 1 mrad."""
WIDEN_FLOOR = 1e-9
"""Widening never goes below this relative pivot size (numerical rank)."""
GROSS_MADS = 10.0
"""Screening before the first fit: a residual this many robust σ above the median is gross."""
OUTLIER_THRESHOLD = 4.0
"""A point whose 3-D residual exceeds this many times the median 3-D residual is excluded.
With Gaussian noise σ per coordinate the median is 1.538·σ (χ₃), so the cut is ≈ 6.2·σ:
a clean point is cut with probability ~1e-8."""
OUTLIER_FLOOR = 1e-6
"""Residuals below this (mm) are never outliers."""


def _initial_registration(model: kin.Model, meas: Measurements) -> Registration:
    """Without base references: rigid fit of nominal target predictions to the measurements,
    repeated without the points that :func:`_gross` flags (a gross error would tilt it)."""
    pred = em.predict(model, meas.d, model.robot.target_array, jacobian=False)
    src, dst = pred.positions[meas.mask], meas.points[meas.mask]
    R, t, res = rigid_fit(src, dst)
    keep = ~_gross(res)
    if keep.sum() >= 3 and not keep.all():
        R, t, _ = rigid_fit(src[keep], dst[keep])
    return Registration(R, t, True)


def _gross(e: np.ndarray) -> np.ndarray:
    """Residual norms far outside the bulk: above median + GROSS_MADS·1.4826·MAD.

    Used before any fit, where the residuals are the nominal model's errors (a broken beam
    or a wrong nest is many times larger than those).
    """
    med = np.median(e)
    return e > med + GROSS_MADS * 1.4826 * np.median(np.abs(e - med))


def solve_step(Phi_s: np.ndarray, r: np.ndarray, solver: str) -> np.ndarray:
    """Scaled step δ with Φ_s·δ ≈ r: total least squares (METHOD §5) or least squares.

    TLS: with v the last right singular vector of [Φ_s | w·r], δ = −v[:n] / (w·v[n]).
    w = 1 is the plain TLS of METHOD §5; when ‖r‖ exceeds TLS_MARGIN times the smallest
    singular value of Φ_s that problem is ill posed or nearly so (v would lean towards a weak
    parameter direction rather than the data's), so the data column is down-weighted to
    w = TLS_MARGIN·σ_min / ‖r‖ (generalised TLS). Either way the iteration stops where
    r ⟂ range(Φ_s), the least-squares point.
    """
    if solver == "ls":
        return np.linalg.lstsq(Phi_s, r, rcond=None)[0]
    if solver != "tls":
        raise PrrucalError(f"unknown solver '{solver}' (choose tls or ls)")
    norm = float(np.linalg.norm(r))
    if norm == 0.0:
        return np.zeros(Phi_s.shape[1])
    s_min = np.linalg.svd(Phi_s, compute_uv=False)[-1]
    w = min(1.0, TLS_MARGIN * s_min / norm)
    v = np.linalg.svd(np.column_stack([Phi_s, w * r]), full_matrices=False)[2][-1]
    if abs(v[-1]) < 1e-12:
        raise PrrucalError("total least squares has no solution for these data (the residual "
                           "is orthogonal to the data column); use --solver ls")
    return -v[:-1] / (w * v[-1])


@dataclass
class Fit:
    """Residual statistics of one model on the measured points (3-D distances, mm)."""

    rms: float
    max: float
    mean: float

    @classmethod
    def of(cls, residuals: np.ndarray) -> Fit:
        e = np.linalg.norm(residuals, axis=-1)
        if e.size == 0:
            return cls(float("nan"), float("nan"), float("nan"))
        return cls(float(np.sqrt(np.mean(e**2))), float(e.max()), float(e.mean()))


@dataclass
class Result:
    """The outcome of :func:`identify`."""

    model: kin.Model
    kind: str
    solver: str
    registration: Registration
    unknowns: list[str]
    """Names of all candidate unknowns (parameters, then REG.* when identified)."""
    identified: list[str]
    unidentifiable: dict[str, list[tuple[str, float]]]
    std_errors: dict[str, float]
    rank: int
    condition: float
    poses: int
    equations: int
    iterations: int
    before: Fit
    after: Fit
    sigma: float
    """Estimated noise per coordinate, √(‖r‖² / (m − rank)) (mm)."""
    outliers: list[tuple[str, str, float]]
    """(pose_id, target, residual mm) of excluded points."""


def _apply(model: kin.Model, reg: Registration, idx: np.ndarray, step: np.ndarray,
           ) -> tuple[kin.Model, Registration]:
    dev = model.deviation.copy()
    dev[idx] += step[:idx.size]
    if reg.identified:
        # measured in {A}: Rᵀ(y − t) = exp(δφ)·p + δt, so R ← R·exp(δφ), t ← t + R·δt
        dphi, dt = step[idx.size:idx.size + 3], step[idx.size + 3:]
        reg = Registration(reg.R @ Rotation.from_rotvec(dphi).as_matrix(), reg.t + reg.R @ dt,
                           True)
    return model.with_deviation(dev), reg


def _max_rank(meas: Measurements) -> int:
    """Most independent equations the poses can give: ≤ 6 per pose, ≤ 3 per point."""
    return int(np.minimum(6, 3 * meas.mask.sum(axis=1)).sum())


def _needed(n_unknowns: int, meas: Measurements, rank: int) -> str:
    per_pose = min(6, 3 * int(meas.mask.sum(axis=1).max()))
    have = meas.n_poses
    need = max(int(np.ceil(n_unknowns / per_pose)) - have, int(np.ceil((n_unknowns - rank)
                                                                      / per_pose)), 1)
    return (f"the {have} poses determine only {rank} of {n_unknowns} identifiable parameter "
            f"combinations; add at least {need} more poses spread over the workspace "
            f"(z, α and β all varied; see 'prrucal plan')")


@dataclass
class _State:
    """The iteration's current estimate and its linearisation."""

    model: kin.Model
    reg: Registration
    pred: em.Prediction
    r: np.ndarray
    """(N,K,3) residuals in {A}."""


class _Problem:
    """Fixed data of one identification: unknowns, scaling, measurements."""

    def __init__(self, robot: Robot, meas: Measurements, kind: str, solver: str,
                 start: kin.Model | None) -> None:
        self.robot, self.meas, self.solver = robot, meas, solver
        model = start or kin.Model.nominal(robot)
        self.idx = candidate_parameters(model, kind)
        reg = register_base(robot, meas.base) or _initial_registration(model, meas)
        self.registration = reg.identified
        self.scale = column_scale(model, self.idx, reg.identified)
        self.names = [model.catalogue[k].name for k in self.idx] + (
            em.REGISTRATION_NAMES if reg.identified else [])
        self.first = self.evaluate(model, reg)

    def evaluate(self, model: kin.Model, reg: Registration) -> _State | None:
        """Prediction and residuals, or None when FK fails at some pose."""
        pred = em.predict(model, self.meas.d, self.robot.target_array)
        if not pred.fk.solved.all():
            return None
        return _State(model, reg, pred, reg.to_base(self.meas.points) - pred.positions)

    def system(self, st: _State, mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return identification_system(st.pred, st.r, mask, self.idx, self.scale, st.reg)

    def step(self, st: _State, mask: np.ndarray, sel: np.ndarray, robust: bool,
             ) -> tuple[_State, float]:
        """One Gauss–Newton step on ``sel``; halved until FK succeeds at every pose."""
        Phi_s, rv = self.system(st, mask)
        if robust:
            scaled = _truncated_lstsq(Phi_s[:, sel], rv, ROBUST_SV)
        else:
            scaled = solve_step(Phi_s[:, sel], rv, self.solver)
        for _ in range(8):
            step = np.zeros(len(self.names))
            step[sel] = scaled * self.scale[sel]
            new = self.evaluate(*_apply(st.model, st.reg, self.idx, step))
            if new is not None:
                return new, float(np.max(np.abs(scaled)))
            scaled = scaled / 2
        bad = ~em.predict(_apply(st.model, st.reg, self.idx, step)[0], self.meas.d,
                          self.robot.target_array, jacobian=False).fk.solved
        ids = ", ".join(self.meas.pose_ids[k] for k in np.flatnonzero(bad)[:5])
        raise PrrucalError(f"identification diverged: forward kinematics fails at pose(s) {ids} "
                           "for every step length; check the setpoints and the robot file")

    def converge(self, st: _State, mask: np.ndarray, sel: np.ndarray, robust: bool = False,
                 ) -> tuple[_State, int]:
        """Steps until the largest scaled step is below STEP_TOL (or MAX_ITER)."""
        it = 0
        while it < MAX_ITER:
            it += 1
            st, size = self.step(st, mask, sel, robust)
            if size < STEP_TOL:
                break
        return st, it


def identify(robot: Robot, meas: Measurements, kind: str = "complete", solver: str = "tls",
             outliers: bool = True, start: kin.Model | None = None) -> Result:
    """Iterate FK → linearize → solve → update until the step is negligible (DESIGN §7).

    With ``outliers``, gross errors of the nominal residuals are screened out, then a robust
    start (least squares truncated to the well-determined directions, so remaining errors
    cannot throw weak combinations far) finds the outliers.
    Then rounds: iterate to convergence; re-test outliers (robust residual test); widen the
    identified set where the data determine more than the structural set (a pivot's scaled
    standard error below MAX_SCALED_STD); repeat until stable.
    """
    if solver not in SOLVERS:
        raise PrrucalError(f"unknown solver '{solver}' (choose tls or ls)")
    if len(meas.base) >= 2:
        check_units(meas.base, robot)
    pb = _Problem(robot, meas, kind, solver, start)
    if pb.first is None:
        fk = kin.forward(start or kin.Model.nominal(robot), meas.d)
        bad = [f"{meas.pose_ids[k]} ({fk.status[k].replace('_', ' ')})"
               for k in np.flatnonzero(~fk.solved)]
        raise PrrucalError(f"no pose for the setpoints of {len(bad)} pose(s): "
                           f"{', '.join(bad[:5])}; check them against robot.yaml")
    structural = structural_identifiability(robot, kind, pb.registration)
    sel = structural.identified
    mask = meas.mask.copy()
    if _max_rank(meas) < sel.size:
        raise PrrucalError(_needed(sel.size, meas, _max_rank(meas)))
    Phi_s, _ = pb.system(pb.first, mask)
    data = analyse(Phi_s[:, sel], DATA_RANK_TOL)
    if data.rank < sel.size:
        raise PrrucalError(_needed(sel.size, meas, data.rank))
    st, iterations = pb.first, 0
    if outliers:
        screened = mask.copy()
        screened[mask] = ~_gross(np.linalg.norm(st.r[mask], axis=1))
        st, iterations = pb.converge(st, screened, sel, robust=True)
        mask = _inliers(st.r, meas.mask)
    for _ in range(MAX_ROUNDS):
        st, its = pb.converge(st, mask, sel)
        iterations += its
        new_mask = _inliers(st.r, meas.mask) if outliers else mask
        Phi_s, rv = pb.system(st, mask)
        wider = _widen(Phi_s, rv, sel)
        if np.array_equal(new_mask, mask) and wider.size == sel.size:
            break
        mask, sel = new_mask, wider
    return _result(pb, st, mask, sel, kind, iterations)


def _result(pb: _Problem, st: _State, mask: np.ndarray, sel: np.ndarray, kind: str,
            iterations: int) -> Result:
    """Statistics, standard errors and the unidentifiable combinations at the estimate."""
    meas = pb.meas
    Phi_s, rv = pb.system(st, mask)
    e = np.linalg.norm(st.r, axis=2)
    excluded = [(meas.pose_ids[p], pb.robot.target_names[k], float(e[p, k]))
                for p, k in zip(*np.nonzero(meas.mask & ~mask))]
    dof = rv.size - sel.size
    sigma = float(np.sqrt(rv @ rv / dof)) if dof > 0 else float("nan")
    std = _std_errors(Phi_s[:, sel], sigma) * pb.scale[sel]
    rest = np.setdiff1d(np.arange(len(pb.names)), sel)
    combos = combinations(Phi_s, sel, rest)
    names = pb.names
    id_names = [names[k] for k in sel]
    sv = np.linalg.svd(Phi_s[:, sel], compute_uv=False)
    return Result(
        model=st.model, kind=kind, solver=pb.solver, registration=st.reg, unknowns=names,
        identified=id_names,
        unidentifiable={names[j]: [(names[k], c) for k, c in combos.get(int(j), [])]
                        for j in rest},
        std_errors=dict(zip(id_names, map(float, std))),
        rank=int(sel.size), condition=float(sv[0] / sv[-1]), poses=meas.n_poses,
        equations=int(rv.size), iterations=iterations, before=Fit.of(pb.first.r[meas.mask]),
        after=Fit.of(st.r[mask]), sigma=sigma, outliers=excluded)


def _truncated_lstsq(Phi_s: np.ndarray, r: np.ndarray, rel: float) -> np.ndarray:
    """Least squares on the singular directions with σ_i ≥ rel·σ_max (the rest left at 0)."""
    U, s, Vt = np.linalg.svd(Phi_s, full_matrices=False)
    keep = s >= rel * s[0]
    return Vt[keep].T @ ((U[:, keep].T @ r) / s[keep])


def _widen(Phi_s: np.ndarray, rv: np.ndarray, sel: np.ndarray) -> np.ndarray:
    """The identified set, widened to the data's pivots whose scaled std σ/|R_kk| is small.

    Only for data much less noisy than the structural tolerance assumes (e.g. noise-free
    simulations); never narrower than ``sel``.
    """
    dof = rv.size - sel.size
    if dof <= 0:
        return sel
    sigma = float(np.sqrt(rv @ rv / dof))
    _, R, piv = sla.qr(Phi_s, mode="economic", pivoting=True)
    diag = np.abs(np.diag(R))
    floor = max(sigma / MAX_SCALED_STD, WIDEN_FLOOR * diag[0]) if diag.size else np.inf
    rank = int(np.sum(diag > floor))
    if rank <= sel.size:
        return sel
    return np.sort(piv[:rank])


def _std_errors(Phi_s: np.ndarray, sigma: float) -> np.ndarray:
    """√diag(σ²·(ΦᵀΦ)⁻¹) of the scaled unknowns."""
    _, s, Vt = np.linalg.svd(Phi_s, full_matrices=False)
    return sigma * np.sqrt(np.sum((Vt / s[:, None]) ** 2, axis=0))


def _inliers(r: np.ndarray, measured: np.ndarray) -> np.ndarray:
    """Measured points whose 3-D residual is at most OUTLIER_THRESHOLD × the median one
    (or OUTLIER_FLOOR: noise-free data have no outliers)."""
    e = np.linalg.norm(np.where(measured[..., None], r, 0.0), axis=2)
    cut = max(OUTLIER_THRESHOLD * float(np.median(e[measured])), OUTLIER_FLOOR)
    return measured & (e <= cut)


