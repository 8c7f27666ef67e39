"""The figures of the calibration report, drawn by matplotlib, as inline SVG text.

Every figure function takes plain arrays (mm; angles as stated) and returns a matplotlib
:class:`~matplotlib.figure.Figure` (no pyplot, no global state); :func:`to_svg` turns it into
an ``<svg>`` element with its text kept as text and the same bytes for the same data.
Figures are sized for an A4 page (17 cm wide), text 8 pt. Only ``prrucal report`` imports this
module: matplotlib loads with it.
"""

from __future__ import annotations

import functools
import io
import re
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from typing import Any

import matplotlib
import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Rectangle
from matplotlib.ticker import FuncFormatter, LogLocator, MaxNLocator

WIDTH = 6.7
"""Figure width (inches): 17 cm, the text width of an A4 page."""
BEFORE, AFTER = "#9a9a9a", "#1f5fa8"
GROUP_COLOURS = ("#1f5fa8", "#d9822b", "#3a9a5b")
STYLE = {"svg.fonttype": "none", "font.size": 8.0, "axes.titlesize": 9.0,
         "legend.fontsize": 7.0, "font.family": "sans-serif", "axes.grid": True,
         "grid.color": "#d8d8d8", "grid.linewidth": 0.5, "axes.axisbelow": True,
         "xtick.labelsize": 7.0, "ytick.labelsize": 7.0, "text.parse_math": False}
"""matplotlib settings of every figure: text as ``<text>`` (8 pt), never parsed as TeX (a
``$`` in a pose id is a dollar sign)."""
MINOR_LABELS = (2.0, 5.0)
"""Minor ticks of a log axis labelled at these multiples of each decade (the others marked)."""


@contextmanager
def style(salt: str = "prrucal") -> Iterator[None]:
    """The report's matplotlib settings, with ``salt`` for the SVG's ids (one per figure, so
    that the ids of figures on one page never clash)."""
    with matplotlib.rc_context({**STYLE, "svg.hashsalt": salt}):
        yield


def to_svg(fig: Figure, salt: str) -> str:
    """The figure as an inline ``<svg>`` element: text as text, no date, ids salted by
    ``salt``, the same bytes for the same figure."""
    for k, ax in enumerate(fig.axes):  # the axis labels findable in the page (tests, readers)
        ax.xaxis.label.set_gid(f"xlabel-{k}")
        ax.yaxis.label.set_gid(f"ylabel-{k}")
    buf = io.StringIO()
    with style(salt):
        fig.savefig(buf, format="svg", metadata={"Date": None, "Creator": None,
                                                 "Format": None, "Type": None})
    text = buf.getvalue()
    return prefix_ids(text[text.index("<svg"):], salt)  # no XML declaration inside HTML


def prefix_ids(svg: str, prefix: str) -> str:
    """Every ``id`` of an SVG text, and every reference to it, prefixed by ``prefix-``:
    matplotlib numbers its groups ``figure_1``, ``axes_1``… in every figure, and one page
    must not hold an id twice (a repeated id, such as two equal colour-bar images, is
    numbered; references go to the first)."""
    ids = set(re.findall(r' id="([^"]+)"', svg))
    seen: dict[str, int] = {}

    def rename(m: re.Match[str]) -> str:
        n = seen[m.group(1)] = seen.get(m.group(1), 0) + 1
        return f' id="{prefix}-{m.group(1)}' + (f"-{n}" if n > 1 else "") + '"'

    svg = re.sub(r' id="([^"]+)"', rename, svg)
    return re.sub(r'(href="#|url\(#)([^")]+)', lambda m: m.group(1) + (
        f"{prefix}-{m.group(2)}" if m.group(2) in ids else m.group(2)), svg)


def styled(draw: Callable[..., Figure]) -> Callable[..., Figure]:
    """``draw`` run under :func:`style` (matplotlib reads some settings, such as
    ``text.parse_math``, when each artist is made)."""
    @functools.wraps(draw)
    def run(*args: Any, **kwargs: Any) -> Figure:
        with style():
            return draw(*args, **kwargs)
    return run


def figure(height: float) -> Figure:
    """An empty A4-wide figure ``height`` inches tall, laid out by matplotlib."""
    return Figure(figsize=(WIDTH, height), layout="constrained")


def decimal(value: float, _: Any = None) -> str:
    """A tick label of a log axis: the plain number (0.02, 0.1, 3)."""
    return f"{value:.6g}"


def log_axis(axis: Any) -> None:
    """A log axis whose decades and 2×, 5× each decade are labelled, other minors marked."""
    axis.set_major_locator(LogLocator(base=10.0))
    axis.set_major_formatter(FuncFormatter(decimal))
    axis.set_minor_locator(LogLocator(base=10.0, subs=tuple(range(2, 10)), numticks=100))
    axis.set_minor_formatter(FuncFormatter(minor_label))


