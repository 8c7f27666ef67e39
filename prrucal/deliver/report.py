"""The calibration report (README): one self-contained HTML page.

It shows what :mod:`prrucal.deliver.validate` computes — the same functions, so every figure equals
``validate --json`` on the same poses — for the calibration poses and the held-out poses of a
measurement file, and what the calibration YAML says about the parameters. Figures are
inline SVG (:mod:`prrucal.deliver.report_plots`); nothing is fetched, nothing runs in the page.

Which poses are which: as validate decides (:func:`prrucal.deliver.validate.poses_in_fit`), the
calibration's fitted pose ids where the YAML records them (for the file it was fitted on),
else the file's ``set`` column (``calibration`` = fitted, any other value = held out), else
one group "all poses" (the fit may have seen them).

Per-pose figures for the plots are the RMS over the pose's targets of the same 3-D errors
validate's statistics use (its ``used`` points); parameters are read from the calibration
YAML as written, field by field, so older and newer files both work.
"""

from __future__ import annotations

import datetime as dt
import html
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from ..errors import PrrucalError
from ..fit import uncertainty as unc
from ..fit.calibration import SIGMA_DATA, SIGMA_POSTERIOR, Calibration
from ..measurement.measurements import from_table
from ..measurement.tables import (
    LineNumbers,
    is_base,
    measurement_columns,
    pose_columns,
    row_lines,
)
from ..model import kinematics as kin
from ..model.robot import Acceptance, Robot
from . import compensate as comp
from . import report_plots as plots
from . import validate as val
from .acceptance import Verdict, judge
from .compensate import file_sha256, package_version
from .controller import load_compensation

CALIBRATION_SET = "calibration"


@dataclass
class Group:
    """One set of poses and validate's figures on it."""

    key: str
    """``calibration``, ``held-out``, ``all`` or ``after`` (a verification run after
    compensation, against the commanded poses)."""
    title: str
    how: str
    """How its poses were told apart (for the summary)."""
    report: val.ValidationReport
    figures: dict[str, Any]
    """:func:`prrucal.deliver.validate.to_json` of ``report``."""


# ---------------------------------------------------------------- data


def _section(data: Any, key: str) -> dict[str, Any]:
    value = data.get(key) if isinstance(data, dict) else None
    return value if isinstance(value, dict) else {}


def fitted_pose_ids(calibration: Calibration) -> set[str] | None:
    """The pose ids the calibration was fitted on (``measurements.pose_ids``), if recorded."""
    ids = _section(calibration.data, "measurements").get("pose_ids")
    return {str(i) for i in ids} if isinstance(ids, list) else None


def fitted_on(calibration: Calibration) -> str:
    """The measurement file (and set) the calibration names, as text."""
    m = calibration.data.get("measurements") if isinstance(calibration.data, dict) else None
    if not isinstance(m, dict):
        return str(m or "—")
    return str(m.get("file") or "—") + (f" (set {m['set']})" if m.get("set") else "")


def _subset(df: pd.DataFrame, keep: np.ndarray) -> pd.DataFrame:
    """Rows ``keep`` plus every base-reference row, keeping the file's line numbers."""
    keep = keep | is_base(df["pose_id"].tolist())
    lines = [n for n, k in zip(row_lines(df), keep) if k]
    out = df[keep].reset_index(drop=True)
    out.attrs["lines"] = LineNumbers(lines)
    return out


def split(robot: Robot, calibration: Calibration, df: pd.DataFrame, path: str,
          sha256: str | None) -> list[tuple[str, str, str, pd.DataFrame]]:
    """(key, title, how, rows) of the calibration and the held-out poses (see module doc).

    With the calibration's fitted pose ids, a pose is in the fit as :func:`validate.poses_in_fit`
    says (never for another file: its sha256 differs).
    """
    poses = df["pose_id"].astype(str)
    measured = ~is_base(poses.tolist())
    if fitted_pose_ids(calibration) is not None:
        seen = val.poses_in_fit(calibration, from_table(df, robot, path), sha256)
        in_fit = poses.isin(seen).to_numpy()
        how = ("the calibration's fitted poses" if seen else
               "none of them is a fitted pose of the calibration (another file)")
    elif "set" in df.columns:
        in_fit = (df["set"].astype(str) == CALIBRATION_SET).to_numpy()
        how = f"by the set column: {CALIBRATION_SET} / other sets"
    else:
        return [("all", "all poses", "no set column and no fitted poses recorded: the fit may "
                 "have used them", df)]
    out = []
    for key, title, keep in (("calibration", "calibration poses", in_fit),
                             ("held-out", "held-out poses", ~in_fit)):
        if (keep & measured).any():
            out.append((key, title, how, _subset(df, keep & measured)))
    return out


