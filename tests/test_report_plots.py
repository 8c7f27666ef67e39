"""The report's figures (matplotlib) hold what they are given: every pose, point, bar and
label, placed by its value. Positions are read back from the SVG through each axis's own
labelled ticks (the tick marks' positions and the numbers their labels say), and compared
with the inputs or with numpy's own computation (histogram counts), never with the drawing
code's figures."""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from prrucal.deliver import report_plots as rp

NS = "{http://www.w3.org/2000/svg}"
XLINK = "{http://www.w3.org/1999/xlink}href"


# ---------------------------------------------------------------- reading the SVG


def svg(fig, salt: str = "fig") -> ET.Element:
    """The figure as the report embeds it, parsed (it must be well-formed XML)."""
    text = rp.to_svg(fig, salt)
    assert text.startswith("<svg") and "<text" in text  # text kept as text
    return ET.fromstring(text)


def by_id(root: ET.Element, ident: str) -> ET.Element:
    (el,) = [e for e in root.iter() if e.get("id") == ident]
    return el


def groups(root: ET.Element, prefix: str) -> list[ET.Element]:
    return [e for e in root.iter(f"{NS}g") if re.fullmatch(prefix + r"_\d+", e.get("id", ""))]


def text_of(el: ET.Element) -> str:
    return "".join(t.text or "" for t in el.iter(f"{NS}text"))


def ticks(axes: ET.Element, salt: str, axis: str) -> tuple[np.ndarray, list[str]]:
    """(positions in pt, labels) of the labelled ticks of the x or y axis of a panel."""
    pos, labels = [], []
    for tick in groups(axes, f"{salt}-{axis}tick"):
        label = text_of(tick)
        use = next(tick.iter(f"{NS}use"), None)
        if label and use is not None:
            pos.append(float(use.get("x" if axis == "x" else "y")))
            labels.append(label)
    return np.array(pos), labels


def number(label: str) -> float:
    return float(label.replace("\u2212", "-"))


def scale(axes: ET.Element, salt: str, axis: str, log: bool = False) -> np.ndarray:
    """(slope, offset) of pt = slope·value + offset (log10 value on a log axis), fitted to
    the axis's labelled ticks; the fit must be exact (the ticks say where the values are)."""
    pos, labels = ticks(axes, salt, axis)
    assert len(pos) >= 3, labels
    values = np.array([number(t) for t in labels])
    fit, residual = np.polyfit(np.log10(values) if log else values, pos, 1, full=True)[:2]
    assert residual[0] < 1e-3, (labels, pos)
    return fit


def value(fit: np.ndarray, pt: np.ndarray, log: bool = False) -> np.ndarray:
    v = (pt - fit[1]) / fit[0]
    return 10 ** v if log else v


def uses(group: ET.Element) -> np.ndarray:
    """(n, 2) positions (pt) of the markers drawn in a group."""
    return np.array([[float(u.get("x")), float(u.get("y"))] for u in group.iter(f"{NS}use")]
                    ).reshape(-1, 2)


def panels(root: ET.Element, salt: str) -> list[ET.Element]:
    return groups(root, f"{salt}-axes")


def labels_with_units(fig) -> None:
    """Every axis of every panel is labelled with its unit in parentheses."""
    for ax in fig.axes:
        for label in (ax.get_xlabel(), ax.get_ylabel()):
            if ax.get_label() == "<colorbar>" and not label:
                continue
            assert re.search(r"\((mm|mrad|deg|count|id|name)\)", label), (ax.get_title(), label)


# ---------------------------------------------------------------- residuals per pose


def pose_groups() -> list[dict]:
    rng = np.random.default_rng(3)
    out = []
    for title, n, first in (("calibration poses", 40, "C"), ("held-out poses", 20, "V")):
        after = rng.uniform(0.008, 0.035, n)
        after[3] = np.nan  # a pose the calibrated model did not reach: no point
        out.append({"title": title, "pose_ids": [f"{first}{i:03d}" for i in range(1, n + 1)],
                    "before": rng.uniform(0.15, 0.4, n), "after": after,
                    "rms_before": 0.26, "rms_after": 0.019})
    return out


