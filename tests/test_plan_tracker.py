"""Planning for a real measurement: tracker visibility, --accuracy, criteria, --repeat.

Visibility is checked against the independent simulator (POE inverse kinematics, scipy
rotations); accuracy against machines of the simulator measured with only what its virtual
tracker sees.
"""

from __future__ import annotations

import dataclasses
import math
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest
from helpers_cli import error_line, ok, run, run_main
from helpers_sim import held_out_errors
from scipy.spatial.transform import Rotation

from prrucal.deliver.validate import repeat_groups
from prrucal.errors import PrrucalError
from prrucal.fit import identify as ident
from prrucal.fit import uncertainty as unc
from prrucal.fit.identifiability import Sizes, reference_poses
from prrucal.measurement.measurements import Measurements
from prrucal.measurement.noise import TrackerNoise
from prrucal.model import kinematics as kin
from prrucal.model.robot import Robot, Tracker, load_robot, sample_robot_path
from prrucal.plan.plan import _repeated, plan_poses
from prrucal.virtual import simulate as sim

NOISE = 0.01


@pytest.fixture(scope="module")
def tracked(other_robot: Robot) -> Robot:
    """The second geometry with nest normals and a tracker 2.6 m away (30° acceptance)."""
    normals = {"T1": [0.8, -0.25, 0.55], "T2": [0.85, -0.35, -0.25], "T3": [0.82, -0.55, 0.1]}
    return dataclasses.replace(
        other_robot, target_normals={k: np.array(v) / np.linalg.norm(v)
                                     for k, v in normals.items()},
        tracker=Tracker(position=np.array([2400.0, -1000.0, 800.0]),
                        acceptance_angle=math.radians(30.0)), sha256="test-plan-tracked")


@pytest.fixture(scope="module")
def sample() -> Robot:
    return load_robot(sample_robot_path())


def _prior(robot: Robot) -> Sizes:
    """robot.yaml tolerances as identify's prior (what plan assumes by default)."""
    return Sizes(robot.tolerances.length, robot.tolerances.angle)


def _zab(df: pd.DataFrame) -> np.ndarray:
    return np.column_stack([df["z"], np.radians(df["alpha"]), np.radians(df["beta"])])


def _seen_independently(robot: Robot, zab: np.ndarray) -> list[set[str]]:
    """Targets within the acceptance angle at the simulator's nominal pose (parasitic motion
    from its own IK), angle by scipy rotations, per pose."""
    _, T, good = sim.nominal_machine(robot).inverse(*zab.T)
    assert good.all()
    out = []
    for pose in T:
        rot, seen = Rotation.from_matrix(pose[:3, :3]), set()
        for name, t in robot.targets.items():
            n = robot.target_normals.get(name)
            if n is None:
                seen.add(name)
                continue
            beam = robot.tracker.position - (rot.apply(t) + pose[:3, 3])
            cos = rot.apply(n) @ beam / np.linalg.norm(beam)
            if math.acos(min(1.0, cos)) <= robot.tracker.acceptance_angle:
                seen.add(name)
        out.append(seen)
    return out


def _measure(robot: Robot, machine: sim.VirtualMachine, zab: np.ndarray, seed: int,
             noise: float = NOISE, exact_base: bool = True) -> tuple[Measurements, np.ndarray]:
    """What the machine's virtual tracker sees at poses zab (exact base references unless
    ``exact_base`` is False); poses where it sees nothing are left out. Also returns the
    seen mask (N, K)."""
    d = kin.inverse(kin.Model.nominal(robot), *zab.T).d
    m = sim.measure(robot, machine, d, [f"P{k:03d}" for k in range(len(d))],
                    np.random.default_rng(seed), noise)
    R, t = machine.tracker[:3, :3], machine.tracker[:3, 3]
    base = (dict(zip(robot.base_references, robot.base_reference_array @ R.T + t))
            if exact_base else m.base)
    keep = m.seen.any(axis=1)
    return Measurements([p for p, k in zip(m.pose_ids, keep) if k], d[keep], m.points[keep],
                        m.seen[keep], base), m.seen


