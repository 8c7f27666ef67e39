"""The drawing of the machine on the robot.yaml page, from a robot.yaml (matplotlib, SVG).

Top and side views of the nominal machine at its reference pose, every length from the
model: the base circle of the slider axes A1..A3 (radius r1), the platform circle of the U
centres B1..B3 (r2), the links (l1, l2), the reference height h, the targets (in {B},
placed at the reference pose) and the base references (in {A}), with their names.

    python docs/machine_drawing.py [ROBOT.yaml] [-o docs/machine.svg]

writes the page's drawing of the sample robot (the default); ``tests/test_docs.py`` checks
that the committed file is what this script draws.
"""

from __future__ import annotations

import argparse
import io
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
OUTPUT = ROOT / "docs" / "machine.svg"
SLIDER, PLATFORM, LINK, TARGET, REFERENCE = "#1f4e9c", "#b35900", "#555555", "#c0392b", "#1e8449"


def joints(robot: object) -> dict[str, np.ndarray]:
    """Per limb (rows), in {A} at the reference pose (mm): the slider axis's foot A_i, the
    R1 axis S_i on the slider, the R2 axis C_i and the U centre B_i (DESIGN's table)."""
    from prrucal.model.robot import LIMB_AZIMUTHS

    r1, r2, h = robot.base_radius, robot.platform_radius, robot.reference_height
    radial = np.stack([np.cos(LIMB_AZIMUTHS), np.sin(LIMB_AZIMUTHS), 0 * LIMB_AZIMUTHS], 1)
    up = np.array([0.0, 0.0, 1.0])
    return {"A": r1 * radial, "S": r1 * radial + robot.d_ref * up,
            "C": r2 * radial + (h - robot.link2) * up, "B": r2 * radial + h * up}


def _label(ax: object, xy: np.ndarray, text: str, color: str, offset: tuple[float, float]
           ) -> None:
    ax.annotate(text, xy, xytext=offset, textcoords="offset points", color=color,
                fontsize=9, ha="center", va="center")


def _top(ax: object, robot: object, j: dict[str, np.ndarray]) -> None:
    """The view from above: circles, limbs, A_i, B_i, targets, base references, {A}."""
    t = np.linspace(0, 2 * np.pi, 200)
    for r, color, name, angle in ((robot.base_radius, SLIDER, "r1", 3.4),
                                  (robot.platform_radius, PLATFORM, "r2", 2.6)):
        ax.plot(r * np.cos(t), r * np.sin(t), "--", color=color, lw=0.8)
        tip = r * np.array([np.cos(angle), np.sin(angle)])
        ax.annotate("", tip, (0, 0), arrowprops={"arrowstyle": "->", "color": color, "lw": 0.8})
        _label(ax, 0.6 * tip, f"{name} = {r:g}", color, (0, 8))
    for i in range(3):
        a, b = j["A"][i], j["B"][i]
        ax.plot([a[0], b[0]], [a[1], b[1]], color=LINK, lw=2.5, solid_capstyle="round")
        ax.plot(*a[:2], "o", color=SLIDER, ms=7)
        ax.plot(*b[:2], "o", color=PLATFORM, ms=5)
        out = a[:2] / np.linalg.norm(a[:2])
        _label(ax, a[:2], f"A{i + 1}", SLIDER, tuple(14 * out + [0, 10]))
        _label(ax, b[:2], f"B{i + 1}", PLATFORM, tuple(-14 * out))
    tri = np.vstack([j["B"][:, :2], j["B"][:1, :2]])
    ax.plot(tri[:, 0], tri[:, 1], color=PLATFORM, lw=1)
    _points(ax, robot, 0, 1)
    ax.annotate("", (90, 0), (0, 0), arrowprops={"arrowstyle": "->", "lw": 1})
    ax.annotate("", (0, 90), (0, 0), arrowprops={"arrowstyle": "->", "lw": 1})
    _label(ax, np.array([90.0, 0.0]), "x", "black", (8, -6))
    _label(ax, np.array([0.0, 90.0]), "y", "black", (-7, 6))
    ax.set_title("top view, reference pose (mm)", fontsize=10)


def _points(ax: object, robot: object, u: int, v: int) -> None:
    """Targets (at the reference pose) and base references projected on axes u, v; points
    that fall on one another share a label."""
    h = np.array([0.0, 0.0, robot.reference_height])
    kinds = ((robot.targets, h, "^", TARGET, (0, 10)),
             (robot.base_references, 0 * h, "s", REFERENCE, (0, -12)))
    for points, shift, marker, color, offset in kinds:
        at: dict[tuple[float, float], list[str]] = {}
        for name, p in points.items():
            q = (p + shift)[[u, v]]
            ax.plot(*q, marker, color=color, ms=7)
            at.setdefault(tuple(np.round(q, 3)), []).append(name)
        for q, names in at.items():
            _label(ax, np.array(q), ", ".join(names), color, offset)


