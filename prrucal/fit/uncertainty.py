"""Uncertainty propagation (README), first order.

The estimated unknowns have an error e (covariance C, k×k, internal units mm and rad), named
by the parameter catalogue (``L1.P.offset``…) and ``REG.*`` (the registration {A} → tracker,
:data:`prrucal.model.error_model.REGISTRATION_NAMES`). An output y of the calibrated model has the
error J·e with J = ∂y/∂ε at the calibrated model, so its covariance is J·C·Jᵀ:

- **platform pose at setpoints d** (FK): δX = M·δε, M = N⁻¹·G (error_model), and the pose
  coordinates (x, y, z, α, β, γ) move by δc = E⁻¹·δX, E = ``coordinate_twist_map``.
- **target k at p_k in {A}**: δp_k = [−[p_k]×, I]·δX.
- **corrected setpoints that hold (z, α, β)** (IK): per limb N_i·δX = N_i·J_ε,i·δε +
  N_i·J_a,i·δd_i with δX = E_f·(δx, δy, δγ) (E's columns of the free coordinates); stacked,
  A·(δx, δy, δγ, δd) = G·δε with A = [N·E_f, −H], so δd = (A⁻¹·G)₃…₅·δε.

``REG.*`` unknowns move nothing in {A}: their columns are zero for the pose, the targets in
{A} and the setpoints; they enter only where a prediction is mapped into the tracker frame
with the calibration's registration (``registration=True``: the point as the tracker sees
it, δp = δφ × p + δt, in {A} axes).

Before measuring, :func:`design_covariance` gives the covariance identification would have
for a pose design: C = (Φᵀ·W·Φ)⁻¹ (W the inverse point covariances of the noise model) over
the unknowns ``identify`` estimates (the structural set and the registration), the base
references among the rows. For a validation, :func:`held_out_covariance` predicts the
covariance of each measured-minus-predicted error (model, tracker noise, base registration).
"""

from __future__ import annotations

import re

import numpy as np

from ..errors import PrrucalError
from ..measurement.measurements import Measurements
from ..measurement.noise import (
    TrackerNoise,
    diagonal_covariance,
    parse_tracker_noise,
    point_covariance,
    whitening,
)
from ..measurement.registration import Registration
from ..model import error_model as em
from ..model import kinematics as kin
from ..model.robot import Robot
from .identifiability import (
    Sizes,
    _geometry_key,
    candidate_parameters,
    column_scale,
    reference_poses,
    scaled_columns,
    structural_identifiability,
)

Noise = float | TrackerNoise
"""A noise model: isotropic 1-sigma per coordinate (mm), or the spherical tracker model."""

WORKSPACE_POSES = 150
"""Poses over the robot's limits for :func:`workspace_accuracy`."""
WORKSPACE_SEED = 20261215
"""Fixed seed: the workspace figure is deterministic for a robot and a calibration."""


# ---------------------------------------------------------------- Jacobians


def column_index(model: kin.Model, names: list[str] | tuple[str, ...]) -> np.ndarray:
    """Position of each named unknown in [72 catalogue parameters, 6 REG.* terms]."""
    index = {p.name: k for k, p in enumerate(model.catalogue)}
    index.update({n: len(model.catalogue) + j for j, n in enumerate(em.REGISTRATION_NAMES)})
    unknown = [n for n in names if n not in index]
    if unknown:
        raise PrrucalError(f"covariance of an unknown parameter '{unknown[0]}'")
    return np.array([index[n] for n in names], int)


def _named(J: np.ndarray, J_reg: np.ndarray | None, model: kin.Model, names) -> np.ndarray:
    """Columns (…,k) of the named unknowns from J (…,72) and the REG columns (…,6) or zero."""
    if J_reg is None:
        J_reg = np.zeros((*J.shape[:-1], len(em.REGISTRATION_NAMES)))
    return np.concatenate([J, J_reg], axis=-1)[..., column_index(model, names)]


def pose_jacobian(model: kin.Model, res: kin.KinematicsResult, names) -> np.ndarray:
    """(N,6,k) ∂(x, y, z, α, β, γ)/∂ε at the poses of ``res`` (FK at fixed setpoints)."""
    M = em.platform_error_matrix(model, res.coords, res.joints)
    return _named(np.linalg.solve(kin.coordinate_twist_map(res.coords), M), None, model, names)


