"""Parameters an engineer can act on (issue 21): tolerances as the prior, the prior check,
statuses that count what is held (bias bounds), convergence of few-pose fits, --fix,
correlations, and the workspace margin shared by plan and validate (issue 20 item 9).

Hidden machines are the independent simulator's (make_machine: joint axes moved
geometrically, not through the model's parameters); where a check needs the truth in the
estimator's own parameterisation (the bias bounds), the data come from a Model with known
deviations. Thresholds come from the issue (4 tolerances, 5 %, the tolerance itself), never
from the library's output.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import yaml
from helpers_cli import error_line, ok, run
from helpers_sim import held_out_errors, machine_measurements, model_measurements, setpoints

from prrucal.deliver.validate import to_json, validate
from prrucal.errors import PrrucalError
from prrucal.fit import calibration as cal
from prrucal.fit import limits as lim
from prrucal.fit.identifiability import Sizes, candidate_parameters
from prrucal.fit.identify import identify
from prrucal.measurement.measurements import Measurements
from prrucal.model import kinematics as kin
from prrucal.model.robot import Robot, load_robot, sample_robot_path
from prrucal.plan.plan import plan_poses
from prrucal.virtual import simulate as sim

NOISE = 0.01


@pytest.fixture(scope="module")
def robot() -> Robot:
    return load_robot(sample_robot_path())


@pytest.fixture(scope="module")
def tolerance(robot: Robot) -> Sizes:
    return Sizes(robot.tolerances.length, robot.tolerances.angle)


@pytest.fixture(scope="module")
def split(robot: Robot):
    d = setpoints(robot, 110, 2024)
    return d[:60], d[60:]


def _noisy_base(robot: Robot, machine: sim.VirtualMachine, d: np.ndarray, seed: int,
                ) -> Measurements:
    """The virtual tracker's measurement, base references with the same noise as targets."""
    return machine_measurements(robot, machine, d, np.random.default_rng(seed), NOISE,
                                exact_base=False)


def test_robot_yaml_tolerances_keep_every_deviation_plausible(robot, tolerance, split):
    """With robot.yaml tolerances as the prior: every deviation within 4 tolerances, and the
    held-out accuracy within 10 % of the unregularised fit's (or better), on hidden machines;
    the right prior draws no warning. Without it, the minimum-norm estimate of the weakly
    determined directions keeps every deviation within a few tolerances too (the
    unregularised least-squares values reached 80 tolerances here)."""
    sizes = np.array([tolerance.angle if p.is_angle else tolerance.length
                      for p in kin.Model.nominal(robot).catalogue])
    for seed in (0, 1, 2):
        machine = sim.make_machine(robot, np.random.default_rng(seed))
        meas = _noisy_base(robot, machine, split[0], 100 + seed)
        free = identify(robot, meas)
        map_ = identify(robot, meas, prior=tolerance)
        assert np.all(np.abs(map_.model.deviation) <= 4 * sizes)
        assert np.all(np.abs(free.model.deviation) <= 8 * sizes)
        e_free = held_out_errors(free.model, machine, split[1])[0]
        e_map = held_out_errors(map_.model, machine, split[1])[0]
        assert e_map <= 1.1 * e_free
        assert map_.prior_check.warning() is None


def test_too_tight_tolerance_is_warned_and_its_bias_predicted(robot, split, tmp_path):
    """A prior 25–40 times too tight: the check names the parameters the data pull beyond 3
    tolerances, and validate's predicted error includes the bias it leaves (achieved /
    predicted stays near 1, where without the bias part it would be about 2)."""
    machine = sim.make_machine(robot, np.random.default_rng(3))
    meas = _noisy_base(robot, machine, split[0], 7)
    tight = Sizes(0.02, 0.05e-3)
    res = identify(robot, meas, prior=tight)
    pc = res.prior_check
    assert pc.beyond_3 and pc.chi2 > 3 * pc.expected
    assert pc.beyond_3[0][0] in pc.warning() and "widen the tolerance" in pc.warning()
    path = tmp_path / "cal.yaml"
    path.write_text(cal.dumps(res, robot))
    data = yaml.safe_load(path.read_text())
    assert data["prior_check"]["beyond_3"] == [n for n, _ in pc.beyond_3]
    held = _noisy_base(robot, machine, split[1], 8)
    figures = to_json(validate(robot, cal.load_calibration(path, robot), held))
    p = figures["predicted"]
    without = math.sqrt(p["rms"] ** 2 - p["prior_bias"] ** 2)
    assert figures["after"]["rms"] / without > 1.4  # the bias is what the rest misses
    assert 0.7 <= figures["ratio"] <= 1.4


