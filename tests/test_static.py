"""``prrucal noise``: the tracker's noise from a static run, against an independent one.

The run is drawn here, in spherical coordinates (range, azimuth, elevation of each fixed
SMR seen from the tracker), with AR(1)-correlated shots (as a tracker reading at a high rate
gives) and a slow linear drift; not with the project's covariance model.
"""

from __future__ import annotations

import json
from datetime import datetime, timedelta

import numpy as np
import pytest
from helpers_cli import ok, run

from prrucal.errors import PrrucalError
from prrucal.measurement.static import static_noise

SIGMA = {"range": 0.005, "azimuth": 7e-6, "elevation": 4e-6}  # mm, rad, rad
PHI = 0.8
"""Lag-one correlation of successive shots."""
TRACKER = np.array([150.0, -200.0, 1600.0])
"""The instrument in the export frame (mm): not at its origin."""


def _ar1(rng: np.random.Generator, n: int, sigma: float) -> np.ndarray:
    """n AR(1) samples with marginal standard deviation sigma."""
    e = np.empty(n)
    e[0] = rng.normal(0, sigma)
    shocks = rng.normal(0, sigma * np.sqrt(1 - PHI**2), n)
    for k in range(1, n):
        e[k] = PHI * e[k - 1] + shocks[k]
    return e


def static_run(seed: int = 3, scale: float = 1.0, drift: float = 0.004
               ) -> tuple[np.ndarray, np.ndarray, float]:
    """(shots (M,3) mm, seconds (M,), drift) of two fixed SMRs: noise SIGMA·scale, the range
    drifting by ``drift`` mm per hour."""
    rng = np.random.default_rng(seed)
    shots, times = [], []
    start = 0.0
    for (rho, az, el), n in (((3200.0, 0.4, -0.3), 3000), ((5100.0, 2.2, 0.15), 1000)):
        t = start + 2.0 * np.arange(n)  # one shot every 2 s
        r = rho + _ar1(rng, n, scale * SIGMA["range"]) + drift * (t - t[0]) / 3600
        a = az + _ar1(rng, n, scale * SIGMA["azimuth"])
        e = el + _ar1(rng, n, scale * SIGMA["elevation"])
        shots.append(TRACKER + np.column_stack([r * np.cos(e) * np.cos(a),
                                                r * np.cos(e) * np.sin(a), r * np.sin(e)]))
        times.append(t)
        start = t[-1] + 60.0
    return np.vstack(shots), np.concatenate(times), drift


def _write(tmp_path, xyz, seconds):
    t0 = datetime(2025, 2, 12, 16, 0, 0)
    rows = [f"{x:.6f},{y:.6f},{z:.6f},{(t0 + timedelta(seconds=float(s))):%Y-%m-%d %H:%M:%S}"
            for (x, y, z), s in zip(xyz, seconds, strict=True)]
    path = tmp_path / "static.csv"
    path.write_text("\n".join(["X [mm],Y [mm],Z [mm],Time Stamp", *rows]) + "\n")
    return path


def test_noise_matches_the_independent_run(tmp_path):
    xyz, seconds, _ = static_run()
    path = _write(tmp_path, xyz, seconds)
    out = ok(run("noise", path, "--tracker-position", ",".join(map(str, TRACKER)), "--json"))
    got = json.loads(out.stdout)
    assert (got["points"], got["targets"]) == (4000, 2)
    assert got["range"] == pytest.approx(SIGMA["range"], rel=0.25)
    assert got["azimuth"] == pytest.approx(SIGMA["azimuth"] * 1e6, rel=0.25)
    assert got["elevation"] == pytest.approx(SIGMA["elevation"] * 1e6, rel=0.25)
    rms = np.sqrt((SIGMA["azimuth"] ** 2 + SIGMA["elevation"] ** 2) / 2) * 1e6
    assert got["angle"] == pytest.approx(rms, rel=0.25)
    assert 0 < got["drift"]["max"] < 0.05 and got["drift"]["per_hour"] is not None
    assert got["tracker_noise"].startswith("range=")
    text = ok(run("noise", path, "--tracker-position", ",".join(map(str, TRACKER))))
    assert "--tracker-noise range=" in text.stdout


def test_drift_per_hour_of_a_quiet_tracker():
    """With little noise the line fit finds the drift's rate (and its displacement)."""
    xyz, seconds, drift = static_run(scale=0.02, drift=0.03)
    rep = static_noise(xyz, TRACKER, seconds / 3600)
    assert rep.drift_per_hour == pytest.approx(drift, rel=0.1)
    assert rep.drift_max == pytest.approx(drift * 3000 * 2 / 3600 / 2, rel=0.25)


def test_successive_differences_would_underestimate():
    """Why the estimate is about the mean: correlated shots' differences are too small."""
    xyz, _, _ = static_run()
    rep = static_noise(xyz, TRACKER)
    diffs = np.linalg.norm(np.diff(xyz[:3000], axis=0), axis=1).std() / np.sqrt(2)
    assert rep.range == pytest.approx(SIGMA["range"], rel=0.25)
    assert diffs < 0.8 * np.sqrt(rep.range**2 + (3200 * 7e-6) ** 2)


def test_without_time_stamps_no_rate_and_origin_default(tmp_path):
    xyz, _, _ = static_run()
    rep = static_noise(xyz - TRACKER, np.zeros(3))
    assert rep.drift_per_hour is None
    assert rep.range == pytest.approx(SIGMA["range"], rel=0.25)


def test_too_few_shots_is_refused():
    with pytest.raises(PrrucalError, match="shot 10 times or more"):
        static_noise(np.random.default_rng(0).normal(0, 100, (30, 3)) + 3000, np.zeros(3))