def target_jacobian(model: kin.Model, res: kin.KinematicsResult, names,
                    registration: bool = False) -> np.ndarray:
    """(N,K,3,k) ∂p_k/∂ε of the robot's targets in {A} at the poses of ``res``.

    With ``registration`` the REG.* columns are those of the point as the tracker sees it
    (δφ × p + δt, {A} axes), else zero.
    """
    pos = em.target_positions(res.T, model.robot.target_array)
    M = em.platform_error_matrix(model, res.coords, res.joints)
    P = em.point_motion_matrix(pos)
    return _named(np.einsum("nkij,njp->nkip", P, M), P if registration else None, model, names)


def setpoint_jacobian(model: kin.Model, res: kin.KinematicsResult, names) -> np.ndarray:
    """(N,3,k) ∂d/∂ε of the setpoints that hold (z, α, β) at the poses of ``res`` (IK)."""
    N, G, H = em.projected_equations(model, res.joints)
    E_free = kin.coordinate_twist_map(res.coords)[:, :, [0, 1, 5]]
    A = np.concatenate([N @ E_free, -H], axis=2)
    return _named(np.linalg.solve(A, G)[:, 3:], None, model, names)


def propagate(J: np.ndarray, cov: np.ndarray) -> np.ndarray:
    """J·C·Jᵀ for Jacobians J (…,a,k) and a covariance C (k,k) → (…,a,a)."""
    return J @ cov @ np.swapaxes(J, -1, -2)


def _subset(res: kin.KinematicsResult, keep: np.ndarray) -> kin.KinematicsResult:
    return kin.KinematicsResult(res.coords[keep], res.joints[keep], res.status[keep],
                                res.condition[keep])


def _where_solved(res: kin.KinematicsResult, fn) -> np.ndarray:
    """fn(the solved poses of res), with NaN rows where the pose has no solution."""
    good = res.solved & np.isfinite(res.coords).all(axis=1)
    part = fn(_subset(res, good))
    out = np.full((good.size, *part.shape[1:]), np.nan)
    out[good] = part
    return out


# ---------------------------------------------------------------- covariances of outputs


def pose_covariance(model: kin.Model, cov: np.ndarray, names, d: np.ndarray,
                    res: kin.KinematicsResult | None = None) -> np.ndarray:
    """(N,6,6) covariance of the pose (x, y, z mm; α, β, γ rad) the model gives for d (N,3).

    ``res``: the model's FK at d if already computed. NaN where FK fails.
    """
    res = kin.forward(model, d) if res is None else res
    return _where_solved(res, lambda r: propagate(pose_jacobian(model, r, names), cov))


def target_covariance(model: kin.Model, cov: np.ndarray, names, d: np.ndarray,
                      res: kin.KinematicsResult | None = None) -> np.ndarray:
    """(N,T,3,3) covariance (mm²) of the targets' positions in {A} at setpoints d (N,3)."""
    res = kin.forward(model, d) if res is None else res
    return _where_solved(res, lambda r: propagate(target_jacobian(model, r, names), cov))


def setpoint_covariance(model: kin.Model, cov: np.ndarray, names, zab: np.ndarray,
                        res: kin.KinematicsResult | None = None) -> np.ndarray:
    """(N,3,3) covariance (mm²) of the corrected setpoints for poses (z, α, β) (N,3; mm, rad).

    ``res``: the model's IK at zab if already computed. NaN where IK fails.
    """
    res = kin.inverse(model, *np.asarray(zab, float).T) if res is None else res
    return _where_solved(res, lambda r: propagate(setpoint_jacobian(model, r, names), cov))


def sigmas(cov: np.ndarray) -> np.ndarray:
    """1-sigma (…,a) from covariances (…,a,a): √diag."""
    return np.sqrt(np.maximum(np.diagonal(cov, axis1=-2, axis2=-1), 0.0))


# ---------------------------------------------------------------- workspace accuracy


