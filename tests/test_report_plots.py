"""The report's figures hold what they are given: every pose, point, bar and label, placed
by its value. Positions are checked against each axis's own ticks, parsed from the SVG (the
tick marks' positions and the numbers their labels say), never against the drawing code."""

from __future__ import annotations

import math
import re
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from prrucal.deliver import report_plots as rp
from prrucal.deliver import svg

NS = "{http://www.w3.org/2000/svg}"
EXPONENT = str.maketrans("⁻⁰¹²³⁴⁵⁶⁷⁸⁹", "-0123456789")

# ---------------------------------------------------------------- reading the SVG


def root(text: str) -> ET.Element:
    """The parsed figure (it must be well-formed XML), with its size in pt and a viewBox."""
    el = ET.fromstring(text)
    assert el.tag == f"{NS}svg"
    w, h = (float(el.get(k).removesuffix("pt")) for k in ("width", "height"))
    assert el.get("width").endswith("pt") and el.get("viewBox") == f"0 0 {w:.2f} {h:.2f}"
    return el


def panels(text: str, colorbar: bool | None = False) -> list[ET.Element]:
    """The figure's panels in drawing order: plots (``colorbar`` False), colour bars (True),
    or all (None)."""
    out = [g for g in root(text) if g.tag == f"{NS}g" and "panel" in g.get("class", "").split()]
    return [g for g in out if colorbar is None
            or ("colorbar" in g.get("class", "").split()) == colorbar]


def of_class(el: ET.Element, tag: str, cls: str) -> list[ET.Element]:
    return [e for e in el.iter(f"{NS}{tag}") if cls in (e.get("class") or "").split()]


def texts(el: ET.Element) -> list[str]:
    return [t.text or "" for t in el.iter(f"{NS}text")]


def frame(panel: ET.Element) -> tuple[float, float, float, float]:
    """left, top, right, bottom of the panel's frame."""
    (r,) = of_class(panel, "rect", "frame")
    x, y, w, h = (float(r.get(k)) for k in ("x", "y", "width", "height"))
    return x, y, x + w, y + h


def number(label: str) -> float:
    """The value a tick label says: ``−0.2``, ``10⁻²``."""
    if label.startswith("10") and len(label) > 2 and label[2] in "⁻⁰¹²³⁴⁵⁶⁷⁸⁹":
        return 10.0 ** int(label[2:].translate(EXPONENT))
    return float(label.replace("\u2212", "-"))


def tick_marks(panel: ET.Element, axis: str, minor: bool = False) -> np.ndarray:
    """Positions of the major (3.5 pt) or minor (2 pt) tick marks of the x or y axis."""
    out = []
    for p in of_class(panel, "path", "ticks"):
        for a, b, d, n in re.findall(r"M([-\d.]+) ([-\d.]+)([hv])([-\d.]+)", p.get("d")):
            if (d == "v") == (axis == "x") and math.isclose(abs(float(n)), 2 if minor else 3.5):
                out.append(float(a) if axis == "x" else float(b))
    return np.array(out)


def scale(panel: ET.Element, axis: str, log: bool = False) -> tuple[np.ndarray, list[str]]:
    """(slope, offset) of pixel = slope·value + offset (value in log10 on a log axis), fitted
    to the axis's labelled tick marks; and the labels. Each label is at its mark."""
    labels = of_class(panel, "text", f"{axis}tick")
    marks = tick_marks(panel, axis)
    assert len(labels) == len(marks) >= 2, (axis, len(labels), len(marks))
    anchor = np.array([float(t.get("x" if axis == "x" else "y")) for t in labels])
    assert np.all(np.abs(anchor - marks) < 3)  # the label beside its mark
    values = np.array([number(t.text) for t in labels])
    fit, residual = np.polyfit(np.log10(values) if log else values, marks, 1, full=True)[:2]
    assert not residual.size or residual[0] < 1e-3  # the ticks are evenly spread
    return fit, [t.text for t in labels]


def place(fit: np.ndarray, values: np.ndarray, log: bool = False) -> np.ndarray:
    return np.polyval(fit, np.log10(values) if log else values)


