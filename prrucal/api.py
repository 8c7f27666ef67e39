"""What the Python API adds to the library: the compositions the CLI commands make inline, and
the guard every exported function runs under.

- :func:`entry_point`: an exported function runs with BLAS on one thread (the matrices here
  are small; OpenBLAS threads only contend for the cores, as the CLI avoids with
  ``OPENBLAS_NUM_THREADS=1``) and refuses an argument of the wrong kind with a sentence
  (:class:`~prrucal.errors.PrrucalError`) instead of an AttributeError deep inside.
- What a command does around its library function: reading a measurement file into arrays
  (one ``set``, without pandas, as ``identify`` and ``validate`` read it), the points' weights
  as ``identify`` chooses them, the calibration YAML exactly as ``identify -o`` writes it (and
  the same :class:`Calibration` in memory), and one writer per file a command writes:
  poses, setpoints, tracker rows, the measurement table, the compensation table, the report.

This module imports only what reading a measurement file needs (no pandas); the rest is
imported when a function needs it.
"""

from __future__ import annotations

import functools
import importlib
import inspect
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Any

from .errors import PrrucalError
from .io import write_text
from .measurement import tables
from .measurement.measurements import Measurements, from_table, select_set
from .model.robot import Robot, TrackerNoise

__all__ = ["calibration_of", "entry_point", "measurement_weights", "read_measurements",
           "save_calibration", "write_compensation", "write_measurements", "write_poses",
           "write_report", "write_setpoints", "write_tracker"]

if TYPE_CHECKING:
    import pandas as pd

    from .fit.calibration import Calibration
    from .fit.identify import Result
    from .measurement.tracker import ImportReport
    from .measurement.weights import Weights

    Table = pd.DataFrame | tables.Columns

BLAS_THREADS = 1
"""BLAS threads while an exported function runs (None: leave the process's setting alone)."""

CHECKED: dict[str, str] = {
    "Robot": "model.robot", "TrackerNoise": "model.robot", "Model": "model.kinematics",
    "Measurements": "measurement.measurements", "Weights": "measurement.weights",
    "Result": "fit.identify", "Calibration": "fit.calibration",
    "VirtualMachine": "virtual.simulate", "StudyConfig": "virtual.study",
    "ValidationReport": "deliver.validate",
}
"""The library's own types, by the name an annotation uses, and their module: an argument
annotated with them (or ``X | None``) is checked before the call."""

HINTS = {
    "tuple": " (noise_model() returns (σ mm, TrackerNoise or None): pass its second item)",
    "str": " (a file name: read it first, e.g. load_robot, read_measurements, "
           "load_calibration)",
    "PosixPath": " (a file name: read it first, e.g. load_robot, read_measurements, "
                 "load_calibration)",
}


def _expected(annotation: Any) -> tuple[str, ...] | None:
    """The checked type names an annotation allows (``None`` among them), or None when the
    annotation names anything else (then the argument is not checked)."""
    if not isinstance(annotation, str):
        return None
    names = tuple(part.strip().rsplit(".", 1)[-1] for part in annotation.split("|"))
    if not all(n in CHECKED or n == "None" for n in names) or names == ("None",):
        return None
    return names


def _is(value: Any, names: tuple[str, ...]) -> bool:
    for n in names:
        if n == "None":
            if value is None:
                return True
        elif isinstance(value, getattr(importlib.import_module(f"prrucal.{CHECKED[n]}"), n)):
            return True
    return False


def _wrong(func: str, arg: str, value: Any, names: tuple[str, ...]) -> PrrucalError:
    kinds = " or ".join(n for n in names if n != "None") + (" or None" if "None" in names
                                                            else "")
    got = type(value).__name__
    return PrrucalError(f"{func}(): '{arg}' must be a {kinds}, got a {got}"
                        f"{HINTS.get(got, '')}")


_controller: Any = None


@contextmanager
def blas_threads() -> Iterator[None]:
    """BLAS limited to :data:`BLAS_THREADS` threads (threadpoolctl) within the block."""
    global _controller
    if BLAS_THREADS is None:
        yield
        return
    if _controller is None:
        from threadpoolctl import ThreadpoolController

        _controller = ThreadpoolController()  # the BLAS libraries numpy and scipy loaded
    with _controller.limit(limits=BLAS_THREADS, user_api="blas"):
        yield