def test_identified_only_when_held_parameters_cannot_push_it_beyond_the_tolerance(robot):
    """Noise-free data of a Model whose every candidate parameter (held ones included)
    deviates by up to its tolerance (uniform, so the worst case is the bound): every
    estimate is within its bias bound of the truth, and no parameter labelled identified is
    further from the truth than the --tolerance."""
    nominal = kin.Model.nominal(robot)
    idx = candidate_parameters(nominal, "complete")
    held_tol = Sizes(0.2, 0.5e-3)
    sizes = np.array([held_tol.angle if p.is_angle else held_tol.length
                      for p in nominal.catalogue])
    names = [p.name for p in nominal.catalogue]
    d = setpoints(robot, 80, 5)
    tracker = sim.make_machine(robot, np.random.default_rng(3)).tracker
    for trial in range(2):
        rng = np.random.default_rng(40 + trial)
        dev = np.zeros(len(names))
        dev[idx] = rng.uniform(-1, 1, idx.size) * sizes[idx]
        meas = model_measurements(robot, nominal.with_deviation(dev), d, rng, 0.0, tracker)
        res = identify(robot, meas, held_tolerance=held_tol)
        assert res.identified  # some parameter is labelled so: the check is not empty
        for name, status in res.status.items():
            if status == "held":
                continue
            k = names.index(name)
            off = abs(res.model.deviation[k] - dev[k])
            assert off <= 1.05 * res.bias_bound[name] + 1e-6, name
            if status == "identified":
                tol = res.tolerance.angle if nominal.catalogue[k].is_angle \
                    else res.tolerance.length
                assert off <= tol, name


def test_few_pose_fits_converge_and_are_written(robot, tmp_path):
    """12–14 planned poses: the fit converges (steps small against their standard errors)
    and the CLI writes the calibration."""
    bare = dataclasses.replace(robot, tracker=None, target_normals={})  # every target seen
    machine = sim.make_machine(bare, np.random.default_rng(11))
    for n in (12, 13, 14):
        df, _ = plan_poses(bare, n, pool=400, seed=n)
        zab = np.column_stack([df.z, np.radians(df.alpha), np.radians(df.beta)])
        d = kin.inverse(kin.Model.nominal(robot), *zab.T).d
        for prior in (None, Sizes(robot.tolerances.length, robot.tolerances.angle)):
            res = identify(bare, _noisy_base(bare, machine, d, n), prior=prior)
            assert res.converged, (n, prior, res.stop_reason)
    rows = sim.simulate_tracker(bare, machine, d, [f"P{k:02d}" for k in range(len(d))],
                                np.random.default_rng(1), NOISE)
    sp = tmp_path / "setpoints.csv"
    sp.write_text("pose_id,d1,d2,d3\n" + "".join(f"P{k:02d},{a},{b},{c}\n"
                                                  for k, (a, b, c) in enumerate(d)))
    tr = tmp_path / "tracker.csv"
    rows.to_csv(tr, index=False)
    meas = tmp_path / "meas.csv"
    ok(run("import", tr, "--setpoints", sp, "--robot", sample_robot_path(), "-o", meas))
    out = tmp_path / "cal.yaml"
    ok(run("identify", meas, "--robot", sample_robot_path(), "-o", out))
    data = yaml.safe_load(out.read_text())
    assert data["fit"]["converged"] and data["fit"]["prior"]["length"] == robot.tolerances.length


def test_fix_holds_what_it_names(robot, split, tmp_path):
    machine = sim.make_machine(robot, np.random.default_rng(4))
    meas = _noisy_base(robot, machine, split[0], 9)
    res = identify(robot, meas, fix=["L*.U.*", "L2.P.offset"])
    names = [p.name for p in res.model.catalogue]
    fixed = [n for n in names if n.split(".")[1] == "U" or n == "L2.P.offset"]
    assert sorted(res.fixed) == sorted(fixed)
    for n in fixed:
        assert res.status[n] == "held" and res.model.deviation[names.index(n)] == 0.0
        assert n not in res.estimated
    rows = {r["name"]: r for r in cal.to_dict(res, robot)["parameters"]}
    assert all(rows[n]["held_because"] == "fixed" for n in fixed)
    with pytest.raises(PrrucalError, match=r"'L9\.\*' matches no parameter"):
        identify(robot, meas, fix=["L9.*"])


def test_correlations_are_those_of_the_covariance(robot, split):
    machine = sim.make_machine(robot, np.random.default_rng(5))
    res = identify(robot, _noisy_base(robot, machine, split[0], 10))
    data = cal.to_dict(res, robot)
    C = np.array(data["covariance"]["matrix"])
    names = data["covariance"]["names"]
    s = np.sqrt(np.diag(C))
    listed = {(c["a"], c["b"]): c["rho"] for c in data["correlations"]}
    assert listed
    for i, a in enumerate(names):
        for j in range(i + 1, len(names)):
            rho = C[i, j] / (s[i] * s[j])
            if a.startswith("REG.") or names[j].startswith("REG."):
                continue
            if abs(rho) > 0.9:
                assert listed[(a, names[j])] == pytest.approx(rho, abs=1e-5)
            else:
                assert (a, names[j]) not in listed


