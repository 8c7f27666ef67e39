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
from typing import Any

import numpy as np
import pandas as pd

from ..errors import PrrucalError
from ..measurement.measurements import Measurements
from ..measurement.noise import TrackerNoise, point_covariance
from ..measurement.tables import QUATERNION_COLUMNS
from ..measurement.visibility import acceptance_angles, normals_array, visible
from ..model.orientation import orientation_noise
from ..model.robot import LIMB_AZIMUTHS, Robot
from .base_again import moved_references, set_name
from .probe import probe_quaternions
from .screws import adjoint, exp_rotation, exp_twist, pose_error, pose_from_task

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
        Rz = exp_rotation(np.array([0.0, 0.0, phi]))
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
    tilt = exp_rotation(np.radians(rng.uniform(0, 3)) * np.array([np.cos(ax), np.sin(ax), 0]))
    R_AT = exp_rotation(np.array([0, 0, rng.uniform(0, 2 * np.pi)])) @ tilt
    T = np.eye(4)
    T[:3, :3] = R_AT.T
    T[:3, 3] = -R_AT.T @ centre
    return T


def make_machine(robot: Robot, rng: np.random.Generator, error_scale: float = 1.0,
                 u_defects: bool = True, tracker_distance: tuple[float, float] = (2000, 4000),
                 sizes: ErrorSizes | None = None) -> VirtualMachine:
    """A random virtual machine: the nominal joint lines moved by errors of
    ``sizes``·``error_scale`` (1-sigma 0.2 mm and 1 mrad at scale 1), drawn from ``rng``.

    Per limb: P, R1, R2 directions tilted; R1, R2 lines shifted perpendicular to themselves
    (the P line passes through the real R1 point; its position has no kinematic effect); the
    U cross moved rigidly (rotation vector and centre shift); then, if ``u_defects``, U2 is
    shifted along the U1–U2 common normal and turned about it (else U1 and U2 intersect at
    exactly 90°); actuator offset; platform attachment M_i = (R_δ, (0, 0, h) + δp).
    The tracker pose is random, at ``robot.tracker.position`` when given.

    Example: ``machine = prrucal.make_machine(robot, np.random.default_rng(3))``.

    :returns: a ``VirtualMachine`` (what ``simulate --truth`` saves), to measure with
        :func:`measure` or :func:`simulate_tracker`.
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
        Q = exp_rotation(rng.normal(0.0, sz.direction * s, 3))
        u1, u2 = Q @ dirs[i, 3], Q @ dirs[i, 4]
        centre = pts[i, 3] + rng.normal(0.0, sz.point * s, 3)
        # drawn either way, so machines with and without U defects share every other error
        on = 1.0 if u_defects else 0.0
        shift[i] = on * _defect_size(rng, sz.u_distance * s)
        twist[i] = on * _defect_size(rng, sz.u_angle * s)
        n = np.cross(u1, u2)
        dirs[i, 3], pts[i, 3] = u1, centre
        dirs[i, 4] = exp_rotation(twist[i] * n) @ u2
        pts[i, 4] = centre + shift[i] * n
        home[i, :3, :3] = exp_rotation(rng.normal(0.0, sz.home_rotation * s, 3))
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
    quaternions: np.ndarray | None = None
    """(N, T, 4) the 6-D probes' orientations R_TP (unit quaternions, scalar first, tracker
    frame), NaN for the other targets and the unseen; None without probes."""
    later: dict[str, dict[str, np.ndarray]] = field(default_factory=dict)
    """Base-reference sets measured again at the end: ``base-<tag>`` → name → point."""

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
        the seen targets pose by pose, then the :attr:`later` sets (README: File formats,
        generic tracker CSV)."""
        n, k = self.seen.shape
        pose = np.repeat(np.array(self.pose_ids, dtype=object), k)[self.seen.ravel()]
        name = np.tile(np.array(self.targets, dtype=object), n)[self.seen.ravel()]
        frame = pd.DataFrame({"pose_id": ["base"] * len(self.base) + list(pose),
                              "target": list(self.base) + list(name)})
        xyz = np.concatenate([np.array(list(self.base.values())).reshape(-1, 3),
                              self.points[self.seen]])
        frame[["x", "y", "z"]] = xyz
        if self.quaternions is not None:
            frame[list(QUATERNION_COLUMNS)] = np.concatenate(
                [np.full((len(self.base), 4), np.nan), self.quaternions[self.seen]])
        later = [pd.DataFrame({"pose_id": key, "target": list(refs),
                               **dict(zip("xyz", np.array(list(refs.values())).T))})
                 for key, refs in self.later.items()]
        return pd.concat([frame, *later], ignore_index=True)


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
            tracker_noise: TrackerNoise | None = None, base_again: str | None = None,
            base_drift: float = 0.0) -> Measured:
    """Measure ``robot``'s base references and, at setpoints d (N, 3), its targets.

    A target point is tracker·T·p_B (T from :meth:`VirtualMachine.forward`), plus
    :func:`point_noise`; it is seen when :func:`visibility.visible` says so for the tracker at
    :attr:`VirtualMachine.tracker_position` and ``robot.tracker.acceptance_angle`` (noise is
    drawn for every point, seen or not, so visibility does not change the others' noise).
    ``base_again`` TAG measures the base references again at the end (set ``base-TAG``, fresh
    noise, the tracker moved by ``base_drift`` mm, :mod:`.base_again`).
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
    seen = visible(T[:, :3, :3], T[:, :3, 3], tgt, normals_array(robot),
                   machine.tracker_position, acceptance_angles(robot))
    points = xyz[len(refs):].reshape(pts.shape)
    points[~seen] = np.nan
    quats = probe_quaternions(robot, Rt @ T[:, :3, :3], rng,
                              orientation_noise(robot, tracker_noise))
    if quats is not None:
        quats[~seen] = np.nan
    later = {}
    if base_again is not None:
        moved = moved_references(robot, machine.tracker, rng, base_drift)
        later[set_name(base_again)] = dict(zip(robot.base_references, moved + point_noise(
            moved, rng, noise_mm, tracker_noise)))
    return Measured(ids, list(robot.targets), points, seen,
                    dict(zip(robot.base_references, xyz[:len(refs)])), quats, later)


TRACKER_FLOAT_FORMAT = "%.6f"
"""Coordinates in a written tracker CSV: 1 nm, as a tracker's export gives them."""


