"""A virtual 3-PRRU machine with known geometric errors, to test the calibration.

Deliberately independent of the D-H/Hayati error model (``limb.py``, ``kinematics.py``): each
limb is a product-of-exponentials (POE) chain of joint axes given as lines in {A} at the
reference configuration (README: The machine and its frames), and a "real" machine is made
by moving those lines.
If the D-H model is complete, it fits such a machine to numerical precision.

Conventions (Lynch & Park, *Modern Robotics*, space form):

- Twist ξ = (ω; v), expressed in {A} at its origin. Revolute joint about the unit direction w
  through the point q: ξ = (w; q × w). Prismatic joint along w: ξ = (0; w).
  A small displacement δT of a pose T is written δT·T⁻¹ = [ξ].
- Limb i (arrays index 0..2, names L1..L3), joints P, R1, R2, U1, U2 in this order:
  T_i = exp([ξ_P]·(d_i − d_ref + offset_i))·exp([ξ_R1]θ1)·exp([ξ_R2]θ2)·exp([ξ_U1]θ3)
  ·exp([ξ_U2]θ4)·M_i, all passive angles θ = 0 at the reference configuration. The order makes
  U1 a line of link 2 and U2 a line of the platform. M_i is the pose of {B} in {A} at the
  reference joint values of limb i (nominally rotation I, translation (0, 0, h)).
- The actuator value d_i is the commanded R1 height; the machine's R1 axis sits at its
  reference line moved by (d_i + offset_i − d_ref) along its real P direction.
- Orientation of the platform R_AB = Rx(α)·Ry(β)·Rz(γ) (scipy ``from_euler("XYZ", ...)``).
- Shapes are batch-first: d (N, 3), poses (N, 4, 4), passive angles (N, 3, 4).
- The virtual tracker's frame has the instrument at its origin; it measures the targets it
  sees (``visibility.py``) with isotropic or spherical-instrument noise (``noise.py``).
- A machine written by :func:`machine_truth` is read back exactly by :func:`load_machine`.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from scipy.spatial.transform import Rotation

from .errors import PrrucalError
from .io import load_yaml
from .noise import TrackerNoise, point_covariance
from .robot import LIMB_AZIMUTHS, Robot
from .visibility import normals_array, visible

JOINTS = ("P", "R1", "R2", "U1", "U2")
"""Joint names of a limb, in chain order."""

TOL_ROT = 1e-13
"""Newton convergence: largest limb-closure rotation residual (rad)."""
TOL_POS = 1e-10
"""Newton convergence: largest limb-closure translation residual (mm)."""
MAX_ITER = 60
MAX_STEP_ANGLE = 0.5
"""Largest angle change (rad) of one Newton step; longer steps are scaled down."""
MAX_CONDITION = 1e10
"""A converged closure whose Newton matrix is worse conditioned than this is singular."""


@dataclass(frozen=True)
class ErrorSizes:
    """Sizes (1 σ, before ``error_scale``) of the random geometric errors of a virtual machine.

    Gaussian draws, except the two U defects, whose magnitude is uniform in [0.5, 1.5]·size
    with a random sign (so a defective cross is never accidentally perfect).
    """

    direction: float = 1e-3
    """Axis direction: each of the two components perpendicular to the axis (rad)."""
    point: float = 0.2
    """R1/R2 line: each component of a shift perpendicular to the line; U centre: each of 3 (mm)."""
    offset: float = 0.5
    """Actuator zero offset (mm)."""
    home_position: float = 0.2
    """Platform attachment M_i: each translation component (mm)."""
    home_rotation: float = 1e-3
    """Platform attachment M_i: each rotation-vector component (rad)."""
    u_distance: float = 0.08
    """U2 shifted along the U1–U2 common normal (mm)."""
    u_angle: float = 1e-3
    """U2 rotated about the common normal: deviation of the U1–U2 angle from 90° (rad)."""


# --------------------------------------------------------------------------- SE(3) helpers


def hat(w: np.ndarray) -> np.ndarray:
    """Skew matrix [w] with [w]·x = w × x; (..., 3) → (..., 3, 3)."""
    z = np.zeros(w.shape[:-1])
    return np.stack([
        np.stack([z, -w[..., 2], w[..., 1]], -1),
        np.stack([w[..., 2], z, -w[..., 0]], -1),
        np.stack([-w[..., 1], w[..., 0], z], -1),
    ], -2)


def exp_twist(xi: np.ndarray) -> np.ndarray:
    """exp([ξ]) for twists ξ = (ω; v) (..., 6) → (..., 4, 4) (Modern Robotics eq. 3.88).

    With θ = |ω|: R = I + (sin θ/θ)[ω] + ((1 − cos θ)/θ²)[ω]²,
    p = (I + ((1 − cos θ)/θ²)[ω] + ((θ − sin θ)/θ³)[ω]²)·v. Series used for small θ.
    """
    w, v = xi[..., :3], xi[..., 3:]
    th2 = np.sum(w * w, axis=-1)
    th = np.sqrt(th2)
    small = th < 1e-4
    ths = np.where(small, 1.0, th)
    a = np.where(small, 1 - th2 / 6 + th2**2 / 120, np.sin(ths) / ths)
    b = np.where(small, 0.5 - th2 / 24 + th2**2 / 720, (1 - np.cos(ths)) / ths**2)
    c = np.where(small, 1 / 6 - th2 / 120 + th2**2 / 5040, (ths - np.sin(ths)) / ths**3)
    W = hat(w)
    W2 = W @ W
    eye = np.eye(3)
    R = eye + a[..., None, None] * W + b[..., None, None] * W2
    V = eye + b[..., None, None] * W + c[..., None, None] * W2
    T = np.zeros((*xi.shape[:-1], 4, 4))
    T[..., :3, :3] = R
    T[..., :3, 3] = np.einsum("...ij,...j->...i", V, v)
    T[..., 3, 3] = 1.0
    return T


def adjoint(T: np.ndarray, xi: np.ndarray) -> np.ndarray:
    """Ad_T·ξ = (R ω; p × R ω + R v) for T (..., 4, 4), ξ (..., 6) → (..., 6)."""
    R, p = T[..., :3, :3], T[..., :3, 3]
    w = np.einsum("...ij,...j->...i", R, xi[..., :3])
    v = np.einsum("...ij,...j->...i", R, xi[..., 3:]) + np.cross(p, w)
    return np.concatenate([w, v], axis=-1)


def pose_error(E: np.ndarray, T: np.ndarray) -> np.ndarray:
    """Closure residual of limb ends E (..., 4, 4) against the platform pose T (..., 4, 4).

    r = (rotvec(R_E R_Tᵀ); p_E − R_E R_Tᵀ p_T) (..., 6): the twist of E·T⁻¹ to first order,
    zero exactly when E = T. Its derivative is +ξ for E → exp([ξ])E and −ξ for T → exp([ξ])T
    (at the solution).
    """
    Rd = E[..., :3, :3] @ np.swapaxes(T[..., :3, :3], -1, -2)
    shape = Rd.shape[:-2]
    w = Rotation.from_matrix(Rd.reshape(-1, 3, 3)).as_rotvec().reshape(*shape, 3)
    v = E[..., :3, 3] - np.einsum("...ij,...j->...i", Rd, T[..., :3, 3])
    return np.concatenate([w, v], axis=-1)


def pose_from_task(x, y, z, alpha, beta, gamma) -> np.ndarray:
    """Pose (N, 4, 4) of {B} in {A}: p = (x, y, z), R = Rx(α)·Ry(β)·Rz(γ) (rad)."""
    x, y, z, alpha, beta, gamma = np.broadcast_arrays(
        *(np.atleast_1d(np.asarray(a, dtype=float)) for a in (x, y, z, alpha, beta, gamma)))
    T = np.zeros((x.size, 4, 4))
    T[:, :3, :3] = Rotation.from_euler(
        "XYZ", np.stack([alpha.ravel(), beta.ravel(), gamma.ravel()], -1)).as_matrix()
    T[:, :3, 3] = np.stack([x.ravel(), y.ravel(), z.ravel()], -1)
    T[:, 3, 3] = 1.0
    return T


def _line_distance_angle(p1, u1, p2, u2) -> tuple[np.ndarray, np.ndarray]:
    """Signed common-normal distance (p2 − p1)·n, n = u1 × u2/|u1 × u2|, and the angle
    deviation arccos(u1·u2) − π/2 of two lines (..., 3) each."""
    n = np.cross(u1, u2)
    n = n / np.linalg.norm(n, axis=-1, keepdims=True)
    dist = np.sum((p2 - p1) * n, axis=-1)
    cos = np.sum(u1 * u2, axis=-1) / (np.linalg.norm(u1, axis=-1) * np.linalg.norm(u2, axis=-1))
    return dist, np.arccos(np.clip(cos, -1.0, 1.0)) - np.pi / 2


# --------------------------------------------------------------------------- the machine


@dataclass
class VirtualMachine:
    """A 3-PRRU machine given by its joint lines in {A} at the reference configuration.

    ``directions[i, j]`` and ``points[i, j]`` (3, 5, 3): unit direction and a point of joint j
    (order :data:`JOINTS`) of limb i. ``home`` (3, 4, 4): M_i. ``offsets`` (3,): actuator zero
    offsets (mm). ``tracker`` (4, 4): pose of {A} in the tracker frame (maps {A} → tracker).
    ``u_shift``/``u_twist`` (3,): the U defects that were requested (mm, rad); the realised
    ones come from the lines, :meth:`u_defects`.
    """

    d_ref: float
    directions: np.ndarray
    points: np.ndarray
    home: np.ndarray
    offsets: np.ndarray
    tracker: np.ndarray = field(default_factory=lambda: np.eye(4))
    u_shift: np.ndarray = field(default_factory=lambda: np.zeros(3))
    u_twist: np.ndarray = field(default_factory=lambda: np.zeros(3))
    error_scale: float = 0.0

    @property
    def twists(self) -> np.ndarray:
        """Joint twists (3, 5, 6) at the reference configuration: P prismatic, others revolute."""
        w, q = self.directions, self.points
        xi = np.concatenate([w, np.cross(q, w)], axis=-1)
        xi[:, 0] = np.concatenate([np.zeros((3, 3)), w[:, 0]], axis=-1)
        return xi

    @property
    def tracker_position(self) -> np.ndarray:
        """Where the virtual tracker stands in {A} (3,), mm: −Rᵀp for ``tracker`` = (R, p)."""
        return -self.tracker[:3, :3].T @ self.tracker[:3, 3]

    @property
    def height(self) -> float:
        """Mean platform height of the limbs' home poses (mm)."""
        return float(self.home[:, 2, 3].mean())

    def limb_poses(self, d: np.ndarray, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """POE chain ends and passive space Jacobians.

        d (N, 3) actuator values, theta (N, 3, 4) passive angles (rad, 0 at reference)
        → E (N, 3, 4, 4) the pose of {B} reached by each limb, J (N, 3, 6, 4) whose column k is
        the twist of passive joint k moved by the preceding exponentials (Ad_{e^{ξ1 q1}⋯}ξ_k).
        """
        d = np.asarray(d, dtype=float)
        xi = self.twists
        q = np.concatenate([(d - self.d_ref + self.offsets)[..., None], theta], axis=-1)
        G = np.broadcast_to(np.eye(4), (*d.shape, 4, 4)).copy()
        J = np.zeros((*d.shape, 6, 4))
        for j in range(5):
            if j:
                J[..., :, j - 1] = adjoint(G, np.broadcast_to(xi[:, j], (*d.shape, 6)))
            G = G @ exp_twist(xi[:, j] * q[..., j, None])
        return G @ self.home, J

    def solve_forward(self, d: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Forward kinematics with passive angles: d (N, 3) → T (N, 4, 4), theta (N, 3, 4), ok (N,).

        Newton on 18 unknowns per pose (12 passive angles, the platform twist) and the 18
        closure equations pose_error(E_i, T) = 0, all poses at once. Start: θ = 0 and the
        level platform at h + mean(d) − d_ref. ``ok`` is False where Newton did not converge,
        the closure is singular, or the solution left the assembly branch (|θ| ≥ 90°, e.g.
        the slider above R2); T and theta are NaN there.
        """
        d = _as_batch(d, 3, "d")
        n = d.shape[0]
        T0 = np.broadcast_to(np.eye(4), (n, 4, 4)).copy()
        T0[:, 2, 3] = self.height + d.mean(axis=1) - self.d_ref
        state = {"d": d, "theta": np.zeros((n, 3, 4)), "T": T0}

        def assemble(s):
            E, J = self.limb_poses(s["d"], s["theta"])
            A = np.zeros((len(s["d"]), 18, 18))
            for i in range(3):
                A[:, 6 * i:6 * i + 6, 4 * i:4 * i + 4] = J[:, i]
                A[:, 6 * i:6 * i + 6, 12:18] = -np.eye(6)
            return pose_error(E, s["T"][:, None]).reshape(-1, 18), A

        def update(s, step):
            s["theta"] = s["theta"] + step[:, :12].reshape(-1, 3, 4)
            s["T"] = exp_twist(step[:, 12:]) @ s["T"]

        state, ok = _newton(state, assemble, update, angle_slices=(slice(0, 15),))
        ok &= np.all(np.abs(_wrap(state["theta"])) < np.pi / 2, axis=(1, 2))
        T, theta = state["T"], _wrap(state["theta"])
        T[~ok], theta[~ok] = np.nan, np.nan
        return T, theta, ok

    def forward(self, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Forward kinematics: d (N, 3) → (T (N, 4, 4) pose of {B} in {A}, ok (N,)).

        See :meth:`solve_forward`; T is NaN where ok is False.
        """
        T, _, ok = self.solve_forward(d)
        return T, ok

    def inverse(self, z, alpha, beta) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Inverse kinematics for task coordinates z (mm), α, β (rad), each (N,) or scalar.

        Newton on 18 unknowns per pose (12 passive angles, d1..d3, parasitic x, y, γ) and the
        18 closure equations pose_error(E_i, T(x, y, z, α, β, γ)) = 0.
        → d (N, 3), T (N, 4, 4), ok (N,) (NaN where not ok; same criteria as forward).
        """
        z, alpha, beta = (np.ravel(a) for a in np.broadcast_arrays(
            *(np.atleast_1d(np.asarray(a, dtype=float)) for a in (z, alpha, beta))))
        n = z.size
        state = {
            "z": z, "alpha": alpha, "beta": beta,
            "theta": np.zeros((n, 3, 4)),
            "d": np.repeat((self.d_ref + z - self.height)[:, None], 3, axis=1),
            "xyg": np.zeros((n, 3)),
        }
        xi_p = self.twists[:, 0]

        def assemble(s):
            m = len(s["z"])
            T = pose_from_task(s["xyg"][:, 0], s["xyg"][:, 1], s["z"], s["alpha"], s["beta"],
                               s["xyg"][:, 2])
            E, J = self.limb_poses(s["d"], s["theta"])
            w = T[:, :3, 2]
            task = np.zeros((m, 6, 3))
            task[:, 3, 0] = task[:, 4, 1] = 1.0
            task[:, :, 2] = np.concatenate([w, np.cross(T[:, :3, 3], w)], axis=-1)
            A = np.zeros((m, 18, 18))
            for i in range(3):
                rows = slice(6 * i, 6 * i + 6)
                A[:, rows, 4 * i:4 * i + 4] = J[:, i]
                A[:, rows, 12 + i] = xi_p[i]
                A[:, rows, 15:18] = -task
            return pose_error(E, T[:, None]).reshape(-1, 18), A

        def update(s, step):
            s["theta"] = s["theta"] + step[:, :12].reshape(-1, 3, 4)
            s["d"] = s["d"] + step[:, 12:15]
            s["xyg"] = s["xyg"] + step[:, 15:18]

        state, ok = _newton(state, assemble, update,
                            angle_slices=(slice(0, 12), slice(17, 18)))
        ok &= np.all(np.abs(_wrap(state["theta"])) < np.pi / 2, axis=(1, 2))
        xyg = state["xyg"]
        T = pose_from_task(xyg[:, 0], xyg[:, 1], z, alpha, beta, xyg[:, 2])
        d = state["d"]
        T[~ok], d[~ok] = np.nan, np.nan
        return d, T, ok

    def u_defects(self) -> tuple[np.ndarray, np.ndarray]:
        """Realised U defects per limb, from the lines: (distance (3,) mm, angle deviation (3,)
        rad), signed: distance = (q_U2 − q_U1)·n with n = u1 × u2/|u1 × u2|, deviation =
        angle(u1, u2) − 90°."""
        w, q = self.directions, self.points
        return _line_distance_angle(q[:, 3], w[:, 3], q[:, 4], w[:, 4])


def _wrap(a: np.ndarray) -> np.ndarray:
    """Angles wrapped to (−π, π]."""
    return np.pi - np.mod(np.pi - a, 2 * np.pi)


def _as_batch(a: Any, width: int, name: str) -> np.ndarray:
    """An (N, width) float array from (width,) or (N, width) input."""
    arr = np.atleast_2d(np.asarray(a, dtype=float))
    if arr.ndim != 2 or arr.shape[1] != width:
        raise PrrucalError(f"{name} must have shape (N, {width}), got {np.shape(a)}")
    return arr.copy()


def _newton(state: dict[str, np.ndarray],
            assemble: Callable[[dict], tuple[np.ndarray, np.ndarray]],
            update: Callable[[dict, np.ndarray], None],
            angle_slices: Sequence[slice]) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """Batched Newton: solve A·step = −r for the poses still active, until every limb's
    closure residual is below TOL_ROT/TOL_POS. Poses that diverge (non-finite) or run out of
    iterations stop with ok False; converged ones must also be non-singular (cond(A)).
    """
    n = len(next(iter(state.values())))
    ok = np.zeros(n, dtype=bool)
    active = np.arange(n)
    for _ in range(MAX_ITER):
        if active.size == 0:
            break
        sub = {k: v[active] for k, v in state.items()}
        r, A = assemble(sub)
        rr = r.reshape(-1, 3, 6)
        finite = np.all(np.isfinite(r), axis=1) & np.all(np.isfinite(A), axis=(1, 2))
        done = finite & (np.abs(rr[..., :3]).max(axis=(1, 2)) < TOL_ROT) \
            & (np.abs(rr[..., 3:]).max(axis=(1, 2)) < TOL_POS)
        if done.any():
            ok[active[done]] = np.linalg.cond(A[done]) < MAX_CONDITION
        keep = finite & ~done
        active, r, A = active[keep], r[keep], A[keep]
        sub = {k: v[keep] for k, v in sub.items()}
        if active.size == 0:
            break
        step = _solve(A, -r)
        big = np.max(np.abs(np.concatenate([step[:, s] for s in angle_slices], axis=1)), axis=1)
        step *= np.minimum(1.0, MAX_STEP_ANGLE / np.maximum(big, 1e-300))[:, None]
        update(sub, step)
        for k, v in sub.items():
            state[k][active] = v
    return state, ok


def _solve(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Batched A·x = b (M, 18, 18), (M, 18); pseudo-inverse where A is singular."""
    try:
        return np.linalg.solve(A, b[..., None])[..., 0]
    except np.linalg.LinAlgError:
        return np.einsum("mij,mj->mi", np.linalg.pinv(A), b)


# --------------------------------------------------------------------------- construction


def _nominal_lines(robot: Robot) -> tuple[np.ndarray, np.ndarray]:
    """Reference-pose joint axes in {A}: directions, points (3, 5, 3) of P, R1, R2, U1, U2."""
    r1, r2, l2, h = robot.base_radius, robot.platform_radius, robot.link2, robot.reference_height
    dirs, pts = np.zeros((3, 5, 3)), np.zeros((3, 5, 3))
    for i, phi in enumerate(LIMB_AZIMUTHS):
        Rz = Rotation.from_rotvec([0.0, 0.0, phi]).as_matrix()
        x, y, z = Rz.T
        S, C, B = (Rz @ np.array(p) for p in ((r1, 0, robot.d_ref), (r2, 0, h - l2), (r2, 0, h)))
        dirs[i] = [z, y, y, x, z]
        pts[i] = [S, S, C, B, B]
    return dirs, pts


def _nominal_home(robot: Robot) -> np.ndarray:
    """M_i (3, 4, 4): rotation I, translation (0, 0, h)."""
    M = np.broadcast_to(np.eye(4), (3, 4, 4)).copy()
    M[:, 2, 3] = robot.reference_height
    return M


def nominal_machine(robot: Robot) -> VirtualMachine:
    """The error-free machine at the reference geometry, with the identity tracker transform."""
    dirs, pts = _nominal_lines(robot)
    return VirtualMachine(d_ref=robot.d_ref, directions=dirs, points=pts,
                          home=_nominal_home(robot), offsets=np.zeros(3))


def _perpendicular(w: np.ndarray, rng: np.random.Generator, sigma: float) -> np.ndarray:
    """A Gaussian vector (σ per component) with its component along the unit w removed."""
    e = rng.normal(0.0, sigma, 3)
    return e - w * (e @ w)


def _tilted(w: np.ndarray, rng: np.random.Generator, sigma: float) -> np.ndarray:
    """The unit w tilted by a random perpendicular vector (σ per perpendicular component)."""
    u = w + _perpendicular(w, rng, sigma)
    return u / np.linalg.norm(u)


def _defect_size(rng: np.random.Generator, size: float) -> float:
    """Magnitude uniform in [0.5, 1.5]·size, random sign."""
    return float(rng.choice([-1.0, 1.0]) * rng.uniform(0.5, 1.5) * size)


def _tracker_pose(rng: np.random.Generator, distance: tuple[float, float],
                 position: np.ndarray | None = None) -> np.ndarray:
    """Pose of {A} in the tracker frame (4, 4); the tracker frame's origin is the instrument.

    The tracker stands at ``position`` ({A}, mm) when given, else at a horizontal distance
    uniform in ``distance`` (mm) from the origin of {A}, at a uniform azimuth and a height
    uniform in ±500 mm; its frame is turned by a uniform angle about z and tilted by up to 3°
    about a random horizontal axis (its z is nearly, not exactly, vertical). The same random
    numbers are drawn either way, so a given position changes nothing else of the machine.
    """
    psi, rho = rng.uniform(0, 2 * np.pi), rng.uniform(*distance)
    centre = np.array([rho * np.cos(psi), rho * np.sin(psi), rng.uniform(-500, 500)])
    if position is not None:
        centre = np.asarray(position, dtype=float)
    ax = rng.uniform(0, 2 * np.pi)
    tilt = Rotation.from_rotvec(np.radians(rng.uniform(0, 3)) * np.array([np.cos(ax),
                                                                          np.sin(ax), 0]))
    R_AT = (Rotation.from_rotvec([0, 0, rng.uniform(0, 2 * np.pi)]) * tilt).as_matrix()
    T = np.eye(4)
    T[:3, :3] = R_AT.T
    T[:3, 3] = -R_AT.T @ centre
    return T


def make_machine(robot: Robot, rng: np.random.Generator, error_scale: float = 1.0,
                 u_defects: bool = True, tracker_distance: tuple[float, float] = (2000, 4000),
                 sizes: ErrorSizes | None = None) -> VirtualMachine:
    """A random machine: the nominal lines moved by errors of ``sizes``·``error_scale``.

    Per limb: P, R1, R2 directions tilted; R1, R2 lines shifted perpendicular to themselves
    (the P line passes through the real R1 point; its position has no kinematic effect); the
    U cross moved rigidly (rotation vector and centre shift); then, if ``u_defects``, U2 is
    shifted along the U1–U2 common normal and turned about it (else U1 and U2 intersect at
    exactly 90°); actuator offset; platform attachment M_i = (R_δ, (0, 0, h) + δp).
    The tracker pose is random, at ``robot.tracker.position`` when given, see
    :func:`_tracker_pose`.
    """
    sz = sizes or ErrorSizes()
    s = float(error_scale)
    dirs, pts = _nominal_lines(robot)
    home = _nominal_home(robot)
    shift, twist = np.zeros(3), np.zeros(3)
    for i in range(3):
        for j in (1, 2):
            dirs[i, j] = _tilted(dirs[i, j], rng, sz.direction * s)
            pts[i, j] = pts[i, j] + _perpendicular(dirs[i, j], rng, sz.point * s)
        dirs[i, 0], pts[i, 0] = _tilted(dirs[i, 0], rng, sz.direction * s), pts[i, 1]
        Q = Rotation.from_rotvec(rng.normal(0.0, sz.direction * s, 3)).as_matrix()
        u1, u2 = Q @ dirs[i, 3], Q @ dirs[i, 4]
        centre = pts[i, 3] + rng.normal(0.0, sz.point * s, 3)
        # drawn either way, so machines with and without U defects share every other error
        on = 1.0 if u_defects else 0.0
        shift[i] = on * _defect_size(rng, sz.u_distance * s)
        twist[i] = on * _defect_size(rng, sz.u_angle * s)
        n = np.cross(u1, u2)
        dirs[i, 3], pts[i, 3] = u1, centre
        dirs[i, 4] = Rotation.from_rotvec(twist[i] * n).apply(u2)
        pts[i, 4] = centre + shift[i] * n
        home[i, :3, :3] = Rotation.from_rotvec(rng.normal(0.0, sz.home_rotation * s, 3)).as_matrix()
        home[i, :3, 3] += rng.normal(0.0, sz.home_position * s, 3)
    return VirtualMachine(
        d_ref=robot.d_ref, directions=dirs, points=pts, home=home,
        offsets=rng.normal(0.0, sz.offset * s, 3), tracker=_tracker_pose(
            rng, tracker_distance, None if robot.tracker is None else robot.tracker.position),
        u_shift=shift, u_twist=twist, error_scale=s)


# --------------------------------------------------------------------------- measurements


@dataclass
class Measured:
    """What the virtual tracker measured (tracker frame, mm).

    ``points`` (N, T, 3) follows ``targets``, NaN where ``seen`` (N, T) is False; ``base``:
    the base references by name (always seen).
    """

    pose_ids: list[str]
    targets: list[str]
    points: np.ndarray
    seen: np.ndarray
    base: dict[str, np.ndarray]

    @property
    def missing(self) -> int:
        """Number of target points the tracker could not see."""
        return int(np.count_nonzero(~self.seen))

    @property
    def blind(self) -> list[str]:
        """Poses at which no target was seen."""
        return [p for p, s in zip(self.pose_ids, self.seen) if not s.any()]

    def against_plan(self, planned: Sequence[str]) -> tuple[int, int]:
        """(planned but not seen, seen but not planned) target points, for ``planned`` the
        space-separated target names per pose (``plan``'s ``targets`` column)."""
        want = np.array([[t in str(p).split() for t in self.targets] for p in planned])
        return int(np.count_nonzero(want & ~self.seen)), int(np.count_nonzero(self.seen & ~want))

    def rows(self) -> pd.DataFrame:
        """Tracker rows ``pose_id, target, x, y, z``: base references first ("base"), then
        the seen targets pose by pose (README: File formats, generic tracker CSV)."""
        n, k = self.seen.shape
        pose = np.repeat(np.array(self.pose_ids, dtype=object), k)[self.seen.ravel()]
        name = np.tile(np.array(self.targets, dtype=object), n)[self.seen.ravel()]
        frame = pd.DataFrame({"pose_id": ["base"] * len(self.base) + list(pose),
                              "target": list(self.base) + list(name)})
        xyz = np.concatenate([np.array(list(self.base.values())).reshape(-1, 3),
                              self.points[self.seen]])
        frame[["x", "y", "z"]] = xyz
        return frame


def point_noise(points: np.ndarray, rng: np.random.Generator, noise_mm: float = 0.01,
                tracker_noise: TrackerNoise | None = None) -> np.ndarray:
    """Noise (M, 3) for points (M, 3) in the tracker frame (its origin is the instrument).

    With ``tracker_noise``: L·z, z standard normal, L the Cholesky factor of
    :func:`noise.point_covariance` (range along the beam, angle·distance across it);
    otherwise isotropic, σ = ``noise_mm`` per coordinate.
    """
    points = np.asarray(points, dtype=float)
    if tracker_noise is None:
        return rng.normal(0.0, noise_mm, points.shape)
    L = np.linalg.cholesky(point_covariance(points, np.zeros(3), tracker_noise))
    return np.einsum("mij,mj->mi", L, rng.standard_normal(points.shape))


def measure(robot: Robot, machine: VirtualMachine, d: np.ndarray, pose_ids: Sequence[Any],
            rng: np.random.Generator, noise_mm: float = 0.01,
            tracker_noise: TrackerNoise | None = None) -> Measured:
    """Measure ``robot``'s base references and, at setpoints d (N, 3), its targets.

    A target point is tracker·T·p_B (T from :meth:`VirtualMachine.forward`), plus
    :func:`point_noise`; it is seen when :func:`visibility.visible` says so for the tracker at
    :attr:`VirtualMachine.tracker_position` and ``robot.tracker.acceptance_angle`` (noise is
    drawn for every point, seen or not, so visibility does not change the others' noise).
    Raises :class:`PrrucalError` naming the poses where forward kinematics failed.
    """
    d = _as_batch(d, 3, "d")
    ids = [str(p) for p in pose_ids]
    if len(ids) != d.shape[0]:
        raise PrrucalError(f"{len(ids)} pose ids for {d.shape[0]} setpoints")
    T, ok = machine.forward(d)
    if not ok.all():
        bad = ", ".join(ids[k] for k in np.flatnonzero(~ok))
        raise PrrucalError(f"forward kinematics failed (unreachable or singular) at poses: {bad}")
    tgt, refs = robot.target_array, robot.base_reference_array
    Rt, pt = machine.tracker[:3, :3], machine.tracker[:3, 3]
    pts = np.einsum("ij,nkj->nki", Rt, np.einsum("nij,kj->nki", T[:, :3, :3], tgt)
                    + T[:, None, :3, 3]) + pt
    xyz = np.concatenate([refs @ Rt.T + pt, pts.reshape(-1, 3)])
    xyz = xyz + point_noise(xyz, rng, noise_mm, tracker_noise)
    acceptance = None if robot.tracker is None else robot.tracker.acceptance_angle
    seen = visible(T[:, :3, :3], T[:, :3, 3], tgt, normals_array(robot),
                   machine.tracker_position, acceptance)
    points = xyz[len(refs):].reshape(pts.shape)
    points[~seen] = np.nan
    return Measured(ids, list(robot.targets), points, seen,
                    dict(zip(robot.base_references, xyz[:len(refs)])))


def simulate_tracker(robot: Robot, machine: VirtualMachine, d: np.ndarray,
                     pose_ids: Sequence[Any], rng: np.random.Generator,
                     noise_mm: float = 0.01,
                     tracker_noise: TrackerNoise | None = None) -> pd.DataFrame:
    """Tracker rows of :func:`measure` (:meth:`Measured.rows`): only the seen targets."""
    return measure(robot, machine, d, pose_ids, rng, noise_mm, tracker_noise).rows()


TRUTH_FORMAT = "prrucal virtual machine 1"
"""The ``format`` line of a truth YAML (``simulate --truth``; read back by ``--machine``)."""

RIGID_TOL = 1e-9
"""Largest |RᵀR − I| entry and |direction| − 1 accepted in a truth file."""


def machine_truth(machine: VirtualMachine) -> dict[str, Any]:
    """Plain-Python description of the machine for a truth YAML (mm, degrees).

    Per limb: each joint's axis direction and point in {A} (reference configuration), the
    actuator offset, M_i, and the realised U defects (signed, see :meth:`VirtualMachine.u_defects`).
    Also the tracker pose ({A} in the tracker frame) as a matrix (the part read back), as
    position + XYZ Euler, and where the tracker stands in {A}. Floats are written exactly,
    so :func:`machine_from_truth` rebuilds the same machine.
    """
    dist, dev = machine.u_defects()
    limbs = {}
    for i in range(3):
        limbs[f"L{i + 1}"] = {
            "axes": {name: {"direction": _floats(machine.directions[i, j]),
                            "point": _floats(machine.points[i, j])}
                     for j, name in enumerate(JOINTS)},
            "actuator_offset": float(machine.offsets[i]),
            "home": [_floats(row) for row in machine.home[i]],
            "u_distance": float(dist[i]),
            "u_angle_deviation_deg": float(np.degrees(dev[i])),
        }
    tr = machine.tracker
    return {
        "format": TRUTH_FORMAT,
        "units": {"length": "mm", "angle": "deg"},
        "d_ref": float(machine.d_ref),
        "error_scale": float(machine.error_scale),
        "limbs": limbs,
        "tracker": {
            "matrix": [_floats(row) for row in tr],
            "position": _floats(tr[:3, 3]),
            "rotation_xyz_deg": _floats(Rotation.from_matrix(tr[:3, :3]).as_euler("XYZ",
                                                                                degrees=True)),
            "position_in_A": _floats(machine.tracker_position),
        },
    }


def _floats(a: np.ndarray) -> list[float]:
    return [float(v) for v in a]


class _Truth:
    """Typed access to a parsed truth YAML; errors name the file, line, column and key."""

    def __init__(self, data: Any, marks: dict, path: str) -> None:
        self.data, self.marks, self.path = data, marks, path

    def fail(self, key: tuple, message: str) -> PrrucalError:
        at = key
        while at and at not in self.marks:
            at = at[:-1]
        line, col = self.marks.get(at, (None, None))
        return PrrucalError(f"'{'.'.join(map(str, key)) or 'document'}': {message}",
                            self.path, line, col)

    def get(self, key: tuple) -> Any:
        node = self.data
        for i, k in enumerate(key):
            if not isinstance(node, dict):
                raise self.fail(key[:i], "must be a mapping")
            if k not in node:
                raise self.fail(key[:i + 1], "missing (a truth file from 'prrucal simulate "
                                             "--truth' has it)")
            node = node[k]
        return node

    def array(self, key: tuple, shape: tuple[int, ...]) -> np.ndarray:
        value = self.get(key)
        if not _numbers(value) or np.shape(value) != shape:
            what = "a number" if not shape else \
                f"{'×'.join(map(str, shape))} numbers" + (" (a list of rows)" if len(shape) > 1
                                                          else "")
            raise self.fail(key, f"must be {what}")
        out = np.array(value, dtype=float)
        if not np.all(np.isfinite(out)):
            raise self.fail(key, "must be finite")
        return out

    def rigid(self, key: tuple) -> np.ndarray:
        T = self.array(key, (4, 4))
        R = T[:3, :3]
        if np.abs(R.T @ R - np.eye(3)).max() > RIGID_TOL or np.linalg.det(R) < 0 \
                or np.any(T[3] != [0.0, 0.0, 0.0, 1.0]):
            raise self.fail(key, "is not a rigid transform (rotation, translation; last row "
                                 "0 0 0 1)")
        return T


def _numbers(value: Any) -> bool:
    """True for a number or nested lists of numbers (no booleans, no text)."""
    if isinstance(value, list):
        return all(_numbers(v) for v in value)
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def machine_from_truth(data: Any, marks: dict, path: str, robot: Robot) -> VirtualMachine:
    """The machine a truth YAML describes (see :func:`machine_truth`), checked against ``robot``.

    Refused: a wrong ``format``, missing or malformed keys, non-unit directions, non-rigid
    transforms, a ``d_ref`` other than the robot's, and joint lines or attachments farther
    from the robot's nominal ones than errors of the file's ``error_scale`` can explain (the
    machine was made for another robot.yaml).
    """
    r = _Truth(data, marks, path)
    if not isinstance(data, dict):
        raise r.fail((), "a truth file must be a mapping (from 'prrucal simulate --truth')")
    if data.get("format", TRUTH_FORMAT) != TRUTH_FORMAT:
        raise r.fail(("format",), f"expected '{TRUTH_FORMAT}', got {data['format']!r}")
    d_ref = float(r.array(("d_ref",), ()))
    if abs(d_ref - robot.d_ref) > 1e-9 * max(1.0, abs(robot.d_ref)):
        raise r.fail(("d_ref",), f"{d_ref:.6f} mm, but {_robot_label(robot)} gives "
                                 f"{robot.d_ref:.6f} mm: the machine was made for another "
                                 "robot geometry")
    scale = float(r.array(("error_scale",), ()))
    dirs, pts, home = np.zeros((3, 5, 3)), np.zeros((3, 5, 3)), np.zeros((3, 4, 4))
    offsets = np.zeros(3)
    for i in range(3):
        limb = ("limbs", f"L{i + 1}")
        for j, name in enumerate(JOINTS):
            dirs[i, j] = r.array((*limb, "axes", name, "direction"), (3,))
            if abs(np.linalg.norm(dirs[i, j]) - 1.0) > RIGID_TOL:
                raise r.fail((*limb, "axes", name, "direction"), "must be a unit vector")
            pts[i, j] = r.array((*limb, "axes", name, "point"), (3,))
        offsets[i] = float(r.array((*limb, "actuator_offset"), ()))
        home[i] = r.rigid((*limb, "home"))
    machine = VirtualMachine(d_ref=d_ref, directions=dirs, points=pts, home=home,
                             offsets=offsets, tracker=r.rigid(("tracker", "matrix")),
                             error_scale=scale)
    _check_near_nominal(r, machine, robot)
    machine.u_shift, machine.u_twist = machine.u_defects()
    return machine


def _robot_label(robot: Robot) -> str:
    return f"robot.yaml '{robot.name}'"


def _check_near_nominal(r: _Truth, machine: VirtualMachine, robot: Robot) -> None:
    """Each joint line within 10σ-sized errors (× max(1, error_scale)) of the nominal one."""
    k = max(1.0, machine.error_scale)
    sz = ErrorSizes()
    tol_angle, tol_point = 10 * k * sz.direction, 10 * k * sz.point + 1e-6
    dirs, pts = _nominal_lines(robot)
    for i in range(3):
        for j, name in enumerate(JOINTS):
            key = ("limbs", f"L{i + 1}", "axes", name)
            angle = np.arccos(np.clip(machine.directions[i, j] @ dirs[i, j], -1, 1))
            off = machine.points[i, j] - pts[i, j]
            dist = np.linalg.norm(off - (off @ dirs[i, j]) * dirs[i, j])
            if angle > tol_angle:
                raise r.fail((*key, "direction"), f"{np.degrees(angle):.3f}° from the nominal "
                             f"{name} axis of {_robot_label(robot)} (at most "
                             f"{np.degrees(tol_angle):.3f}°): made for another robot geometry")
            if dist > tol_point:
                raise r.fail((*key, "point"), f"{dist:.3f} mm from the nominal {name} line of "
                             f"{_robot_label(robot)} (at most {tol_point:.3f} mm): made for "
                             "another robot geometry")
        shift = np.linalg.norm(machine.home[i, :3, 3] - [0.0, 0.0, robot.reference_height])
        if shift > tol_point * np.sqrt(3):
            raise r.fail(("limbs", f"L{i + 1}", "home"), f"{shift:.3f} mm from the nominal "
                         f"attachment (0, 0, reference_height) of {_robot_label(robot)}: made "
                         "for another robot geometry")


def load_machine(path: str | Path, robot: Robot) -> VirtualMachine:
    """Read a truth YAML written by ``prrucal simulate --truth`` (:func:`machine_from_truth`)."""
    data, marks = load_yaml(path)
    return machine_from_truth(data, marks, str(path), robot)
