"""Validation of a calibration on held-out measurements (README: What the reported figures mean).

The error of a model at a measured point is the 3-D distance e = |y − ŷ| between the measured
target position y (tracker frame) and the model's prediction ŷ = R·p_A + t, where p_A is the
target position in {A} predicted for that pose and (R, t) is the registration {A} → tracker.

- **Registration**: the least-squares rigid fit of the file's own base references
  (``"base references"``); only when the file has fewer than 3 usable ones, the
  calibration's registration (``"calibration"``, which assumes the tracker has not moved).
  Targets are never used to fit it: that would absorb, and hide, part of the errors.
- **"Before" (nominal)** is the nominal model under the same registration: with base
  references it is ``identify``'s "before" (both fit the nominal model in the base-reference
  frame); without them both models are placed by the calibration's registration, which
  belongs to the calibrated parameters and absorbs part of their offsets, so the nominal
  figure is then larger than ``identify``'s (which can only fit the nominal model to the
  targets).
- **Two modes**. ``setpoints`` (:func:`validate`): p_A from the numerical FK of each model at
  the file's d1..d3; "before" is the nominal model, "after" the calibrated one.
  ``commanded`` (:func:`validate_commanded`, for measurements taken after compensation):
  p_A at the commanded pose — (z, α, β) from a poses table with the calibrated model's
  parasitic (x, y, γ) from its IK; only the achieved errors are reported ("after"; "before"
  is None).
- **Held out**: poses the calibration was fitted on (its ``measurements.pose_ids``, when the
  file is the one it was fitted on: same sha256, or either sha256 unknown) are counted in
  ``poses_in_fit``, and refused with ``held_out_only`` (the CLI's default).
- **Statistics** over the points measured and predicted by every model evaluated (so before
  and after are compared on the same points): RMS = √(mean e²), mean e, max e; per target;
  per axis the RMS of each residual component r = y − ŷ in the tracker frame and in {A}
  (r_A = Rᵀ·r); improvement = 100·(1 − RMS_after / RMS_before) %.
- Poses whose FK (or IK) fails are listed in ``failures`` and left out of the statistics;
  poses whose solution exists but is flagged (actuator limit, near-singular, U-joint limit)
  are kept and listed in ``warnings``.
- **Predicted** (when the calibration has a covariance): the RMS error the covariance
  predicts for the same points, √(mean trace C) with C = model uncertainty of the predicted
  target + tracker noise of the measured point + the uncertainty of the file's base-reference
  fit, where the file's base references are measured apart from the calibration's; when they
  are the same ones (same fit residuals: one file for calibration and validation poses) the
  base-frame error cancels (:func:`prrucal.fit.uncertainty.held_out_covariance`);
  ``ratio`` = achieved RMS / predicted RMS (≈ 1 when the covariance is honest).
- **ISO 9283** where a setpoint d1..d3 repeats (within :data:`REPEAT_TOL`) under different
  pose ids: pose accuracy AP_p and repeatability RP_l per repeated pose and target, see
  :func:`pose_accuracy` and :func:`pose_repeatability`.

Lengths in mm throughout.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from ..errors import PrrucalError
from ..fit import uncertainty as unc
from ..fit.calibration import Calibration, prior_bias
from ..measurement.measurements import Measurements, from_table
from ..measurement.registration import Registration, off_fit_notes, register_base
from ..measurement.tables import Columns, measurement_columns, numeric_columns
from ..model import kinematics as kin
from ..model.error_model import target_positions
from ..model.robot import Robot
from .orientation import orientation_errors, orientation_lines

if TYPE_CHECKING:
    import pandas as pd

REPEAT_TOL = 1e-6
"""Two poses repeat when every |d_i − d_i'| ≤ REPEAT_TOL (mm)."""
BASE_RESIDUAL_NOTE = 0.5
"""A base reference further than this (mm) from the rigid fit gets a note."""
SETPOINT_NOTE = 1e-3
"""Commanded mode: a file setpoint further than this (mm) from the calibrated IK gets a note."""


