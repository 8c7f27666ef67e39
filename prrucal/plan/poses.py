"""Pose and setpoint tables (README: File formats): `ik` and `fk` results as rows, mm and degrees.

With a covariance of the calibration's unknowns (``covariance`` = (C, names), internal
units), ``ik`` adds the 1-sigma ``sd1,sd2,sd3`` of the corrected setpoints (mm) after d3, and
``fk`` the 1-sigma ``sx,sy,sz,salpha,sbeta,sgamma`` of the pose (mm, deg) after gamma
(:mod:`prrucal.fit.uncertainty`); empty where the pose has no solution.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from ..measurement.tables import Columns, numeric_columns
from ..model import kinematics as kin

POSE_SIGMAS = ("sx", "sy", "sz", "salpha", "sbeta", "sgamma")
SETPOINT_SIGMAS = ("sd1", "sd2", "sd3")
IK_COLUMNS = ("x", "y", "gamma", "reachable", "status", "condition", *SETPOINT_SIGMAS,
              *(f"L{i}.q{j}" for i in (1, 2, 3) for j in (1, 2, 3, 4)))
"""What ``ik`` computes besides d1..d3 (not carried into ``fk``'s output)."""
Covariance = tuple[np.ndarray, tuple[str, ...]]
CHUNK = 50_000
"""Poses solved at a time: the solver's temporaries stay small whatever the table's length
(10^6 rows of ik or fk in well under 1 GB, docs/performance.md)."""


Table = Mapping[str, Any] | Columns
"""A table of named columns: :class:`~prrucal.measurement.tables.Columns` or a DataFrame."""


def _names(table: Table) -> list[str]:
    return list(table.columns)


def _carry(source: Table, out: dict[str, np.ndarray], skip: set[str]) -> Columns:
    """``out`` with the input's extra columns (e.g. ``set``) appended, where not computed."""
    for c in _names(source):
        if c not in skip and c not in out:
            out[c] = np.asarray(source[c])
    return Columns(out)


def in_chunks(solve: Callable[[np.ndarray], kin.KinematicsResult], rows: np.ndarray
              ) -> kin.KinematicsResult:
    """``solve`` over blocks of :data:`CHUNK` rows of ``rows``, the results joined."""
    parts = [solve(c) for c in np.array_split(rows, max(1, math.ceil(len(rows) / CHUNK)))]
    return kin.KinematicsResult(*(np.concatenate([getattr(p, f.name) for p in parts])
                                  for f in dataclasses.fields(kin.KinematicsResult)))


def ik_table(model: kin.Model, poses: Table, covariance: Covariance | None = None) -> Columns:
    """The table ``prrucal ik`` writes for a poses table (``pose_id,z,alpha,beta``, mm and
    degrees, e.g. :func:`plan_poses`'s): ``pose_id,d1,d2,d3,[sd1,sd2,sd3,]x,y,gamma,
    reachable,status,condition`` + passive angles (mm, degrees), then the poses' extra columns.

    ``model``: ``Model.nominal(robot)`` for the nominal setpoints, ``calibration.model`` for the
    corrected ones; ``covariance`` = (C, names) adds the 1-sigma ``sd1,sd2,sd3``.

    Example: ``prrucal.write_setpoints(prrucal.ik_table(calibration.model, poses), "c.csv")``.

    :returns: a ``Columns`` table (name → array; ``.frame()`` is its DataFrame).
    """
    zab = numeric_columns(poses, ("z", "alpha", "beta"))
    zab[:, 1:] = np.radians(zab[:, 1:])
    res = in_chunks(lambda c: kin.inverse(model, *c.T), zab)
    solved = res.solved
    out: dict[str, np.ndarray] = {"pose_id": np.asarray(poses["pose_id"])}
    for i in range(3):
        out[f"d{i + 1}"] = np.where(solved, res.d[:, i], np.nan)
    if covariance is not None:
        from ..fit import uncertainty as unc  # here: it needs scipy, which plain ik does not

        s = unc.sigmas(unc.setpoint_covariance(model, *covariance, zab, res))
        for k, name in enumerate(SETPOINT_SIGMAS):
            out[name] = s[:, k]
    out["x"] = np.where(solved, res.coords[:, 0], np.nan)
    out["y"] = np.where(solved, res.coords[:, 1], np.nan)
    out["gamma"] = np.where(solved, np.degrees(res.coords[:, 5]), np.nan)
    out["reachable"] = np.where(res.ok, "true", "false")
    out["status"] = np.asarray(res.status)
    out["condition"] = np.asarray(res.condition)
    q = np.degrees(res.joints[:, :, 1:])
    for i in range(3):
        for j in range(4):
            out[f"L{i + 1}.q{j + 1}"] = np.where(solved, q[:, i, j], np.nan)
    return _carry(poses, out, {"pose_id", "z", "alpha", "beta"})


def fk_table(model: kin.Model, setpoints: Table, covariance: Covariance | None = None,
             ) -> Columns:
    """The table ``prrucal fk`` writes for a setpoints table (``pose_id,d1,d2,d3`` mm):
    ``pose_id,x,y,z,alpha,beta,gamma,[sx,sy,sz,salpha,sbeta,sgamma,]status,condition``
    (mm, degrees), then the setpoints' extra columns (except what ``ik`` computed).

    :returns: a ``Columns`` table (name → array; ``.frame()`` is its DataFrame).
    """
    d = numeric_columns(setpoints, ("d1", "d2", "d3"))
    res = in_chunks(lambda c: kin.forward(model, c), d)
    solved = res.solved
    out: dict[str, np.ndarray] = {"pose_id": np.asarray(setpoints["pose_id"])}
    for k, name in enumerate(["x", "y", "z", "alpha", "beta", "gamma"]):
        v = res.coords[:, k] if k < 3 else np.degrees(res.coords[:, k])
        out[name] = np.where(solved, v, np.nan)
    if covariance is not None:
        from ..fit import uncertainty as unc  # here: it needs scipy, which plain ik does not

        s = unc.sigmas(unc.pose_covariance(model, *covariance, d, res))
        for k, name in enumerate(POSE_SIGMAS):
            out[name] = s[:, k] if k < 3 else np.degrees(s[:, k])
    out["status"] = np.asarray(res.status)
    out["condition"] = np.asarray(res.condition)
    return _carry(setpoints, out, {"pose_id", "d1", "d2", "d3", *IK_COLUMNS})