def minor_label(value: float, _: Any = None) -> str:
    """The label of a minor log tick: its number at 2× and 5× a decade, else none."""
    mantissa = value / 10.0 ** np.floor(np.log10(value) + 1e-9)
    return decimal(value) if any(abs(mantissa - m) < 1e-6 for m in MINOR_LABELS) else ""


def _log_limits(values: Sequence[np.ndarray | None]) -> tuple[float, float]:
    """At least one decade, from below the smallest to above the largest."""
    v = np.concatenate([np.ravel(np.asarray(a, float)) for a in values if a is not None]
                       or [np.array([])])
    v = v[np.isfinite(v) & (v > 0)]
    if not v.size:
        return 1e-3, 1.0
    low, top = float(v.min()), float(v.max())
    return min(low / 1.5, top / 10.0), top * 1.6


# ---------------------------------------------------------------- residuals per pose


@styled
def pose_residuals(groups: list[dict[str, Any]], after: str = "calibrated model") -> Figure:
    """3-D error per pose (RMS over its targets), before and after, one panel per group.

    Each group: ``title``, ``pose_ids`` (n,), ``before`` and ``after`` (n,) or None, and the
    validation ``rms_before`` / ``rms_after`` drawn as dashed lines; ``after`` names the
    second model (``achieved`` for a run after compensation).
    """
    longest = max((len(str(p)) for g in groups for p in g["pose_ids"]), default=0)
    fig = figure((1.9 + 0.055 * longest) * len(groups))
    for k, (ax, g) in enumerate(zip(fig.subplots(len(groups), 1, squeeze=False)[:, 0], groups)):
        n = len(g["pose_ids"])
        x = np.arange(n)
        for key, colour, shape, name in (("before", BEFORE, "s", "nominal model"),
                                         ("after", AFTER, "o", after)):
            if g[key] is None or not np.isfinite(g[key]).any():
                continue
            ax.plot(x, g[key], shape, color=colour, markersize=3.5, label=name, gid=f"{key}-{k}")
            if g[f"rms_{key}"] is not None:
                ax.axhline(g[f"rms_{key}"], color=colour, linestyle="--", linewidth=0.9,
                           label=f"RMS {g[f'rms_{key}']:.4f} mm")
        ax.set_yscale("log")
        ax.set_ylim(*_log_limits([g["before"], g["after"]]))
        log_axis(ax.yaxis)
        step = max(1, n // 30)
        ax.set_xticks(x[::step], [str(p) for p in g["pose_ids"][::step]], rotation=90,
                      fontsize=6.0)
        ax.set_xlim(-0.7, n - 0.3)
        ax.set_title(g["title"], loc="left")
        ax.set_xlabel("pose (id)")
        ax.set_ylabel("3-D error (mm)")
        ax.legend(loc="lower right", bbox_to_anchor=(1.0, 1.0), ncol=4, frameon=False,
                  borderaxespad=0.2)
    return fig


# ---------------------------------------------------------------- histograms


@styled
def histograms(groups: list[dict[str, Any]], after: str = "calibrated model") -> Figure:
    """Histograms of the 3-D point errors, nominal (left) and calibrated (right), 24 equal
    bins from 0 to the largest error of the panel.

    Each group: ``title``, ``before`` and ``after`` arrays of point errors (mm) or None.
    """
    panels = [(key, name) for key, name in (("before", "nominal model"),
                                            ("after", after))
              if any(g[key] is not None and g[key].size for g in groups)]
    fig = figure(2.4)
    for ax, (key, name) in zip(fig.subplots(1, max(len(panels), 1), squeeze=False)[0], panels):
        values = [g[key] for g in groups if g[key] is not None and g[key].size]
        top = max(float(np.max(v)) for v in values) * 1.02
        bins = np.linspace(0.0, top if top > 0 else 1.0, 25)
        highest = 0
        for g, colour in zip(groups, GROUP_COLOURS):
            if g[key] is not None and g[key].size:
                counts, _, _ = ax.hist(g[key], bins=bins, color=colour, alpha=0.55,
                                       label=g["title"], histtype="stepfilled",
                                       edgecolor=colour)
                highest = max(highest, int(counts.max()))
        ax.set_ylim(0, highest * 1.35)  # room above the bars for the legend
        ax.xaxis.set_major_locator(MaxNLocator(6))
        ax.set_title(name)
        ax.set_xlabel("3-D error of a target point (mm)")
        ax.set_ylabel("points (count)")
        ax.legend(loc="upper right")
    return fig


# ---------------------------------------------------------------- workspace


@styled
def workspace(z: np.ndarray, tilt: np.ndarray, before: np.ndarray | None, after: np.ndarray,
              title: str, after_name: str = "calibrated model") -> Figure:
    """Per-pose 3-D error over the workspace: z (mm) against tilt (deg), coloured by error
    (viridis), each panel with its colour bar; a pose without an error (NaN) is an open
    circle."""
    panels = [(e, n) for e, n in ((before, "nominal model"), (after, after_name))
              if e is not None]
    fig = figure(2.6)
    for k, (ax, (e, name)) in enumerate(zip(fig.subplots(1, len(panels), squeeze=False)[0],
                                            panels)):
        e = np.asarray(e, float)
        ok = np.isfinite(e)
        lo, hi = (float(e[ok].min()), float(e[ok].max())) if ok.any() else (0.0, 1.0)
        if hi <= lo:
            lo, hi = lo - max(abs(lo), 1.0) * 0.05, hi + max(abs(hi), 1.0) * 0.05
        dots = ax.scatter(tilt[ok], z[ok], c=e[ok], cmap="viridis", vmin=lo, vmax=hi, s=18,
                          edgecolors="black", linewidths=0.3, gid=f"poses-{k}")
        ax.scatter(tilt[~ok], z[~ok], s=18, facecolors="white", edgecolors="black",
                   linewidths=0.5, gid=f"no-error-{k}")
        fig.colorbar(dots, ax=ax, label="3-D error (mm)")
        ax.xaxis.set_major_locator(MaxNLocator(6))
        ax.set_title(f"{title}: {name}")
        ax.set_xlabel("tilt of the platform (deg)")
        ax.set_ylabel("z (mm)")
    return fig


# ---------------------------------------------------------------- parameters


@styled
def parameters(rows: list[dict[str, Any]]) -> Figure:
    """The identified parameters' deviations with ±2σ bars (posterior, with the prior):
    lengths (mm) and angles (mrad), each panel on its own scale.

    Each row: ``label``, ``angle`` (bool), ``value`` (deviation in mm or mrad) and ``sigma``
    (1-sigma, same unit).
    """
    groups = [(a, [r for r in rows if r["angle"] == a]) for a in (False, True)]
    groups = [(a, g) for a, g in groups if g]
    fig = figure(max(1.7, 0.9 + 0.17 * max((len(g) for _, g in groups), default=1)))
    for k, (ax, (angle, group)) in enumerate(zip(
            fig.subplots(1, max(len(groups), 1), squeeze=False)[0], groups)):
        y = np.arange(len(group))[::-1]
        value = np.array([r["value"] for r in group], float)
        err = np.array([2 * (r["sigma"] or 0.0) for r in group], float)
        drawn = ax.errorbar(value, y, xerr=err, fmt="o", color=AFTER, markersize=3.5,
                            capsize=2.0, elinewidth=0.9)
        drawn.lines[0].set_gid(f"deviations-{k}")
        for side, caps in zip(("low", "high"), drawn.lines[1]):
            caps.set_gid(f"bars-{side}-{k}")
        ax.axvline(0.0, color="black", linewidth=0.6)
        span = max(float(np.max(np.abs(value) + err, initial=0.0)) * 1.15, 1e-3)
        ax.set_xlim(-span, span)
        ax.set_ylim(-0.7, len(group) - 0.3)
        ax.set_yticks(y, [r["label"] for r in group], fontsize=6.5)
        ax.yaxis.grid(False)
        unit = "mrad" if angle else "mm"
        ax.set_title(f"identified {'angles' if angle else 'lengths'} ({unit})")
        ax.set_xlabel(f"deviation from nominal ({unit}), bars ±2σ")
        ax.set_ylabel("parameter (name)")
    return fig


# ---------------------------------------------------------------- coverage


@styled
def coverage(tilt_limit: float, alpha: tuple[float, float], beta: tuple[float, float],
             poses: np.ndarray | None, covered: np.ndarray | None) -> Figure:
    """The compensation grid's (α, β) rectangle inside the robot's tilt limit (deg), and the
    poses, filled where the table covers them (z as well), open where not.

    ``poses``: (n, 2) α, β (deg) or None; ``covered``: (n,) bool.
    """
    fig = figure(2.6)
    ax = fig.subplots()
    t = tilt_limit
    ax.add_patch(Rectangle((-t, -t), 2 * t, 2 * t, fill=False,
                                              edgecolor="black", linewidth=0.9,
                                              label=f"robot limits (|α|, |β| ≤ {t:g}°)",
                                              gid="limits"))
    ax.add_patch(Rectangle((alpha[0], beta[0]), alpha[1] - alpha[0],
                                              beta[1] - beta[0], facecolor=AFTER, alpha=0.2,
                                              edgecolor=AFTER, label="compensation grid",
                                              gid="grid"))
    if poses is not None and len(poses):
        inside = np.asarray(covered, bool)
        ax.plot(poses[inside, 0], poses[inside, 1], "o", color=AFTER, markersize=3,
                label="pose, covered", gid="covered")
        ax.plot(poses[~inside, 0], poses[~inside, 1], "o", markerfacecolor="white",
                color="#c0392b", markersize=3, label="pose, not covered",
                gid="uncovered")
    ax.set_xlim(-1.15 * t, 1.15 * t)
    ax.set_ylim(-1.15 * t, 1.15 * t)
    ax.set_aspect("equal")
    ax.set_xlabel("α (deg)")
    ax.set_ylabel("β (deg)")
    ax.set_title("what the compensation table covers (α, β)")
    ax.legend(loc="center left", bbox_to_anchor=(1.02, 0.5))
    return fig

