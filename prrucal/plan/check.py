"""`prrucal check`: what a robot.yaml means for a measurement campaign, before measuring.

The workspace is the box z × α × β of robot.yaml's limits, sampled on a regular grid and
solved by the nominal inverse kinematics (visibility of the targets from robot.yaml's tracker
over its reachable poses); identifiability is the structural one that ``identify`` uses;
the base-reference figure is the 1-sigma error of their rigid fit
(linearised: Cov(δφ, δt) = (Σ_j J_jᵀ C_j⁻¹ J_j)⁻¹ with J_j = [−[p_j]×, I]).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..errors import PrrucalError
from ..fit import identifiability as idf
from ..measurement import visibility as vis
from ..measurement.noise import TrackerNoise, point_covariance
from ..model import error_model as em
from ..model import kinematics as kin
from ..model.robot import Robot

GRID = (9, 13, 13)
"""Grid points along z, α and β of the workspace box."""
DEFAULT_SIGMA = 0.01
"""Tracker noise per coordinate (mm) assumed when robot.yaml gives none (simulate's default)."""
SOFT_CUT = 1.5
"""Pivots within this factor of the identifiability threshold make the cut a close call."""
FLAT_REFERENCES = 0.1
COLLINEAR_TARGETS = 1e-3
"""Three or more targets whose second principal spread is below this fraction of the first
lie on a line (to within a thousandth of their extent): refused, they fix no rotation about it."""
METRE_LENGTH, INCH_LENGTH = 2.0, 40.0
"""A robot.yaml whose largest geometry length (mm) is below these reads like metres or inches
(a laser tracker's nests alone are 12-38 mm across)."""
"""Base references whose second principal spread is below this fraction of the first are
nearly collinear: they fix the rotation about their line poorly."""


@dataclass
class Workspace:
    """The reachable part of the z × α × β box (nominal model)."""

    poses: int
    reachable: int
    status: dict[str, int]
    """Count of each status other than ``ok``."""
    actuator_used: tuple[float, float]
    """Smallest and largest actuator value over the reachable poses (mm)."""
    condition_max: float
    condition_at: tuple[float, float, float]
    """(z mm, α deg, β deg) of the worst condition."""
    condition_median: float

    @property
    def fraction(self) -> float:
        return self.reachable / self.poses


@dataclass
class ModelIdentifiability:
    """Structural identifiability of one model kind over poses spread across the workspace."""

    kind: str
    identified: list[str]
    unidentifiable: dict[str, list[tuple[str, float]]]
    """Each unidentifiable parameter → the identified ones that absorb it (coefficients)."""
    weakest: tuple[str, float]
    """The last identified pivot: name and |R_kk|/√m (mm RMS per 1 mm / 1 mrad)."""
    strongest_rest: tuple[str, float] | None
    """The first pivot below the cut (None when everything is identifiable)."""


@dataclass
class References:
    """Geometry of the base references and how well they fix {A}."""

    count: int
    spread: float
    """Largest distance between two references (mm)."""
    flatness: float
    """Second / first principal spread about their centroid (0: collinear)."""
    noise: str
    """The tracker noise the figures assume."""
    rotation: float | None = None
    """1-sigma of the fitted rotation, worst axis (rad); None with fewer than 3."""
    at_platform: float | None = None
    """1-sigma 3-D error (mm) the fit adds to a target at the reference pose (RMS over them)."""


@dataclass
class Visibility:
    """What the tracker at robot.yaml ``tracker.position`` sees over the reachable grid poses."""

    per_target: dict[str, float]
    """Fraction of the reachable poses at which each target is visible."""
    all_visible: float
    """Fraction of the reachable poses at which every target is visible."""
    blind: float
    """Fraction of the reachable poses at which no target is visible."""


@dataclass
class CheckReport:
    robot: Robot
    workspace: Workspace
    models: list[ModelIdentifiability]
    references: References
    visibility: Visibility | None
    """None when robot.yaml gives no tracker position, acceptance angle or target normal."""
    notes: list[str] = field(default_factory=list)


def solve_grid(robot: Robot) -> tuple[np.ndarray, kin.KinematicsResult]:
    """The grid (n, 3) of the z × α × β box of the limits and its nominal inverse kinematics."""
    z = np.linspace(*robot.z_limits, GRID[0])
    a = np.linspace(-robot.tilt, robot.tilt, GRID[1])
    b = np.linspace(-robot.tilt, robot.tilt, GRID[2])
    zab = np.stack(np.meshgrid(z, a, b, indexing="ij"), axis=-1).reshape(-1, 3)
    return zab, kin.inverse(kin.Model.nominal(robot), *zab.T)


def visibility(robot: Robot, res: kin.KinematicsResult) -> Visibility | None:
    """Visibility of the targets at the reachable poses of ``res`` (full pose, parasitic
    motion included), or None when robot.yaml cannot tell."""
    t = robot.tracker
    if t is None or t.position is None or t.acceptance_angle is None \
            or not robot.target_normals or not res.ok.any():
        return None
    seen = vis.visible_targets(robot, res.T[res.ok])
    return Visibility(dict(zip(robot.target_names, map(float, seen.mean(axis=0)))),
                      float(seen.all(axis=1).mean()), float((~seen.any(axis=1)).mean()))


def workspace(robot: Robot, solved: tuple[np.ndarray, kin.KinematicsResult] | None = None,
              ) -> Workspace:
    """Reachable fraction, actuator range and condition over the grid (see :func:`solve_grid`)."""
    zab, res = solved or solve_grid(robot)
    ok = res.ok
    names, counts = np.unique(res.status[~ok].astype(str), return_counts=True)
    status = dict(zip(names.tolist(), counts.tolist()))
    if not ok.any():
        return Workspace(len(zab), 0, status, (math.nan, math.nan), math.nan,
                         (math.nan,) * 3, math.nan)
    d = res.d[ok]
    cond = res.condition[ok]
    worst = int(np.argmax(cond))
    at = zab[ok][worst]
    return Workspace(len(zab), int(ok.sum()), status, (float(d.min()), float(d.max())),
                     float(cond[worst]), (float(at[0]), math.degrees(at[1]),
                                          math.degrees(at[2])), float(np.median(cond)))


def identifiability(robot: Robot, kind: str) -> ModelIdentifiability:
    """Which parameters of ``kind`` the geometry can identify (3 or more base references:
    registration from them; fewer: identified with the parameters)."""
    registration = len(robot.base_references) < 3
    Phi_s, names = idf.structural_system(robot, kind, registration)
    st = idf.structural_identifiability(robot, kind, registration)
    combos = idf.combinations(Phi_s, st.identified, st.unidentifiable)
    piv = st.pivots
    weakest = (names[int(piv[st.rank - 1, 0])], float(piv[st.rank - 1, 1]))
    rest = (names[int(piv[st.rank, 0])], float(piv[st.rank, 1])) if st.rank < len(piv) else None
    return ModelIdentifiability(
        kind, [names[k] for k in st.identified],
        {names[j]: [(names[k], c) for k, c in combos.get(int(j), [])]
         for j in st.unidentifiable}, weakest, rest)


def _noise(robot: Robot) -> tuple[TrackerNoise | None, float, str]:
    """Tracker noise model: robot.yaml's ``tracker.noise`` (spherical, needs a position) or
    an isotropic σ (``tracker_noise``, else DEFAULT_SIGMA)."""
    t = robot.tracker
    if t is not None and t.noise is not None and t.position is not None:
        return t.noise, 0.0, (f"tracker.noise range {t.noise.range:g} mm, angle "
                              f"{t.noise.angle * 1e6:g} µrad, from tracker.position")
    sigma = robot.tracker_noise or DEFAULT_SIGMA
    source = "tracker_noise" if robot.tracker_noise else "assumed, robot.yaml gives none"
    return None, sigma, f"σ = {sigma:g} mm per coordinate ({source})"


def references(robot: Robot) -> References:
    """Spread of the base references and the 1-sigma error of their rigid fit."""
    p = robot.base_reference_array
    gaps = np.linalg.norm(p[:, None] - p[None], axis=-1)
    flat = flatness(p)
    noise, sigma, text = _noise(robot)
    out = References(len(p), float(gaps.max()), flat, text)
    if len(p) < 3 or flat < 1e-9:
        return out
    if noise is not None:
        info = np.linalg.inv(point_covariance(p, robot.tracker.position, noise))
    else:
        info = np.broadcast_to(np.eye(3) / sigma**2, (len(p), 3, 3))
    J = em.point_motion_matrix(p)
    cov = np.linalg.inv(np.einsum("nji,njk,nkl->il", J, info, J))
    out.rotation = float(math.sqrt(np.linalg.eigvalsh(cov[:3, :3]).max()))
    q = robot.target_array + np.array([0.0, 0.0, robot.reference_height])
    Jq = em.point_motion_matrix(q)
    var = np.einsum("nij,jk,nik->n", Jq, cov, Jq)
    out.at_platform = float(math.sqrt(var.mean()))
    return out


def check(robot: Robot) -> CheckReport:
    """Everything ``prrucal check`` reports about a robot before measuring: the reachable
    workspace within the limits, the actuator range used, the worst singularity figure, the
    identifiable parameters, how well the base references fix the base frame, visibility.

    :returns: a ``CheckReport`` (mm and radians); ``summary_lines(report)`` of
        ``prrucal.plan.check`` gives the command's text. Raises :class:`PrrucalError` when no
        pose of the limits is reachable or the targets lie on a line.
    """
    _targets_spread(robot)
    solved = solve_grid(robot)
    ws = workspace(robot, solved)
    if ws.reachable == 0:
        why = ", ".join(f"{n} {c}" for n, c in ws.status.items())
        raise PrrucalError(f"no pose within limits.z and limits.tilt is reachable ({why}); "
                           "check geometry and limits", robot.source)
    report = CheckReport(robot, ws, [identifiability(robot, k) for k in idf.MODELS],
                         references(robot), visibility(robot, solved[1]))
    report.notes += _notes(robot, report)
    return report


def flatness(points: np.ndarray) -> float:
    """Second over first principal spread of points about their centroid (0: collinear)."""
    s = np.linalg.svd(points - points.mean(axis=0), compute_uv=False)
    return float(s[1] / s[0]) if s[0] > 0 else 0.0


def _targets_spread(robot: Robot) -> None:
    """Refuse three or more targets on a line, by the relative :data:`COLLINEAR_TARGETS`."""
    if len(robot.targets) < 3:
        return
    flat = flatness(robot.target_array)
    if flat < COLLINEAR_TARGETS:
        raise PrrucalError(f"'targets': {', '.join(robot.targets)} lie on a line (second over "
                           f"first principal spread {flat:.2g}, below {COLLINEAR_TARGETS:g}): "
                           "they fix no rotation about it; place a target off that line",
                           robot.source)


def unit_note(robot: Robot) -> str | None:
    """A warning when robot.yaml's lengths look like metres or inches, not mm."""
    largest = max(robot.base_radius, robot.platform_radius, robot.link1, robot.link2,
                  robot.reference_height)
    for limit, unit, factor in ((METRE_LENGTH, "metres", 1000), (INCH_LENGTH, "inches", 25.4)):
        if largest < limit:
            return (f"the largest geometry length is {largest:g}: robot.yaml looks "
                    f"like it is in {unit}, and prrucal reads millimetres (multiply every "
                    f"length by {factor:g})")
    return None


def _notes(robot: Robot, report: CheckReport) -> list[str]:
    """Warnings a user should act on before measuring."""
    notes = [n for n in (unit_note(robot),) if n]
    ws, refs = report.workspace, report.references
    if ws.fraction < 0.5:
        notes.append(f"only {100 * ws.fraction:.0f} % of the z × α × β box is reachable: "
                     "'plan' draws from that part only")
    ref = kin.inverse(kin.Model.nominal(robot), [robot.reference_height], [0.0], [0.0])
    if not ref.ok[0]:
        notes.append(f"the reference pose (z = reference_height, level) is not reachable "
                     f"({ref.status[0]}); d_ref = {robot.d_ref:.3f} mm")
    if refs.count < 3:
        notes.append(f"{refs.count} base reference(s): the tracker registration is identified "
                     "with the parameters, which makes more of them unidentifiable; give 3 "
                     "or more, spread around the base")
    elif refs.flatness < FLAT_REFERENCES:
        notes.append(f"the base references are nearly collinear (flatness "
                     f"{refs.flatness:.3f}): the rotation about their line is poorly fixed")
    if robot.tolerances is None:
        notes.append("no 'tolerances' (1-sigma manufacturing tolerance, mm and mrad): "
                     "identify fits without a prior, and leaves the parameter combinations the "
                     "poses barely determine at nominal (minimum norm); add tolerances: "
                     "{length: MM, angle: MRAD} to use them as its prior")
    seen = report.visibility
    if seen is not None and seen.blind > 0:
        notes.append(f"at {100 * seen.blind:.0f} % of the reachable poses the tracker sees no "
                     "target: move the tracker or turn the nests ('plan' keeps poses with "
                     "visible targets)")
    for m in report.models:
        if m.weakest[1] < SOFT_CUT * idf.RANK_TOL or (
                m.strongest_rest is not None and m.strongest_rest[1] > idf.RANK_TOL / SOFT_CUT):
            notes.append(_soft_cut_note(m))
    if ws.condition_max > robot.max_condition / 2:
        notes.append(f"worst condition {ws.condition_max:.3g} is near limits.condition "
                     f"({robot.max_condition:g})")
    return notes


def _soft_cut_note(m: ModelIdentifiability) -> str:
    rest = "" if m.strongest_rest is None else (
        f", the strongest held one {m.strongest_rest[0]} {m.strongest_rest[1]:.2g}")
    return (f"{m.kind} model: the cut between identifiable and not is close (threshold "
            f"{idf.RANK_TOL:g} mm RMS per 1 mm or 1 mrad; the weakest identified combination ends "
            f"in {m.weakest[0]} at {m.weakest[1]:.2g}{rest}): a slightly different geometry "
            "or limits can move a parameter across it")


def summary_lines(report: CheckReport) -> list[str]:
    """Plain text of the report (what the CLI prints)."""
    rb, ws, refs = report.robot, report.workspace, report.references
    lo, hi = rb.actuator_limits
    used = ws.actuator_used
    lines = [
        f"robot '{rb.name}': {len(rb.targets)} targets, {len(rb.base_references)} base "
        f"references; d_ref = {rb.d_ref:.3f} mm (actuator value at the reference pose)",
        "",
        f"workspace: z {rb.z_limits[0]:g}…{rb.z_limits[1]:g} mm, |α|, |β| ≤ "
        f"{math.degrees(rb.tilt):g}° on a {'×'.join(map(str, GRID))} grid",
        f"  reachable        {ws.reachable} of {ws.poses} poses "
        f"({100 * ws.fraction:.1f} %)",
    ]
    if ws.status:
        lines.append("  not reachable    " + ", ".join(f"{n.replace('_', ' ')} {c}"
                                                     for n, c in ws.status.items()))
    lines += [
        f"  actuator used    {used[0]:.1f} … {used[1]:.1f} mm of {lo:g} … {hi:g} "
        f"({100 * (used[1] - used[0]) / (hi - lo):.0f} % of the range)",
        f"  condition        median {ws.condition_median:.3g}, worst {ws.condition_max:.3g} "
        f"at z {ws.condition_at[0]:g} mm, α {ws.condition_at[1]:g}°, β "
        f"{ws.condition_at[2]:g}° (limit {rb.max_condition:g})",
        "",
    ]
    for m in report.models:
        total = len(m.identified) + len(m.unidentifiable)
        lines.append(f"identifiable, {m.kind} model: {len(m.identified)} of {total} "
                     "parameters" + (" (the others are held at nominal; each one's effect is "
                                     "absorbed by the listed ones, coefficients per 1 mm or 1 "
                                     "mrad)" if m.unidentifiable else ""))
        for name, combo in m.unidentifiable.items():
            absorbed = ", ".join(f"{n} ({c:+.3g})" for n, c in combo[:3]) or "nothing"
            lines.append(f"  not identifiable {name:<14} absorbed by {absorbed}")
    lines += ["", f"base references: {refs.count}, largest distance {refs.spread:.1f} mm, "
                  f"flatness {refs.flatness:.2f} (0 = collinear, 1 = evenly spread)"]
    if refs.rotation is not None:
        lines.append(f"  frame from their fit, 1-sigma: rotation {1e3 * refs.rotation:.4f} "
                     f"mrad, {refs.at_platform:.4f} mm at the targets (reference pose); "
                     f"noise {refs.noise}")
    lines += ["", *_visibility_lines(report)]
    lines += [f"note: {n}" for n in report.notes]
    return lines


def _visibility_lines(report: CheckReport) -> list[str]:
    rb, seen = report.robot, report.visibility
    if seen is None:
        missing = ("tracker section" if rb.tracker is None else
                   "tracker.position" if rb.tracker.position is None else
                   "tracker.acceptance_angle" if rb.tracker.acceptance_angle is None else
                   "target normal")
        return [f"visibility: not checked (robot.yaml has no {missing}; every target counts "
                "as visible)"]
    t = rb.tracker
    out = [f"visibility from the tracker at {_xyz(t.position)} mm, acceptance "
           f"{math.degrees(t.acceptance_angle):g}°, over the reachable poses:"]
    out += [f"  {name:<16} visible at {100 * f:5.1f} %" + ("" if name in rb.target_normals
                                                           else " (no normal: always)")
            for name, f in seen.per_target.items()]
    out.append(f"  all targets      {100 * seen.all_visible:5.1f} %, none "
               f"{100 * seen.blind:.1f} %")
    return out


def _xyz(v: np.ndarray) -> str:
    return "(" + ", ".join(f"{x:g}" for x in v) + ")"


def to_json(report: CheckReport) -> dict:
    """Plain data of the report (mm, deg)."""
    ws, refs = report.workspace, report.references
    return {
        "robot": report.robot.name,
        "workspace": {"grid": list(GRID), "poses": ws.poses, "reachable": ws.reachable,
                      "fraction": ws.fraction, "not_reachable": ws.status,
                      "actuator_used": list(ws.actuator_used),
                      "condition_max": ws.condition_max, "condition_at": list(ws.condition_at),
                      "condition_median": ws.condition_median},
        "identifiability": {m.kind: {"identified": m.identified,
                                     "weakest_identified": list(m.weakest),
                                     "strongest_held": None if m.strongest_rest is None
                                     else list(m.strongest_rest),
                                     "unidentifiable": {k: [{"with": n, "coefficient": c}
                                                            for n, c in v]
                                                        for k, v in m.unidentifiable.items()}}
                            for m in report.models},
        "base_references": {"count": refs.count, "spread": refs.spread,
                            "flatness": refs.flatness, "noise": refs.noise,
                            "rotation_mrad": None if refs.rotation is None
                            else 1e3 * refs.rotation, "at_targets": refs.at_platform},
        "visibility": None if report.visibility is None else {
            "per_target": report.visibility.per_target,
            "all_visible": report.visibility.all_visible, "blind": report.visibility.blind},
        "notes": report.notes,
    }
