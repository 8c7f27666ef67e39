"""The manipulator: batch inverse and forward kinematics for any parameter vector.

Poses are task coordinates (x, y, z, α, β, γ) with R_AB = Rx(α)·Ry(β)·Rz(γ) (README: frames);
arrays are batch-first, angles in radians, lengths in mm.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import closure as cl
from . import limb as lb
from .robot import LIMB_AZIMUTHS, Robot

NEWTON_TOL = 1e-11
"""Closure residual (mm, and rad × platform radius) at which Newton stops."""
NEWTON_MAX_ITER = 30
SOLVED = ("ok", "actuator_limit", "workspace_limit", "singular", "u_joint_limit")
"""Statuses of poses that exist (the others: no_solution, not_converged, other_assembly)."""
STATUS_WORDS = {
    "ok": "reachable",
    "actuator_limit": "actuator beyond limits.actuator",
    "workspace_limit": "outside the workspace limits",
    "no_solution": "no solution (link 1 cannot reach, or a value is not a number)",
    "singular": "near a singularity (condition above limits.condition)",
    "u_joint_limit": "U joint beyond limits.u_joint",
    "not_converged": "kinematics not converged",
    "other_assembly": "in another assembly mode than the design one",
}
"""Each status in plain words, for messages."""


@dataclass(frozen=True)
class Model:
    """A robot and a full parameter vector (nominal + deviation), 24 entries per limb."""

    robot: Robot
    params: np.ndarray
    catalogue: list[lb.Parameter] = field(repr=False, default_factory=list)

    @classmethod
    def nominal(cls, robot: Robot) -> Model:
        cat = lb.catalogue(robot)
        return cls(robot, np.array([p.nominal for p in cat]), cat)

    def with_deviation(self, deviation: np.ndarray) -> Model:
        """The model with ``deviation`` (72,) added to the nominal parameters."""
        nominal = np.array([p.nominal for p in self.catalogue])
        return Model(self.robot, nominal + np.asarray(deviation, float), self.catalogue)

    @property
    def deviation(self) -> np.ndarray:
        return self.params - np.array([p.nominal for p in self.catalogue])

    @property
    def is_nominal(self) -> bool:
        return not np.any(self.deviation)

    def limb_params(self, i: int) -> np.ndarray:
        return self.params[i * lb.PARAMS_PER_LIMB:(i + 1) * lb.PARAMS_PER_LIMB]


_ELEMENTS = [lb.limb_elements(i) for i in range(3)]


def limb_pose(model: Model, i: int, joints: np.ndarray) -> np.ndarray:
    """End pose (N,4,4) of limb ``i`` at ``joints`` (N,5)."""
    return lb.chain(_ELEMENTS[i], model.limb_params(i), joints, False)[0]


def limb_jacobians(model: Model, i: int, joints: np.ndarray, parameters: bool = True,
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]:
    """End pose and J_a (N,6), J_p (N,6,4), J_ε (N,6,24) of limb ``i`` (README: The model).

    With ``parameters=False`` J_ε is None (faster: joint twists only).
    """
    T, J_joint, J_eps = lb.chain(_ELEMENTS[i], model.limb_params(i), joints, parameters)
    return T, J_joint[:, :, 0], J_joint[:, :, 1:], J_eps


def limb_twists_t(model: Model, i: int, joints: np.ndarray, parameters: bool = True,
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """:func:`limb_jacobians` with the batch last (:func:`prrucal.model.limb.chain_t`):
    joints (5, N) → end frames (3,4,N), joint twists (6,5,N) = [J_a, J_p], J_ε (6,24,N)."""
    return lb.chain_t(_ELEMENTS[i], model.limb_params(i), joints, parameters)


# ---------------------------------------------------------------- poses


def euler_matrix(angles: np.ndarray) -> np.ndarray:
    """(N,3) (α, β, γ) → (N,3,3) Rx(α)·Ry(β)·Rz(γ) (scipy "XYZ", written out for speed)."""
    R = cl.euler_t(np.moveaxis(np.asarray(angles, float), -1, 0))
    return np.ascontiguousarray(np.moveaxis(R, (0, 1), (-2, -1)))


def pose_matrix(coords: np.ndarray) -> np.ndarray:
    """(N,6) (x, y, z, α, β, γ) → (N,4,4) homogeneous T_AB."""
    coords = np.atleast_2d(coords)
    T = np.zeros((coords.shape[0], 4, 4))
    T[:, :3, :3] = euler_matrix(coords[:, 3:])
    T[:, :3, 3] = coords[:, :3]
    T[:, 3, 3] = 1.0
    return T


def euler_angles(R: np.ndarray) -> np.ndarray:
    """(N,3,3) Rx(α)·Ry(β)·Rz(γ) → (N,3) (α, β, γ), |β| < π/2 (the inverse of euler_matrix):
    α = atan2(−R₁₂, R₂₂), β = atan2(R₀₂, √(R₀₀² + R₀₁²)), γ = atan2(−R₀₁, R₀₀)."""
    return np.stack([np.arctan2(-R[:, 1, 2], R[:, 2, 2]),
                     np.arctan2(R[:, 0, 2], np.hypot(R[:, 0, 0], R[:, 0, 1])),
                     np.arctan2(-R[:, 0, 1], R[:, 0, 0])], axis=-1)


def rotvec_matrix(w: np.ndarray) -> np.ndarray:
    """(…,3) rotation vector w = θ·u → (…,3,3) exp([w]×) (Rodrigues:
    I + sin θ·[u]× + (1 − cos θ)·[u]×²; sin θ/θ and (1 − cos θ)/θ² by series near 0)."""
    w = np.asarray(w, float)
    th2 = np.sum(w * w, axis=-1)[..., None, None]
    th = np.sqrt(th2)
    small = th2 < 1e-12
    safe = np.where(small, 1.0, th)
    a = np.where(small, 1.0 - th2 / 6.0, np.sin(safe) / safe)
    b = np.where(small, 0.5 - th2 / 24.0, (1.0 - np.cos(safe)) / safe**2)
    x, y, z = np.moveaxis(w, -1, 0)
    zero = np.zeros_like(x)
    K = np.stack([np.stack([zero, -z, y], -1), np.stack([z, zero, -x], -1),
                  np.stack([-y, x, zero], -1)], -2)
    return np.eye(3) + a * K + b * (K @ K)


def pose_coords(T: np.ndarray) -> np.ndarray:
    """(N,4,4) → (N,6) (x, y, z, α, β, γ)."""
    return np.hstack([T[:, :3, 3], euler_angles(T[:, :3, :3])])


def coordinate_twist_map(coords: np.ndarray) -> np.ndarray:
    """E (N,6,6) with δX = E·δcoords, δX the spatial twist (δω; δv), δv = δp + p × δω."""
    return lb.batch_first(cl.twist_map_t(np.asarray(coords, float).T))


def closure_residual(T_limb: np.ndarray, T: np.ndarray) -> np.ndarray:
    """Spatial error twist (N,6) taking T to T_limb, to first order: (vee(skew ΔR); Δp)."""
    return cl.residual_t(np.moveaxis(T_limb[:, :3], 0, -1), np.moveaxis(T[:, :3, :3], 0, -1),
                       T[:, :3, 3].T).T


# ---------------------------------------------------------------- results


@dataclass
class KinematicsResult:
    """Poses (N,6) with joints (N,3,5) = (d, q1..q4) per limb, and per-pose status."""

    coords: np.ndarray
    joints: np.ndarray
    status: np.ndarray
    """'ok', 'actuator_limit', 'workspace_limit' (outside limits.z or limits.tilt),
    'no_solution', 'singular', 'u_joint_limit', 'not_converged', 'other_assembly' (FK closed
    in another assembly mode than the design one)."""
    condition: np.ndarray
    """Condition number of the scaled 6×6 wrench matrix (inf where not computed)."""

    @property
    def d(self) -> np.ndarray:
        return self.joints[:, :, 0]

    @property
    def ok(self) -> np.ndarray:
        return self.status == "ok"

    @property
    def solved(self) -> np.ndarray:
        """A pose exists (it may still be flagged: actuator limit, singular, U-joint limit)."""
        return np.isin(self.status, SOLVED)

    @property
    def T(self) -> np.ndarray:
        return pose_matrix(self.coords)


# ---------------------------------------------------------------- nominal closed form


def _to_limb(v: np.ndarray, i: int) -> np.ndarray:
    """Vectors (N,3) in {A} → limb frame {L_i} (turned by φ_i about z)."""
    c, s = np.cos(LIMB_AZIMUTHS[i]), np.sin(LIMB_AZIMUTHS[i])
    return np.stack([c * v[:, 0] + s * v[:, 1], -s * v[:, 0] + c * v[:, 1], v[:, 2]], axis=1)


def parasitic(robot: Robot, alpha: np.ndarray, beta: np.ndarray,
              z: np.ndarray) -> np.ndarray:
    """Nominal (x, y, γ) from the three planar constraints, closed form.

    Σ_i n_iᵀ R u_i = 0 gives tan γ = −sin α sin β / (cos α + cos β); then
    n_i·p = −r2·n_iᵀ R u_i, solved for (x, y) in least squares (AᵀA = 3/2·I).
    """
    gamma = np.arctan2(-np.sin(alpha) * np.sin(beta), np.cos(alpha) + np.cos(beta))
    R = euler_matrix(np.stack([alpha, beta, gamma], axis=1))
    xy = np.zeros((alpha.shape[0], 2))
    for phi in LIMB_AZIMUTHS:
        u = np.array([np.cos(phi), np.sin(phi), 0.0])
        n = np.array([-np.sin(phi), np.cos(phi), 0.0])
        rhs = -robot.platform_radius * (n @ R @ u)
        xy += (2.0 / 3.0) * rhs[:, None] * n[:2]
    return np.stack([xy[:, 0], xy[:, 1], z, alpha, beta, gamma], axis=1)


def _angle(c: np.ndarray, s: np.ndarray, ref: float) -> np.ndarray:
    """atan2(s, c) unwrapped to the branch nearest ``ref``."""
    a = np.arctan2(s, c)
    return a + 2 * np.pi * np.round((ref - a) / (2 * np.pi))


def nominal_limb_joints(robot: Robot, coords: np.ndarray, i: int,
                        ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Joints (N,5) of limb i for platform poses (N,6), nominal geometry, solvability, and
    the limb's two wrenches (N,2,6) spanning the left null space of J_p (see
    :func:`_nominal_wrenches`).

    B = p + R·b_i; link 2 runs along the unit projection e2 of the platform normal w onto the
    limb plane; C = B − l2·e2; d = C_z − √(l1² − (C_x − r1)²) (slider below R2). Passive
    angles follow the limb.py frames: x2 ∥ C − S, x3 ∥ e2, U1 = y_L × w / |·|,
    x4 = w × U1, x5 = R·u_i.
    """
    r1, r2, l1, l2 = robot.base_radius, robot.platform_radius, robot.link1, robot.link2
    phi = LIMB_AZIMUTHS[i]
    R = euler_matrix(coords[:, 3:])
    b = r2 * np.array([np.cos(phi), np.sin(phi), 0.0])
    B = _to_limb(coords[:, :3] + R @ b, i)
    w = _to_limb(R[:, :, 2], i)
    e2 = w * np.array([1.0, 0.0, 1.0])
    e2 /= np.linalg.norm(e2, axis=1, keepdims=True)
    C = B - l2 * e2
    disc = l1**2 - (C[:, 0] - r1) ** 2
    solvable = disc > 0
    d = C[:, 2] - np.sqrt(np.where(solvable, disc, 0.0))
    link1 = np.stack([C[:, 0] - r1, C[:, 2] - d], axis=1)
    q_ref = lb.reference_passive_angles(robot)
    q1 = _angle(link1[:, 0], -link1[:, 1], q_ref[0])
    q2 = _angle(e2[:, 0], -e2[:, 2], q_ref[0] + q_ref[1]) - q1
    u1 = np.stack([w[:, 2], np.zeros_like(d), -w[:, 0]], axis=1)
    u1 /= np.linalg.norm(u1, axis=1, keepdims=True)
    x4 = np.cross(w, u1)
    q3 = _angle(np.einsum("ni,ni->n", x4, e2), -x4[:, 1], q_ref[2])
    x5 = _to_limb(R @ np.array([np.cos(phi), np.sin(phi), 0.0]), i)
    q4 = _angle(np.einsum("ni,ni->n", x5, x4), -np.einsum("ni,ni->n", x5, u1), q_ref[3])
    S = np.stack([np.full_like(d, r1), np.zeros_like(d), d], axis=1)
    wrenches = _from_limb(_nominal_wrenches(B, C, S, w, u1, l1).reshape(-1, 3), i)
    return np.stack([d, q1, q2, q3, q4], axis=1), solvable, wrenches.reshape(-1, 2, 6)


