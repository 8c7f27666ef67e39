"""One P-R-R-R-R limb as a modified Denavit–Hartenberg chain, and the parameter catalogue.

Limb i runs from {A} to {B} (README: The model); with φ_i its azimuth and (q1..q4) the passive
angles of R1, R2, U1, U2 (q0 = d is the actuator value):

    T_i = Rz(φ_i)
          · Rx(P.alpha) Ry(P.beta) Tx(P.a) Rz(P.theta) Tz(d + P.offset)     P   (Hayati tilt β)
          · Rx(R1.alpha) Rz(q1 + R1.theta) Tz(R1.d)                         R1  (Craig MDH)
          · Rx(R2.alpha) Ry(R2.beta) Tx(R2.a) Rz(q2 + R2.theta)             R2  (Hayati: ∥ R1)
          · Rx(U1.alpha) Tx(U1.a) Rz(q3 + U1.theta) Tz(U1.d)                U1
          · Rx(U.alpha) Tx(U.a) Rz(q4 + U2.theta)                           U2  (U defects)
          · [Trans(B.x, B.y, B.z) · Rz(φ_i) · Rx(B.rx) · Ry(B.ry)]⁻¹         tool: U2 frame in {B}

Each MDH row is A_j = Rx(α_{j−1}) · Tx(a_{j−1}) · Rz(θ_j) · Tz(d_j) (Craig); for the nominally
parallel pair R1 ∥ R2 the row is Rx(α) · Ry(β) · Tx(a) · Rz(θ) (Hayati), with no d. Redundant
entries are left out: R1's a (same as P.a), R2's d (replaced by β), U2's d (same as B.z).
That leaves 20 geometric parameters per limb plus 4 passive-joint offsets, which can never be
identified (the passive joints are not measured) and are kept only so that the chain is written
in full. Nominal values reproduce the reference pose exactly with these reference passive angles:
q1 = atan2(−H, −(r1 − r2)), q2 = −π/2 − q1, q3 = −π/2, q4 = −π/2, H = √(l1² − (r1 − r2)²).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .robot import LIMB_AZIMUTHS, Robot

N_JOINTS = 5
"""Joint variables per limb: d (actuated), then q1..q4 (passive)."""

AXES = {"Rx": (0, True), "Ry": (1, True), "Rz": (2, True),
        "Tx": (0, False), "Ty": (1, False), "Tz": (2, False)}
"""Elementary transform → (local axis index, is a rotation)."""


@dataclass(frozen=True)
class Parameter:
    """One entry of the parameter vector."""

    name: str
    """Stable name, ``L{i}.{joint}.{symbol}``."""
    unit: str
    """``mm`` or ``rad`` (files show ``deg`` for angles)."""
    nominal: float
    meaning: str
    passive_offset: bool = False
    """A passive joint's zero offset: never identifiable."""
    u_defect: bool = False
    """U1–U2 distance or angle: held at nominal by the u-ignored model."""

    @property
    def is_angle(self) -> bool:
        return self.unit == "rad"


@dataclass(frozen=True)
class Element:
    """One elementary transform of a limb chain: kind(sign · value [+ joint variable])."""

    kind: str
    param: int | None
    """Index into the limb's parameter list, or None for a fixed value."""
    sign: float = 1.0
    joint: int | None = None
    """Joint variable added to the value (0 = d, 1..4 = q1..q4)."""
    fixed: float = 0.0
    """Value used when ``param`` is None."""