def test_pose_residuals_draw_every_pose_at_its_error_on_a_labelled_log_scale():
    gs = pose_groups()
    fig = rp.pose_residuals(gs)
    labels_with_units(fig)
    root = svg(fig, "res")
    axes = panels(root, "res")
    assert len(axes) == 2
    for k, (ax, g) in enumerate(zip(axes, gs)):
        assert g["title"] in text_of(ax)
        fit = scale(ax, "res", "y", log=True)
        _, ylabels = ticks(ax, "res", "y")
        minor = [t for t in ylabels if number(t) not in 10.0 ** np.arange(-4, 3)]
        assert minor, ylabels  # minor ticks between the decades are labelled too
        xpos, xlabels = ticks(ax, "res", "x")
        assert xlabels == g["pose_ids"]  # every id under its tick, in order
        for key in ("before", "after"):
            drawn = uses(by_id(root, f"res-{key}-{k}"))
            shown = np.isfinite(g[key])
            assert len(drawn) == shown.sum()  # NaN: no marker
            assert np.allclose(value(fit, drawn[:, 1], log=True), g[key][shown], rtol=1e-4)
            assert np.allclose(drawn[:, 0], xpos[shown], atol=0.01)  # above its pose's id
    words = text_of(root)
    for w in ("nominal model", "calibrated model", "RMS 0.2600 mm", "RMS 0.0190 mm",
              "3-D error (mm)", "pose (id)"):
        assert w in words


def test_many_poses_label_every_other_pose_and_a_missing_model_is_left_out():
    ids = [f"P{i:03d}" for i in range(70)]
    g = {"title": "all poses", "pose_ids": ids, "before": np.linspace(0.1, 0.3, 70),
         "after": None, "rms_before": 0.2, "rms_after": None}
    fig = rp.pose_residuals([g])
    root = svg(fig, "m")
    (ax,) = panels(root, "m")
    assert ticks(ax, "m", "x")[1] == ids[::2]
    assert len(uses(by_id(root, "m-before-0"))) == 70
    assert "calibrated model" not in text_of(root)


def test_a_narrow_range_still_spans_a_decade():
    g = {"title": "all poses", "pose_ids": ["P1", "P2"], "before": None,
         "after": np.array([0.020, 0.021]), "rms_before": None, "rms_after": 0.0205}
    fig = rp.pose_residuals([g])
    lo, hi = fig.axes[0].get_ylim()
    assert hi / lo >= 10
    root = svg(fig, "n")
    fit = scale(panels(root, "n")[0], "n", "y", log=True)
    assert np.allclose(value(fit, uses(by_id(root, "n-after-0"))[:, 1], log=True),
                       [0.020, 0.021], rtol=1e-4)


def test_minor_labels_are_2_and_5_times_a_decade():
    assert [rp.minor_label(v) for v in (0.02, 0.03, 0.05, 0.09, 2.0, 500.0)] == [
        "0.02", "", "0.05", "", "2", "500"]
    assert rp.decimal(0.1) == "0.1" and rp.decimal(1e-3) == "0.001"


def test_text_from_users_files_stays_text():
    """Pose ids and titles come from users' files: markup and TeX characters stay text."""
    odd = ["<b>&amp;", 'a"b', "x & y", "$x^2$"]
    g = {"title": "poses <&> 'q'", "pose_ids": odd, "before": np.array([0.1, 0.2, 0.3, 0.2]),
         "after": np.array([0.01, 0.02, 0.03, 0.02]), "rms_before": 0.2, "rms_after": 0.02}
    root = svg(rp.pose_residuals([g]), "t")
    words = [t.text for t in root.iter(f"{NS}text")]
    assert "poses <&> 'q'" in words and set(odd) <= set(words)