def markers(panel: ET.Element, colour: str | None = None) -> np.ndarray:
    """(n, 2) centres of the panel's data markers (not the legend's samples) of ``colour``
    (the group's fill, or each marker's own)."""
    out = []
    for g in of_class(panel, "g", "markers"):
        for m in g:
            fill = m.get("fill") or g.get("fill")
            if colour is not None and fill != colour:
                continue
            if m.tag == f"{NS}circle":
                out.append((float(m.get("cx")), float(m.get("cy"))))
            else:
                out.append((float(m.get("x")) + float(m.get("width")) / 2,
                            float(m.get("y")) + float(m.get("height")) / 2))
    return np.array(out).reshape(-1, 2)


def marker_fills(panel: ET.Element) -> list[str]:
    return [m.get("fill") or g.get("fill") for g in of_class(panel, "g", "markers") for m in g]


def legend_box(panel: ET.Element) -> tuple[float, float, float, float]:
    (g,) = of_class(panel, "g", "legend")
    r = g.find(f"{NS}rect")
    x, y, w, h = (float(r.get(k)) for k in ("x", "y", "width", "height"))
    return x, y, x + w, y + h


def inside(points: np.ndarray, box: tuple[float, float, float, float], pad: float = 0.0
           ) -> np.ndarray:
    left, top, right, bottom = box
    return ((points[:, 0] > left - pad) & (points[:, 0] < right + pad)
            & (points[:, 1] > top - pad) & (points[:, 1] < bottom + pad))


def rotated_x(t: ET.Element) -> float:
    """x of a text turned to read upwards (``rotate(-90 x y)`` about its anchor)."""
    m = re.fullmatch(r"rotate\(-90 ([-\d.]+) ([-\d.]+)\)", t.get("transform") or "")
    assert m, t.get("transform")
    return float(m.group(1))


# ---------------------------------------------------------------- residuals per pose


def pose_groups(ids: list[list[str]] | None = None) -> list[dict]:
    rng = np.random.default_rng(3)
    ids = ids or [[f"C{i:03d}" for i in range(1, 41)], [f"V{i:03d}" for i in range(1, 21)]]
    out = []
    for title, pose_ids in zip(("calibration poses", "held-out poses"), ids):
        before = rng.uniform(0.15, 0.4, len(pose_ids))
        after = rng.uniform(0.008, 0.035, len(pose_ids))
        after[3] = np.nan  # a pose the calibrated model did not reach: no point
        out.append({"title": title, "pose_ids": pose_ids, "before": before, "after": after,
                    "rms_before": 0.26, "rms_after": 0.019})
    return out


def check_pose_panel(ax: ET.Element, g: dict) -> None:
    words = texts(ax)
    assert g["title"] in words and "pose" in words and "3-D error (mm)" in words
    assert {"nominal model", "calibrated model", "RMS 0.2600 mm", "RMS 0.0190 mm"} <= set(words)
    fit, labels = scale(ax, "y", log=True)
    assert {"10⁻²", "10⁻¹"} <= set(labels)  # decades, as plain text
    assert fit[0] < 0  # up the page as the error grows
    minor = tick_marks(ax, "y", minor=True)  # 2…9 × each decade, between the decades
    left, top, right, bottom = frame(ax)
    assert len(minor) >= 8 and np.all((minor >= top - 0.01) & (minor <= bottom + 0.01))
    index = {}
    for key, colour in (("before", rp.BEFORE), ("after", rp.AFTER)):
        drawn = markers(ax, colour)
        shown = np.isfinite(g[key])
        assert len(drawn) == shown.sum(), key  # NaN: no marker
        assert np.allclose(drawn[:, 1], place(fit, g[key][shown], log=True), atol=0.02)
        # x linear in the pose index, left to right, the NaN pose's place left empty
        a, res = np.polyfit(np.flatnonzero(shown), drawn[:, 0], 1, full=True)[:2]
        assert a[0] > 0 and res[0] < 1e-3
        assert inside(drawn, frame(ax)).all()
        assert not inside(drawn, legend_box(ax), pad=2).any()  # the legend covers no point
        index[key] = drawn[:, 0]
        rule = [r for r in of_class(ax, "line", "rule") if r.get("stroke") == colour]
        assert len(rule) == 1 and rule[0].get("stroke-dasharray")  # dashed RMS line
        y = place(fit, np.array([g[f"rms_{key}"]]), log=True)[0]
        assert float(rule[0].get("y1")) == float(rule[0].get("y2")) == pytest.approx(y, abs=0.02)
        assert float(rule[0].get("x1")) == pytest.approx(left)
        assert float(rule[0].get("x2")) == pytest.approx(right)
    ids = {t.text: t for t in of_class(ax, "text", "xtick")}
    assert len(ids) == len(g["pose_ids"])
    spacing = np.diff(index["before"]).min()
    for i, pose in enumerate(g["pose_ids"]):  # every id, under its own pose's point
        t = ids[str(pose)]
        nearest = np.argmin(np.abs(index["before"] - rotated_x(t)))
        assert nearest == i and abs(rotated_x(t) - index["before"][i]) < spacing / 3, pose
        assert t.get("text-anchor") == "end" and float(t.get("y")) > bottom  # reads upwards
    # the axis label below the longest id (estimated at 0.62 em a character, the widest)
    pose = next(t for t in of_class(ax, "text", "xlabel") if t.text == "pose")
    longest = max(len(str(p)) for p in g["pose_ids"])
    assert float(pose.get("y")) > bottom + 0.5 * 6 * longest