@dataclass
class Prediction:
    """One model's predicted target positions for the file's poses."""

    label: str
    """``nominal``, ``calibrated`` or ``commanded``."""
    positions: np.ndarray
    """(N,K,3) tracker frame, mm; NaN where the kinematics failed."""
    status: np.ndarray
    """(N,) kinematics status per pose (see :class:`prrucal.model.kinematics.KinematicsResult`)."""


@dataclass
class ValidationReport:
    """Everything :func:`to_json` and :func:`summary_lines` need (arrays in file pose order)."""

    mode: str
    pose_ids: list[str]
    target_names: list[str]
    measured: np.ndarray
    """(N,K,3) measured target positions, tracker frame (NaN where not measured)."""
    d: np.ndarray
    """(N,3) the file's setpoints."""
    registration: Registration
    registration_source: str
    before: Prediction | None
    after: Prediction
    calibration: str = ""
    notes: list[str] = field(default_factory=list)
    setpoint_mismatch: float | None = None
    """Commanded mode: max |d_file − d_calibrated IK| over the poses (mm)."""
    poses_in_fit: int = 0
    """Poses of the file that the calibration was fitted on."""
    predicted: dict[str, np.ndarray] | None = None
    """Predicted error covariances by part (uncertainty.held_out_covariance), or None when
    the calibration has no covariance."""
    orientation: dict[str, Any] = field(default_factory=dict)
    """6-D probes' orientation errors (:func:`prrucal.deliver.orientation.orientation_errors`)."""

    @property
    def predictions(self) -> list[Prediction]:
        return [p for p in (self.before, self.after) if p is not None]

    @property
    def used(self) -> np.ndarray:
        """(N,K) points measured and predicted by every model evaluated."""
        ok = np.isfinite(self.measured).all(axis=2)
        for p in self.predictions:
            ok &= np.isfinite(p.positions).all(axis=2)
        return ok

    def residuals(self, prediction: Prediction) -> np.ndarray:
        """(N,K,3) measured − predicted, tracker frame."""
        return self.measured - prediction.positions

    def failures(self) -> list[dict[str, str]]:
        """Poses without a prediction: pose id, model, status."""
        return [{"pose_id": self.pose_ids[k], "model": p.label, "status": str(p.status[k])}
                for p in self.predictions
                for k in np.flatnonzero(~np.isfinite(p.positions).all(axis=(1, 2)))]

    def warnings(self) -> list[dict[str, str]]:
        """Poses predicted but flagged (status not ``ok``): pose id, model, status."""
        return [{"pose_id": self.pose_ids[k], "model": p.label, "status": str(p.status[k])}
                for p in self.predictions
                for k in np.flatnonzero(np.isfinite(p.positions).all(axis=(1, 2))
                                        & (p.status != "ok"))]


# ---------------------------------------------------------------- registration


def choose_registration(robot: Robot, meas: Measurements, calibration: Calibration,
                        ) -> tuple[Registration, str, list[str]]:
    """The file's base-reference fit, else the calibration's registration; plus notes."""
    reg = register_base(robot, meas.base)
    if reg is not None:
        notes = off_fit_notes(reg, BASE_RESIDUAL_NOTE)
        return reg, "base references", notes
    usable = len([n for n in robot.base_references if n in meas.base])
    why = (f"{usable} usable base reference(s), fewer than 3" if usable < 3
           else f"{usable} base references, but they are collinear")
    note = (f"the file has {why}: using the calibration's registration (valid only if the "
            f"tracker has not moved since)")
    notes = [note]
    if calibration.registration.identified:
        notes.append("the calibration's registration was itself identified with the "
                     "parameters (no base references at calibration time)")
    return calibration.registration, "calibration", notes


# ---------------------------------------------------------------- predictions


def _in_tracker(label: str, res: kin.KinematicsResult, targets: np.ndarray,
                reg: Registration) -> Prediction:
    """Target positions of poses ``res`` mapped to the tracker; NaN where the pose failed."""
    pos = target_positions(res.T, targets)
    bad = ~res.solved | ~np.isfinite(res.coords).all(axis=1)
    pos[bad] = np.nan
    return Prediction(label, reg.to_tracker(pos), res.status.copy())


