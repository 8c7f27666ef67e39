"""The orientation rows of 6-D probes in the fit (:mod:`prrucal.model.orientation`).

Three rows per 6-D measurement, e = log(R_APᵀ·R_m), whitened by the orientation noise
(robot.yaml ``tracker.noise.orientation``; without it by σ̂, the residuals' own RMS per axis).
A probe whose mounting R_BP robot.yaml does not give has three nuisance unknowns
``PROBE.<name>.rx/ry/rz`` (R_BP ← R_BP·exp(ψ), rad), started at the chordal mean of the
measured R_ABᵀ·R_m and estimated with the registration.
"""

from __future__ import annotations

import numpy as np

from ..measurement.measurements import Measurements
from ..measurement.registration import Registration
from ..model import orientation as ori
from ..model.kinematics import euler_angles, euler_matrix, rotvec_matrix
from ..model.robot import Robot

AXES = ("rx", "ry", "rz")
SIGMA_FLOOR = 1e-9
"""Smallest σ̂ (rad) of an unweighted fit's orientation rows (noise-free data)."""


class ProbeRows:
    """The 6-D probes of robot.yaml and their measured orientations."""

    def __init__(self, robot: Robot, meas: Measurements, sigma: float | None) -> None:
        self.names = [n for n in robot.target_names if n in robot.probes]
        self.cols = np.array([robot.target_names.index(n) for n in self.names], int)
        self.measured = meas.orientation_mask[:, self.cols]
        self.active = bool(self.measured.any())
        self.R_T = meas.orientations[:, self.cols] if self.active else None
        self.sigma = sigma
        self.given = [robot.probes[n] for n in self.names]
        self.free = [j for j, R in enumerate(self.given)
                     if R is None and self.measured[:, j].any()]
        self.unknowns = [f"PROBE.{self.names[j]}.{a}" for j in self.free for a in AXES]

    def measured_in(self, mask: np.ndarray) -> np.ndarray:
        """(N,J) the orientations of the points in ``mask`` (N,K)."""
        return self.measured & mask[:, self.cols]

    def start(self, R_AB: np.ndarray, reg: Registration) -> np.ndarray:
        """(J,3,3) the first mountings: robot.yaml's, else the mean of R_ABᵀ·R_m."""
        out = np.broadcast_to(np.eye(3), (len(self.names), 3, 3)).copy()
        for j, R in enumerate(self.given):
            if R is not None:
                out[j] = R
            elif self.measured[:, j].any():
                seen = self.measured[:, j]
                R_m = reg.R.T @ self.R_T[seen, j]
                out[j] = ori.mean_rotation(np.swapaxes(R_AB[seen], -1, -2) @ R_m)
        return out

    def residuals(self, R_AB: np.ndarray, reg: Registration, mounts: np.ndarray,
                  ) -> tuple[np.ndarray, np.ndarray]:
        """R_AP (N,J,3,3) and e (N,J,3) (zero where no orientation was measured)."""
        R_AP = ori.probe_rotations(R_AB, mounts)
        if not self.active:
            return R_AP, np.zeros((*R_AP.shape[:2], 3))
        R_m = np.where(self.measured[..., None, None], reg.R.T @ np.nan_to_num(self.R_T),
                       R_AP)
        return R_AP, np.where(self.measured[..., None], ori.residuals(R_AP, R_m), 0.0)

    def noise(self, e: np.ndarray, sel: np.ndarray) -> float:
        """The rows' 1-sigma (rad): the given one, else the RMS of e over ``sel`` (N,J)."""
        if self.sigma is not None:
            return self.sigma
        return max(float(np.sqrt(np.mean(e[sel] ** 2))) if sel.any() else 1.0, SIGMA_FLOOR)

    def rows(self, R_AP: np.ndarray, e: np.ndarray, sel: np.ndarray, sigma: float,
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Whitened rows of the orientations in ``sel`` (N,J), zero elsewhere: the maps of
        the platform twist T (N,3J,6), the residuals b (N,3J) and the mounting unknowns'
        columns (N,3J,3F)."""
        N, J = sel.shape
        T = np.where(sel[..., None, None], ori.twist_map(R_AP, e), 0.0) / sigma
        b = np.where(sel[..., None], e, 0.0) / sigma
        cols = np.zeros((N, J, 3, 3 * len(self.free)))
        L = ori.mounting_map(e) / sigma
        for f, j in enumerate(self.free):
            cols[:, j, :, 3 * f:3 * f + 3] = np.where(sel[:, j, None, None], L[:, j], 0.0)
        return T.reshape(N, 3 * J, 6), b.reshape(N, 3 * J), cols.reshape(N, 3 * J, -1)

    def stepped(self, mounts: np.ndarray, step: np.ndarray) -> np.ndarray:
        """The mountings after a step ψ (3F,) of the free ones: R_BP ← R_BP·exp(ψ)."""
        out = mounts.copy()
        for f, j in enumerate(self.free):
            out[j] = mounts[j] @ rotvec_matrix(step[3 * f:3 * f + 3])
        return out


def probe_summary(probes: dict[str, dict], noise: float | None, given: bool) -> list[str]:
    """One line per 6-D probe of a result (``Result.probes``): orientations fitted, their
    residual RMS against the noise, and where the mounting comes from."""
    out = []
    for name, p in probes.items():
        rms = "—" if p["rms"] is None else f"{p['rms'] * 1e3:.3f} mrad"
        sigma = "" if noise is None else (f" (noise {noise * 1e3:.3f} mrad per axis, "
                                          f"{'given' if given else 'estimated'})")
        mount = ("mounting from robot.yaml" if p["given"] else "mounting estimated ± " + ", "
                 .join(f"{s * 1e3:.3f}" for s in p["sigma"]) + " mrad"
                 if p["sigma"] is not None else "mounting unknown (no orientation fitted)")
        out.append(f"{name}: {p['orientations']} orientations, residual RMS {rms}{sigma}; "
                   f"{mount}")
    return out


def mounting_angles(R: np.ndarray) -> list[float]:
    """[rx, ry, rz] (deg, XYZ as robot.yaml's ``orientation``) of a mounting R_BP."""
    return [float(v) for v in np.degrees(euler_angles(R[None])[0])]


def mounting_matrix(angles: list[float]) -> np.ndarray:
    """R_BP (3,3) of [rx, ry, rz] (deg, XYZ)."""
    return euler_matrix(np.radians(np.asarray(angles, float))[None])[0]