def test_pose_residuals_draw_every_pose_under_its_id_on_a_log_scale():
    groups = pose_groups()
    axes = panels(rp.pose_residuals(groups))
    assert len(axes) == 2
    for ax, g in zip(axes, groups):
        check_pose_panel(ax, g)
    assert frame(axes[1])[1] > frame(axes[0])[3] + 40  # room for the first panel's ids


def test_long_pose_ids_get_room_below_their_panel():
    ids = [[f"calibration-pose-{i:04d}" for i in range(40)],
           [f"held-out-pose-{i:04d}" for i in range(20)]]
    groups = pose_groups(ids)
    text = rp.pose_residuals(groups)
    axes = panels(text)
    for ax, g in zip(axes, groups):
        check_pose_panel(ax, g)
    # the first panel's ids and axis label end above the second panel's title
    label = next(t for t in of_class(axes[0], "text", "xlabel") if t.text == "pose")
    title = next(t for t in of_class(axes[1], "text", "title"))
    assert float(label.get("y")) + 8 < float(title.get("y")) - 9
    height = float(root(text).get("height").removesuffix("pt"))
    last = next(t for t in of_class(axes[1], "text", "xlabel") if t.text == "pose")
    assert float(last.get("y")) + 8 <= height  # nor clipped at the figure's bottom


def test_many_poses_label_every_other_pose():
    ids = [f"P{i:03d}" for i in range(70)]
    g = {"title": "all poses", "pose_ids": ids, "before": np.linspace(0.1, 0.3, 70),
         "after": None, "rms_before": 0.2, "rms_after": None}
    ax = panels(rp.pose_residuals([g]))[0]
    drawn = markers(ax, rp.BEFORE)
    assert len(drawn) == 70 and not len(markers(ax, rp.AFTER))
    shown = {t.text: rotated_x(t) for t in of_class(ax, "text", "xtick")}
    assert sorted(shown) == ids[::2]
    for i in range(0, 70, 2):
        assert abs(shown[ids[i]] - drawn[i, 0]) < np.diff(drawn[:, 0]).min() / 3


def test_a_narrow_log_range_still_shows_two_decades():
    ax = panels(rp.pose_residuals([{"title": "all poses", "pose_ids": ["P1", "P2"],
                                    "before": None, "after": np.array([0.020, 0.021]),
                                    "rms_before": None, "rms_after": 0.0205}]))[0]
    fit, labels = scale(ax, "y", log=True)
    assert len(labels) >= 2, labels
    assert "nominal model" not in texts(ax)
    assert np.allclose(markers(ax, rp.AFTER)[:, 1], place(fit, np.array([0.020, 0.021]), True),
                       atol=0.02)


