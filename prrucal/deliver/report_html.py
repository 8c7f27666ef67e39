"""HTML pieces of the calibration report: escaping, number cells, tables, figures, the
page's style, and reading a section of a YAML mapping."""

from __future__ import annotations

import html
import math
from typing import Any

from . import report_plots as plots


def part(data: Any, key: str) -> dict[str, Any]:
    """``data[key]`` when both are mappings (a YAML section), else an empty one."""
    value = data.get(key) if isinstance(data, dict) else None
    return value if isinstance(value, dict) else {}


def esc(value: Any) -> str:
    return html.escape(str(value), quote=True)


def mm_cell(value: float | None, digits: int = 4) -> str:
    """A table cell of a length (mm) with its exact value in ``data-value``."""
    if value is None:
        return "<td>—</td>"
    return f'<td class="num" data-value="{value!r}">{value:.{digits}f}</td>'


def html_table(head: list[str], rows: list[list[str]], cls: str = "") -> str:
    """Rows are lists of ready ``<td>``/``<th>`` cells or plain text (escaped); no header
    row when every ``head`` is empty."""
    def cell(c: str) -> str:
        return c if c.startswith(("<td", "<th")) else f"<td>{esc(c)}</td>"

    thead = ("<thead><tr>" + "".join(f"<th>{esc(h)}</th>" for h in head) + "</tr></thead>"
             if any(head) else "")
    body = "".join("<tr>" + "".join(map(cell, r)) + "</tr>" for r in rows)
    return f'<table class="{cls}">{thead}<tbody>{body}</tbody></table>'


def html_figure(fid: str, fig: Any, caption: str) -> str:
    """A matplotlib figure as inline SVG (its ids prefixed by ``fid``) with its caption."""
    return (f'<figure id="{fid}" class="plot">{plots.to_svg(fig, fid)}'
            f"<figcaption>{caption}</figcaption></figure>")


def length_angle(value: dict[str, Any]) -> str:
    """``0.5 mm / 2 mrad`` of a calibration's {length: mm, angle: deg}."""
    angle = value.get("angle")
    return (f"{num(value.get('length'))} mm / "
            + (f"{math.radians(angle) * 1e3:.4g} mrad" if isinstance(angle, (int, float))
               else "—"))


def num(v: Any) -> str:
    return f"{v:.4g}" if isinstance(v, (int, float)) else "—"


CSS = """
body{font-family:system-ui,Helvetica,Arial,sans-serif;font-size:10pt;max-width:180mm;
margin:1em auto;padding:0 1em;color:#111}
h1{font-size:16pt;margin-bottom:.2em}h2{font-size:12pt;border-bottom:1px solid #ccc;
margin-top:1.4em;break-after:avoid}
table{border-collapse:collapse;margin:.6em 0;font-size:8.5pt;break-inside:avoid}
td,th{border:1px solid #ddd;padding:2px 6px;text-align:left;vertical-align:top}
td.num{text-align:right;font-variant-numeric:tabular-nums}
table.summary td:first-child{font-weight:600;white-space:nowrap}
figure{margin:.6em 0;break-inside:avoid}figure svg{width:100%;height:auto}
figcaption{font-size:8.5pt;color:#444}
h3{font-size:10pt;margin:.8em 0 .2em;break-after:avoid}
div.limbs{display:flex;flex-wrap:wrap;gap:4px 12px}
table.params{font-size:7pt;margin:0}table.params td,table.params th{padding:1px 3px}
ul.why{font-size:8pt}
section.verdict{border:2px solid #888;padding:.2em .8em;margin:.8em 0}
section.verdict.accepted{border-color:#2e7d32}section.verdict.rejected{border-color:#c62828}
section.verdict h2{border:none;margin-top:.3em}
@page{size:A4;margin:15mm}
@media print{body{max-width:none;margin:0;padding:0}}
"""
