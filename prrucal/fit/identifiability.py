"""Identifiability (README: The model): which parameters a pose set determines.

The unknowns are scaled to typical sizes (1 mm, 1 mrad); pivoted QR of the scaled
identification matrix gives the numerical rank, the identifiable set and, for the rest, the
identified parameters that absorb their effect.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from ..errors import PrrucalError
from ..measurement.registration import Registration
from ..model import error_model as em
from ..model import kinematics as kin
from ..model.robot import Robot
from ..options import parse_fields
from .pivoted_qr import pivoted_qr

MODELS = ("complete", "u-ignored")
ANGLE_SCALE = 1e-3
"""Typical size of an angle error (rad); lengths use 1 mm."""
RANK_TOL = 3e-5
"""A pivot with |R_kk|/√m below this is not identifiable: 1 mm or 1 mrad of that combination
moves the targets by less than RANK_TOL mm RMS (0.03 µm) beyond what the others absorb."""
DATA_RANK_TOL = 3e-6
"""The measured poses must keep every structurally identifiable pivot above this (mm RMS)."""


def candidate_parameters(model: kin.Model, kind: str) -> np.ndarray:
    """Indices of the parameters a model kind may identify (never passive offsets)."""
    if kind not in MODELS:
        raise PrrucalError(f"unknown model '{kind}' (choose {' or '.join(MODELS)})")
    return np.array([k for k, p in enumerate(model.catalogue)
                     if not p.passive_offset and not (kind == "u-ignored" and p.u_defect)])


def column_scale(model: kin.Model, idx: np.ndarray, registration: bool) -> np.ndarray:
    """Typical sizes of the unknowns: 1 mm for lengths, ANGLE_SCALE rad for angles."""
    s = [ANGLE_SCALE if model.catalogue[k].is_angle else 1.0 for k in idx]
    if registration:
        s += [ANGLE_SCALE] * 3 + [1.0] * 3
    return np.array(s)


@dataclass
class Identifiability:
    """Which unknowns the pose set determines (indices into the unknown list)."""

    rank: int
    identified: np.ndarray
    unidentifiable: np.ndarray
    pivots: np.ndarray
    """(column, |R_kk|/√m) of the pivoted QR in pivot order, (n, 2): how strongly each
    successive column is determined beyond the ones before it (mm RMS per 1 mm / 1 mrad)."""


def analyse(Phi_s: np.ndarray, tol: float = RANK_TOL, rows: int | None = None,
            ) -> Identifiability:
    """Pivoted QR of the scaled identification matrix Φ_s (m rows, README: The model), or of
    its R (:func:`triangular`) with ``rows`` = m: the same pivots, Q being orthogonal.

    The numerical rank counts pivots with |R_kk|/√m > ``tol`` (mm RMS per 1 mm / 1 mrad).
    """
    R, piv = pivoted_qr(Phi_s)
    diag = np.abs(np.diag(R)) / np.sqrt(max(Phi_s.shape[0] if rows is None else rows, 1))
    rank = int(np.sum(diag > tol))
    return Identifiability(rank, np.sort(piv[:rank]), np.sort(piv[rank:]),
                           np.column_stack([piv, diag]))


def combinations(Phi_s: np.ndarray, ident: np.ndarray, rest: np.ndarray,
                 ) -> dict[int, list[tuple[int, float]]]:
    """For each column j of ``rest``: the largest coefficients c of Φ_s[:, j] ≈ Φ_s[:, ident]·c."""
    if rest.size == 0 or ident.size == 0:
        return {}
    return combinations_r(reduced(Phi_s, np.concatenate([ident, rest])), ident, rest)


def combinations_r(R: np.ndarray, ident: np.ndarray, rest: np.ndarray,
                   ) -> dict[int, list[tuple[int, float]]]:
    """:func:`combinations` from R = [R₁₁ R₁₂; 0 R₂₂] of [Φ_s[:, ident] | Φ_s[:, rest]]:
    c = R₁₁⁻¹·R₁₂ = lstsq(Φ_i, Φ_r)."""
    if rest.size == 0 or ident.size == 0:
        return {}
    k = ident.size
    coef = np.linalg.lstsq(R[:k, :k], R[:k, k:], rcond=None)[0]
    out = {}
    for c, j in enumerate(rest):
        order = np.argsort(-np.abs(coef[:, c]))[:4]
        out[int(j)] = [(int(ident[k]), float(coef[k, c])) for k in order
                       if abs(coef[k, c]) > 1e-3]
    return out


def reference_poses(robot: Robot, n: int = 150, seed: int = 12345) -> np.ndarray:
    """Random (z, α, β) (n,3) spread over the robot's limits, reachable under the nominal model.

    Draws of 4n uniform poses, solved in order a part at a time, until n are reachable.
    """
    rng = np.random.default_rng(seed)
    model = kin.Model.nominal(robot)
    found: list[np.ndarray] = []
    count = 0
    while count < n:
        zab = np.column_stack([rng.uniform(*robot.z_limits, 4 * n),
                               rng.uniform(-robot.tilt, robot.tilt, (4 * n, 2))])
        start = 0
        while start < zab.shape[0] and count < n:
            part = zab[start:start + (n - count) + (n - count) // 4 + 8]
            start += part.shape[0]
            found.append(part[kin.inverse(model, *part.T).ok])
            count += found[-1].shape[0]
    return np.vstack(found)[:n] if found else np.zeros((0, 3))


CHUNK_ROWS = 20000
"""Rows (or points) per block of :func:`reduced` and :func:`scaled_columns`: their extra
memory is about this many rows, not all of them."""


def scaled_columns(jacobian: np.ndarray, positions: np.ndarray, idx: np.ndarray,
                   scale: np.ndarray, registration: bool, mask: np.ndarray | None = None,
                   ) -> np.ndarray:
    """(…,3,n) scaled unknown columns: target Jacobian (…,3,72) restricted to ``idx`` (and
    to the points in ``mask``, then (m,3,n)), then the registration's columns [−[p]×, I] when
    it is identified, times ``scale``. One array, filled in place."""
    k = idx.size
    if mask is not None:
        rows = np.flatnonzero(mask.ravel())
        jacobian = jacobian.reshape(-1, *jacobian.shape[-2:])
        positions = positions.reshape(-1, 3)[rows]
    out = np.empty((*(jacobian.shape[:-1] if mask is None else (rows.size, 3)),
                    k + (6 if registration else 0)))
    if mask is None:
        np.take(jacobian, idx, axis=-1, out=out[..., :k])
    else:  # rows and columns taken together, CHUNK_ROWS points at a time: no (m,3,72) copy
        for start in range(0, rows.size, CHUNK_ROWS):
            part = rows[start:start + CHUNK_ROWS, None, None]
            out[start:start + CHUNK_ROWS, :, :k] = jacobian[part, np.arange(3)[:, None], idx]
    if registration:
        out[..., k:] = em.point_motion_matrix(positions)
    out *= scale
    return out


def platform_rows(T: np.ndarray, platform: np.ndarray, idx: np.ndarray, scale: np.ndarray,
                  cols: np.ndarray, out: np.ndarray | None = None,
                  extra: np.ndarray | None = None) -> np.ndarray:
    """(B,R,c) scaled columns ``cols`` of the unknowns (parameters ``idx``, then the six
    registration terms) for rows that see the platform twist δX through T (B,R,6) per pose:
    T·M[:, idx[j]] for a parameter j, M (B,6,72) the platform error matrix
    (:mod:`prrucal.model.error_model`), T[:, :, j − idx.size] for a registration term, times
    scale[j]; into ``out`` if given. With T = W·P(p), P(p) = [−[p]×, I] (δp = δv + δω × p)
    of each point of a pose, these are the pose's whitened rows of the target Jacobian,
    which is never formed. ``extra`` (B,R,E): the rows of the unknowns after the parameters
    when they are not just the registration's (a 6-D probe's mounting angles)."""
    X = T if extra is None else extra
    k = idx.size
    par = cols < k
    n_par = int(par.sum())
    out = np.empty((*T.shape[:2], cols.size)) if out is None else out
    if par[:n_par].all():  # the parameters first, as the estimated set is ordered
        np.matmul(T, platform[:, :, idx[cols[:n_par]]], out=out[..., :n_par])
        out[..., n_par:] = X[..., cols[n_par:] - k]
    else:  # both, then in the order of cols
        both = np.concatenate([T @ platform[:, :, idx[cols[par]]], X[..., cols[~par] - k]],
                              axis=-1)
        out[...] = both[..., np.where(par, np.cumsum(par) - 1, n_par + np.cumsum(~par) - 1)]
    out *= scale[cols]
    return out


def identification_system(pred: em.Prediction, r: np.ndarray, mask: np.ndarray,
                          idx: np.ndarray, scale: np.ndarray, reg: Registration,
                          ) -> tuple[np.ndarray, np.ndarray]:
    """Scaled Φ (m, n) (parameters ``idx``, then the registration if identified) and the
    residual vector (m,) over the points in ``mask``."""
    Phi = scaled_columns(pred.jacobian[mask], pred.positions[mask], idx, scale, reg.identified)
    return Phi.reshape(-1, Phi.shape[-1]), r[mask].reshape(-1)


_STRUCTURAL: dict[tuple, Identifiability] = {}


def _geometry_key(robot: Robot) -> tuple:
    """What structural identifiability depends on: geometry, limits, targets."""
    return (robot.base_radius, robot.platform_radius, robot.link1, robot.link2,
            robot.reference_height, robot.actuator_limits, robot.z_limits, robot.tilt,
            robot.u_joint_limit, robot.max_condition,
            tuple((k, tuple(v)) for k, v in robot.targets.items()),
            tuple((k, None if R is None else tuple(R.ravel())) for k, R in robot.probes.items()))


_REFERENCE: dict[tuple, em.Prediction] = {}


def _reference_prediction(robot: Robot) -> em.Prediction:
    """The nominal model's targets and platform error matrix at the reference poses, from
    their IK (exact for the nominal model: no FK needed); kept per geometry."""
    key = _geometry_key(robot)
    if key not in _REFERENCE:
        model = kin.Model.nominal(robot)
        ik = kin.inverse(model, *reference_poses(robot).T)
        _REFERENCE[key] = em.Prediction(
            ik, em.target_positions(ik.T, robot.target_array),
            em.platform_error_matrix(model, ik.coords, ik.joints))
    return _REFERENCE[key]


def structural_orientation_rows(robot: Robot, R_AB: np.ndarray, M: np.ndarray,
                                scale: np.ndarray, registration: bool) -> np.ndarray:
    """(3·n·J, k) the scaled orientation rows (:mod:`prrucal.model.orientation`, e = 0) of
    the J 6-D probes at n poses R_AB (n,3,3), M (n,6,k) the parameters' platform columns;
    then the registration's when identified."""
    out = []
    for R in robot.probes.values():
        R_AP = R_AB if R is None else R_AB @ R
        T = np.zeros((R_AB.shape[0], 3, 6))
        T[..., :3] = np.swapaxes(R_AP, -1, -2)
        out.append(np.concatenate([T @ M, *([T] if registration else [])], -1) * scale)
    return np.concatenate(out).reshape(-1, scale.size)


