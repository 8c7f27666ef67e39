"""The parameter sections of the calibration report: the identified parameters drawn and
listed with both standard errors, the others summarised (how many, why), and the appendix
(every parameter, base parameters, combinations, correlations, what absorbs the held ones).
Parameters are read from the calibration YAML as written, field by field, so older and newer
files both work."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..fit.calibration import SIGMA_DATA, SIGMA_POSTERIOR, Calibration
from . import report_plots as plots
from .report_html import esc, html_figure, html_table, length_angle, num, part


def parameter_kind(row: dict[str, Any]) -> str:
    """``measured`` (identified, with a standard error), ``combination`` or ``held``."""
    status = str(row.get("status", "")).lower()
    if status.startswith("combination"):
        return "combination"
    if status.startswith("identified") and isinstance(row.get("std_error"), (int, float)):
        return "measured"
    return "held"


def _parameter_rows(calibration: Calibration) -> list[dict[str, Any]]:
    """The YAML's parameter rows (minus passive offsets, never identified), plot units."""
    passive = {p.name for p in calibration.model.catalogue if p.passive_offset}
    out = []
    for row in calibration.data.get("parameters") or []:
        if not isinstance(row, dict) or row.get("name") in passive:
            continue
        angle = row.get("unit") == "deg"
        scale = math.pi / 180 * 1e3 if angle else 1.0
        sigma = row.get("std_error")
        out.append({**row, "angle": angle, "kind": parameter_kind(row), "scale": scale,
                    "value": float(row.get("deviation") or 0.0) * scale,
                    "sigma": None if not isinstance(sigma, (int, float)) else sigma * scale,
                    "label": str(row["name"])})
    return out


