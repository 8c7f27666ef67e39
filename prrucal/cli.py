"""prrucal command line: parse options, read and write files, print. The work is in the library."""

from __future__ import annotations

import functools
import os
import sys
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, TypeVar

import typer
from rich.console import Console
from rich.table import Table

from .errors import PrrucalError

if TYPE_CHECKING:  # the CLI imports numpy, pandas and scipy only when a command runs
    import pandas as pd

    from . import identify as ident
    from .measurements import Measurements
    from .robot import Robot

app = typer.Typer(add_completion=False, no_args_is_help=True, rich_markup_mode=None,
                  help="Calibrate a 3-PRRU parallel manipulator measured with a laser tracker.")


def _version(value: bool) -> None:
    if value:
        from importlib.metadata import version

        typer.echo(f"prrucal {version('prrucal')}")
        raise typer.Exit(0)


@app.callback()
def _root(version: Annotated[bool, typer.Option(
        "--version", callback=_version, is_eager=True,
        help="print the installed version and exit")] = False) -> None:
    """Calibrate a 3-PRRU parallel manipulator measured with a laser tracker."""
err = Console(stderr=True, highlight=False, emoji=False)
F = TypeVar("F", bound=Callable[..., Any])

RobotOpt = Annotated[Path, typer.Option("--robot", "-r", metavar="ROBOT.yaml",
                                         help="robot.yaml (nominal description)")]
CalOpt = Annotated[Path | None, typer.Option("--calibration", "-c", metavar="CAL.yaml",
                                             help="calibration YAML from 'prrucal identify'")]
OutOpt = Annotated[str | None, typer.Option("--output", "-o", metavar="FILE",
                                            help="output file (default: standard output)")]


INTERRUPTED = 130
"""Exit status after Ctrl-C (128 + SIGINT, as shells report it)."""


def command(fn: F) -> F:
    """Run a command; a PrrucalError becomes one line on stderr and exit status 1."""
    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return fn(*args, **kwargs)
        except PrrucalError as exc:
            err.print(f"prrucal: error: {exc}", markup=False, soft_wrap=True)
            raise typer.Exit(1) from None
        except BrokenPipeError:  # e.g. '| head': the reader went away; stay quiet
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
            raise typer.Exit(141) from None
        except KeyboardInterrupt:
            err.print("prrucal: interrupted", markup=False, soft_wrap=True)
            raise typer.Exit(INTERRUPTED) from None
        except (typer.Exit, typer.Abort):
            raise
        except Exception as exc:  # a bug: say so in one line, never a traceback
            err.print(f"prrucal: internal error ({type(exc).__name__}: {exc}); please report it",
                      markup=False, soft_wrap=True)
            raise typer.Exit(70) from None
    return wrapper  # type: ignore[return-value]


SetOpt = Annotated[str | None, typer.Option(
    "--set", metavar="NAME",
    help="use only poses whose 'set' column has this value (e.g. calibration), or 'all'")]


class LazyProgress:
    """Progress on stderr, on terminals only: a bar that appears once work is reported
    through the callback ``(done, total)``; with ``busy`` an indeterminate one from the start
    (for work that reports nothing, or not yet). Transient: nothing is left on the screen."""

    def __init__(self, what: str, busy: bool = False) -> None:
        from rich.progress import Progress

        self.what, self.busy, self.task = what, busy, None
        self.bar = Progress(console=err, transient=True)

    def __call__(self, done: int, total: int) -> None:
        if self._started(total):
            self.bar.update(self.task, completed=done, total=total)

    def _started(self, total: int | None) -> bool:
        if self.task is None and err.is_terminal:
            self.bar.start()
            self.task = self.bar.add_task(self.what, total=total)
        return self.task is not None

    def __enter__(self) -> LazyProgress:
        if self.busy:
            self._started(None)
        return self

    def __exit__(self, *exc: object) -> None:
        if self.task is not None:
            self.bar.stop()


def _robot(path: Path) -> Robot:
    from .robot import load_robot

    return load_robot(path)


def _sets(df: pd.DataFrame) -> list[str]:
    """The table's non-empty ``set`` values over its pose rows."""
    from . import tables

    poses = ~tables.is_base(df["pose_id"].tolist())
    return sorted(set(df.loc[poses, "set"].astype(str)) - {"", "nan"})