def structural_system(robot: Robot, kind: str, registration: bool) -> tuple[np.ndarray, list[str]]:
    """Scaled Φ_s over the reference poses and the names of its columns (the model kind's
    candidate parameters, then ``REG.*`` when the registration is identified)."""
    model = kin.Model.nominal(robot)
    pred = _reference_prediction(robot)
    idx = candidate_parameters(model, kind)
    reg = Registration(np.eye(3), np.zeros(3), registration)
    mask = np.ones(pred.positions.shape[:2], bool)
    scale = column_scale(model, idx, registration)
    Phi_s, _ = identification_system(pred, pred.positions * 0, mask, idx, scale, reg)
    if robot.probes:  # a 6-D probe's orientation rows, in mm at the platform's rim
        rows = structural_orientation_rows(robot, pred.fk.T[:, :3, :3], pred.platform[:, :, idx],
                                           scale, registration)
        Phi_s = np.vstack([Phi_s, robot.platform_radius * rows])
    names = [model.catalogue[k].name for k in idx]
    return Phi_s, names + (em.REGISTRATION_NAMES if registration else [])


def structural_identifiability(robot: Robot, kind: str, registration: bool) -> Identifiability:
    """Identifiability of a model kind over reference poses spread across the workspace."""
    key = (_geometry_key(robot), kind, registration)
    if key not in _STRUCTURAL:
        _STRUCTURAL[key] = analyse(structural_system(robot, kind, registration)[0])
    return _STRUCTURAL[key]


