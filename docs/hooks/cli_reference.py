"""MkDocs hook: the command reference, generated from the Typer app at build time.

A page holding the line ``<!-- prrucal-commands -->`` gets, in its place, one section per
command of ``prrucal`` in the app's order: its help, its usage line and a table of every
parameter (``get_params``, ``--help`` included) with the help record ``--help`` prints.
Nothing is copied by hand, so the reference cannot drift from the code.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

MARKER = "<!-- prrucal-commands -->"
ROOT = Path(__file__).resolve().parents[2]


def _cell(text: str) -> str:
    """Text fit for one Markdown table cell (code spans keep the option's spelling)."""
    return " ".join(text.split()).replace("|", "\\|").replace("<", "&lt;")


def commands() -> list[tuple[str, Any, Any]]:
    """(title, command, context) of ``prrucal`` itself, then of each command in the app's
    order (Typer's own click objects, from ``typer.main.get_command``)."""
    import typer.main

    if str(ROOT) not in sys.path:
        sys.path.insert(0, str(ROOT))  # document this tree, not another installed one
    from prrucal.cli import app

    group = typer.main.get_command(app)
    root = group.context_class(group, info_name="prrucal")
    out = [("prrucal", group, root)]
    for name in group.list_commands(root):
        cmd = group.get_command(root, name)
        out.append((f"prrucal {name}", cmd, cmd.context_class(cmd, info_name=name, parent=root)))
    return out


def section(title: str, cmd: Any, ctx: Any) -> str:
    """One command's Markdown: heading, help, usage, parameter table."""
    rows = []
    for param in cmd.get_params(ctx):
        record = param.get_help_record(ctx)
        if record is None:
            continue
        names, text = record
        rows.append(f"| `{names}` | {_cell(text)} |")
    help_text = (cmd.help or "").split("\f")[0].strip()
    usage = cmd.get_usage(ctx).removeprefix("Usage: ")
    return "\n".join([f"## `{title}`", "", help_text, "", "```text", usage, "```", "",
                      "| parameter | meaning |", "|---|---|", *rows, ""])


def reference() -> str:
    """The Markdown of every command."""
    return "\n".join(section(*c) for c in commands())


def on_page_markdown(markdown: str, **kwargs: Any) -> str:
    """MkDocs event: put the reference where the marker is."""
    return markdown.replace(MARKER, reference()) if MARKER in markdown else markdown