def _measurements(path: str, robot: Robot, subset: str | None,
                  require_set: bool = False) -> Measurements:
    """The measurement table, restricted to one ``set`` (base references always kept).

    ``--set all`` keeps every pose; with ``require_set`` a table with more than one set
    must say which (identify never mixes validation poses into a fit by default).
    """
    from . import tables
    from .measurements import from_table

    df = tables.read_measurements(path)
    if subset is None and require_set and "set" in df.columns and len(_sets(df)) > 1:
        raise PrrucalError(f"the table has a 'set' column ({', '.join(_sets(df))}): give "
                           "--set NAME to fit those poses, or --set all", path)
    if subset == "all":
        subset = None
    elif subset is not None:
        if "set" not in df.columns:
            raise PrrucalError(f"--set {subset}: the table has no 'set' column", path)
        base = tables.is_base(df["pose_id"].tolist())
        keep = base | (df["set"].astype(str) == subset).to_numpy()
        if not (keep & ~base).any():
            raise PrrucalError(f"--set {subset}: no poses in that set (sets: "
                               f"{', '.join(_sets(df)) or 'none'})", path)
        lines = [n for n, k in zip(tables.row_lines(df), keep) if k]
        df = df[keep].reset_index(drop=True)
        df.attrs["lines"] = tables.LineNumbers(lines)
    elif "set" in df.columns and not require_set:
        sets = _sets(df)
        if len(sets) > 1:
            err.print(f"note: using the poses of every set ({', '.join(sets)}); "
                      f"--set NAME selects one", markup=False, soft_wrap=True)
    return from_table(df, robot, path)


# ---------------------------------------------------------------- check


@app.command()
@command
def check(
    robot_file: Annotated[Path, typer.Argument(metavar="ROBOT.yaml",
                                               help="robot.yaml to check")],
    as_json: Annotated[bool, typer.Option("--json", help="print JSON (mm, deg)")] = False,
    output: OutOpt = None,
) -> None:
    """Check a robot.yaml before measuring.

    Validates the file, then reports the reachable workspace within the limits, the actuator
    range used, the worst singularity figure, which parameters the geometry can identify (and
    what absorbs the others), and how well the base references fix the base frame.
    """
    from . import check as ck

    _write_report(output, as_json, ck.check(_robot(robot_file)), ck.to_json, ck.summary_lines)


def _write_report(output: str | None, as_json: bool, rep: Any,
                  to_json: Callable[[Any], Any], summary_lines: Callable[[Any], list[str]]
                  ) -> None:
    """``to_json(rep)`` as JSON (``--json``, or an output name ending in .json), else
    ``summary_lines(rep)``."""
    import json

    from .io import write_text

    if as_json or (output is not None and output.endswith(".json")):
        write_text(output, json.dumps(to_json(rep), indent=2) + "\n")
    else:
        write_text(output, "\n".join(summary_lines(rep)) + "\n")


# ---------------------------------------------------------------- ik / fk


UncOpt = Annotated[bool, typer.Option(
    "--uncertainty", help="add 1-sigma columns from the calibration's covariance")]


def _kinematics_table(robot: Path, calibration: Path | None, uncertainty: bool,
                      output: str | None, table: Callable[..., pd.DataFrame],
                      flagged: str) -> None:
    """Shared body of ik and fk: model (and covariance), table, write, a note on flagged rows."""
    from . import calibration as cal
    from . import kinematics as kin
    from . import tables

    rb = _robot(robot)
    if not uncertainty:
        out = table(cal.model_for(rb, calibration), None)
    elif calibration is None:
        raise PrrucalError("--uncertainty needs --calibration CAL (the covariance of a "
                           "calibration)")
    else:
        calib = cal.load_calibration(calibration, rb)
        if calib.covariance is None:
            raise PrrucalError("has no covariance of the identified parameters (made by an "
                               "older prrucal?): run 'prrucal identify' again for "
                               "--uncertainty", str(calibration))
        out = table(calib.model, (calib.covariance, calib.covariance_names))
    tables.write_table(out, output)
    bad = out["status"] != "ok"
    if bad.any():
        why = out["status"][bad].value_counts()
        err.print(f"{int(bad.sum())} of {len(out)} {flagged}: " + ", ".join(
            f"{n} {kin.STATUS_WORDS.get(s, s)}" for s, n in why.items())
            + " (see the status column)", markup=False, soft_wrap=True)


@app.command()
@command
def ik(poses: Annotated[str, typer.Argument(
           help="poses CSV pose_id,z,alpha,beta (mm, deg); - for stdin")],
       robot: RobotOpt, calibration: CalOpt = None, uncertainty: UncOpt = False,
       compensation: Annotated[str | None, typer.Option(
           "--compensation", metavar="COMP.yaml",
           help="interpolate this grid table as the controller does (nominal IK + trilinear "
                "offset) instead of solving a model")] = None,
       output: OutOpt = None) -> None:
    """Setpoints d1..d3 (and parasitic x, y, γ) for poses (z, α, β)."""
    from . import poses as poses_mod
    from . import tables

    if compensation is not None:
        from . import controller

        if calibration is not None or uncertainty:
            raise PrrucalError("give --calibration (and --uncertainty) or --compensation, "
                               "not both")
        table = controller.load_compensation(compensation)
        tables.write_table(controller.interpolated_table(_robot(robot), table,
                                                         tables.read_poses(poses), poses),
                           output)
        return
    _kinematics_table(robot, calibration, uncertainty, output,
                      lambda m, c: poses_mod.ik_table(m, tables.read_poses(poses), c),
                      "poses are not reachable (reachable=false)")


