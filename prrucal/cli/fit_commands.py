"""Commands of the fit: identify."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer
from rich.table import Table

from ..errors import OptionError, PrrucalError
from ..numbers import NOISE
from .common import (
    LazyProgress,
    OutOpt,
    RobotOpt,
    SetOpt,
    command,
    err,
    option_value,
    outputs_not_inputs,
    read_measurements,
    read_robot,
    within,
)

if TYPE_CHECKING:  # the CLI imports numpy, pandas and scipy only when a command runs

    from ..fit import identify as ident


# ---------------------------------------------------------------- identify


def identify_report(res: ident.Result) -> Table:
    """A short Rich table of an identification result."""
    from ..fit.probe_rows import probe_summary

    t = Table(title=f"identification: {res.kind} model, {res.solver} solver", show_header=False)
    t.add_column("item")
    t.add_column("value")
    t.add_row("poses / equations", f"{res.poses} / {res.equations}")
    n = {s: sum(v == s for v in res.status.values()) for s in ("identified", "combination",
                                                                "held")}
    tol = res.tolerance
    t.add_row("parameters", f"{n['identified']} identified (σ data only and bias bound ≤ "
              f"{tol.length:g} mm / {tol.angle * 1e3:g} mrad), {n['combination']} only in "
              f"combinations, {n['held']} held at nominal"
              + (f" ({len(res.fixed)} fixed by --fix)" if res.fixed else ""))
    if res.prior is not None:
        pc = res.prior_check
        t.add_row("prior (MAP)", f"σ {res.prior.length:g} mm / {res.prior.angle * 1e3:g} mrad "
                  f"about nominal; prior χ² {pc.chi2:.1f} (expected {pc.expected:.1f})")
    else:
        t.add_row("prior", "none: the combinations the poses barely determine are left at "
                  "nominal (minimum norm)")
    t.add_row("condition number (scaled)", f"{res.condition:.3g}")
    reg = res.registration
    t.add_row("registration", "identified with the parameters (fewer than 3 usable base "
              "references)" if reg.identified else "base references" + (
                  ", their uncertainty in the covariance" if res.registration_nuisance
                  else ", exact (held fixed)"))
    if reg.residuals:
        t.add_row("base reference residuals", ", ".join(f"{k} {v:.4f}"
                                                         for k, v in reg.residuals.items())
                  + " mm")
    t.add_row("noise model", res.noise)
    for line in probe_summary(res.probes, res.probe_noise, res.probe_noise_given):
        t.add_row("6-D probe", line)
    t.add_row("residual RMS / max before", f"{res.before.rms:.4f} / {res.before.max:.4f} mm")
    t.add_row("residual RMS / max after", f"{res.after.rms:.4f} / {res.after.max:.4f} mm")
    t.add_row("noise estimate σ", f"{res.sigma:.4f} mm per coordinate" + (
        "" if res.base_sigma is None else
        f" (targets); base references {res.base_sigma:.4f} mm"))
    if res.chi2_dof is not None:
        t.add_row("χ²/dof (whitened)", f"{res.chi2_dof:.3f}")
    t.add_row("converged", f"{'yes' if res.converged else 'NO'}: {res.stop_reason} "
              f"({res.iterations} iterations)")
    if res.correlations:
        t.add_row("correlations |ρ| > 0.9", f"{len(res.correlations)}, strongest " + ", ".join(
            f"{a}~{b} {rho:+.3f}" for a, b, rho in res.correlations[:3]))
    if res.outliers:
        t.add_row("outliers excluded", ", ".join(f"{p}/{k} ({e:.3f} mm)"
                                                 for p, k, e in res.outliers[:8])
                  + (" …" if len(res.outliers) > 8 else ""))
    return t


def standard_error_table(res: ident.Result) -> Table:
    """Deviation and both standard errors of every estimated parameter (mm, mrad), with
    status: σ posterior (with the prior) and σ data only (the measurements alone)."""
    from ..fit.calibration import SIGMA_DATA, SIGMA_POSTERIOR

    t = Table(title="estimated parameters (1σ posterior, with the prior; 1σ data only, from "
                    "the measurements alone; bias bound: what the held parameters at their "
                    "tolerance can push into it)")
    numbers = ("deviation", SIGMA_POSTERIOR, SIGMA_DATA, "bias bound")
    for c in ("parameter", *numbers, "unit", "status"):
        t.add_column(c, justify="right" if c in numbers else "left")
    cat = {p.name: (k, p) for k, p in enumerate(res.model.catalogue)}
    for name, status in res.status.items():
        if status == "held":
            continue
        k, p = cat[name]
        f = 1e3 if p.is_angle else 1.0
        data = res.data_std_errors.get(name, res.std_errors[name])
        t.add_row(name, f"{res.model.deviation[k] * f:+.4f}", f"{res.std_errors[name] * f:.4f}",
                  f"{data * f:.4g}", f"{res.bias_bound.get(name, 0.0) * f:.4f}",
                  "mrad" if p.is_angle else "mm", status)
    return t


def not_identified_warnings(res: ident.Result) -> list[str]:
    """Warnings for actuator offsets and link lengths that are not individually identified."""
    from ..fit.calibration import SIGMA_DATA, SIGMA_POSTERIOR
    from ..fit.identifiability import ACTIONABLE

    out = []
    if res.prior_check is not None and res.prior_check.warning():
        out.append(f"warning: {res.prior_check.warning()}")
    for name, status in res.status.items():
        if not name.endswith(ACTIONABLE) or status == "identified":
            continue
        if status == "held":
            why = "--fix" if name in res.fixed else "not identifiable from these poses"
            out.append(f"warning: {name} is held at nominal ({why}); its deviation says "
                       "nothing about the machine")
        else:
            with_ = ", ".join(n for n, _ in res.combination.get(name, [])[:3])
            data = res.data_std_errors.get(name, res.std_errors[name])
            out.append(f"warning: {name} is not individually identified ({SIGMA_DATA} "
                       f"{data:.3g} mm, {SIGMA_POSTERIOR} {res.std_errors[name]:.3g} mm, "
                       "bias bound "
                       f"{res.bias_bound[name]:.3g} mm; known only with {with_}): do not "
                       "correct the machine by its value")
    return out


@command
def identify(
    measurements: Annotated[str, typer.Argument(help="measurement CSV from 'prrucal import'")],
    robot: RobotOpt,
    model: Annotated[str, typer.Option(help="complete or u-ignored")] = "complete",
    solver: Annotated[str, typer.Option(help="tls or ls")] = "tls",
    no_outliers: Annotated[bool, typer.Option("--no-outliers",
                                              help="keep every point (no outlier test)")] = False,
    subset: SetOpt = None,
    tracker_noise: Annotated[str | None, typer.Option(
        "--tracker-noise", help="weight the points by the tracker's noise: "
        "range=MM,angle=URAD (default: robot.yaml tracker.noise)")] = None,
    actuator_noise: Annotated[float | None, typer.Option(
        "--actuator-noise", callback=within(NOISE),
        help="1-sigma noise of each actuator reading d1..d3 (mm): "
        "errors-in-variables weighting; needs a tracker noise model")] = None,
    tolerance: Annotated[str, typer.Option(
        help="a parameter is 'identified' when its standard error is within this: "
             "length=MM,angle=MRAD")] = "length=0.05,angle=0.05",
    prior: Annotated[str | None, typer.Option(
        help="Gaussian prior about nominal, length=MM,angle=MRAD (MAP estimate), or 'none' "
             "(default: robot.yaml tolerances)")] = None,
    fix: Annotated[str | None, typer.Option(
        help="hold these parameters at nominal: NAME[,NAME…], glob patterns such as "
             "'L*.U.*'")] = None,
    allow_unconverged: Annotated[bool, typer.Option(
        "--allow-unconverged", help="write the calibration even if the fit did not "
                                    "converge")] = False,
    output: OutOpt = None,
) -> None:
    """Identify the geometric errors; writes the calibration YAML."""
    from ..deliver.compensate import file_sha256
    from ..fit import calibration as cal
    from ..fit import identify as ident
    from ..fit.identifiability import MODELS, parse_sizes, prior_option
    from ..io import write_text
    from ..measurement import tables
    from ..measurement.noise import noise_model, parse_tracker_noise
    from ..measurement.weights import measurement_weights

    outputs_not_inputs(output, measurements, robot)
    if model not in MODELS:
        raise OptionError(f"--model must be one of {', '.join(MODELS)}, not '{model}'")
    if solver not in ident.SOLVERS:
        raise OptionError(f"--solver must be one of {', '.join(ident.SOLVERS)}, not "
                          f"'{solver}'")
    with option_value("--tolerance"):
        tol = parse_sizes(tolerance, "--tolerance")
    with option_value("--tracker-noise"):
        spherical = None if tracker_noise is None else parse_tracker_noise(tracker_noise)
    rb = read_robot(robot)
    with option_value("--prior"):
        pri = prior_option(prior, rb)
    fixed = [] if fix is None else [p.strip() for p in fix.split(",") if p.strip()]
    with option_value("--fix"):
        _check_fix(rb, model, fix, fixed)
    _, noise = noise_model(rb, None, spherical)  # None: unweighted
    table = tables.measurement_columns(measurements)
    meas = read_measurements(measurements, rb, subset, require_set=True, table=table)
    env = cal.environment(table)  # temperature, pressure, humidity: mean and range
    try:
        weights = measurement_weights(meas, noise, rb)
        with LazyProgress("identifying", busy=True):  # identify reports no progress (yet)
            res = ident.identify(rb, meas, model, solver, outliers=not no_outliers,
                                 weights=weights, tolerance=tol, prior=pri,
                                 actuator_noise=actuator_noise, fix=fixed,
                                 orientation_noise=None if noise is None
                                 else noise.orientation)
    except PrrucalError as exc:
        raise exc.located(measurements, *_worst_cell(exc, table)) from None
    predicted = cal.predicted_accuracy(res, rb)
    if not res.converged and not allow_unconverged:
        _print_identify(res, predicted)
        raise PrrucalError(f"the fit did not converge ({res.stop_reason}); nothing written "
                           "(--allow-unconverged writes it anyway)")
    write_text(output, cal.dumps(res, rb, Path(measurements).name, file_sha256(measurements),
                                 subset, predicted, env, drift=table.notes.get("drift")))
    _print_identify(res, predicted)


def _worst_cell(exc: PrrucalError, table: Any) -> tuple[int | None, int | None]:
    """(line, column) of the x cell of the point a diverged fit names first ("largest
    residuals POSE/TARGET …"), or (None, None)."""
    import re

    from ..measurement.tables import column_number, row_lines

    found = re.search(r"largest residuals (\S+)/(\S+) ", exc.message)
    if found is None:
        return None, None
    rows = [k for k, (p, t) in enumerate(zip(table["pose_id"], table["target"], strict=True))
            if (p, t) == found.groups()]
    return (row_lines(table)[rows[0]], column_number(table, "x")) if rows else (None, None)


def _check_fix(rb: Any, kind: str, text: str | None, patterns: list[str]) -> None:
    """--fix must name parameters (globs) and leave at least one the data could identify."""
    from ..fit.diagnostics import matched
    from ..fit.identifiability import candidate_parameters, structural_identifiability
    from ..model import kinematics as kin

    if text is None:
        return
    if not patterns:
        raise PrrucalError("--fix needs at least one parameter name or pattern")
    model = kin.Model.nominal(rb)
    held = matched(patterns, [p.name for p in model.catalogue])
    names = [model.catalogue[k].name for k in candidate_parameters(model, kind)]
    free = [names[k] for k in structural_identifiability(rb, kind, False).identified
            if names[k] not in held]
    if not free:
        raise PrrucalError(f"--fix '{text}' holds every parameter the data could identify "
                           f"({kind} model): nothing left to fit; fix fewer")


def _print_identify(res: ident.Result, predicted: dict[str, Any]) -> None:
    t = identify_report(res)
    for key, label in (("base_frame", "in {A}"), ("tracker_frame", "as the tracker sees it")):
        if key in predicted:
            p = predicted[key]
            t.add_row(f"predicted accuracy {label}", f"1σ RMS {p['rms']:.4f} mm, 95 % "
                      f"{p['p95']:.4f} mm over the workspace ({p['points']} points)")
    err.print(t)
    err.print(standard_error_table(res))
    for line in not_identified_warnings(res):
        err.print(line, markup=False, soft_wrap=True)
