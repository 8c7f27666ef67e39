"""The calibration report (README): one self-contained HTML page a person can accept a
machine on.

It opens with the verdict against the acceptance limits (:mod:`prrucal.deliver.acceptance`),
then shows what :mod:`prrucal.deliver.validate` computes — the same functions, so every
figure equals ``validate --json`` on the same poses — for the calibration poses and the
held-out poses of a measurement file (or a verification run after compensation, with
``commanded``), what the held-out error is made of, import's drift check, what the
calibration YAML says about the parameters, and a compensation table read as
``ik --compensation`` reads it, every figure of it recomputed. Figures are inline SVG drawn
by matplotlib (:mod:`prrucal.deliver.report_plots`); nothing is fetched, nothing runs in the
page.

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
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from ..errors import PrrucalError
from ..fit import uncertainty as unc
from ..fit.calibration import SIGMA_DATA, Calibration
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
from .report_html import CSS, esc, html_figure, html_table, length_angle, mm_cell, num, part
from .report_parameters import appendix, parameters_section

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




def fitted_pose_ids(calibration: Calibration) -> set[str] | None:
    """The pose ids the calibration was fitted on (``measurements.pose_ids``), if recorded."""
    ids = part(calibration.data, "measurements").get("pose_ids")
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


# ---------------------------------------------------------------- sections


def _summary(robot: Robot, calibration: Calibration, path: str, gs: list[Group],
             notes: dict[str, Any]) -> str:
    d = calibration.data
    fit = part(d, "fit")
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
    if part(d, "measurements").get("file") != Path(path).name or notes.get("drift") is None:
        rows.append(["drift, calibration data",
                     drift_text(part(d, "measurements").get("drift"))])
    rows += other_fields(d)
    rows += [["registration", "; ".join(f"{g.title}: {g.figures['registration']}" for g in gs)],
             ["report", f"{dt.datetime.now(dt.timezone.utc).isoformat(timespec='seconds')}, "
                        f"prrucal {package_version() or '—'}"]]
    return "<h2>Summary</h2>" + html_table(["", ""], rows, "summary")


def _fit_rows(fit: dict[str, Any]) -> list[list[str]]:
    """The fit's figures as sentences, lengths mm and angles mrad."""
    rows = [["fit", f"{fit.get('poses', '—')} poses, {fit.get('equations', '—')} equations, "
                    f"{fit.get('estimated', '—')} parameters estimated, "
                    f"{fit.get('identified', '—')} identified on their own, rank "
                    f"{fit.get('rank', '—')}, condition number "
                    f"{num(fit.get('condition_number'))}, {fit.get('iterations', '—')} "
                    "iterations"],
            ["fit residuals", f"RMS {num(fit.get('rms_before'))} / max "
                              f"{num(fit.get('max_before'))} mm nominal, RMS "
                              f"{num(fit.get('rms_after'))} / max {num(fit.get('max_after'))} mm "
                              f"calibrated, on the fitted poses themselves (the held-out "
                              f"figures below are the ones to judge by); "
                              f"{len(fit.get('outliers') or [])} outlier point(s) excluded"],
            ["noise", f"{fit.get('noise_model', '—')}; estimate σ {num(fit.get('sigma'))} mm per "
                      f"coordinate, χ²/dof {num(fit.get('chi2_per_dof'))}"]]
    for key, label, what in (
            ("prior", "prior", "robot tolerances, 1σ about nominal"),
            ("tolerance", "identified when", f"{SIGMA_DATA} and bias bound within this")):
        if isinstance(fit.get(key), dict):
            rows.append([label, f"{length_angle(fit[key])} ({what})"])
    if "converged" in fit:
        why = fit.get("stop_reason") or fit.get("reason") or ""
        rows.append(["converged", _yes(fit["converged"]) + (f" ({why})" if why else "")])
    return rows


