"""Commands that deliver: validate, compensate, report."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from ..errors import OptionError
from ..numbers import NOISE
from .common import (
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
    write_report,
)

# ---------------------------------------------------------------- validate / compensate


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
    from ..deliver import validate as val
    from ..deliver.compensate import file_sha256
    from ..fit import calibration as cal
    from ..measurement import tables

    outputs_not_inputs(output, measurements, robot, calibration, commanded)
    rb = read_robot(robot)
    calib = cal.load_calibration(calibration, rb)
    meas = read_measurements(measurements, rb, subset)
    sha = file_sha256(measurements)
    if commanded is None:
        rep = val.validate(rb, calib, meas, sha, held_out_only=not in_sample)
    else:
        rep = val.validate_commanded(rb, calib, meas, tables.pose_columns(commanded), commanded,
                                     sha, held_out_only=not in_sample)
    write_report(output, as_json, rep, val.to_json, val.summary_lines)


@command
def compensate(
    robot: RobotOpt,
    calibration: Annotated[Path, typer.Option("--calibration", "-c", metavar="CAL.yaml",
                                              help="calibration YAML")],
    poses: Annotated[str | None, typer.Argument(
        help="poses CSV (default: a grid over the robot's limits)")] = None,
    grid: Annotated[str | None, typer.Option(
        metavar="SPEC", help='grid "z=370:430:30,alpha=-10:10:10,beta=-10:10:10" (start:stop:step, '
             "inclusive; mm, deg); default: the robot's limits in steps of at most 20 mm and "
             "5 deg")] = None,
    planned: Annotated[str | None, typer.Option(
        "--planned", metavar="POSES.csv",
        help="say how many of these poses the grid covers (e.g. plan's output)")] = None,
    max_interpolation_error: Annotated[float | None, typer.Option(
        "--max-interpolation-error", metavar="MM", callback=within(NOISE),
        help="halve grid steps until the trilinear error of the offsets is at most MM")] = None,
    fmt: Annotated[str | None, typer.Option(
        "--format", help="yaml or csv (default: from the -o name, else yaml)")] = None,
    allow_unreachable: Annotated[bool, typer.Option(
        "--allow-unreachable", help="write the table even if some nodes are unreachable "
                                    "(listed under 'unreachable')")] = False,
    output: OutOpt = None,
) -> None:
    """Compensation table for the controller.

    Nominal and corrected setpoints per grid node or listed pose.
    """
    from ..deliver import compensate as comp
    from ..fit import calibration as cal
    from ..io import write_text
    from ..measurement import tables

    outputs_not_inputs(output, robot, calibration, poses, planned)
    if poses is not None and (grid is not None or planned is not None):
        raise OptionError("give either a poses CSV or a grid (--grid, --planned), not both")
    if max_interpolation_error is not None and poses is not None:
        raise OptionError("--max-interpolation-error needs a grid")
    with option_value("--format"):
        kind = comp.output_format(fmt, output)
    with option_value("--grid"):
        nodes = None if grid is None else comp.parse_grid(grid)
    rb = read_robot(robot)
    calib = cal.load_calibration(calibration, rb)
    if poses is None:
        zab = (None if planned is None
               else tables.pose_columns(planned).numeric(["z", "alpha", "beta"]))
        table = comp.grid_table(rb, calib, comp.default_grid(rb) if nodes is None else nodes,
                                max_interpolation_error, zab)
    else:
        listed = tables.pose_columns(poses)
        table = comp.compensation_table(rb, calib, listed.numeric(["z", "alpha", "beta"]),
                                        pose_ids=listed["pose_id"].tolist(), source=poses)
    comp.check_reachable(table, rb, allow_unreachable)
    write_text(output, comp.dumps_csv(table) if kind == "csv" else comp.dumps(table))
    for line in comp.summary_lines(table):
        err.print(line, markup=False, soft_wrap=True)


@command
def report(
    measurements: Annotated[str, typer.Argument(
        metavar="MEAS.csv", help="measurement CSV (a 'set' column separates held-out poses)")],
    robot: RobotOpt,
    calibration: Annotated[Path, typer.Option("--calibration", "-c", metavar="CAL.yaml",
                                              help="calibration YAML to report on")],
    compensation: Annotated[str | None, typer.Option(
        "--compensation", metavar="COMP.yaml",
        help="also check this compensation table (YAML or CSV) as ik --compensation reads it, "
             "its interpolation error and what it covers")] = None,
    accept: Annotated[str | None, typer.Option(
        "--accept", metavar="RMS[,MAX]",
        help="acceptance limits (mm) of the held-out 3-D target errors; default: robot.yaml "
             "acceptance")] = None,
    commanded: Annotated[str | None, typer.Option(
        metavar="POSES.csv",
        help="MEAS.csv was measured after compensation with the corrected setpoints of these "
             "poses: report the achieved errors")] = None,
    output: OutOpt = None,
) -> None:
    """A self-contained HTML report of a calibration.

    One page: the verdict, errors before/after (or after compensation), where they are, what
    they are made of, the parameters, the compensation table.
    """
    from ..deliver import report as rp
    from ..deliver.acceptance import parse_accept
    from ..fit import calibration as cal
    from ..io import write_text

    with option_value("--accept"):
        limits = None if accept is None else parse_accept(accept)
    outputs_not_inputs(output, measurements, robot, calibration, compensation, commanded)
    rb = read_robot(robot)
    calib = cal.load_calibration(calibration, rb)
    write_text(output, rp.build(rb, calib, measurements, compensation, limits, commanded))
    if output not in (None, "-"):
        err.print(f"report written to {output}", markup=False, soft_wrap=True)