def test_the_same_input_gives_the_same_bytes_and_figures_share_no_id():
    a = rp.to_svg(rp.pose_residuals(pose_groups()), "plot-residuals")
    assert a == rp.to_svg(rp.pose_residuals(pose_groups()), "plot-residuals")
    assert "Date" not in a and "dc:date" not in a
    b = rp.to_svg(rp.pose_residuals(pose_groups()), "plot-other")
    ids = [re.findall(r' id="([^"]+)"', t) for t in (a, b)]
    assert len(ids[0]) == len(set(ids[0])) > 10  # no id twice in a figure
    assert not set(ids[0]) & set(ids[1])  # nor in two figures of one page
    for ref in re.findall(r'(?:href="#|url\(#)([^")]+)', a):  # every reference resolves
        assert ref in ids[0], ref


# ---------------------------------------------------------------- histograms


def test_histograms_count_each_group_in_equal_bins():
    rng = np.random.default_rng(8)
    gs = [{"title": "calibration poses", "before": rng.uniform(0, 0.4, 100),
           "after": rng.uniform(0, 0.04, 100)},
          {"title": "held-out poses", "before": rng.uniform(0, 0.4, 40),
           "after": rng.uniform(0, 0.04, 40)}]
    fig = rp.histograms(gs)
    labels_with_units(fig)
    assert [ax.get_title() for ax in fig.axes] == ["nominal model", "calibrated model"]
    for ax, key in zip(fig.axes, ("before", "after")):
        assert [t.get_text() for t in ax.get_legend().get_texts()] == [g["title"] for g in gs]
        for g, patch in zip(gs, ax.patches):
            xy = patch.get_path().vertices
            edges = np.unique(np.round(xy[:, 0], 12))
            assert np.allclose(np.diff(edges), np.diff(edges)[0])  # equal bins
            assert edges[0] <= g[key].min() and edges[-1] >= g[key].max()
            tops = [xy[i, 1] for i in range(len(xy) - 1)
                    if xy[i, 1] == xy[i + 1, 1] and xy[i + 1, 0] > xy[i, 0]]
            assert np.allclose(tops, np.histogram(g[key], bins=edges)[0]), (g["title"], key)
        assert ax.get_ylim()[1] > max(p.get_path().vertices[:, 1].max() for p in ax.patches)


def test_a_model_without_points_leaves_its_panel_out():
    g = [{"title": "all poses", "before": None, "after": np.array([0.01, 0.02, 0.02])}]
    fig = rp.histograms(g)
    assert [ax.get_title() for ax in fig.axes] == ["calibrated model"]


# ---------------------------------------------------------------- workspace


def test_workspace_places_and_colours_every_pose_with_a_bar_beside_each_panel():
    z, tilt = np.array([360.0, 380.0, 400.0, 440.0, 420.0]), np.array([0.0, 5.0, 12.0, 20, 3])
    errors = [np.array([0.2, 0.3, 0.25, 0.35, 0.31]), np.array([0.01, np.nan, 0.015, 0.03,
                                                                 0.012])]
    fig = rp.workspace(z, tilt, *errors, "held-out poses")
    labels_with_units(fig)
    root = svg(fig, "w")
    axes = [ax for ax in fig.axes if ax.get_label() != "<colorbar>"]
    bars = [ax for ax in fig.axes if ax.get_label() == "<colorbar>"]
    assert len(axes) == len(bars) == 2
    assert all(b.get_ylabel() == "3-D error (mm)" for b in bars)
    for k, (ax, e) in enumerate(zip(panels(root, "w")[:2], errors)):
        ok = np.isfinite(e)
        drawn = uses(by_id(root, f"w-poses-{k}"))
        xfit, yfit = scale(ax, "w", "x"), scale(ax, "w", "y")
        assert np.allclose(value(xfit, drawn[:, 0]), tilt[ok], atol=1e-3)
        assert np.allclose(value(yfit, drawn[:, 1]), z[ok], atol=1e-3)
        assert len(uses(by_id(root, f"w-no-error-{k}"))) == (~ok).sum()  # open circle
        dots = axes[k].collections[0]
        assert np.allclose(dots.get_array(), e[ok])
        assert dots.get_clim() == (e[ok].min(), e[ok].max())  # the bar spans the errors
        assert dots.get_cmap().name == "viridis"


