"""A 6-D probe's held-out orientation error (``validate``): the angle ‖log(R_APᵀ·R_m)‖
between the model's and the measured probe orientation (:mod:`prrucal.model.orientation`),
R_m brought into {A} by the validation's registration, for the nominal and the calibrated
model. The probe's mounting R_BP is the calibration's (robot.yaml's, or identified with the
fit) for both models."""

from __future__ import annotations

from typing import Any

import numpy as np

from ..fit.calibration import Calibration
from ..measurement.measurements import Measurements
from ..measurement.registration import Registration
from ..model import kinematics as kin
from ..model import orientation as ori
from ..model.robot import Robot


def _stats(angles: np.ndarray) -> dict[str, float | None]:
    """RMS, mean and max (mrad) of angles (rad); None for none."""
    if not angles.size:
        return {"rms": None, "mean": None, "max": None}
    a = angles * 1e3
    return {"rms": float(np.sqrt(np.mean(a**2))), "mean": float(a.mean()),
            "max": float(a.max())}


def orientation_errors(robot: Robot, calibration: Calibration, meas: Measurements,
                       reg: Registration) -> dict[str, Any]:
    """Per 6-D probe with measured orientations: ``points``, ``nominal`` and ``calibrated``
    error statistics (mrad), or ``note`` when its mounting is unknown; {} without any."""
    seen = meas.orientation_mask
    out: dict[str, Any] = {}
    names = robot.target_names
    probes = [n for n in names if n in robot.probes and seen[:, names.index(n)].any()]
    if not probes:
        return out
    models = {"nominal": kin.Model.nominal(robot), "calibrated": calibration.model}
    R_AB = {k: kin.forward(m, meas.d) for k, m in models.items()}
    for name in probes:
        k = names.index(name)
        R_BP = calibration.probe_mounts.get(name)
        if R_BP is None:
            out[name] = {"points": int(seen[:, k].sum()), "note": "mounting unknown: "
                         "neither robot.yaml nor the calibration gives it"}
            continue
        row: dict[str, Any] = {"points": 0}
        for label, fk in R_AB.items():
            ok = seen[:, k] & fk.solved
            R_AP = fk.T[ok, :3, :3] @ R_BP
            R_m = reg.R.T @ meas.orientations[ok, k]
            row[label] = _stats(np.linalg.norm(ori.residuals(R_AP, R_m), axis=-1))
            row["points"] = max(row["points"], int(ok.sum()))
        out[name] = row
    return out


def orientation_lines(data: dict[str, Any]) -> list[str]:
    """The validation summary's lines for :func:`orientation_errors`."""
    if not data:
        return []
    lines = ["", f"{'orientation (mrad)':<20}{'nominal RMS':>12}{'max':>9}"
                 f"{'calibrated RMS':>16}{'max':>9}"]
    for name, row in data.items():
        label = f"{name} ({row['points']})"
        if "note" in row:
            lines.append(f"{label:<20} {row['note']}")
            continue
        n, c = row["nominal"], row["calibrated"]
        lines.append(f"{label:<20}{n['rms']:12.4f}{n['max']:9.4f}{c['rms']:16.4f}"
                     f"{c['max']:9.4f}")
    return lines