def test_planned_poses_are_never_flagged_outside_the_workspace(robot):
    """Issue 20 item 9: plan keeps its poses inside the limits by the margin validate uses,
    so validate flags none of the calibration or validation poses."""
    df, _ = plan_poses(robot, 40, validation=45, pool=600, seed=2)
    zab = np.column_stack([df.z, np.radians(df.alpha), np.radians(df.beta)])
    d = kin.inverse(kin.Model.nominal(robot), *zab.T).d
    cal_rows = (df["set"] == "calibration").to_numpy()
    for seed in (0, 1):
        machine = sim.make_machine(robot, np.random.default_rng(20 + seed))
        res = identify(robot, _noisy_base(robot, machine, d[cal_rows], 30 + seed),
                       prior=Sizes(robot.tolerances.length, robot.tolerances.angle))
        calib = cal.Calibration(res.model, res.registration, res.kind, "<memory>",
                                cal.to_dict(res, robot))
        for rows in (cal_rows, ~cal_rows):
            report = validate(robot, calib, _noisy_base(robot, machine, d[rows], 40 + seed))
            assert not [w for w in report.warnings() if w["status"] == "workspace_limit"]


def test_cli_prior_none_and_fix(tmp_path):
    """identify uses robot.yaml tolerances unless --prior none; --fix names are held."""
    robot = load_robot(sample_robot_path())
    machine = sim.make_machine(robot, np.random.default_rng(6))
    d = setpoints(robot, 40, 3)
    ids = [f"P{k:02d}" for k in range(len(d))]
    sim.simulate_tracker(robot, machine, d, ids, np.random.default_rng(2), NOISE).to_csv(
        tmp_path / "tracker.csv", index=False)
    (tmp_path / "sp.csv").write_text("pose_id,d1,d2,d3\n" + "".join(
        f"{i},{a},{b},{c}\n" for i, (a, b, c) in zip(ids, d)))
    meas = tmp_path / "meas.csv"
    r = ["--robot", sample_robot_path()]
    ok(run("import", tmp_path / "tracker.csv", "--setpoints", tmp_path / "sp.csv", *r,
           "-o", meas))
    out = tmp_path / "none.yaml"
    ok(run("identify", meas, *r, "--prior", "none", "--fix", "L1.U1.*", "-o", out))
    data = yaml.safe_load(out.read_text())
    assert data["fit"]["prior"] is None and data["prior_check"] is None
    rows = {p["name"]: p for p in data["parameters"]}
    assert rows["L1.U1.a"]["status"] == "held" and rows["L1.U1.a"]["held_because"] == "fixed"
    assert all("bias_bound" in p for p in data["parameters"] if p["status"] != "held")
    bad = run("identify", meas, *r, "--fix", "L7.*", "-o", tmp_path / "x.yaml")
    assert "matches no parameter" in error_line(bad, code=2)
    assert not (tmp_path / "x.yaml").exists()
    assert math.isfinite(data["fit"]["sigma"])


def test_diverging_fit_names_the_points(robot, split, monkeypatch):
    """Issue 20 item 10: half the points grossly wrong (1–50 mm) make the iteration leave the
    workspace; the refusal names the points with the largest residuals (the ones moved).
    The minimum-norm steps of a fit without a prior keep this one inside (it converges);
    plain least-squares steps (no direction weak) still leave it."""
    monkeypatch.setattr(lim, "WEAK_SE", np.inf)
    machine = sim.make_machine(robot, np.random.default_rng(0))
    meas = machine_measurements(robot, machine, split[0][:40], np.random.default_rng(1), NOISE)
    rng = np.random.default_rng(5)
    pts = meas.points.copy()
    flat = np.flatnonzero(meas.mask.ravel())
    bad = rng.choice(flat, flat.size // 2, replace=False)
    v = rng.normal(size=(bad.size, 3))
    v *= rng.uniform(1, 50, (bad.size, 1)) / np.linalg.norm(v, axis=1, keepdims=True)
    pts.reshape(-1, 3)[bad] += v
    worst = bad[np.argmax(np.linalg.norm(v, axis=1))]
    k = meas.mask.shape[1]
    label = f"{meas.pose_ids[worst // k]}/{robot.target_names[worst % k]}"
    with pytest.raises(PrrucalError, match="identification diverged") as exc:
        identify(robot, dataclasses.replace(meas, points=pts))
    assert "largest residuals" in str(exc.value) and label in str(exc.value)