def test_equal_errors_get_a_sensible_colour_range():
    fig = rp.workspace(np.array([380.0, 420.0]), np.array([2.0, 9.0]), None,
                       np.array([0.01, 0.01]), "held-out poses")
    lo, hi = fig.axes[0].collections[0].get_clim()
    assert lo < 0.01 < hi and len(fig.axes) == 2


# ---------------------------------------------------------------- parameters


def test_parameters_draw_each_identified_row_with_its_2_sigma_bar():
    rows = [{"label": "L1.B.z", "angle": False, "value": -0.41, "sigma": 0.01},
            {"label": "L2.B.z", "angle": False, "value": 0.25, "sigma": 0.02},
            {"label": "L3.B.z", "angle": False, "value": -0.15, "sigma": 0.04},
            {"label": "L2.P.alpha", "angle": True, "value": -1.1, "sigma": 0.05}]
    fig = rp.parameters(rows)
    labels_with_units(fig)
    root = svg(fig, "p")
    for k, (ax, group, unit) in enumerate(zip(panels(root, "p"), (rows[:3], rows[3:]),
                                              ("mm", "mrad"))):
        assert f"({unit})" in fig.axes[k].get_title()
        fit = scale(ax, "p", "x")
        value_, sigma = (np.array([r[key] for r in group]) for key in ("value", "sigma"))
        markers = uses(by_id(root, f"p-deviations-{k}"))
        assert np.allclose(value(fit, markers[:, 0]), value_, atol=1e-4)
        ypos, names = ticks(ax, "p", "y")
        assert names == [r["label"] for r in group]
        assert np.all(np.diff(ypos) > 0)  # the rows in their order, top to bottom
        assert np.allclose(markers[:, 1], ypos, atol=0.01)  # each at its name
        for side, sign in (("low", -1), ("high", 1)):  # the caps: v ± 2σ, on the row
            caps = uses(by_id(root, f"p-bars-{side}-{k}"))
            assert np.allclose(value(fit, caps[:, 0]), value_ + sign * 2 * sigma, atol=1e-4)
            assert np.allclose(caps[:, 1], markers[:, 1], atol=0.01)


# ---------------------------------------------------------------- coverage


def test_coverage_draws_the_limits_the_grid_and_each_planned_pose():
    poses = np.array([[0.0, 0.0], [12.0, -3.0], [-14.0, 14.0]])
    covered = np.array([True, False, False])
    fig = rp.coverage(15.0, (-10.0, 10.0), (-10.0, 5.0), poses, covered)
    labels_with_units(fig)
    ax = fig.axes[0]
    limits, grid = ax.patches
    assert (limits.get_xy(), limits.get_width(), limits.get_height()) == ((-15, -15), 30, 30)
    assert (grid.get_xy(), grid.get_width(), grid.get_height()) == ((-10, -10), 20, 15)
    inside, outside = ax.lines
    assert np.array_equal(inside.get_xydata(), poses[covered])
    assert np.array_equal(outside.get_xydata(), poses[~covered])


@pytest.mark.parametrize("salt", ["a", "plot-x"])
def test_svg_has_no_xml_declaration_for_inline_html(salt):
    text = rp.to_svg(rp.histograms([{"title": "t", "before": np.array([0.1, 0.2]),
                                     "after": None}]), salt)
    assert not text.startswith("<?xml") and "<!DOCTYPE" not in text