def groups(robot: Robot, calibration: Calibration, path: str, commanded: str | None = None,
           ) -> list[Group]:
    """validate's report and JSON figures for each pose group of the measurement file; with
    ``commanded`` (the poses CSV commanded after compensation), the one group of the
    verification run (``validate --commanded``)."""
    df = measurement_columns(path).frame()
    sha = file_sha256(path)
    if commanded is not None:
        rep = val.validate_commanded(robot, calibration, from_table(df, robot, path),
                                     pose_columns(commanded), commanded, sha,
                                     held_out_only=True)
        return [Group("after", "verification poses (after compensation)",
                      f"measured after compensation, against the poses of "
                      f"{Path(commanded).name}", rep, val.to_json(rep))]
    out = []
    for key, title, how, rows in split(robot, calibration, df, path, sha):
        rep = val.validate(robot, calibration, from_table(rows, robot, path), sha)
        out.append(Group(key, title, how, rep, val.to_json(rep)))
    if not out:
        raise PrrucalError("no measured poses (only base references)", path)
    return out


def _pose_errors(rep: val.ValidationReport, p: val.Prediction | None) -> np.ndarray | None:
    """(N,) RMS over each pose's used targets of the 3-D error (NaN where none)."""
    if p is None:
        return None
    e2 = np.where(rep.used, np.linalg.norm(rep.residuals(p), axis=2) ** 2, 0.0)
    n = rep.used.sum(axis=1)
    with np.errstate(invalid="ignore"):
        return np.sqrt(e2.sum(axis=1) / n)


def _point_errors(rep: val.ValidationReport, p: val.Prediction | None) -> np.ndarray | None:
    return None if p is None else np.linalg.norm(rep.residuals(p), axis=2)[rep.used]


# ---------------------------------------------------------------- parameters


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


# ---------------------------------------------------------------- HTML helpers


def _e(value: Any) -> str:
    return html.escape(str(value), quote=True)


def _mm(value: float | None, digits: int = 4) -> str:
    """A table cell of a length (mm) with its exact value in ``data-value``."""
    if value is None:
        return "<td>—</td>"
    return f'<td class="num" data-value="{value!r}">{value:.{digits}f}</td>'


def _table(head: list[str], rows: list[list[str]], cls: str = "") -> str:
    """Rows are lists of ready ``<td>``/``<th>`` cells or plain text (escaped); no header
    row when every ``head`` is empty."""
    def cell(c: str) -> str:
        return c if c.startswith(("<td", "<th")) else f"<td>{_e(c)}</td>"

    thead = ("<thead><tr>" + "".join(f"<th>{_e(h)}</th>" for h in head) + "</tr></thead>"
             if any(head) else "")
    body = "".join("<tr>" + "".join(map(cell, r)) + "</tr>" for r in rows)
    return f'<table class="{cls}">{thead}<tbody>{body}</tbody></table>'


def _figure(fid: str, fig: Any, caption: str) -> str:
    """A matplotlib figure as inline SVG (its ids prefixed by ``fid``) with its caption."""
    return (f'<figure id="{fid}" class="plot">{plots.to_svg(fig, fid)}'
            f"<figcaption>{caption}</figcaption></figure>")


# ---------------------------------------------------------------- sections


def _summary(robot: Robot, calibration: Calibration, path: str, gs: list[Group],
             notes: dict[str, Any]) -> str:
    d = calibration.data
    fit = _section(d, "fit")
    rows = [
        ["machine", f"{robot.name} ({Path(robot.source).name})"],
        ["robot sha256", robot.sha256],
        ["data", ("standard input" if path == "-" else
                  f"{Path(path).name} (sha256 {(file_sha256(path) or '—')[:16]}…)") + ": "
                 + "; ".join(f"{g.title}: {g.figures['poses']} poses, {g.figures['points']} "
                             f"points" for g in gs) + f" ({gs[0].how})"],
        ["calibration", f"{Path(calibration.source).name}, fitted on "
                        f"{fitted_on(calibration)}, created {d.get('created', '—')}"],
        ["model / solver", f"{d.get('model', '—')} / {d.get('solver', '—')}"],
    ]
    if fit:
        rows += _fit_rows(fit)
    rows += _accuracy_rows(d)
    rows += [["drift, this file", drift_text(notes.get("drift"))]]
    if _section(d, "measurements").get("file") != Path(path).name or notes.get("drift") is None:
        rows.append(["drift, calibration data",
                     drift_text(_section(d, "measurements").get("drift"))])
    rows += other_fields(d)
    rows += [["registration", "; ".join(f"{g.title}: {g.figures['registration']}" for g in gs)],
             ["report", f"{dt.datetime.now(dt.timezone.utc).isoformat(timespec='seconds')}, "
                        f"prrucal {package_version() or '—'}"]]
    return "<h2>Summary</h2>" + _table(["", ""], rows, "summary")