# ---------------------------------------------------------------- what the data determine

ACTIONABLE = ("P.offset", "R2.a", "U1.a")
"""Parameters a user may want to correct on the machine: actuator offsets, link lengths."""


@dataclass(frozen=True)
class Sizes:
    """One size for lengths (mm) and one for angles (rad): a tolerance or a prior's σ."""

    length: float
    angle: float

    def of(self, is_angle: np.ndarray) -> np.ndarray:
        return np.where(is_angle, self.angle, self.length)


TOLERANCE = Sizes(0.05, 0.05e-3)
"""Default: a parameter is *identified* when its standard error is ≤ 0.05 mm / 0.05 mrad."""


def parse_sizes(text: str, option: str) -> Sizes:
    """``length=MM,angle=MRAD`` (both > 0) for ``option`` (e.g. ``--tolerance``)."""
    f = parse_fields(text, option, ("length", "angle"), "length=MM,angle=MRAD",
                     "length=0.05,angle=0.05")
    return Sizes(f["length"], f["angle"] * 1e-3)


def default_prior(robot: Robot) -> Sizes | None:
    """The prior ``prrucal identify`` uses when ``--prior`` is not given: robot.yaml
    ``tolerances`` as 1-sigma about nominal.

    Example: ``prrucal.identify_errors(robot, measured, prior=prrucal.default_prior(robot))``.

    :returns: the sizes (length mm, angle rad), or None when robot.yaml has no
        ``tolerances`` (then the fit has no prior, as the command's).
    """
    t = robot.tolerances
    return None if t is None else Sizes(t.length, t.angle)