@app.command()
@command
def fk(setpoints: Annotated[str, typer.Argument(
           help="setpoints CSV pose_id,d1,d2,d3 (mm); - for stdin")],
       robot: RobotOpt, calibration: CalOpt = None, uncertainty: UncOpt = False,
       output: OutOpt = None) -> None:
    """Platform poses for actuator setpoints.

    Solved by Newton on the closure equations; setpoints without a pose keep their row.
    """
    from . import poses as poses_mod
    from . import tables

    _kinematics_table(robot, calibration, uncertainty, output,
                      lambda m, c: poses_mod.fk_table(m, tables.read_setpoints(setpoints), c),
                      "setpoints gave no pose within the limits")


# ---------------------------------------------------------------- plan


@app.command()
@command
def plan(
    robot: RobotOpt,
    count: Annotated[int | None, typer.Option(help="number of calibration poses")] = None,
    accuracy: Annotated[float | None, typer.Option(
        help="instead of --count: the fewest poses whose predicted held-out target RMS "
             "over the workspace is at most this (mm)")] = None,
    validation: Annotated[int, typer.Option(help="number of validation poses")] = 0,
    repeat: Annotated[int, typer.Option(
        help="visits of each of 5 spread poses (ISO 9283 accuracy and repeatability), "
             "in the validation set")] = 0,
    criterion: Annotated[str, typer.Option(
        help="i: I-optimal (predicted workspace RMS); d: D-optimal (log det)")] = "i",
    noise: Annotated[float | None, typer.Option(
        help="tracker noise σ per coordinate (mm) for the prediction")] = None,
    tracker_noise: Annotated[str | None, typer.Option(
        "--tracker-noise", help="range=MM,angle=URAD (spherical tracker model; default: "
                                "robot.yaml tracker.noise, else σ = 0.01 mm)")] = None,
    model: Annotated[str, typer.Option(help="complete or u-ignored")] = "complete",
    seed: Annotated[int, typer.Option(help="random seed of the candidate poses")] = 0,
    output: OutOpt = None,
) -> None:
    """Measurement poses the tracker can see, optimal for calibration.

    I-optimal (predicted workspace RMS, the default) or D-optimal (Sun & Hollerbach's O1)
    calibration poses, plus validation and repeated poses.
    """
    from . import tables
    from .noise import parse_tracker_noise
    from .plan import plan_poses

    if noise is not None and tracker_noise is not None:
        raise PrrucalError("give --noise or --tracker-noise, not both")
    rb = _robot(robot)
    model_noise = parse_tracker_noise(tracker_noise) if tracker_noise is not None else noise
    with LazyProgress("selecting poses") as progress:
        table, rep = plan_poses(rb, count, validation, model, seed, progress=progress,
                                criterion=criterion, noise=model_noise, accuracy=accuracy,
                                repeat=repeat)
    tables.write_table(table, output)
    if rep.curve:
        err.print(_accuracy_curve(rep))
    err.print(_plan_report(rep))