def entry_point(func: Callable[..., Any], name: str | None = None) -> Callable[..., Any]:
    """``func`` as the API exports it (as ``name``, for the messages): arguments bound and
    type-checked, then run under :func:`blas_threads`.

    :returns: the wrapped function; its ``__wrapped__`` is ``func`` itself.
    """
    shown = name or func.__name__
    sig = inspect.signature(func)
    checks = {name: names for name, p in sig.parameters.items()
              if (names := _expected(p.annotation)) is not None}

    @functools.wraps(func)
    def call(*args: Any, **kwargs: Any) -> Any:
        try:
            bound = sig.bind(*args, **kwargs)
        except TypeError as exc:
            raise PrrucalError(f"{shown}(): {exc}") from None
        for arg, names in checks.items():
            if arg in bound.arguments and not _is(bound.arguments[arg], names):
                raise _wrong(shown, arg, bound.arguments[arg], names)
        with blas_threads():
            return func(*args, **kwargs)

    return call


ROBOT_NOISE: Any = "robot"
"""The default of ``noise`` in :func:`measurement_weights`: robot.yaml ``tracker.noise``."""


def read_measurements(path: str | Path, robot: Robot, set_name: str | None = None
                      ) -> Measurements:
    """Read a measurement CSV (what :func:`write_measurements` and ``prrucal import`` write)
    into arrays, as ``identify`` and ``validate`` read it (numpy only: no pandas).

    Example: ``prrucal.read_measurements("measurements.csv", robot, set_name="calibration")``.

    :param path: ``pose_id,target,d1,d2,d3,x,y,z`` (tracker frame, mm), optionally
        ``sx,sy,sz`` (1-sigma, mm) and ``set``.
    :param set_name: keep the poses of this ``set`` (and every base reference), as
        ``--set NAME``; None or ``"all"`` keeps every pose.
    :returns: :class:`Measurements`: points (N, K, 3) mm in robot.yaml's target order, the
        commanded d (N, 3) mm, the base references by name.
    """
    df = select_set(tables.measurement_columns(path), set_name, str(path))
    return from_table(df, robot, str(path))


def measurement_weights(robot: Robot, measurements: Measurements,
                        noise: TrackerNoise | None = ROBOT_NOISE) -> Weights | None:
    """The points' weights as ``identify`` makes them: from the table's ``sx,sy,sz`` and/or
    the tracker's noise model, the beam running from robot.yaml ``tracker.position`` (mapped
    through the measurement's base registration) to each point.

    :param noise: a :class:`TrackerNoise` (e.g. :func:`parse_tracker_noise`
        ``("range=0.005,angle=6")``, as ``--tracker-noise``); by default robot.yaml's
        ``tracker.noise``; None: only the ``sx,sy,sz`` columns.
    :returns: the whitening to pass as ``identify_errors(..., weights=...)``, or None when
        there is nothing to weight by (an unweighted fit, as the command makes then).
    """
    from .measurement.noise import noise_model
    from .measurement.weights import measurement_weights as weights

    if isinstance(noise, str) and noise == ROBOT_NOISE:
        noise = noise_model(robot, None, None)[1]
    return weights(measurements, noise, robot)


def _record(result: Result, robot: Robot, measurements: str | Path | None,
            set_name: str | None) -> dict[str, Any]:
    """The calibration YAML's content, as ``identify -o`` makes it: the measurement file's
    name, sha256, environment (temperature, pressure, humidity) and drift note, and the
    predicted accuracy."""
    from .deliver.compensate import file_sha256
    from .fit import calibration as cal

    predicted = cal.predicted_accuracy(result, robot)
    if measurements is None:
        return cal.to_dict(result, robot, "", None, set_name, predicted)
    table = tables.measurement_columns(measurements)
    return cal.to_dict(result, robot, Path(measurements).name, file_sha256(str(measurements)),
                       set_name, predicted, cal.environment(table),
                       drift=table.notes.get("drift"))


def _calibration(result: Result, data: dict[str, Any], source: str) -> Calibration:
    from .fit.calibration import Calibration

    return Calibration(result.model, result.registration, result.kind, source, data,
                       result.covariance, tuple(result.estimated))


def calibration_of(result: Result, robot: Robot, measurements: str | Path | None = None,
                   set_name: str | None = None) -> Calibration:
    """The :class:`Calibration` of an identification result in memory: what
    :func:`load_calibration` reads back from the file :func:`save_calibration` writes
    (covariance included, so that validation predicts its error), ``source`` ``<memory>``.

    :param measurements: the measurement file the result was fitted on (recorded with its
        sha256, as ``identify`` records it).
    :param set_name: the ``set`` fitted (``--set``).
    :returns: the :class:`Calibration`, for validation and compensation without a file.
    """
    return _calibration(result, _record(result, robot, measurements, set_name), "<memory>")