def predict_setpoints(model: kin.Model, d: np.ndarray, reg: Registration,
                      label: str) -> Prediction:
    """Targets at setpoints d (N,3) by the numerical FK of ``model``, tracker frame."""
    res = kin.forward(model, d)
    res.status[:] = within_margin(model.robot, res.coords, res.status)
    return _in_tracker(label, res, model.robot.target_array, reg)


def within_margin(robot: Robot, coords: np.ndarray, status: np.ndarray) -> np.ndarray:
    """``status`` with ``workspace_limit`` cleared for poses within the workspace margin
    (uncertainty.workspace_margin) of the limits: a planned pose there is inside on the
    nominal model, and the calibrated model moves it by about that much."""
    dz, dt = unc.workspace_margin(robot)
    lo, hi = robot.z_limits
    tilt = np.abs(coords[:, 3:5]).max(axis=1)
    near = (coords[:, 2] >= lo - dz) & (coords[:, 2] <= hi + dz) & (tilt <= robot.tilt + dt)
    return np.where((status == "workspace_limit") & near, "ok", status)


def poses_in_fit(calibration: Calibration, meas: Measurements, sha256: str | None,
                 ) -> list[str]:
    """The file's pose ids the calibration was fitted on (see the module docstring)."""
    section = calibration.data.get("measurements")
    if not isinstance(section, dict):
        return []
    fitted = {str(p) for p in section.get("pose_ids") or []}
    known = section.get("sha256")
    if sha256 is not None and known is not None and sha256 != known:
        return []
    return [p for p in meas.pose_ids if p in fitted]


def _held_out(calibration: Calibration, meas: Measurements, sha256: str | None,
              held_out_only: bool) -> int:
    """Number of fitted poses in the file; with ``held_out_only`` refuses them."""
    seen = poses_in_fit(calibration, meas, sha256)
    if seen and held_out_only:
        raise PrrucalError(f"{len(seen)} of the {meas.n_poses} poses were used to fit this "
                           f"calibration (e.g. {seen[0]}): validation needs held-out poses "
                           "(e.g. --set validation); --in-sample scores them anyway")
    return len(seen)


def validate(robot: Robot, calibration: Calibration, meas: Measurements,
             sha256: str | None = None, held_out_only: bool = False) -> ValidationReport:
    """What ``prrucal validate`` computes: the errors of the nominal ("before") and calibrated
    ("after") models at the measured d1..d3 of ``meas`` (3-D distances, mm, in the tracker
    frame registered by the file's own base references), and the error the calibration's
    covariance predicts for those points.

    ``sha256`` of the measurement file identifies the calibration's own poses; with
    ``held_out_only`` (the CLI without ``--in-sample``) they are refused.
    :returns: a ``ValidationReport``; :func:`validation_figures` gives its plain figures.
    """
    in_fit = _held_out(calibration, meas, sha256, held_out_only)
    reg, source, notes = choose_registration(robot, meas, calibration)
    before = predict_setpoints(kin.Model.nominal(robot), meas.d, reg, "nominal")
    after = predict_setpoints(calibration.model, meas.d, reg, "calibrated")
    if source != "base references":
        notes.append("no base references: both models are placed by the calibration's "
                     "registration (targets never fit the frame); the nominal figure includes "
                     "what that registration absorbed of the calibrated parameters")
    return ValidationReport("setpoints", list(meas.pose_ids), robot.target_names,
                            _measured(meas), meas.d.copy(), reg, source, before, after,
                            calibration.source, notes, poses_in_fit=in_fit,
                            predicted=_predicted(calibration, meas, reg, source),
                            orientation=orientation_errors(robot, calibration, meas, reg))


def _predicted(calibration: Calibration, meas: Measurements, reg: Registration, source: str,
               ) -> dict[str, np.ndarray] | None:
    """What the calibration's covariance predicts for these errors (None without one):
    the file's base references are the calibration's own when their fit has the same
    residuals (to 1e-9 mm), as when calibration and validation poses share one file.
    """
    if calibration.covariance is None:
        return None
    base = "calibration"
    if source == "base references":
        mine, theirs = reg.residuals, calibration.registration.residuals
        same = mine.keys() == theirs.keys() and all(abs(mine[k] - theirs[k]) <= 1e-9
                                                    for k in mine)
        base = "shared" if same else "own"
    return unc.held_out_covariance(
        calibration.model, calibration.covariance, calibration.covariance_names, meas, reg,
        base, unc.calibration_noise(calibration.data), prior_bias(calibration.data),
        unc.calibration_base_noise(calibration.data))