# (joint, symbol, unit, meaning, passive offset, U defect)
_SPEC = [
    ("P", "alpha", "rad", "tilt of the slider axis about the limb's radial direction"),
    ("P", "beta", "rad", "tilt of the slider axis about the limb's tangential direction"),
    ("P", "a", "mm", "radial position of the R1 axis (base radius)"),
    ("P", "theta", "rad", "yaw of the R1 axis about the slider axis"),
    ("P", "offset", "mm", "actuator zero offset (R1 height at a reading of 0)"),
    ("R1", "alpha", "rad", "angle between slider and R1 axes (nominal −90°)"),
    ("R1", "theta", "rad", "R1 passive-joint zero offset"),
    ("R1", "d", "mm", "position of link 1 along the R1 axis"),
    ("R2", "alpha", "rad", "tilt of R2 relative to R1 about link 1"),
    ("R2", "beta", "rad", "Hayati tilt of R2 relative to R1 (in place of d)"),
    ("R2", "a", "mm", "length of link 1 (R1 to R2)"),
    ("R2", "theta", "rad", "R2 passive-joint zero offset"),
    ("U1", "alpha", "rad", "angle between R2 and U1 axes (nominal −90°)"),
    ("U1", "a", "mm", "length of link 2 (R2 to U1)"),
    ("U1", "theta", "rad", "U1 passive-joint zero offset"),
    ("U1", "d", "mm", "position of the U cross along the U1 axis"),
    ("U", "alpha", "rad", "angle between U1 and U2 (nominal −90°): U-joint defect"),
    ("U", "a", "mm", "distance between U1 and U2 axes: U-joint defect"),
    ("U2", "theta", "rad", "U2 passive-joint zero offset"),
    ("B", "x", "mm", "U centre in {B}, x"),
    ("B", "y", "mm", "U centre in {B}, y"),
    ("B", "z", "mm", "U centre in {B}, z"),
    ("B", "rx", "rad", "tilt of the U2 axis in {B} about the limb's radial direction"),
    ("B", "ry", "rad", "tilt of the U2 axis in {B} about the limb's tangential direction"),
]
PARAMS_PER_LIMB = len(_SPEC)
_INDEX = {f"{j}.{s}": k for k, (j, s, _, _) in enumerate(_SPEC)}


def _p(key: str) -> int:
    return _INDEX[key]


def limb_elements(limb: int) -> list[Element]:
    """The chain of limb ``limb`` (0-based) as elementary transforms, in order."""
    phi = float(LIMB_AZIMUTHS[limb])
    E = Element
    return [
        E("Rz", None, fixed=phi),
        E("Rx", _p("P.alpha")), E("Ry", _p("P.beta")), E("Tx", _p("P.a")),
        E("Rz", _p("P.theta")), E("Tz", _p("P.offset"), joint=0),
        E("Rx", _p("R1.alpha")), E("Rz", _p("R1.theta"), joint=1), E("Tz", _p("R1.d")),
        E("Rx", _p("R2.alpha")), E("Ry", _p("R2.beta")), E("Tx", _p("R2.a")),
        E("Rz", _p("R2.theta"), joint=2),
        E("Rx", _p("U1.alpha")), E("Tx", _p("U1.a")), E("Rz", _p("U1.theta"), joint=3),
        E("Tz", _p("U1.d")),
        E("Rx", _p("U.alpha")), E("Tx", _p("U.a")), E("Rz", _p("U2.theta"), joint=4),
        E("Ry", _p("B.ry"), sign=-1.0), E("Rx", _p("B.rx"), sign=-1.0),
        E("Rz", None, fixed=-phi),
        E("Tx", _p("B.x"), sign=-1.0), E("Ty", _p("B.y"), sign=-1.0),
        E("Tz", _p("B.z"), sign=-1.0),
    ]


def catalogue(robot: Robot) -> list[Parameter]:
    """All parameters of the three limbs with the reference pose's nominal values (72 entries)."""
    r1, r2 = robot.base_radius, robot.platform_radius
    out = []
    for i in range(3):
        phi = LIMB_AZIMUTHS[i]
        nominal = {"P.a": r1, "R1.alpha": -np.pi / 2, "R2.a": robot.link1,
                   "U1.alpha": -np.pi / 2, "U1.a": robot.link2, "U.alpha": -np.pi / 2,
                   "B.x": r2 * np.cos(phi), "B.y": r2 * np.sin(phi)}
        for joint, sym, unit, meaning in _SPEC:
            key = f"{joint}.{sym}"
            out.append(Parameter(
                name=f"L{i + 1}.{key}", unit=unit,
                nominal=float(nominal.get(key, 0.0)), meaning=meaning,
                passive_offset=sym == "theta" and joint in ("R1", "R2", "U1", "U2"),
                u_defect=joint == "U"))
    return out