def _accuracy_curve(rep: Any) -> Table:
    """Predicted accuracy against N along the greedy order (about a dozen rows)."""
    t = Table(title=f"predicted held-out target RMS against N ({rep.noise})")
    t.add_column("calibration poses N", justify="right")
    t.add_column("predicted RMS (mm)", justify="right")
    step = max(1, len(rep.curve) // 12)
    shown = rep.curve[::step] + ([rep.curve[-1]] if (len(rep.curve) - 1) % step else [])
    for n, rms in shown:
        t.add_row(str(n), f"{rms:.4f}")
    return t


def _plan_report(rep: Any) -> Table:
    name = {"d": "D-optimal", "i": "I-optimal"}[rep.criterion]
    extra = f" + {rep.repeat} visits of 5 repeated poses" if rep.repeat else ""
    t = Table(title=f"plan: {rep.count} calibration + {rep.validation} validation poses{extra} "
                    f"({rep.kind} model, {name})", show_header=False)
    t.add_column("item")
    t.add_column("value")
    if rep.accuracy is not None:
        t.add_row("requested accuracy", f"{rep.accuracy:g} mm → {rep.count} poses")
    t.add_row("feasible candidates", f"{rep.candidates} of {rep.reachable} reachable (the "
                                     "others see no target, or one within 1° of its cone's "
                                     "edge)")
    t.add_row("candidates seeing each target",
              ", ".join(f"{k} {v}" for k, v in rep.visible.items()))
    t.add_row("observability O1 (planned)", f"{rep.index:.4g}")
    t.add_row("O1 of random feasible sets", f"mean {rep.random_index_mean:.4g}, "
                                             f"max {rep.random_index_max:.4g}")
    t.add_row("predicted held-out target RMS (planned)",
              f"{rep.predicted_rms:.4f} mm (95 % of points below {rep.predicted_p95:.4f})")
    if rep.predicted_frame_rms is not None:
        t.add_row("… in {A}, with the base references' noise",
                  f"{rep.predicted_frame_rms:.4f} mm")
    t.add_row("predicted held-out RMS (random, median)", f"{rep.random_rms_median:.4f} mm")
    t.add_row("noise model of the prediction", rep.noise)
    t.add_row("condition number (planned)", f"{rep.condition:.4g}")
    t.add_row("condition number (random, median)", f"{rep.random_condition_median:.4g}")
    t.add_row("smallest N for full rank", f"{rep.full_rank_count} (rank {rep.rank})")
    return t


# ---------------------------------------------------------------- simulate / import


@app.command()
@command
def simulate(
    setpoints: Annotated[str, typer.Argument(help="setpoints CSV (e.g. from 'prrucal ik')")],
    robot: RobotOpt,
    seed: Annotated[int, typer.Option(help="random seed of the virtual machine and noise")] = 0,
    noise: Annotated[float | None, typer.Option(
        help="isotropic tracker noise, 1-sigma per coordinate (mm); default 0.01, or "
             "robot.yaml tracker.noise when it has one")] = None,
    tracker_noise: Annotated[str | None, typer.Option(
        help="spherical tracker noise range=MM,angle=URAD (1-sigma along the beam, of each "
             "angle); wins over robot.yaml tracker.noise; not with --noise")] = None,
    error_scale: Annotated[float | None, typer.Option(
        help="scale of the geometric errors (default 1)")] = None,
    no_u_defects: Annotated[bool, typer.Option("--no-u-defects",
                                               help="perfect U joints")] = False,
    machine: Annotated[Path | None, typer.Option(
        help="measure this saved machine (a --truth YAML) again, fresh noise from --seed")] = None,
    truth: Annotated[Path | None, typer.Option(help="write the true errors to this YAML")] = None,
    output: OutOpt = None,
) -> None:
    """Measure a virtual machine: writes a generic tracker CSV.

    The machine has random geometric errors (drawn from --seed; --machine TRUTH.yaml measures
    a saved one again). Noise: --tracker-noise or --noise (not both); without either,
    robot.yaml tracker.noise. The virtual tracker stands at robot.yaml tracker.position, when
    given; only the targets it sees are written (nest normal within tracker.acceptance_angle
    of it).
    """
    import numpy as np

    from . import simulate as sim
    from . import tables
    from .io import check_output, dump_yaml, write_text
    from .noise import noise_model, parse_tracker_noise

    rb = _robot(robot)
    sigma, spherical = noise_model(
        rb, noise, None if tracker_noise is None else parse_tracker_noise(tracker_noise))
    if error_scale is not None and error_scale < 0:
        raise PrrucalError("--error-scale must be ≥ 0")
    if machine is not None and (error_scale is not None or no_u_defects):
        raise PrrucalError("--machine measures a saved machine: --error-scale and "
                           "--no-u-defects do not apply")
    sp = tables.read_setpoints(setpoints)
    if "reachable" in sp.columns:
        bad = sp["pose_id"][sp["reachable"].str.lower() == "false"].tolist()
        if bad:
            raise PrrucalError(f"{len(bad)} setpoints are marked reachable=false "
                               f"({', '.join(bad[:5])}); remove them first", setpoints)
    for path in (output, truth):
        if path is not None and str(path) != "-":
            check_output(path)
    rng = np.random.default_rng(seed)
    vm = sim.load_machine(machine, rb) if machine is not None else sim.make_machine(
        rb, rng, error_scale=1.0 if error_scale is None else error_scale,
        u_defects=not no_u_defects)
    placed = None if rb.tracker is None else rb.tracker.position
    if placed is not None and np.abs(vm.tracker_position - placed).max() > 1e-6:
        err.print(f"note: the saved machine's tracker stands at "
                  f"{np.round(vm.tracker_position, 3).tolist()} in {{A}}, not at robot.yaml "
                  f"tracker.position {placed.tolist()}", markup=False, soft_wrap=True)
    try:
        got = sim.measure(rb, vm, sp[["d1", "d2", "d3"]].to_numpy(float),
                          sp["pose_id"].tolist(), rng, sigma, spherical)
    except PrrucalError as exc:
        raise exc.located(setpoints) from None
    tables.write_table(got.rows(), output, float_format="%.6f")
    if truth is not None:
        write_text(truth, dump_yaml(sim.machine_truth(vm)))
    if got.missing:
        err.print(f"{got.missing} of {got.seen.size} target points not visible to the virtual "
                  "tracker (not written)", markup=False, soft_wrap=True)
    if got.blind:
        err.print(f"{len(got.blind)} pose(s) with no visible target: "
                  f"{', '.join(got.blind[:10])}{' …' if len(got.blind) > 10 else ''}",
                  markup=False, soft_wrap=True)
    if "targets" in sp.columns:
        unseen, unplanned = got.against_plan(sp["targets"].fillna("").tolist())
        if unseen or unplanned:
            err.print(f"against the setpoints' targets column: {unseen} planned target "
                      f"point(s) not seen, {unplanned} seen but not planned", markup=False,
                      soft_wrap=True)


@app.command(name="import")
@command
def import_(
    tracker_csv: Annotated[str, typer.Argument(metavar="TRACKER.csv",
                                               help="tracker export; - for stdin")],
    setpoints: Annotated[str, typer.Option(help="setpoints CSV the poses were driven with")],
    robot: RobotOpt,
    fmt: Annotated[str, typer.Option("--format", help="auto, generic or sa")] = "auto",
    units: Annotated[str | None, typer.Option(
        help="length unit of the tracker file: mm, m or in (default: the unit its axis "
             "comment names, else mm)")] = None,
    pattern: Annotated[str | None, typer.Option(
        help="regex with groups 'pose' and 'target' matched against a single point name "
             "(default: split at the last _ or .) or against 'Group.Point'")] = None,
    columns: Annotated[str | None, typer.Option(
        help="fields of a headerless export, e.g. 'Group,Target,X,Y,Z,Ux,Uy,Uz'")] = None,
    max_drift: Annotated[float, typer.Option(
        help="largest displacement (mm) allowed between base-reference sets")] = 0.05,
    output: OutOpt = None,
) -> None:
    """Join a tracker log with its setpoints.

    Writes the measurement CSV that identify and validate read.
    """
    from . import tables, tracker

    rb = _robot(robot)
    table, report = tracker.import_tracker(tracker_csv, setpoints, rb, fmt=fmt, units=units,
                                           pattern=pattern, columns=columns,
                                           max_drift=max_drift)
    tables.write_table(table, output)
    for line in report.summary():
        err.print(line, markup=False, soft_wrap=True)


# ---------------------------------------------------------------- identify


def identify_report(res: ident.Result) -> Table:
    """A short Rich table of an identification result."""
    t = Table(title=f"identification: {res.kind} model, {res.solver} solver", show_header=False)
    t.add_column("item")
    t.add_column("value")
    t.add_row("poses / equations", f"{res.poses} / {res.equations}")
    n = {s: sum(v == s for v in res.status.values()) for s in ("identified", "combination",
                                                                "held")}
    tol = res.tolerance
    t.add_row("parameters", f"{n['identified']} identified (standard error ≤ {tol.length:g} mm "
              f"/ {tol.angle * 1e3:g} mrad), {n['combination']} only in combinations, "
              f"{n['held']} held at nominal")
    if res.prior is not None:
        t.add_row("prior (MAP)", f"σ {res.prior.length:g} mm / {res.prior.angle * 1e3:g} mrad "
                  "about nominal")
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
    t.add_row("residual RMS / max before", f"{res.before.rms:.4f} / {res.before.max:.4f} mm")
    t.add_row("residual RMS / max after", f"{res.after.rms:.4f} / {res.after.max:.4f} mm")
    t.add_row("noise estimate σ", f"{res.sigma:.4f} mm per coordinate")
    if res.chi2_dof is not None:
        t.add_row("χ²/dof (whitened)", f"{res.chi2_dof:.3f}")
    t.add_row("converged", f"{'yes' if res.converged else 'NO'}: {res.stop_reason} "
              f"({res.iterations} iterations)")
    if res.outliers:
        t.add_row("outliers excluded", ", ".join(f"{p}/{k} ({e:.3f} mm)"
                                                 for p, k, e in res.outliers[:8])
                  + (" …" if len(res.outliers) > 8 else ""))
    return t


def standard_error_table(res: ident.Result) -> Table:
    """Deviation ± standard error of every estimated parameter (mm, mrad), with status."""
    t = Table(title="estimated parameters (± 1 standard error)")
    for c in ("parameter", "deviation", "± std error", "unit", "status"):
        t.add_column(c, justify="right" if c in ("deviation", "± std error") else "left")
    cat = {p.name: (k, p) for k, p in enumerate(res.model.catalogue)}
    for name, status in res.status.items():
        if status == "held":
            continue
        k, p = cat[name]
        f = 1e3 if p.is_angle else 1.0
        t.add_row(name, f"{res.model.deviation[k] * f:+.4f}", f"{res.std_errors[name] * f:.4f}",
                  "mrad" if p.is_angle else "mm", status)
    return t


def not_identified_warnings(res: ident.Result) -> list[str]:
    """Warnings for actuator offsets and link lengths that are not individually identified."""
    from .identifiability import ACTIONABLE

    out = []
    for name, status in res.status.items():
        if not name.endswith(ACTIONABLE) or status == "identified":
            continue
        if status == "held":
            out.append(f"warning: {name} is held at nominal (not identifiable from these "
                       "poses); its deviation says nothing about the machine")
        else:
            with_ = ", ".join(n for n, _ in res.combination.get(name, [])[:3])
            out.append(f"warning: {name} is not individually identified (standard error "
                       f"{res.std_errors[name]:.3g} mm; known only with {with_}): do not "
                       "correct the machine by its value")
    return out


@app.command()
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
        "--actuator-noise", help="1-sigma noise of each actuator reading d1..d3 (mm): "
        "errors-in-variables weighting; needs a tracker noise model")] = None,
    tolerance: Annotated[str, typer.Option(
        help="a parameter is 'identified' when its standard error is within this: "
             "length=MM,angle=MRAD")] = "length=0.05,angle=0.05",
    prior: Annotated[str | None, typer.Option(
        help="Gaussian prior about nominal, length=MM,angle=MRAD (MAP estimate)")] = None,
    allow_unconverged: Annotated[bool, typer.Option(
        "--allow-unconverged", help="write the calibration even if the fit did not "
                                    "converge")] = False,
    output: OutOpt = None,
) -> None:
    """Identify the geometric errors; writes the calibration YAML."""
    from . import calibration as cal
    from . import identify as ident
    from .compensate import file_sha256
    from .identifiability import MODELS, parse_sizes
    from .io import write_text
    from .noise import noise_model, parse_tracker_noise
    from .weights import measurement_weights

    rb = _robot(robot)
    if model not in MODELS:
        raise PrrucalError(f"--model must be one of {', '.join(MODELS)}, not '{model}'")
    if solver not in ident.SOLVERS:
        raise PrrucalError(f"--solver must be one of {', '.join(ident.SOLVERS)}, not "
                           f"'{solver}'")
    tol = parse_sizes(tolerance, "--tolerance")
    if actuator_noise is not None and not (0 < actuator_noise < float("inf")):
        raise PrrucalError(f"--actuator-noise must be a positive number (mm), not "
                           f"{actuator_noise:g}")
    pri = None if prior is None else parse_sizes(prior, "--prior")
    _, noise = noise_model(rb, None, None if tracker_noise is None
                           else parse_tracker_noise(tracker_noise))  # None: unweighted
    meas = _measurements(measurements, rb, subset, require_set=True)
    try:
        weights = measurement_weights(meas, noise)
        with LazyProgress("identifying", busy=True):  # identify reports no progress (yet)
            res = ident.identify(rb, meas, model, solver, outliers=not no_outliers,
                                 weights=weights, tolerance=tol, prior=pri,
                                 actuator_noise=actuator_noise)
    except PrrucalError as exc:
        raise exc.located(measurements) from None
    predicted = cal.predicted_accuracy(res, rb)
    if not res.converged and not allow_unconverged:
        _print_identify(res, predicted)
        raise PrrucalError(f"the fit did not converge ({res.stop_reason}); nothing written "
                           "(--allow-unconverged writes it anyway)")
    write_text(output, cal.dumps(res, rb, Path(measurements).name, file_sha256(measurements),
                                 subset, predicted))
    _print_identify(res, predicted)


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


