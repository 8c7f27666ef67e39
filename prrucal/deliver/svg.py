"""A minimal SVG plotting toolkit: the report's static, printable figures, text kept as text.

Conventions: lengths are points (1/72 in) and the SVG's user unit is the point, so a figure
``W × H`` pt has ``width="Wpt" height="Hpt" viewBox="0 0 W H"`` and scales to its container;
y grows downwards. Colours are CSS hex strings. Data are numpy arrays; what is not finite (or
≤ 0 on a log axis) is not drawn. Every text is XML-escaped (ids and titles come from users'
files). The output has no ids and no randomness: the same input gives the same bytes.

A :class:`Figure` holds :class:`Axes` panels placed in points; each panel draws in data units
through its x and y :class:`Scale` and renders as ``<g class="panel">`` with its frame
(``<rect class="frame">``), grid, data, ticks (``<text class="xtick|ytick">``), labels, title
and legend.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

PT = 72.0
"""Points per inch."""
FONT = 8.0
"""Font size (pt) of tick and axis labels; titles are :data:`TITLE`, legends :data:`SMALL`."""
TITLE, SMALL = 9.0, 7.0
INK, GRID = "#000000", "#b0b0b0"
TICK, MINOR, PAD, LABEL_PAD, TITLE_PAD = 3.5, 2.0, 3.5, 4.0, 6.0
"""Major and minor tick lengths, tick label pad, axis label pad, title pad (pt)."""
ASCENT, DESCENT = 0.76, 0.24
"""Glyph extent above and below the baseline (em) of a sans-serif font, for alignment."""

# ---------------------------------------------------------------- text

_INVALID_XML = re.compile("[\x00-\x08\x0b\x0c\x0e-\x1f\ufffe\uffff]")


def escape(text: Any) -> str:
    """``text`` as XML character data or attribute value: ``& < > "`` escaped, characters
    XML cannot hold replaced by U+FFFD."""
    s = str(text).replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")
    return _INVALID_XML.sub("\ufffd", s.replace('"', "&quot;"))


_NARROW, _WIDE = set("fijlrtI.,:;'!|()[]- "), set("mwMW%@")


def text_width(text: str, size: float) -> float:
    """Estimated width (pt) of ``text`` at ``size``: per-character classes of a wide
    sans-serif (DejaVu Sans), so that layouts leave room on narrower fonts too."""
    em = sum(0.34 if c in _NARROW else 0.92 if c in _WIDE else 0.7 if c.isupper() else 0.62
             for c in text)
    return em * size


def text(x: float, y: float, s: str, *, size: float | None = None, anchor: str = "start",
         va: str = "baseline", rotate: bool = False, cls: str | None = None,
         fill: str | None = None) -> str:
    """A ``<text>`` at (x, y): ``anchor`` start|middle|end along the text, ``va``
    baseline|top|middle|bottom across it; ``rotate`` turns it to read upwards (-90°)."""
    em = size or FONT
    shift = {"baseline": 0.0, "top": ASCENT, "middle": (ASCENT - DESCENT) / 2,
             "bottom": -DESCENT}[va] * em
    x, y = (x + shift, y) if rotate else (x, y + shift)
    attrs = [f'x="{x:.2f}" y="{y:.2f}"']
    if anchor != "start":
        attrs.append(f'text-anchor="{anchor}"')
    if size is not None:
        attrs.append(f'font-size="{size:g}"')
    if rotate:
        attrs.append(f'transform="rotate(-90 {x:.2f} {y:.2f})"')
    if cls:
        attrs.append(f'class="{cls}"')
    if fill:
        attrs.append(f'fill="{fill}"')
    return f"<text {' '.join(attrs)}>{escape(s)}</text>"


# ---------------------------------------------------------------- ticks

MINUS = "\u2212"
SUPERSCRIPT = str.maketrans("-0123456789", "⁻⁰¹²³⁴⁵⁶⁷⁸⁹")


def nice_step(span: float, most: int) -> float:
    """The smallest step 1, 2 or 5 × 10^k that cuts ``span`` into at most ``most`` parts."""
    if not (np.isfinite(span) and span > 0):
        return 1.0
    k = math.floor(math.log10(span / max(most, 1)))
    for power in (k, k + 1):
        for m in (1, 2, 5):
            step = m * 10.0 ** power
            if span / step <= most * (1 + 1e-9):
                return step
    return 10.0 ** (k + 2)


def nice_ticks(lo: float, hi: float, most: int = 5) -> np.ndarray:
    """Multiples of :func:`nice_step` within [lo, hi] (a little tolerance at the ends); a
    finer 1-2-5 step where that leaves fewer than three."""
    step = nice_step(hi - lo, most)
    for _ in range(3):
        first, last = math.ceil(lo / step - 1e-9), math.floor(hi / step + 1e-9)
        if last - first >= 2:
            break
        mantissa = round(step / 10.0 ** math.floor(math.log10(step) + 1e-9))
        step *= {1: 0.5, 2: 0.5, 5: 0.4}[mantissa]
    return np.arange(first, last + 1) * step


def tick_labels(ticks: np.ndarray) -> list[str]:
    """Labels of evenly spaced ticks, as many decimals as their step needs, a true minus."""
    step = float(np.min(np.diff(ticks))) if len(ticks) > 1 else abs(float(ticks[0]) or 1.0)
    digits = max(0, -math.floor(math.log10(step) + 1e-9))
    labels = [f"{t:.{digits}f}" for t in ticks]
    return [f"{0:.{digits}f}" if float(s) == 0 else s.replace("-", MINUS) for s in labels]


def decades(lo: float, hi: float) -> np.ndarray:
    """The powers of ten within [lo, hi] (lo > 0)."""
    return 10.0 ** np.arange(math.ceil(math.log10(lo) - 1e-9),
                             math.floor(math.log10(hi) + 1e-9) + 1)


def decade_label(value: float) -> str:
    """``10⁻²`` of 0.01: a power of ten as plain text with a superscript exponent."""
    return "10" + str(round(math.log10(value))).translate(SUPERSCRIPT)


def log_minor(lo: float, hi: float) -> np.ndarray:
    """2…9 × each power of ten, within [lo, hi]."""
    d = 10.0 ** np.arange(math.floor(math.log10(lo)), math.ceil(math.log10(hi)) + 1)
    minor = (np.arange(2, 10) * d[:, None]).ravel()
    return minor[(minor >= lo) & (minor <= hi)]


# ---------------------------------------------------------------- colours

VIRIDIS = ("#440154", "#48186a", "#472d7b", "#424086", "#3b528b", "#33638d", "#2c728e",
           "#26828e", "#21918c", "#1fa088", "#28ae80", "#3fbc73", "#5ec962", "#84d44b",
           "#addc30", "#d8e219", "#fde725")
"""viridis (van der Walt and Smith, CC0) at 0, 1/16, …, 1; between them linear in RGB."""
_ANCHORS = np.array([[int(c[i:i + 2], 16) for i in (1, 3, 5)] for c in VIRIDIS], float)


def value_range(values: np.ndarray) -> tuple[float, float]:
    """(lo, hi) of the finite values for a colour scale: widened by 5 % of the value when
    they are all equal, (0, 1) when there are none."""
    v = np.asarray(values, float)
    v = v[np.isfinite(v)]
    if not v.size:
        return 0.0, 1.0
    lo, hi = float(v.min()), float(v.max())
    if hi > lo:
        return lo, hi
    pad = 0.05 * abs(lo) or 0.5
    return lo - pad, hi + pad


def viridis(t: np.ndarray) -> list[str]:
    """Hex colours of ``t`` in [0, 1] (clipped; NaN is the lowest colour)."""
    t = np.clip(np.nan_to_num(np.asarray(t, float), nan=0.0), 0.0, 1.0)
    at = np.linspace(0.0, 1.0, len(_ANCHORS))
    rgb = np.rint(np.stack([np.interp(t, at, _ANCHORS[:, i]) for i in range(3)], -1))
    return [f"#{r:02x}{g:02x}{b:02x}" for r, g, b in rgb.astype(int).reshape(-1, 3).tolist()]


# ---------------------------------------------------------------- numbers


def _f(values: np.ndarray) -> list[float]:
    """Rounded to 0.01 pt, as floats for ``"{:.2f}".format``."""
    return np.round(np.asarray(values, float), 2).tolist()


def points(x: np.ndarray, y: np.ndarray) -> str:
    """``x,y x,y …`` of a polyline or polygon."""
    return " ".join(map("{:.2f},{:.2f}".format, _f(x), _f(y)))


def _opacity(alpha: float, kind: str = "fill") -> str:
    return f' {kind}-opacity="{alpha:g}"' if alpha < 1 else ""


# ---------------------------------------------------------------- axes


@dataclass
class Scale:
    """Data interval [lo, hi] onto pixels [a, b] (b < a for y, which grows downwards)."""

    lo: float
    hi: float
    a: float
    b: float
    log: bool = False

    def __call__(self, v: Any) -> np.ndarray:
        v = np.asarray(v, float)
        if self.log:
            with np.errstate(divide="ignore", invalid="ignore"):
                v = np.where(v > 0, np.log10(np.where(v > 0, v, 1.0)), np.nan)
            lo, hi = math.log10(self.lo), math.log10(self.hi)
        else:
            lo, hi = self.lo, self.hi
        return self.a + (v - lo) / (hi - lo) * (self.b - self.a)


@dataclass
class Axis:
    """What one axis shows. ``lim`` (data units), else the data's extent with 5 % margins;
    ``ticks`` and ``labels``, else decades (log) or 1-2-5 steps; ``minor``: marks without
    labels; ``label``: the axis title; ``size``: tick label size (pt, default :data:`FONT`);
    ``rotate``: tick labels reading upwards (x); ``side``: left or right (y); ``grid``: lines
    at the major ticks; ``extent``: the data values drawn, for the automatic limits."""

    log: bool = False
    lim: tuple[float, float] | None = None
    ticks: np.ndarray | None = None
    labels: list[str] | None = None
    minor: np.ndarray | None = None
    label: str = ""
    size: float | None = None
    rotate: bool = False
    side: str = ""
    grid: bool = True
    extent: list[float] = field(default_factory=list)


@dataclass
class Handle:
    """A legend entry: ``kind`` marker|line|patch, its look and its text."""

    kind: str
    label: str
    colour: str
    shape: str = "o"
    dash: str | None = None
    alpha: float = 1.0


class Axes:
    """One panel of ``box`` = (left, top, width, height) pt. Draw, then :meth:`render`."""

    def __init__(self, box: tuple[float, float, float, float]) -> None:
        self.box = box
        self.x, self.y = Axis(side="bottom"), Axis(side="left")
        self.parts: list[Callable[[Scale, Scale], str]] = []  # drawn when the scales are known
        self.obstacles: list[np.ndarray] = []  # (n, 2) data points a legend should avoid
        self.handles: list[Handle] = []
        self.title = ""
        self.legend_at: tuple[str, int] | None = None

    # ----- scales

    def sx(self) -> Scale:
        left, _, width, _ = self.box
        return Scale(*self._lim(self.x), left, left + width, self.x.log)

    def sy(self) -> Scale:
        _, top, _, height = self.box
        return Scale(*self._lim(self.y), top + height, top, self.y.log)

    @staticmethod
    def _lim(axis: Axis) -> tuple[float, float]:
        """The set limits, else the data's with 5 % margins (in log10 on a log axis)."""
        if axis.lim is not None:
            return axis.lim
        v = np.array(axis.extent, float)
        v = v[np.isfinite(v) & ((v > 0) if axis.log else True)]
        if axis.log:
            v = np.log10(v)
        lo, hi = (float(v.min()), float(v.max())) if v.size else (0.0, 1.0)
        pad = (hi - lo) * 0.05 if hi > lo else 0.5
        lo, hi = lo - pad, hi + pad
        return (10.0 ** lo, 10.0 ** hi) if axis.log else (lo, hi)

    def _data(self, x: Any, y: Any) -> tuple[np.ndarray, np.ndarray]:
        x, y = np.asarray(x, float).ravel(), np.asarray(y, float).ravel()
        self.x.extent += x.tolist()
        self.y.extent += y.tolist()
        return x, y

    # ----- drawing (data units)

    def markers(self, x: Any, y: Any, colour: str | Sequence[str], *, shape: str = "o",
                size: float = 4.5, edge: str | None = None, edge_width: float = 0.5,
                label: str | None = None) -> None:
        """Markers of ``size`` pt (circle ``o`` or square ``s``) centred on (x, y), one colour
        or one per point, in ``<g class="markers">``; not where x or y is not drawable (nor
        their legend entry, when none is)."""
        x, y = self._data(x, y)
        colours = [colour] * len(x) if isinstance(colour, str) else list(colour)

        def draw(sx: Scale, sy: Scale) -> str:
            px, py = sx(x), sy(y)
            keep = np.isfinite(px) & np.isfinite(py)
            own = [c for c, k in zip(colours, keep) if k]
            return _marker_group(px[keep], py[keep], shape, size, own, edge, edge_width)

        self.parts.append(draw)
        keep = np.isfinite(x) & np.isfinite(y)
        self.obstacles.append(np.column_stack([x[keep], y[keep]]))
        if label is not None and keep.any():  # a legend entry for what is drawn
            self.handles.append(Handle("marker", label, colours[0] if colours else INK, shape))

    def line(self, x: Any, y: Any, colour: str, *, width: float = 1.0,
             dash: str | None = None, label: str | None = None) -> None:
        """A polyline through (x, y); ``dash`` an SVG dash array (e.g. ``"3.7 1.6"``)."""
        x, y = self._data(x, y)
        d = f' stroke-dasharray="{dash}"' if dash else ""
        self.parts.append(lambda sx, sy: f'<polyline class="line" points="{points(sx(x), sy(y))}"'
                          f' fill="none" stroke="{colour}" stroke-width="{width:g}"{d}/>')
        self.obstacles.append(np.column_stack([x, y]))
        if label is not None:
            self.handles.append(Handle("line", label, colour, dash=dash))

    def hline(self, y: float, colour: str, *, width: float = 1.0, dash: str | None = None,
              label: str | None = None) -> None:
        """A line across the panel at ``y``."""
        self.y.extent.append(y)
        self._across(lambda sx, sy: (sx.a, sy(y), sx.b, sy(y)), colour, width, dash, label)

    def vline(self, x: float, colour: str, *, width: float = 1.0, dash: str | None = None,
              label: str | None = None) -> None:
        """A line from the bottom to the top of the panel at ``x``."""
        self.x.extent.append(x)
        self._across(lambda sx, sy: (sx(x), sy.a, sx(x), sy.b), colour, width, dash, label)

    def _across(self, ends: Callable[[Scale, Scale], tuple], colour: str, width: float,
                dash: str | None, label: str | None) -> None:
        d = f' stroke-dasharray="{dash}"' if dash else ""
        self.parts.append(lambda sx, sy: '<line class="rule" x1="{:.2f}" y1="{:.2f}" x2="{:.2f}"'
                          ' y2="{:.2f}"'.format(*_f(ends(sx, sy)))
                          + f' stroke="{colour}" stroke-width="{width:g}"{d}/>')
        if label is not None:
            self.handles.append(Handle("line", label, colour, dash=dash))

    def steps(self, edges: np.ndarray, counts: np.ndarray, colour: str, *, alpha: float = 0.55,
              label: str | None = None) -> None:
        """A filled step outline (a histogram) of ``counts`` between the ``edges`` from 0."""
        x = np.repeat(edges, 2)
        y = np.concatenate([[0.0], np.repeat(counts, 2), [0.0]])
        self._data(x, y)
        self.parts.append(lambda sx, sy: f'<polygon class="steps" points="{points(sx(x), sy(y))}"'
                          f' fill="{colour}"{_opacity(alpha)} stroke="{colour}"'
                          f'{_opacity(alpha, "stroke")} stroke-width="0.8"/>')
        mid = (edges[:-1] + edges[1:]) / 2
        self.obstacles.append(np.column_stack([np.repeat(mid, 5),
                                               (counts[:, None] * np.linspace(0, 1, 5)).ravel()]))
        if label is not None:
            self.handles.append(Handle("patch", label, colour, alpha=alpha))

    def xerrorbars(self, x: Any, y: Any, err: Any, colour: str, *, cap: float = 2.0,
                   width: float = 1.0) -> None:
        """Horizontal bars x ± err at each y with caps of half-height ``cap`` pt, one
        ``<g class="errorbar">`` of three lines each (bar, left cap, right cap)."""
        x, y, err = (np.asarray(a, float) for a in (x, y, err))
        self._data(np.concatenate([x - err, x + err]), np.concatenate([y, y]))
        line = '<line x1="{0:.2f}" y1="{1:.2f}" x2="{2:.2f}" y2="{3:.2f}"/>'

        def draw(sx: Scale, sy: Scale) -> str:
            ends = zip(_f(sx(x - err)), _f(sx(x + err)), _f(sy(y)))
            bars = [line.format(a, c, b, c) + line.format(a, c - cap, a, c + cap)
                    + line.format(b, c - cap, b, c + cap) for a, b, c in ends]
            return (f'<g class="errorbars" stroke="{colour}" stroke-width="{width:g}">'
                    + "".join(f'<g class="errorbar">{b}</g>' for b in bars) + "</g>")

        self.parts.append(draw)
        self.obstacles.append(np.column_stack([x, y]))

    def legend(self, loc: str = "best", ncol: int = 1) -> None:
        """A legend of the labelled drawings: ``loc`` upper|lower right|left, or ``best``
        (the corner whose box covers the fewest data points)."""
        self.legend_at = (loc, ncol)

    # ----- rendering

    def render(self, cls: str = "panel") -> str:
        """The panel as ``<g class=cls>``: grid, data, frame, ticks, labels, title, legend."""
        left, top, width, height = self.box
        sx, sy = self.sx(), self.sy()
        xt, xl = _ticks(self.x, sx, width / 36)
        yt, yl = _ticks(self.y, sy, height / 20)
        out = [f'<g class="{cls}">']
        grid = ([f"M{p:.2f} {top:.2f}V{top + height:.2f}" for p in _f(sx(xt))] * self.x.grid
                + [f"M{left:.2f} {p:.2f}H{left + width:.2f}" for p in _f(sy(yt))] * self.y.grid)
        if grid:
            out.append(f'<path class="grid" d="{"".join(grid)}" stroke="{GRID}" '
                       'stroke-opacity="0.3" stroke-width="0.8" fill="none"/>')
        out += [draw(sx, sy) for draw in self.parts]
        out.append(f'<rect class="frame" x="{left:.2f}" y="{top:.2f}" width="{width:.2f}" '
                   f'height="{height:.2f}" fill="none" stroke="{INK}" stroke-width="0.8"/>')
        out += _axis_svg(self.x, sx(xt), xl, self.box, horizontal=True)
        out += _axis_svg(self.y, sy(yt), yl, self.box, horizontal=False,
                         minor=None if self.y.minor is None else sy(self.y.minor))
        if self.title:
            out.append(text(left + width / 2, top - TITLE_PAD, self.title, size=TITLE,
                            anchor="middle", cls="title"))
        if self.legend_at and self.handles:
            out.append(self._legend_svg(*self.legend_at))
        return "".join(out) + "</g>"

    def _legend_svg(self, loc: str, ncol: int) -> str:
        em = SMALL
        n = len(self.handles)
        ncol = max(1, min(ncol, n))
        nrow = math.ceil(n / ncol)
        cols = [self.handles[c * nrow:(c + 1) * nrow] for c in range(ncol)]  # column-major
        widths = [2.8 * em + max(text_width(h.label, em) for h in c) for c in cols if c]
        w = 0.8 * em + sum(widths) + 2 * em * (len(widths) - 1)
        h = 0.8 * em + nrow * em + (nrow - 1) * 0.5 * em
        x0, y0 = self._legend_corner(loc, w, h)
        out = [f'<g class="legend" font-size="{em:g}"><rect x="{x0:.2f}" y="{y0:.2f}" '
               f'width="{w:.2f}" height="{h:.2f}" rx="2" fill="#ffffff" fill-opacity="0.8" '
               'stroke="#cccccc" stroke-width="0.8"/>']
        cx = x0 + 0.4 * em
        for c, cw in zip(cols, widths):
            for r, hd in enumerate(c):
                cy = y0 + 0.4 * em + r * 1.5 * em + em / 2
                out.append(_handle_svg(hd, cx, cy, em))
                out.append(text(cx + 2.8 * em, cy, hd.label, va="middle"))
            cx += cw + 2 * em
        return "".join(out) + "</g>"

    def _legend_corner(self, loc: str, w: float, h: float) -> tuple[float, float]:
        left, top, width, height = self.box
        pad = 0.5 * SMALL
        corners = {"upper right": (left + width - pad - w, top + pad),
                   "upper left": (left + pad, top + pad),
                   "lower left": (left + pad, top + height - pad - h),
                   "lower right": (left + width - pad - w, top + height - pad - h)}
        if loc != "best":
            return corners[loc]
        data = np.concatenate(self.obstacles) if self.obstacles else np.zeros((0, 2))
        px, py = self.sx()(data[:, 0]), self.sy()(data[:, 1])

        def covered(corner: tuple[float, float]) -> int:
            x0, y0 = corner
            return int(((px >= x0) & (px <= x0 + w) & (py >= y0) & (py <= y0 + h)).sum())

        return min(corners.values(), key=covered)  # first of the least covered