def _fit_rows(fit: dict[str, Any]) -> list[list[str]]:
    """The fit's figures as sentences, lengths mm and angles mrad."""
    rows = [["fit", f"{fit.get('poses', '—')} poses, {fit.get('equations', '—')} equations, "
                    f"{fit.get('estimated', '—')} parameters estimated, "
                    f"{fit.get('identified', '—')} identified on their own, rank "
                    f"{fit.get('rank', '—')}, condition number "
                    f"{_g(fit.get('condition_number'))}, {fit.get('iterations', '—')} "
                    "iterations"],
            ["fit residuals", f"RMS {_g(fit.get('rms_before'))} / max "
                              f"{_g(fit.get('max_before'))} mm nominal, RMS "
                              f"{_g(fit.get('rms_after'))} / max {_g(fit.get('max_after'))} mm "
                              f"calibrated; {len(fit.get('outliers') or [])} outlier point(s) "
                              "excluded"],
            ["noise", f"{fit.get('noise_model', '—')}; estimate σ {_g(fit.get('sigma'))} mm per "
                      f"coordinate, χ²/dof {_g(fit.get('chi2_per_dof'))}"]]
    for key, label, what in (
            ("prior", "prior", "robot tolerances, 1σ about nominal"),
            ("tolerance", "identified when", f"{SIGMA_DATA} and bias bound within this")):
        if isinstance(fit.get(key), dict):
            rows.append([label, f"{_length_angle(fit[key])} ({what})"])
    if "converged" in fit:
        why = fit.get("stop_reason") or fit.get("reason") or ""
        rows.append(["converged", _yes(fit["converged"]) + (f" ({why})" if why else "")])
    return rows


def _length_angle(value: dict[str, Any]) -> str:
    """``0.5 mm / 2 mrad`` of a calibration's {length: mm, angle: deg}."""
    angle = value.get("angle")
    return (f"{_g(value.get('length'))} mm / "
            + (f"{math.radians(angle) * 1e3:.4g} mrad" if isinstance(angle, (int, float))
               else "—"))


def _accuracy_rows(data: dict[str, Any]) -> list[list[str]]:
    """identify's two predicted figures, named for what each is compared with."""
    acc = _section(data, "predicted_accuracy")
    out = []
    for key, label, what in (
            ("base_frame", "predicted accuracy, {A}",
             "in {A}: what validate's held-out RMS measures"),
            ("tracker_frame", "predicted, as the tracker sees it",
             "through the calibration's own registration (its base-frame error cancels): "
             "what re-measuring with the tracker unmoved would show")):
        v = acc.get(key)
        if isinstance(v, dict):
            out.append([label, f"1σ RMS {_g(v.get('rms'))} mm, 95 % {_g(v.get('p95'))} mm over "
                               f"{v.get('points', '—')} workspace points, {what}"])
    return out


def drift_text(note: Any) -> str:
    """import's drift check (the measurement table's ``drift`` note) as a sentence."""
    if not isinstance(note, dict):
        return "no drift check (one base-reference set or none)"
    shown = note.get("displacement_mm")
    where = f" at {note['at']}" if note.get("at") else ""
    result = {True: "passed", False: "FAILED: the tracker or the base moved"}.get(
        note.get("passed"), "result not recorded")
    return (f"{note.get('sets', '—')} base-reference sets compared: largest displacement "
            + (f"{shown:.4f} mm" if isinstance(shown, (int, float)) else "—") + where
            + f", limit {_g(note.get('limit_mm'))} mm"
            + (f" ({note['test']})" if note.get("test") else "")
            + (f", at most {_g(note['max_drift_mm'])} mm allowed" if "max_drift_mm" in note
               else "") + f"; {result}")


