"""YAML in with source positions, and atomic writes of output files."""

from __future__ import annotations

import contextlib
import errno
import functools
import math
import os
import re
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import yaml

from .errors import PrrucalError
from .numbers import ANY_NUMBER, first_non_finite

MAX_INPUT_MB_ENV, MAX_INPUT_MB = "PRRUCAL_MAX_INPUT_MB", 256
"""Largest input file, in MB (10^6 bytes): a larger one is refused as it is read, unless the
environment variable raises the limit (docs/trust.md: Bounded reads)."""
MAX_LINES_ENV, MAX_LINES = "PRRUCAL_MAX_LINES", 2_000_000
"""Most lines (rows) of an input file, likewise."""
_CHUNK = 1 << 20


def _limit(env: str, default: int) -> int:
    """The limit set by environment variable ``env`` (a positive number), else ``default``."""
    text = os.environ.get(env, "").strip()
    if not text:
        return default
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value >= 1):
        raise PrrucalError(f"environment variable {env}={text!r}: expected a number ≥ 1")
    return int(value)


def _bounded(stream: Any, path: str | Path) -> bytes:
    """Everything ``stream`` holds, read in chunks and refused as soon as it exceeds the byte
    or line limit, or (unless it is UTF-16) holds a NUL byte: never after."""
    max_bytes = _limit(MAX_INPUT_MB_ENV, MAX_INPUT_MB) * 1_000_000
    max_lines = _limit(MAX_LINES_ENV, MAX_LINES)
    chunks: list[bytes] = []
    size = lines = 0
    utf16 = False  # UTF-16 (its byte-order mark first): NUL bytes are half its ASCII
    while chunk := stream.read(_CHUNK):
        utf16 = utf16 or (not chunks and chunk.startswith((b"\xff\xfe", b"\xfe\xff")))
        if not utf16 and b"\0" in chunk:
            raise PrrucalError(f"binary data (a NUL byte at byte {size + chunk.index(0) + 1}):"
                               " not a text file", path)
        size, lines = size + len(chunk), lines + chunk.count(b"\n")
        if size > max_bytes:
            raise PrrucalError(f"larger than the input limit of {max_bytes // 1_000_000} MB: "
                               f"refused (set {MAX_INPUT_MB_ENV} to raise it)", path)
        if lines > max_lines:
            raise PrrucalError(f"more than the input limit of {max_lines:,} lines: refused "
                               f"(set {MAX_LINES_ENV} to raise it)", path)
        chunks.append(chunk)
    return b"".join(chunks)


def read_bytes(path: str | Path) -> bytes:
    """The bytes of ``path`` (``-``: standard input), bounded (:func:`_bounded`), with
    located errors."""
    try:
        if str(path) == "-":
            return _bounded(sys.stdin.buffer, "-")
        with open(path, "rb") as fh:
            return _bounded(fh, path)
    except FileNotFoundError:
        raise PrrucalError("file not found", path) from None
    except IsADirectoryError:
        raise PrrucalError("is a directory, not a file", path) from None
    except OSError as exc:
        raise PrrucalError(f"cannot read file ({exc.strerror})", path) from None


def read_text(path: str | Path) -> str:
    """The text of ``path`` (``-`` is standard input), BOM stripped, newlines normalised."""
    raw = read_bytes(path)
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise PrrucalError(f"not UTF-8 text (byte {exc.start})", path) from None
    return text.replace("\r\n", "\n").replace("\r", "\n")


_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
"""libyaml's parser where PyYAML has it (a large calibration covariance parses 10× faster)."""


ALIAS_FACTOR = 4
"""A YAML document may expand (through aliases) to at most this many nodes per character of
its text, plus :data:`ALIAS_SLACK`: an alias bomb is refused before it is expanded."""
ALIAS_SLACK = 1000
MAX_INT = 2**53
"""Largest |integer| in a YAML file (beyond, no length, angle or count means anything)."""
_INT_TAG, _FLOAT_TAG = "tag:yaml.org,2002:int", "tag:yaml.org,2002:float"
_STR_TAG = "tag:yaml.org,2002:str"
DECIMAL = r"[-+]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][-+]?[0-9]+)?"
"""A finite decimal number (``12``, ``-1.5``, ``.5``, ``2e-3``): what prrucal's files hold."""
DECIMAL_NUMBER = re.compile(DECIMAL)
_DECIMAL_INT = re.compile(r"[-+]?(?:0|[1-9][0-9]*)")
_DECIMAL_FLOAT = re.compile(DECIMAL + r"|[-+]?\.(?:inf|Inf|INF)|\.(?:nan|NaN|NAN)")


