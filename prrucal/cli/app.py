"""The ``prrucal`` command: the Typer app that assembles every stage's commands, and main().

Commands in workflow order, each with its one line of ``prrucal --help`` (:data:`OVERVIEW`):
check, ik, fk, plan (plan_commands), simulate (virtual_commands), import, noise
(measurement_commands), identify (fit_commands), validate, compensate, report
(deliver_commands), study, demo (virtual_commands).
"""

from __future__ import annotations

import os
import sys
import warnings
from typing import Annotated, Any

import typer
import typer.core

from . import deliver_commands, fit_commands, measurement_commands, plan_commands, virtual_commands
from .common import err

OVERVIEW = {
    "check": "check robot.yaml before measuring",
    "plan": "measurement poses the tracker can see, optimal for accuracy",
    "ik": "setpoints d1..d3 for poses (nominal or calibrated)",
    "fk": "platform poses for setpoints",
    "simulate": "measure a virtual machine with a virtual tracker",
    "import": "join a tracker export with the setpoints; drift check",
    "noise": "estimate the tracker's noise from a static run",
    "identify": "identify the geometric errors: calibration YAML",
    "validate": "nominal against calibrated error on held-out poses",
    "compensate": "compensation table for the controller",
    "report": "one HTML page of a calibration on a measurement file",
    "study": "Monte Carlo: is modelling the U joints worth it?",
    "demo": "the whole workflow on the sample robot",
}
"""The one line each command shows in ``prrucal --help`` (its own --help keeps its docstring)."""



class _WorkflowOrder(typer.core.TyperGroup):
    """Lists the commands in the order of :data:`OVERVIEW` (workflow order)."""

    def list_commands(self, ctx: Any) -> list[str]:
        rank = {name: k for k, name in enumerate(OVERVIEW)}
        return sorted(super().list_commands(ctx), key=lambda n: rank.get(n, len(rank)))


app = typer.Typer(
    cls=_WorkflowOrder, add_completion=False, no_args_is_help=True, rich_markup_mode=None,
    help="Calibrate a 3-PRRU parallel manipulator measured with a laser tracker.\n\n"
         "The commands, in workflow order: check, plan, ik, measure (or simulate), import, "
         "identify, validate, compensate, report.",
    epilog="Every option: prrucal COMMAND --help. The guide and the references: the "
           "project's docs/ folder, a MkDocs site (pip install 'prrucal[docs]' && mkdocs "
           "serve), starting with docs/guide.md.")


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


for _cmd, _name in ((plan_commands.check, None), (plan_commands.ik, None),
                    (plan_commands.fk, None), (plan_commands.plan, None),
                    (virtual_commands.simulate, None), (measurement_commands.import_, "import"),
                    (measurement_commands.noise, None), (fit_commands.identify, None),
                    (deliver_commands.validate, None),
                    (deliver_commands.compensate, None), (deliver_commands.report, None),
                    (virtual_commands.study, None), (virtual_commands.demo, None)):
    app.command(name=_name, short_help=OVERVIEW.get(_name or _cmd.__name__))(_cmd)


def main() -> None:
    """Console entry point (BLAS on one thread: the matrices here are small, docs/api.md)."""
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