def _yes(value: Any) -> str:
    return {True: "yes", False: "no"}.get(value, str(value)) if isinstance(value, bool) \
        else str(value)


KNOWN = {"format", "robot", "created", "measurements", "model", "solver", "units",
         "registration", "unidentifiable_note", "status_note", "unidentifiable", "parameters",
         "correlations", "prior_check", "predicted_accuracy", "base_parameters"}
SHOWN_FIT = {"poses", "equations", "identified", "estimated", "rank", "condition_number",
             "sigma", "iterations", "rms_before", "max_before", "rms_after", "max_after",
             "outliers", "converged", "stop_reason", "reason", "noise_model", "chi2_per_dof",
             "prior", "tolerance", "held_tolerance", "fitted_poses", "fixed"}


def _flat(value: Any, depth: int = 0) -> str | None:
    """Short text of a scalar (yes/no for booleans), or of a mapping of those (two levels;
    long notes left out); None for anything bigger."""
    if isinstance(value, bool):
        return _yes(value)
    if isinstance(value, float):
        return f"{value:.4g}"
    if isinstance(value, (str, int)) or value is None:
        text = "—" if value is None else str(value)
        return text if len(text) <= 200 else None
    if isinstance(value, dict) and len(value) <= 12 and depth < 2:
        parts = [(k, _flat(v, depth + 1)) for k, v in value.items()
                 if not (isinstance(v, str) and len(v) > 200)]
        if parts and all(t is not None for _, t in parts):
            sep = "; " if depth == 0 and any(isinstance(value[k], dict) for k, _ in parts) \
                else ", "
            return sep.join(f"{k} ({t})" if isinstance(value[k], dict) else f"{k} {t}"
                            for k, t in parts)
    return None


def other_fields(data: dict[str, Any]) -> list[list[str]]:
    """Rows for calibration fields this report does not otherwise show (newer files)."""
    fit = data.get("fit") if isinstance(data.get("fit"), dict) else {}
    items = [(f"fit: {k}", v) for k, v in fit.items() if k not in SHOWN_FIT]
    items += [(k, v) for k, v in data.items() if k not in KNOWN and k != "fit"
              and not k.startswith("covariance")]
    return [[k.replace("_", " "), text] for k, v in items
            if v is not None and (text := _flat(v)) is not None]


def _g(v: Any) -> str:
    return f"{v:.4g}" if isinstance(v, (int, float)) else "—"


def _validation(gs: list[Group]) -> str:
    commanded = any(g.key == "after" for g in gs)
    head = ["poses", "model", "points", "RMS (mm)", "mean (mm)", "max (mm)",
            *([] if commanded else ["improvement"]), "predicted RMS (mm)",
            "achieved / predicted"]
    rows = []
    for g in gs:
        j = g.figures
        for key, name in (("before", "nominal"), ("after", _after_name(g))):
            s = j[key]
            if s is None:
                continue
            imp = j["improvement_percent"] if key == "after" else None
            predicted = (j.get("predicted") or {}).get("rms") if key == "after" else None
            ratio = j.get("ratio") if key == "after" else None
            rows.append([f'<th id="{g.key}-{key}">{_e(g.title)}</th>', name, str(s["points"]),
                         _mm(s["rms"]), _mm(s["mean"]), _mm(s["max"]),
                         *([] if commanded else ["" if imp is None else f"{imp:.1f} %"]),
                         _mm(predicted) if key == "after" else "",
                         "" if ratio is None else f"{ratio:.2f}"])
    intro = ("3-D distance between each target measured after compensation and where it "
             "should be at the commanded pose (z, α, β of the poses file, the calibrated "
             "model's parasitic x, y, γ), registration by the file's base references (the "
             "figures of <code>prrucal validate --commanded</code>). No nominal row and no "
             "improvement: the nominal model at corrected setpoints is not the machine before "
             "calibration." if commanded else
             "3-D distance between each measured target and the model's prediction at the "
             "pose's setpoints, tracker frame, registration by the file's base references "
             "(the figures of <code>prrucal validate</code>; the same distance in {A}). "
             "Predicted: the RMS error the calibration's covariance and the tracker noise "
             "predict for the same points, where the calibration carries a covariance.")
    return ("<h2>" + ("After compensation" if commanded else "Errors before and after")
            + f"</h2><p>{intro}</p>" + _table(head, rows, "figures")
            + _per_target_table(gs) + "".join(_decomposition(g) for g in gs
                                               if g.key != "calibration"))


