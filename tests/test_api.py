"""The Python API: the README's example runs as written; the top-level names are the library's."""

from __future__ import annotations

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
from prrucal.deliver import validate
from prrucal.fit import calibration, identify
from prrucal.virtual.simulate import make_machine

README = Path(__file__).resolve().parent.parent / "README.md"


def _first_python_block() -> str:
    text = README.read_text(encoding="utf-8")
    section = text[text.index("\n## Python API"):]
    return re.search(r"```python\n(.*?)```", section, re.DOTALL).group(1)


def test_readme_example_runs_in_an_empty_folder(tmp_path):
    proc = subprocess.run([sys.executable, "-c", _first_python_block()], cwd=tmp_path,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    figures = [float(x) for x in re.findall(r"\d+\.\d+", proc.stdout)]
    assert len(figures) == 2, proc.stdout
    nominal, calibrated = figures
    assert 0.05 < nominal < 5  # a machine with ~0.2 mm / 1 mrad errors, in mm
    assert calibrated < 0.1 * nominal


def test_every_name_resolves_and_none_is_a_module():
    for name in prrucal.__all__:
        assert not isinstance(getattr(prrucal, name), types.ModuleType), name
    assert set(prrucal.__all__) <= set(dir(prrucal))
    with pytest.raises(AttributeError, match="no attribute 'identifyy'"):
        prrucal.identifyy  # noqa: B018


def test_names_are_the_library_functions_and_submodules_stay_modules():
    from prrucal import cli  # noqa: F401  (imports the submodules, as a command would

    assert prrucal.identify_errors is identify.identify
    assert prrucal.validate_calibration is validate.validate
    assert prrucal.load_calibration is calibration.load_calibration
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
