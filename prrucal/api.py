"""What the Python API adds to the library: the compositions the CLI commands make inline, and
the guard every exported function runs under.

- :func:`entry_point`: an exported function runs with BLAS on one thread (the matrices here
  are small; OpenBLAS threads only contend for the cores, as the CLI avoids with
  ``OPENBLAS_NUM_THREADS=1``) and refuses an argument of the wrong kind with a sentence
  (:class:`~prrucal.errors.PrrucalError`) instead of an AttributeError deep inside.
- Reading a measurement file into arrays (optionally one ``set``), a simulated measurement
  as :class:`Measurements`, and a :class:`Calibration` straight from an identification
  result, covariance included (no file round trip).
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
from .fit import calibration as cal
from .fit.identifiability import default_prior
from .io import write_text
from .measurement import tables
from .measurement.measurements import Measurements, from_table, select_set
from .model.robot import Robot
from .virtual.simulate import measurements_of as measure

__all__ = ["calibration_of", "default_prior", "entry_point", "measure", "read_measurements",
           "save_calibration"]

if TYPE_CHECKING:
    from .fit.identify import Result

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
    type-checked, then run under :func:`blas_threads`. ``__wrapped__`` is ``func`` itself."""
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


def read_measurements(path: str | Path, robot: Robot, set_name: str | None = None
                      ) -> Measurements:
    """A measurement CSV (``pose_id,target,d1,d2,d3,x,y,z``, tracker frame, mm) as arrays.

    ``set_name`` keeps the poses of that ``set`` (and every base reference), as
    ``--set NAME`` does; None or ``"all"`` keeps every pose."""
    df = select_set(tables.measurement_columns(path), set_name, str(path))
    return from_table(df, robot, str(path))


def calibration_of(result: Result, robot: Robot, measurements: str = "") -> cal.Calibration:
    """The calibration of an identification result, as :func:`load_calibration` would read
    it back from the YAML that ``save_calibration`` writes (``source`` is ``<memory>``),
    with the covariance of the estimated unknowns (so that validation predicts its error)."""
    return cal.Calibration(result.model, result.registration, result.kind, "<memory>",
                           cal.to_dict(result, robot, measurements),
                           result.covariance, tuple(result.estimated))


def save_calibration(result: Result, robot: Robot, path: str | Path,
                     measurements: str = "") -> None:
    """Write the calibration YAML of ``result`` atomically (what ``prrucal identify`` writes)."""
    write_text(path, cal.dumps(result, robot, measurements))
