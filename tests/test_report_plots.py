"""The report's figures hold what they are given: every pose, point, bar and label, placed
by its value (parsed from the SVG that matplotlib writes, text kept as text)."""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET

import numpy as np
import pytest

pytest.importorskip("matplotlib")
from prrucal.deliver import report_plots as rp

SVG = "{http://www.w3.org/2000/svg}"
XLINK = "{http://www.w3.org/1999/xlink}"


def panels(svg: str) -> list[ET.Element]:
    """The figure's axes groups, in drawing order (an inset colour bar is its own)."""
    return [g for g in ET.fromstring(svg).iter(f"{SVG}g") if g.get("id", "").startswith("axes_")]


def own(axes: ET.Element, tag: str) -> list[ET.Element]:
    """``tag`` elements of one axes group, not of the axes nested in it."""
    out = []
    for child in axes:
        if child.tag == f"{SVG}g" and child.get("id", "").startswith("axes_"):
            continue
        out += [e for e in child.iter(f"{SVG}{tag}")] + ([child] if child.tag == f"{SVG}{tag}"
                                                         else [])
    return out


def texts(axes: ET.Element) -> list[str]:
    return [t.text or "" for t in own(axes, "text")]


def shapes(axes: ET.Element, colour: str) -> list[np.ndarray]:
    """(n, 2) x, y of the markers filled with ``colour``, one array per marker shape."""
    out: dict[str, list[tuple[float, float]]] = {}
    for u in own(axes, "use"):
        if f"fill: {colour}" in (u.get("style") or ""):
            out.setdefault(u.get(f"{XLINK}href"), []).append((float(u.get("x")),
                                                              float(u.get("y"))))
    return [np.array(v) for v in out.values()]


def markers(axes: ET.Element, colour: str) -> list[tuple[float, float]]:
    """(x, y) of the markers of ``colour`` of the shape drawn most often (a legend's sample
    is the last)."""
    return [tuple(p) for p in max(shapes(axes, colour), key=len, default=[])]


def label_x(axes: ET.Element, text: str) -> float:
    """x of a rotated text's anchor (``translate(x y) rotate(-90)``)."""
    t = next(t for t in own(axes, "text") if t.text == text)
    return float(re.match(r"translate\(([-0-9.e]+)", t.get("transform")).group(1))


def pose_groups() -> list[dict]:
    rng = np.random.default_rng(3)
    ids = [[f"C{i:03d}" for i in range(1, 41)], [f"V{i:03d}" for i in range(1, 21)]]
    out = []
    for title, pose_ids in zip(("calibration poses", "held-out poses"), ids):
        before = rng.uniform(0.15, 0.4, len(pose_ids))
        after = rng.uniform(0.008, 0.035, len(pose_ids))
        after[3] = np.nan  # a pose the calibrated model did not reach: no point
        out.append({"title": title, "pose_ids": pose_ids, "before": before, "after": after,
                    "rms_before": 0.26, "rms_after": 0.019})
    return out


def test_pose_residuals_draw_every_pose_under_its_id_on_a_log_scale():
    groups = pose_groups()
    svg = rp.pose_residuals(groups)
    axes = panels(svg)
    assert len(axes) == 2
    for ax, g in zip(axes, groups):
        words = texts(ax)
        assert g["title"] in words and "pose" in words and "3-D error (mm)" in words
        assert {"nominal model", "calibrated model", "RMS 0.2600 mm", "RMS 0.0190 mm"} <= set(
            words)
        assert {"10⁻²", "10⁻¹"} <= set(words)  # decades, as plain text
        for key, colour in (("before", rp.BEFORE), ("after", rp.AFTER)):
            drawn = markers(ax, colour)[:-1]  # the last is the legend's sample
            shown = np.isfinite(g[key])
            assert len(drawn) == shown.sum(), key
            x, y = np.array(drawn).T
            # y is linear in log10(error) (downwards), x in the pose index
            a = np.polyfit(np.log10(g[key][shown]), y, 1)
            assert a[0] < 0 and np.allclose(np.polyval(a, np.log10(g[key][shown])), y,
                                            atol=0.01)
            assert np.allclose(np.diff(np.polyfit(np.flatnonzero(shown), x, 1, full=True)[1]),
                               0) and np.all(np.diff(x) > 0)
        before = markers(ax, rp.BEFORE)[:-1]
        for i, pose in enumerate(g["pose_ids"]):  # every id, under its pose's point
            assert abs(label_x(ax, pose) - before[i][0]) < 3, pose


