"""Commands of the virtual machine: simulate, study, demo."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer
from rich.table import Table

from ..errors import OptionError, PrrucalError
from ..numbers import (
    DISPLACEMENT,
    MAX_JOBS,
    MAX_POSES,
    MAX_SEED,
    MAX_TRIALS,
    NOISE_OR_ZERO,
    SCALE,
)
from .common import (
    INTERRUPTED,
    LazyProgress,
    OutOpt,
    RobotOpt,
    command,
    err,
    option_value,
    outputs_not_inputs,
    read_robot,
    within,
)

if TYPE_CHECKING:  # the CLI imports numpy, pandas and scipy only when a command runs
    import pandas as pd



# ---------------------------------------------------------------- simulate


@command
def simulate(
    setpoints: Annotated[str, typer.Argument(help="setpoints CSV (e.g. from 'prrucal ik')")],
    robot: RobotOpt,
    seed: Annotated[int, typer.Option(min=0, max=MAX_SEED,
                                      help="random seed of the virtual machine and noise")] = 0,
    noise: Annotated[float | None, typer.Option(
        callback=within(NOISE_OR_ZERO),
        help="isotropic tracker noise, 1-sigma per coordinate (mm); default 0.01, or "
             "robot.yaml tracker.noise when it has one")] = None,
    tracker_noise: Annotated[str | None, typer.Option(
        help="spherical tracker noise range=MM,angle=URAD (1-sigma along the beam, of each "
             "angle); wins over robot.yaml tracker.noise; not with --noise")] = None,
    error_scale: Annotated[float | None, typer.Option(
        callback=within(SCALE), help="scale of the geometric errors (default 1)")] = None,
    no_u_defects: Annotated[bool, typer.Option("--no-u-defects",
                                               help="perfect U joints")] = False,
    machine: Annotated[Path | None, typer.Option(
        help="measure this saved machine (a --truth YAML) again, fresh noise from --seed")] = None,
    truth: Annotated[Path | None, typer.Option(help="write the true errors to this YAML")] = None,
    base_again: Annotated[str | None, typer.Option(
        metavar="TAG", help="measure the base references again at the end (fresh noise), "
                            "as the set base-TAG, for import's drift check")] = None,
    base_drift: Annotated[float, typer.Option(
        metavar="MM", callback=within(DISPLACEMENT),
        help="the tracker moves by MM (random direction) before --base-again's set")] = 0.0,
    output: OutOpt = None,
) -> None:
    """Measure a virtual machine: writes a generic tracker CSV.

    The machine has random geometric errors (drawn from --seed; --machine TRUTH.yaml measures
    a saved one again). Noise: --tracker-noise or --noise (not both); without either,
    robot.yaml tracker.noise. The virtual tracker stands at robot.yaml tracker.position, when
    given; only the targets it sees are written (nest normal within tracker.acceptance_angle
    of it). --base-again TAG measures the base references again at the end (base-TAG), so
    that import checks the drift; --base-drift MM moves the tracker in between.
    """
    import numpy as np

    from ..io import check_output, dump_yaml, write_text
    from ..measurement import tables
    from ..measurement.noise import noise_model, parse_tracker_noise
    from ..virtual import simulate as sim
    from ..virtual.base_again import set_name
    from ..virtual.truth import load_machine, machine_truth

    outputs_not_inputs({"--output": output, "--truth": truth}, setpoints, robot, machine)
    if noise is not None and tracker_noise is not None:
        raise OptionError("give --noise (isotropic) or --tracker-noise (spherical), not both")
    with option_value("--tracker-noise"):
        spherical = None if tracker_noise is None else parse_tracker_noise(tracker_noise)
    if machine is not None and (error_scale is not None or no_u_defects):
        raise OptionError("--machine measures a saved machine: --error-scale and "
                           "--no-u-defects do not apply")
    if base_drift and base_again is None:
        raise OptionError("--base-drift moves the tracker before --base-again's set: give "
                          "--base-again TAG too")
    if base_again is not None:
        with option_value("--base-again"):
            set_name(base_again)
    rb = read_robot(robot)
    sigma, spherical = noise_model(rb, noise, spherical)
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
    vm = load_machine(machine, rb) if machine is not None else sim.make_machine(
        rb, rng, error_scale=1.0 if error_scale is None else error_scale,
        u_defects=not no_u_defects)
    placed = None if rb.tracker is None else rb.tracker.position
    if placed is not None and np.abs(vm.tracker_position - placed).max() > 1e-6:
        err.print(f"note: the saved machine's tracker stands at "
                  f"{np.round(vm.tracker_position, 3).tolist()} in {{A}}, not at robot.yaml "
                  f"tracker.position {placed.tolist()}", markup=False, soft_wrap=True)
    try:
        got = sim.measure(rb, vm, sp[["d1", "d2", "d3"]].to_numpy(float),
                          sp["pose_id"].tolist(), rng, sigma, spherical, base_again, base_drift)
    except PrrucalError as exc:
        raise exc.located(setpoints) from None
    tables.write_table(got.rows(), output, float_format=sim.TRACKER_FLOAT_FORMAT)
    if truth is not None:
        write_text(truth, dump_yaml(machine_truth(vm)))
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



# ---------------------------------------------------------------- study


@command
def study(
    robot: Annotated[Path | None, typer.Option("--robot", "-r",
                                               help="robot.yaml (default: the sample robot)")
                     ] = None,
    trials: Annotated[int, typer.Option(min=2, max=MAX_TRIALS,
                                        help="virtual machines per case")] = 20,
    seed: Annotated[int, typer.Option(min=0, max=MAX_SEED, help="random seed")] = 0,
    poses: Annotated[int, typer.Option(min=1, max=MAX_POSES,
                                       help="calibration poses per trial")] = 60,
    noise: Annotated[float, typer.Option(callback=within(NOISE_OR_ZERO),
                                         help="tracker noise σ per coordinate (mm)")] = 0.01,
    jobs: Annotated[int, typer.Option(min=1, max=MAX_JOBS, help="parallel processes")] = 1,
    scheduler: Annotated[str | None, typer.Option(
        help="run the trials on the Dask cluster of this scheduler (e.g. tcp://host:8786; "
             "needs prrucal[distributed])")] = None,
    u_scale: Annotated[float, typer.Option(
        callback=within(SCALE),
        help="scale of the U-joint defects (1: ~0.08 mm and ~1 mrad)")] = 1.0,
    prior: Annotated[str | None, typer.Option(
        help="the fits' Gaussian prior, length=MM,angle=MRAD, or 'none' (default: "
             "robot.yaml tolerances, as identify)")] = None,
    output: OutOpt = None,
) -> None:
    """Monte Carlo: complete vs u-ignored model.

    Virtual machines with and without U-joint defects, held-out errors of both models.
    """
    from ..fit.identifiability import prior_option
    from ..io import check_output
    from ..measurement import tables
    from ..model.robot import sample_robot_path
    from ..virtual import study as st

    if scheduler is not None and jobs != 1:
        raise OptionError("give --jobs or --scheduler, not both (the cluster has its workers)")
    outputs_not_inputs(output, robot)
    if output is not None and output != "-":
        check_output(output)  # before the trials, not after
    rb = read_robot(robot or sample_robot_path())
    config = st.StudyConfig(trials=trials, seed=seed, poses=poses, noise=noise,
                            u_scale=u_scale, prior=prior_option(prior, rb))
    with LazyProgress("trials") as progress:
        rows = st.run_study(rb, config, jobs, progress, scheduler)
    summary = st.summarise(rows)
    tables.write_table(summary, output, float_format="%.6g")
    err.print(study_table(summary, config))


def study_table(summary: pd.DataFrame, config: Any) -> Table:
    """Rich table of the study summary (µm, %)."""
    p = config.prior
    prior = "no prior" if p is None else (f"prior {p.length:g} mm / {p.angle * 1e3:g} mrad")
    t = Table(title=f"held-out target error, {config.trials} trials × {config.poses} poses, "
                    f"σ = {config.noise} mm, U defects × {config.u_scale:g}, {prior}")
    for c in ("machine", "model", "before (µm)", "after (µm)", "improvement (%)"):
        t.add_column(c)
    for r in summary.itertuples():
        t.add_row(r.machine, r.model, f"{1e3 * r.before_mean:.1f} ± {1e3 * r.before_std:.1f}",
                  f"{1e3 * r.after_mean:.2f} ± {1e3 * r.after_std:.2f}",
                  f"{r.improvement_mean:.2f} ± {r.improvement_std:.2f}")
    return t


# ---------------------------------------------------------------- demo


@command
def demo(ctx: typer.Context, workdir: Annotated[Path | None, typer.Option(
        help="folder for the demo's files (default: ./prrucal-demo); a folder with other "
             "files in it is refused")] = None,
         verbose: Annotated[bool, typer.Option(
             "--verbose", help="print every step's output (tables, warnings)")] = False,
         ) -> None:
    """The whole workflow on the sample robot, command by command.

    check → plan → ik → simulate → import → identify → validate → compensate → report →
    re-measure after compensation, with a summary; the files stay in the work folder.
    """
    import contextlib
    import io
    import shlex
    import time

    from ..virtual import demo as dm

    click_cmd = ctx.find_root().command  # the whole app, to run each step
    started = time.perf_counter()
    folder = workdir or Path(dm.FOLDER)

    def invoke(args: list[str]) -> int:
        out = io.StringIO()
        with contextlib.ExitStack() as quiet:
            if not verbose:  # keep the step's output, show it only if the step fails
                quiet.enter_context(contextlib.redirect_stdout(out))
                quiet.enter_context(contextlib.redirect_stderr(out))
            code = int(click_cmd.main(args=args, prog_name="prrucal", standalone_mode=False)
                       or 0)
            sys.stdout.flush()  # a step's table (validate) before the next step's messages
        if code and not verbose:
            err.print(out.getvalue(), markup=False, highlight=False, soft_wrap=True, end="")
        if code == INTERRUPTED:  # Ctrl-C in a step, which said so: stop the demo the same way
            raise typer.Exit(INTERRUPTED)
        return code

    def announce(what: str, args: list[str]) -> None:
        """The step and its command, never wrapped, so that it can be copied."""
        if verbose:
            err.print(f"\n# {what}", style="bold", markup=False, highlight=False,
                      soft_wrap=True)
        err.print(f"$ prrucal {shlex.join(args)}", markup=False, highlight=False,
                  soft_wrap=True)

    dm.prepare(folder)
    err.print(f"The commands run in {shlex.quote(str(folder.resolve()))}"
              + (":" if verbose else " (--verbose prints their output):"), markup=False,
              highlight=False, soft_wrap=True)
    dm.run(folder, invoke, announce)
    err.print(demo_summary(folder, time.perf_counter() - started))
    err.print(f"report: {(folder / dm.REPORT).resolve()}", markup=False, soft_wrap=True)
    err.print(f"report after compensation: {(folder / dm.REPORT_AFTER).resolve()}",
              markup=False, soft_wrap=True)


def demo_summary(folder: Path, seconds: float) -> Table:
    """Final table of the demo: held-out errors and what the compensation achieves."""

    from ..virtual import demo as dm

    seen = dm.seen_points(folder)
    t = Table(title=f"prrucal demo summary ({seconds:.0f} s)",
              caption=f"the tracker saw {seen.measured} of {seen.total} target points "
                      f"(planned: {seen.planned}); its noise ({dm.TRACKER_NOISE}, mm and µrad) "
                      "is ≈ 0.020 mm in 3-D at 2.3 m; virtual machine: true errors of 50 poses "
                      "driven with nominal and with corrected setpoints")
    for c in ("", "nominal", "complete model", "u-ignored model"):
        t.add_column(c)
    v = {k: json.loads((folder / f"validation-{k}.json").read_text())
         for k in ("complete", "u-ignored")}
    t.add_row("held-out RMS (mm)", f"{v['complete']['before']['rms']:.4f}",
              f"{v['complete']['after']['rms']:.4f}", f"{v['u-ignored']['after']['rms']:.4f}")
    t.add_row("held-out max (mm)", f"{v['complete']['before']['max']:.4f}",
              f"{v['complete']['after']['max']:.4f}", f"{v['u-ignored']['after']['max']:.4f}")
    t.add_row("improvement", "", f"{v['complete']['improvement_percent']:.1f} %",
              f"{v['u-ignored']['improvement_percent']:.1f} %")
    after = json.loads((folder / "validation-after.json").read_text())
    t.add_row("after compensation RMS (mm)", "", f"{after['after']['rms']:.4f}", "")
    if after.get("predicted"):
        t.add_row("  predicted (mm)", "", f"{after['predicted']['rms']:.4f}", "")
    models = ("complete", "u-ignored")
    driven = dict(zip(models, dm.drive_compensated(folder, [f"cal-{k}.yaml" for k in models]),
                      strict=True))
    t.add_row("machine: z RMS (mm)", f"{driven['complete'].nominal_rms[0]:.4f}",
              f"{driven['complete'].corrected_rms[0]:.4f}",
              f"{driven['u-ignored'].corrected_rms[0]:.4f}")
    for k, name in ((1, "α"), (2, "β")):
        t.add_row(f"machine: {name} RMS (mrad)",
                  *(f"{math.radians(value) * 1e3:.4f}" for value in (
                      driven["complete"].nominal_rms[k], driven["complete"].corrected_rms[k],
                      driven["u-ignored"].corrected_rms[k])))
    return t
