"""Identification (prrucal.fit.identify, DESIGN §5–7, METHOD §5) on simulated measurements.

Data come from the independent POE virtual machine (prrucal.virtual.simulate), whose perturbed joint
lines know nothing of the D-H/Hayati parameters, except in the standard-error check, which
needs the truth in the estimator's own parameterisation. Thresholds come from DESIGN /
METHOD and the issue (1e-6 mm noise-free fit, 10 µm and 0.006° held-out accuracy, 3 standard
errors) or from plain physics (≤ 6 independent equations per pose), never from the
library's output. Held-out figures are always against the machine's true target positions.
"""

from __future__ import annotations

import dataclasses
import math
import re
from pathlib import Path

import numpy as np
import pytest
from helpers_sim import (
    held_out_errors,
    machine_measurements,
    model_measurements,
    setpoints,
    with_t4,
)

from prrucal.errors import PrrucalError
from prrucal.fit import calibration
from prrucal.fit.identifiability import (
    RANK_TOL,
    candidate_parameters,
    reference_poses,
    structural_identifiability,
)
from prrucal.fit.identify import identify
from prrucal.measurement.measurements import Measurements
from prrucal.measurement.registration import register_base
from prrucal.model import error_model as em
from prrucal.model import kinematics as kin
from prrucal.model.robot import Robot, load_robot
from prrucal.virtual.simulate import ErrorSizes, make_machine

NOISE = 0.01
"""Tracker noise σ per coordinate (mm)."""
FIT_TOL = 1e-6
"""METHOD §6: a complete model fits noise-free data of a perturbed machine to < 1e-6 mm."""
POSES_CAL, POSES_VAL = 60, 50
MACHINE_SEEDS = (0, 1, 2)


# ---------------------------------------------------------------- shared data


@pytest.fixture(scope="module")
def robot4(sample_robot: Robot) -> Robot:
    """The sample robot with a fourth target T4 = (0, 0, 60) in {B}."""
    return with_t4(sample_robot)


@pytest.fixture(scope="module")
def split(robot4):
    """Setpoints of 60 calibration and 50 held-out random poses."""
    d = setpoints(robot4, POSES_CAL + POSES_VAL, 2024)
    return d[:POSES_CAL], d[POSES_CAL:]


@pytest.fixture(scope="module")
def calibrated(robot4, split):
    """Per machine seed: machine, noisy measurements (exact base refs), complete and
    u-ignored TLS results."""
    out = []
    for seed in MACHINE_SEEDS:
        machine = make_machine(robot4, np.random.default_rng(seed))
        meas = machine_measurements(robot4, machine, split[0],
                                    np.random.default_rng(100 + seed), NOISE)
        out.append({
            "machine": machine, "meas": meas,
            "complete": identify(robot4, meas, "complete", "tls"),
            "u-ignored": identify(robot4, meas, "u-ignored", "tls"),
        })
    return out