def test_a_narrow_log_range_still_shows_two_decades():
    svg = rp.pose_residuals([{"title": "all poses", "pose_ids": ["P1", "P2"], "before": None,
                              "after": np.array([0.020, 0.021]), "rms_before": None,
                              "rms_after": 0.0205}])
    decades = [t for t in texts(panels(svg)[0]) if t.startswith("10")]
    assert len(decades) >= 2, decades
    assert "nominal model" not in texts(panels(svg)[0])


def test_histograms_draw_each_group_in_each_model():
    rng = np.random.default_rng(4)
    groups = [{"title": "calibration poses", "before": rng.uniform(0, 0.4, 100),
               "after": rng.uniform(0, 0.04, 100)},
              {"title": "held-out poses", "before": rng.uniform(0, 0.4, 40),
               "after": rng.uniform(0, 0.04, 40)}]
    axes = panels(rp.histograms(groups))
    assert len(axes) == 2
    for ax, name in zip(axes, ("nominal model", "calibrated model")):
        words = texts(ax)
        assert {name, "calibration poses", "held-out poses", "points (count)",
                "3-D error of a target point (mm)"} <= set(words)
        fills = [p.get("style") or "" for p in own(ax, "path")]
        for colour in rp.GROUP_COLOURS[:2]:  # one filled outline per group, and its legend
            assert sum(f"fill: {colour}" in s for s in fills) == 2, colour


def test_workspace_colours_every_pose_with_a_scale_beside_each_panel():
    z, tilt = np.array([360.0, 380.0, 400.0, 440.0]), np.array([0.0, 5.0, 12.0, 20.0])
    svg = rp.workspace(z, tilt, np.array([0.2, 0.3, 0.25, 0.35]),
                       np.array([0.01, 0.02, 0.015, 0.03]), "held-out poses")
    axes = panels(svg)
    assert len(axes) == 4  # two panels, each with its colour bar
    words = [texts(ax) for ax in axes]
    for name in ("nominal model", "calibrated model"):
        ax = next(a for a, w in zip(axes, words) if f"held-out poses: {name}" in w)
        assert {"z (mm)", "tilt of the platform (deg)"} <= set(texts(ax))
        assert len([u for u in own(ax, "use") if "fill: #" in u.get("style", "")]) == len(z)
    assert sum("3-D error (mm)" in w for w in words) == 2


def test_parameters_draw_each_identified_row_with_its_bar():
    rows = [{"label": "L1.B.z", "angle": False, "value": -0.41, "sigma": 0.01},
            {"label": "L2.B.z", "angle": False, "value": 0.25, "sigma": 0.02},
            {"label": "L3.B.z", "angle": False, "value": -0.15, "sigma": 0.04},
            {"label": "L2.P.alpha", "angle": True, "value": -1.1, "sigma": 0.05}]
    axes = panels(rp.parameters(rows))
    assert len(axes) == 2
    for ax, group, unit in ((axes[0], rows[:3], "mm"), (axes[1], rows[3:], "mrad")):
        words = texts(ax)
        assert {r["label"] for r in group} <= set(words)
        assert f"identified {'angles' if unit == 'mrad' else 'lengths'} ({unit})" in words
        assert f"deviation from nominal ({unit}), bars ±2σ" in words
        points, caps = sorted(shapes(ax, rp.AFTER), key=len)
        assert len(points) == len(group) and len(caps) == 2 * len(group)
        value, sigma = (np.array([r[k] for r in group]) for k in ("value", "sigma"))
        order = np.argsort(points[:, 1])  # top to bottom: the rows in their order
        assert np.array_equal(order, np.arange(len(group)))
        ends = np.array([np.sort(caps[np.isclose(caps[:, 1], y), 0]) for y in points[:, 1]])
        assert np.allclose(ends.mean(axis=1), points[:, 0], atol=0.01)  # centred on the value
        per_unit = (ends[:, 1] - ends[:, 0]) / (4 * sigma)  # ±2σ, on the panel's one scale
        assert np.allclose(per_unit, per_unit[0], rtol=1e-4)
        assert np.allclose(points[:, 0] - points[0, 0], per_unit[0] * (value - value[0]),
                           atol=0.01)