def _measured(meas: Measurements) -> np.ndarray:
    return np.where(meas.mask[..., None], meas.points, np.nan)


def commanded_poses(meas: Measurements, poses: pd.DataFrame | Columns, path: str = "poses",
                    ) -> np.ndarray:
    """(N,3) (z mm, α rad, β rad) of the file's poses, looked up by pose_id in ``poses`` (deg)."""
    row = {str(p): k for k, p in enumerate(np.asarray(poses["pose_id"]).tolist())}
    index = np.array([row.get(p, -1) for p in meas.pose_ids], dtype=int)
    if (index < 0).any():
        missing = [meas.pose_ids[k] for k in np.flatnonzero(index < 0)]
        more = f" (and {len(missing) - 5} more)" if len(missing) > 5 else ""
        raise PrrucalError(f"{len(missing)} measured pose(s) are not in the poses table: "
                           f"{', '.join(missing[:5])}{more}", path)
    zab = numeric_columns(poses, ("z", "alpha", "beta"))[index]
    return np.column_stack([zab[:, 0], np.radians(zab[:, 1:])])


def validate_commanded(robot: Robot, calibration: Calibration, meas: Measurements,
                       poses: pd.DataFrame | Columns, path: str = "poses",
                       sha256: str | None = None,
                       held_out_only: bool = False) -> ValidationReport:
    """Achieved errors of measurements taken after compensation.

    The commanded pose of each pose_id is (z, α, β) from ``poses`` (pose_id,z,alpha,beta; mm,
    deg) with the calibrated model's parasitic (x, y, γ) from ``inverse(calibration.model, …)``;
    the error is the measured target position vs the targets at that pose. Only "after" is
    filled. ``setpoint_mismatch`` = max |d_file − d_IK| shows whether the corrected setpoints
    were the ones commanded.
    """
    in_fit = _held_out(calibration, meas, sha256, held_out_only)
    reg, source, notes = choose_registration(robot, meas, calibration)
    zab = commanded_poses(meas, poses, path)
    ik = kin.inverse(calibration.model, *zab.T)
    after = _in_tracker("commanded", ik, robot.target_array, reg)
    good = np.isfinite(after.positions).all(axis=(1, 2))
    gap = np.abs(meas.d - ik.d).max(axis=1)
    mismatch = float(gap[good].max()) if good.any() else None
    if mismatch is not None and mismatch > SETPOINT_NOTE:
        worst = meas.pose_ids[int(np.flatnonzero(good)[np.argmax(gap[good])])]
        notes.append(f"the file's d1..d3 differ from the calibrated setpoints by up to "
                     f"{mismatch:.4f} mm (pose {worst}): were the corrected setpoints "
                     f"commanded?")
    return ValidationReport("commanded", list(meas.pose_ids), robot.target_names,
                            _measured(meas), meas.d.copy(), reg, source, None, after,
                            calibration.source, notes, mismatch, in_fit,
                            predicted=_predicted(calibration, meas, reg, source))


def read_measurement_file(path: str, robot: Robot) -> Measurements:
    """A measurement CSV (README: File formats) as :class:`Measurements`."""
    return from_table(measurement_columns(path), robot, path)


# ---------------------------------------------------------------- statistics


def error_stats(e: np.ndarray) -> dict[str, Any]:
    """RMS = √(Σe²/n), mean and max of 3-D errors e (n,); None values when n = 0."""
    if e.size == 0:
        return {"points": 0, "rms": None, "mean": None, "max": None}
    return {"points": int(e.size), "rms": float(np.sqrt(np.mean(e**2))),
            "mean": float(e.mean()), "max": float(e.max())}


def _overall(report: ValidationReport, p: Prediction) -> dict[str, Any]:
    used = report.used
    e = np.linalg.norm(report.residuals(p), axis=2)
    out = error_stats(e[used])
    if e[used].size:
        k = np.flatnonzero(used.ravel())[np.argmax(e[used])]
        pose, target = divmod(int(k), len(report.target_names))
        out["max_at"] = {"pose_id": report.pose_ids[pose], "target": report.target_names[target]}
    return out