@pytest.fixture(scope="module")
def planned(tracked: Robot) -> tuple[pd.DataFrame, object]:
    return plan_poses(tracked, 30, validation=10, noise=NOISE, seed=4)


def test_targets_column_is_what_the_tracker_sees(tracked: Robot, planned) -> None:
    df, report = planned
    listed = [set(s.split()) for s in df["targets"]]
    assert listed == _seen_independently(tracked, _zab(df))
    assert any(len(s) < 3 for s in listed)  # the case is not trivial: some targets are hidden
    # the per-target counts: T1 and T2 hidden at a good part of the candidates, T3 never
    counts = np.array(list(report.visible.values())) / report.reachable
    assert np.all(counts[:2] > 0.3) and np.all(counts[:2] < 0.9) and counts[2] == 1.0


def test_planned_poses_are_measurable(tracked: Robot, planned) -> None:
    """Every planned pose sees a target, the virtual machine sees exactly the listed ones,
    and identification from only those points is full rank (noise-free: exact fit)."""
    df, report = planned
    assert (df["targets"].str.split().str.len() >= 1).all()
    cal = df[df["set"] == "calibration"]
    machine = sim.make_machine(tracked, np.random.default_rng(8))
    meas, seen = _measure(tracked, machine, _zab(cal), 0, noise=0.0)
    names = np.array(tracked.target_names)
    assert [set(names[s]) for s in seen] == [set(s.split()) for s in cal["targets"]]
    res = ident.identify(tracked, meas)
    assert res.rank >= report.parameters
    assert res.after.rms < 1e-3 * res.before.rms  # noise-free: only the model's own misfit


def test_planned_beat_random_poses_measured_alike(tracked: Robot, planned) -> None:
    """30 planned vs 30 random reachable poses, each measured with the targets the tracker
    sees: the planned calibration predicts held-out targets at least as well."""
    df, _ = planned
    cal = _zab(df[df["set"] == "calibration"])
    rand = reference_poses(tracked, 30, seed=77)
    held = kin.inverse(kin.Model.nominal(tracked), *reference_poses(tracked, 200, 5).T).d
    errors = {"planned": [], "random": []}
    for k in range(2):
        machine = sim.make_machine(tracked, np.random.default_rng(30 + k))
        for name, zab in (("planned", cal), ("random", rand)):
            meas, _ = _measure(tracked, machine, zab, 40 + k)
            errors[name].append(held_out_errors(ident.identify(tracked, meas).model, machine,
                                                held)[0])
    assert np.mean(errors["planned"]) <= np.mean(errors["random"])


def test_prediction_is_the_uncertainty_of_the_listed_targets(tracked: Robot, planned) -> None:
    """The reported figure = uncertainty.design_covariance of the written poses and their
    targets column, propagated over the workspace (independent of the planner's updates):
    in {A} (what validate measures through a file's base references: REG.* move nothing
    there), and through the calibration's registration, where the base-frame error cancels."""
    df, report = planned
    cal = df[df["set"] == "calibration"]
    visible = np.array([[n in s.split() for n in tracked.target_names] for s in cal["targets"]])
    cov, names = unc.design_covariance(tracked, poses=_zab(cal), visible=visible, noise=NOISE,
                                       prior=_prior(tracked))
    model = kin.Model.nominal(tracked)
    rms, p95, _ = unc.workspace_accuracy(model, cov, names, tracked, 1000)
    through, _, _ = unc.workspace_accuracy(model, cov, names, tracked, 1000, registration=True)
    assert report.predicted_rms == pytest.approx(rms, rel=1e-6)
    assert report.predicted_p95 == pytest.approx(p95, rel=1e-6)
    assert report.predicted_tracker_rms == pytest.approx(through, rel=1e-6)
    assert report.predicted_rms > report.predicted_tracker_rms  # + the base references' noise
    assert report.predicted_rms < report.random_rms_median


