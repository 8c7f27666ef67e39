"""MkDocs hook: the docstrings' Sphinx roles (``:func:`load_calibration```) as links.

The library's docstrings name other objects with Sphinx roles, which ``help()`` shows as
they are; mkdocstrings renders them as text (``:func:`` then the name in code). In the
built page each role becomes its name in code, linked to that object's section when the
page has one: the exported name's (``prrucal.identify_errors`` for
``prrucal.fit.identify.identify``), else the object's own. A ``~`` shows the last
component only, as in Sphinx.
"""

from __future__ import annotations

import re
import sys
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[2]
ROLE = re.compile(r":(?:func|class|data|meth|attr|mod|exc|obj):<code>(~?)([\w.][\w.\s]*)</code>")


def exported() -> dict[str, str]:
    """Every spelling of an exported object → its section's id: ``prrucal.NAME``, the
    exported name itself, the internal path (``prrucal.fit.identify.identify``) and, where
    it is unique, the library's own name (``identify``)."""
    if str(ROOT) not in sys.path:
        sys.path.insert(0, str(ROOT))  # document this tree, not another installed one
    from prrucal import _EXPORTS

    out: dict[str, str] = {}
    attrs = [attr for _, attr in _EXPORTS.values()]
    for name, (module, attr) in _EXPORTS.items():
        anchor = f"prrucal.{name}"
        out.update({anchor: anchor, name: anchor, f"prrucal.{module}.{attr}": anchor})
        if attrs.count(attr) == 1:
            out.setdefault(attr, anchor)
    return out


def _link(match: re.Match[str], ids: set[str], names: dict[str, str]) -> str:
    short, target = match.group(1), "".join(match.group(2).split())  # a wrapped name
    shown = target.rsplit(".", 1)[-1] if short else target
    head, _, member = target.rpartition(".")
    anchor = names.get(target) or names.get(target.rsplit(".", 1)[-1]) or target
    if anchor not in ids and head in names:  # a member of an exported class
        anchor = f"{names[head]}.{member}"
    if anchor in ids:
        return f'<a href="#{anchor}"><code>{shown}</code></a>'
    return f"<code>{shown}</code>"


def links(html: str) -> str:
    """``html`` with every role replaced (a link where the page has the object's section)."""
    if ":<code>" not in html:
        return html
    ids = set(re.findall(r'id="([^"]+)"', html))
    names = exported()
    return ROLE.sub(lambda m: _link(m, ids, names), html)


def on_page_content(html: str, **kwargs: Any) -> str:
    """MkDocs event: after a page's Markdown became HTML."""
    return links(html)