def _by_limb(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    limbs: dict[str, list[dict[str, Any]]] = {}
    for r in rows:
        limbs.setdefault(str(r["name"]).split(".", 1)[0], []).append(r)
    return [{"title": f"limb {name[1:]}" if name[:1] == "L" else name, "rows": rows}
            for name, rows in limbs.items()]


def _parameter_tables(rows: list[dict[str, Any]]) -> str:
    """One compact table per limb, side by side, and why the held ones are held."""
    def cells(r: dict[str, Any]) -> list[str]:
        bound, data = r.get("bias_bound"), r.get("std_error_data")
        return [r["name"], "mrad" if r["angle"] else "mm",
                f"{r['value']:+.4f}" if r["kind"] != "held" else "0 (held)",
                "—" if r["sigma"] is None or r["kind"] != "measured" else f"{r['sigma']:.4f}",
                "—" if not isinstance(data, (int, float)) or r["kind"] == "held"
                else f"{data * r['scale']:.4g}",
                "—" if not isinstance(bound, (int, float)) else f"{bound * r['scale']:.4f}",
                str(r.get("status", ""))]

    tables = "".join(html_table(["parameter", "unit", "deviation", SIGMA_POSTERIOR, SIGMA_DATA,
                             "bias bound", "status"],
                            [cells(r) for r in limb["rows"]], "params")
                     for limb in _by_limb(rows))
    return f'<div class="limbs">{tables}</div>' + _held_reasons(rows)


def _held_reasons(rows: list[dict[str, Any]]) -> str:
    why: dict[str, list[str]] = {}
    for r in rows:
        if r["kind"] == "held":
            why.setdefault(str(r.get("held_because") or "not identifiable from these poses"),
                           []).append(r["name"])
    reasons = "".join(f"<li>held, {esc(k)}: {esc(', '.join(v))}</li>" for k, v in why.items())
    return f'<ul class="why">{reasons}</ul>' if reasons else ""


def parameters_section(calibration: Calibration) -> str:
    """The identified parameters drawn and listed with both σ's; the rest summarised (how
    many and why), their tables in the appendix."""
    rows = _parameter_rows(calibration)
    if not rows:
        return "<h2>Parameters</h2><p>The calibration lists no parameters.</p>"
    counts = {k: sum(r["kind"] == k for r in rows) for k in ("measured", "combination", "held")}
    measured = [r for r in rows if r["kind"] == "measured"]
    summary = (f"<p>{len(rows)} geometric parameters: <strong>{counts['measured']} "
               f"identified on their own</strong> ({SIGMA_DATA} and bias bound within the "
               f"tolerance; drawn and listed below), {counts['combination']} known only in "
               "combinations (the data fix combinations of them, not each alone: correcting "
               "the machine by one of them is not justified, but the model uses them all and "
               f"the held-out figures above are its accuracy), and {counts['held']} held at "
               "nominal (why: in the appendix). Lengths mm, angles mrad; "
               f"{SIGMA_POSTERIOR}: the estimate's standard error with the robot's "
               f"tolerances as a prior; {SIGMA_DATA}: what the measurements alone "
               "determine.</p>")
    figure = (html_figure("plot-parameters", plots.parameters(measured),
                      f"The {counts['measured']} identified deviations from nominal with "
                      f"±2σ bars ({SIGMA_POSTERIOR}), lengths in mm and angles in mrad, each "
                      f"on its own scale. Not drawn: {counts['combination']} parameters known "
                      f"only in combinations and {counts['held']} held at nominal (see the "
                      "appendix).")
              + _identified_table(measured) if measured else
              "<p>No parameter is identified on its own; the appendix says what is "
              "known.</p>")
    return ("<h2>Parameters</h2>" + summary + figure + _prior_check(calibration.data))


def _identified_table(rows: list[dict[str, Any]]) -> str:
    def cells(r: dict[str, Any]) -> list[str]:
        data, bound = r.get("std_error_data"), r.get("bias_bound")
        return [r["name"], "mrad" if r["angle"] else "mm", f"{r['value']:+.4f}",
                f"{r['sigma']:.4f}",
                "—" if not isinstance(data, (int, float)) else f"{data * r['scale']:.4g}",
                "—" if not isinstance(bound, (int, float)) else f"{bound * r['scale']:.4f}",
                str(r.get("meaning") or "")]

    return html_table(["parameter", "unit", "deviation", SIGMA_POSTERIOR, SIGMA_DATA,
                   "bias bound", "meaning"], [cells(r) for r in rows], "identified")


def appendix(calibration: Calibration) -> str:
    """Every parameter, the combinations (base parameters), correlations, what absorbs the
    held ones."""
    rows = _parameter_rows(calibration)
    if not rows:
        return ""
    return ("<h2>Appendix: all parameters</h2><p>Lengths mm, angles mrad; "
            f"{SIGMA_POSTERIOR} is shown for the identified parameters only; bias bound: what "
            "the held parameters at their tolerance can push into the estimate.</p>"
            + _parameter_tables(rows) + _base_parameters(calibration.data)
            + _known(calibration, rows) + _correlations(calibration.data)
            + _unidentifiable(calibration))


def _base_parameters(data: dict[str, Any]) -> str:
    """The calibration's ``base_parameters``: each combination the data determine, its
    terms (|β| ≥ 0.01), value, σ and bias bound."""
    items = [b for b in data.get("base_parameters") or [] if isinstance(b, dict)]
    if not items:
        return ""

    def terms(b: dict[str, Any]) -> str:
        return " ".join(f"{t.get('beta', 0.0):+.3f}·{t.get('name', '?')}"
                        for t in b.get("terms") or [] if isinstance(t, dict))

    rows = [[str(b.get("independent", "—")), terms(b), num(b.get("value")), num(b.get("sigma")),
             num(b.get("bias_bound"))] for b in items]
    return ("<h3>Base parameters (the combinations the data determine)</h3>"
            + html_table(["independent", "combination", "value", "σ", "bias bound"], rows,
                     "base"))


def _prior_check(data: dict[str, Any]) -> str:
    """The prior and its check against the data, when the fit had one."""
    fit, pc = data.get("fit") or {}, data.get("prior_check")
    prior = fit.get("prior") if isinstance(fit, dict) else None
    if not isinstance(prior, dict) or not isinstance(pc, dict):
        return "<p>No prior: the estimate is the data's alone.</p>"
    text = (f"Prior (robot tolerances, 1σ about nominal): {length_angle(prior)}; prior χ² "
            f"{num(pc.get('chi2'))} against {num(pc.get('expected'))} expected.")
    warn = f" <strong>Warning: {esc(pc['warning'])}</strong>" if pc.get("warning") else ""
    return f"<p>{esc(text)}{warn}</p>"


def _known(calibration: Calibration, rows: list[dict[str, Any]]) -> str:
    """Per combination parameter: the combination the data know best, its value and 1σ
    (diagnostics.combination_table of the YAML's covariance, the prior taken out)."""
    from ..fit.diagnostics import combination_table

    names, by_name = list(calibration.covariance_names), {r["name"]: r for r in rows}
    par = [k for k, n in enumerate(names) if n in by_name]
    combos = [r["name"] for r in rows if r["kind"] == "combination" and r["name"] in names]
    if not combos or calibration.covariance is None:
        return ""
    pn = [names[k] for k in par]
    angle = np.array([by_name[n]["angle"] for n in pn])
    prior = (calibration.data.get("fit") or {}).get("prior")
    table = combination_table(
        calibration.covariance[np.ix_(par, par)], pn, angle,
        np.array([by_name[n]["value"] for n in pn]) * np.where(angle, 1e-3, 1.0),
        (prior["length"], math.radians(prior["angle"])) if isinstance(prior, dict) else None,
        combos, TERMS)
    out = [[n, n + " " + " ".join(f"{c:+.3f}·{m}" for c, m in terms), f"{v:+.4f}",
            f"{s:.4f}", "mrad" if by_name[n]["angle"] else "mm"] for n, terms, v, s in table]
    return ("<h3>What is known of the combinations</h3><p>For each parameter known only in "
            "combination: the combination of it and the others (coefficients per mm or mrad) "
            "the data determine best, its value and 1-sigma from the data alone.</p>"
            + html_table(["parameter", "known combination", "value", "± 1σ", "unit"], out,
                     "known"))


def _correlations(data: dict[str, Any]) -> str:
    items = [c for c in data.get("correlations") or [] if isinstance(c, dict)]
    if not items:
        return ""
    rows = [[str(c.get("a")), str(c.get("b")), f"{c.get('rho', 0.0):+.3f}"] for c in items[:20]]
    more = f" (the 20 strongest of {len(items)})" if len(items) > 20 else ""
    return (f"<h3>Strongest correlations (|ρ| > 0.9){more}</h3>"
            + html_table(["parameter", "parameter", "ρ"], rows, "correlations"))


TERMS = 6
"""At most this many terms of a combination are shown (the largest |coefficient|)."""


def _terms(items: Any) -> str:
    """``+0.865 × L1.R2.beta, …`` of a list of {with, coefficient}: the largest terms."""
    terms = sorted((c for c in items or [] if isinstance(c, dict)),
                   key=lambda c: -abs(c.get("coefficient", 0.0)))
    text = ", ".join(f"{c.get('coefficient', 0.0):+.3f} × {c.get('with', '?')}"
                     for c in terms[:TERMS])
    more = f", and {len(terms) - TERMS} smaller" if len(terms) > TERMS else ""
    return text + more if text else "—"


def _unidentifiable(calibration: Calibration) -> str:
    """The held parameters and what absorbs them; the combinations with their terms."""
    data = calibration.data
    rows = [[name, "held", _terms(items)]
            for name, items in part(data, "unidentifiable").items()]
    if calibration.covariance is None:  # else "What is known of the combinations" has them
        rows += [[r["name"], "combination", _terms(r.get("combination"))]
                 for r in data.get("parameters") or []
                 if isinstance(r, dict) and parameter_kind(r) == "combination"]
    note = data.get("status_note") or data.get("unidentifiable_note") or ""
    if not rows:
        return ("<h3>Unidentifiable parameters</h3><p>None: the data determine every "
                "parameter.</p>")
    return ("<h3>Parameters the data do not determine alone, and what absorbs them</h3>"
            f"<p>{esc(note)}</p>" + html_table(["parameter", "status", "absorbed by / combined "
                                           "with (coefficient per mm or mrad)"], rows,
                                          "absorb"))