def _ticks(axis: Axis, scale: Scale, most: float) -> tuple[np.ndarray, list[str]]:
    """The axis's ticks and labels: as set, else decades (log) or :func:`nice_ticks`."""
    lo, hi = scale.lo, scale.hi
    if axis.ticks is not None:
        ticks = np.asarray(axis.ticks, float)
        return ticks, axis.labels if axis.labels is not None else tick_labels(ticks)
    if axis.log:
        ticks = decades(lo, hi)
        return ticks, [decade_label(t) for t in ticks]
    ticks = nice_ticks(lo, hi, max(2, int(most)))
    return ticks, tick_labels(ticks)


def _axis_svg(axis: Axis, at: np.ndarray, labels: list[str],
              box: tuple[float, float, float, float], *, horizontal: bool,
              minor: np.ndarray | None = None) -> list[str]:
    """Tick marks (major and minor, one path each), tick labels, the axis label."""
    left, top, width, height = box
    size = axis.size or FONT
    out = []
    if horizontal:
        y = top + height
        marks = [(at, TICK, 0.8)] + ([(minor, MINOR, 0.6)] if minor is not None else [])
        out += [_marks(f"M{{:.2f}} {y:.2f}v{length:g}", where, w) for where, length, w in marks]
        below = y + TICK + PAD
        out += [text(p, below, s, size=axis.size, anchor="end" if axis.rotate else "middle",
                     va="middle" if axis.rotate else "top", rotate=axis.rotate, cls="xtick")
                for p, s in zip(_f(at), labels)]
        depth = (max((text_width(s, size) for s in labels), default=0.0) if axis.rotate
                 else ASCENT * size)
        if axis.label:
            out.append(text(left + width / 2, below + depth + LABEL_PAD, axis.label,
                            anchor="middle", va="top", cls="xlabel"))
        return out
    right = axis.side == "right"
    x, sign = (left + width, 1.0) if right else (left, -1.0)
    marks = [(at, TICK, 0.8)] + ([(minor, MINOR, 0.6)] if minor is not None else [])
    out += [_marks(f"M{x:.2f} {{:.2f}}h{sign * length:g}", where, w)
            for where, length, w in marks]
    beside = x + sign * (TICK + PAD)
    out += [text(beside, p, s, size=axis.size, anchor="start" if right else "end", va="middle",
                 cls="ytick") for p, s in zip(_f(at), labels)]
    if axis.label:
        reach = max((text_width(s, size) for s in labels), default=0.0) + LABEL_PAD
        base = beside + sign * reach + (ASCENT * FONT if right else -DESCENT * FONT)
        out.append(text(base, top + height / 2, axis.label, anchor="middle", rotate=True,
                        cls="ylabel"))
    return out