# ---------------------------------------------------------------- validate / compensate


@app.command()
@command
def validate(
    measurements: Annotated[str, typer.Argument(help="measurement CSV of held-out poses")],
    robot: RobotOpt,
    calibration: Annotated[Path, typer.Option("--calibration", "-c", metavar="CAL.yaml",
                                              help="calibration YAML to check")],
    subset: SetOpt = None,
    commanded: Annotated[str | None, typer.Option(
        help="poses CSV that was commanded (measurements taken after compensation)")] = None,
    as_json: Annotated[bool, typer.Option("--json", help="print JSON (mm)")] = False,
    in_sample: Annotated[bool, typer.Option(
        "--in-sample", help="also score poses the calibration was fitted on")] = False,
    output: OutOpt = None,
) -> None:
    """Nominal vs calibrated errors on held-out measurements.

    The 3-D distance between each measured target and the model's prediction, in the
    tracker frame registered by that file's base references.
    """
    from . import calibration as cal
    from . import tables
    from . import validate as val
    from .compensate import file_sha256

    rb = _robot(robot)
    calib = cal.load_calibration(calibration, rb)
    meas = _measurements(measurements, rb, subset)
    sha = file_sha256(measurements)
    if commanded is None:
        rep = val.validate(rb, calib, meas, sha, held_out_only=not in_sample)
    else:
        rep = val.validate_commanded(rb, calib, meas, tables.read_poses(commanded), commanded,
                                     sha, held_out_only=not in_sample)
    _write_report(output, as_json, rep, val.to_json, val.summary_lines)


