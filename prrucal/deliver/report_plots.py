"""The figures of the calibration report, drawn with matplotlib (Agg) as inline SVG text.

matplotlib is the optional extra ``prrucal[report]``; it is imported only here, inside the
functions. Every function takes plain arrays (mm; angles as stated) and returns an ``<svg>``
element. Figures are sized for an A4 page (17 cm wide).
"""

from __future__ import annotations

import functools
import io
from collections.abc import Callable
from typing import Any, TypeVar

import numpy as np

from ..errors import PrrucalError

WIDTH = 6.7
"""Figure width (inches): 17 cm, the text width of an A4 page."""
BEFORE, AFTER = "#9a9a9a", "#1f5fa8"
GROUP_COLOURS = ("#1f5fa8", "#d9822b", "#3a9a5b")


def require() -> Any:
    """matplotlib on the Agg backend, or a one-line error saying how to install it."""
    try:
        import matplotlib
    except ImportError:
        raise PrrucalError("the report needs matplotlib: pip install 'prrucal[report]'"
                           ) from None
    matplotlib.use("Agg")
    return matplotlib


STYLE = {"svg.fonttype": "none", "svg.hashsalt": "prrucal", "font.size": 8,
         "axes.titlesize": 9, "axes.grid": True, "grid.alpha": 0.3,
         "font.family": "sans-serif", "axes.titley": 1.0}
"""matplotlib settings of the report's figures, applied only while one is drawn."""
F = TypeVar("F", bound=Callable[..., str])


def _styled(fn: F) -> F:
    """Draw and save a figure under :data:`STYLE`, leaving the caller's rcParams alone."""
    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> str:
        with require().rc_context(STYLE):
            return fn(*args, **kwargs)
    return wrapper  # type: ignore[return-value]


def _figure(height: float, rows: int, cols: int, margins: tuple[float, ...]
            ) -> tuple[Any, Any]:
    """A matplotlib Figure (no pyplot state) and its axes (rows, cols).

    ``margins`` (inches): left, right, bottom, top, and the gaps between rows and columns.
    Fixed margins instead of a layout engine: the figures draw twice as fast.
    """
    from matplotlib.figure import Figure  # inside a @_styled function: require() has run

    left, right, bottom, top, hgap, wgap = margins
    fig = Figure(figsize=(WIDTH, height))
    axes_h = (height - bottom - top - (rows - 1) * hgap) / rows
    axes_w = (WIDTH - left - right - (cols - 1) * wgap) / cols
    fig.subplots_adjust(left=left / WIDTH, right=1 - right / WIDTH, bottom=bottom / height,
                        top=1 - top / height, hspace=hgap / axes_h, wspace=wgap / axes_w)
    return fig, fig.subplots(rows, cols, squeeze=False)


def _svg(fig: Any) -> str:
    buf = io.StringIO()
    fig.savefig(buf, format="svg", metadata={"Date": None})
    text = buf.getvalue()
    return text[text.index("<svg"):]