def _marks(move: str, at: np.ndarray, width: float) -> str:
    """One path of tick marks, ``move`` formatted with each position (none: no path)."""
    d = "".join(map(move.format, _f(at)))
    return f'<path class="ticks" d="{d}" stroke="{INK}" stroke-width="{width:g}"/>' if d else ""


def _marker_group(px: np.ndarray, py: np.ndarray, shape: str, size: float,
                  colours: list[str], edge: str | None, edge_width: float) -> str:
    one = len(set(colours)) <= 1
    head = f'<g class="markers" fill="{colours[0]}"' if one and colours else '<g class="markers"'
    if edge:
        head += f' stroke="{edge}" stroke-width="{edge_width:g}"'
    fills = [""] * len(colours) if one else [f' fill="{c}"' for c in colours]
    if shape == "s":
        e = size / 2
        cells = map(f'<rect x="{{:.2f}}" y="{{:.2f}}" width="{size:g}" height="{size:g}"{{}}/>'
                    .format, _f(px - e), _f(py - e), fills)
    else:
        cells = map(f'<circle cx="{{:.2f}}" cy="{{:.2f}}" r="{size / 2:g}"{{}}/>'.format,
                    _f(px), _f(py), fills)
    return head + ">" + "".join(cells) + "</g>"


def _handle_svg(h: Handle, x: float, y: float, em: float) -> str:
    """A legend entry's sample, 2 em wide from x, centred on y."""
    if h.kind == "marker":
        return _marker_group(np.array([x + em]), np.array([y]), h.shape, 4.5, [h.colour],
                             None, 0.0).replace('class="markers"', 'class="sample"')
    if h.kind == "line":
        d = f' stroke-dasharray="{h.dash}"' if h.dash else ""
        return (f'<path d="M{x:.2f} {y:.2f}h{2 * em:g}" stroke="{h.colour}" stroke-width="1"'
                f"{d}/>")
    return (f'<rect x="{x:.2f}" y="{y - 0.35 * em:.2f}" width="{2 * em:g}" '
            f'height="{0.7 * em:g}" fill="{h.colour}"{_opacity(h.alpha)}/>')