def _accuracy_rows(data: dict[str, Any]) -> list[list[str]]:
    """identify's two predicted figures, named for what each is compared with."""
    acc = part(data, "predicted_accuracy")
    out = []
    for key, label, what in (
            ("base_frame", "predicted accuracy, {A}",
             "in {A}: what validate's held-out RMS measures"),
            ("tracker_frame", "predicted, as the tracker sees it",
             "through the calibration's own registration (its base-frame error cancels): "
             "what re-measuring with the tracker unmoved would show")):
        v = acc.get(key)
        if isinstance(v, dict):
            out.append([label, f"1σ RMS {num(v.get('rms'))} mm, 95 % {num(v.get('p95'))} mm over "
                               f"{v.get('points', '—')} workspace points, {what}"])
    return out


def drift_text(note: Any) -> str:
    """import's drift check (the measurement table's ``drift`` note) as a sentence."""
    if not isinstance(note, dict):
        return "no drift check (one base-reference set or none)"
    shown = note.get("displacement")
    where = f" at {note['at']}" if note.get("at") else ""
    result = {True: "passed", False: "FAILED: the tracker or the base moved"}.get(
        note.get("passed"), "result not recorded")
    pair = note.get("sets")
    sets = (f" (largest between {' and '.join(map(str, pair))})"
            if isinstance(pair, list) and pair else "")
    return (f"{note.get('compared', '—')} base-reference sets compared{sets}: largest "
            "displacement " + (f"{shown:.4f} mm" if isinstance(shown, (int, float)) else "—")
            + where + f", limit {num(note.get('limit'))} mm"
            + (f" ({note['test']})" if note.get("test") else "")
            + (f", at most {num(note['max_drift'])} mm allowed" if "max_drift" in note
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
            rows.append([f'<th id="{g.key}-{key}">{esc(g.title)}</th>', name, str(s["points"]),
                         mm_cell(s["rms"]), mm_cell(s["mean"]), mm_cell(s["max"]),
                         *([] if commanded else ["" if imp is None else f"{imp:.1f} %"]),
                         mm_cell(predicted) if key == "after" else "",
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
            + f"</h2><p>{intro}</p>" + html_table(head, rows, "figures")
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
                         *(mm_cell(None if t[k] is None else t[k]["rms"]) for k in keys),
                         mm_cell(predicted.get(name))])
    return html_table(["poses", "target", "points", *(f"{n} RMS (mm)" for n in names),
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
    rows = [[name, mm_cell(v), f"{100 * v ** 2 / total:.0f} %"] for name, v in parts]
    rows += [["<th>predicted (root sum of squares)</th>", mm_cell(p["rms"]), "100 %"],
             [f"<th>{_after_name(g)}</th>", mm_cell(after["rms"]), ""]]
    name, top = max(parts, key=lambda t: t[1])
    ratio = after["rms"] / p["rms"]
    verdict = ("as large as noise, registration and model uncertainty explain" if ratio <= 1.3
               else "larger than these explain: a defect the model lacks, drift, or a noise "
                    "figure that is too small")
    sentence = (f"Of the predicted {p['rms']:.4f} mm RMS on the {g.title}, the largest part is "
                f"{name} ({top:.4f} mm, {100 * top ** 2 / total:.0f} % of the variance); the "
                f"{_after_name(g)} {after['rms']:.4f} mm is {ratio:.2f} × the prediction: "
                f"{verdict}.")
    return (f"<h3>What the error on the {esc(g.title)} is made of</h3>"
            + html_table(["part", "RMS (mm)", "share of the variance"], rows, "decomposition")
            + f'<p class="decomposition">{esc(sentence)}</p>')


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
    return html_figure("plot-workspace", fig,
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
        html_figure("plot-residuals", plots.pose_residuals(per_pose, named),
                "3-D error of each pose (RMS over its targets, log scale) with the nominal "
                "and the calibrated model; dashed: the RMS over all points (the table above)."),
        "<h2>Distribution of the errors</h2>",
        html_figure("plot-histograms", plots.histograms(points, named),
                "Histograms of the 3-D error of every measured target point."),
        "<h2>Where in the workspace</h2>", _workspace(calibration, gs),
    ])


def _iso(gs: list[Group]) -> str:
    rows = []
    for g in gs:
        iso = g.figures["iso9283"]
        for grp in (iso or {}).get("groups", []):
            for target, t in grp["targets"].items():
                rows.append([g.title, ", ".join(grp["pose_ids"]), target, str(t["n"]),
                             mm_cell(t["ap_before"]), mm_cell(t["ap_after"]), mm_cell(t["rp"])])
    if not rows:
        return ("<h2>ISO 9283</h2><p>No setpoint repeats in the file, so pose accuracy and "
                "repeatability (ISO 9283 §7.2) cannot be given; measure poses more than once "
                "to get them.</p>")
    return ("<h2>ISO 9283 pose accuracy and repeatability</h2><p>AP<sub>p</sub> = |mean "
            "attained − commanded position|; RP<sub>l</sub> = l̄ + 3·S<sub>l</sub>.</p>"
            + html_table(["poses", "repeated", "target", "n", "AP nominal (mm)",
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
                 ["max error (mm)", mm_cell(float(e[valid].max()), 6)],
                 ["RMS error (mm)", mm_cell(float(np.sqrt(np.mean(e[valid] ** 2))), 6)]]
    for label, line in zip(("coverage", "poses of this file"),
                           comp.coverage_lines(cov, "poses of this file")):
        partial = "cannot" in line or (label == "coverage" and cov["limits_percent"] < 99.999)
        rows.append([("WARNING: " if partial else "") + label, line])
    figure = html_figure("plot-coverage", plots.coverage(
        math.degrees(robot.tilt), tuple(grid["alpha"][[0, -1]]), tuple(grid["beta"][[0, -1]]),
        None if poses is None else poses[:, 1:],
        None if poses is None else comp.poses_inside(grid, poses)),
        "The compensation grid's α, β range (shaded) within the robot's limits (frame), and "
        "the poses of this file: filled where the table covers them (their z too), open "
        "where a controller could not look them up.")
    return ("<h2>Compensation table</h2>" + html_table(["", ""], rows, "compensation") + figure)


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
             mm_cell(limit), mm_cell(value), "holds" if ok else "FAILS"]
            for name, limit, value, ok in v.checks]
    table = (html_table(["quantity", "limit (mm)", "measured (mm)", ""], rows, "verdict")
             if rows else "")
    source = ""
    if g is not None:
        j = g.figures
        source = (f"<p>Measured on the {esc(g.title)} of {esc(Path(path).name)}: {j['poses']} "
                  f"poses, {j['points']} target points, 3-D error of the "
                  f"{_after_name(g)} target positions (the same in the tracker frame and in "
                  f"{{A}}), registration by {esc(j['registration'])}.</p>")
    return (f'<section id="verdict" class="verdict {cls}"><h2>Verdict: {v.word}</h2>'
            f"<p>{esc(v.reason)}</p>{table}{source}</section>")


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
    file_poses = None if judged is None else _file_poses(calibration, judged)
    body = [f"<h1>Calibration report: {esc(robot.name)}</h1>",
            f'<p class="headline">{esc(headline)}</p>',
            _verdict(verdict, judged, measurements),
            _summary(robot, calibration, measurements, gs, notes), _validation(gs),
            _plots(calibration, gs), parameters_section(calibration),
            _compensation(robot, calibration, compensation, file_poses), _iso(gs)]
    flagged = [f"{g.title}: {line}" for g in gs for line in _flagged(g.figures)]
    if flagged:
        body.append("<h2>Poses left out or flagged, and notes</h2><ul>"
                    + "".join(f"<li>{esc(n)}</li>" for n in flagged) + "</ul>")
    body.append(appendix(calibration))
    return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            f"<title>prrucal report: {esc(robot.name)}</title><style>{CSS}</style></head>"
            "<body>" + "".join(body) + "</body></html>\n")