def _after_name(g: Group) -> str:
    return "achieved" if g.key == "after" else "calibrated"


def _per_target_table(gs: list[Group]) -> str:
    """Per target: nominal and calibrated (or achieved) RMS, and the predicted RMS."""
    commanded = any(g.key == "after" for g in gs)
    keys = ("after",) if commanded else ("before", "after")
    names = ("achieved",) if commanded else ("nominal", "calibrated")
    rows = []
    for g in gs:
        predicted = _predicted_per_target(g.report)
        for name, t in g.figures["per_target"].items():
            rows.append([g.title, name, str(t["points"]),
                         *(_mm(None if t[k] is None else t[k]["rms"]) for k in keys),
                         _mm(predicted.get(name))])
    return _table(["poses", "target", "points", *(f"{n} RMS (mm)" for n in names),
                   "predicted RMS (mm)"], rows, "targets")


def _predicted_per_target(rep: val.ValidationReport) -> dict[str, float | None]:
    """The RMS the calibration predicts at each target's used points (none without one)."""
    if rep.predicted is None:
        return {}
    out = {}
    for k, name in enumerate(rep.target_names):
        used = rep.used.copy()
        used[:, np.arange(used.shape[1]) != k] = False
        out[name] = unc.predicted_rms(rep.predicted, used)["rms"]
    return out


def _decomposition(g: Group) -> str:
    """What the predicted error is made of: a table of the parts (they add in squares) and
    one sentence comparing the achieved error with them."""
    p, after = g.figures.get("predicted"), g.figures["after"]
    if not p or p.get("rms") is None or after["rms"] is None:
        return ""
    parts = [(name, p[key]) for key, name in val.PREDICTED_PARTS if p.get(key) is not None]
    total = p["rms"] ** 2
    rows = [[name, _mm(v), f"{100 * v ** 2 / total:.0f} %"] for name, v in parts]
    rows += [["<th>predicted (root sum of squares)</th>", _mm(p["rms"]), "100 %"],
             [f"<th>{_after_name(g)}</th>", _mm(after["rms"]), ""]]
    name, top = max(parts, key=lambda t: t[1])
    ratio = after["rms"] / p["rms"]
    verdict = ("as large as noise, registration and model uncertainty explain" if ratio <= 1.3
               else "larger than these explain: a defect the model lacks, drift, or a noise "
                    "figure that is too small")
    sentence = (f"Of the predicted {p['rms']:.4f} mm RMS on the {g.title}, the largest part is "
                f"{name} ({top:.4f} mm, {100 * top ** 2 / total:.0f} % of the variance); the "
                f"{_after_name(g)} {after['rms']:.4f} mm is {ratio:.2f} × the prediction: "
                f"{verdict}.")
    return (f"<h3>What the error on the {_e(g.title)} is made of</h3>"
            + _table(["part", "RMS (mm)", "share of the variance"], rows, "decomposition")
            + f'<p class="decomposition">{_e(sentence)}</p>')


def _workspace(calibration: Calibration, gs: list[Group]) -> str:
    """The held-out poses' errors against z and tilt (poses: calibrated FK at the setpoints)."""
    held = next((g for g in gs if g.key != "calibration"), gs[0])
    rep = held.report
    coords = kin.forward(calibration.model, rep.d).coords
    tilt = np.degrees(np.arccos(np.clip(np.cos(coords[:, 3]) * np.cos(coords[:, 4]), -1, 1)))
    after, before = _pose_errors(rep, rep.after), _pose_errors(rep, rep.before)
    ok = np.isfinite(after) & np.isfinite(coords).all(axis=1)
    fig = plots.workspace(coords[ok, 2], tilt[ok], None if before is None else before[ok],
                          after[ok], held.title, "achieved (after compensation)"
                          if held.key == "after" else "calibrated model")
    return _figure("plot-workspace", fig,
                   "Error per pose (RMS over its targets) against the platform's height z and "
                   "its tilt (angle of the platform normal from vertical, arccos(cos α·cos "
                   "β)); the pose is the calibrated model's forward kinematics at the "
                   "setpoints.")


