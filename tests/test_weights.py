"""Weighted identification (issue 10.1), parameter statuses, prior and convergence (issue 14).

Machines from the independent POE simulator; anisotropic noise is drawn here from the
spherical covariance written out by hand (not from the library's covariance function).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from helpers_sim import machine_measurements, setpoints

import prrucal.fit.identify as ident
import prrucal.fit.limits as lim
from prrucal.fit.identifiability import Sizes
from prrucal.measurement.measurements import Measurements, from_table
from prrucal.measurement.noise import TrackerNoise
from prrucal.measurement.tables import read_measurements
from prrucal.measurement.weights import measurement_weights
from prrucal.model import error_model as em
from prrucal.virtual.simulate import make_machine

NOISE = TrackerNoise(range=0.005, angle=6e-6)


def _hand_covariance(p: np.ndarray, noise: TrackerNoise) -> np.ndarray:
    """Spherical covariance of a point p seen from the origin, via the Jacobian of
    (ρ, azimuth, elevation) → xyz with σ = (range, azimuth, elevation) (DESIGN §11: the
    azimuth encoder moves the point by ρ·cos(el)·azimuth, the elevation one by ρ·elevation)."""
    x, y, z = p
    rho, az, el = np.linalg.norm(p), np.arctan2(y, x), np.arcsin(z / np.linalg.norm(p))
    J = np.array([[np.cos(el) * np.cos(az), -rho * np.cos(el) * np.sin(az),
                   -rho * np.sin(el) * np.cos(az)],
                  [np.cos(el) * np.sin(az), rho * np.cos(el) * np.cos(az),
                   -rho * np.sin(el) * np.sin(az)],
                  [np.sin(el), 0.0, rho * np.cos(el)]])
    S = np.diag([noise.range**2, noise.azimuth**2, noise.elevation**2])
    return J @ S @ J.T


def _spherical_measurements(robot, machine, d, rng) -> Measurements:
    """Exact tracker points plus noise of the hand-computed covariance (targets and base)."""
    meas = machine_measurements(robot, machine, d, rng, 0.0)
    pts = meas.points.copy()
    for idx in np.ndindex(pts.shape[:2]):
        pts[idx] += np.linalg.cholesky(_hand_covariance(pts[idx], NOISE)) @ rng.normal(size=3)
    base = {k: v + np.linalg.cholesky(_hand_covariance(v, NOISE)) @ rng.normal(size=3)
            for k, v in meas.base.items()}
    return dataclasses.replace(meas, points=pts, base=base)


def _held_out_in_tracker(robot, machine, res, d) -> float:
    """RMS (mm) of the calibrated prediction through its registration against the machine's
    true target positions in the tracker (what a held-out check in the same set-up sees)."""
    T, _ = machine.forward(d)
    tgt = robot.target_array
    true = em.target_positions(T, tgt) @ machine.tracker[:3, :3].T + machine.tracker[:3, 3]
    pred = res.registration.to_tracker(em.target_positions(
        ident.kin.forward(res.model, d).T, tgt))
    return float(np.sqrt(np.mean(np.sum((pred - true) ** 2, axis=-1))))


def test_whitening_matches_hand_covariance(sample_robot):
    """measurement_weights: WᵀW = C⁻¹ of the hand-computed spherical covariance, and per-point
    sx,sy,sz columns give W = diag(1/s)."""
    machine = make_machine(sample_robot, np.random.default_rng(5))
    meas = machine_measurements(sample_robot, machine, setpoints(sample_robot, 4, 1),
                                np.random.default_rng(0), 0.0)
    W = measurement_weights(meas, NOISE)
    for idx in [(0, 0), (3, 2)]:
        C = _hand_covariance(meas.points[idx], NOISE)
        np.testing.assert_allclose(W.targets[idx].T @ W.targets[idx], np.linalg.inv(C),
                                   rtol=1e-9)
    C = _hand_covariance(meas.base["BR1"], NOISE)
    np.testing.assert_allclose(W.base["BR1"].T @ W.base["BR1"], np.linalg.inv(C), rtol=1e-9)
    s = np.broadcast_to([0.01, 0.02, 0.04], meas.points.shape).copy()
    W = measurement_weights(dataclasses.replace(meas, sigmas=s), None)
    np.testing.assert_allclose(W.targets[1, 1], np.diag([100.0, 50.0, 25.0]), rtol=1e-12)


def test_sigma_columns_are_read(sample_robot, tmp_path):
    """sx,sy,sz in the measurement CSV: used per point; empty cells are NaN (NaN-safe), and
    those points take the tracker model."""
    path = tmp_path / "m.csv"
    path.write_text("pose_id,target,d1,d2,d3,x,y,z,sx,sy,sz\n"
                    "base,BR1,,,,1000,0,0,0.01,0.01,0.01\n"
                    "P1,T1,100,110,120,2000,0,0,0.02,0.03,0.04\n"
                    "P1,T2,100,110,120,0,3000,0,,,\n")
    meas = from_table(read_measurements(path), sample_robot, str(path))
    np.testing.assert_allclose(meas.sigmas[0, 0], [0.02, 0.03, 0.04])
    assert np.isnan(meas.sigmas[0, 1]).all()
    W = measurement_weights(meas, NOISE)
    np.testing.assert_allclose(W.targets[0, 0], np.diag([50.0, 1 / 0.03, 25.0]), rtol=1e-12)
    C = _hand_covariance(meas.points[0, 1], NOISE)
    np.testing.assert_allclose(W.targets[0, 1].T @ W.targets[0, 1], np.linalg.inv(C),
                               rtol=1e-9, atol=1e-6)
    np.testing.assert_allclose(W.base["BR1"], np.eye(3) * 100.0, rtol=1e-12)


def test_zero_sigma_refused_at_its_line(sample_robot, tmp_path):
    """A given 1-sigma of 0 cannot weight a point: refused where it stands (line 3, sy)."""
    path = tmp_path / "m.csv"
    path.write_text("pose_id,target,d1,d2,d3,x,y,z,sx,sy,sz\n"
                    "P1,T1,100,110,120,2000,0,0,0.02,0.03,0.04\n"
                    "P1,T2,100,110,120,0,3000,0,0.02,0,0.04\n")
    with pytest.raises(ident.PrrucalError, match=r"m\.csv:3:10: 'sy': 0 is not a positive number"):
        from_table(read_measurements(path), sample_robot, str(path))


@pytest.fixture(scope="module")
def machine(sample_robot):
    return make_machine(sample_robot, np.random.default_rng(61))


def test_isotropic_weights_agree_with_unweighted(sample_robot, machine, monkeypatch):
    """σ = 0.01 mm isotropic noise, weighted by sx=sy=sz=0.01: the same estimate as the
    unweighted fit (to 1 % of a standard error); standard errors those of the unweighted
    fit with its σ̂ replaced by the stated 0.01 (to 1 %); χ²/dof = (σ̂/0.01)². Least squares
    in every direction (no direction held at minimum norm: which are weak depends on the σ
    that whitens the rows, σ̂ or the stated one), and no variance capped."""
    monkeypatch.setattr(lim, "WEAK_SE", np.inf)
    monkeypatch.setattr(lim, "WEAK_SIGMA", np.inf)
    d = setpoints(sample_robot, 60, 3)
    meas = machine_measurements(sample_robot, machine, d, np.random.default_rng(1), 0.01)
    plain = ident.identify(sample_robot, meas, solver="ls")
    s = np.full(meas.points.shape, 0.01)
    weighted = ident.identify(sample_robot, meas, solver="ls",
                              weights=measurement_weights(
                                  dataclasses.replace(meas, sigmas=s), None))
    names = [p.name for p in plain.model.catalogue]
    for name, se in plain.std_errors.items():
        k = names.index(name)
        assert abs(plain.model.deviation[k] - weighted.model.deviation[k]) < 0.01 * se
        assert weighted.std_errors[name] == pytest.approx(
            se * 0.01 / plain.sigma * max(1.0, weighted.chi2_dof) ** 0.5, rel=0.01)
    assert weighted.chi2_dof == pytest.approx((plain.sigma / 0.01) ** 2, rel=0.01)
    assert 0.7 < weighted.chi2_dof < 1.3
    assert plain.chi2_dof is None and weighted.noise.startswith("per-point")


def test_weighting_helps_with_spherical_noise(sample_robot):
    """Range 5 µm / angle 6 µrad on targets and base references: over three machines the
    weighted fit predicts held-out targets (in the tracker, through its registration) better
    than the unweighted one; χ²/dof ≈ 1; the covariance includes the base-frame terms."""
    d = setpoints(sample_robot, 110, 17)
    unweighted, weighted = [], []
    for seed in (71, 72, 73):
        m = make_machine(sample_robot, np.random.default_rng(seed))
        meas = _spherical_measurements(sample_robot, m, d[:60], np.random.default_rng(seed))
        for out, w in ((unweighted, None), (weighted, measurement_weights(meas, NOISE))):
            res = ident.identify(sample_robot, meas, weights=w)
            out.append(_held_out_in_tracker(sample_robot, m, res, d[60:]))
            if w is not None:
                assert res.chi2_dof == pytest.approx(1.0, abs=0.2)
                assert res.registration_nuisance and res.estimated[-6:] == em.REGISTRATION_NAMES
    assert np.mean(weighted) < np.mean(unweighted)


def test_statuses_and_combinations(sample_robot, machine):
    """identified ⇔ own standard error within the tolerance; held parameters stay at nominal.
    For a combination parameter j, moving it by one unit together with its listed partners
    (−c each) changes the predictions by only σ̂·unit/SE_j (what the data can see of it,
    least-squares identity), and for the actuator offset far less than moving it alone."""
    d = setpoints(sample_robot, 60, 3)
    meas = machine_measurements(sample_robot, machine, d, np.random.default_rng(2), 0.01)
    tol = Sizes(0.05, 0.05e-3)
    res = ident.identify(sample_robot, meas, tolerance=tol)
    cat = {p.name: (k, p) for k, p in enumerate(res.model.catalogue)}
    assert res.converged
    for name, status in res.status.items():
        k, p = cat[name]
        if status == "held":
            assert res.model.deviation[k] == 0.0
            continue
        limit = tol.angle if p.is_angle else tol.length
        assert (res.std_errors[name] <= limit) == (status == "identified"), name
    combos = [n for n, s in res.status.items() if s == "combination"]
    assert combos and "L1.P.offset" in combos
    assert res.outliers == []
    pred0 = em.predict(res.model, d, sample_robot.target_array)
    J = pred0.jacobian[meas.mask].reshape(-1, pred0.jacobian.shape[-1])  # the measured points

    def unit(k: int) -> float:
        return 1e-3 if res.model.catalogue[k].is_angle else 1.0

    for name in combos:
        k = cat[name][0]
        alone = np.zeros(J.shape[1])
        alone[k] = unit(k)
        together = alone.copy()
        for other, c in res.combination[name]:
            if other in cat:
                together[cat[other][0]] -= c * unit(cat[other][0])
        seen = np.linalg.norm(J @ together)
        assert seen == pytest.approx(res.sigma * unit(k) / res.data_std_errors[name],
                                     rel=1e-3), name
        if name.endswith("P.offset"):
            assert seen < 0.1 * np.linalg.norm(J @ alone)


def test_prior_shrinks_towards_nominal(sample_robot, machine, monkeypatch):
    """--prior: a tight prior keeps the estimate near nominal with posterior standard errors
    ≤ the prior σ; a very wide one changes nothing (values, statuses) against the plain
    least-squares fit (no direction held at minimum norm, as a fit without prior does)."""
    monkeypatch.setattr(lim, "WEAK_SE", np.inf)
    d = setpoints(sample_robot, 60, 3)
    meas = machine_measurements(sample_robot, machine, d, np.random.default_rng(2), 0.01)
    free = ident.identify(sample_robot, meas, solver="ls")
    wide = ident.identify(sample_robot, meas, solver="ls", prior=Sizes(1e4, 10.0))
    tight = ident.identify(sample_robot, meas, solver="ls", prior=Sizes(1e-3, 1e-6))
    names = [p.name for p in free.model.catalogue]
    for name, se in free.std_errors.items():
        k = names.index(name)
        assert abs(wide.model.deviation[k] - free.model.deviation[k]) < 0.05 * se
        limit = 1e-6 if free.model.catalogue[k].is_angle else 1e-3
        assert tight.std_errors[name] <= limit * 1.0001
        assert abs(tight.model.deviation[k]) < abs(free.model.deviation[k]) + 3 * limit
    assert wide.status == free.status
    assert free.after.rms < tight.after.rms


def test_unconverged_fit_is_reported(sample_robot, machine, monkeypatch):
    """One step allowed: converged is False with the reason, and the statistics are those
    of the returned model (recomputed here with the model's own FK and registration)."""
    d = setpoints(sample_robot, 40, 3)
    meas = machine_measurements(sample_robot, machine, d, np.random.default_rng(2), 0.01)
    monkeypatch.setattr(ident, "MAX_ITER", 1)
    res = ident.identify(sample_robot, meas, outliers=False)
    assert not res.converged and "iteration limit" in res.stop_reason
    pos = em.target_positions(ident.kin.forward(res.model, d).T, sample_robot.target_array)
    r = (res.registration.to_base(meas.points) - pos)[meas.mask]
    assert res.after.rms == pytest.approx(np.sqrt(np.mean(np.sum(r**2, axis=-1))), rel=1e-9)


def test_actuator_noise_errors_in_variables(sample_robot):
    """Setpoints read with 0.02 mm noise per actuator (the machine went to d + δd, the file
    says d), tracker noise as above. Least squares with only the tracker's noise finds
    χ²/dof well above 1 (the setpoint noise is not in its model); the errors-in-variables fit
    (--actuator-noise 0.02: each pose's points whitened jointly, covariance + σ²·A·Aᵀ) finds
    χ²/dof ≈ 1, and a different estimate (not the least-squares one in disguise); pooled over
    the two machines its held-out error is within 10 % of least squares' (single
    realisations scatter by ±30 % either way; bench/accuracy.py measures more machines)."""
    d = setpoints(sample_robot, 90, 17)
    err = []
    for seed in (72, 73):
        m = make_machine(sample_robot, np.random.default_rng(seed))
        rng = np.random.default_rng(seed + 9)
        meas = _spherical_measurements(sample_robot, m, d[:60] + rng.normal(0, 0.02, (60, 3)),
                                       rng)
        meas = dataclasses.replace(meas, d=d[:60])
        w = measurement_weights(meas, NOISE)
        ls = ident.identify(sample_robot, meas, weights=w)
        eiv = ident.identify(sample_robot, meas, weights=w, actuator_noise=0.02)
        assert ls.chi2_dof > 1.3 and 0.8 < eiv.chi2_dof < 1.25
        assert "errors in variables" in eiv.noise
        names = [p.name for p in ls.model.catalogue]
        shift = [abs(eiv.model.deviation[names.index(n)] - ls.model.deviation[names.index(n)])
                 / se for n, se in ls.std_errors.items() if not n.startswith("REG.")]
        assert max(shift) > 0.3
        err.append([_held_out_in_tracker(sample_robot, m, r, d[60:]) for r in (ls, eiv)])
    ls_rms, eiv_rms = np.sqrt(np.mean(np.square(err), axis=0))
    assert eiv_rms <= 1.1 * ls_rms


def test_actuator_noise_needs_a_noise_model(sample_robot, machine):
    meas = machine_measurements(sample_robot, machine, setpoints(sample_robot, 30, 3),
                                np.random.default_rng(2), 0.01)
    with pytest.raises(ident.PrrucalError, match="tracker noise model"):
        ident.identify(sample_robot, meas, actuator_noise=0.01)


def test_azimuth_and_elevation_terms_match_the_encoder_jacobian():
    """Distinct azimuth and elevation σ: the covariance is the (ρ, az, el) Jacobian's."""
    from prrucal.measurement.noise import point_covariance

    noise = TrackerNoise(range=0.004, azimuth=9e-6, elevation=3e-6)
    pts = np.array([[2500.0, 300.0, 200.0], [-800.0, 1900.0, -1200.0], [10.0, 20.0, 3000.0]])
    C = point_covariance(pts, np.zeros(3), noise)
    for p, c in zip(pts, C, strict=True):
        np.testing.assert_allclose(c, _hand_covariance(p, noise), rtol=1e-9, atol=1e-15)
    assert noise.spec() == "range=0.004,azimuth=9,elevation=3"
    assert TrackerNoise(range=0.004, angle=5e-6).azimuth == 5e-6