def reference_passive_angles(robot: Robot) -> np.ndarray:
    """Nominal q1..q4 (rad) at the reference pose, identical for the three limbs."""
    dr = robot.base_radius - robot.platform_radius
    H = np.sqrt(robot.link1**2 - dr**2)
    q1 = np.arctan2(-H, -dr)
    return np.array([q1, -np.pi / 2 - q1, -np.pi / 2, -np.pi / 2])


def _rotation_entries(axis: int) -> tuple[int, int]:
    """(i, j) with R[i,i] = R[j,j] = cos, R[i,j] = −sin, R[j,i] = sin for a rotation about axis."""
    return {0: (1, 2), 1: (2, 0), 2: (0, 1)}[axis]


def elementary(kind: str, value: np.ndarray) -> np.ndarray:
    """Homogeneous transforms (N, 4, 4) of one elementary motion by ``value`` (N,)."""
    axis, rotation = AXES[kind]
    T = np.zeros((value.shape[0], 4, 4))
    T[:, 3, 3] = 1.0
    if not rotation:
        T[:, 0, 0] = T[:, 1, 1] = T[:, 2, 2] = 1.0
        T[:, axis, 3] = value
        return T
    c, s = np.cos(value), np.sin(value)
    i, j = _rotation_entries(axis)
    T[:, axis, axis] = 1.0
    T[:, i, i] = c
    T[:, j, j] = c
    T[:, i, j] = -s
    T[:, j, i] = s
    return T


def _unit_twist_t(F: np.ndarray, kind: str, out: np.ndarray) -> np.ndarray:
    """``out`` (6, N) ← the spatial twists of a unit elementary motion acting in the frames
    F (3,4,N) (batch last: rows 0..2 of each homogeneous frame): (w; p × w) or (0; t)."""
    axis, rotation = AXES[kind]
    w = F[:, axis]
    if not rotation:
        out[:3] = 0.0
        out[3:] = w
        return out
    p = F[:, 3]
    out[:3] = w
    for a in range(3):  # (p × w)_a, a → b, c cyclic
        b, c = (a + 1) % 3, (a + 2) % 3
        np.multiply(p[b], w[c], out=out[3 + a])
        out[3 + a] -= p[c] * w[b]
    return out


def post_multiply_t(F: np.ndarray, kind: str, value: np.ndarray | float) -> np.ndarray:
    """F ← F·E(value) in place for frames F (3,4,N) (batch last) and one elementary motion,
    by columns: a translation along axis a adds value·F[:, a] to the origin column; a
    rotation about a mixes the two other axis columns i, j: (F·R)_i = c·F_i + s·F_j,
    (F·R)_j = c·F_j − s·F_i."""
    axis, rotation = AXES[kind]
    if not rotation:
        F[:, 3] += F[:, axis] * value
        return F
    c, s = np.cos(value), np.sin(value)
    i, j = _rotation_entries(axis)
    Fi = F[:, i].copy()
    F[:, i] *= c
    F[:, i] += F[:, j] * s
    F[:, j] *= c
    F[:, j] -= Fi * s
    return F


def _times(F: np.ndarray, P: np.ndarray) -> np.ndarray:
    """F·P for frames F (3,4,N) (batch last) and a constant homogeneous P (4,4)."""
    return P.T @ F  # row r of F·P is F[r]ᵀ·P: (Pᵀ·F[r]) for each of the 3 rows