def prior_option(text: str | None, robot: Robot) -> Sizes | None:
    """The prior of a ``--prior`` option: 'none', length=MM,angle=MRAD, or (absent)
    :func:`default_prior` (robot.yaml ``tolerances``), as ``identify`` and ``study`` use."""
    if text is not None and text.strip().lower() == "none":
        return None
    if text is not None:
        return parse_sizes(text, "--prior")
    return default_prior(robot)


CHOLESKY_RCOND = 1e-6
"""A block whose Cholesky factor (columns scaled to unit norm) has σ_min/σ_max below this is
factored by Householder instead: Cholesky QR twice is as accurate up to κ ≈ 1e7."""


def triangular(blocks: Iterable[np.ndarray]) -> np.ndarray:
    """R (≤ n × n, upper) of A = Q·R for A the stack of the row ``blocks`` (each (rows, n)),
    neither Q nor A ever held: R of the R so far stacked on the next block (:func:`block_r`;
    a first block that fixes every column keeps each stack full rank for its Cholesky QR).
    R has A's singular values and right singular vectors, RᵀR = AᵀA, and for A = [X | b]
    its last column is Qᵀb (‖R[:, -1]‖ = ‖b‖). Memory linear in n, not in the rows."""
    R = None
    for A in blocks:
        R = block_r(A) if R is None else stacked_r(R, A)
    return R


PRECONDITIONED_COND = 4.0
"""The largest κ of [I; X] (X = A·R⁻¹) that :func:`stacked_r` factors in one pass."""


