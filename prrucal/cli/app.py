"""The ``prrucal`` command: the Typer app that assembles every stage's commands, and main().

Commands in workflow order (README): check, ik, fk, plan (plan_commands), simulate
(virtual_commands), import (measurement_commands), identify (fit_commands), validate,
compensate, report (deliver_commands), study, demo (virtual_commands).
"""

from __future__ import annotations

import os
import sys
import warnings
from typing import Annotated

import typer

from . import deliver_commands, fit_commands, measurement_commands, plan_commands, virtual_commands
from .common import err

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


for _cmd, _name in ((plan_commands.check, None), (plan_commands.ik, None),
                    (plan_commands.fk, None), (plan_commands.plan, None),
                    (virtual_commands.simulate, None), (measurement_commands.import_, "import"),
                    (fit_commands.identify, None), (deliver_commands.validate, None),
                    (deliver_commands.compensate, None), (deliver_commands.report, None),
                    (virtual_commands.study, None), (virtual_commands.demo, None)):
    app.command(name=_name)(_cmd)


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