@_styled
def pose_residuals(groups: list[dict[str, Any]]) -> str:
    """3-D error per pose (RMS over its targets), before and after, one panel per group.

    Each group: ``title``, ``pose_ids`` (n,), ``before`` and ``after`` (n,) or None, and the
    validation ``rms_before`` / ``rms_after`` drawn as dashed lines.
    """
    longest = max((len(str(p)) for g in groups for p in g["pose_ids"]), default=0)
    ids = 0.05 * max(0, longest - 4)  # inches more under each panel for ids longer than C001
    fig, axes = _figure((2.3 + ids) * len(groups), len(groups), 1,
                        (0.6, 0.1, 0.5 + ids, 0.25, 0.8 + ids, 0))
    for ax, g in zip(axes[:, 0], groups):
        x = np.arange(len(g["pose_ids"]))
        for key, colour, marker in (("before", BEFORE, "s"), ("after", AFTER, "o")):
            if g[key] is None:
                continue
            label = {"before": "nominal model", "after": "calibrated model"}[key]
            ax.plot(x, g[key], marker, color=colour, ms=3.5, label=label)
            if g[f"rms_{key}"] is not None:
                ax.axhline(g[f"rms_{key}"], color=colour, ls="--", lw=1,
                           label=f"RMS {g[f'rms_{key}']:.4f} mm")
        _log_scale(ax, [g[k] for k in ("before", "after") if g[k] is not None])
        ax.set_title(g["title"])
        ax.set_ylabel("3-D error (mm)")
        step = max(1, len(x) // 30)
        _pose_axis(ax, x[::step], [str(p) for p in g["pose_ids"][::step]])
        ax.legend(fontsize=7, ncol=4, loc="upper right", framealpha=0.8)
    return _svg(fig)


def _pose_axis(ax: Any, x: np.ndarray, labels: list[str]) -> None:
    """The poses' x axis, looking as ticks do: grid lines and tick marks one artist each,
    the ids texts (as 40 ticks they nearly doubled the figure's time), the axis label under
    the longest id."""
    import matplotlib as mpl
    from matplotlib.transforms import offset_copy

    rc = mpl.rcParams
    ax.set_xticks([])
    below = ax.get_xaxis_transform()
    ax.vlines(x, 0, 1, transform=below, colors=rc["grid.color"], alpha=rc["grid.alpha"],
              linewidths=rc["grid.linewidth"])
    _tick_marks(ax, x, "x", "major")
    at = offset_copy(below, ax.figure, y=-rc["xtick.major.size"] - rc["xtick.major.pad"],
                     units="points")
    texts = [ax.text(xi, 0, t, transform=at, rotation=90, ha="center", va="top", fontsize=6)
             for xi, t in zip(x, labels)]
    longest = max(texts, key=lambda t: len(t.get_text()), default=ax)
    ax.annotate("pose", (0.5, 0), xycoords=("axes fraction", longest),
                xytext=(0, -rc["axes.labelpad"]), textcoords="offset points", ha="center",
                va="top")


def _tick_marks(ax: Any, at: np.ndarray, axis: str, size: str) -> None:
    """Tick marks (no labels, no grid) at data positions ``at`` on the x or y axis, as one
    artist."""
    import matplotlib as mpl
    from matplotlib.markers import TICKDOWN, TICKLEFT

    rc = mpl.rcParams
    zero = np.zeros(len(at))
    xy, marker, transform = (((at, zero), TICKDOWN, ax.get_xaxis_transform()) if axis == "x"
                             else ((zero, at), TICKLEFT, ax.get_yaxis_transform()))
    ax.plot(*xy, ls="", marker=marker, ms=rc[f"{axis}tick.{size}.size"],
            mew=rc[f"{axis}tick.{size}.width"], color=rc[f"{axis}tick.color"],
            transform=transform, clip_on=False)


SUPERSCRIPT = str.maketrans("-0123456789", "⁻⁰¹²³⁴⁵⁶⁷⁸⁹")


def _log_scale(ax: Any, values: list[np.ndarray]) -> None:
    """A log y axis from at least two decades below to 6× the largest value (room for the
    legend): decades labelled 10⁻² as plain text (mathtext's parser takes 0.1 s to build),
    minor tick marks one artist (as 30 ticks a panel they took a third of the figure's
    time)."""
    from matplotlib.ticker import FuncFormatter, NullLocator

    ax.set_yscale("log")
    ax.yaxis.set_major_formatter(FuncFormatter(
        lambda y, _: "10" + str(round(np.log10(y))).translate(SUPERSCRIPT)))
    ax.yaxis.set_minor_locator(NullLocator())
    top = np.nanmax([np.nanmax(v, initial=np.nan) for v in values] or [np.nan])
    if not (np.isfinite(top) and top > 0):
        return
    lo, hi = min(ax.get_ylim()[0], top * 6e-2), top * 6
    ax.set_ylim(lo, hi)
    decades = 10.0 ** np.arange(np.floor(np.log10(lo)), np.ceil(np.log10(hi)))
    minor = (np.arange(2, 10) * decades[:, None]).ravel()
    _tick_marks(ax, minor[(minor >= lo) & (minor <= hi)], "y", "minor")


@_styled
def histograms(groups: list[dict[str, Any]]) -> str:
    """Histograms of the 3-D point errors, nominal (left) and calibrated (right).

    Each group: ``title``, ``before`` and ``after`` arrays of point errors (mm) or None.
    """
    fig, axes = _figure(2.4, 1, 2, (0.5, 0.1, 0.45, 0.25, 0, 0.55))
    for ax, key, name in zip(axes[0], ("before", "after"), ("nominal model", "calibrated model")):
        values = [g[key] for g in groups if g[key] is not None and g[key].size]
        if not values:
            ax.set_visible(False)
            continue
        bins = np.linspace(0.0, max(v.max() for v in values) * 1.02, 25)
        for g, colour in zip(groups, GROUP_COLOURS):
            if g[key] is not None and g[key].size:
                ax.hist(g[key], bins=bins, histtype="stepfilled", color=colour, alpha=0.55,
                        label=g["title"])
        ax.set_title(f"{name}")
        ax.set_xlabel("3-D error of a target point (mm)")
        ax.set_ylabel("points (count)")
        ax.legend(fontsize=7)
    return _svg(fig)


@_styled
def workspace(z: np.ndarray, tilt: np.ndarray, before: np.ndarray | None, after: np.ndarray,
              title: str) -> str:
    """Per-pose 3-D error over the workspace: z (mm) against tilt (deg), coloured by error."""
    panels = [(e, n) for e, n in ((before, "nominal model"), (after, "calibrated model"))
              if e is not None]
    fig, axes = _figure(2.6, 1, len(panels), (0.55, 0.6, 0.45, 0.25, 0, 1.1))
    for ax, (e, name) in zip(axes[0], panels):
        sc = ax.scatter(tilt, z, c=e, cmap="viridis", s=28, edgecolors="k", linewidths=0.3)
        fig.colorbar(sc, ax=ax, label="3-D error (mm)")
        ax.set_title(f"{title}: {name}")
        ax.set_xlabel("tilt of the platform (deg)")
        ax.set_ylabel("z (mm)")
    return _svg(fig)


@_styled
def parameters(rows: list[dict[str, Any]]) -> str:
    """The identified parameters' deviations with 2-sigma bars: lengths (mm) and angles
    (mrad), each panel on its own scale (only what is identified, so it stays readable).

    Each row: ``label``, ``angle`` (bool), ``value`` (deviation in mm or mrad) and ``sigma``
    (1-sigma).
    """
    groups = [(a, [r for r in rows if r["angle"] == a]) for a in (False, True)]
    groups = [(a, g) for a, g in groups if g]
    height = max(1.6, 0.9 + 0.16 * max((len(g) for _, g in groups), default=1))
    fig, axes = _figure(height, 1, max(len(groups), 1), (1.3, 0.3, 0.45, 0.25, 0, 1.4))
    for ax, (angle, group) in zip(axes[0], groups):
        _parameter_panel(ax, group)
        unit = "mrad" if angle else "mm"
        ax.set_title(f"identified {'angles' if angle else 'lengths'} ({unit})")
        ax.set_xlabel(f"deviation from nominal ({unit}), bars ±2σ")
    if not groups:
        axes[0, 0].set_visible(False)
    return _svg(fig)


def _parameter_panel(ax: Any, rows: list[dict[str, Any]]) -> None:
    y = np.arange(len(rows))[::-1]
    reach = [abs(r["value"]) + 2 * (r["sigma"] or 0.0) for r in rows]
    span = max(max(reach, default=0.0) * 1.15, 1e-3)
    ax.errorbar([r["value"] for r in rows], y, xerr=[2 * (r["sigma"] or 0.0) for r in rows],
                fmt="o", color=AFTER, ms=3.5, capsize=2, lw=1)
    ax.axvline(0.0, color="k", lw=0.6)
    ax.set_xlim(-span, span)
    ax.set_yticks(y, [r["label"] for r in rows], fontsize=6.5)
    ax.set_ylim(-0.7, len(rows) - 0.3)