def _inject(meas, rng: np.random.Generator, size: tuple[float, float], fraction: float = 0.05):
    """``fraction`` of the measured points moved by |e| uniform in ``size`` (mm), random
    direction. → (measurements, set of (pose_id, target) moved)."""
    pts = meas.points.copy()
    flat = np.flatnonzero(meas.mask.ravel())
    bad = rng.choice(flat, round(fraction * flat.size), replace=False)
    v = rng.normal(size=(bad.size, 3))
    v *= rng.uniform(*size, (bad.size, 1)) / np.linalg.norm(v, axis=1, keepdims=True)
    pts.reshape(-1, 3)[bad] += v
    k = meas.mask.shape[1]
    names = {(meas.pose_ids[j // k], j % k) for j in bad}
    return dataclasses.replace(meas, points=pts), names


# ---------------------------------------------------------------- 1. completeness


def _gauss_newton_all(robot: Robot, meas, steps: int = 8) -> float:
    """Independent of identify(): plain Gauss–Newton over every candidate parameter (no rank
    cut), registration from the exact base references; → residual RMS (mm)."""
    model = kin.Model.nominal(robot)
    idx = candidate_parameters(model, "complete")
    reg = register_base(robot, meas.base)
    y = reg.to_base(meas.points)
    for _ in range(steps):
        pred = em.predict(model, meas.d, robot.target_array)
        J = pred.jacobian[meas.mask][..., idx].reshape(-1, idx.size)
        step = np.linalg.lstsq(J, (y - pred.positions)[meas.mask].ravel(), rcond=1e-12)[0]
        dev = model.deviation.copy()
        dev[idx] += step
        model = model.with_deviation(dev)
    r = y - em.predict(model, meas.d, robot.target_array, jacobian=False).positions
    return float(np.sqrt(np.mean(np.sum(r[meas.mask] ** 2, axis=-1))))


def test_complete_model_fits_noise_free_machine(sample_robot):
    """METHOD §6: the complete model, all its candidate parameters free, fits the noise-free
    data of a machine with perturbed axis lines (and U defects) to < 1e-6 mm."""
    machine = make_machine(sample_robot, np.random.default_rng(11))
    meas = machine_measurements(sample_robot, machine, setpoints(sample_robot, 30, 5),
                                np.random.default_rng(0), 0.0)
    assert _gauss_newton_all(sample_robot, meas) < FIT_TOL


@pytest.mark.parametrize("solver", ["tls", "ls"])
def test_structural_set_on_noise_free_machine(sample_robot, solver):
    """identify() estimates the structural set only; the parameters it holds move the targets
    by < RANK_TOL = 3e-5 mm RMS per 1 mm / 1 mrad beyond what the others absorb, so on a
    machine with errors of a few mm / mrad its noise-free residual stays below 10·RANK_TOL.
    It converges, and the outlier test peels nothing off (no noise, only model misfit)."""
    machine = make_machine(sample_robot, np.random.default_rng(11))
    meas = machine_measurements(sample_robot, machine, setpoints(sample_robot, 30, 5),
                                np.random.default_rng(0), 0.0)
    result = identify(sample_robot, meas, "complete", solver)
    assert result.before.rms > 0.1  # the machine really is off nominal
    assert result.after.rms < 10 * RANK_TOL
    assert result.converged
    assert not result.registration.identified
    assert result.outliers == []


# ---------------------------------------------------------------- 2. standard errors


def test_standard_errors_cover_the_truth(sample_robot):
    """Checks the reported standard errors, NOT the completeness of the model (the
    noise-free POE fit and the held-out tests do that).

    For this statistical check the truth must be expressible in the estimator's own
    parameterisation: it is a Model with random deviations on the structurally identified
    parameters only (the others at nominal), observed through error_model.predict with
    Gaussian noise σ = 0.01 mm and exact base references. Over a few trials, ≥ 90 % of the
    (identified parameter, trial) pairs must lie within 3 SE (Gaussian: 99.7 %), and the
    share within 1 SE must look like 68 %, not like inflated errors (≤ 90 %).
    """
    robot = sample_robot
    nominal = kin.Model.nominal(robot)
    idx = candidate_parameters(nominal, "complete")
    truth_idx = idx[structural_identifiability(robot, "complete", False).identified]
    size = np.array([1e-3 if p.is_angle else 0.2 for p in nominal.catalogue])
    names = [p.name for p in nominal.catalogue]
    d = setpoints(robot, 60, 7)
    tracker = make_machine(robot, np.random.default_rng(3)).tracker
    z = []
    for trial in range(4):
        rng = np.random.default_rng(500 + trial)
        dev = np.zeros(len(names))
        dev[truth_idx] = rng.normal(size=truth_idx.size) * size[truth_idx]
        meas = model_measurements(robot, nominal.with_deviation(dev), d, rng, NOISE, tracker)
        result = identify(robot, meas, "complete", "tls")
        assert set(result.estimated) >= {names[k] for k in truth_idx}
        for name, se in result.std_errors.items():
            k = names.index(name)
            z.append((result.model.deviation[k] - dev[k]) / se)
        assert 0.8 * NOISE < result.sigma < 1.25 * NOISE
    z = np.abs(np.array(z))
    assert np.mean(z < 3) >= 0.9
    assert 0.45 <= np.mean(z < 1) <= 0.9


# ---------------------------------------------------------------- 3. held-out accuracy


def test_held_out_accuracy(calibrated, split):
    """The issue's must-show on the simulator: 60 calibration poses, σ = 0.01 mm, exact base
    references, 4 targets; on 50 held-out poses the complete model predicts the true target
    positions to ≤ 10 µm RMS and the orientation to ≤ 0.006° RMS. The u-ignored model is
    not worse than twice the complete one (default U defects are small)."""
    for case in calibrated:
        pos, ang = held_out_errors(case["complete"].model, case["machine"], split[1])
        assert pos <= 0.010
        assert ang <= 0.006
        pos_u, _ = held_out_errors(case["u-ignored"].model, case["machine"], split[1])
        assert pos_u <= 2 * pos
        # the fit itself is at the noise level (3-D residual ≈ √3·σ)
        assert case["complete"].sigma == pytest.approx(NOISE, rel=0.2)
        assert case["complete"].before.rms > 10 * case["complete"].after.rms


# ---------------------------------------------------------------- 4. U defects


def test_u_ignored_residual_grows_with_u_defects(sample_robot):
    """Noise-free data of one machine with its U defects scaled 0, 1, 3, 9 × (0.08 mm,
    1 mrad): the u-ignored model fits the defect-free machine as well as the structural set
    can (< 10·RANK_TOL) and leaves a residual that grows with the defects (at least in
    proportion, to first order); the complete model, all candidates free, fits the largest
    defects to < 1e-6 mm. The outlier test never removes the u-ignored model's own misfit."""
    d = setpoints(sample_robot, 30, 9)
    residual = {}
    for scale in (0.0, 1.0, 3.0, 9.0):
        sizes = ErrorSizes(u_distance=0.08 * scale, u_angle=1e-3 * scale)
        machine = make_machine(sample_robot, np.random.default_rng(21), sizes=sizes)
        meas = machine_measurements(sample_robot, machine, d, np.random.default_rng(0), 0.0)
        result = identify(sample_robot, meas, "u-ignored", "tls")
        assert result.outliers == [] and result.converged
        residual[scale] = result.after.rms
    assert _gauss_newton_all(sample_robot, meas) < FIT_TOL
    assert residual[0.0] < 10 * RANK_TOL
    r = [residual[s] for s in (1.0, 3.0, 9.0)]
    assert r[2] > 10 * residual[0.0]
    assert r[0] * 1.5 < r[1] and r[1] * 1.5 < r[2]


# ---------------------------------------------------------------- 5. refused pose sets


def _needed(message: str) -> int:
    m = re.search(r"add at least (\d+)", message)
    assert m, message
    return int(m.group(1))


@pytest.fixture(scope="module")
def machine3(sample_robot):
    return make_machine(sample_robot, np.random.default_rng(31))


def test_too_few_poses_refused_with_count(sample_robot, machine3):
    """Each pose gives at most 6 independent equations (the targets only see the platform's
    6-D pose), so 5 poses cannot determine the n structurally identifiable parameters: the
    message must ask for at least ⌈n/6⌉ − 5 more poses."""
    meas = machine_measurements(sample_robot, machine3, setpoints(sample_robot, 5, 1),
                                np.random.default_rng(0), NOISE)
    n = structural_identifiability(sample_robot, "complete", False).rank
    with pytest.raises(PrrucalError) as err:
        identify(sample_robot, meas)
    assert _needed(str(err.value)) >= math.ceil(n / 6) - 5


def test_too_few_poses_message_states_a_possible_rank(sample_robot, machine3):
    meas = machine_measurements(sample_robot, machine3, setpoints(sample_robot, 5, 1),
                                np.random.default_rng(0), NOISE)
    with pytest.raises(PrrucalError) as err:
        identify(sample_robot, meas)
    m = re.search(r"determine only (\d+) of", str(err.value))
    assert m and int(m.group(1)) <= 6 * meas.n_poses


@pytest.mark.parametrize("layout", ["one pose repeated", "level only"])
def test_poorly_spread_poses_refused(sample_robot, machine3, layout):
    """60 poses are plenty in number but not in spread: one (z, α, β) repeated, or the
    platform only raised and lowered level (α = β = 0)."""
    nominal = kin.Model.nominal(sample_robot)
    if layout == "one pose repeated":
        d = np.repeat(kin.inverse(nominal, [410.0], [0.1], [-0.05]).d, 60, axis=0)
    else:
        z = np.linspace(365.0, 435.0, 60)
        d = kin.inverse(nominal, z, 0 * z, 0 * z).d
    meas = machine_measurements(sample_robot, machine3, d, np.random.default_rng(0), NOISE)
    with pytest.raises(PrrucalError) as err:
        identify(sample_robot, meas)
    assert _needed(str(err.value)) >= 1
    assert "spread" in str(err.value)


# ---------------------------------------------------------------- 6. no base references

def test_without_base_references_noise_free(sample_robot):
    """No base references: the registration is identified with the parameters, the fit is
    as good on noise-free data as the structural set allows (< 10·RANK_TOL), and exactly
    6 more unknowns (the rigid motion of {A}, which nothing measured defines any more) are
    reported unidentifiable (DESIGN §6)."""
    machine = make_machine(sample_robot, np.random.default_rng(41))
    meas = machine_measurements(sample_robot, machine, setpoints(sample_robot, 40, 3),
                                np.random.default_rng(0), 0.0)
    with_refs = identify(sample_robot, meas)
    result = identify(sample_robot, dataclasses.replace(meas, base={}))
    assert result.registration.identified
    assert {"REG.rx", "REG.ry", "REG.rz", "REG.x", "REG.y", "REG.z"} <= set(result.unknowns)
    assert result.after.rms < 10 * RANK_TOL
    assert len(result.unidentifiable) == len(with_refs.unidentifiable) + 6
    assert len(result.unknowns) - result.rank == len(result.unidentifiable)


@pytest.mark.parametrize("base", ["with base references", "without"])
def test_sigma_counts_the_unknowns_the_targets_fit(sample_robot, base):
    """σ̂ = √(‖r‖² / (m − n)) recomputed from the returned model: n is every estimated
    unknown, REG.* included when nothing but the targets fit them (no base references)."""
    machine = make_machine(sample_robot, np.random.default_rng(41))
    meas = machine_measurements(sample_robot, machine, setpoints(sample_robot, 30, 3),
                                np.random.default_rng(4), NOISE)
    if base == "without":
        meas = dataclasses.replace(meas, base={})
    res = identify(sample_robot, meas, outliers=False)
    n = len(res.estimated)
    if base == "without":
        assert res.registration.identified and "REG.z" in res.estimated
    else:
        assert not any(name.startswith("REG.") for name in res.estimated)
    pos = em.target_positions(kin.forward(res.model, meas.d).T, sample_robot.target_array)
    r = (res.registration.to_base(meas.points) - pos)[meas.mask]
    assert res.sigma == pytest.approx(np.sqrt(np.sum(r**2) / (r.size - n)), rel=1e-9)


def test_without_base_references_names_combinations(sample_robot):
    """DESIGN §6 / METHOD §5: every unidentifiable unknown is reported with what it
    combines with, and without base references those combinations involve REG.*."""
    machine = make_machine(sample_robot, np.random.default_rng(41))
    meas = machine_measurements(sample_robot, machine, setpoints(sample_robot, 40, 3),
                                np.random.default_rng(0), 0.0)
    result = identify(sample_robot, dataclasses.replace(meas, base={}))
    assert result.unidentifiable
    for name, combination in result.unidentifiable.items():
        assert combination, name
    assert any(n.startswith("REG.") for c in result.unidentifiable.values() for n, _ in c)


def test_without_base_references_noisy(calibrated, robot4):
    """σ = 0.01 mm, no base references: registration identified, the fit converges to the
    noise level and is no worse than with the registration fixed by base references."""
    case = calibrated[0]
    result = identify(robot4, dataclasses.replace(case["meas"], base={}))
    assert result.registration.identified
    assert result.sigma == pytest.approx(NOISE, rel=0.2)
    assert result.after.rms <= 1.02 * case["complete"].after.rms


@pytest.mark.parametrize("kind", ["complete", "u-ignored"])
def test_registration_adds_exactly_six_unidentifiable(sample_robot, kind):
    with_refs = structural_identifiability(sample_robot, kind, False)
    without = structural_identifiability(sample_robot, kind, True)
    assert without.rank == with_refs.rank


# ---------------------------------------------------------------- 7. outliers


def _check_outliers(calibrated, robot4, split, size, seed):
    """Per machine: inject, identify, count detections; the held-out RMS pooled over the
    machines must stay within 20 % of the clean calibrations' (single trials scatter: even
    dropping exactly the injected 5 % of the points moves one held-out figure by ~±30 %)."""
    clean, dirty = [], []
    for k, case in enumerate(calibrated):
        meas, injected = _inject(case["meas"], np.random.default_rng(seed + k), size)
        result = identify(robot4, meas, "complete", "tls")
        found = {(p, robot4.target_names.index(t)) for p, t, _ in result.outliers}
        assert len(found & injected) >= 0.8 * len(injected)
        assert len(found - injected) <= 0.02 * meas.mask.sum()
        clean.append(held_out_errors(case["complete"].model, case["machine"], split[1])[0])
        dirty.append(held_out_errors(result.model, case["machine"], split[1])[0])
    assert np.sqrt(np.mean(np.square(dirty))) <= 1.2 * np.sqrt(np.mean(np.square(clean)))


def test_outliers_excluded(calibrated, robot4, split):
    """5 % of the target points moved by 0.2–0.5 mm (20–50 σ): identify lists most of them
    in result.outliers, few false ones, and the held-out accuracy stays within 20 % of the
    clean calibration."""
    _check_outliers(calibrated, robot4, split, (0.2, 0.5), 700)


def test_gross_outliers_excluded(calibrated, robot4, split):
    """As above with the issue's 1–3 mm gross errors."""
    _check_outliers(calibrated, robot4, split, (1.0, 3.0), 800)


def test_wrong_nest_outliers_excluded(calibrated, robot4, split):
    """Errors of 100–300 mm (a target measured in the wrong nest) are set aside before the
    first fit, so they cannot throw the iteration off."""
    _check_outliers(calibrated, robot4, split, (100.0, 300.0), 801)


# ---------------------------------------------------------------- 8. TLS vs LS


def test_tls_and_ls_agree(calibrated, robot4):
    """On the same data both solvers converge to the least-squares point (METHOD §5)."""
    tls = calibrated[0]["complete"]
    ls = identify(robot4, calibrated[0]["meas"], "complete", "ls")
    assert ls.identified == tls.identified
    names = [p.name for p in tls.model.catalogue]
    for name, se in tls.std_errors.items():
        k = names.index(name)
        assert abs(tls.model.deviation[k] - ls.model.deviation[k]) < 0.01 * se, name
        assert ls.std_errors[name] == pytest.approx(se, rel=0.01)
    assert ls.after.rms == pytest.approx(tls.after.rms, rel=1e-6)


# ---------------------------------------------------------------- 9. calibration YAML


def test_calibration_yaml_round_trip(sample_robot, tmp_path):
    machine = make_machine(sample_robot, np.random.default_rng(51))
    meas = machine_measurements(sample_robot, machine, setpoints(sample_robot, 30, 4),
                                np.random.default_rng(1), NOISE)
    result = identify(sample_robot, meas, "complete", "tls")
    path = tmp_path / "calibration.yaml"
    path.write_text(calibration.dumps(result, sample_robot))
    cal = calibration.load_calibration(path, sample_robot)
    assert cal.kind == "complete"
    np.testing.assert_allclose(cal.model.params, result.model.params, rtol=0, atol=1e-12)
    np.testing.assert_allclose(cal.registration.R, result.registration.R, rtol=0, atol=1e-12)
    np.testing.assert_allclose(cal.registration.t, result.registration.t, rtol=0, atol=1e-12)
    assert cal.registration.identified == result.registration.identified
    assert cal.covariance_names == tuple(result.estimated)
    np.testing.assert_allclose(cal.covariance, result.covariance, rtol=1e-11, atol=0)
    se = {n: math.sqrt(cal.covariance[k, k]) for k, n in enumerate(cal.covariance_names)}
    assert se == pytest.approx(result.std_errors, rel=1e-11)

    commented = tmp_path / "robot.yaml"
    commented.write_text(Path(sample_robot.source).read_text() + "\n# another comment\n")
    assert load_robot(commented).sha256 == sample_robot.sha256  # identity is the content
    other = tmp_path / "other.yaml"
    other.write_text(Path(sample_robot.source).read_text().replace("link1: 250.0",
                                                                    "link1: 250.001"))
    other_robot = load_robot(other)
    assert other_robot.sha256 != sample_robot.sha256
    with pytest.raises(PrrucalError, match=r"another robot\.yaml"):
        calibration.load_calibration(path, other_robot)


# ---------------------------------------------------------------- structural cache


def test_structural_cache_distinguishes_robots(sample_robot):
    """Robots built in code may share sha256/source (dataclasses.replace, or the default
    ''): the structural result must still follow their geometry and targets."""
    a = dataclasses.replace(sample_robot, sha256="cache-test", source="")
    b = dataclasses.replace(a, targets={"T1": sample_robot.targets["T1"]})
    rank_a = structural_identifiability(a, "complete", False).rank
    # one target sees only the position of one platform point: far fewer combinations
    assert structural_identifiability(b, "complete", False).rank < rank_a


@pytest.mark.parametrize("seed", [300, 305])
def test_outlier_test_keeps_the_model_misfit(sample_robot, seed):
    """Noise-free data, 60 poses over the whole workspace: the structural set's own misfit
    has a heavy tail (one point at ~15× the residual σ̂ on these machines), yet no point is
    an outlier (issue 14.2): residuals below 1 % of the nominal error never are."""
    machine = make_machine(sample_robot, np.random.default_rng(seed))
    d = kin.inverse(kin.Model.nominal(sample_robot),
                    *reference_poses(sample_robot, 60, 777).T).d
    T, ok = machine.forward(d)  # every target, seen or not: exact tracker points
    R, t = machine.tracker[:3, :3], machine.tracker[:3, 3]
    pts = em.target_positions(T, sample_robot.target_array) @ R.T + t
    base = dict(zip(sample_robot.base_references,
                    sample_robot.base_reference_array @ R.T + t))
    meas = Measurements([f"P{k:03d}" for k in range(60)], d, pts, np.ones(pts.shape[:2], bool),
                        base)
    assert ok.all()
    result = identify(sample_robot, meas)
    assert result.outliers == [] and result.converged
    assert result.after.max < 0.01 * result.before.rms


def test_stopping_below_a_thousandth_of_the_standard_error_costs_nothing(calibrated, robot4,
                                                                          monkeypatch):
    """The fit that stops once every step is below STEP_NEGLIGIBLE of its standard error
    against the same fit iterated on to 1 nm / 1 nrad (the rule before): every parameter the
    same to far less than a thousandth of its standard error, and no more steps."""
    import prrucal.fit.identify as ident

    saved = 0
    for case in calibrated[:2]:
        early = case["complete"]
        monkeypatch.setattr(ident, "STEP_NEGLIGIBLE", 0.0)
        full = identify(robot4, case["meas"], "complete", "tls")
        monkeypatch.undo()
        assert early.iterations <= full.iterations
        saved += full.iterations - early.iterations
        k = [p.name for p in early.model.catalogue].index
        moved = [abs(early.model.deviation[k(n)] - full.model.deviation[k(n)]) /
                 early.std_errors[n] for n in early.estimated if not n.startswith("REG.")]
        assert max(moved) < 1e-4
    assert saved > 0  # the rule did stop a fit earlier