def workspace_jacobian(model: kin.Model, names, robot: Robot, n_poses: int = WORKSPACE_POSES,
                       seed: int = WORKSPACE_SEED, registration: bool = False) -> np.ndarray:
    """(P·T,3,k) target Jacobians over poses spread over the robot's limits.

    ``n_poses`` random (z, α, β) within limits.z and the tilt limit, reachable under the
    nominal model (``identifiability.reference_poses``, fixed seed); of those, the poses the
    calibrated model reaches (IK status ok), each with every target of robot.yaml. In {A},
    or with ``registration`` as mapped by the calibration's registration (REG.* columns).
    """
    zab = reference_poses(robot, n_poses, seed)
    res = kin.inverse(model, *zab.T)
    J = target_jacobian(model, _subset(res, res.ok), names, registration)
    return J.reshape(-1, 3, J.shape[-1])


def in_frame(J: np.ndarray, names) -> np.ndarray:
    """J with the REG.* columns zero: the points in {A}, which the registration does not move
    (:func:`workspace_jacobian` without ``registration``)."""
    return np.where(np.isin(names, em.REGISTRATION_NAMES), 0.0, J)


def accuracy(J: np.ndarray, cov: np.ndarray) -> tuple[float, float, int]:
    """(RMS, 95th percentile, points) of the 3-D 1-sigma √trace(J·C·Jᵀ) over points J (P,3,k)."""
    s3 = np.sqrt(np.maximum(np.sum((J @ cov) * J, axis=(1, 2)), 0.0))
    if s3.size == 0:
        return float("nan"), float("nan"), 0
    return float(np.sqrt(np.mean(s3**2))), float(np.percentile(s3, 95)), int(s3.size)


def workspace_accuracy(model: kin.Model, cov: np.ndarray, names, robot: Robot,
                       n_poses: int = WORKSPACE_POSES, seed: int = WORKSPACE_SEED,
                       registration: bool = False) -> tuple[float, float, int]:
    """Predicted accuracy of the calibrated model over the workspace: (RMS, p95 mm, points).

    Per target and pose (see :func:`workspace_jacobian`), the 3-D 1-sigma uncertainty of its
    position, √trace(J·C·Jᵀ), at the pose the model's own setpoints for (z, α, β) give; RMS
    over all points and their 95th percentile. In {A} (default) it contains everything C
    holds for the parameters: their estimation noise and the base-frame uncertainty (the
    noise of the base references that define {A}). With ``registration``: the prediction as
    the tracker sees it through the calibration's registration (needs the REG.* terms in C;
    the base-frame error then largely cancels) — what a held-out check in the calibration's
    tracker set-up measures, less that check's own noise. Never included: the tracker noise
    of a later measurement, and the error of parameters held at nominal (unidentifiable
    ones; the U defects in the u-ignored model).
    """
    return accuracy(workspace_jacobian(model, names, robot, n_poses, seed, registration), cov)


# ---------------------------------------------------------------- noise models


def noise_covariance(points: np.ndarray, noise: Noise, origin: np.ndarray | None,
                     ) -> np.ndarray:
    """(M,3,3) covariance of points (M,3): σ²·I, or spherical seen from ``origin`` (3,)."""
    points = np.asarray(points, float)
    if isinstance(noise, TrackerNoise):
        if origin is None:
            raise PrrucalError("the spherical tracker noise model needs the tracker position "
                               "(robot.yaml tracker.position)")
        return point_covariance(points, origin, noise)
    return np.broadcast_to(float(noise) ** 2 * np.eye(3), (points.shape[0], 3, 3)).copy()


def registration_covariance(points: np.ndarray, cov: np.ndarray, weighted: bool = False,
                            ) -> np.ndarray:
    """(6,6) covariance of (δφ, δt) of the rigid fit of base references at ``points`` (M,3).

    The fit linearised: δr = K·n with A = [−[p]×, I] stacked, n the points' noise
    (covariances ``cov`` (M,3,3), {A} axes) and C_r = K·blockdiag(cov)·Kᵀ. Unweighted
    (Kabsch, as validation fits): K = (AᵀA)⁻¹·Aᵀ; ``weighted`` (as identification fits
    them): K = (Aᵀ·C⁻¹·A)⁻¹·Aᵀ·C⁻¹, so C_r = (Aᵀ·C⁻¹·A)⁻¹.
    """
    A = em.point_motion_matrix(np.asarray(points, float))
    if weighted:
        return np.linalg.inv(np.einsum("mia,mij,mjb->ab", A, np.linalg.inv(cov), A))
    K = np.linalg.solve(np.einsum("mia,mib->ab", A, A), A.reshape(-1, 6).T).reshape(6, -1, 3)
    return np.einsum("amj,mjk,bmk->ab", K, cov, K)


