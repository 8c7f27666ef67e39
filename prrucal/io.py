"""YAML in with source positions, and atomic writes of output files."""

from __future__ import annotations

import contextlib
import os
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import yaml

from .errors import PrrucalError

Marks = dict[tuple, tuple[int, int]]


def read_text(path: str | Path) -> str:
    """The text of ``path`` (``-`` is standard input), BOM stripped, newlines normalised."""
    try:
        raw = sys.stdin.buffer.read() if str(path) == "-" else Path(path).read_bytes()
    except FileNotFoundError:
        raise PrrucalError("file not found", path) from None
    except IsADirectoryError:
        raise PrrucalError("is a directory, not a file", path) from None
    except OSError as exc:
        raise PrrucalError(f"cannot read file ({exc.strerror})", path) from None
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise PrrucalError(f"not UTF-8 text (byte {exc.start})", path) from None
    return text.replace("\r\n", "\n").replace("\r", "\n")


_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
"""libyaml's parser where PyYAML has it (a large calibration covariance parses 10× faster)."""


def _construct(node: yaml.Node, key: tuple, marks: Marks, path: str,
               scalars: yaml.SafeLoader) -> Any:
    """Plain Python value of a composed YAML node; records each node's (line, column)."""
    marks[key] = (node.start_mark.line + 1, node.start_mark.column + 1)
    if isinstance(node, yaml.MappingNode):
        out: dict[Any, Any] = {}
        for knode, vnode in node.value:
            line, col = knode.start_mark.line + 1, knode.start_mark.column + 1
            if not isinstance(knode, yaml.ScalarNode):
                raise PrrucalError("a mapping key must be a plain value", path, line, col)
            k = scalars.construct_object(knode)
            if k in out:
                raise PrrucalError(f"duplicate key '{k}'", path, line, col)
            out[k] = _construct(vnode, (*key, k), marks, path, scalars)
        return out
    if isinstance(node, yaml.SequenceNode):
        return [_construct(v, (*key, i), marks, path, scalars) for i, v in enumerate(node.value)]
    return scalars.construct_object(node)


def load_yaml(path: str | Path, text: str | None = None) -> tuple[Any, Marks]:
    """Parse a YAML file safely; returns the data and a map key-path → (line, column)."""
    text = read_text(path) if text is None else text
    try:
        node = yaml.compose(text, Loader=_LOADER)
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        line, col = (mark.line + 1, mark.column + 1) if mark else (None, None)
        problem = exc.problem or exc.context or "invalid YAML"
        raise PrrucalError(f"not valid YAML: {problem}", path, line, col) from None
    except yaml.YAMLError as exc:
        raise PrrucalError(f"not valid YAML: {exc}", path) from None
    marks: Marks = {}
    if node is None:
        raise PrrucalError("empty YAML file", path)
    scalars = yaml.SafeLoader("")
    try:
        data = _construct(node, (), marks, str(path), scalars)
    except RecursionError:
        raise PrrucalError("not valid here: a YAML alias refers to itself (or nests too "
                           "deeply)", path) from None
    except yaml.constructor.ConstructorError as exc:
        mark = exc.problem_mark
        line, col = (mark.line + 1, mark.column + 1) if mark else (None, None)
        raise PrrucalError(f"not valid YAML: {exc.problem}", path, line, col) from None
    finally:
        scalars.dispose()
    return data, marks


def check_output(path: str | Path) -> Path:
    """The output path, after checking that a file can be written there."""
    if not str(path).strip():
        raise PrrucalError("empty output file name")
    target = Path(path)
    if target.is_dir():
        raise PrrucalError("is a folder, not an output file name", target)
    directory = target.parent
    if not directory.is_dir():
        raise PrrucalError("output folder does not exist", directory)
    return target


@contextlib.contextmanager
def atomic_write(path: str | Path | None) -> Iterator[Any]:
    """Write to a temporary file next to ``path`` and rename it into place on success.

    ``None`` or ``-`` writes to standard output, and a path that exists but is not a regular
    file (``/dev/null``, a named pipe) is written directly. On any exception nothing is left
    behind.
    """
    if path is None or str(path) == "-":
        yield sys.stdout
        sys.stdout.flush()
        return
    target = check_output(path)
    if target.exists() and not target.is_file():  # /dev/null, a FIFO: write, never replace
        with open(target, "w", newline="", encoding="utf-8") as fh:
            yield fh
        return
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    try:
        with os.fdopen(fd, "w", newline="", encoding="utf-8") as fh:
            yield fh
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def write_text(path: str | Path | None, text: str) -> None:
    """Write ``text`` atomically to ``path`` (``None``/``-``: standard output)."""
    with atomic_write(path) as fh:
        fh.write(text)


def dump_yaml(data: Any) -> str:
    """YAML text of plain data, keys in the given order: libyaml's C emitter when PyYAML has
    it (5× faster; the same text, except that a long quoted string with escapes may wrap at
    another place), else the pure-Python one."""
    dumper = getattr(yaml, "CSafeDumper", yaml.SafeDumper)
    return yaml.dump(data, Dumper=dumper, sort_keys=False, default_flow_style=None, width=100,
                     allow_unicode=True)
