"""The package layout: stage folders, imports only downwards, no cycle, no oversized module.

Stages, bottom to top (README: Architecture): the shared base (errors, io, numbers,
options) ← model ← measurement ← fit ← plan | deliver ← virtual ← cli | api. A module may
import its own stage and the stages below it; plan and deliver never import each other, nor
cli and api.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

import prrucal

PACKAGE = Path(prrucal.__file__).parent
RANK = {"base": 0, "model": 1, "measurement": 2, "fit": 3, "plan": 4, "deliver": 4,
        "virtual": 5, "cli": 6, "api": 6, "package": 7}
BASE_MODULES = {"errors", "io", "numbers", "options"}
MAX_LINES = 600


def stage(module: str) -> str:
    """The stage of a dotted module name below prrucal (``fit.identify`` → ``fit``)."""
    head = module.split(".")[0]
    if head in BASE_MODULES:
        return "base"
    if head == "__init__":
        return "package"
    return head


def module_name(path: Path) -> str:
    parts = list(path.relative_to(PACKAGE).with_suffix("").parts)
    if parts[-1] == "__init__" and len(parts) > 1:
        parts = parts[:-1]
    return ".".join(parts)


def imports(path: Path) -> set[str]:
    """The prrucal modules a file imports (dotted below prrucal), TYPE_CHECKING ones included."""
    name = module_name(path)
    package = name.split(".")[:-1] if path.name != "__init__.py" else name.split(".")
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                anchor = package[:len(package) - (node.level - 1)] if node.level > 1 else package
                base = [*anchor, *(node.module.split(".") if node.module else [])]
            elif node.module and node.module.split(".")[0] == "prrucal":
                base = node.module.split(".")[1:]
            else:
                continue
            for alias in node.names:  # "from .fit import identify" imports fit.identify
                candidate = ".".join([*base, alias.name])
                found.add(candidate if _exists(candidate) else ".".join(base))
        elif isinstance(node, ast.Import):
            found |= {a.name.split(".", 1)[1] for a in node.names
                      if a.name.startswith("prrucal.")}
    return {m for m in found if m and m != name}


def _exists(module: str) -> bool:
    path = PACKAGE.joinpath(*module.split("."))
    return path.with_suffix(".py").exists() or (path / "__init__.py").exists()


def graph() -> dict[str, set[str]]:
    return {module_name(p): imports(p) for p in sorted(PACKAGE.rglob("*.py"))}


def upward(edges: dict[str, set[str]]) -> list[str]:
    """Imports that go up a stage, or sideways between two stages of the same rank."""
    bad = []
    for src, targets in edges.items():
        for dst in targets:
            a, b = stage(src), stage(dst)
            if a != b and RANK[b] >= RANK[a] and a != "package":
                bad.append(f"{src} ({a}) imports {dst} ({b})")
    return bad


def cycles(edges: dict[str, set[str]]) -> list[list[str]]:
    """Every strongly connected group of more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in edges.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            group = []
            while True:
                w = stack.pop()
                group.append(w)
                if w == v:
                    break
            if len(group) > 1:
                found.append(sorted(group))

    for v in edges:
        if v not in index:
            visit(v)
    return found


def test_every_module_is_in_a_stage_folder() -> None:
    loose = {p.stem for p in PACKAGE.glob("*.py")} - BASE_MODULES - {"__init__", "api"}
    assert not loose, f"modules outside the stage folders: {sorted(loose)}"
    for folder in PACKAGE.iterdir():
        if folder.is_dir() and folder.name != "sample_data" and not folder.name.startswith("_"):
            assert folder.name in RANK, folder
            doc = ast.get_docstring(ast.parse((folder / "__init__.py").read_text()))
            listed = {p.stem for p in folder.glob("*.py")} - {"__init__", "__main__"}
            assert doc and all(f"``{m}``" in doc for m in listed), \
                f"{folder.name}/__init__.py must say what the stage does and list its modules"


def test_imports_only_go_down() -> None:
    assert upward(graph()) == []


def test_no_import_cycle() -> None:
    assert cycles(graph()) == []


def test_no_module_over_600_lines() -> None:
    long = {module_name(p): n for p in PACKAGE.rglob("*.py")
            if (n := len(p.read_text(encoding="utf-8").splitlines())) > MAX_LINES}
    assert long == {}


@pytest.mark.parametrize("edges, expected", [
    ({"model.robot": {"measurement.noise"}, "measurement.noise": set()}, 1),
    ({"plan.plan": {"deliver.validate"}, "deliver.validate": set()}, 1),
    ({"fit.identify": {"model.robot", "errors"}, "model.robot": {"errors"}}, 0),
])
def test_the_checker_sees_an_upward_import(edges: dict[str, set[str]], expected: int) -> None:
    assert len(upward(edges)) == expected


def test_the_checker_sees_a_cycle() -> None:
    edges = {"measurement.noise": {"measurement.tables"},
             "measurement.tables": {"measurement.noise"}, "model.robot": set()}
    assert cycles(edges) == [["measurement.noise", "measurement.tables"]]


def test_the_walk_sees_relative_and_absolute_imports(tmp_path: Path) -> None:
    edges = graph()
    assert "model.robot" in edges["measurement.noise"]  # from ..model.robot import …
    assert "fit.calibration" in edges["api"]              # from .fit import calibration