# ---------------------------------------------------------------- before measuring


def _design_prediction(model: kin.Model, d: np.ndarray | None, poses: np.ndarray | None,
                       ) -> em.Prediction:
    """Targets and their Jacobian at setpoints d (FK) or at poses (z, α, β) (nominal IK)."""
    if (d is None) == (poses is None):
        raise PrrucalError("give either setpoints or poses")
    if poses is not None:
        res = kin.inverse(model, *np.asarray(poses, float).T)
    else:
        res = kin.forward(model, np.asarray(d, float))
    bad = ~res.solved
    if bad.any():
        raise PrrucalError(f"{int(bad.sum())} pose(s) of the design have no solution "
                           f"(first: row {int(np.flatnonzero(bad)[0]) + 1})")
    pos = em.target_positions(res.T, model.robot.target_array)
    M = em.platform_error_matrix(model, res.coords, res.joints)
    return em.Prediction(res, pos, M)


def design_covariance(robot: Robot, d: np.ndarray | None = None, *,
                      poses: np.ndarray | None = None, visible: np.ndarray | None = None,
                      noise: Noise = 0.01, kind: str = "complete",
                      base_references: bool | None = None, model: kin.Model | None = None,
                      prior: Sizes | None = None, base_noise: Noise | None = None,
                      ) -> tuple[np.ndarray, list[str]]:
    """Covariance (k,k) and names of what ``identify`` would estimate from a pose design.

    The design: setpoints ``d`` (N,3) or poses ``poses`` (z, α, β) (N,3; mm, rad), at
    ``model`` (default nominal: before measuring, the machine is not known; propagate with
    Jacobians at the same model); ``visible`` (N,T) marks the targets measured at each pose.
    Unknowns, as ``identify`` has them: the structural set of ``kind`` (identifiability) and
    the six ``REG.*`` registration terms. With base references (``base_references``, default:
    robot.yaml has 3 or more) they are measured too: their rows [0, Φ_b] (Φ_b = [−[a]×, I] at
    their robot.yaml positions a) fix the registration up to their noise, which thus enters
    the parameters' covariance (the base-frame uncertainty). Without them the registration is
    identified from the targets alone (its structural set). Noise: isotropic σ (mm) or
    :class:`TrackerNoise` with the tracker at ``robot.tracker.position``, whitening every row
    (W, WᵀW = C⁻¹ of each point). ``prior`` (identifiability.Sizes, as ``identify``'s): one
    row 1/σ per parameter. ``base_noise``: the base references' noise when not ``noise``.
    Then, with Φ the stacked whitened rows,

        C = (Φᵀ·Φ)⁻¹     (unscaled to mm and rad).
    """
    model = kin.Model.nominal(robot) if model is None else model
    pred = _design_prediction(model, d, poses)
    mask = np.ones(pred.positions.shape[:2], bool) if visible is None else np.asarray(visible)
    if base_references is None:
        base_references = len(robot.base_references) >= 3
    idx = candidate_parameters(model, kind)
    scale = column_scale(model, idx, True)
    sel = structural_identifiability(robot, kind, not base_references).identified
    if base_references:
        sel = np.concatenate([sel, idx.size + np.arange(6)])
    origin = None if robot.tracker is None else robot.tracker.position
    Phi = scaled_columns(pred.jacobian[mask], pred.positions[mask], idx, scale, True)
    rows = [np.einsum("mij,mjn->min", whitening(
        noise_covariance(pred.positions[mask], noise, origin)), Phi)]
    if base_references:
        refs = robot.base_reference_array
        Phi_b = np.zeros((refs.shape[0], 3, scale.size))
        Phi_b[..., idx.size:] = em.point_motion_matrix(refs) * scale[idx.size:]
        rows.append(np.einsum("mij,mjn->min", whitening(noise_covariance(
            refs, noise if base_noise is None else base_noise, origin)), Phi_b))
    A = np.concatenate(rows).reshape(-1, scale.size)[:, sel]
    info = A.T @ A
    if prior is not None:
        par = np.flatnonzero(sel < idx.size)
        is_angle = np.array([model.catalogue[k].is_angle for k in idx[sel[par]]])
        info[par, par] += (scale[sel[par]] / prior.of(is_angle)) ** 2
    names = [model.catalogue[k].name for k in idx] + em.REGISTRATION_NAMES
    s = scale[sel]
    return np.linalg.inv(info) * np.outer(s, s), [names[k] for k in sel]