def _per_target(report: ValidationReport) -> dict[str, Any]:
    """Per target: points, and RMS/max of each model."""
    used = report.used
    out: dict[str, Any] = {}
    for k, name in enumerate(report.target_names):
        row: dict[str, Any] = {"points": int(used[:, k].sum())}
        for key in ("before", "after"):
            p = getattr(report, key)
            if p is None:
                row[key] = None
                continue
            s = error_stats(np.linalg.norm(report.residuals(p)[used[:, k], k], axis=1))
            row[key] = {"rms": s["rms"], "max": s["max"]}
        out[name] = row
    return out


def _axis_rms(r: np.ndarray) -> dict[str, float | None]:
    if r.shape[0] == 0:
        return dict.fromkeys("xyz")
    return dict(zip("xyz", map(float, np.sqrt(np.mean(r**2, axis=0))), strict=True))


def _per_axis(report: ValidationReport) -> dict[str, Any]:
    """RMS of the residual components, tracker frame and {A} (r_A = Rᵀ·r)."""
    used = report.used
    out: dict[str, Any] = {"tracker": {}, "base": {}}
    for key in ("before", "after"):
        p = getattr(report, key)
        r = None if p is None else report.residuals(p)[used]
        out["tracker"][key] = None if r is None else _axis_rms(r)
        out["base"][key] = None if r is None else _axis_rms(r @ report.registration.R)
    return out


# ---------------------------------------------------------------- ISO 9283


def _has_close_pair(d: np.ndarray, tol: float) -> bool:
    """Whether two rows of d (n,3) are within ``tol`` in max norm: a sweep over the rows
    sorted by d[:, 0], offset k = 1, 2, … until no pair at that offset is within tol in d₀."""
    s = d[np.argsort(d[:, 0], kind="stable")]
    for k in range(1, len(s)):
        near = s[k:, 0] - s[:-k, 0] <= tol
        if not near.any():
            return False
        if (np.abs(s[k:][near] - s[:-k][near]).max(axis=1) <= tol).any():
            return True
    return False


def repeat_groups(d: np.ndarray, tol: float = REPEAT_TOL) -> list[np.ndarray]:
    """Index arrays of poses with the same setpoints (chains of max |Δd_i| ≤ tol), size ≥ 2."""
    finite = np.flatnonzero(np.isfinite(d).all(axis=1))
    if finite.size < 2 or not _has_close_pair(d[finite], tol):
        return []
    from scipy.sparse import coo_matrix  # here: only repeated poses need scipy
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    pairs = cKDTree(d[finite]).query_pairs(tol, p=np.inf, output_type="ndarray")
    if pairs.size == 0:
        return []
    n = finite.size
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    _, labels = connected_components(graph, directed=False)
    sizes = np.bincount(labels)
    groups = [finite[labels == g] for g in np.flatnonzero(sizes >= 2)]
    return sorted(groups, key=lambda g: int(g[0]))


def pose_accuracy(points: np.ndarray, commanded: np.ndarray) -> tuple[float, np.ndarray]:
    """ISO 9283 §7.2.1 pose accuracy of one repeated pose (position part).

    AP_p = √((x̄ − x_c)² + (ȳ − y_c)² + (z̄ − z_c)²), with x̄ = (1/n)·Σ_j x_j the mean of the n
    attained (measured) positions ``points`` (n,3) and (x_c, y_c, z_c) the commanded position
    ``commanded`` (3,). Returns AP_p and its components (AP_x, AP_y, AP_z) = x̄ − x_c, ….
    """
    comp = points.mean(axis=0) - commanded
    return float(np.linalg.norm(comp)), comp


def pose_repeatability(points: np.ndarray) -> float:
    """ISO 9283 §7.2.2 positional repeatability RP_l = l̄ + 3·S_l of n ≥ 2 attained positions.

    l_j = |P_j − P̄| (distance of each attained position from their barycentre),
    l̄ = (1/n)·Σ l_j, S_l = √(Σ (l_j − l̄)² / (n − 1)).
    """
    lj = np.linalg.norm(points - points.mean(axis=0), axis=1)
    return float(lj.mean() + 3.0 * lj.std(ddof=1))