@app.command()
@command
def compensate(
    robot: RobotOpt,
    calibration: Annotated[Path, typer.Option("--calibration", "-c", metavar="CAL.yaml",
                                              help="calibration YAML")],
    poses: Annotated[str | None, typer.Argument(help="poses CSV (or use --grid)")] = None,
    grid: Annotated[str | None, typer.Option(
        metavar="SPEC", help='grid "z=370:430:30,alpha=-10:10:10,beta=-10:10:10" (start:stop:step, '
             "inclusive; mm, deg)")] = None,
    max_interpolation_error: Annotated[float | None, typer.Option(
        "--max-interpolation-error", metavar="MM",
        help="halve grid steps until the trilinear error of the offsets is at most MM")] = None,
    fmt: Annotated[str | None, typer.Option(
        "--format", help="yaml or csv (default: from the -o name, else yaml)")] = None,
    output: OutOpt = None,
) -> None:
    """Compensation table for the controller.

    Nominal and corrected setpoints per grid node or listed pose.
    """
    from . import calibration as cal
    from . import compensate as comp
    from . import tables
    from .io import write_text

    if (poses is None) == (grid is None):
        raise PrrucalError("give either a poses CSV or --grid, not both or neither")
    if max_interpolation_error is not None and (grid is None or max_interpolation_error <= 0):
        raise PrrucalError("--max-interpolation-error needs --grid and a value > 0 (mm)")
    kind = comp.output_format(fmt, output)
    rb = _robot(robot)
    calib = cal.load_calibration(calibration, rb)
    if grid is not None:
        table = comp.grid_table(rb, calib, comp.parse_grid(grid), max_interpolation_error)
    else:
        df = tables.read_poses(poses)
        table = comp.compensation_table(rb, calib, df[["z", "alpha", "beta"]].to_numpy(float),
                                        pose_ids=df["pose_id"].tolist(), source=poses)
    write_text(output, comp.dumps_csv(table) if kind == "csv" else comp.dumps(table))
    for line in comp.summary_lines(table):
        err.print(line, markup=False, soft_wrap=True)