# ---------------------------------------------------------------- figure


class Figure:
    """A figure ``width`` × ``height`` inches of panels; :meth:`svg` writes it."""

    def __init__(self, width: float, height: float) -> None:
        self.width, self.height = width * PT, height * PT
        self.panels: list[tuple[Axes, str]] = []

    def axes(self, box: tuple[float, float, float, float], cls: str = "panel") -> Axes:
        """A panel at ``box`` (left, top, width, height) pt."""
        ax = Axes(box)
        self.panels.append((ax, cls))
        return ax

    def grid(self, rows: int, cols: int, margins: tuple[float, ...]) -> list[list[tuple]]:
        """Boxes (pt) of rows × cols equal panels; ``margins`` (inches): left, right,
        bottom, top, and the gaps between rows and between columns."""
        left, right, bottom, top, hgap, wgap = (m * PT for m in margins)
        h = (self.height - top - bottom - (rows - 1) * hgap) / rows
        w = (self.width - left - right - (cols - 1) * wgap) / cols
        return [[(left + c * (w + wgap), top + r * (h + hgap), w, h) for c in range(cols)]
                for r in range(rows)]

    def colorbar(self, box: tuple[float, float, float, float], lo: float, hi: float,
                 label: str, steps: int = 64) -> Axes:
        """A vertical viridis bar for [lo, hi] (lo < hi, see :func:`value_range`) with ticks
        and ``label`` on its right."""
        ax = self.axes(box, "panel colorbar")
        left, top, width, height = box
        ax.x.lim, ax.y.lim = (0.0, 1.0), (lo, hi)
        ax.x.ticks, ax.x.labels, ax.x.grid, ax.y.grid = np.array([]), [], False, False
        ax.y.side, ax.y.label = "right", label
        cell = height / steps
        ys = _f(top + height - cell * np.arange(1, steps + 1))
        colours = viridis((np.arange(steps) + 0.5) / steps)
        gradient = '<g class="gradient" shape-rendering="crispEdges">' + "".join(
            f'<rect x="{left:.2f}" y="{y:.2f}" width="{width:.2f}" height="{cell + 0.5:.2f}" '
            f'fill="{c}"/>' for y, c in zip(ys, colours)) + "</g>"
        ax.parts.append(lambda sx, sy: gradient)
        return ax

    def svg(self, cls: str = "figure") -> str:
        """The ``<svg>`` element (no XML prolog: it is inlined in HTML)."""
        w, h = self.width, self.height
        head = (f'<svg xmlns="http://www.w3.org/2000/svg" class="{cls}" width="{w:.2f}pt" '
                f'height="{h:.2f}pt" viewBox="0 0 {w:.2f} {h:.2f}" font-family="sans-serif" '
                f'font-size="{FONT:g}"><rect width="100%" height="100%" fill="#ffffff"/>')
        return head + "".join(ax.render(cls) for ax, cls in self.panels) + "</svg>"