def _plots(calibration: Calibration, gs: list[Group]) -> str:
    named = ("achieved (after compensation)" if any(g.key == "after" for g in gs)
             else "calibrated model")
    per_pose = [{"title": g.title, "pose_ids": g.report.pose_ids,
                 "before": _pose_errors(g.report, g.report.before),
                 "after": _pose_errors(g.report, g.report.after),
                 "rms_before": (g.figures["before"] or {}).get("rms"),
                 "rms_after": g.figures["after"]["rms"]} for g in gs]
    points = [{"title": g.title, "before": _point_errors(g.report, g.report.before),
               "after": _point_errors(g.report, g.report.after)} for g in gs]
    return "".join([
        "<h2>Residuals per pose</h2>",
        _figure("plot-residuals", plots.pose_residuals(per_pose, named),
                "3-D error of each pose (RMS over its targets, log scale) with the nominal "
                "and the calibrated model; dashed: the RMS over all points (the table above)."),
        "<h2>Distribution of the errors</h2>",
        _figure("plot-histograms", plots.histograms(points, named),
                "Histograms of the 3-D error of every measured target point."),
        "<h2>Where in the workspace</h2>", _workspace(calibration, gs),
    ])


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

    tables = "".join(_table(["parameter", "unit", "deviation", SIGMA_POSTERIOR, SIGMA_DATA,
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
    reasons = "".join(f"<li>held, {_e(k)}: {_e(', '.join(v))}</li>" for k, v in why.items())
    return f'<ul class="why">{reasons}</ul>' if reasons else ""


def _parameters(calibration: Calibration) -> str:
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
    figure = (_figure("plot-parameters", plots.parameters(measured),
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

    return _table(["parameter", "unit", "deviation", SIGMA_POSTERIOR, SIGMA_DATA,
                   "bias bound", "meaning"], [cells(r) for r in rows], "identified")


def _appendix(calibration: Calibration) -> str:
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

    rows = [[str(b.get("independent", "—")), terms(b), _g(b.get("value")), _g(b.get("sigma")),
             _g(b.get("bias_bound"))] for b in items]
    return ("<h3>Base parameters (the combinations the data determine)</h3>"
            + _table(["independent", "combination", "value", "σ", "bias bound"], rows,
                     "base"))


def _prior_check(data: dict[str, Any]) -> str:
    """The prior and its check against the data, when the fit had one."""
    fit, pc = data.get("fit") or {}, data.get("prior_check")
    prior = fit.get("prior") if isinstance(fit, dict) else None
    if not isinstance(prior, dict) or not isinstance(pc, dict):
        return "<p>No prior: the estimate is the data's alone.</p>"
    text = (f"Prior (robot tolerances, 1σ about nominal): {_length_angle(prior)}; prior χ² "
            f"{_g(pc.get('chi2'))} against {_g(pc.get('expected'))} expected.")
    warn = f" <strong>Warning: {_e(pc['warning'])}</strong>" if pc.get("warning") else ""
    return f"<p>{_e(text)}{warn}</p>"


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
            + _table(["parameter", "known combination", "value", "± 1σ", "unit"], out,
                     "known"))


def _correlations(data: dict[str, Any]) -> str:
    items = [c for c in data.get("correlations") or [] if isinstance(c, dict)]
    if not items:
        return ""
    rows = [[str(c.get("a")), str(c.get("b")), f"{c.get('rho', 0.0):+.3f}"] for c in items[:20]]
    more = f" (the 20 strongest of {len(items)})" if len(items) > 20 else ""
    return (f"<h3>Strongest correlations (|ρ| > 0.9){more}</h3>"
            + _table(["parameter", "parameter", "ρ"], rows, "correlations"))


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
            for name, items in _section(data, "unidentifiable").items()]
    if calibration.covariance is None:  # else "What is known of the combinations" has them
        rows += [[r["name"], "combination", _terms(r.get("combination"))]
                 for r in data.get("parameters") or []
                 if isinstance(r, dict) and parameter_kind(r) == "combination"]
    note = data.get("status_note") or data.get("unidentifiable_note") or ""
    if not rows:
        return ("<h3>Unidentifiable parameters</h3><p>None: the data determine every "
                "parameter.</p>")
    return ("<h3>Parameters the data do not determine alone, and what absorbs them</h3>"
            f"<p>{_e(note)}</p>" + _table(["parameter", "status", "absorbed by / combined "
                                           "with (coefficient per mm or mrad)"], rows,
                                          "absorb"))


def _iso(gs: list[Group]) -> str:
    rows = []
    for g in gs:
        iso = g.figures["iso9283"]
        for grp in (iso or {}).get("groups", []):
            for target, t in grp["targets"].items():
                rows.append([g.title, ", ".join(grp["pose_ids"]), target, str(t["n"]),
                             _mm(t["ap_before"]), _mm(t["ap_after"]), _mm(t["rp"])])
    if not rows:
        return ("<h2>ISO 9283</h2><p>No setpoint repeats in the file, so pose accuracy and "
                "repeatability (ISO 9283 §7.2) cannot be given; measure poses more than once "
                "to get them.</p>")
    return ("<h2>ISO 9283 pose accuracy and repeatability</h2><p>AP<sub>p</sub> = |mean "
            "attained − commanded position|; RP<sub>l</sub> = l̄ + 3·S<sub>l</sub>.</p>"
            + _table(["poses", "repeated", "target", "n", "AP nominal (mm)",
                      "AP calibrated (mm)", "RP (mm)"], rows, "iso"))


def _compensation(robot: Robot, calibration: Calibration, path: str | None,
                  poses: np.ndarray | None) -> str:
    """The compensation table, read as ``ik --compensation`` reads it (checksum, grid, robot
    sha256, every node; YAML or CSV), with every figure recomputed against this calibration:
    whether its offsets are this calibration's, its trilinear error between the nodes, which
    share of the robot's limits and of the file's poses (``poses``: (N, 3) z mm, α, β deg)
    it covers."""
    if path is None:
        return ""
    table = load_compensation(path, robot)
    grid = table.grid
    nodes = comp.grid_nodes(grid)
    at_nodes = comp.Solutions.at(robot, calibration, nodes)
    stored = table.table.values.reshape(-1, 6)[:, :3]
    reachable = np.isfinite(stored).all(axis=1)
    gap = np.abs(stored[reachable] - at_nodes.offsets[reachable])
    own = bool(np.isfinite(gap).all() and (gap.max(initial=0.0) <= 1e-6))
    check = comp.check_points(grid)
    zab = np.concatenate(list(check.values()))
    e = np.abs(table.table(zab)[:, :3] - comp.Solutions.at(robot, calibration, zab).offsets)
    valid = np.isfinite(e).all(axis=1)
    cov = comp.coverage(robot, grid, poses)
    rows = [["file", f"{Path(path).name} (read as ik --compensation reads it: checksum, grid, "
                     "robot sha256 and every node checked)"],
            ["offsets at the nodes", "this calibration's (to 1e-6 mm)" if own else
             "NOT this calibration's: they differ by up to "
             f"{float(np.nanmax(gap, initial=0.0)):.4g} mm (made from another calibration?)"],
            ["grid", ", ".join(f"{a} {grid[a][0]:g}…{grid[a][-1]:g} ({grid[a].size})"
                               for a in comp.AXES) + " (mm, deg)"],
            ["nodes", f"{len(nodes)}, {int(reachable.sum())} reachable"]]
    if valid.any():
        rows += [["trilinear error of the offsets", f"recomputed against this calibration at "
                                                    f"{int(valid.sum())} points between the "
                                                    "nodes (what a controller interpolating "
                                                    "the table misses)"],
                 ["max error (mm)", _mm(float(e[valid].max()), 6)],
                 ["RMS error (mm)", _mm(float(np.sqrt(np.mean(e[valid] ** 2))), 6)]]
    for label, line in zip(("coverage", "poses of this file"),
                           comp.coverage_lines(cov, "poses of this file")):
        partial = "cannot" in line or (label == "coverage" and cov["limits_percent"] < 99.999)
        rows.append([("WARNING: " if partial else "") + label, line])
    figure = _figure("plot-coverage", plots.coverage(
        math.degrees(robot.tilt), tuple(grid["alpha"][[0, -1]]), tuple(grid["beta"][[0, -1]]),
        None if poses is None else poses[:, 1:],
        None if poses is None else comp.poses_inside(grid, poses)),
        "The compensation grid's α, β range (shaded) within the robot's limits (frame), and "
        "the poses of this file: filled where the table covers them (their z too), open "
        "where a controller could not look them up.")
    return ("<h2>Compensation table</h2>" + _table(["", ""], rows, "compensation") + figure)


def _file_poses(calibration: Calibration, g: Group) -> np.ndarray | None:
    """(N, 3) z mm, α, β deg of a group's poses: the calibrated model's forward kinematics
    at their setpoints (NaN rows dropped)."""
    coords = kin.forward(calibration.model, g.report.d).coords
    zab = np.column_stack([coords[:, 2], np.degrees(coords[:, 3:5])])
    zab = zab[np.isfinite(zab).all(axis=1)]
    return zab if len(zab) else None


def _verdict(v: Verdict, g: Group | None, path: str) -> str:
    """The report's first section: ACCEPTED / NOT ACCEPTED, the limits, the figures, and
    which measurement they come from."""
    cls = {True: "accepted", False: "rejected", None: "none"}[v.accepted]
    rows = [[f"{'RMS' if name == 'rms' else 'max'} 3-D error of a target (mm)",
             _mm(limit), _mm(value), "holds" if ok else "FAILS"]
            for name, limit, value, ok in v.checks]
    table = (_table(["quantity", "limit (mm)", "measured (mm)", ""], rows, "verdict")
             if rows else "")
    source = ""
    if g is not None:
        j = g.figures
        source = (f"<p>Measured on the {_e(g.title)} of {_e(Path(path).name)}: {j['poses']} "
                  f"poses, {j['points']} target points, 3-D error of the "
                  f"{_after_name(g)} target positions (the same in the tracker frame and in "
                  f"{{A}}), registration by {_e(j['registration'])}.</p>")
    return (f'<section id="verdict" class="verdict {cls}"><h2>Verdict: {v.word}</h2>'
            f"<p>{_e(v.reason)}</p>{table}{source}</section>")


def _flagged(figures: dict[str, Any]) -> list[str]:
    """validate's failures and warnings, one line per status and model, then its notes."""
    out = []
    for kind, items in (("failed", figures["failures"]), ("warning", figures["warnings"])):
        poses: dict[tuple[str, str], list[str]] = {}
        for item in items:
            poses.setdefault((item["status"], item["model"]), []).append(item["pose_id"])
        for (status, model), ids in poses.items():
            out.append(f"{kind}: {len(ids)} pose(s) {kin.STATUS_WORDS.get(status, status)} "
                       f"({model} model)" + (", not in the statistics" if kind == "failed"
                                             else "") + f": {', '.join(ids)}")
    return out + [f"note: {n}" for n in figures["notes"]]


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


def build(robot: Robot, calibration: Calibration, measurements: str,
          compensation: str | None = None, accept: Acceptance | None = None,
          commanded: str | None = None) -> str:
    """The report's HTML text for a measurement file (and a compensation table): the
    verdict against ``accept`` (else robot.yaml ``acceptance``) first; with ``commanded``,
    the file is a verification run after compensation (see :func:`groups`)."""
    gs = groups(robot, calibration, measurements, commanded)
    notes = measurement_columns(measurements).notes if measurements != "-" else {}
    judged = next((g for g in gs if g.key in ("after", "held-out")), None)
    first = (judged or gs[0]).figures
    headline = (("achieved RMS after compensation " if commanded else "held-out RMS ")
                if judged else "RMS over all poses ") + (
        f"{first['after']['rms']:.4f} mm" if first["after"]["rms"] is not None else "—") + (
        f" (nominal {first['before']['rms']:.4f} mm)"
        if first["before"] is not None and first["before"]["rms"] is not None else "")
    verdict = judge(accept or robot.acceptance, None if judged is None else judged.figures,
                    "" if judged is None else f"{judged.title} of {Path(measurements).name}")
    if verdict.accepted is not None and judged is not None:
        verdict.reason = ("every limit holds" if verdict.accepted else "a limit fails") + \
            f" on the {judged.title} of {Path(measurements).name}"
    file_poses = None if judged is None else _file_poses(calibration, judged)
    body = [f"<h1>Calibration report: {_e(robot.name)}</h1>",
            f'<p class="headline">{_e(headline)}</p>',
            _verdict(verdict, judged, measurements),
            _summary(robot, calibration, measurements, gs, notes), _validation(gs),
            _plots(calibration, gs), _parameters(calibration),
            _compensation(robot, calibration, compensation, file_poses), _iso(gs)]
    flagged = [f"{g.title}: {line}" for g in gs for line in _flagged(g.figures)]
    if flagged:
        body.append("<h2>Poses left out or flagged, and notes</h2><ul>"
                    + "".join(f"<li>{_e(n)}</li>" for n in flagged) + "</ul>")
    body.append(_appendix(calibration))
    return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            f"<title>prrucal report: {_e(robot.name)}</title><style>{CSS}</style></head>"
            "<body>" + "".join(body) + "</body></html>\n")
