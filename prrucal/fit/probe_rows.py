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
from .result import Result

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
        noise = robot.tracker.noise if robot.tracker else None
        self.sigma = sigma if sigma is not None or noise is None else noise.orientation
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

    def stacked(self, T: np.ndarray, b: np.ndarray | None, keep: np.ndarray,
                R_AP: np.ndarray, e: np.ndarray, mask: np.ndarray, whitened: bool, n_reg: int,
                radius: float) -> tuple[np.ndarray, np.ndarray | None, np.ndarray, np.ndarray]:
        """A fit's point rows (maps T (N,R,6), residuals b, kept rows ``keep`` (N,R)) with
        the orientation rows of the points in ``mask`` after them, and the rows of the
        unknowns after the parameters (N,R+3J,E): the registration's (``n_reg`` 6: T's own),
        then the mountings'. Unwhitened (``b`` None) they are in mm as the points': times
        ``radius``, how far an SMR at the platform's rim would move."""
        sel = self.measured_in(mask)
        T_o, b_o, free = self.rows(R_AP, e, sel, self.noise(e, sel) if whitened else 1 / radius)
        reg = [T, T_o] if n_reg else [T[..., :0], T_o[..., :0]]
        extra = np.concatenate([np.concatenate([reg[0], np.zeros((*T.shape[:2], free.shape[-1]))],
                                               axis=-1),
                                np.concatenate([reg[1], free], axis=-1)], axis=1)
        return (np.concatenate([T, T_o], axis=1),
                None if b is None else np.concatenate([b, b_o], axis=1),
                np.concatenate([keep, np.repeat(sel, 3, axis=1)], axis=1), extra)

    def inliers(self, e: np.ndarray, first: np.ndarray, shape: tuple[int, int],
                limits: tuple[float, float, float]) -> np.ndarray:
        """(N,K) False at a 6-D point whose orientation residual ‖e‖ exceeds ``sigmas``
        robust noise σ (median/``chi3_median``, at least the given noise), unless below
        ``fraction`` of the first fit's RMS; ``limits`` = (sigmas, chi3_median, fraction)."""
        sigmas, chi3_median, fraction = limits
        out = np.ones(shape, bool)
        if not self.active:
            return out
        seen = self.measured
        norm = np.linalg.norm(e, axis=-1)
        a = norm / self.noise(e, seen)
        s = float(np.median(a[seen])) / chi3_median
        s = max(s, 1.0) if self.sigma is not None else s
        floor = fraction * float(np.sqrt(np.mean(np.sum(first[seen] ** 2, -1))))
        out[:, self.cols] = ~(seen & (a > sigmas * s) & (norm > floor))
        return out

    def unknown_mounting(self) -> str:
        """The refusal of probes whose mounting the data cannot tell from the platform's."""
        names = ", ".join(self.names[j] for j in self.free)
        return (f"the measurements cannot tell the mounting of 6-D probe {names} on the "
                "platform from the platform's own orientation: give the probe's orientation "
                "in robot.yaml (targets: NAME: {position: [...], six_dof: true, orientation: "
                "[rx, ry, rz]}), or measure SMR targets as well")

    def stepped(self, mounts: np.ndarray, step: np.ndarray) -> np.ndarray:
        """The mountings after a step ψ (3F,) of the free ones: R_BP ← R_BP·exp(ψ)."""
        out = mounts.copy()
        for f, j in enumerate(self.free):
            out[j] = mounts[j] @ rotvec_matrix(step[3 * f:3 * f + 3])
        return out


def with_probes(res: Result, probes: ProbeRows, e: np.ndarray, mounts: np.ndarray,
                mask: np.ndarray) -> Result:
    """The result with its 6-D probes in ``probes`` (e, mounts: the final state's) and their
    mounting unknowns (``PROBE.*``) taken out of the estimated set, covariance and
    combinations: the parameters' covariance is the marginal one, the mountings being
    nuisance unknowns."""
    if not probes.names:
        return res
    keep = [k for k, n in enumerate(res.estimated) if not n.startswith("PROBE.")]
    se = res.std_errors
    seen = probes.measured_in(mask)
    for j, name in enumerate(probes.names):
        ej = e[seen[:, j], j]
        res.probes[name] = {
            "R": mounts[j], "given": probes.given[j] is not None,
            "sigma": [se[f"PROBE.{name}.{a}"] for a in AXES] if j in probes.free else None,
            "orientations": int(seen[:, j].sum()),
            "rms": float(np.sqrt(np.mean(np.sum(ej**2, -1)))) if ej.size else None}
    res.probe_noise, res.probe_noise_given = probes.noise(e, seen), probes.sigma is not None
    res.covariance = res.covariance[np.ix_(keep, keep)]
    res.estimated = [res.estimated[k] for k in keep]
    res.unknowns = [n for n in res.unknowns if not n.startswith("PROBE.")]
    for d in (res.std_errors, res.data_std_errors):
        for n in [n for n in d if n.startswith("PROBE.")]:
            del d[n]
    res.combination = {n: [(m, c) for m, c in combo if not m.startswith("PROBE.")]
                       for n, combo in res.combination.items()}
    return res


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