def save_calibration(result: Result, robot: Robot, path: str | Path,
                     measurements: str | Path | None = None, set_name: str | None = None,
                     allow_unconverged: bool = False) -> Calibration:
    """Write the calibration YAML of ``result`` atomically: exactly what ``prrucal identify
    -o`` writes for the same fit (``predicted_accuracy``, ``measurements.set``, the file's
    sha256 and environment), apart from the time stamp ``created``.

    Example: ``cal = prrucal.save_calibration(result, robot, "cal.yaml", "measurements.csv",
    "calibration")``.

    :param measurements: the measurement file the result was fitted on.
    :param set_name: the ``set`` fitted (``--set``).
    :param allow_unconverged: write a fit that did not converge (``--allow-unconverged``);
        otherwise such a fit raises :class:`PrrucalError` and nothing is written.
    :returns: the :class:`Calibration` :func:`load_calibration` reads back from ``path``,
        for validation, compensation and the report (the commands' numbers to the last bit).
    """
    from .fit.calibration import load_calibration
    from .io import dump_yaml

    if not result.converged and not allow_unconverged:
        raise PrrucalError(f"the fit did not converge ({result.stop_reason}); nothing written "
                           "(allow_unconverged=True writes it anyway)")
    data = _record(result, robot, measurements, set_name)
    write_text(path, dump_yaml(data))
    if path is None or str(path) == "-":
        return _calibration(result, data, "<stdout>")
    return load_calibration(path, robot)  # what every later command works with


def write_poses(poses: Table, path: str | Path | None) -> None:
    """Write a poses table (``pose_id,z,alpha,beta`` mm and degrees, plus ``set`` and
    ``targets``, as :func:`plan_poses` returns it) as ``prrucal plan -o`` does."""
    tables.write_table(poses, path)


def write_setpoints(setpoints: Table, path: str | Path | None) -> None:
    """Write a setpoints table (``pose_id,d1,d2,d3`` mm, plus the parasitic ``x,y,gamma``
    and the other columns :func:`ik_table` gives) as ``prrucal ik -o`` does."""
    tables.write_table(setpoints, path)


def write_tracker(rows: Table, path: str | Path | None) -> None:
    """Write tracker rows (``pose_id,target,x,y,z`` mm, as :func:`simulate_tracker` returns
    them) as the generic tracker CSV ``prrucal simulate -o`` writes."""
    from .virtual.simulate import TRACKER_FLOAT_FORMAT

    tables.write_table(rows, path, float_format=TRACKER_FLOAT_FORMAT)


def write_measurements(table: Table, path: str | Path | None,
                       report: ImportReport | None = None,
                       notes: dict[str, Any] | None = None) -> None:
    """Write a measurement table (as :func:`import_tracker` returns it) as ``prrucal import
    -o`` does, with its note lines ``# KEY: {JSON}``: the import ``report``'s (the
    drift check of repeated base references, ``drift``), the table's own (a DataFrame's
    ``attrs["notes"]``, a table read from a file's
    :attr:`~prrucal.measurement.tables.Columns.notes`) and ``notes``.

    Example: ``table, report = prrucal.import_tracker(...)``, then
    ``prrucal.write_measurements(table, "measurements.csv", report)``.
    """
    own = table.notes if isinstance(table, tables.Columns) else table.attrs.get("notes", {})
    found = {} if report is None else report.table_notes()
    tables.write_table(table, path, notes={**(own or {}), **found, **(notes or {})})


def write_compensation(robot: Robot, table: dict[str, Any], path: str | Path | None,
                       fmt: str | None = None, allow_unreachable: bool = False) -> None:
    """Write a compensation table (:func:`grid_table`, :func:`compensation_table`) as
    ``prrucal compensate -o`` does: YAML, or CSV (``fmt="csv"`` or a ``.csv`` name).

    Refuses (:class:`PrrucalError`, nothing written) a table with an unreachable node unless
    ``allow_unreachable`` (``--allow-unreachable``)."""
    from .deliver import compensate as comp

    kind = comp.output_format(fmt, None if path is None else str(path))
    comp.check_reachable(table, robot, allow_unreachable)
    write_text(path, comp.dumps_csv(table) if kind == "csv" else comp.dumps(table))


def write_report(robot: Robot, calibration: Calibration, measurements: str | Path,
                 path: str | Path | None, compensation: str | Path | None = None,
                 accept: str | None = None, commanded: str | Path | None = None) -> None:
    """Write the HTML report of a calibration on a measurement file (its ``set`` column
    separates the held-out poses) as ``prrucal report -o`` does: one self-contained page.

    :param compensation: a compensation table's file, checked as ``ik --compensation``
        reads it (``--compensation``).
    :param accept: the acceptance limits ``"RMS[,MAX]"`` (mm) of the held-out 3-D errors
        (``--accept``; default robot.yaml ``acceptance``).
    :param commanded: the poses file whose corrected setpoints ``measurements`` was
        measured with (``--commanded``): the report gives the achieved errors.
    """
    from .deliver import report
    from .deliver.acceptance import parse_accept

    limits = None if accept is None else parse_accept(accept)
    write_text(path, report.build(robot, calibration, str(measurements),
                                  None if compensation is None else str(compensation), limits,
                                  None if commanded is None else str(commanded)))