def test_accuracy_achieved_on_machines(tracked: Robot) -> None:
    """--accuracy 0.024 --noise 0.01: at most 40 poses, and the calibration from them (only
    the targets seen, base references measured with the same noise) reaches ≤ 1.3 × 0.024 mm
    in {A} held-out on virtual machines."""
    df, report = plan_poses(tracked, None, accuracy=0.024, noise=NOISE, seed=1)
    assert report.count == len(df) <= 40 and report.predicted_rms <= 0.024
    held = kin.inverse(kin.Model.nominal(tracked), *reference_poses(tracked, 200, 6).T).d
    for k in range(2):
        machine = sim.make_machine(tracked, np.random.default_rng(60 + k))
        meas, _ = _measure(tracked, machine, _zab(df), 70 + k, exact_base=False)
        res = ident.identify(tracked, meas, prior=_prior(tracked))  # as the CLI: tolerances
        assert held_out_errors(res.model, machine, held)[0] <= 0.031


def test_accuracy_monotone_and_smallest(sample: Robot) -> None:
    counts = []
    for mm in (0.023, 0.0212, 0.0209):
        df, report = plan_poses(sample, None, accuracy=mm, noise=NOISE, pool=300)
        assert report.predicted_rms <= mm and len(df) == report.count
        # no shorter prefix of the greedy order reaches the request
        assert all(r > mm for n, r in report.curve if n < report.count)
        counts.append(report.count)
    assert counts == sorted(counts) and counts[-1] > counts[0]


def test_accuracy_out_of_reach_refused(sample: Robot) -> None:
    with pytest.raises(PrrucalError, match=r"no set of up to \d+ calibration poses reaches"
                                           r".* the base references' noise alone leaves"):
        plan_poses(sample, None, accuracy=0.015, noise=NOISE, pool=300)


def test_criteria_each_win_their_own_figure(tracked: Robot) -> None:
    """I-optimal: the lower predicted RMS; D-optimal: the larger information determinant,
    log det of design_covariance's inverse (independent of the planner's rank updates)."""
    sets = {c: plan_poses(tracked, 25, criterion=c, noise=NOISE, pool=800) for c in "di"}
    (df_d, d), (df_i, i) = sets["d"], sets["i"]
    assert i.predicted_rms < d.predicted_rms
    assert i.random_rms_median > i.predicted_rms

    def logdet(df: pd.DataFrame) -> float:
        cal = df[df["set"] == "calibration"]
        seen = np.array([[n in s.split() for n in tracked.target_names] for s in cal["targets"]])
        cov, _ = unc.design_covariance(tracked, poses=_zab(cal), visible=seen, noise=NOISE,
                                       prior=_prior(tracked))
        return -np.linalg.slogdet(cov)[1]
    assert logdet(df_d) > logdet(df_i)


def test_spherical_noise_needs_and_uses_the_tracker(tracked: Robot) -> None:
    spherical = TrackerNoise(range=0.005, angle=6e-6)
    _, rep = plan_poses(tracked, 20, noise=spherical, pool=300)
    _, iso = plan_poses(tracked, 20, noise=0.01, pool=300)
    assert "range=0.005" in rep.noise and rep.predicted_rms != pytest.approx(iso.predicted_rms)
    # robot.yaml tracker.noise is the default noise model
    own = dataclasses.replace(tracked, tracker=dataclasses.replace(tracked.tracker,
                                                                   noise=spherical))
    _, default = plan_poses(own, 20, pool=300)
    assert default.noise == rep.noise and default.predicted_rms == rep.predicted_rms
    blind = dataclasses.replace(tracked, tracker=None, target_normals={})
    with pytest.raises(PrrucalError, match="tracker position"):
        plan_poses(blind, 20, noise=spherical, pool=300)