def test_text_from_users_files_is_escaped():
    """Pose ids and titles come from users' files: markup characters stay text."""
    odd = ["<b>&amp;", 'a"b', "x & y", "C\x01D"]
    g = {"title": "poses <&> 'q'", "pose_ids": odd, "before": np.array([0.1, 0.2, 0.3, 0.2]),
         "after": np.array([0.01, 0.02, 0.03, 0.02]), "rms_before": 0.2, "rms_after": 0.02}
    text = rp.pose_residuals([g])
    ax = panels(text)[0]  # parses: well-formed
    words = texts(ax)
    assert "poses <&> 'q'" in words and {"<b>&amp;", 'a"b', "x & y", "C\ufffdD"} <= set(words)
    assert "<b>" not in text
    ws = panels(rp.workspace(np.array([380.0, 420.0]), np.array([2.0, 9.0]), None,
                             np.array([0.01, 0.02]), "</svg> & more"))[0]
    assert "</svg> & more: calibrated model" in texts(ws)


def test_the_same_input_gives_the_same_bytes():
    assert rp.pose_residuals(pose_groups()) == rp.pose_residuals(pose_groups())
    assert " id=" not in rp.pose_residuals(pose_groups())  # ids would clash in one page


# ---------------------------------------------------------------- histograms


def test_histograms_draw_each_group_in_each_model():
    rng = np.random.default_rng(8)
    groups = [{"title": "calibration poses", "before": rng.uniform(0, 0.4, 100),
               "after": rng.uniform(0, 0.04, 100)},
              {"title": "held-out poses", "before": rng.uniform(0, 0.4, 40),
               "after": rng.uniform(0, 0.04, 40)}]
    axes = panels(rp.histograms(groups))
    assert len(axes) == 2
    for ax, key, name in zip(axes, ("before", "after"), ("nominal model", "calibrated model")):
        words = texts(ax)
        assert {name, "calibration poses", "held-out poses", "points (count)",
                "3-D error of a target point (mm)"} <= set(words)
        xfit, _ = scale(ax, "x")
        yfit, ylabels = scale(ax, "y")
        assert number(ylabels[0]) == 0 and yfit[0] < 0
        outlines = of_class(ax, "polygon", "steps")
        assert [p.get("fill") for p in outlines] == list(rp.GROUP_COLOURS[:2])
        for g, p in zip(groups, outlines):
            assert 0 < float(p.get("fill-opacity")) < 1  # the other group shows through
            xy = np.array([[float(v) for v in pt.split(",")] for pt in p.get("points").split()])
            x = (xy[:, 0] - xfit[1]) / xfit[0]  # back to mm and counts by the axes' ticks
            y = (xy[:, 1] - yfit[1]) / yfit[0]
            tol = 0.011 / abs(xfit[0])  # 0.01 pt, the coordinates' rounding, in mm
            edges = np.unique(np.round(x / tol)) * tol
            edges = edges[np.concatenate([[True], np.diff(edges) > 2 * tol])]
            assert np.allclose(np.diff(edges), np.diff(edges)[0], atol=2 * tol)  # equal bins
            assert edges[0] <= g[key].min() and edges[-1] >= g[key].max()
            # (no point within the rounding of an inner edge: the counts below are unambiguous)
            assert np.abs(g[key][:, None] - edges[1:-1]).min() > 2 * tol
            # the outline's runs left to right are the bins' tops: each its count of points
            runs = [(x[k], x[k + 1], y[k]) for k in range(len(x) - 1)
                    if abs(y[k] - y[k + 1]) < 1e-6 and x[k + 1] > x[k]]
            assert np.allclose([r[:2] for r in runs], np.column_stack([edges[:-1], edges[1:]]),
                               atol=2 * tol)
            counts = np.histogram(g[key], bins=edges)[0]
            assert np.allclose([r[2] for r in runs], counts, atol=0.01), (g["title"], key)
            # and its area (shoelace, in mm × points) is the number of points × bin width
            area = 0.5 * abs(np.dot(x, np.roll(y, 1)) - np.dot(y, np.roll(x, 1)))
            assert area == pytest.approx(len(g[key]) * np.diff(edges)[0], rel=1e-3)


def test_a_model_without_points_leaves_its_panel_out():
    g = [{"title": "all poses", "before": None, "after": np.array([0.01, 0.02, 0.02])}]
    (ax,) = panels(rp.histograms(g))
    assert "calibrated model" in texts(ax) and "nominal model" not in texts(ax)


# ---------------------------------------------------------------- workspace


