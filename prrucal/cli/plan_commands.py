"""Commands of the model and the plan: check a robot.yaml, ik, fk, plan poses."""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer
from rich.table import Table

from ..errors import OptionError, PrrucalError
from ..numbers import MAX_POSES, MAX_REPEAT, MAX_SEED, NOISE
from .common import (
    CalOpt,
    LazyProgress,
    OutOpt,
    RobotOpt,
    command,
    err,
    option_value,
    outputs_not_inputs,
    read_robot,
    within,
    write_report,
)

if TYPE_CHECKING:  # the CLI imports numpy, pandas and scipy only when a command runs
    from ..measurement.tables import Columns



# ---------------------------------------------------------------- check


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
    from ..plan import check as ck

    outputs_not_inputs(output, robot_file)
    rb = read_robot(robot_file)
    write_report(output, as_json, ck.check(rb), ck.to_json, ck.summary_lines)
    if ck.unit_note(rb):
        err.print(f"warning: {ck.unit_note(rb)}", markup=False, soft_wrap=True)


# ---------------------------------------------------------------- ik / fk


UncOpt = Annotated[bool, typer.Option(
    "--uncertainty", help="add 1-sigma columns from the calibration's covariance")]


def _kinematics_table(robot: Path, calibration: Path | None, uncertainty: bool,
                      output: str | None, table: Callable[..., Columns],
                      flagged: str) -> None:
    """Shared body of ik and fk: model (and covariance), table, write, a note on flagged rows."""
    from ..fit import calibration as cal
    from ..measurement import tables
    from ..model import kinematics as kin

    rb = read_robot(robot)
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
    why = Counter(s for s in out["status"].tolist() if s != "ok")
    if why:
        err.print(f"{sum(why.values())} of {len(out)} {flagged}: " + ", ".join(
            f"{n} {kin.STATUS_WORDS.get(s, s)}" for s, n in why.most_common())
            + " (see the status column)", markup=False, soft_wrap=True)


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
    from ..measurement import tables
    from ..plan import poses as poses_mod

    outputs_not_inputs(output, poses, robot, calibration, compensation)
    if compensation is not None:
        from ..deliver import controller

        if calibration is not None or uncertainty:
            raise PrrucalError("give --calibration (and --uncertainty) or --compensation, "
                               "not both")
        rb = read_robot(robot)
        table = controller.load_compensation(compensation, rb)
        tables.write_table(controller.interpolated_table(rb, table, tables.read_poses(poses),
                                                         poses), output)
        return
    _kinematics_table(robot, calibration, uncertainty, output,
                      lambda m, c: poses_mod.ik_table(m, tables.pose_columns(poses), c),
                      "poses are not reachable (reachable=false)")


@command
def fk(setpoints: Annotated[str, typer.Argument(
           help="setpoints CSV pose_id,d1,d2,d3 (mm); - for stdin")],
       robot: RobotOpt, calibration: CalOpt = None, uncertainty: UncOpt = False,
       output: OutOpt = None) -> None:
    """Platform poses for actuator setpoints.

    Solved by Newton on the closure equations; setpoints without a pose keep their row.
    """
    from ..measurement import tables
    from ..plan import poses as poses_mod

    outputs_not_inputs(output, setpoints, robot, calibration)
    _kinematics_table(robot, calibration, uncertainty, output,
                      lambda m, c: poses_mod.fk_table(
                          m, tables.setpoint_columns(setpoints, drop=poses_mod.IK_COLUMNS), c),
                      "setpoints gave no pose within the limits")


# ---------------------------------------------------------------- plan


@command
def plan(
    robot: RobotOpt,
    count: Annotated[int | None, typer.Option(min=1, max=MAX_POSES,
                                              help="number of calibration poses")] = None,
    accuracy: Annotated[float | None, typer.Option(
        callback=within(NOISE),
        help="instead of --count: the fewest poses whose predicted held-out target RMS "
             "over the workspace is at most this (mm)")] = None,
    validation: Annotated[int, typer.Option(min=0, max=MAX_POSES,
                                            help="number of validation poses")] = 0,
    repeat: Annotated[int, typer.Option(
        min=0, max=MAX_REPEAT,
        help="visits of each of 5 spread poses (ISO 9283 accuracy and repeatability), "
             "in the validation set")] = 0,
    criterion: Annotated[str, typer.Option(
        help="i: I-optimal (predicted workspace RMS); d: D-optimal (log det)")] = "i",
    noise: Annotated[float | None, typer.Option(
        callback=within(NOISE),
        help="tracker noise σ per coordinate (mm) for the prediction")] = None,
    tracker_noise: Annotated[str | None, typer.Option(
        "--tracker-noise", help="range=MM,angle=URAD (spherical tracker model; default: "
                                "robot.yaml tracker.noise, else σ = 0.01 mm)")] = None,
    base_noise: Annotated[float | None, typer.Option(
        "--base-noise", metavar="MM", callback=within(NOISE),
        help="the base references' 1-sigma per coordinate (mm; default: robot.yaml "
             "base_reference_sigma, else the targets' noise)")] = None,
    model: Annotated[str, typer.Option(help="complete or u-ignored")] = "complete",
    seed: Annotated[int, typer.Option(min=0, max=MAX_SEED,
                                      help="random seed of the candidate poses")] = 0,
    output: OutOpt = None,
) -> None:
    """Measurement poses the tracker can see, optimal for calibration.

    I-optimal (predicted workspace RMS, the default) or D-optimal (Sun & Hollerbach's O1)
    calibration poses, plus validation and repeated poses.
    """
    from ..fit.identifiability import MODELS
    from ..measurement import tables
    from ..measurement.noise import parse_tracker_noise
    from ..plan.plan import plan_table

    outputs_not_inputs(output, robot)
    if model not in MODELS:
        raise OptionError(f"--model must be one of {', '.join(MODELS)}, not '{model}'")
    if criterion not in ("i", "d"):
        raise OptionError(f"unknown criterion '{criterion}' (--criterion i or d)")
    if noise is not None and tracker_noise is not None:
        raise OptionError("give --noise or --tracker-noise, not both")
    with option_value("--tracker-noise"):
        model_noise = parse_tracker_noise(tracker_noise) if tracker_noise is not None else noise
    rb = read_robot(robot)
    with LazyProgress("selecting poses") as progress:
        table, rep = plan_table(rb, count, validation, model, seed, progress=progress,
                                criterion=criterion, noise=model_noise, accuracy=accuracy,
                                repeat=repeat, base_noise=base_noise)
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
    t.add_row("predicted held-out target RMS (planned, as validate measures it)",
              f"{rep.predicted_rms:.4f} mm (95 % of points below {rep.predicted_p95:.4f})")
    if rep.predicted_tracker_rms is not None:
        t.add_row("… through the calibration's registration (base-frame error cancelled)",
                  f"{rep.predicted_tracker_rms:.4f} mm")
    t.add_row("predicted held-out RMS (random, median)", f"{rep.random_rms_median:.4f} mm")
    t.add_row("noise model of the prediction", rep.noise)
    t.add_row("condition number (planned)", f"{rep.condition:.4g}")
    t.add_row("condition number (random, median)", f"{rep.random_condition_median:.4g}")
    t.add_row("smallest N for full rank", f"{rep.full_rank_count} (rank {rep.rank})")
    return t