@app.command()
@command
def report(
    measurements: Annotated[str, typer.Argument(
        metavar="MEAS.csv", help="measurement CSV (a 'set' column separates held-out poses)")],
    robot: RobotOpt,
    calibration: Annotated[Path, typer.Option("--calibration", "-c", metavar="CAL.yaml",
                                              help="calibration YAML to report on")],
    compensation: Annotated[str | None, typer.Option(
        "--compensation", metavar="COMP.yaml",
        help="also report this compensation table's interpolation error")] = None,
    output: OutOpt = None,
) -> None:
    """A self-contained HTML report of a calibration.

    One page: errors before/after, where they are, the parameters (needs matplotlib).
    """
    from . import calibration as cal
    from . import report as rp
    from .io import write_text

    rb = _robot(robot)
    calib = cal.load_calibration(calibration, rb)
    write_text(output, rp.build(rb, calib, measurements, compensation))
    if output not in (None, "-"):
        err.print(f"report written to {output}", markup=False, soft_wrap=True)


# ---------------------------------------------------------------- study


@app.command()
@command
def study(
    robot: Annotated[Path | None, typer.Option("--robot", "-r",
                                               help="robot.yaml (default: the sample robot)")
                     ] = None,
    trials: Annotated[int, typer.Option(help="virtual machines per case")] = 20,
    seed: Annotated[int, typer.Option(help="random seed")] = 0,
    poses: Annotated[int, typer.Option(help="calibration poses per trial")] = 60,
    noise: Annotated[float, typer.Option(help="tracker noise σ per coordinate (mm)")] = 0.01,
    jobs: Annotated[int, typer.Option(help="parallel processes")] = 1,
    scheduler: Annotated[str | None, typer.Option(
        help="run the trials on the Dask cluster of this scheduler (e.g. tcp://host:8786; "
             "needs prrucal[distributed])")] = None,
    u_scale: Annotated[float, typer.Option(
        help="scale of the U-joint defects (1: ~0.08 mm and ~1 mrad)")] = 1.0,
    output: OutOpt = None,
) -> None:
    """Monte Carlo: complete vs u-ignored model.

    Virtual machines with and without U-joint defects, held-out errors of both models.
    """
    from . import study as st
    from . import tables
    from .io import check_output
    from .robot import sample_robot_path

    if trials < 2 or poses < 1 or noise < 0 or jobs < 1 or u_scale < 0:
        raise PrrucalError("need --trials ≥ 2, --poses ≥ 1, --noise ≥ 0, --jobs ≥ 1, "
                           "--u-scale ≥ 0")
    if scheduler is not None and jobs != 1:
        raise PrrucalError("give --jobs or --scheduler, not both (the cluster has its workers)")
    if output is not None and output != "-":
        check_output(output)  # before the trials, not after
    rb = _robot(robot or sample_robot_path())
    config = st.StudyConfig(trials=trials, seed=seed, poses=poses, noise=noise,
                            u_scale=u_scale)
    with LazyProgress("trials") as progress:
        rows = st.run_study(rb, config, jobs, progress, scheduler)
    summary = st.summarise(rows)
    tables.write_table(summary, output, float_format="%.6g")
    err.print(study_table(summary, config))


def study_table(summary: pd.DataFrame, config: Any) -> Table:
    """Rich table of the study summary (µm, %)."""
    t = Table(title=f"held-out target error, {config.trials} trials × {config.poses} poses, "
                    f"σ = {config.noise} mm, U defects × {config.u_scale:g}")
    for c in ("machine", "model", "before (µm)", "after (µm)", "improvement (%)"):
        t.add_column(c)
    for r in summary.itertuples():
        t.add_row(r.machine, r.model, f"{1e3 * r.before_mean:.1f} ± {1e3 * r.before_std:.1f}",
                  f"{1e3 * r.after_mean:.2f} ± {1e3 * r.after_std:.2f}",
                  f"{r.improvement_mean:.2f} ± {r.improvement_std:.2f}")
    return t


# ---------------------------------------------------------------- demo