def stacked_r(R: np.ndarray, A: np.ndarray) -> np.ndarray:
    """R of [R; A], the R so far stacked on a block: Cholesky QR of [R; A]·R⁻¹ = [I; X],
    X = A·R⁻¹, so [R; A] = Q·L·R with L = chol(I + XᵀX) — one pass of the block, R already
    doing what the first pass of :func:`block_r` does, and as accurate while κ(L) is below
    PRECONDITIONED_COND (blocks alike, as the target rows are). Else :func:`block_r` of the
    stack (R singular or not square, or a block unlike the rows so far)."""
    n = R.shape[1]
    if R.shape[0] == n and np.all(np.abs(np.diag(R)) > 0):
        X = A @ np.linalg.inv(R)
        G = X.T @ X
        G[np.diag_indices(n)] += 1.0
        try:
            L = np.linalg.cholesky(G)
            s = np.linalg.svd(L, compute_uv=False)
            if s[0] < PRECONDITIONED_COND * s[-1]:
                return L.T @ R
        except np.linalg.LinAlgError:
            pass
    return block_r(np.vstack([R, A]))


def block_r(A: np.ndarray) -> np.ndarray:
    """R of one block A (rows, n), by Cholesky QR twice of A with unit columns: A·D⁻¹ = Q₁·R₁
    with R₁ = chol(D⁻¹·AᵀA·D⁻¹), then Q₁ = A·D⁻¹·R₁⁻¹ = Q·R₂ with R₂ = chol(Q₁ᵀQ₁), so
    R = R₂·R₁·D; three matrix products, as accurate as Householder while κ(R₁) is below
    1/CHOLESKY_RCOND. Householder (:func:`householder_r`) when it is not, for fewer rows
    than columns, or with a zero column."""
    G = A.T @ A
    d = np.sqrt(np.diag(G))
    if A.shape[0] < A.shape[1] or not np.all(d > 0):
        return householder_r(A)
    try:
        R1 = np.linalg.cholesky(G / np.outer(d, d)).T
        s = np.linalg.svd(R1, compute_uv=False)
    except np.linalg.LinAlgError:
        return householder_r(A)
    if not s[-1] > CHOLESKY_RCOND * s[0]:
        return householder_r(A)
    Q1 = A @ (np.linalg.inv(R1) / d[:, None])
    return (np.linalg.cholesky(Q1.T @ Q1).T @ R1) * d


HOUSEHOLDER_ROWS = 1000
"""Rows per step of :func:`householder_r`: its panels then stay in the processor's cache."""


def householder_r(A: np.ndarray) -> np.ndarray:
    """R of A by Householder QR (numpy's), HOUSEHOLDER_ROWS rows at a time: R of the R so
    far stacked on the next rows."""
    R = np.linalg.qr(A[:HOUSEHOLDER_ROWS], mode="r")
    for start in range(HOUSEHOLDER_ROWS, A.shape[0], HOUSEHOLDER_ROWS):
        R = np.linalg.qr(np.vstack([R, A[start:start + HOUSEHOLDER_ROWS]]), mode="r")
    return R


def reduced(A: np.ndarray, cols: np.ndarray | None = None, b: np.ndarray | None = None,
            ) -> np.ndarray:
    """R (≤ n × n) of [A[:, cols] | b] (:func:`triangular`, by blocks of CHUNK_ROWS rows)."""
    def blocks():
        for start in range(0, max(A.shape[0], 1), CHUNK_ROWS):
            part = A[start:start + CHUNK_ROWS]
            part = part if cols is None else part[:, cols]
            yield part if b is None else np.column_stack([part, b[start:start + CHUNK_ROWS]])

    return triangular(blocks())


def normal_inverse(R: np.ndarray) -> np.ndarray:
    """(AᵀA)⁻¹ = (RᵀR)⁻¹ of a full-column-rank system A from its R (n × n, :func:`triangular`),
    by the SVD of R."""
    _, s, Vt = np.linalg.svd(R, full_matrices=False)
    C = (Vt.T / s**2) @ Vt
    return (C + C.T) / 2


def confounded_with(C: np.ndarray, j: int) -> list[tuple[int, float]]:
    """Column j as a combination of the others: Φ_j ≈ Σ_k c_k·Φ_k with c_k = −C_kj / C_jj
    (C = (ΦᵀΦ)⁻¹, the partitioned-inverse form of the regression of Φ_j on the others);
    all of them, largest |c_k| first (the combination is only right in full)."""
    c = -C[:, j] / C[j, j]
    c[j] = 0.0
    order = np.argsort(-np.abs(c))
    return [(int(k), float(c[k])) for k in order if k != j]