def test_workspace_colours_every_pose_with_a_scale_beside_each_panel():
    z, tilt = np.array([360.0, 380.0, 400.0, 440.0, 420.0]), np.array([0.0, 5.0, 12.0, 20, 3])
    errors = {"nominal model": np.array([0.2, 0.3, 0.25, 0.35, 0.31]),
              "calibrated model": np.array([0.01, 0.02, 0.015, 0.03, 0.012])}
    text = rp.workspace(z, tilt, errors["nominal model"], errors["calibrated model"],
                        "held-out poses")
    plots, bars = panels(text), panels(text, colorbar=True)
    assert len(plots) == len(bars) == 2  # two panels, each with its colour bar
    for ax, bar, (name, e) in zip(plots, bars, errors.items()):
        assert {f"held-out poses: {name}", "z (mm)", "tilt of the platform (deg)"} <= set(
            texts(ax))
        assert "3-D error (mm)" in texts(bar)
        assert frame(bar)[0] > frame(ax)[2]  # beside its panel, on the right
        drawn = markers(ax)
        assert len(drawn) == len(z)
        assert np.allclose(drawn[:, 0], place(scale(ax, "x")[0], tilt), atol=0.02)
        assert np.allclose(drawn[:, 1], place(scale(ax, "y")[0], z), atol=0.02)
        # the bar spans the panel's errors, from the first viridis colour to the last
        fit, _ = scale(bar, "y")
        _, top, _, bottom = frame(bar)
        assert (bottom - fit[1]) / fit[0] == pytest.approx(e.min(), abs=1e-4 * np.ptp(e))
        assert (top - fit[1]) / fit[0] == pytest.approx(e.max(), abs=1e-4 * np.ptp(e))
        fills = marker_fills(ax)
        assert fills[int(np.argmin(e))] == "#440154" and fills[int(np.argmax(e))] == "#fde725"
        green = [int(c[3:5], 16) for c in fills]  # viridis grows greener with the value
        assert np.array_equal(np.argsort(green), np.argsort(e))
        cells = sorted(of_class(bar, "g", "gradient")[0], key=lambda r: -float(r.get("y")))
        assert len({r.get("fill") for r in cells}) > 30  # a smooth scale, bottom to top
        for cell, end in ((cells[0], "#440154"), (cells[-1], "#fde725")):
            rgb, want = (np.array([int(c[i:i + 2], 16) for i in (1, 3, 5)]) for c in
                         (cell.get("fill"), end))
            assert np.abs(rgb - want).max() <= 8


def test_workspace_without_nominal_errors_has_one_panel():
    text = rp.workspace(np.array([380.0, 420.0]), np.array([2.0, 9.0]), None,
                        np.array([0.01, 0.02]), "held-out poses")
    assert len(panels(text)) == len(panels(text, colorbar=True)) == 1


def test_a_pose_without_an_error_is_an_open_circle_and_equal_errors_a_sensible_bar():
    z, tilt = np.array([380.0, 400.0, 420.0]), np.array([2.0, 5.0, 9.0])
    text = rp.workspace(z, tilt, None, np.array([0.01, np.nan, 0.01]), "held-out poses")
    (ax,), (bar,) = panels(text), panels(text, colorbar=True)
    assert len(markers(ax)) == 3 and marker_fills(ax)[1] == "#ffffff"
    fit, _ = scale(bar, "y")
    _, top, _, bottom = frame(bar)
    lo, hi = ((b - fit[1]) / fit[0] for b in (bottom, top))
    assert 0 < lo < 0.01 < hi < 0.011  # around the one value, no negative error
    assert marker_fills(ax)[0] == marker_fills(ax)[2] == "#21918c"  # viridis(0.5)


def test_a_model_with_no_point_gets_no_legend_entry():
    g = {"title": "t", "pose_ids": ["A", "B"], "before": np.array([0.1, 0.2]),
         "after": np.full(2, np.nan), "rms_before": 0.15, "rms_after": None}
    (ax,) = panels(rp.pose_residuals([g]))
    assert "calibrated model" not in texts(ax) and not len(markers(ax, rp.AFTER))


# ---------------------------------------------------------------- parameters