def iso9283(report: ValidationReport, tol: float = REPEAT_TOL) -> dict[str, Any] | None:
    """AP_p (before/after) and RP_l per repeated pose and target, or None without repeats.

    The commanded position is the model's prediction (tracker frame) for that setpoint (in
    commanded mode: the target at the commanded pose); a target enters a group where at least
    two of its poses were measured and predicted.
    """
    groups = repeat_groups(report.d, tol)
    if not groups:
        return None
    used, rows = report.used, []
    for g in groups:
        targets: dict[str, Any] = {}
        for k, name in enumerate(report.target_names):
            sel = g[used[g, k]]
            if sel.size < 2:
                continue
            pts = report.measured[sel, k]
            row: dict[str, Any] = {"n": int(sel.size)}
            for key in ("before", "after"):
                p = getattr(report, key)
                ap = None if p is None else pose_accuracy(pts, p.positions[sel, k].mean(axis=0))
                row[f"ap_{key}"] = None if ap is None else ap[0]
                row[f"ap_{key}_xyz"] = None if ap is None else ap[1].tolist()
            row["rp"] = pose_repeatability(pts)
            targets[name] = row
        if targets:
            rows.append({"pose_ids": [report.pose_ids[k] for k in g],
                         "d": report.d[g].mean(axis=0).tolist(), "targets": targets})
    if not rows:
        return None
    cells = [t for r in rows for t in r["targets"].values()]

    def worst(key: str) -> float | None:
        vals = [c[key] for c in cells if c[key] is not None]
        return max(vals) if vals else None

    return {"definition": "AP_p = |mean attained − commanded position|; RP_l = l̄ + 3·S_l, "
                          "l_j = |P_j − mean P| (ISO 9283 §7.2)",
            "commanded": ("target at the commanded pose (calibrated IK)"
                          if report.mode == "commanded"
                          else "model prediction at the setpoints, tracker frame"),
            "repeated_poses": len(rows), "groups": rows,
            "ap_max_before": worst("ap_before"), "ap_max_after": worst("ap_after"),
            "rp_max": worst("rp")}


# ---------------------------------------------------------------- output


def to_json(report: ValidationReport) -> dict[str, Any]:
    """The figures of ``validate --json`` (mm): counts, registration, ``before``, ``after`` and
    ``predicted`` statistics (``rms``, ``max``, …), per target and axis, ISO 9283.

    Example: ``prrucal.validation_figures(report)["after"]["rms"]``.

    :returns: plain data (dict).
    """
    used = report.used
    before = None if report.before is None else _overall(report, report.before)
    after = _overall(report, report.after)
    improvement = None
    if before is not None and before["rms"] and after["rms"] is not None:
        improvement = 100.0 * (1.0 - after["rms"] / before["rms"])
    predicted = (None if report.predicted is None
                 else unc.predicted_rms(report.predicted, used))
    ratio = None
    if predicted is not None and predicted["rms"] and after["rms"] is not None:
        ratio = after["rms"] / predicted["rms"]
    return {
        "mode": report.mode,
        "calibration": report.calibration,
        "units": "mm",
        "poses": int(used.any(axis=1).sum()),
        "points": int(used.sum()),
        "poses_in_file": len(report.pose_ids),
        "poses_in_fit": report.poses_in_fit,
        "registration": report.registration_source,
        "registration_residuals": {k: float(v) for k, v in
                                   report.registration.residuals.items()},
        "before": before,
        "after": after,
        "improvement_percent": improvement,
        "predicted": predicted,
        "ratio": ratio,
        "per_target": _per_target(report),
        "per_axis": _per_axis(report),
        "iso9283": iso9283(report),
        "failures": report.failures(),
        "warnings": report.warnings(),
        "setpoint_mismatch": report.setpoint_mismatch,
        "orientation": report.orientation,
        "notes": list(report.notes),
    }


PREDICTED_PARTS = (("noise", "tracker noise"), ("registration", "base registration"),
                   ("model", "model uncertainty"), ("prior_bias", "prior bias"))
