"""The Python API: the docs' example runs as written; the top-level names are the library's,
run with BLAS on one thread, refuse misuse with a sentence, and work together."""

from __future__ import annotations

import os
import re
import subprocess
import sys
import types
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from helpers_sim import machine_measurements, setpoints

import prrucal
import prrucal.api
from prrucal.deliver import validate
from prrucal.fit import calibration, identify
from prrucal.virtual.simulate import make_machine

ROOT = Path(__file__).resolve().parent.parent
API_PAGE = ROOT / "docs" / "api.md"


def _python_blocks() -> list[str]:
    return re.findall(r"```python\n(.*?)```", API_PAGE.read_text(encoding="utf-8"), re.DOTALL)


ENV = {**os.environ, "PYTHONPATH": str(ROOT)}
MAIN = "import sys; from prrucal.cli import main; sys.argv[0] = 'prrucal'; main()"
STAMP = re.compile(r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d\+00:00")
"""A time stamp (``created``, the report's date): the one thing two runs may differ in."""


def _cli(folder: Path, *args: str) -> None:
    subprocess.run([sys.executable, "-c", MAIN, *args], cwd=folder, env=ENV, check=True,
                   capture_output=True, timeout=300)


@pytest.fixture(scope="module")
def campaign(tmp_path_factory):
    """The API page's first example (the README's campaign) run in an empty folder: (folder,
    what it printed)."""
    folder = tmp_path_factory.mktemp("api-campaign")
    proc = subprocess.run([sys.executable, "-c", _python_blocks()[0]], cwd=folder,
                          capture_output=True, text=True, timeout=300, env=ENV)
    assert proc.returncode == 0, proc.stderr
    return folder, proc.stdout


def test_docs_example_is_the_readme_campaign_and_prints_what_the_page_says(campaign):
    folder, printed = campaign
    figures = [float(x) for x in re.findall(r"\d+\.\d+", printed)]
    assert len(figures) == 3, printed
    nominal, calibrated, predicted = figures
    assert 0.05 < nominal < 5  # a machine with ~0.2 mm / 1 mrad errors, in mm
    assert calibrated < 0.1 * nominal
    assert 0.5 < calibrated / predicted < 2  # the calibration's covariance predicts it
    assert f"It prints `{printed.strip()}`" in API_PAGE.read_text(encoding="utf-8")
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    for name in re.findall(r"-o ([\w-]+\.\w+)", readme[readme.index("## Ten minutes"):]):
        if name != "truth.yaml":  # the virtual machine's own file: the example keeps it
            assert (folder / name).is_file(), name


def _numbers_equal(ours: Path, theirs: Path, rtol: float) -> None:
    a, b = (pd.read_csv(p, dtype={"pose_id": str}) for p in (ours, theirs))
    assert list(a.columns) == list(b.columns)
    for c in a.columns:
        if a[c].dtype.kind == "f":
            np.testing.assert_allclose(a[c], b[c], rtol=rtol, atol=1e-9, err_msg=c)
        else:
            assert a[c].tolist() == b[c].tolist(), c


def test_writers_write_what_the_commands_write(campaign, tmp_path):
    """Each command on the example's own input files, against the file its writer wrote:
    the same bytes, apart from time stamps (the setpoints: the command reads the poses as
    written, to 12 digits: equal to 1e-9 mm or deg)."""
    folder, _ = campaign
    robot, out = ("--robot", "robot.yaml"), tmp_path
    _cli(folder, "ik", *robot, "poses.csv", "-o", str(out / "setpoints.csv"))
    _cli(folder, "import", "tracker.csv", "--setpoints", "setpoints.csv", *robot, "-o",
         str(out / "measurements.csv"))
    _cli(folder, "ik", *robot, "--calibration", "cal.yaml", "poses.csv", "-o",
         str(out / "corrected.csv"))
    _cli(folder, "compensate", *robot, "--calibration", "cal.yaml", "--grid",
         "z=360:440:40,alpha=-15:15:7.5,beta=-15:15:7.5", "-o", str(out / "compensation.yaml"))
    _cli(folder, "report", *robot, "--calibration", "cal.yaml", "measurements.csv",
         "--compensation", "compensation.yaml", "-o", str(out / "report.html"))
    for name in ("measurements.csv", "compensation.yaml", "report.html"):
        ours, theirs = ((f / name).read_text(encoding="utf-8") for f in (folder, out))
        assert STAMP.sub("T", ours) == STAMP.sub("T", theirs), name
    for name in ("setpoints.csv", "corrected.csv"):
        _numbers_equal(folder / name, out / name, rtol=1e-9)


def test_save_calibration_writes_what_identify_o_writes(campaign, tmp_path):
    folder, _ = campaign
    _cli(folder, "identify", "--robot", "robot.yaml", "measurements.csv", "--set",
         "calibration", "-o", str(tmp_path / "cal.yaml"))
    ours, theirs = ((f / "cal.yaml").read_text(encoding="utf-8") for f in (folder, tmp_path))
    assert "predicted_accuracy:" in ours and "set: calibration" in ours
    assert STAMP.sub("T", ours) == STAMP.sub("T", theirs)
    assert len(STAMP.findall(ours)) == 1  # created: the only difference


def test_simulated_tracker_file_is_what_simulate_writes(campaign, tmp_path):
    folder, _ = campaign
    _cli(folder, "simulate", "--robot", "robot.yaml", "setpoints.csv", "--seed", "3", "-o",
         str(tmp_path / "tracker.csv"))
    assert (folder / "tracker.csv").read_bytes() == (tmp_path / "tracker.csv").read_bytes()


IDENTIFY_SCRIPT = """
import sys, prrucal
robot = prrucal.load_robot("robot.yaml")
measured = prrucal.read_measurements("measurements.csv", robot, set_name="calibration")
result = prrucal.identify_errors(robot, measured, prior=prrucal.default_prior(robot),
                                 weights=prrucal.measurement_weights(robot, measured))
prrucal.save_calibration(result, robot, sys.argv[1], "measurements.csv", "calibration")
print(sorted(m for m in ("pandas", "matplotlib") if m in sys.modules))
"""


def test_an_identify_script_reads_without_pandas_as_the_command(campaign, tmp_path):
    folder, _ = campaign
    proc = subprocess.run([sys.executable, "-c", IDENTIFY_SCRIPT, str(tmp_path / "c.yaml")],
                          cwd=folder, capture_output=True, text=True, env=ENV, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "[]"
    ours, theirs = (p.read_text() for p in (tmp_path / "c.yaml", folder / "cal.yaml"))
    assert STAMP.sub("T", ours) == STAMP.sub("T", theirs)


def test_measurement_weights_start_the_beam_at_the_robots_tracker(sample_robot):
    """By default the beam starts at robot.yaml tracker.position mapped by the base
    registration: the weights do not change when the export frame is moved 2 m away from
    the instrument, as they do with the beam at the export frame's origin."""
    import dataclasses

    from prrucal.measurement.weights import measurement_weights as library

    machine = make_machine(sample_robot, np.random.default_rng(1))
    meas = prrucal.measure(sample_robot, machine, setpoints(sample_robot, 4, seed=2), rng=3)
    shift = np.array([2000.0, -500.0, 300.0])  # a part frame, not the instrument's
    moved = dataclasses.replace(meas, points=meas.points + shift,
                                base={k: v + shift for k, v in meas.base.items()})
    noise = prrucal.parse_tracker_noise("range=0.005,angle=6")
    here, there = (prrucal.measurement_weights(sample_robot, m, noise) for m in (meas, moved))
    np.testing.assert_allclose(there.targets, here.targets, rtol=1e-6, atol=1e-6)
    assert np.abs(library(moved, noise).targets - here.targets).max() > 10.0  # 1/mm
    assert prrucal.measurement_weights(sample_robot, meas) is None  # sample: no noise model
    with pytest.raises(prrucal.PrrucalError, match=r"'robot' must be a Robot, got a "
                                                   r"Measurements"):
        prrucal.measurement_weights(meas, noise)  # the old order says what is wrong


def test_save_calibration_refuses_an_unconverged_fit(sample_robot, tmp_path, monkeypatch):
    machine = make_machine(sample_robot, np.random.default_rng(4))
    meas = prrucal.measure(sample_robot, machine, setpoints(sample_robot, 30, seed=5), rng=6)
    result = prrucal.identify_errors(sample_robot, meas)
    monkeypatch.setattr(result, "converged", False)
    with pytest.raises(prrucal.PrrucalError, match="did not converge"):
        prrucal.save_calibration(result, sample_robot, tmp_path / "cal.yaml")
    assert not (tmp_path / "cal.yaml").exists()
    back = prrucal.save_calibration(result, sample_robot, tmp_path / "cal.yaml",
                                    allow_unconverged=True)
    assert back.source == str(tmp_path / "cal.yaml")


def test_the_static_names_are_the_exported_ones():
    """prrucal/__init__.py's TYPE_CHECKING imports (for IDEs and the docs) are _EXPORTS."""
    import ast

    tree = ast.parse((ROOT / "prrucal" / "__init__.py").read_text(encoding="utf-8"))
    guarded = next(n for n in tree.body if isinstance(n, ast.If)
                   and getattr(n.test, "id", "") == "TYPE_CHECKING")
    static = {a.asname or a.name: (node.module, a.name) for node in guarded.body
              for a in node.names}
    assert static == dict(prrucal._EXPORTS.items())


def test_every_name_resolves_and_none_is_a_module():
    for name in prrucal.__all__:
        assert not isinstance(getattr(prrucal, name), types.ModuleType), name
    assert set(prrucal.__all__) <= set(dir(prrucal))
    with pytest.raises(AttributeError, match="no attribute 'identifyy'"):
        prrucal.identifyy  # noqa: B018


def test_names_are_the_library_functions_and_submodules_stay_modules():
    from prrucal import cli  # noqa: F401  (imports the submodules, as a command would

    assert prrucal.identify_errors.__wrapped__ is identify.identify
    assert prrucal.validate_calibration.__wrapped__ is validate.validate
    assert prrucal.load_calibration.__wrapped__ is calibration.load_calibration
    assert prrucal.Calibration is calibration.Calibration  # classes as they are
    assert isinstance(prrucal.fit.identify, types.ModuleType)
    assert isinstance(prrucal.deliver.validate, types.ModuleType)


def test_measure_is_the_tracker_table_read_back(sample_robot, tmp_path):
    machine = make_machine(sample_robot, np.random.default_rng(1))
    d = setpoints(sample_robot, 6, seed=2)
    ours = prrucal.measure(sample_robot, machine, d, rng=7)
    # the same rows through the measurement-table path (merge with setpoints, from_table)
    ref = machine_measurements(sample_robot, machine, d, np.random.default_rng(7),
                               exact_base=False)
    assert ours.pose_ids == ref.pose_ids
    np.testing.assert_array_equal(ours.d, ref.d)
    np.testing.assert_array_equal(ours.mask, ref.mask)
    np.testing.assert_allclose(ours.points[ours.mask], ref.points[ref.mask], rtol=0, atol=1e-12)
    assert ours.base.keys() == ref.base.keys()
    # and written as a measurement CSV, read_measurements gives it back
    rows = [{"pose_id": "base", "target": k, "x": v[0], "y": v[1], "z": v[2]}
            for k, v in ours.base.items()]
    rows += [{"pose_id": p, "target": t, "d1": ours.d[i, 0], "d2": ours.d[i, 1],
              "d3": ours.d[i, 2], "x": ours.points[i, j, 0], "y": ours.points[i, j, 1],
              "z": ours.points[i, j, 2]}
             for i, p in enumerate(ours.pose_ids) for j, t in enumerate(sample_robot.targets)
             if ours.mask[i, j]]  # the tracker's file has the targets it saw
    path = tmp_path / "measurements.csv"
    pd.DataFrame(rows).to_csv(path, index=False, float_format="%.17g")
    back = prrucal.read_measurements(path, sample_robot)
    np.testing.assert_array_equal(back.mask, ours.mask)
    np.testing.assert_array_equal(back.points[back.mask], ours.points[ours.mask])
    np.testing.assert_array_equal(back.d, ours.d)


def test_calibration_of_equals_the_saved_file(sample_robot, tmp_path):
    machine = make_machine(sample_robot, np.random.default_rng(4))
    meas = prrucal.measure(sample_robot, machine, setpoints(sample_robot, 30, seed=5), rng=6)
    result = prrucal.identify_errors(sample_robot, meas)
    prrucal.save_calibration(result, sample_robot, tmp_path / "cal.yaml")
    loaded = prrucal.load_calibration(tmp_path / "cal.yaml", sample_robot)
    memory = prrucal.calibration_of(result, sample_robot)
    # the file keeps degrees with ~17 significant digits: equal to ~1e-12 mm / rad
    np.testing.assert_allclose(memory.model.params, loaded.model.params, rtol=0, atol=1e-12)
    np.testing.assert_allclose(memory.registration.R, loaded.registration.R, atol=1e-15)
    np.testing.assert_allclose(memory.registration.t, loaded.registration.t, atol=1e-12)
    assert memory.kind == loaded.kind == "complete"


def test_exported_functions_run_blas_on_one_thread(monkeypatch):
    """Inside an exported function BLAS has one thread; outside, the process's setting (two
    threads here: the tests otherwise run with one, as the CLI)."""
    from threadpoolctl import threadpool_info, threadpool_limits

    from prrucal.model import kinematics

    def blas() -> set[int]:
        return {i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"}

    seen = []

    def spy(*args, **kwargs):
        seen.append(blas())
        return kinematics.inverse(*args, **kwargs)

    wrapped = prrucal.api.entry_point(spy, "inverse")
    model = prrucal.Model.nominal(prrucal.load_robot(prrucal.sample_robot_path()))
    args = (model, np.array([400.0]), np.zeros(1), np.zeros(1))
    with threadpool_limits(limits=2, user_api="blas"):
        assert blas() == {2}
        wrapped(*args)
        assert blas() == {2}
        monkeypatch.setattr(prrucal.api, "BLAS_THREADS", None)
        wrapped(*args)
    assert seen == [{1}, {2}]


def test_misuse_is_a_sentence_not_an_attribute_error(sample_robot):
    machine = make_machine(sample_robot, np.random.default_rng(1))
    d = setpoints(sample_robot, 3, seed=2)
    pair = prrucal.noise_model(sample_robot, tracker_noise=prrucal.parse_tracker_noise(
        "range=0.005,angle=6"))
    with pytest.raises(prrucal.PrrucalError, match=r"measure\(\): 'tracker_noise' must be a "
                       r"TrackerNoise or None, got a tuple \(noise_model\(\) returns"):
        prrucal.measure(sample_robot, machine, d, rng=1, tracker_noise=pair)
    prrucal.measure(sample_robot, machine, d, rng=1, tracker_noise=pair[1])  # as it says
    with pytest.raises(prrucal.PrrucalError, match=r"identify_errors\(\): 'robot' must be a "
                       r"Robot, got a str \(a file name: read it first"):
        prrucal.identify_errors("robot.yaml", None)
    with pytest.raises(prrucal.PrrucalError, match=r"validate_calibration\(\): missing a "
                       r"required argument: 'meas'"):
        prrucal.validate_calibration(sample_robot, None)
    meas = prrucal.measure(sample_robot, machine, d, rng=1)
    with pytest.raises(prrucal.PrrucalError, match=r"'calibration' must be a Calibration"):
        prrucal.validate_calibration(sample_robot, meas, meas)


def test_in_memory_calibration_predicts_like_the_saved_one(sample_robot, tmp_path):
    machine = make_machine(sample_robot, np.random.default_rng(4))
    meas = prrucal.measure(sample_robot, machine, setpoints(sample_robot, 30, seed=5), rng=6)
    held = prrucal.measure(sample_robot, machine, setpoints(sample_robot, 10, seed=8), rng=9)
    result = prrucal.identify_errors(sample_robot, meas)
    prrucal.save_calibration(result, sample_robot, tmp_path / "cal.yaml")
    loaded = prrucal.load_calibration(tmp_path / "cal.yaml", sample_robot)
    memory = prrucal.calibration_of(result, sample_robot)
    assert memory.covariance_names == loaded.covariance_names
    np.testing.assert_allclose(memory.covariance, loaded.covariance, rtol=1e-10, atol=0)
    a, b = (prrucal.validation_figures(prrucal.validate_calibration(sample_robot, c, held))
            for c in (memory, loaded))
    assert a["predicted"] is not None and a["ratio"] is not None
    # the file keeps the covariance to 12 digits; the prediction differs by ~1e-7 of itself
    assert a["predicted"]["rms"] == pytest.approx(b["predicted"]["rms"], rel=1e-6)


def test_read_measurements_selects_a_set_as_the_cli_does(sample_robot, tmp_path):
    machine = make_machine(sample_robot, np.random.default_rng(1))
    meas = prrucal.measure(sample_robot, machine, setpoints(sample_robot, 6, seed=2), rng=7)
    rows = [{"pose_id": "base", "target": k, "x": v[0], "y": v[1], "z": v[2], "set": ""}
            for k, v in meas.base.items()]
    rows += [{"pose_id": p, "target": t, "d1": meas.d[i, 0], "d2": meas.d[i, 1],
              "d3": meas.d[i, 2], "x": meas.points[i, j, 0], "y": meas.points[i, j, 1],
              "z": meas.points[i, j, 2], "set": "calibration" if i < 4 else "validation"}
             for i, p in enumerate(meas.pose_ids) for j, t in enumerate(sample_robot.targets)
             if meas.mask[i, j]]
    path = tmp_path / "m.csv"
    pd.DataFrame(rows).to_csv(path, index=False, float_format="%.17g")
    held = prrucal.read_measurements(path, sample_robot, set_name="validation")
    assert held.pose_ids == meas.pose_ids[4:] and held.base.keys() == meas.base.keys()
    assert prrucal.read_measurements(path, sample_robot, set_name="all").pose_ids == \
        meas.pose_ids
    with pytest.raises(prrucal.PrrucalError, match=r"m\.csv: --set nosuch: no poses in that "
                       r"set \(sets: calibration, validation\)"):
        prrucal.read_measurements(path, sample_robot, set_name="nosuch")


def test_write_measurements_keeps_the_tables_notes(campaign, tmp_path):
    """The note lines travel: a table's own notes (read from a file, or a DataFrame's
    ``attrs``) and the ones given are written, and read back."""
    from prrucal.measurement import tables

    folder, _ = campaign
    table = tables.measurement_columns(folder / "measurements.csv")
    drift = {"sets": ["base", "base-end"], "compared": 2, "displacement": 0.004, "passed": True}
    prrucal.write_measurements(table, tmp_path / "a.csv", notes={"drift": drift})
    first = tables.measurement_columns(tmp_path / "a.csv")
    assert first.notes == {**table.notes, "drift": drift}
    frame = first.frame()  # attrs["notes"] holds them
    prrucal.write_measurements(frame, tmp_path / "b.csv")
    assert "\n# drift: " in "\n" + (tmp_path / "b.csv").read_text()
    assert tables.measurement_columns(tmp_path / "b.csv").notes == first.notes


def test_write_compensation_refuses_unreachable_nodes_as_compensate(campaign, tmp_path):
    folder, _ = campaign
    robot = prrucal.load_robot(folder / "robot.yaml")
    calibration = prrucal.load_calibration(folder / "cal.yaml", robot)
    table = prrucal.compensation_table(robot, calibration,
                                       np.array([[400.0, 0.0, 0.0], [900.0, 0.0, 0.0]]),
                                       pose_ids=["in", "out"], source="poses.csv")
    with pytest.raises(prrucal.PrrucalError, match=r"1 of 2 node\(s\) unreachable.*nothing "
                                                   r"written"):
        prrucal.write_compensation(robot, table, tmp_path / "c.yaml")
    assert not (tmp_path / "c.yaml").exists()
    prrucal.write_compensation(robot, table, tmp_path / "c.csv", allow_unreachable=True)
    assert (tmp_path / "c.csv").read_text().startswith("index,")


def test_with_a_drift_check_the_files_are_the_commands_too(campaign, tmp_path):
    """Base references measured again at the end (``base-end``): write_measurements writes
    the drift note import writes, and save_calibration carries it as identify -o does."""
    folder, _ = campaign
    rows = (folder / "tracker.csv").read_text().splitlines(keepends=True)
    again = [r.replace("base,", "base-end,", 1) for r in rows if r.startswith("base,")]
    (tmp_path / "tracker.csv").write_text("".join(rows + again))
    for name in ("robot.yaml", "setpoints.csv"):
        (tmp_path / name).write_bytes((folder / name).read_bytes())
    robot = prrucal.load_robot(tmp_path / "robot.yaml")
    table, report = prrucal.import_tracker(tmp_path / "tracker.csv",
                                           tmp_path / "setpoints.csv", robot)
    prrucal.write_measurements(table, tmp_path / "m.csv", report)
    _cli(tmp_path, "import", "tracker.csv", "--setpoints", "setpoints.csv", "--robot",
         "robot.yaml", "-o", "m-cli.csv")
    ours = (tmp_path / "m.csv").read_text()
    assert ours.startswith("# drift: ") and ours == (tmp_path / "m-cli.csv").read_text()
    measured = prrucal.read_measurements(tmp_path / "m.csv", robot, set_name="calibration")
    result = prrucal.identify_errors(robot, measured, prior=prrucal.default_prior(robot))
    prrucal.save_calibration(result, robot, tmp_path / "cal.yaml", tmp_path / "m.csv",
                             "calibration")
    _cli(tmp_path, "identify", "--robot", "robot.yaml", "m.csv", "--set", "calibration", "-o",
         "cal-cli.yaml")
    text = (tmp_path / "cal.yaml").read_text()
    assert re.search(r"^  drift:", text, re.MULTILINE)  # measurements.drift
    assert STAMP.sub("T", text) == STAMP.sub("T", (tmp_path / "cal-cli.yaml").read_text())