def test_parameters_draw_each_identified_row_with_its_bar():
    rows = [{"label": "L1.B.z", "angle": False, "value": -0.41, "sigma": 0.01},
            {"label": "L2.B.z", "angle": False, "value": 0.25, "sigma": 0.02},
            {"label": "L3.B.z", "angle": False, "value": -0.15, "sigma": 0.04},
            {"label": "L2.P.alpha", "angle": True, "value": -1.1, "sigma": 0.05}]
    axes = panels(rp.parameters(rows))
    assert len(axes) == 2
    for ax, group, unit in ((axes[0], rows[:3], "mm"), (axes[1], rows[3:], "mrad")):
        words = texts(ax)
        assert f"identified {'angles' if unit == 'mrad' else 'lengths'} ({unit})" in words
        assert f"deviation from nominal ({unit}), bars ±2σ" in words
        fit, labels = scale(ax, "x")
        assert "0" in labels or "0.0" in labels
        value, sigma = (np.array([r[k] for r in group]) for k in ("value", "sigma"))
        points = markers(ax, rp.AFTER)
        assert len(points) == len(group)
        assert np.allclose(points[:, 0], place(fit, value), atol=0.02)
        assert np.all(np.diff(points[:, 1]) > 0)  # top to bottom: the rows in their order
        bars = of_class(ax, "g", "errorbar")
        assert len(bars) == len(group)
        for bar, (px, py), v, s in zip(bars, points, value, sigma):
            line, *caps = [[float(e.get(k)) for k in ("x1", "y1", "x2", "y2")] for e in bar]
            assert line[1] == line[3] == pytest.approx(py, abs=0.02)  # through the point
            assert (line[0] + line[2]) / 2 == pytest.approx(px, abs=0.02)  # centred on it
            assert np.allclose(place(fit, np.array([v - 2 * s, v + 2 * s])),
                               [line[0], line[2]], atol=0.02)  # ±2σ, on the panel's scale
            assert [c[0] for c in caps] == [line[0], line[2]] and all(
                c[1] < py < c[3] for c in caps)
        names = of_class(ax, "text", "ytick")
        assert [t.text for t in names] == [r["label"] for r in group]
        left = frame(ax)[0]
        for t, (_, py) in zip(names, points):  # every name at its bar, left of the panel
            assert abs(float(t.get("y")) - py) < 3 and float(t.get("x")) < left
            assert t.get("text-anchor") == "end"


def test_long_parameter_names_fit_left_of_their_panel():
    rows = [{"label": f"L1.a_rather_long_parameter_name_{i}", "angle": False, "value": 0.1 * i,
             "sigma": 0.01} for i in range(3)]
    (ax,) = panels(rp.parameters(rows))
    longest = max(svg.text_width(r["label"], 6.5) for r in rows)
    assert frame(ax)[0] - 7 - longest > 0  # the names start inside the figure


# ---------------------------------------------------------------- the toolkit


@pytest.mark.parametrize("lo, hi, most", [(0, 1, 5), (-0.47, 0.47, 4), (0.0, 14.7, 6),
                                          (357, 444, 5), (1e-3, 2.2e-3, 5), (-3e4, 1e5, 7),
                                          (0.183, 0.379, 6)])
def test_nice_ticks_are_1_2_5_steps_within_the_range(lo, hi, most):
    ticks = svg.nice_ticks(lo, hi, most)
    step = np.diff(ticks)
    assert np.allclose(step, step[0])
    mantissa = step[0] / 10.0 ** math.floor(math.log10(step[0]) + 1e-9)
    assert min(abs(mantissa - m) for m in (1, 2, 5)) < 1e-6
    assert 3 <= len(ticks) <= most + 1
    assert ticks[0] >= lo - 1e-9 * abs(lo) and ticks[-1] <= hi + 1e-9 * abs(hi)
    assert np.allclose(ticks / step[0], np.round(ticks / step[0]))  # multiples of the step
    assert ticks[0] - step[0] < lo and ticks[-1] + step[0] > hi  # none left out


def test_nice_step_is_the_smallest_that_fits():
    assert svg.nice_step(1.0, 5) == 0.2 and svg.nice_step(1.0, 4) == 0.5
    assert svg.nice_step(100.0, 10) == 10.0 and svg.nice_step(7.0, 3) == 5.0
    assert svg.nice_step(0.0, 5) == 1.0  # degenerate: something drawable