# ---------------------------------------------------------------- held-out measurements


def measured_covariance(points: np.ndarray, sigmas: np.ndarray | None, noise: Noise,
                        ) -> np.ndarray:
    """(M,3,3) tracker-frame covariance of measured points (M,3): their own 1-sigma
    ``sigmas`` (M,3) where given (finite), else the noise model (spherical: from the
    tracker-frame origin, where the instrument stands)."""
    points = np.asarray(points, float).reshape(-1, 3)
    C = noise_covariance(points, noise, np.zeros(3))
    if sigmas is not None:
        own = np.isfinite(sigmas).all(axis=1)
        C[own] = diagonal_covariance(sigmas[own])
    return C


BASE_MODES = ("own", "shared", "calibration")
"""Where validation's registration comes from, for :func:`held_out_covariance`."""


def held_out_covariance(model: kin.Model, cov: np.ndarray, names, meas: Measurements,
                        registration: Registration, base: str, noise: Noise,
                        bias: np.ndarray | None = None, base_noise: Noise | None = None,
                        ) -> dict[str, np.ndarray]:
    """Predicted covariance (N,K,3,3) ({A} axes, mm²) of each validation error y − ŷ, by part.

    ``registration`` is the one validation maps the predictions with; ``base`` says what it
    is: ``own`` — the rigid fit of the file's base references (every set), measured apart
    from the calibration's; ``shared`` — that fit, of the very base references the
    calibration was fitted with; ``calibration`` — the calibration's registration. Parts:

    - ``model``: J·C·Jᵀ of the predicted target at the file's setpoints; in {A} for ``own``
      (C holds the calibration's base-frame uncertainty), through the registration (with
      the REG.* terms of C, where the base-frame error cancels) otherwise;
    - ``noise``: the tracker noise of the measured point (:func:`measured_covariance`),
      Rᵀ·C_y·R;
    - ``registration``: [−[p]×, I]·C_r·[−[p]×, I]ᵀ; ``own``: C_r of the file's fit;
      ``shared``: the unweighted fit's C_r minus the weighted one identification used (the
      two fits of the same points differ by that much, independently of the calibration's
      error, see :func:`registration_covariance`); zero for ``calibration``;
    - ``prior_bias`` (when ``bias`` (k,) is given, a MAP fit's x̂ − x_d over ``names``):
      (J·b)(J·b)ᵀ, the error a too-tight prior leaves in the prediction.

    ``base_noise``: the base references' noise model, when not ``noise``. NaN where a point
    is not measured or not predicted.
    """
    if base not in BASE_MODES:
        raise PrrucalError(f"unknown base mode '{base}' (one of {', '.join(BASE_MODES)})")
    robot, R = model.robot, registration.R
    res = kin.forward(model, meas.d)
    ok = meas.mask
    parts = {"model": _where_solved(res, lambda r: propagate(
        target_jacobian(model, r, names, registration=base != "own"), cov))}
    if bias is not None:
        parts["prior_bias"] = _where_solved(res, lambda r: propagate(
            target_jacobian(model, r, names, registration=base != "own"),
            np.outer(bias, bias)))
    parts["noise"] = np.full((*ok.shape, 3, 3), np.nan)
    sig = None if meas.sigmas is None else meas.sigmas[ok]
    parts["noise"][ok] = R.T @ measured_covariance(meas.points[ok], sig, noise) @ R
    parts["registration"] = np.zeros_like(parts["noise"])
    if base != "calibration":
        src, C_b = _base_points(meas, robot, noise if base_noise is None else base_noise)
        C_b = R.T @ C_b @ R
        C_r = registration_covariance(src, C_b)
        if base == "shared":
            C_r = C_r - registration_covariance(src, C_b, weighted=True)
        pos = em.target_positions(res.T, robot.target_array)
        parts["registration"] = propagate(em.point_motion_matrix(pos), C_r)
    for part in parts.values():
        part[~ok] = np.nan
    return parts