def test_repeat_visits_spread_poses_from_changing_directions(sample: Robot) -> None:
    df, report = plan_poses(sample, 12, validation=4, repeat=4, pool=500)
    rep = df[df["pose_id"].str.startswith("R")]
    assert len(rep) == 20 and (rep["set"] == "validation").all() and report.repeat == 4
    d = kin.inverse(kin.Model.nominal(sample), *_zab(rep).T).d
    groups = repeat_groups(d)
    assert sorted(len(g) for g in groups) == [4] * 5
    key = [tuple(np.round(r, 9)) for r in _zab(rep)]
    for g in groups:  # each visit of a pose comes from another pose than the visit before
        before = [key[j - 1] for j in g if j > 0]
        assert len(set(before)) == len(before)
    assert (rep["targets"].str.split().str.len() == 3).all()  # all targets seen (ISO figures)


def test_repeat_cycles_visit_every_pose_when_fewer_than_five_qualify(sample: Robot) -> None:
    """Only 4 free candidates see the most targets: every cycle still visits each of them
    once (a stride of 2 over 4 poses would visit two of them twice and two never)."""
    rng = np.random.default_rng(3)
    zab = np.column_stack([rng.uniform(*sample.z_limits, 10),
                           rng.uniform(-sample.tilt, sample.tilt, (10, 2))])
    visible = np.ones((10, 3), bool)
    visible[4:, 2] = False  # candidates 4…9 see two targets, 0…3 all three
    order = _repeated(sample, SimpleNamespace(zab=zab, visible=visible), np.ones(10, bool), 3)
    assert len(order) == 12
    for cycle in range(3):
        assert sorted(order[4 * cycle:4 * cycle + 4]) == [0, 1, 2, 3]


def test_without_tracker_every_target_listed(sample: Robot) -> None:
    bare = dataclasses.replace(sample, tracker=None, target_normals={}, sha256="bare")
    df, report = plan_poses(bare, 12, validation=3, pool=300)
    assert (df["targets"] == "T1 T2 T3").all()
    assert report.candidates == report.reachable


# ---------------------------------------------------------------- command line


def test_cli_accuracy_prints_the_trade_off(tmp_path) -> None:
    out = tmp_path / "poses.csv"
    res = ok(run("plan", "--robot", sample_robot_path(), "--accuracy", 0.022, "--noise", NOISE,
                 "-o", out))
    df = pd.read_csv(out)
    assert "targets" in df.columns and (df["set"] == "calibration").all()
    assert "predicted held-out target RMS against N" in res.stderr
    assert f"0.022 mm → {len(df)} poses" in res.stderr
    assert "candidates seeing each target" in res.stderr


TRACKER_YAML = """name: bad
geometry: {{base_radius: 200.0, platform_radius: 150.0, link1: 250.0, link2: 40.0,
            reference_height: 400.0}}
limits:   {{actuator: [20.0, 280.0], z: [360.0, 440.0], tilt: 15.0}}
targets:
  T1: {{position: [50.0, 86.6025, 30.0], normal: {normal}}}
  T2: [-100.0, 0.0, 30.0]
  T3: [50.0, -86.6025, 30.0]
base_references: {{BR1: [300.0, 0.0, 0.0], BR2: [-150.0, 259.8076, 0.0],
                  BR3: [-150.0, -259.8076, 0.0]}}
tracker:
  position: {position}
  acceptance_angle: {angle}
"""