def test_tick_labels_have_the_step_s_decimals_and_a_true_minus():
    assert svg.tick_labels(np.array([-0.4, -0.2, 0.0, 0.2])) == ["−0.4", "−0.2", "0.0", "0.2"]
    assert svg.tick_labels(np.arange(3) * 0.05 + 0.2) == ["0.20", "0.25", "0.30"]
    assert svg.tick_labels(np.array([-5.0, 0.0, 5.0])) == ["−5", "0", "5"]
    assert svg.tick_labels(np.array([-1e-17, 0.1])) == ["0.0", "0.1"]  # no −0.0


def test_log_decades_and_their_labels():
    assert np.allclose(svg.decades(0.006, 2.4), [0.01, 0.1, 1.0])
    assert np.allclose(svg.decades(0.01, 0.1), [0.01, 0.1])
    assert [svg.decade_label(v) for v in (0.01, 0.1, 1.0, 1000.0)] == ["10⁻²", "10⁻¹", "10⁰",
                                                                        "10³"]
    minor = svg.log_minor(0.006, 0.25)
    assert np.allclose(minor, [0.006, 0.007, 0.008, 0.009, 0.02, 0.03, 0.04, 0.05, 0.06, 0.07,
                               0.08, 0.09, 0.2])
    s = svg.Scale(0.01, 1.0, 100.0, 0.0, log=True)
    assert np.allclose(s(np.array([0.01, 0.1, 1.0])), [100.0, 50.0, 0.0])
    assert np.isnan(s(np.array([0.0, -1.0, np.nan]))).all()  # not drawable


def test_viridis_end_points_and_middle():
    # the published viridis: 0 → #440154, 0.5 → #21918c, 1 → #fde725
    assert svg.viridis(np.array([0.0, 0.5, 1.0])) == ["#440154", "#21918c", "#fde725"]
    assert svg.viridis(np.array([-1.0, 2.0, np.nan])) == ["#440154", "#fde725", "#440154"]
    mid = svg.viridis(np.array([1 / 32]))[0]  # between the first two anchors
    assert mid == "#{:02x}{:02x}{:02x}".format(*(round((a + b) / 2) for a, b in zip(
        (0x44, 0x01, 0x54), (0x48, 0x18, 0x6a))))


def test_value_range_of_a_colour_scale():
    assert svg.value_range(np.array([0.2, np.nan, 0.5])) == (0.2, 0.5)
    assert svg.value_range(np.array([2.0, 2.0])) == pytest.approx((1.9, 2.1))
    assert svg.value_range(np.array([0.0])) == (-0.5, 0.5)
    assert svg.value_range(np.array([np.nan])) == (0.0, 1.0)


def test_escape_keeps_text_as_text():
    assert svg.escape('a<b & "c">') == "a&lt;b &amp; &quot;c&quot;&gt;"
    assert svg.escape("x\x00y\x1fz\tw") == "x\ufffdy\ufffdz\tw"
    t = ET.fromstring(svg.text(1, 2, "<&>", rotate=True, anchor="end"))
    assert t.text == "<&>" and t.get("transform").startswith("rotate(-90 ")


def test_text_width_grows_with_text_and_size():
    assert svg.text_width("", 8) == 0
    assert svg.text_width("WWW", 8) > svg.text_width("iii", 8)
    assert svg.text_width("C001", 12) == pytest.approx(1.5 * svg.text_width("C001", 8))


def test_a_figure_is_sized_in_points_and_scales():
    fig = svg.Figure(2.0, 1.0)
    ax = fig.axes((20.0, 10.0, 100.0, 50.0))
    ax.markers([0.0, 1.0], [0.0, 1.0], "#123456")
    el = root(fig.svg())
    assert el.get("width") == "144.00pt" and el.get("height") == "72.00pt"
    assert el.get("font-family") == "sans-serif"
    (p,) = panels(fig.svg())
    xy = markers(p, "#123456")
    # automatic limits: the data with 5 % margins on each side
    assert np.allclose(xy, [[20 + 100 / 1.1 * 0.05, 60 - 50 / 1.1 * 0.05],
                            [120 - 100 / 1.1 * 0.05, 10 + 50 / 1.1 * 0.05]], atol=0.01)
