"""Pose and setpoint tables (DESIGN §8): `ik` and `fk` results as rows, mm and degrees."""

from __future__ import annotations

import numpy as np
import pandas as pd

from . import kinematics as kin

IK_COLUMNS = ("x", "y", "gamma", "reachable", "status", "condition",
              *(f"L{i}.q{j}" for i in (1, 2, 3) for j in (1, 2, 3, 4)))
"""What ``ik`` computes besides d1..d3 (not carried into ``fk``'s output)."""


def _carry(source: pd.DataFrame, out: pd.DataFrame, skip: set[str]) -> pd.DataFrame:
    """``out`` with the input's extra columns (e.g. ``set``) appended, where not computed."""
    for c in source.columns:
        if c not in skip and c not in out.columns:
            out[c] = source[c].to_numpy()
    return out


def ik_table(model: kin.Model, poses: pd.DataFrame) -> pd.DataFrame:
    """``pose_id,d1,d2,d3,x,y,gamma,reachable,status,condition`` + passive angles (deg),
    then the poses' extra columns."""
    zab = poses[["z", "alpha", "beta"]].to_numpy(float)
    res = kin.inverse(model, zab[:, 0], np.radians(zab[:, 1]), np.radians(zab[:, 2]))
    solved = res.solved
    out = pd.DataFrame({"pose_id": poses["pose_id"].to_numpy()})
    for i in range(3):
        out[f"d{i + 1}"] = np.where(solved, res.d[:, i], np.nan)
    out["x"] = np.where(solved, res.coords[:, 0], np.nan)
    out["y"] = np.where(solved, res.coords[:, 1], np.nan)
    out["gamma"] = np.where(solved, np.degrees(res.coords[:, 5]), np.nan)
    out["reachable"] = np.where(res.ok, "true", "false")
    out["status"] = res.status
    out["condition"] = res.condition
    q = np.degrees(res.joints[:, :, 1:])
    for i in range(3):
        for j in range(4):
            out[f"L{i + 1}.q{j + 1}"] = np.where(solved, q[:, i, j], np.nan)
    return _carry(poses, out, {"pose_id", "z", "alpha", "beta"})


def fk_table(model: kin.Model, setpoints: pd.DataFrame) -> pd.DataFrame:
    """``pose_id,x,y,z,alpha,beta,gamma,status,condition`` (mm, deg), then the setpoints'
    extra columns (except what ``ik`` computed)."""
    d = setpoints[["d1", "d2", "d3"]].to_numpy(float)
    res = kin.forward(model, d)
    solved = res.solved
    out = pd.DataFrame({"pose_id": setpoints["pose_id"].to_numpy()})
    for k, name in enumerate(["x", "y", "z", "alpha", "beta", "gamma"]):
        v = res.coords[:, k] if k < 3 else np.degrees(res.coords[:, k])
        out[name] = np.where(solved, v, np.nan)
    out["status"] = res.status
    out["condition"] = res.condition
    return _carry(setpoints, out, {"pose_id", "d1", "d2", "d3", *IK_COLUMNS})