def simulate_tracker(robot: Robot, machine: VirtualMachine, d: np.ndarray,
                     pose_ids: Sequence[Any], rng: np.random.Generator,
                     noise_mm: float = 0.01,
                     tracker_noise: TrackerNoise | None = None) -> pd.DataFrame:
    """What ``prrucal simulate`` writes: the virtual tracker's rows for ``machine`` driven to
    the setpoints d (N, 3) mm (``pose_ids`` their names): the base references (``pose_id``
    ``base``), then each target it can see, in the tracker frame (mm).

    Noise: σ = ``noise_mm`` per coordinate, or the spherical ``tracker_noise`` (take both from
    :func:`noise_model`), drawn from ``rng``.

    :returns: a DataFrame ``pose_id,target,x,y,z``, for :func:`write_tracker`.
    """
    return measure(robot, machine, d, pose_ids, rng, noise_mm, tracker_noise).rows()


def measurements_of(robot: Robot, machine: VirtualMachine, d: np.ndarray,
                    rng: np.random.Generator | int | None = None, noise: float = 0.01,
                    pose_ids: Sequence[Any] | None = None,
                    tracker_noise: TrackerNoise | None = None) -> Measurements:
    """The virtual tracker's measurements of ``machine`` at setpoints d (N, 3) mm, in memory:
    what :func:`read_measurements` gives for the file that ``simulate`` and ``import`` make
    (tracker frame; targets it cannot see are masked).

    Gaussian noise of σ = ``noise`` mm per coordinate, or the spherical ``tracker_noise``,
    drawn from ``rng`` (a Generator or a seed). Pose ids are P000, P001, … unless given.

    Example: ``measured = prrucal.measure(robot, machine, d, rng=4)``.

    :returns: :class:`Measurements`, for :func:`identify_errors` or
        :func:`validate_calibration`.
    """
    d = np.atleast_2d(np.asarray(d, float))
    ids = [f"P{k:03d}" for k in range(d.shape[0])] if pose_ids is None else list(pose_ids)
    m = measure(robot, machine, d, ids, np.random.default_rng(rng), noise, tracker_noise)
    R = None
    if m.quaternions is not None:
        from scipy.spatial.transform import Rotation

        R = np.full((*m.seen.shape, 3, 3), np.nan)
        R[m.seen & np.isfinite(m.quaternions).all(-1)] = Rotation.from_quat(
            m.quaternions[m.seen & np.isfinite(m.quaternions).all(-1)],
            scalar_first=True).as_matrix()
    return Measurements(m.pose_ids, d, m.points, m.seen, m.base, orientations=R)
