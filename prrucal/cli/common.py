"""What every command shares: the error console, the common options, the one-line error
wrapper, progress on terminals, and reading the robot and the measurement table."""

from __future__ import annotations

import contextlib
import functools
import os
import stat
import sys
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, TypeVar

import typer
from rich.console import Console

from ..errors import OptionError, PrrucalError
from ..numbers import Range

if TYPE_CHECKING:  # the CLI imports numpy, pandas and scipy only when a command runs

    from ..measurement.measurements import Measurements
    from ..model.robot import Robot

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
    """Run a command; a PrrucalError becomes one line on stderr and exit status 1 (2 for an
    :class:`~prrucal.errors.OptionError`, as for the option parser's errors)."""
    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return fn(*args, **kwargs)
        except OptionError as exc:
            err.print(f"prrucal: error: {exc}", markup=False, soft_wrap=True)
            raise typer.Exit(2) from None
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


def _file_key(path: str | Path) -> tuple[Any, ...] | None:
    """What makes two names one file: (device, inode) of an existing file, symlinks
    followed (a hard link, a symlink, ``./`` or an absolute spelling is the same file), else
    the resolved path; None for standard input/output and character devices (``/dev/null``,
    a terminal), which several names may share harmlessly."""
    if str(path) in ("", "-"):
        return None
    try:
        st = os.stat(path)
    except OSError:
        return ("path", os.path.realpath(path))
    return None if stat.S_ISCHR(st.st_mode) else (st.st_dev, st.st_ino)


def outputs_not_inputs(outputs: Any, *inputs: Any) -> None:
    """Refuse an output that is one of the inputs, or two outputs that are one file, by file
    identity (:func:`_file_key`), before anything is read (exit 2). ``outputs``: the -o name,
    or a mapping option → name; None and ``-`` are skipped."""
    if not isinstance(outputs, dict):
        outputs = {"--output": outputs}
    seen: dict[tuple[Any, ...], str] = {}
    for option, out in outputs.items():
        key = None if out is None else _file_key(out)
        if key is None:
            continue
        if key in seen:
            raise OptionError(f"{seen[key]} and {option} name one file '{out}': refused "
                              "(nothing read, nothing written); give them different names")
        seen[key] = option
        for src in inputs:
            if src is not None and _file_key(src) == key:
                raise OptionError(f"the output '{out}' is the input file '{src}': refused "
                                  "(nothing read, nothing written); choose another output "
                                  "name")


@contextlib.contextmanager
def option_value(name: str) -> Iterator[None]:
    """Errors raised while parsing the value of option ``name`` are usage errors (exit 2)
    that name it."""
    try:
        yield
    except OptionError:
        raise
    except PrrucalError as exc:
        text, bare = exc.message, name.lstrip("-")
        if text.startswith(f"{bare}:"):  # "grid: …" → "--grid: …"
            text = f"{name}{text[len(bare):]}"
        elif name not in text:
            text = f"{name}: {text}"
        raise OptionError(text) from None


def within(allowed: Range) -> Callable[[Any, Any, Any], Any]:
    """An option callback: the parsed float is within ``allowed`` (a
    :class:`~prrucal.numbers.Range`), checked as the options are parsed, before any work
    (exit 2 naming the option); None (not given) passes."""
    def check(ctx: Any, param: Any, value: Any) -> Any:
        why = None if value is None else allowed.problem(value)
        if why is not None:
            raise typer.BadParameter(why, ctx, param)
        return value
    return check


def read_robot(path: Path) -> Robot:
    """robot.yaml, checked (:func:`prrucal.model.robot.load_robot`)."""
    from ..model.robot import load_robot

    return load_robot(path)


def read_measurements(path: str, robot: Robot, subset: str | None,
                      require_set: bool = False, table: Any = None) -> Measurements:
    """The measurement table (``table``: its :func:`~prrucal.measurement.tables.
    measurement_columns`, if already read), restricted to one ``set`` (base references
    always kept): see :func:`prrucal.measurement.measurements.select_set`; a note when
    several sets are used."""
    from ..measurement import tables
    from ..measurement.measurements import from_table, select_set, table_sets

    whole = tables.measurement_columns(path) if table is None else table
    df = select_set(whole, subset, path, require_set)
    sets = table_sets(df)
    if subset is None and len(sets) > 1:
        err.print(f"note: using the poses of every set ({', '.join(sets)}); "
                  f"--set NAME selects one", markup=False, soft_wrap=True)
    meas = from_table(df, robot, path)
    _same_unit(meas, robot, df, path)
    return meas


def _same_unit(meas: Measurements, robot: Robot, table: Any, path: str) -> None:
    """A measurement file whose targets sit 1000 (or 25.4) times too close together is in
    metres (inches): said so, with the way to fix it, before the fit calls it too few poses."""
    import numpy as np

    from ..measurement.tables import is_base, row_lines
    from ..measurement.units import target_unit

    found = target_unit(meas.points, robot)
    if found is not None:
        ratio, unit = found
        how = f"{ratio:.4g} times farther apart" if ratio > 1 else \
            f"{1 / ratio:.4g} times closer together"
        first = int(np.flatnonzero(~is_base(table["pose_id"]))[0])
        raise PrrucalError(f"targets of the same pose are {how} than in robot.yaml: the "
                           f"measurement file looks like it is in {unit}, not mm (run "
                           f"'prrucal import' again with --units {unit})", path,
                           row_lines(table)[first])


def write_report(output: str | None, as_json: bool, rep: Any,
                  to_json: Callable[[Any], Any], summary_lines: Callable[[Any], list[str]]
                  ) -> None:
    """``to_json(rep)`` as JSON (``--json``, or an output name ending in .json), else
    ``summary_lines(rep)``."""
    import json

    from ..io import write_text
    from ..numbers import first_non_finite

    if as_json or (output is not None and output.endswith(".json")):
        data = to_json(rep)
        where = first_non_finite(data)
        if where is not None:  # JSON has no inf or NaN: never write invalid JSON
            raise PrrucalError(f"'{where}' is not a finite number: nothing written (please "
                               "report it)")
        write_text(output, json.dumps(data, indent=2, allow_nan=False) + "\n")
    else:
        write_text(output, "\n".join(summary_lines(rep)) + "\n")