def _yaml_float(text: str) -> float:
    """A decimal YAML float (``1.5``, ``-2.0e-3``, ``.inf``, ``.nan``: text that
    _DECIMAL_FLOAT matches) as Python reads it."""
    try:
        return float(text)
    except ValueError:  # .inf, -.inf, .nan: Python spells them without the dot
        return float(text.replace(".", "", 1))


class _Builder:
    """Plain Python values of a composed YAML document, with a budget of nodes (aliases
    expanded) and strict numbers: decimal only (YAML 1.1 would read ``0x1F``, ``012``,
    ``1_000`` or ``1:30`` as numbers: refused), integers within ±:data:`MAX_INT`."""

    def __init__(self, path: str, budget: int) -> None:
        self.path, self.budget = path, budget
        self.scalars = yaml.SafeLoader("")

    def fail(self, message: str, node: yaml.Node) -> PrrucalError:
        return PrrucalError(message, self.path, node.start_mark.line + 1,
                            node.start_mark.column + 1)

    def scalar(self, node: yaml.ScalarNode, key: tuple = ()) -> Any:
        if node.tag in (_INT_TAG, _FLOAT_TAG):
            text = node.value.strip()
            pattern = _DECIMAL_INT if node.tag == _INT_TAG else _DECIMAL_FLOAT
            if not pattern.fullmatch(text):
                raise self.fail(f"'{text:.40}' is not a decimal number (no hex, octal, "
                                "underscores or sexagesimal; quote it if it is text)", node)
            if node.tag == _FLOAT_TAG:
                value = _yaml_float(text)
                why = ANY_NUMBER.problem(value)
                if why is not None:
                    name = ".".join(str(k) for k in key) or "value"
                    raise self.fail(f"'{name}': {why} (the number policy: docs/trust.md)", node)
                return value
            if abs(int(text)) > MAX_INT:
                raise self.fail(f"integer {text[:20]}… is out of range (at most "
                                f"{MAX_INT:.3g} in size)", node)
            return int(text)
        if node.tag == _STR_TAG:
            return node.value
        return self.scalars.construct_object(node)

    def build(self, node: yaml.Node, key: tuple = ()) -> Any:
        self.budget -= 1
        if self.budget < 0:
            raise self.fail("the YAML aliases expand to far more than the file holds "
                            "(an alias bomb?): refused", node)
        if isinstance(node, yaml.MappingNode):
            out: dict[Any, Any] = {}
            for knode, vnode in node.value:
                if not isinstance(knode, yaml.ScalarNode):
                    raise self.fail("a mapping key must be a plain value", knode)
                if knode.tag == "tag:yaml.org,2002:merge":
                    raise self.fail("YAML merge keys (<<) are not accepted", knode)
                k = self.scalar(knode)
                if k in out:
                    raise self.fail(f"duplicate key '{k}'", knode)
                out[k] = self.build(vnode, (*key, k))
            return out
        if isinstance(node, yaml.SequenceNode):
            return [self.build(v, (*key, i)) for i, v in enumerate(node.value)]
        return self.scalar(node, key)


class Marks:
    """Where each value of a loaded document is: key path (mapping keys and list indices
    from the root) → (line, column), both from 1. Looked up in the node tree when asked (a
    calibration has thousands of numbers; an error names one of them)."""

    def __init__(self, root: yaml.Node, builder: _Builder) -> None:
        self.root, self.builder = root, builder

    def _node(self, key: tuple) -> yaml.Node | None:
        node = self.root
        for k in key:
            if isinstance(node, yaml.MappingNode):
                node = next((v for kn, v in node.value
                             if isinstance(kn, yaml.ScalarNode) and self.builder.scalar(kn) == k),
                            None)
            elif isinstance(node, yaml.SequenceNode) and isinstance(k, int) and \
                    0 <= k < len(node.value):
                node = node.value[k]
            else:
                return None
            if node is None:
                return None
        return node

    def __contains__(self, key: object) -> bool:
        return isinstance(key, tuple) and self._node(key) is not None

    def get(self, key: tuple, default: Any = None) -> Any:
        node = self._node(key)
        return default if node is None else (node.start_mark.line + 1,
                                             node.start_mark.column + 1)

    def __getitem__(self, key: tuple) -> tuple[int, int]:
        found = self.get(key)
        if found is None:
            raise KeyError(key)
        return found


