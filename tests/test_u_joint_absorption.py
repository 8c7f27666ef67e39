"""The U-joint explanation of docs/parameters.md, checked against the model: L1.U.a (U1–U2
distance) moves the targets almost exactly as the platform attachment L1.B.y does (a
first-order twin), and what the u-ignored model's parameters cannot absorb of it grows with
the cube of the tilt range."""

from __future__ import annotations

import numpy as np

from prrucal.fit import identifiability as idf
from prrucal.model import error_model as em
from prrucal.model import kinematics as kin


def _columns(robot, tilt: float) -> tuple[np.ndarray, list[str]]:
    """Scaled target rows (m, n) of every complete-model candidate over 300 poses, z 380–420
    mm, α and β uniform in ±``tilt`` (rad), every target seen; and the candidates' names."""
    model = kin.Model.nominal(robot)
    idx = idf.candidate_parameters(model, "complete")
    rng = np.random.default_rng(0)
    zab = np.column_stack([rng.uniform(380, 420, 300), rng.uniform(-tilt, tilt, (300, 2))])
    ik = kin.inverse(model, *zab.T)
    assert ik.ok.all()
    M = em.platform_error_matrix(model, ik.coords, ik.joints)
    pos = em.target_positions(kin.pose_matrix(ik.coords), robot.target_array)
    J = idf.scaled_columns(em.target_error_matrix(M, pos), pos, idx,
                           idf.column_scale(model, idx, False), False)
    return J.reshape(-1, idx.size), [model.catalogue[k].name for k in idx]


def _u_ignored_set(robot) -> list[str]:
    model = kin.Model.nominal(robot)
    idx = idf.candidate_parameters(model, "u-ignored")
    sel = idf.structural_identifiability(robot, "u-ignored", False).identified
    return [model.catalogue[idx[k]].name for k in sel if k < idx.size]


def test_u_offset_is_a_twin_of_the_platform_attachment(sample_robot):
    J, names = _columns(sample_robot, np.radians(10))
    a, b = J[:, names.index("L1.U.a")], J[:, names.index("L1.B.y")]
    assert abs(a @ b) / np.linalg.norm(a) / np.linalg.norm(b) > 0.998


def test_what_survives_absorption_grows_with_the_cube_of_the_tilt(sample_robot):
    """RMS of L1.U.a's column (per mm) left after least squares on the u-ignored model's
    estimated columns, at tilt ranges 10°, 5°, 2.5°: each halving divides it by 2³ (within
    2^2.6–2^3.4)."""
    keep = _u_ignored_set(sample_robot)
    left = []
    for deg in (10.0, 5.0, 2.5):
        J, names = _columns(sample_robot, np.radians(deg))
        a = J[:, names.index("L1.U.a")]
        A = J[:, [names.index(n) for n in keep]]
        left.append(np.sqrt(np.mean((a - A @ np.linalg.lstsq(A, a, rcond=None)[0]) ** 2)))
    slopes = np.log2(np.array(left[:-1]) / np.array(left[1:]))
    assert np.all((slopes > 2.6) & (slopes < 3.4)), (left, slopes)
