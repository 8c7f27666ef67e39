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


def _first_python_block() -> str:
    return re.search(r"```python\n(.*?)```", API_PAGE.read_text(encoding="utf-8"),
                     re.DOTALL).group(1)


def test_docs_example_runs_in_an_empty_folder(tmp_path):
    proc = subprocess.run([sys.executable, "-c", _first_python_block()], cwd=tmp_path,
                          capture_output=True, text=True, timeout=300,
                          env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert proc.returncode == 0, proc.stderr
    figures = [float(x) for x in re.findall(r"\d+\.\d+", proc.stdout)]
    assert len(figures) == 3, proc.stdout
    nominal, calibrated, predicted = figures
    assert 0.05 < nominal < 5  # a machine with ~0.2 mm / 1 mrad errors, in mm
    assert calibrated < 0.1 * nominal
    assert 0.5 < calibrated / predicted < 2  # the in-memory covariance predicts it
    assert f"{nominal:.3f} mm nominal, {calibrated:.4f} mm calibrated" in \
        API_PAGE.read_text(encoding="utf-8")  # the page prints what it prints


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