@functools.lru_cache(maxsize=8)
def _compose(text: str) -> yaml.Node | None:
    """libyaml's node tree of ``text``; the last few are kept, since a workflow run in one
    process (the demo, a notebook) reads the same calibration several times and composing
    is most of the reading. The builder never changes a node."""
    return yaml.compose(text, Loader=_LOADER)


def load_yaml(path: str | Path, text: str | None = None) -> tuple[Any, Marks]:
    """Parse a YAML file safely; returns the data and a map key-path → (line, column)."""
    text = read_text(path) if text is None else text
    try:
        node = _compose(text)
    except RecursionError:
        raise PrrucalError("not valid here: the YAML nests too deeply", path) from None
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        line, col = (mark.line + 1, mark.column + 1) if mark else (None, None)
        problem = exc.problem or exc.context or "invalid YAML"
        raise PrrucalError(f"not valid YAML: {problem}", path, line, col) from None
    except yaml.YAMLError as exc:
        raise PrrucalError(f"not valid YAML: {exc}", path) from None
    if node is None:
        raise PrrucalError("empty YAML file", path)
    builder = _Builder(str(path), ALIAS_FACTOR * len(text) + ALIAS_SLACK)
    try:
        data = builder.build(node)
    except RecursionError:
        raise PrrucalError("not valid here: a YAML alias refers to itself (or nests too "
                           "deeply)", path) from None
    except yaml.constructor.ConstructorError as exc:
        mark = exc.problem_mark
        line, col = (mark.line + 1, mark.column + 1) if mark else (None, None)
        raise PrrucalError(f"not valid YAML: {exc.problem}", path, line, col) from None
    except (ValueError, OverflowError) as exc:  # e.g. a date out of range
        raise PrrucalError(f"not valid YAML: {exc}", path) from None
    return data, Marks(node, builder)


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


def umask_mode() -> int:
    """The mode a new file gets from the process umask (0o644 under the usual 022)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return 0o666 & ~mask


def _write_error(exc: OSError, path: str | Path | None) -> PrrucalError:
    what = "standard output" if path is None or str(path) == "-" else str(path)
    why = "disk full" if exc.errno == errno.ENOSPC else (exc.strerror or str(exc))
    return PrrucalError(f"cannot write the output ({why}); nothing written", what)


@contextlib.contextmanager
def atomic_write(path: str | Path | None) -> Iterator[Any]:
    """Write to a temporary file next to ``path`` and rename it into place on success.

    ``None`` or ``-`` writes to standard output, and a path that exists but is not a regular
    file (``/dev/null``, a named pipe) is written directly. The file gets the umask's mode
    (:func:`umask_mode`). On any exception nothing is left behind; a write error (disk full)
    is a :class:`PrrucalError` naming the output.
    """
    try:
        if path is None or str(path) == "-":
            yield sys.stdout
            sys.stdout.flush()
            return
        target = check_output(path)
        if target.exists() and not target.is_file():  # /dev/null, a FIFO: write, never replace
            with open(target, "w", newline="", encoding="utf-8") as fh:
                yield fh
            return
        yield from _replace(target)
    except BrokenPipeError:
        raise
    except OSError as exc:
        raise _write_error(exc, path) from None


def _replace(target: Path) -> Iterator[Any]:
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    try:
        os.fchmod(fd, umask_mode())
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
    where = first_non_finite(data)
    if where is not None:
        raise PrrucalError(f"'{where}' is not a finite number: nothing written (please report "
                           "it)")
    dumper = getattr(yaml, "CSafeDumper", yaml.SafeDumper)
    return yaml.dump(data, Dumper=dumper, sort_keys=False, default_flow_style=None, width=100,
                     allow_unicode=True)
