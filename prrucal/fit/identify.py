"""Identification (README: The model): the Gauss–Newton iteration, outliers, convergence.

Unknowns are parameter deviations δε in their units (mm, rad), scaled for the solvers to
typical sizes (1 mm, 1 mrad) so that lengths and angles are comparable; then the registration
terms REG.* (see :func:`_apply`) when they are unknowns.

Every row of the system is whitened, so that it has unit noise:

- target points: by their covariance (:mod:`prrucal.measurement.weights`) when a noise model is
given,
  else by 1/σ̂ with σ̂ the current noise estimate per coordinate (an unweighted fit);
- base references (≥ 3, registration from them): when they have an uncertainty (the noise
  model or their sx,sy,sz, else the scatter of their own rigid fit), they are rows of the system and
  REG.* six nuisance unknowns, so the parameter covariance includes the base-frame
  uncertainty; exactly measured references fix the registration;
- ``prior`` (MAP): a row (δε_k − 0)/σ_prior per estimated parameter.

Unweighted fits weigh targets and base references by separate σ̂ when the references have
the degrees of freedom, else by one (variance components: :mod:`prrucal.fit.base_noise`).
Statuses, bias bounds, correlations and the prior check: :mod:`prrucal.fit.diagnostics`.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence

import numpy as np

from ..errors import PrrucalError
from ..measurement.measurements import Measurements
from ..measurement.noise import whitening
from ..measurement.registration import (
    Registration,
    base_points,
    base_sets,
    gross,
    initial_registration,
    register_base,
)
from ..measurement.units import check_units
from ..measurement.weights import Weights, covariances, pose_whitening, with_actuator_noise
from ..model import error_model as em
from ..model import kinematics as kin
from ..model.robot import Robot
from . import base_parameters as bp
from . import diagnostics as dg
from .base_noise import BaseNoise
from .identifiability import (
    ANGLE_SCALE,
    CHUNK_ROWS,
    DATA_RANK_TOL,
    TOLERANCE,
    Sizes,
    analyse,
    candidate_parameters,
    column_scale,
    combinations_r,
    confounded_with,
    default_prior,
    normal_inverse,
    platform_rows,
    structural_identifiability,
    triangular,
)
from .probe_rows import ProbeRows, with_probes
from .result import MANUFACTURING, Fit, Result
from .state import State as _State
from .state import apply_step as _apply
from .steps import (
    ROBUST_SV,
    SOLVERS,
    capped_inverse,
    min_norm_step,
    solve_step,
    truncated_lstsq,
    weak_directions,
)

STEP_TOL = 1e-6
"""Iteration stops when the largest scaled step is below this (1 nm / 1 nrad), ..."""
STEP_FRACTION = 0.01
"""... or every step below this fraction of its standard error and no longer shrinking, ..."""
STEP_NEGLIGIBLE = 1e-3
"""... or every step below this fraction of its standard error (the next is not worth an FK)."""
MAX_ITER = 25
MAX_ROUNDS = 6
"""Rounds of (iterate to convergence, re-test the outliers)."""
OUTLIER_SIGMAS = 10.0
"""A point is an outlier when its whitened 3-D residual exceeds this many noise σ. The noise
σ is the robust one, median/1.538 (the median of χ₃), and never below 1 when a noise model
whitens the rows. Gaussian noise exceeds it with probability ~1e-21."""
MISFIT_FRACTION = 0.01
"""Residuals below this fraction of the nominal model's 3-D RMS error are never outliers: on
noise-free data of simulated machines the structural set's own misfit reaches ~0.12 % of it
(measured, tails up to 15 noise-free σ̂), which no noise-based cut can tell from an
outlier."""
CHI3_MEDIAN = 1.5382
BASE_SIGMA_MIN = 1e-9
"""Base references fitting better than this (mm) are exact: they fix the registration."""


class _Problem:
    """Fixed data of one identification: unknowns, scaling, weights, measurements."""

    def __init__(self, robot: Robot, meas: Measurements, kind: str, solver: str,
                 start: kin.Model | None, weights: Weights | None, prior: Sizes | None,
                 actuator_noise: float | None = None,
                 held_tolerance: Sizes = MANUFACTURING,
                 orientation_noise: float | None = None) -> None:
        self.robot, self.meas, self.solver = robot, meas, solver
        self.weights, self.prior, self.actuator_noise = weights, prior, actuator_noise
        self.held_tolerance = held_tolerance
        if actuator_noise is not None and weights is None:
            raise PrrucalError("--actuator-noise needs a tracker noise model (--tracker-noise, "
                               "robot.yaml tracker.noise, or sx,sy,sz columns): the two "
                               "noises are weighed against each other")
        model = start or kin.Model.nominal(robot)
        self.idx = candidate_parameters(model, kind)
        self.is_angle = np.array([model.catalogue[k].is_angle for k in self.idx])
        # ∂target/∂d_i = ∂target/∂(Li.P.offset): the offset adds to the reading
        self.setpoint_columns = [k for k, p in enumerate(model.catalogue)
                                 if p.name.endswith("P.offset")]
        # point covariances (tracker frame): only the actuator-noise whitening needs them
        self.cov = None if actuator_noise is None else covariances(weights.targets)
        base = register_base(robot, meas.base)
        reg = base or initial_registration(model, meas)
        self.base_names, src, dst = base_points(robot, base_sets(meas.base))
        self.base_A = np.array(src, float).reshape(-1, 3)
        self.base_y = np.array(dst, float).reshape(-1, 3)
        res = np.array(list(reg.residuals.values()))
        dof = 3 * res.size - 6
        self.base_sigma = float(np.sqrt(np.sum(res**2) / dof)) if dof > 0 else 0.0
        self.base_weighted = weights is not None and all(n in weights.base
                                                          for n in self.base_names)
        self.nuisance = base is not None and (self.base_weighted
                                              or self.base_sigma > BASE_SIGMA_MIN)
        if not self.nuisance:
            self.base_names, self.base_A, self.base_y = [], np.zeros((0, 3)), np.zeros((0, 3))
        self.base_noise = BaseNoise.of(weights is None, self.base_weighted,
                                       len(self.base_names), robot.base_reference_sigma,
                                       self.base_sigma)
        has_reg = reg.identified or self.nuisance
        self.n_reg = 6 if has_reg else 0
        self.probes = ProbeRows(robot, meas, orientation_noise)
        n_free = len(self.probes.unknowns)
        self.scale = np.concatenate([column_scale(model, self.idx, has_reg),
                                     np.full(n_free, ANGLE_SCALE)])
        self.names = [model.catalogue[k].name for k in self.idx] + (
            em.REGISTRATION_NAMES if has_reg else []) + self.probes.unknowns
        self.probe_columns = self.idx.size + self.n_reg + np.arange(n_free)
        self.first = self.evaluate(model, reg)
        self.weak: np.ndarray | None = None  # no prior: held at minimum norm (weak_settled)

    @property
    def has_registration(self) -> bool:
        return self.n_reg > 0

    def evaluate(self, model: kin.Model, reg: Registration,
                 start: kin.KinematicsResult | None = None,
                 mounts: np.ndarray | None = None) -> _State | None:
        """Prediction and residuals, or None when FK fails at some pose; FK from ``start``
        (the poses of a nearby model) when given; the probes' mountings ``mounts``."""
        pred = em.predict(model, self.meas.d, self.robot.target_array, start=start)
        if not pred.fk.solved.all():
            return None
        R_AB = pred.fk.T[:, :3, :3]
        mounts = self.probes.start(R_AB, reg) if mounts is None else mounts
        R_AP, e = self.probes.residuals(R_AB, reg, mounts)
        return _State(model, reg, pred, reg.to_base(self.meas.points) - pred.positions,
                      reg.to_base(self.base_y) - self.base_A, mounts, R_AP, e)

    def n_target(self, sel: np.ndarray) -> int:
        """Unknowns the target rows pay for in σ̂'s degrees of freedom: all of ``sel``, less
        REG.* when the base references' rows fit them (their scatter has its own 3M − 6)."""
        return int(np.sum(sel < self.idx.size)) if self.nuisance else int(sel.size)

    def sigma(self, st: _State, mask: np.ndarray, n: int) -> float:
        """Unweighted noise per coordinate √(‖r‖² / (m − n)) over ``mask`` (mm); pooled with
        the base references' residuals (and their 3M − 6 degrees of freedom)."""
        r = st.r[mask]
        ss, dof = float(np.sum(r**2)), r.size - n
        if self.base_names and self.base_noise.mode == "pooled":
            ss, dof = ss + float(np.sum(st.r_base**2)), dof + st.r_base.size - 6
        return float(np.sqrt(ss / max(dof, 1)))

    def _point_cov_A(self, st: _State) -> np.ndarray:
        """(N,K,3,3) the points' covariances in {A} axes, Rᵀ·C·R."""
        R = st.reg.R
        return R.T @ self.cov @ R

    def _setpoint_jacobian(self, st: _State) -> np.ndarray:
        """∂target/∂d (N,K,3,3) = P(p)·M[:, Li.P.offset]: the offset adds to the reading."""
        M_d = st.pred.platform[:, None][..., self.setpoint_columns]
        return em.point_motion_matrix(st.pred.positions) @ M_d

    def _target_whitening(self, st: _State, mask: np.ndarray, n_par: int) -> np.ndarray:
        """(m,3,3) W_A = W·R of the points in ``mask``, or I/σ̂ (unweighted); with actuator
        noise the whitening of each point's marginal covariance."""
        if self.actuator_noise is not None:
            return whitening(with_actuator_noise(self._point_cov_A(st)[mask],
                                                 self._setpoint_jacobian(st)[mask],
                                                 self.actuator_noise))
        if self.weights is not None:
            return self.weights.targets[mask] @ st.reg.R
        sigma = max(self.sigma(st, mask, n_par), 1e-12)
        return np.broadcast_to(np.eye(3) / sigma, (int(mask.sum()), 3, 3))

    def _base_whitening(self, st: _State, sigma: float) -> np.ndarray:
        """(M,3,3) of the base references: their noise model, else 1/σ
        (:meth:`~prrucal.fit.base_noise.BaseNoise.sigma`; ``sigma`` the pooled σ̂)."""
        if self.base_weighted:
            return np.array([self.weights.base[n] for n in self.base_names]) @ st.reg.R
        sigma = self.base_noise.sigma(st.r_base, sigma)
        return np.broadcast_to(np.eye(3) / sigma, (len(self.base_names), 3, 3))

    def _maps(self, st: _State, mask: np.ndarray, n_par: int | None,
              ) -> tuple[np.ndarray, np.ndarray | None]:
        """T (N,3K,6), each pose's rows as maps of its platform twist, zero for the points
        not in ``mask``, and the rows' residuals b (N,3K): P(p) per point unwhitened
        (``n_par`` None, no b), W·P(p) per point, or W_pose·P with actuator noise (a pose's
        points share its setpoints, W_pose couples them)."""
        N, K = mask.shape
        P = np.where(mask[..., None, None], em.point_motion_matrix(st.pred.positions), 0.0)
        r = np.where(mask[..., None], st.r, 0.0)
        if n_par is None:
            return P.reshape(N, 3 * K, 6), None
        if self.actuator_noise is None:
            W = np.zeros((N, K, 3, 3))
            W[mask] = self._target_whitening(st, mask, n_par)
            return (W @ P).reshape(N, 3 * K, 6), np.einsum("nkij,nkj->nki", W, r).reshape(N, -1)
        W = pose_whitening(self._point_cov_A(st), self._setpoint_jacobian(st), mask,
                           self.actuator_noise)
        return W @ P.reshape(N, 3 * K, 6), np.einsum("nab,nb->na", W, r.reshape(N, 3 * K))

    def blocks(self, st: _State, mask: np.ndarray, cols: np.ndarray,
                n_par: int | None = None) -> Iterator[np.ndarray]:
        """The rows of the points in ``mask`` over the unknowns ``cols`` (:meth:`_maps`:
        unwhitened without ``n_par``, else whitened and with b as the last column), then the
        6-D probes' orientation rows (whitened only), by blocks of about CHUNK_ROWS rows: the
        poses of a block in order, so M is never gathered."""
        T, b = self._maps(st, mask, n_par)
        keep_all, extra = np.repeat(mask, 3, axis=1), None  # extra: the registration's is T
        if self.probes.active:
            T, b, keep_all, extra = self.probes.stacked(
                T, b, keep_all, st.R_AP, st.e, mask, n_par is not None, self.n_reg,
                self.robot.platform_radius)
        N = mask.shape[0]
        per = max(CHUNK_ROWS // T.shape[1], 1)
        for s in range(0, N, per):
            part = slice(s, s + per)
            keep = keep_all[part].ravel()
            if not keep.any():
                continue
            out = np.empty((*T[part].shape[:2], cols.size + (b is not None)))
            platform_rows(T[part], st.pred.platform[part], self.idx, self.scale, cols,
                          out[..., :cols.size], None if extra is None else extra[part])
            if b is not None:
                out[..., -1] = b[part]
            yield out.reshape(-1, out.shape[-1])[keep]

    def rows(self, st: _State, mask: np.ndarray, sel: np.ndarray, cols: np.ndarray,
             prior: bool = True) -> Iterator[np.ndarray]:
        """The whitened system [A[:, cols] | b] by blocks (for
        :func:`~prrucal.fit.identifiability.triangular`): the base references and
        (``prior``) the prior rows of the estimated parameters ``sel``, then the targets of
        ``mask`` (:meth:`blocks`). The whole system is never held: memory of CHUNK_ROWS
        rows."""
        n_par = self.n_target(sel)
        first = [self.base_rows(st, mask, sel, cols)] if self.base_names else []
        if prior and self.prior is not None:
            first.append(self.prior_rows(st, sel, cols))
        if first:  # first: with them each stack of target rows has full rank (registration)
            yield np.vstack(first)
        yield from self.blocks(st, mask, cols, n_par)

    def base_rows(self, st: _State, mask: np.ndarray, sel: np.ndarray, cols: np.ndarray,
                  ) -> np.ndarray:
        """[A_b[:, cols] | b_b]: the whitened rows of the base references (REG.* only)."""
        Phi_b = np.zeros((len(self.base_names), 3, len(self.names)))
        reg = slice(self.idx.size, self.idx.size + 6)  # (6-D probes' mountings after it)
        Phi_b[..., reg] = em.point_motion_matrix(self.base_A) * self.scale[reg]
        Wb = self._base_whitening(st, max(self.sigma(st, mask, self.n_target(sel)), 1e-12))
        A = np.einsum("mij,mjn->min", Wb, Phi_b).reshape(-1, len(self.names))
        return np.column_stack([A[:, cols], np.einsum("mij,mj->mi", Wb, st.r_base).ravel()])

    def prior_rows(self, st: _State, sel: np.ndarray, cols: np.ndarray) -> np.ndarray:
        """[P[:, cols] | b]: one row (δε_k − 0)/σ_prior per estimated parameter of ``sel``."""
        par = sel[sel < self.idx.size]
        sp = self.prior.of(self.is_angle[par])
        P = np.zeros((par.size, len(self.names)))
        P[np.arange(par.size), par] = self.scale[par] / sp
        return np.column_stack([P[:, cols], -st.model.deviation[self.idx[par]] / sp])

    def weak_settled(self, st: _State, mask: np.ndarray, sel: np.ndarray) -> bool:
        """Whether the weak directions of the system at ``st`` are as many as those the fit
        held (always, with a prior); else they are taken anew, for another round (a noise
        estimate that fell with the fit determines more)."""
        if self.prior is not None:
            return True
        weak = weak_directions(triangular(self.rows(st, mask, sel, sel)))
        if self.weak is not None and weak.shape[1] == self.weak.shape[1]:
            return True
        self.weak = weak
        return False

    def scaled_values(self, st: _State, sel: np.ndarray) -> np.ndarray:
        """The unknowns ``sel`` now, scaled: parameter deviations from nominal; REG.* 0 (the
        registration is where the step starts from)."""
        x = np.zeros(sel.size)
        par = sel < self.idx.size
        x[par] = st.model.deviation[self.idx[sel[par]]] / self.scale[sel[par]]
        return x

    def m_rows(self, mask: np.ndarray) -> tuple[int, int]:
        """Rows of the targets in ``mask`` (and their orientations), of the base references."""
        return (3 * int(mask.sum()) + 3 * int(self.probes.measured_in(mask).sum()),
                3 * len(self.base_names))

    def step(self, st: _State, mask: np.ndarray, sel: np.ndarray, robust: bool,
             ) -> tuple[_State, float, float]:
        """One Gauss–Newton step on ``sel``; halved until FK succeeds at every pose.

        Returns the new state, the largest scaled step and the largest step in units of its
        own standard error (of the system the step solved: both from one R)."""
        R = triangular(self.rows(st, mask, sel, sel))  # of [A[:, sel] | b]
        if self.base_names:  # variance components: the base references' redundancy
            k = sel.size
            self.base_noise.update(self.base_rows(st, mask, sel, sel)[:, :-1], R[:k, :k])
        st.pred.platform = None  # a state stepped from is never linearised again: release it
        if robust:
            scaled = truncated_lstsq(R, ROBUST_SV)
        elif self.prior is None:
            if self.weak is None:
                self.weak = weak_directions(R)
            scaled = min_norm_step(R, self.scaled_values(st, sel), self.weak, self.solver)
        else:
            scaled = solve_step(R, self.solver)
        se = np.sqrt(np.diag(normal_inverse(R[:sel.size, :sel.size])))
        main = self.idx.size + self.n_reg
        for _ in range(8):
            step = np.zeros(len(self.names))
            step[sel] = scaled * self.scale[sel]
            new = self.evaluate(*_apply(st.model, st.reg, self.idx, step[:main]),
                                start=st.pred.fk,
                                mounts=self.probes.stepped(st.mounts, step[main:]))
            if new is not None:
                return new, float(np.max(np.abs(scaled))), float(np.max(np.abs(scaled) / se))
            scaled = scaled / 2
        raise PrrucalError(self._diverged(st, mask, step))

    def _diverged(self, st: _State, mask: np.ndarray, step: np.ndarray) -> str:
        """The refusal of a diverging fit: where FK fails, and its likely cause."""
        bad = ~em.predict(_apply(st.model, st.reg, self.idx, step[:self.idx.size])[0],
                          self.meas.d, self.robot.target_array, jacobian=False).fk.solved
        ids = ", ".join(self.meas.pose_ids[k] for k in np.flatnonzero(bad)[:5])
        e = np.linalg.norm(self.first.r, axis=2)[self.meas.mask]
        labels = [f"{self.meas.pose_ids[p]}/{self.robot.target_names[k]}"
                  for p, k in zip(*np.nonzero(self.meas.mask))]
        res = self.first.reg.residuals
        base_max = max(res.values()) if res and not self.first.reg.identified else None
        cause = dg.divergence_cause(e, labels, base_max, Fit.of(self.first.r[self.meas.mask]).rms,
                                    self._expected_rms())
        return (f"identification diverged: forward kinematics fails at pose(s) {ids} for "
                f"every step length; {cause}")

    def _expected_rms(self) -> float:
        """RMS target error that parameter errors of the held tolerance give (nominal
        Jacobian over the measured points, every candidate at its tolerance, RSS). The start
        state keeps no Jacobian (memory), so it is evaluated again: only a refusal needs it."""
        start = self.evaluate(self.first.model, self.first.reg)
        t = self.held_tolerance.of(self.is_angle) / self.scale[:self.idx.size]
        ss = sum(float(np.sum((A * t) ** 2)) for A in self.blocks(
            start, self.meas.mask, np.arange(self.idx.size)))
        return float(np.sqrt(ss / self.meas.mask.sum()))

    def converge(self, st: _State, mask: np.ndarray, sel: np.ndarray, robust: bool = False,
                 ) -> tuple[_State, int, bool, str]:
        """Steps until the largest scaled step is below STEP_TOL or every step below
        STEP_NEGLIGIBLE of its standard error, at most MAX_ITER; below STEP_FRACTION of it,
        steps go on only while they still halve (a fit converged to its own precision stops).

        Returns the state, the number of steps, whether it converged and how it stopped."""
        size = rel = prev = np.inf
        for it in range(1, MAX_ITER + 1):
            st, size, rel = self.step(st, mask, sel, robust)
            if size < STEP_TOL:
                return st, it, True, f"step below {STEP_TOL:g} (1 nm / 1 nrad)"
            if rel < STEP_NEGLIGIBLE:
                return st, it, True, f"every step below {STEP_NEGLIGIBLE:.1%} of its standard error"
            if rel < STEP_FRACTION and size > 0.5 * prev:
                return st, it, True, (f"every step below {STEP_FRACTION:.0%} of its standard "
                                      f"error and no longer shrinking (last: {rel:.2g} of "
                                      f"it, scaled {size:.2g})")
            prev = size if rel < STEP_FRACTION else np.inf
        if rel < STEP_FRACTION:
            return st, MAX_ITER, True, (f"every step below {STEP_FRACTION:.0%} of its "
                                        f"standard error (last: {rel:.2g} of it)")
        return st, MAX_ITER, False, (f"iteration limit ({MAX_ITER} steps) reached, last step "
                                     f"{rel:.2g} standard errors (tolerance "
                                     f"{STEP_FRACTION:g}), scaled {size:.2g}")

    def inliers(self, st: _State, sel: np.ndarray) -> np.ndarray:
        """Measured points whose whitened 3-D residual is ≤ OUTLIER_SIGMAS noise σ, or whose
        3-D residual is below MISFIT_FRACTION of the nominal model's RMS error."""
        measured = self.meas.mask
        n_par = self.n_target(sel)
        w = np.zeros(measured.shape)
        W = self._target_whitening(st, measured, n_par)
        w[measured] = np.linalg.norm(np.einsum("mij,mj->mi", W, st.r[measured]), axis=1)
        s = float(np.median(w[measured])) / CHI3_MEDIAN
        if self.weights is not None:
            s = max(s, 1.0)
        e = np.linalg.norm(np.where(measured[..., None], st.r, 0.0), axis=2)
        floor = MISFIT_FRACTION * Fit.of(self.first.r[measured]).rms
        return measured & ((w <= OUTLIER_SIGMAS * s) | (e <= floor)) & self.probes.inliers(
            st.e, self.first.e, measured.shape, (OUTLIER_SIGMAS, CHI3_MEDIAN, MISFIT_FRACTION))


def identify(robot: Robot, meas: Measurements, kind: str = "complete", solver: str = "tls",
             outliers: bool = True, start: kin.Model | None = None,
             weights: Weights | None = None, tolerance: Sizes = TOLERANCE,
             prior: Sizes | None = None, actuator_noise: float | None = None,
             fix: Sequence[str] = (), held_tolerance: Sizes | None = None,
             orientation_noise: float | None = None) -> Result:
    """Identify the geometric errors as ``prrucal identify`` does (its defaults; for its
    prior pass ``prior=default_prior(robot)``): FK → linearize → solve → update until the
    step is negligible. ``kind``: ``complete`` or ``u-ignored``; ``solver``: ``tls``/``ls``.

    The estimated set is the structurally identifiable one (plus REG.*), less the parameters
    ``fix`` names (glob patterns), held at nominal. With ``outliers``, gross errors of the
    nominal residuals are screened out, then a robust start (least squares truncated to the
    well-determined directions) finds the outliers; rounds re-test every point until the
    point set is stable. ``converged``: the steps became negligible and the point set
    settled. Points the measurement table flags (``off-shape``) are left out of the robust
    start and re-tested with the others. ``held_tolerance``: the held parameters' tolerance
    for the bias bounds (default: robot.yaml ``tolerances``, else the prior, else
    MANUFACTURING). ``orientation_noise``: the 1-sigma (rad) of a 6-D probe's orientation
    rows (default: robot.yaml ``tracker.noise.orientation``, else estimated).

    :returns: a ``Result``: ``.model`` (calibrated), ``.registration``, ``.status`` and
        ``.std_errors`` by name (mm, rad), ``.covariance`` over ``.estimated``, residual
        ``.before``/``.after`` (mm), ``.converged``; for :func:`save_calibration`.
    """
    if solver not in SOLVERS:
        raise PrrucalError(f"unknown solver '{solver}' (choose tls or ls)")
    if len(meas.base) >= 2:
        check_units(meas.base, robot)
    held_tol = held_tolerance or default_prior(robot) or prior or MANUFACTURING
    pb = _Problem(robot, meas, kind, solver, start, weights, prior, actuator_noise, held_tol,
                  orientation_noise)
    if pb.first is None:
        fk = kin.forward(start or kin.Model.nominal(robot), meas.d)
        bad = [f"{meas.pose_ids[k]} ({fk.status[k].replace('_', ' ')})"
               for k in np.flatnonzero(~fk.solved)]
        raise PrrucalError(f"no pose for the setpoints of {len(bad)} pose(s): "
                           f"{', '.join(bad[:5])}; check them against robot.yaml")
    fixed = dg.matched(fix, [p.name for p in pb.first.model.catalogue]) if fix else []
    sel = structural_identifiability(robot, kind, pb.first.reg.identified).identified
    sel = sel[[pb.names[k] not in fixed for k in sel]] if fixed else sel
    n_struct = sel.size
    if pb.nuisance:
        sel = np.concatenate([sel, pb.idx.size + np.arange(6)])
    sel = np.concatenate([sel, pb.probe_columns])
    mask = meas.mask.copy()
    max_rank = dg.max_rank(meas)
    if max_rank < n_struct:
        raise PrrucalError(dg.needed_poses(n_struct, meas, max_rank))
    checked = np.concatenate([sel[:n_struct], pb.probe_columns])
    data = analyse(triangular(pb.blocks(pb.first, mask, checked)),
                   DATA_RANK_TOL, rows=pb.m_rows(mask)[0])
    if data.rank < checked.size:
        if pb.probe_columns.size and analyse(triangular(pb.blocks(
                pb.first, mask, sel[:n_struct])), DATA_RANK_TOL,
                rows=pb.m_rows(mask)[0]).rank == n_struct:
            raise PrrucalError(pb.probes.unknown_mounting())
        raise PrrucalError(dg.needed_poses(checked.size, meas, data.rank))
    st, iterations = pb.first, 0
    # the start keeps only residuals (its Jacobian goes with the first step's state)
    pb.first = _State(st.model, st.reg, em.Prediction(st.pred.fk, st.pred.positions, None),
                      st.r, st.r_base, st.mounts, st.R_AP, st.e)
    if outliers:
        screened = mask.copy()
        screened[mask] = ~gross(np.linalg.norm(st.r[mask], axis=1))
        if meas.flagged is not None:  # flagged off-shape at import: re-tested after the start
            screened &= ~meas.flagged
        st, iterations, _, _ = pb.converge(st, screened, sel, robust=True)
        mask = pb.inliers(st, sel)
    for rnd in range(MAX_ROUNDS):
        st, its, converged, why = pb.converge(st, mask, sel)
        iterations += its
        if not converged:
            break
        new_mask = pb.inliers(st, sel) if outliers else mask
        if pb.weak_settled(st, new_mask, sel) and np.array_equal(new_mask, mask):
            why += " and the outlier set stable" if outliers else ""
            break
        if rnd == MAX_ROUNDS - 1:
            converged, why = False, (f"the outlier set still changed after {MAX_ROUNDS} "
                                     "rounds; statistics are of the last fitted set")
            break
        mask = new_mask
    res = _result(pb, st, mask, sel, kind, iterations, converged, why, tolerance)
    res.fixed = fixed
    return with_probes(res, pb.probes, st.e, st.mounts, mask)


def _result(pb: _Problem, st: _State, mask: np.ndarray, sel: np.ndarray, kind: str,
            iterations: int, converged: bool, why: str, tolerance: Sizes) -> Result:
    """Statistics, covariance, statuses and the unidentifiable combinations at the estimate.

    From R of the data rows [A_d[:, sel] | b_d] = Q·[R₁₁ ·; 0 ·]: χ² = ‖b_d‖²,
    C_data = (R₁₁ᵀR₁₁)⁻¹; the full system's C_s from the R of R₁₁ stacked on the prior rows;
    A_selᵀA_held (alias matrix) summed over the same blocks."""
    meas, names = pb.meas, pb.names
    rest = np.setdiff1d(np.arange(len(names)), sel)
    held = rest[rest < pb.idx.size]
    k = sel.size
    cross = np.zeros((k, held.size))

    def data_rows() -> Iterator[np.ndarray]:  # [A_sel | b] of [A_sel | A_held | b], and Σ cross
        nonlocal cross
        for B in pb.rows(st, mask, sel, np.concatenate([sel, held]), prior=False):
            cross += B[:, :k].T @ B[:, k:k + held.size]
            yield np.delete(B, np.s_[k:k + held.size], axis=1)

    R = triangular(data_rows())
    m_data, m_base = pb.m_rows(mask)
    dof = m_data + m_base - k
    chi2 = float(R[:, -1] @ R[:, -1]) / dof if dof > 0 else float("nan")
    inflate = max(1.0, chi2) if pb.weights is not None and np.isfinite(chi2) else 1.0
    R11 = R[:k, :k]
    R_s = R11 if pb.prior is None else triangular([R11, pb.prior_rows(st, sel, sel)[:, :k]])
    C_data = normal_inverse(R11) * inflate
    C_s = (normal_inverse(R_s) if pb.prior is not None else capped_inverse(R11)) * inflate
    C = C_s * np.outer(pb.scale[sel], pb.scale[sel])
    se_data = np.sqrt(np.diag(C_data)) * pb.scale[sel]
    alias = dg.alias_matrix(cross, C_s / inflate)
    bound = dg.bias_bounds(alias, pb.scale[sel], pb.scale[held],
                           pb.held_tolerance.of(pb.is_angle[held]))
    sv = np.linalg.svd(R11, compute_uv=False)
    status, combination, bias = {}, {}, {}
    sel_names = [names[k] for k in sel]
    for j, k in enumerate(sel):
        if k >= pb.idx.size:
            continue
        tol = tolerance.angle if pb.is_angle[k] else tolerance.length
        bias[names[k]] = float(bound[j])
        ok = se_data[j] <= tol and bound[j] <= tol
        status[names[k]] = "identified" if ok else "combination"
        if status[names[k]] == "combination":
            combination[names[k]] = [(sel_names[i], c) for i, c in confounded_with(C_data, j)]
    combos = combinations_r(triangular(pb.blocks(st, mask, np.concatenate([sel, rest]))),
                            sel, rest)
    prior = dg.prior_terms(pb, st.model, sel, C_data / inflate, C)
    base = bp.of_fit(lambda cols: triangular(B[:, :-1] for B in pb.blocks(
        st, mask, cols, pb.n_target(sel))), sel, held, pb.names, pb.is_angle,
        st.model.deviation[pb.idx], pb.held_tolerance.of(pb.is_angle),
        C_data * np.outer(pb.scale[sel], pb.scale[sel]), prior["prior_bias"])
    for j in held:
        status[names[j]] = "held"
    e = np.linalg.norm(st.r, axis=2)
    excluded = [(meas.pose_ids[p], pb.robot.target_names[k], float(e[p, k]))
                for p, k in zip(*np.nonzero(meas.mask & ~mask))]
    n_par = pb.n_target(sel)
    par = sel < pb.idx.size
    return Result(
        model=st.model, kind=kind, solver=pb.solver, registration=st.reg, unknowns=names,
        estimated=sel_names, status=status, combination=combination,
        unidentifiable={names[j]: [(names[k], c) for k, c in combos.get(int(j), [])]
                        for j in rest},
        std_errors=dict(zip(sel_names, map(float, np.sqrt(np.diag(C))))), covariance=C,
        rank=int(sel.size), condition=float(sv[0] / sv[-1]), poses=meas.n_poses,
        equations=int(m_data), iterations=iterations, converged=converged, stop_reason=why,
        before=Fit.of(pb.first.r[meas.mask]), after=Fit.of(st.r[mask]),
        sigma=pb.sigma(st, mask, n_par),
        base_sigma=pb.base_noise.result_sigma(st.r_base),
        chi2_dof=chi2 if pb.weights is not None else None,
        noise=(pb.weights.description if pb.weights is not None
               else "unweighted" + pb.base_noise.describe()) + (
            f" + actuator noise {pb.actuator_noise:g} mm (errors in variables)"
            if pb.actuator_noise is not None else ""),
        tolerance=tolerance, prior=pb.prior,
        fitted_poses=[meas.pose_ids[k] for k in np.flatnonzero(mask.any(axis=1))],
        outliers=excluded, registration_nuisance=pb.nuisance,
        data_std_errors=dict(zip(sel_names, map(float, se_data))),
        bias_bound=bias, held_tolerance=pb.held_tolerance,
        correlations=dg.correlations(C[np.ix_(par, par)],
                                     [n for n, p in zip(sel_names, par) if p]),
        base_parameters=base, **prior)