def _base_points(meas: Measurements, robot: Robot, noise: Noise,
                 ) -> tuple[np.ndarray, np.ndarray]:
    """robot.yaml positions (M,3) and tracker-frame covariances (M,3,3) of every measured
    base reference of every set (as ``registration.register_base`` fits them)."""
    src, pts, sig = [], [], []
    for set_name, points in (getattr(meas.base, "sets", None) or {"": meas.base}).items():
        own = meas.base_sigmas.get(set_name, {})
        for n in robot.base_references:
            if n in points:
                src.append(robot.base_references[n])
                pts.append(points[n])
                sig.append(own.get(n, np.full(3, np.nan)))
    return np.array(src), measured_covariance(np.array(pts), np.array(sig), noise)


def predicted_rms(parts: dict[str, np.ndarray], used: np.ndarray) -> dict[str, float | None]:
    """RMS 3-D error √(mean trace C) over the ``used`` points (N,K): in all and per part."""
    if not used.any():
        return {"rms": None, **dict.fromkeys(parts)}
    traces = {k: np.maximum(np.trace(v[used], axis1=1, axis2=2), 0.0)  # round-off: ≥ 0
              for k, v in parts.items()}
    out: dict[str, float | None] = {"rms": float(np.sqrt(np.mean(sum(traces.values()))))}
    out.update({k: float(np.sqrt(np.mean(t))) for k, t in traces.items()})
    return out


def calibration_noise(data: dict) -> Noise:
    """The noise model a calibration was identified with, from its YAML data: the spherical
    tracker model named in ``fit.noise_model`` (``range=MM,angle=URAD``), else the fit's σ
    per coordinate (mm)."""
    fit = data.get("fit") or {}
    spec = re.search(r"range=[^,\s]+,angle=[^\s,;)]+", str(fit.get("noise_model") or ""))
    if spec:
        return parse_tracker_noise(spec.group(0))
    return float(fit["sigma"])


def calibration_base_noise(data: dict) -> Noise:
    """The base references' noise a calibration was identified with: their own σ̂
    (``fit.sigma_base_references``, an unweighted fit with enough of them), else
    :func:`calibration_noise`."""
    own = (data.get("fit") or {}).get("sigma_base_references")
    return calibration_noise(data) if own is None else float(own)


# ---------------------------------------------------------------- workspace margin

MARGIN_POSES = 60
"""Poses over the limits at which :func:`workspace_margin` takes the largest spread."""
_MARGINS: dict[tuple, tuple[float, float]] = {}


def workspace_margin(robot: Robot) -> tuple[float, float]:
    """(z mm, tilt rad): how far the real pose at nominal setpoints may lie from the nominal
    pose, the largest 1-sigma of z and of α, β over poses within the limits when every
    candidate parameter errs by its tolerance (robot.yaml ``tolerances``, else 0.5 mm and
    1 mrad), J·diag(t²)·Jᵀ. ``plan`` keeps its poses this far inside the limits and
    ``validate`` flags a pose as outside only beyond the limits plus this, so that no
    planned pose is flagged (two margins: about 2 sigma between them)."""
    tol = robot.tolerances
    length, angle = (0.5, 1e-3) if tol is None else (tol.length, tol.angle)
    key = (_geometry_key(robot), length, angle)
    if key not in _MARGINS:
        model = kin.Model.nominal(robot)
        idx = candidate_parameters(model, "complete")
        t = np.array([angle if model.catalogue[k].is_angle else length for k in idx])
        res = kin.inverse(model, *reference_poses(robot, MARGIN_POSES, WORKSPACE_SEED).T)
        names = [model.catalogue[k].name for k in idx]
        s = sigmas(pose_covariance(model, np.diag(t**2), names, res.d))
        _MARGINS[key] = (float(np.nanmax(s[:, 2])), float(np.nanmax(s[:, 3:5])))
    return _MARGINS[key]
