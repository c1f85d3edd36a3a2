"""Griffe extension of the API reference: the reST of docstrings read as Markdown.

safefly's numpydoc docstrings cross-reference with Sphinx roles (``:class:`~a.b.C```,
``:func:`f```, ``:mod:`a.b```, ...), which Markdown would show as text. Each role becomes
an optional mkdocs-autorefs reference: a link when the target is documented in the site,
plain code otherwise (so an unresolved name is never a warning). The title follows Sphinx:
``~`` keeps the last dotted component. A paragraph ending in reST's ``::`` ends in ``:``;
the indented block after it is a code block in Markdown as well.
"""

from __future__ import annotations

import re
from typing import Any

from griffe import Extension, Object

ROLE = re.compile(
    r":(?:py:)?(?:class|func|meth|attr|mod|data|exc|obj|const|attribute)"
    r":`(?P<tilde>~?)(?P<target>[^`<>]+?)`"
)
LITERAL = re.compile(r"::\n(?=\s*\n)")


def _replace(obj: Object, m: re.Match[str]) -> str:
    target = m.group("target").strip().removesuffix("()")
    title = target.rsplit(".", 1)[-1] if m.group("tilde") else target
    if not target.startswith("safefly."):
        # a name relative to the object's module (Sphinx looks there first)
        target = f"{obj.module.path}.{target}"
    return f'<autoref identifier="{target}" optional><code>{title}</code></autoref>'


class SphinxRoles(Extension):
    """Rewrite the reST of every docstring (see the module docstring)."""

    def on_object(self, *, obj: Object, **kwargs: Any) -> None:
        doc = obj.docstring
        if doc is not None:
            text = ROLE.sub(lambda m: _replace(obj, m), doc.value)
            doc.value = LITERAL.sub(":\n", text)
