"""The compensation table as text: the YAML (header by the YAML dumper, node lists written
directly) and the flat CSV, one row per node (:mod:`prrucal.deliver.compensate` builds it)."""

from __future__ import annotations

import csv
import hashlib
import io
import json
import math
from pathlib import Path
from typing import Any

from ..errors import PrrucalError
from ..io import dump_yaml


def _scalar(v: Any) -> str:
    """A YAML plain scalar as PyYAML's safe dumper writes it (floats round-trip exactly)."""
    if v is None or isinstance(v, bool):
        return {None: "null", True: "true", False: "false"}[v]
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if not math.isfinite(v):
            return ".nan" if math.isnan(v) else (".inf" if v > 0 else "-.inf")
        text = repr(v).lower()
        return text.replace("e", ".0e", 1) if "." not in text and "e" in text else text
    return json.dumps(str(v), ensure_ascii=False)


def _items(key: str, rows: list[dict[str, Any]]) -> list[str]:
    """Block list of mappings whose values are scalars or flat mappings (flow style)."""
    if not rows:
        return [f"{key}: []"]
    out = [f"{key}:"]
    for row in rows:
        for i, (k, v) in enumerate(row.items()):
            text = ("{" + ", ".join(f"{a}: {_scalar(b)}" for a, b in v.items()) + "}"
                    if isinstance(v, dict) else _scalar(v))
            out.append(f"{'- ' if i == 0 else '  '}{k}: {text}")
    return out


def dumps(table: dict[str, Any]) -> str:
    """YAML text of a compensation table.

    The header goes through the YAML dumper; the node lists are written directly (same layout
    and values, 20× faster for large grids), and ``nodes_sha256`` in the header is the sha256
    of their text (:func:`nodes_text`): a controller's loader can tell an edited node.
    """
    header = {k: v for k, v in table.items() if k not in ("nodes", "unreachable")}
    lines = _items("nodes", table.get("nodes", [])) + _items("unreachable",
                                                             table.get("unreachable", []))
    body = "\n".join(lines) + "\n"
    header["nodes_sha256"] = hashlib.sha256(body.encode()).hexdigest()
    return dump_yaml(header) + body


def nodes_text(text: str) -> str | None:
    """The node lists of a compensation YAML's text (from the line ``nodes:`` on) as
    :func:`dumps` wrote them, the text ``nodes_sha256`` is of; None without that line."""
    at = text.find("\nnodes:")
    return None if at < 0 else text[at + 1:]


# ---------------------------------------------------------------- CSV


CSV_SETPOINTS = tuple(f"{g}_d{i}" for g in ("nominal", "corrected", "offset") for i in (1, 2, 3))
"""The setpoint columns of the flat table (mm)."""
CSV_PARASITIC = ("x", "y", "gamma")
"""Its parasitic-motion columns (mm, mm, deg)."""


def csv_columns(table: dict[str, Any]) -> list[str]:
    """Columns of the flat table: the node fields, nested ones flattened (``offset_d1``);
    ``pose_id`` after ``index`` for a table of poses."""
    ids = ["pose_id"] if "poses" in table else []
    return ["index", *ids, "z", "alpha", "beta", "reachable", "outside_limits",
            *CSV_SETPOINTS, *CSV_PARASITIC, "reason"]


def csv_row(node: dict[str, Any]) -> dict[str, Any]:
    """One node as a flat row: ``nominal.d1`` → ``nominal_d1``, ``parasitic.x`` → ``x``."""
    row: dict[str, Any] = {"reachable": "reason" not in node}
    for key, value in node.items():
        if isinstance(value, dict):
            row.update({k if key == "parasitic" else f"{key}_{k}": v for k, v in value.items()})
        else:
            row[key] = value
    return row


def dumps_csv(table: dict[str, Any]) -> str:
    """CSV text: one row per node in index order (unreachable nodes too, with empty
    setpoints and their reason); floats written to round-trip exactly, booleans true/false."""
    columns = csv_columns(table)
    rows = sorted(map(csv_row, table["nodes"] + table["unreachable"]), key=lambda r: r["index"])
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(columns)
    for row in rows:
        writer.writerow(["" if row.get(c) is None else
                         (str(row[c]).lower() if isinstance(row[c], bool) else
                          repr(row[c]) if isinstance(row[c], float) else row[c])
                         for c in columns])
    return buf.getvalue()


def output_format(fmt: str | None, output: str | None) -> str:
    """``yaml`` or ``csv``: from --format, else from the -o name (``.csv``), else yaml.

    A name that contradicts --format is an error."""
    suffix = Path(output).suffix.lower() if output and output != "-" else ""
    implied = {".csv": "csv", ".yaml": "yaml", ".yml": "yaml"}.get(suffix)
    if fmt is None:
        return implied or "yaml"
    fmt = fmt.lower()
    if fmt not in ("yaml", "csv"):
        raise PrrucalError(f"--format must be yaml or csv, not '{fmt}'")
    if implied is not None and implied != fmt:
        raise PrrucalError(f"--format {fmt} contradicts the output name '{output}' "
                           f"(a {implied} name)")
    return fmt