def _nominal_wrenches(B, C, S, w, u1, l1) -> np.ndarray:
    """(N,2,6) wrenches (m; f) reciprocal to R1, R2, U1, U2 (m·ω + f·v = 0), limb frame.

    Constraint: a force along y_L through B. Actuation: a force along link 1, f = (C − S)/l1,
    through B, plus a couple κ·(U1 × w) with κ = −((B − S) × f)·y_L / ((U1 × w)·y_L), which
    makes it reciprocal to R1 (R2 passes through the line of f, U1 and U2 through B).
    """
    y = np.zeros_like(B)
    y[:, 1] = 1.0
    f = (C - S) / l1
    couple = np.cross(u1, w)
    kappa = -np.cross(B - S, f)[:, 1] / couple[:, 1]
    constraint = np.concatenate([np.cross(B, y), y], axis=1)
    actuation = np.concatenate([np.cross(B, f) + kappa[:, None] * couple, f], axis=1)
    return np.stack([constraint, actuation], axis=1)


def _from_limb(v: np.ndarray, i: int) -> np.ndarray:
    """Vectors (N,3) in limb frame {L_i} → {A} (wrench parts rotate like vectors)."""
    c, s = np.cos(LIMB_AZIMUTHS[i]), np.sin(LIMB_AZIMUTHS[i])
    return np.stack([c * v[:, 0] - s * v[:, 1], s * v[:, 0] + c * v[:, 1], v[:, 2]], axis=1)


