"""Commands of the measurement: import a tracker export, the tracker's noise from a static
run."""

from __future__ import annotations

from typing import Annotated

import typer

from ..numbers import COORDINATE, LENGTH, NOISE
from ..options import safe_pattern
from .common import (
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
        callback=within(NOISE),
        help="absolute upper bound (mm) of the displacement between base-reference sets "
             "(the limit is what their noise explains at 99.9 %, at most this)")] = 0.5,
    names: Annotated[str | None, typer.Option(
        help="which name fields are the pose and the target, e.g. 'collection,group' "
             "(SA: Collection = pose, Group = target) or 'group,point'")] = None,
    assign: Annotated[str, typer.Option(
        help="names, or position: match every point to a (pose, target) or base reference "
             "by where the nominal model puts it (automatic when the names give no "
             "poses)")] = "names",
    assign_tolerance: Annotated[float, typer.Option(
        callback=within(LENGTH),
        help="largest distance (mm) between a point and its nominal position when "
             "assigning by position")] = 10.0,
    duplicates: Annotated[str, typer.Option(
        help="repeated shots of one (pose, target): refuse, mean or last")] = "refuse",
    tracker_noise: Annotated[str | None, typer.Option(
        "--tracker-noise", help="the tracker's noise range=MM,angle=URAD, for the drift "
        "check's limit when the base rows have no sx,sy,sz (default: robot.yaml "
        "tracker.noise)")] = None,
    output: OutOpt = None,
) -> None:
    """Join a tracker log with its setpoints.

    Writes the measurement CSV that identify and validate read.
    """
    from ..measurement import tables, tracker
    from ..measurement.noise import parse_tracker_noise
    from ..model.robot import with_tracker_noise

    outputs_not_inputs(output, tracker_csv, setpoints, robot)
    if pattern is not None:
        with option_value("--pattern"):
            safe_pattern(pattern)
    with option_value("--tracker-noise"):
        spherical = None if tracker_noise is None else parse_tracker_noise(tracker_noise)
    rb = read_robot(robot) if spherical is None else with_tracker_noise(read_robot(robot),
                                                                        spherical)
    table, report = tracker.import_tracker(tracker_csv, setpoints, rb, fmt=fmt, units=units,
                                           pattern=pattern, columns=columns,
                                           max_drift=max_drift, assign=assign,
                                           duplicates=duplicates, names=names,
                                           assign_tolerance=assign_tolerance)
    tables.write_table(table, output, notes=report.table_notes())
    for line in report.summary():
        err.print(line, markup=False, soft_wrap=True)


@command
def noise(
    static: Annotated[str, typer.Argument(metavar="STATIC",
                                          help="static run: fixed SMRs shot repeatedly; - "
                                               "for stdin")],
    tracker_position: Annotated[str | None, typer.Option(
        help="X,Y,Z of the tracker in the file's frame, mm (default: the frame's origin, "
             "right for exports in the instrument frame)")] = None,
    fmt: Annotated[str, typer.Option("--format", help="auto, generic or sa (as import)")
                   ] = "auto",
    units: Annotated[str | None, typer.Option(
        help="length unit of the file: mm, m or in (default: as import)")] = None,
    columns: Annotated[str | None, typer.Option(
        help="fields of a headerless export, e.g. 'Collection,Group,Point,X,Y,Z' (as "
             "import)")] = None,
    names: Annotated[str | None, typer.Option(
        help="which name fields are the pose and the target (as import; the names do not "
             "matter here)")] = None,
    as_json: Annotated[bool, typer.Option("--json", help="write JSON")] = False,
    output: OutOpt = None,
) -> None:
    """Estimate the tracker's noise from a static run.

    Prints the --tracker-noise value to use for identify.
    """
    from ..measurement.static import parse_position, read_static

    outputs_not_inputs(output, static)
    with option_value("--tracker-position"):
        origin = [0.0, 0.0, 0.0] if tracker_position is None else \
            [COORDINATE.check(v, "--tracker-position") for v in parse_position(tracker_position)]
    rep = read_static(static, origin, units, fmt, columns, names)
    write_report(output, as_json, rep, lambda r: r.to_json(), lambda r: r.summary())
