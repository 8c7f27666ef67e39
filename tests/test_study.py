"""The Monte Carlo study: one trial's rows and what they must show."""

from __future__ import annotations

import pytest

from prrucal import study


def test_one_trial(sample_robot):
    rows = study.run_trial(sample_robot, study.StudyConfig(poses=30), trial=0)
    assert [(r["machine"], r["model"]) for r in rows] == [
        (m, k) for m in study.MACHINES for k in ("complete", "u-ignored")]
    for r in rows:
        # calibration removes most of the error; what is left is noise-level (σ = 0.01 mm)
        assert r["after"] < 0.05 * r["before"]
        assert r["after"] < 0.02
    # the two machines differ only by the U defects, which matter little before calibration
    with_u, perfect = rows[0]["before"], rows[2]["before"]
    assert with_u == pytest.approx(perfect, rel=0.02)


def test_summary_has_mean_and_spread(sample_robot):
    trials = study.run_study(sample_robot, study.StudyConfig(trials=2, poses=30))
    summary = study.summarise(trials)
    assert len(summary) == 4
    assert (summary["trials"] == 2).all()
    assert (summary["improvement_mean"] > 90).all()
    assert summary[["before_std", "after_std"]].notna().all().all()