def _side(ax: object, robot: object, j: dict[str, np.ndarray]) -> None:
    """Limb 1's vertical plane (x, z): slider axis and its stroke, R1, R2, U, the links,
    the platform at the reference height."""
    r1, h = robot.base_radius, robot.reference_height
    lo, hi = robot.actuator_limits
    s, c, b = (j[k][0] for k in "SCB")
    ax.axhline(0, color="black", lw=1)
    ax.plot([r1, r1], [0, hi + 20], color=SLIDER, lw=1.2)
    ax.plot([r1, r1], [lo, hi], color=SLIDER, lw=6, alpha=0.25, solid_capstyle="butt")
    _label(ax, np.array([r1, hi + 20]), "A1: slider axis (P)", SLIDER, (-10, 8))
    _label(ax, np.array([r1, (lo + hi) / 2]), f"stroke {lo:g}–{hi:g}", SLIDER, (44, 0))
    ax.plot([s[0], c[0], b[0]], [s[2], c[2], b[2]], color=LINK, lw=2.5,
            solid_capstyle="round")
    for p, name, off in ((s, "R1", (16, -4)), (c, "R2", (-16, -2)), (b, "U (B1)", (-24, 8))):
        ax.plot(p[0], p[2], "o", color=PLATFORM if name.startswith("U") else LINK, ms=6)
        _label(ax, p[[0, 2]], name, LINK, off)
    _label(ax, (s[[0, 2]] + c[[0, 2]]) / 2, f"l1 = {robot.link1:g}", LINK, (26, 0))
    _label(ax, (c[[0, 2]] + b[[0, 2]]) / 2, f"l2 = {robot.link2:g}", LINK, (-30, 0))
    x = np.array([-robot.platform_radius / 2, robot.platform_radius])
    ax.plot(x, [h, h], color=PLATFORM, lw=3)
    ax.annotate("", (-40, h), (-40, 0), arrowprops={"arrowstyle": "<->", "lw": 0.8})
    _label(ax, np.array([-40.0, h / 2]), f"h = {h:g}", "black", (26, 0))
    ax.axhline(h, color=PLATFORM, lw=0.5, ls=":")
    _label(ax, np.array([r1, s[2]]), f"d = {robot.d_ref:.1f}", SLIDER, (40, -10))
    _points(ax, robot, 0, 2)
    ax.set_ylim(-40, h + max(p[2] for p in robot.targets.values()) + 40)
    ax.set_title("side view of limb 1, x–z (mm)", fontsize=10)


def _legend() -> list[object]:
    from matplotlib.lines import Line2D

    def mark(marker: str, color: str, text: str) -> object:
        return Line2D([], [], marker=marker, color=color, ls="", ms=7, label=text)

    return [mark("o", SLIDER, "A1..A3: slider axes (vertical), radius r1"),
            mark("o", PLATFORM, "B1..B3: U-joint centres, radius r2"),
            mark("^", TARGET, "targets (robot.yaml targets, in {B})"),
            mark("s", REFERENCE, "base references (robot.yaml base_references, in {A})")]


def draw(robot: object) -> str:
    """The SVG text of the drawing (text as text, no date: the same file on every run)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    j = joints(robot)
    with plt.rc_context({"svg.fonttype": "none", "svg.hashsalt": "prrucal",
                         "font.family": "sans-serif"}):
        fig, (top, side) = plt.subplots(1, 2, figsize=(11, 5.2),
                                        gridspec_kw={"width_ratios": [1, 1]})
        _top(top, robot, j)
        _side(side, robot, j)
        for ax in (top, side):
            ax.set_aspect("equal")
            ax.tick_params(labelsize=8)
        fig.legend(handles=_legend(), loc="lower center", ncol=2, fontsize=8, frameon=False)
        fig.tight_layout(rect=(0, 0.1, 1, 1))
        buf = io.StringIO()
        fig.savefig(buf, format="svg", metadata={"Date": None})
        plt.close(fig)
    return buf.getvalue()


def main(argv: list[str] | None = None) -> None:
    sys.path.insert(0, str(ROOT))
    from prrucal.model.robot import load_robot, sample_robot_path

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("robot", nargs="?", default=str(sample_robot_path()))
    parser.add_argument("-o", "--output", default=str(OUTPUT))
    args = parser.parse_args(argv)
    Path(args.output).write_text(draw(load_robot(args.robot)), encoding="utf-8")


if __name__ == "__main__":
    main()