"""The parts of the predicted held-out error (JSON ``predicted``), as named for people."""


def _f(value: float | None, width: int = 9, digits: int = 4) -> str:
    """A right-aligned number with at least one space before it ("—" for None)."""
    w = max(width - 1, 0)
    return " " + (f"{'—':>{w}}" if value is None else f"{value:{w}.{digits}f}")


def summary_lines(report: ValidationReport | dict[str, Any]) -> list[str]:
    """Plain-text summary for the CLI (no colours), from :func:`to_json` data."""
    j = report if isinstance(report, dict) else to_json(report)
    names = {"before": "nominal", "after": "calibrated" if j["mode"] == "setpoints"
             else "achieved"}
    lines = [f"{j['poses']} poses, {j['points']} points ({j['poses_in_file']} poses in the "
             f"file); registration: {j['registration']}"]
    if j["registration_residuals"]:
        res = np.array(list(j["registration_residuals"].values()))
        lines.append(f"base references: {res.size}, fit residual max {res.max():.4f} mm")
    if j.get("poses_in_fit"):
        lines.append(f"in-sample: {j['poses_in_fit']} of these poses were used in the fit "
                     "(not a held-out check)")
    lines += ["", f"{'3-D error (mm)':<16}{'RMS':>9}{'mean':>9}{'max':>9}"]
    for key in ("before", "after"):
        s = j[key]
        if s is not None:
            lines.append(f"{names[key]:<16}{_f(s['rms'])}{_f(s['mean'])}{_f(s['max'])}"
                         + (f"   worst {s['max_at']['pose_id']}/{s['max_at']['target']}"
                            if "max_at" in s else ""))
    if j["improvement_percent"] is not None:
        lines.append(f"{'improvement':<16}{j['improvement_percent']:8.1f} %")
    p = j.get("predicted")
    if p is not None and p["rms"] is not None:
        parts = [(name, p[key]) for key, name in PREDICTED_PARTS if p.get(key) is not None]
        lines.append(f"{'predicted':<16}{_f(p['rms'])}   = "
                     + " ⊕ ".join(f"{name} {v:.4f}" for name, v in parts)
                     + " (⊕: added in squares)")
        if p["rms"] and parts:
            name, top = max(parts, key=lambda t: t[1])
            lines.append(f"{'':<16}largest part: {name}, {100 * top ** 2 / p['rms'] ** 2:.0f} % "
                         "of the predicted variance")
        lines.append(f"{names['after'] + '/predicted':<16}{j['ratio']:9.2f}")
    keys = [k for k in ("before", "after") if j[k] is not None]
    lines += ["", f"{'per target':<16}" + "".join(f"{names[k] + ' RMS':>16}{'max':>9}"
                                                  for k in keys)]
    for name, row in j["per_target"].items():
        lines.append(f"{name + ' (' + str(row['points']) + ')':<16}" + "".join(
            f"{_f(row[k]['rms'], 16)}{_f(row[k]['max'])}" for k in keys))
    lines += ["", f"{'per axis RMS':<28}{'x':>9}{'y':>9}{'z':>9}"]
    for k in keys:
        for frame, label in (("tracker", "tracker frame"), ("base", "base {A}")):
            r = j["per_axis"][frame][k]
            lines.append(f"{names[k] + ', ' + label:<28}" + "".join(_f(r[a]) for a in "xyz"))
    iso = j["iso9283"]
    if iso is not None:
        lines += ["", f"ISO 9283 over {iso['repeated_poses']} repeated pose(s): "
                      + ", ".join(f"AP max {names[k]} {_f(iso['ap_max_' + k], 0).strip()} mm"
                                  for k in keys) + f", RP max {_f(iso['rp_max'], 0).strip()} mm"]
    for kind, item in [("failed", i) for i in j["failures"]] + [("warning", i)
                                                                 for i in j["warnings"]]:
        words = kin.STATUS_WORDS.get(item["status"], item["status"])
        lines.append(f"{kind}: pose {item['pose_id']}: {words} ({item['model']} model)"
                     + (", not in the statistics" if kind == "failed" else ""))
    lines += orientation_lines(j.get("orientation") or {})
    lines += [f"note: {n}" for n in j["notes"]]
    return lines
