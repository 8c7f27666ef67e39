"""Every reader on the generated corpus (tests/corpus.py): ``noise`` reads each static run
with no option and checks its own result; ``import`` refuses each of them saying what it is;
every option an error message suggests is accepted for that file."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest
from corpus import SMRS, Sample, corpus
from helpers_cli import SAMPLE, error_line, ok, run
from hypothesis import given, settings
from hypothesis import strategies as st

from prrucal.measurement.layout import readings

SAMPLES = {s.name: s for s in corpus()}
STATIC = [s for s in SAMPLES.values() if s.static]


def _write(tmp_path, sample: Sample):
    path = tmp_path / f"{sample.name}.txt"
    path.write_text(sample.text)
    return path


def independent(shots: np.ndarray) -> tuple[float, float]:
    """(range, angle) 1-sigma of a run computed here: each shot's spherical coordinates,
    standard deviation about each SMR's mean (SMRs told apart by their known range),
    pooled; angle the RMS of azimuth (scaled by cos e) and elevation."""
    r = np.linalg.norm(shots, axis=1)
    az, el = np.arctan2(shots[:, 1], shots[:, 0]), np.arcsin(shots[:, 2] / r)
    which = np.argmin(np.abs(r[:, None] - np.array([s[0] for s in SMRS])[None]), axis=1)
    dev = {"r": [], "a": [], "e": []}
    for j in range(len(SMRS)):
        m = which == j
        dev["r"].append(r[m] - r[m].mean())
        dev["a"].append((az[m] - az[m].mean()) * np.cos(el[m].mean()))
        dev["e"].append(el[m] - el[m].mean())
    pooled = {k: np.sqrt(np.sum(np.concatenate(v) ** 2) / (len(shots) - len(SMRS)))
              for k, v in dev.items()}
    return pooled["r"], np.sqrt((pooled["a"] ** 2 + pooled["e"] ** 2) / 2)


@pytest.mark.parametrize("name", [s.name for s in STATIC])
def test_static_runs_read_with_no_option(tmp_path, name):
    sample = SAMPLES[name]
    got = json.loads(ok(run("noise", _write(tmp_path, sample), "--json")).stdout)
    assert (got["points"], got["targets"], got["moving"]) == (len(sample.shots), 3, [])
    rng, angle = independent(sample.shots)
    assert got["range"] == pytest.approx(rng, rel=0.1)
    assert got["angle"] == pytest.approx(angle * 1e6, rel=0.1)
    if sample.seconds >= 60:
        assert got["drift"]["per_hour"] is not None
    else:
        assert got["drift"]["per_hour"] is None


def test_leica_time_stamps_and_per_axis_uncertainty(tmp_path):
    path = _write(tmp_path, SAMPLES["leica-pilot-bad-time"])
    got = json.loads(ok(run("noise", path, "--json")).stdout)
    assert any("time column left out" in n for n in got["notes"])
    found, _ = readings(str(path), SAMPLES["leica-pilot-axis"].text)
    sig = found[0].points.extra[["sx", "sy", "sz"]].to_numpy()
    np.testing.assert_allclose(sig[0], [0.006, 0.0075, 0.0055])
    assert found[0].points.extra["time"][1] == "2025-02-12T16:00:00.500000"


@pytest.mark.parametrize("name", [s.name for s in SAMPLES.values() if not s.static])
def test_not_a_static_run_is_refused(tmp_path, name):
    sample = SAMPLES[name]
    line = error_line(run("noise", _write(tmp_path, sample)))
    assert sample.refuse in line and f"{sample.name}.txt" in line


SUGGESTED = re.compile(r"(?:use|give|\[)\s*`?((?:--[a-z][a-z-]*(?: [^\s\]`;)-][^\s\]`;)]*)?\s*)+)")


def suggestions(line: str) -> list[list[str]]:
    """The options an error line suggests, each as argv words (placeholders left out)."""
    out = []
    for m in SUGGESTED.finditer(line):
        words = m[1].split()
        if not any(w.isupper() and len(w) > 1 and "," in w for w in words):  # X,Y,Z
            out.append(words)
    return out


@pytest.mark.parametrize("name", sorted(SAMPLES))
def test_every_reader_and_every_suggestion(tmp_path, name):
    """import refuses every sample (none is a campaign) naming the file; noise reads the
    static ones; an option any error suggests is accepted (no exit 2, no complaint about
    that option), and `prrucal noise FILE` where import says to use it."""
    path = _write(tmp_path, SAMPLES[name])
    sp = tmp_path / "sp.csv"
    sp.write_text("pose_id,d1,d2,d3\nP01,100,100,100\n")
    base = ["import", path, "--setpoints", sp, "--robot", SAMPLE, "-o", tmp_path / "m.csv"]
    line = error_line(run(*base))
    assert str(path) in line
    if SAMPLES[name].static:
        assert "this looks like a static run" in line and f"`prrucal noise {path}`" in line
        ok(run("noise", path))
    for cmd, first in ((base, line), (["noise", path], None)):
        first = first or (run(*cmd).stderr.strip().splitlines() or [""])[-1]
        for words in suggestions(first):
            result = run(*cmd, *words)
            assert result.exit_code in (0, 1), (words, result.stderr)
            assert not any(f"{w}" in result.stderr and "must" in result.stderr
                           for w in words if w.startswith("--")), (words, result.stderr)


@settings(max_examples=40, deadline=None)
@given(style=st.sampled_from(["cgp", "gp", "p"]), restart=st.booleans(),
       sep=st.sampled_from([",", " ", ", ", ";"]), n=st.integers(3, 30),
       seed=st.integers(0, 2**16))
def test_no_reading_puts_a_point_number_into_a_coordinate(style, restart, sep, n, seed):
    """SA's numbered points in every name style (running or restarting per group, any
    separator): no reading of the file has the point numbers as X, Y or Z."""
    rng = np.random.default_rng(seed)
    xyz = rng.uniform(-3000, 3000, (n, 3)).round(4)
    numbers = [(k % 3) + 1 if restart else k + 1 for k in range(n)]
    lines = []
    for k, (num, p) in enumerate(zip(numbers, xyz, strict=True)):
        names = {"cgp": ["C1", f"G{k // 3}", str(num)], "gp": [f"G{k // 3}", str(num)],
                 "p": [str(num)]}[style]
        lines.append(sep.join([*names, *(f"{v:.4f}" for v in p)]))
    found, _ = readings("f.txt", "\n".join(lines) + "\n")
    for r in found:
        for axis in range(3):
            assert not np.array_equal(r.points.xyz[:, axis], np.array(numbers, float)), r.label
        assert r.targets is None or not any(re.fullmatch(r"\d+", str(t)) and "." in str(p)
                                            for p, t in zip(r.poses, r.targets, strict=True))


def test_point_numbers_alone_are_not_a_coordinate(tmp_path):
    """Three numbers a line, the first counting 1, 2, 3…: no reading, and no option offered."""
    path = tmp_path / "n.txt"
    path.write_text("".join(f"{k},{1000 + k * 0.37:.4f},{-20 - k * 0.11:.4f}\n"
                            for k in range(1, 30)))
    line = error_line(run("noise", path))
    assert "X would be a column of consecutive integers" in line and "--" not in line


def test_a_moving_smr_beside_fixed_ones_is_left_out():
    """Two fixed SMRs and one carried 1 mm along a line: two fixed targets, one moving."""
    from corpus import spherical

    from prrucal.measurement.static import static_noise

    rng = np.random.default_rng(8)
    fixed = spherical(rng, 300, SMRS[:2])
    line = np.linspace(0, 1, 300)[:, None] * np.array([0.8, 0.6, 0.0])
    carried = spherical(rng, 300, SMRS[2:]) + line
    rep = static_noise(np.vstack([fixed, carried]), np.zeros(3))
    assert (rep.targets, rep.points, len(rep.moving)) == (2, 600, 1)
    assert "moved" in rep.moving[0]


def test_a_number_is_never_split_at_its_decimal_point():
    """A single name that is a number (``12.5``) gives no pose and target (not P12, T5);
    ``P12.T5`` still splits."""
    from prrucal.measurement.layout import map_names

    with pytest.raises(Exception, match="no pose part"):
        map_names([("12.5",)], [1], "f.txt", None, [1])
    assert map_names([("P12.T5",)], [1], "f.txt", None, [1]) == (["P12"], ["T5"])