@pytest.mark.parametrize("normal,position,angle,where,says", [
    ("[0, 0, 0]", "[2200, 600, 700]", 30, "6:", "zero vector"),
    ("[1, 0, 0]", "[2200, 600, 700]", 0, "13:", "(0, 90]"),
    ("[1, 0, 0]", "[2200, 600, 700]", 95, "13:", "(0, 90]"),
    ("[1, 0, 0]", "[100, 0, 300]", 30, "12:", "inside"),
    ("[1, 0]", "[2200, 600, 700]", 30, "6:", "3 numbers"),
])
def test_bad_tracker_section_one_line(tmp_path, normal, position, angle, where, says) -> None:
    path = tmp_path / "robot.yaml"
    path.write_text(TRACKER_YAML.format(normal=normal, position=position, angle=angle))
    line = error_line(run("plan", "--robot", path, "--count", 12, "-o", tmp_path / "p.csv"))
    assert f"{path}:{where}" in line and says in line
    assert not (tmp_path / "p.csv").exists()


@pytest.mark.parametrize("args,says", [
    (["--count", 12, "--accuracy", 0.01], "not both"),
    ([], "either the number"),
    (["--count", 12, "--criterion", "a"], "unknown criterion"),
    (["--count", 12, "--repeat", 1], "at least 2 visits"),
    (["--count", 12, "--noise", 0.01, "--tracker-noise", "range=0.005,angle=6"], "not both"),
    (["--accuracy", -1], "positive"),
])
def test_bad_plan_options_one_line(args, says) -> None:
    res = run_main("plan", "--robot", sample_robot_path(), *args)
    assert says in error_line(res, code=res.exit_code if res.exit_code in (1, 2) else 1)


def test_spherical_noise_without_tracker_position_one_line(tmp_path) -> None:
    path = tmp_path / "robot.yaml"
    text = TRACKER_YAML.format(normal="[1, 0, 0]", position="[2200, 600, 700]", angle=30)
    path.write_text(text.split("tracker:")[0])
    line = error_line(run("plan", "--robot", path, "--count", 12,
                          "--tracker-noise", "range=0.005,angle=6"))
    assert "tracker position" in line


def test_planned_beat_random_with_a_tracker(sample: Robot) -> None:
    """Issue 21 item 7: with the sample robot's tracker (line of sight, acceptance cone) and
    the spherical noise model, 30 planned poses beat 30 random reachable visible ones on
    average over three hidden machines (true target errors in {A}). Exact base references,
    as in the issue's measurement: their noise adds a floor (≈ 20 µm here) that no pose
    choice changes and that would drown the comparison on three machines; bench/plan_tracker.py
    measures both cases."""
    from prrucal.measurement.visibility import visible_targets
    from prrucal.measurement.weights import measurement_weights

    spherical = TrackerNoise(range=0.005, angle=6e-6)
    df, _ = plan_poses(sample, 30, noise=spherical, pool=800)
    nominal = kin.Model.nominal(sample)
    pool = reference_poses(sample, 200, 4242)
    ik = kin.inverse(nominal, *pool.T)
    rand = pool[visible_targets(sample, kin.pose_matrix(ik.coords)).any(axis=1)][:30]
    held = kin.inverse(nominal, *reference_poses(sample, 150, 999).T).d
    errors: dict[str, list[float]] = {"planned": [], "random": []}
    for k in range(3):
        machine = sim.make_machine(sample, np.random.default_rng(1000 + k))
        for name, zab in (("planned", _zab(df)), ("random", rand)):
            d = kin.inverse(nominal, *zab.T).d
            m = sim.measure(sample, machine, d, [f"P{j:03d}" for j in range(len(d))],
                            np.random.default_rng(2000 + k), NOISE, spherical)
            keep = m.seen.any(axis=1)
            R, t = machine.tracker[:3, :3], machine.tracker[:3, 3]
            base = dict(zip(sample.base_references, sample.base_reference_array @ R.T + t))
            meas = Measurements([p for p, s in zip(m.pose_ids, keep) if s], d[keep],
                                m.points[keep], m.seen[keep], base)
            res = ident.identify(sample, meas, weights=measurement_weights(meas, spherical),
                                 prior=_prior(sample))
            errors[name].append(held_out_errors(res.model, machine, held)[0])
    assert np.mean(errors["planned"]) < np.mean(errors["random"])
