"""The planner's linear system (:mod:`prrucal.plan.plan`): per-pose rows of the whitened,
scaled identification matrix, and the rows every pose set shares.

Columns as ``identify`` has them: the structurally identifiable parameters, then the six
REG.* terms, which are nuisance unknowns fixed by the base references' rows when robot.yaml
has three or more, else identified from the targets. Rows whitened by the noise model (unit
variance), so C = (ΦᵀΦ + P)⁻¹ is the covariance of the unknowns, P the shared information
(base references' rows, prior).
"""

from __future__ import annotations

import numpy as np

from ..errors import PrrucalError
from ..fit import identifiability as idf
from ..fit import uncertainty as unc
from ..measurement.noise import TrackerNoise, noise_model, whitening
from ..model import error_model as em
from ..model import kinematics as kin
from ..model.robot import Robot

Noise = unc.Noise

WORKSPACE_POSES = 1000
"""Reference poses (identifiability.reference_poses) over which the predicted RMS is taken."""


def columns(model: kin.Model, kind: str, registration: bool,
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(parameter indices, scales of all unknowns (REG.* last), the unknowns estimated: the
    structural set, with the six REG.* as nuisance unknowns when the base references fix
    the registration)."""
    idx = idf.candidate_parameters(model, kind)
    sel = idf.structural_identifiability(model.robot, kind, registration).identified
    if not registration:
        sel = np.concatenate([sel, idx.size + np.arange(6)])
    return idx, idf.column_scale(model, idx, True), sel


def rows(robot: Robot, zab: np.ndarray, kind: str, registration: bool,
         ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """At reachable poses: scaled target rows J (n, K, 3, L), target positions (n, K, 3) and
    platform poses (n, 4, 4) in {A}; and the reachability mask of zab (N,)."""
    ik = kin.inverse(kin.Model.nominal(robot), *np.asarray(zab, float).T)
    ok = ik.ok
    return (*pose_rows(robot, ik.coords[ok], ik.joints[ok], kind, registration), ok)


def pose_rows(robot: Robot, coords: np.ndarray, joints: np.ndarray, kind: str,
              registration: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`rows` at solved nominal poses: coordinates (n, 6) and joints (n, 3, 5) of IK."""
    model = kin.Model.nominal(robot)
    idx, scale, sel = columns(model, kind, registration)
    if coords.shape[0] == 0:
        K = len(robot.targets)
        return np.zeros((0, K, 3, sel.size)), np.zeros((0, K, 3)), np.zeros((0, 4, 4))
    T = kin.pose_matrix(coords)
    M = em.platform_error_matrix(model, coords, joints)
    positions = em.target_positions(T, robot.target_array)
    J = idf.scaled_columns(em.target_error_matrix(M, positions), positions, idx, scale,
                           True)[..., sel]
    return J, positions, T


def whitened(robot: Robot, J: np.ndarray, positions: np.ndarray, noise: Noise,
             ) -> tuple[np.ndarray, float]:
    """Rows W·J with WᵀW = C⁻¹, C the point covariance of the noise model (unit variance),
    and the typical σ per coordinate √(mean trace C / 3) (mm)."""
    origin = None if robot.tracker is None else robot.tracker.position
    cov = unc.noise_covariance(positions.reshape(-1, 3), noise, origin)
    W = whitening(cov).reshape(*positions.shape, 3)
    return W @ J, float(np.sqrt(np.mean(np.trace(cov, axis1=1, axis2=2)) / 3))


def compress(blocks: np.ndarray) -> np.ndarray:
    """Equivalent blocks (same BᵀB) with fewer rows: each block's non-zero rows first (in
    order), cut to the most any block has. Zero rows are the targets a pose does not see;
    blocks of more rows than columns become the L rows of S·Vᵀ (their SVD)."""
    r, L = blocks.shape[1:]
    if r > L:
        _, s, Vt = np.linalg.svd(blocks, full_matrices=False)
        return s[..., None] * Vt
    nonzero = np.any(blocks != 0.0, axis=2)
    keep = max(int(nonzero.sum(axis=1).max(initial=0)), 1)
    if keep == r:
        return blocks
    order = np.argsort(~nonzero, axis=1, kind="stable")[:, :keep]
    return np.take_along_axis(blocks, order[..., None], axis=1)


def workspace_rows(robot: Robot, kind: str, registration: bool,
                   ) -> tuple[np.ndarray, list[str]]:
    """(J_w (P, 3, L), names of the L unknowns): every target at WORKSPACE_POSES poses
    (uncertainty.workspace_jacobian), unscaled, as the tracker sees it through the
    registration (REG.* columns δφ × p + δt)."""
    model = kin.Model.nominal(robot)
    idx, _, sel = columns(model, kind, registration)
    names = [model.catalogue[k].name for k in idx] + em.REGISTRATION_NAMES
    names = [names[k] for k in sel]
    return unc.workspace_jacobian(model, names, robot, WORKSPACE_POSES,
                                  registration=True), names


def workspace(robot: Robot, kind: str, registration: bool, J: np.ndarray,
              names: list[str]) -> np.ndarray:
    """M = mean over workspace points of J_wᵀ J_w, in the scaled units of the rows.

    J_w: :func:`workspace_rows` (``J``, ``names``), as the tracker sees the targets through
    the registration when that is identified, else in {A} (REG.* columns zero: what validate
    measures through a file's own base references).
    """
    _, scale, sel = columns(kin.Model.nominal(robot), kind, registration)
    J = (J if registration else unc.in_frame(J, names)) * scale[sel]
    return np.einsum("pil,pim->lm", J, J) / J.shape[0]


def shared(robot: Robot, kind: str, registration: bool, noise: Noise,
           prior: idf.Sizes | None) -> tuple[np.ndarray, np.ndarray]:
    """(whitened base-reference rows (r0, L), prior information (L,)) of every pose set;
    ``noise``: the base references'."""
    model = kin.Model.nominal(robot)
    idx, scale, sel = columns(model, kind, registration)
    rows = np.zeros((0, sel.size))
    if not registration:
        refs = robot.base_reference_array
        origin = None if robot.tracker is None else robot.tracker.position
        Phi = idf.scaled_columns(np.zeros((refs.shape[0], 3, len(model.catalogue))), refs,
                                 idx, scale, True)[..., sel]
        W = whitening(unc.noise_covariance(refs, noise, origin))
        rows = (W @ Phi).reshape(-1, sel.size)
    weight = np.zeros(sel.size)
    if prior is not None:
        par = sel < idx.size
        is_angle = np.array([model.catalogue[k].is_angle for k in idx[sel[par]]])
        weight[par] = (scale[sel[par]] / prior.of(is_angle)) ** 2
    return rows, weight


def stacked(blocks: np.ndarray, base_rows: np.ndarray) -> np.ndarray:
    """The data rows of a set: its blocks, then the base references' rows."""
    return np.vstack([blocks.reshape(-1, blocks.shape[2]), base_rows])


def singular_values(blocks: np.ndarray, base_rows: np.ndarray) -> np.ndarray:
    """Singular values of the set's data rows (L,), zeros where it has fewer rows."""
    L = blocks.shape[2]
    s = np.linalg.svd(stacked(blocks, base_rows), compute_uv=False)
    return np.concatenate([s, np.zeros(L - s.size)])


def gram_singular_values(blocks: np.ndarray, base_rows: np.ndarray) -> np.ndarray:
    """Singular values from the L×L Gram matrix (fast; fine for condition numbers ≲ 1e7)."""
    B = stacked(blocks, base_rows)
    return np.sqrt(np.clip(np.linalg.eigvalsh(B.T @ B), 0.0, None))[::-1]


def full_rank(blocks: np.ndarray, unit: float, base_rows: np.ndarray) -> bool:
    """Whether identify would accept these poses (every identifiable pivot kept); ``unit``
    undoes the whitening (typical σ, mm), as identify's tolerance is in mm."""
    L = blocks.shape[2]
    if blocks.shape[0] * blocks.shape[1] + base_rows.shape[0] < L:
        return False
    return idf.analyse(unit * stacked(blocks, base_rows), idf.DATA_RANK_TOL).rank == L


def base_floor(robot: Robot, noise: Noise) -> float:
    """RMS target error in {A} (mm) that the base references' noise alone leaves, whatever
    the poses: the registration's covariance C_r (weighted rigid fit of the references,
    uncertainty.registration_covariance) at the workspace targets, √mean trace(P·C_r·Pᵀ)
    with P = [−[p]×, I]. 0 without base references (the registration is then identified)."""
    refs = robot.base_reference_array
    if refs.shape[0] < 3:
        return 0.0
    origin = None if robot.tracker is None else robot.tracker.position
    C_r = unc.registration_covariance(refs, unc.noise_covariance(refs, noise, origin),
                                      weighted=True)
    J = unc.workspace_jacobian(kin.Model.nominal(robot), em.REGISTRATION_NAMES, robot,
                               WORKSPACE_POSES, registration=True)
    return unc.accuracy(J, C_r)[0]


def resolve_noise(robot: Robot, noise: Noise | None) -> Noise:
    """``noise`` if given, else robot.yaml ``tracker.noise``, else σ = 0.01 mm (as simulate)."""
    spherical = noise if isinstance(noise, TrackerNoise) else None
    sigma, spherical = noise_model(robot, None if spherical else noise, spherical)
    if spherical is None and not sigma > 0:
        raise PrrucalError(f"the noise must be a positive number of mm, got {sigma}")
    return spherical or sigma


def resolve_base_noise(robot: Robot, noise: Noise, base_noise: float | None) -> Noise:
    """The base references' noise: ``base_noise`` (mm per coordinate) if given, else
    robot.yaml ``base_reference_sigma``, else ``noise`` (the targets')."""
    sigma = robot.base_reference_sigma if base_noise is None else base_noise
    if sigma is None:
        return noise
    if not (np.isfinite(sigma) and sigma > 0):
        raise PrrucalError(f"the base references' noise must be a positive number of mm, "
                           f"got {sigma}")
    return float(sigma)


def describe_noise(noise: Noise) -> str:
    if isinstance(noise, TrackerNoise):
        return f"tracker {noise.spec()} (mm, µrad)"
    return f"σ = {noise:g} mm per coordinate"