def chain_t(elements: list[Element], params: np.ndarray, joints: np.ndarray,
            parameters: bool = True) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """:func:`chain` with the batch last: ``joints`` (5, N) → end frames F (3,4,N) (rows 0..2
    of T), joint twists (6, 5, N), J_ε (6, PARAMS_PER_LIMB, N) or None.

    Each element acts on the frames by columns (:func:`post_multiply_t`) and gives its twist
    from the frame just after it; without ``parameters`` the runs of constant elements are
    multiplied first (one 4 × 4 product per run). Batch last keeps every element-wise
    operation on contiguous rows of N values (numpy is slow on short inner axes); the
    arithmetic is the batch-first chain's, so the results are the same to the last bit.
    """
    n = joints.shape[1]
    F = np.zeros((3, 4, n))
    F[0, 0] = F[1, 1] = F[2, 2] = 1.0
    J_joint = np.zeros((6, N_JOINTS, n))
    J_eps = np.zeros((6, PARAMS_PER_LIMB, n)) if parameters else None
    runs = None if parameters else _constant_runs(elements, params)
    for k, el in enumerate(elements):
        if runs is not None and el.joint is None:
            continue
        value = el.fixed if el.param is None else el.sign * params[el.param]
        if el.joint is not None:
            value = value + joints[el.joint]
        if runs is not None and runs[k] is not None:
            F = _times(F, runs[k])
        F = post_multiply_t(F, el.kind, value)
        if el.joint is not None:
            twist = _unit_twist_t(F, el.kind, J_joint[:, el.joint])
            if J_eps is not None and el.param is not None:
                np.multiply(twist, el.sign, out=J_eps[:, el.param])
        elif J_eps is not None and el.param is not None:  # each parameter in one element
            _unit_twist_t(F, el.kind, J_eps[:, el.param])
            if el.sign != 1.0:
                J_eps[:, el.param] *= el.sign
    return F if runs is None or runs[-1] is None else _times(F, runs[-1]), J_joint, J_eps


_RUNS: dict[tuple[tuple[Element, ...], bytes], list[np.ndarray | None]] = {}


def _constant_runs(elements: list[Element], params: np.ndarray) -> list[np.ndarray | None]:
    """Per element, the product (4 × 4) of the constant elements just before it if it is a
    joint's (None if there are none, or for a constant element), and last that of the
    constant elements after the last joint: kept per chain and parameter vector (Newton
    evaluates the chain of one model several times)."""
    key = (tuple(elements), np.asarray(params, float).tobytes())
    if key not in _RUNS:
        if len(_RUNS) > 64:
            _RUNS.clear()
        runs: list[np.ndarray | None] = []
        pending = None
        for el in elements:
            if el.joint is None:
                value = el.fixed if el.param is None else el.sign * params[el.param]
                E = elementary(el.kind, np.array([value]))[0]
                pending = E if pending is None else pending @ E
                runs.append(None)
            else:
                runs.append(pending)
                pending = None
        _RUNS[key] = [*runs, pending]
    return _RUNS[key]


def batch_first(a: np.ndarray) -> np.ndarray:
    """(…, N) → (N, …), contiguous."""
    return np.ascontiguousarray(np.moveaxis(a, -1, 0))


def homogeneous(F: np.ndarray) -> np.ndarray:
    """Frames F (3,4,N) (batch last) → (N,4,4) homogeneous transforms."""
    T = np.zeros((F.shape[-1], 4, 4))
    T[:, :3] = np.moveaxis(F, -1, 0)
    T[:, 3, 3] = 1.0
    return T


def chain(elements: list[Element], params: np.ndarray, joints: np.ndarray,
          parameters: bool = True) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """Forward chain of one limb and its twists (README: The model).

    ``params`` (PARAMS_PER_LIMB,), ``joints`` (N, 5). Returns the end pose T (N, 4, 4), the
    joint twists (N, 6, 5) and the parameter twists J_ε (N, 6, PARAMS_PER_LIMB) (``None``
    when ``parameters`` is False). Twists are spatial, in {A}, so that
    δT·T⁻¹ = J_joint·δjoints + J_ε·δε. Computed by :func:`chain_t`.
    """
    F, J_joint, J_eps = chain_t(elements, params, np.ascontiguousarray(joints.T), parameters)
    return homogeneous(F), batch_first(J_joint), None if J_eps is None else batch_first(J_eps)
