"""The figures of the calibration report, as inline SVG text (:mod:`prrucal.deliver.svg`).

Every function takes plain arrays (mm; angles as stated) and returns an ``<svg>`` element.
Figures are sized for an A4 page (17 cm wide), text 8 pt, titles 9 pt.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from . import svg

WIDTH = 6.7
"""Figure width (inches): 17 cm, the text width of an A4 page."""
BEFORE, AFTER = "#9a9a9a", "#1f5fa8"
GROUP_COLOURS = ("#1f5fa8", "#d9822b", "#3a9a5b")
DASH = "3.7 1.6"
"""Dashes of the RMS lines (pt)."""


def pose_residuals(groups: list[dict[str, Any]]) -> str:
    """3-D error per pose (RMS over its targets), before and after, one panel per group.

    Each group: ``title``, ``pose_ids`` (n,), ``before`` and ``after`` (n,) or None, and the
    validation ``rms_before`` / ``rms_after`` drawn as dashed lines.
    """
    longest = max((len(str(p)) for g in groups for p in g["pose_ids"]), default=0)
    ids = 0.05 * max(0, longest - 4)  # inches more under each panel for ids longer than C001
    fig = svg.Figure(WIDTH, (2.3 + ids) * len(groups))
    boxes = fig.grid(len(groups), 1, (0.6, 0.1, 0.5 + ids, 0.25, 0.8 + ids, 0))
    for (box,), g in zip(boxes, groups):
        ax = fig.axes(box)
        n = len(g["pose_ids"])
        x = np.arange(n, dtype=float)
        ax.x.lim = (-0.5, 0.5) if n < 2 else (-0.03 * (n - 1), 1.03 * (n - 1))
        for key, colour, shape in (("before", BEFORE, "s"), ("after", AFTER, "o")):
            if g[key] is None:
                continue
            label = {"before": "nominal model", "after": "calibrated model"}[key]
            ax.markers(x, g[key], colour, shape=shape, size=4.2 if shape == "s" else 4.6,
                       label=label)
            if g[f"rms_{key}"] is not None:
                ax.hline(g[f"rms_{key}"], colour, dash=DASH,
                         label=f"RMS {g[f'rms_{key}']:.4f} mm")
        _log_scale(ax, [g[k] for k in ("before", "after") if g[k] is not None])
        ax.title = g["title"]
        ax.y.label = "3-D error (mm)"
        step = max(1, n // 30)
        ax.x.ticks, ax.x.labels = x[::step], [str(p) for p in g["pose_ids"][::step]]
        ax.x.size, ax.x.rotate, ax.x.label = 6.0, True, "pose"
        ax.legend("upper right", ncol=4)
    return fig.svg()


def _log_scale(ax: svg.Axes, values: list[np.ndarray]) -> None:
    """A log y axis from at least two decades below to 6× the largest value (room for the
    legend), decades labelled 10⁻², minor tick marks at 2…9 × each decade."""
    ax.y.log = True
    v = np.concatenate([np.asarray(a, float).ravel() for a in values] or [np.array([])])
    v = v[np.isfinite(v) & (v > 0)]
    if not v.size:
        ax.y.lim = (1e-3, 1.0)
    else:
        top, low = float(v.max()), float(v.min())
        ax.y.lim = (min(low / (top / low) ** 0.05, top * 6e-2), top * 6)
    ax.y.minor = svg.log_minor(*ax.y.lim)


def histograms(groups: list[dict[str, Any]]) -> str:
    """Histograms of the 3-D point errors, nominal (left) and calibrated (right).

    Each group: ``title``, ``before`` and ``after`` arrays of point errors (mm) or None.
    """
    fig = svg.Figure(WIDTH, 2.4)
    boxes = fig.grid(1, 2, (0.5, 0.1, 0.45, 0.25, 0, 0.55))[0]
    for box, key, name in zip(boxes, ("before", "after"), ("nominal model", "calibrated model")):
        values = [g[key] for g in groups if g[key] is not None and g[key].size]
        if not values:
            continue
        ax = fig.axes(box)
        top = max(float(np.max(v)) for v in values) * 1.02
        bins = np.linspace(0.0, top if top > 0 else 1.0, 25)
        highest = 0
        for g, colour in zip(groups, GROUP_COLOURS):
            if g[key] is not None and g[key].size:
                counts = np.histogram(g[key], bins=bins)[0]
                highest = max(highest, int(counts.max()))
                ax.steps(bins, counts, colour, alpha=0.55, label=g["title"])
        margin = 0.05 * (bins[-1] - bins[0])
        # room above the bars for the legend, as the residual panels leave above the points
        ax.x.lim, ax.y.lim = (bins[0] - margin, bins[-1] + margin), (0.0, highest * 1.35)
        ax.title = name
        ax.x.label, ax.y.label = "3-D error of a target point (mm)", "points (count)"
        ax.legend("best")
    return fig.svg()


def workspace(z: np.ndarray, tilt: np.ndarray, before: np.ndarray | None, after: np.ndarray,
              title: str) -> str:
    """Per-pose 3-D error over the workspace: z (mm) against tilt (deg), coloured by error,
    each panel with its colour bar (the panel's error range); a pose without an error (NaN)
    is an open circle."""
    panels = [(e, n) for e, n in ((before, "nominal model"), (after, "calibrated model"))
              if e is not None]
    fig = svg.Figure(WIDTH, 2.6)
    bar = 0.78 * svg.PT  # room for the colour bar, its ticks and its label, beside each panel
    boxes = fig.grid(1, len(panels), (0.55, 0.1, 0.45, 0.25, 0, 0.55))[0]
    for (left, top, width, height), (e, name) in zip(boxes, panels):
        e = np.asarray(e, float)
        lo, hi = svg.value_range(e)
        colours = [c if np.isfinite(v) else "#ffffff"
                   for c, v in zip(svg.viridis((e - lo) / (hi - lo)), e)]
        ax = fig.axes((left, top, width - bar, height))
        ax.markers(tilt, z, colours, size=5.3, edge="#000000", edge_width=0.3)
        ax.title = f"{title}: {name}"
        ax.x.label, ax.y.label = "tilt of the platform (deg)", "z (mm)"
        fig.colorbar((left + width - bar + 0.1 * svg.PT, top, 0.12 * svg.PT, height), lo, hi,
                     "3-D error (mm)")
    return fig.svg()


def parameters(rows: list[dict[str, Any]]) -> str:
    """The identified parameters' deviations with 2-sigma bars: lengths (mm) and angles
    (mrad), each panel on its own scale (only what is identified, so it stays readable).

    Each row: ``label``, ``angle`` (bool), ``value`` (deviation in mm or mrad) and ``sigma``
    (1-sigma).
    """
    groups = [(a, [r for r in rows if r["angle"] == a]) for a in (False, True)]
    groups = [(a, g) for a, g in groups if g]
    longest = max((svg.text_width(r["label"], 6.5) for r in rows), default=0.0) / svg.PT
    left = max(0.7, longest + 0.25)  # inches for the names left of each panel
    height = max(1.6, 0.9 + 0.16 * max((len(g) for _, g in groups), default=1))
    fig = svg.Figure(WIDTH, height)
    boxes = fig.grid(1, max(len(groups), 1), (left, 0.3, 0.45, 0.25, 0, left + 0.3))[0]
    for box, (angle, group) in zip(boxes, groups):
        ax = fig.axes(box)
        _parameter_panel(ax, group)
        unit = "mrad" if angle else "mm"
        ax.title = f"identified {'angles' if angle else 'lengths'} ({unit})"
        ax.x.label = f"deviation from nominal ({unit}), bars ±2σ"
    return fig.svg()


def _parameter_panel(ax: svg.Axes, rows: list[dict[str, Any]]) -> None:
    y = np.arange(len(rows), dtype=float)[::-1]
    value = np.array([r["value"] for r in rows], float)
    err = np.array([2 * (r["sigma"] or 0.0) for r in rows], float)
    span = max(float(np.max(np.abs(value) + err, initial=0.0)) * 1.15, 1e-3)
    ax.x.lim, ax.y.lim = (-span, span), (-0.7, len(rows) - 0.3)
    ax.vline(0.0, "#000000", width=0.6)
    ax.xerrorbars(value, y, err, AFTER, cap=2.0)
    ax.markers(value, y, AFTER, size=4.6)
    ax.y.ticks, ax.y.labels, ax.y.size = y, [r["label"] for r in rows], 6.5