@app.command()
@command
def demo(workdir: Annotated[Path | None, typer.Option(
        help="folder for the demo's files (default: a temporary folder, removed at the end)")
        ] = None) -> None:
    """The whole workflow on the sample robot, command by command.

    check → plan → ik → simulate → import → identify → validate → compensate → re-measure,
    with a summary.
    """
    import shlex
    import tempfile
    import time

    from . import demo as dm

    click_cmd = typer.main.get_command(app)
    started = time.perf_counter()

    def invoke(args: list[str]) -> int:
        code = int(click_cmd.main(args=args, prog_name="prrucal", standalone_mode=False) or 0)
        sys.stdout.flush()  # a step's table (validate) before the next step's messages
        if code == INTERRUPTED:  # Ctrl-C in a step, which said so: stop the demo the same way
            raise typer.Exit(INTERRUPTED)
        return code

    def announce(what: str, args: list[str]) -> None:
        """The step and its command, never wrapped, so that it can be copied."""
        err.print(f"\n# {what}", style="bold", markup=False, highlight=False, soft_wrap=True)
        err.print(f"$ prrucal {shlex.join(args)}", markup=False, highlight=False,
                  soft_wrap=True)

    with tempfile.TemporaryDirectory(prefix="prrucal-demo-") as tmp:
        folder = workdir or Path(tmp)
        err.print(f"The commands run in {shlex.quote(str(folder.resolve()))}:", markup=False,
                  highlight=False, soft_wrap=True)
        dm.run(folder, invoke, announce)
        err.print(demo_summary(folder, time.perf_counter() - started))
        report = (f"report: {(folder / dm.REPORT).resolve()}" if dm.has_matplotlib() else
                  "report: skipped (it needs matplotlib: pip install 'prrucal[report]')")
        err.print(report, markup=False, soft_wrap=True)
        if workdir is None:
            err.print("(the files were in a temporary folder, now removed; use --workdir DIR "
                      "to keep them)")


def demo_summary(folder: Path, seconds: float) -> Table:
    """Final table of the demo: held-out errors and what the compensation achieves."""
    import json

    from . import demo as dm

    seen = dm.seen_points(folder)
    t = Table(title=f"prrucal demo summary ({seconds:.0f} s)",
              caption=f"the tracker saw {seen.measured} of {seen.total} target points (the "
                      f"plan's targets column: {seen.planned}); "
                      f"held-out figures contain the virtual tracker's noise ({dm.TRACKER_NOISE}"
                      " in mm and µrad: ≈ 0.020 mm in 3-D at the tracker's 2.3 m); virtual "
                      "machine rows: true errors of 50 poses driven with nominal and with "
                      "corrected setpoints")
    for c in ("", "nominal", "complete model", "u-ignored model"):
        t.add_column(c)
    v = {k: json.loads((folder / f"validation-{k}.json").read_text())
         for k in ("complete", "u-ignored")}
    t.add_row("held-out RMS (mm, tracker)", f"{v['complete']['before']['rms']:.4f}",
              f"{v['complete']['after']['rms']:.4f}", f"{v['u-ignored']['after']['rms']:.4f}")
    t.add_row("held-out max (mm)", f"{v['complete']['before']['max']:.4f}",
              f"{v['complete']['after']['max']:.4f}", f"{v['u-ignored']['after']['max']:.4f}")
    t.add_row("improvement", "", f"{v['complete']['improvement_percent']:.1f} %",
              f"{v['u-ignored']['improvement_percent']:.1f} %")
    driven = {k: dm.drive_compensated(folder, f"cal-{k}.yaml") for k in ("complete", "u-ignored")}
    t.add_row("virtual machine: z RMS (mm)", f"{driven['complete'].nominal_rms[0]:.4f}",
              f"{driven['complete'].corrected_rms[0]:.4f}",
              f"{driven['u-ignored'].corrected_rms[0]:.4f}")
    for k, name in ((1, "α"), (2, "β")):
        t.add_row(f"virtual machine: {name} RMS (deg)", f"{driven['complete'].nominal_rms[k]:.5f}",
                  f"{driven['complete'].corrected_rms[k]:.5f}",
                  f"{driven['u-ignored'].corrected_rms[k]:.5f}")
    return t


def main() -> None:
    """Console entry point (BLAS on one thread: the matrices here are small, see README)."""
    warnings.simplefilter("ignore", RuntimeWarning)  # results carry status flags instead
    for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")  # before numpy is first imported, by a command
    try:
        code = typer.main.get_command(app).main(prog_name="prrucal", standalone_mode=False)
    except Exception as exc:  # a usage error of the option parser: one line, exit 2
        if not (hasattr(exc, "format_message") and hasattr(exc, "exit_code")):
            raise
        ctx = getattr(exc, "ctx", None)
        sub = "" if ctx is None or ctx.info_name == "prrucal" else f" {ctx.info_name}"
        hint = f" (see 'prrucal{sub} --help')"
        err.print(f"prrucal: error: {exc.format_message()}{hint}", markup=False,
                  soft_wrap=True)
        code = exc.exit_code
    sys.exit(code if isinstance(code, int) else 0)


if __name__ == "__main__":
    main()