def _nominal_ik(robot: Robot, z, alpha, beta,
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Closed-form nominal IK: coords (N,6), joints (N,3,5), solvable (N,), wrenches (N,6,6)."""
    coords = parasitic(robot, alpha, beta, z)
    parts = [nominal_limb_joints(robot, coords, i) for i in range(3)]
    joints = np.stack([p[0] for p in parts], axis=1)
    solvable = np.all([p[1] for p in parts], axis=0)
    return coords, joints, solvable, np.concatenate([p[2] for p in parts], axis=1)


# ---------------------------------------------------------------- Newton on the closure


CHUNK_POSES = 4096
"""Poses per block of the Newton iteration: its arrays stay in the processor's cache."""


def _solve_closure(model: Model, coords: np.ndarray, joints: np.ndarray,
                   free_pose: np.ndarray, free_joints: np.ndarray, null: bool = False,
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]:
    """Newton on T_i(joints_i) = T(coords) for the three limbs, all poses at once (by blocks
    of CHUNK_POSES).

    ``free_pose`` (6,) and ``free_joints`` (5,) are boolean masks of the unknowns; three
    limbs × 6 equations = 18 = 3·Σfree_joints + Σfree_pose. Returns coords, joints,
    converged and (``null``) per pose the rows (3·(6 − Σfree_joints), 6) spanning each limb's
    left null space of its free joints' Jacobian at the final iterate
    (:func:`~prrucal.model.closure.closure_step`).
    """
    coords, joints = coords.copy(), joints.copy()
    converged = np.zeros(coords.shape[0], bool)
    rows = np.full((coords.shape[0], 3 * (6 - int(free_joints.sum())), 6), np.nan)
    for s in range(0, coords.shape[0], CHUNK_POSES):
        part = slice(s, s + CHUNK_POSES)
        coords[part], joints[part], converged[part], rows[part] = _newton(
            model, coords[part], joints[part], free_pose, free_joints, null)
    return coords, joints, converged, rows if null else None


def _newton(model: Model, coords: np.ndarray, joints: np.ndarray, free_pose: np.ndarray,
            free_joints: np.ndarray, null: bool,
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """:func:`_solve_closure` of one block, batch last inside (see
    :func:`prrucal.model.limb.chain_t`); the null rows NaN unless ``null``."""
    n = coords.shape[0]
    c_t, j_t = coords.T.copy(), joints.transpose(1, 2, 0).copy()
    nj = int(free_joints.sum())
    scale = np.array([model.robot.platform_radius] * 3 + [1.0] * 3)[:, None]
    converged = np.zeros(n, bool)
    rows_out = np.full((n, 3 * (6 - nj), 6), np.nan)
    active = np.arange(n)
    for _ in range(NEWTON_MAX_ITER):
        c, j = np.take(c_t, active, axis=-1), np.take(j_t, active, axis=-1)
        R = cl.euler_t(c[3:])
        res, J = np.empty((3, 6, active.size)), np.empty((3, 6, nj, active.size))
        for i in range(3):
            F, J_joint, _ = lb.chain_t(_ELEMENTS[i], model.limb_params(i), j[i], False)
            res[i] = cl.residual_t(F, R, c[:3])
            J[i] = J_joint[:, free_joints]
        err = np.abs(res * scale).max(axis=(0, 1))
        done = err < NEWTON_TOL
        converged[active[done]] = True
        keep = ~done & np.isfinite(err)
        if null and done.any():
            rows_out[active[done]] = np.moveaxis(_null_rows(np.compress(done, J, -1)), -1, 0)
        if not keep.any():
            break
        if not keep.all():  # compress, not a mask: the arrays stay batch last and contiguous
            c, res, J = (np.compress(keep, x, axis=-1) for x in (c, res, J))
            active = active[keep]
        step = cl.closure_step(cl.twist_map_t(c)[:, free_pose], res, _bases(J, passes=1))
        finite = np.all(np.isfinite(step), axis=0)
        if not finite.all():
            active, step = active[finite], np.compress(finite, step, axis=-1)
        jj = np.take(j_t, active, axis=-1)
        jj[:, free_joints] += step[:3 * nj].reshape(3, nj, -1)
        j_t[:, :, active] = jj
        cc = np.take(c_t, active, axis=-1)
        cc[free_pose] += step[3 * nj:]
        c_t[:, active] = cc
    return c_t.T, j_t.transpose(2, 0, 1), converged, rows_out


def _bases(J: np.ndarray, passes: int = 2) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Per limb, (Q, R, rows of the left null space) of J (3, 6, k, N)
    (:func:`~prrucal.model.closure.orthonormal_t`, the three limbs in one batch)."""
    limbs, m, k, n = J.shape
    with np.errstate(divide="ignore", invalid="ignore"):
        Q, R, null = cl.orthonormal_t(np.moveaxis(J, 0, -2).reshape(m, k, limbs * n), passes)
    return [(Q.reshape(m, k, limbs, n)[:, :, i], R.reshape(k, k, limbs, n)[:, :, i],
             null.reshape(m - k, m, limbs, n)[:, :, i]) for i in range(limbs)]


def _null_rows(J: np.ndarray) -> np.ndarray:
    """(3·(6 − k), 6, N): the three limbs' left null spaces of J (3, 6, k, N), stacked."""
    return np.concatenate([b[2] for b in _bases(J)])


# ---------------------------------------------------------------- conditioning


def left_null_space(J_p: np.ndarray) -> np.ndarray:
    """(N,2,6) orthonormal rows n with n·J_p = 0 for J_p (N,6,4)
    (:func:`~prrucal.model.closure.orthonormal_t`)."""
    return lb.batch_first(left_null_space_t(np.moveaxis(J_p, 0, -1)))


def left_null_space_t(J_p: np.ndarray) -> np.ndarray:
    """:func:`left_null_space` with the batch last: J_p (6,4,N) → (2,6,N)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        return cl.orthonormal_t(J_p)[2]


def wrench_matrix(model: Model, coords: np.ndarray, joints: np.ndarray) -> np.ndarray:
    """N (n,6,6): per limb the 2 rows spanning the left null space of J_p (README: The model)."""
    rows = []
    for i in range(3):
        _, _, J_p, _ = limb_jacobians(model, i, joints[:, i], parameters=False)
        rows.append(left_null_space(J_p))
    return np.concatenate(rows, axis=1)


def condition_number(model: Model, coords: np.ndarray, joints: np.ndarray) -> np.ndarray:
    """Singularity figure of the poses: :func:`wrench_condition` of :func:`wrench_matrix`."""
    return wrench_condition(model.robot, wrench_matrix(model, coords, joints))


def wrench_condition(robot: Robot, wrenches: np.ndarray) -> np.ndarray:
    """cond of the 6×6 wrench matrix (N,6,6) in scaled twist coordinates.

    Twists (ω; v) are scaled to (L·ω; v), L the platform radius; each limb's two rows are
    then made orthonormal, so the figure does not depend on the basis chosen for them.
    """
    Nw = wrenches / np.array([robot.platform_radius] * 3 + [1.0] * 3)
    a, b = Nw[:, 0::2], Nw[:, 1::2]
    a = a / np.linalg.norm(a, axis=2, keepdims=True)
    b = b - np.sum(a * b, axis=2, keepdims=True) * a
    b = b / np.linalg.norm(b, axis=2, keepdims=True)
    Nw = np.stack([a, b], axis=2).reshape(-1, 6, 6)
    eig = np.linalg.eigvalsh(Nw.transpose(0, 2, 1) @ Nw)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.sqrt(eig[:, -1] / np.maximum(eig[:, 0], 0.0))


def outside_workspace(robot: Robot, coords: np.ndarray) -> np.ndarray:
    """(N,) poses outside robot.yaml's z range or with |α| or |β| above the tilt limit.

    The limits are widened by 1e-6 mm and 1e-8 rad, so that a pose on the boundary stays
    inside after a round trip through a file.
    """
    lo, hi = robot.z_limits
    z, tilt = coords[:, 2], np.abs(coords[:, 3:5]).max(axis=1)
    return ~((z >= lo - 1e-6) & (z <= hi + 1e-6) & (tilt <= robot.tilt + 1e-8))


def _classify(model: Model, coords: np.ndarray, joints: np.ndarray,
              condition: np.ndarray | None, status: np.ndarray) -> np.ndarray:
    """Mark actuator-limit, workspace-limit, U-joint-limit and near-singular poses
    (keeps earlier failures; none near-singular without a ``condition``)."""
    robot = model.robot
    status = status.copy()
    lo, hi = robot.actuator_limits
    d = joints[:, :, 0]
    ok = status == "ok"
    status[ok & ~np.all((d >= lo) & (d <= hi), axis=1)] = "actuator_limit"
    status[(status == "ok") & outside_workspace(robot, coords)] = "workspace_limit"
    if robot.u_joint_limit is not None:
        q_ref = lb.reference_passive_angles(robot)[2:]
        dev = np.abs(joints[:, :, 3:] - q_ref).max(axis=(1, 2))
        status[(status == "ok") & (dev > robot.u_joint_limit)] = "u_joint_limit"
    if condition is not None:
        status[(status == "ok") & ~(condition < robot.max_condition)] = "singular"
    return status


# ---------------------------------------------------------------- public API


def inverse(model: Model, z, alpha, beta) -> KinematicsResult:
    """Inverse kinematics of a batch: (z, α, β) (N,) in mm and radians → the actuator values d,
    the parasitic x, y, γ, the passive joint angles and a status per pose.

    Nominal geometry is closed form; otherwise Newton from the nominal solution.

    Example: ``prrucal.inverse(prrucal.Model.nominal(robot), z, np.radians(a), np.radians(b)).d``.

    :returns: a ``KinematicsResult``: ``.d`` (N, 3) mm, ``.coords`` (N, 6) = x, y, z (mm),
        α, β, γ (rad), ``.status`` (``ok``, ``actuator_limit``, …), ``.condition``.
    """
    z, alpha, beta = (np.atleast_1d(np.asarray(v, float)) for v in (z, alpha, beta))
    finite = np.isfinite(z) & np.isfinite(alpha) & np.isfinite(beta)
    z, alpha, beta = (np.where(finite, v, 0.0) for v in (z, alpha, beta))
    coords, joints, solvable, wrenches = _nominal_ik(model.robot, z, alpha, beta)
    solvable &= finite
    status = np.where(solvable, "ok", "no_solution").astype(object)
    if not model.is_nominal:
        idx = np.flatnonzero(solvable)
        free_pose = np.array([True, True, False, False, False, True])
        c, j, conv, _ = _solve_closure(model, coords[idx], joints[idx], free_pose,
                                       np.ones(5, bool))
        coords[idx], joints[idx] = c, j
        status[idx[~conv]] = "not_converged"
    condition = np.full(z.shape[0], np.inf)
    good = status == "ok"
    if good.any():
        condition[good] = (wrench_condition(model.robot, wrenches[good]) if model.is_nominal
                           else condition_number(model, coords[good], joints[good]))
    return KinematicsResult(coords, joints, _classify(model, coords, joints, condition, status),
                            condition)


def forward(model: Model, d: np.ndarray, guess: np.ndarray | None = None) -> KinematicsResult:
    """Forward kinematics of a batch: actuator values d (N, 3) mm → the platform pose, by Newton
    on the closure.

    ``guess`` (N, 6) coordinates to start from; by default the reference pose raised by the
    mean stroke, tilted by a linear estimate from the stroke differences.

    :returns: a ``KinematicsResult``: ``.coords`` (N, 6) = x, y, z (mm), α, β, γ (rad),
        ``.status`` per pose (``not_converged``, ``singular``, … where it fails).
    """
    d = np.atleast_2d(np.asarray(d, float))
    if guess is None:
        guess = _initial_guess(model.robot, d)
    coords, joints, solvable, _ = _nominal_ik(model.robot, guess[:, 2], guess[:, 3],
                                              guess[:, 4])
    joints[:, :, 0] = d
    return _forward(model, d, coords, joints, solvable)


def forward_from(model: Model, d: np.ndarray, start: KinematicsResult,
                 condition: bool = True) -> KinematicsResult:
    """:func:`forward` by Newton from the poses and joints of ``start``, a solution close to
    this one (the same setpoints d (N,3) and a slightly different model, say): a step or two
    instead of the way from the default start. Poses ``start`` did not solve start from
    :func:`forward`'s default guess. Without ``condition`` the condition number is not
    computed (inf) and no pose is marked singular: for callers that need the pose only."""
    d = np.atleast_2d(np.asarray(d, float))
    coords, joints, solvable = start.coords.copy(), start.joints.copy(), start.solved.copy()
    cold = ~solvable
    if cold.any():
        guess = _initial_guess(model.robot, d[cold])
        coords[cold], joints[cold], solvable[cold], _ = _nominal_ik(
            model.robot, guess[:, 2], guess[:, 3], guess[:, 4])
    joints[:, :, 0] = d
    return _forward(model, d, coords, joints, solvable, condition)


def _forward(model: Model, d: np.ndarray, coords: np.ndarray, joints: np.ndarray,
             solvable: np.ndarray, condition: bool = True) -> KinematicsResult:
    """FK by Newton from ``coords``, ``joints`` (d in joints[:, :, 0]) where ``solvable``;
    the condition (if asked) from the final iterate's left null spaces (the wrench matrix)."""
    solvable = solvable & np.all(np.isfinite(d), axis=1)
    idx = np.flatnonzero(solvable)
    status = np.full(d.shape[0], "no_solution", dtype=object)
    free_joints = np.array([False, True, True, True, True])
    c, j, conv, wrenches = _solve_closure(model, coords[idx], joints[idx], np.ones(6, bool),
                                          free_joints, null=condition)
    j, design = _design_mode(model.robot, j)
    coords[idx], joints[idx] = c, j
    status[idx] = np.where(conv, np.where(design, "ok", "other_assembly"), "not_converged")
    cond = np.full(d.shape[0], np.inf)
    good = status[idx] == "ok"
    if condition and good.any():
        cond[idx[good]] = wrench_condition(model.robot, wrenches[good])
    return KinematicsResult(coords, joints, _classify(model, coords, joints,
                                                      cond if condition else None, status),
                            cond)


def _design_mode(robot: Robot, joints: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Passive angles wrapped to within π of their reference values, and whether every one
    is within π/2 of it (the design assembly: slider below R2, link 2 up, U cross unflipped).
    """
    q_ref = lb.reference_passive_angles(robot)
    q = joints[:, :, 1:]
    q = q_ref + (q - q_ref + np.pi) % (2 * np.pi) - np.pi
    out = joints.copy()
    out[:, :, 1:] = q
    return out, np.all(np.abs(q - q_ref) < np.pi / 2, axis=(1, 2))


def _initial_guess(robot: Robot, d: np.ndarray) -> np.ndarray:
    """Level-ish start for FK: z from the mean stroke, α, β from the stroke tilt plane."""
    dz = d - robot.d_ref
    phi = LIMB_AZIMUTHS
    # a plane through the three U centres: dz_i ≈ z0 + r2·(α·sin φ_i − β·cos φ_i)
    z0 = dz.mean(axis=1)
    beta = -(2.0 / 3.0) * (dz @ np.cos(phi)) / robot.platform_radius
    alpha = (2.0 / 3.0) * (dz @ np.sin(phi)) / robot.platform_radius
    coords = np.zeros((d.shape[0], 6))
    coords[:, 2] = robot.reference_height + z0
    coords[:, 3] = np.clip(alpha, -0.6, 0.6)
    coords[:, 4] = np.clip(beta, -0.6, 0.6)
    return coords
