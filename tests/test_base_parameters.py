"""Base parameters (FIGAROH's form) against hidden machines: the independent simulator with
geometric errors, whose true base-parameter values are those of a noise-free fit (the
complete model fits such data exactly, and the base parameters are what the data
determine, whatever the parametrisation's held part)."""

from __future__ import annotations

import numpy as np
import pytest
from helpers_sim import machine_measurements, setpoints

from prrucal.fit import base_parameters as bp
from prrucal.fit import calibration as cal
from prrucal.fit.identifiability import default_prior
from prrucal.fit.identify import identify
from prrucal.model.robot import Robot, load_robot, sample_robot_path
from prrucal.virtual import simulate as sim


@pytest.fixture(scope="module")
def robot() -> Robot:
    return load_robot(sample_robot_path())


def _deviations(data: dict) -> dict[str, float]:
    return {row["name"]: row["deviation"] for row in data["parameters"]}


def test_base_parameters_cover_the_truth(robot):
    """Four machines, 40 random poses at 0.01 mm (base references too), the default prior:
    the written value is the listed sum of the file's deviations, every listed |β| ≥ 0.01
    (per mm or mrad), and |value − truth| ≤ 3(σ + bias_bound) for ≥ 95 % of them."""
    d, d_true = setpoints(robot, 40, 3), setpoints(robot, 150, 4)
    inside, total = 0, 0
    for seed in range(4):
        machine = sim.make_machine(robot, np.random.default_rng(seed))
        meas = machine_measurements(robot, machine, d, np.random.default_rng(10 + seed),
                                    0.01, exact_base=False)
        data = cal.to_dict(identify(robot, meas, prior=default_prior(robot)), robot)
        exact = machine_measurements(robot, machine, d_true, np.random.default_rng(0), 0.0)
        truth = _deviations(cal.to_dict(identify(robot, exact, outliers=False), robot))
        dev = _deviations(data)
        unit = {r["name"]: r["unit"] for r in data["parameters"]}
        for b in cal.base_parameters(data):
            assert b.value == pytest.approx(dev[b.independent] + sum(
                beta * dev[n] for n, beta in b.terms), abs=1e-9)
            per_scaled = {"mm": 1.0, "deg": 0.18 / np.pi}  # file unit per mm / mrad
            assert all(abs(beta) * per_scaled[unit[n]] / per_scaled[unit[b.independent]]
                       >= 0.999 * bp.BETA_MIN for n, beta in b.terms)
            true = truth[b.independent] + sum(beta * truth[n] for n, beta in b.terms)
            inside += abs(b.value - true) <= 3 * (b.sigma + b.bias_bound)
            total += 1
    assert total > 100 and inside >= 0.95 * total, (inside, total)


def test_malformed_base_parameters_are_refused():
    """A hostile calibration's base_parameters: a one-line refusal, never a traceback."""
    from prrucal.errors import PrrucalError

    assert cal.base_parameters({}) == []
    for bad in ([{"independent": "L1.P.a"}], "text", [{"independent": "x", "terms": [],
                                                        "value": float("nan"), "sigma": 1,
                                                        "bias_bound": 0}]):
        with pytest.raises(PrrucalError, match="base_parameters entry 1"):
            cal.base_parameters({"base_parameters": bad})
