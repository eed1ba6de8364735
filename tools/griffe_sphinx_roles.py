"""Griffe extension for the docs site (mkdocs.yml, mkdocstrings ``extensions``): Sphinx markup in docstrings
read as Markdown.

The docstrings use Sphinx roles (``:func:`jturbo.fitting.least_squares```, ``:mod:`~jturbo.lab.judge```)
and reST literal-block markers (a line ending in ``::``). Markdown shows neither: a role becomes inline
code of its target (the last component for ``~`` targets, as Sphinx shows them), and ``::`` at the end of
a line becomes ``:`` (the indented block after it is code in Markdown already). The source docstrings are
not changed.
"""

from __future__ import annotations

import re

import griffe

ROLE = re.compile(r":(?:py:)?(?:mod|func|class|meth|data|attr|exc|obj|const):`(~?)([^`<]+?)(?:\s*<[^>]*>)?`")
LITERAL_MARKER = re.compile(r"(?<=\S)::[ \t]*$", re.M)  # "text::" ends a paragraph that introduces code
LONE_MARKER = re.compile(r"^[ \t]*::[ \t]*$", re.M)  # a line holding only "::"


def _role(match: re.Match) -> str:
    tilde, target = match.group(1), match.group(2).strip()
    return f"`{target.rsplit('.', 1)[-1] if tilde else target}`"


def markdown_from_sphinx(text: str) -> str:
    """The docstring ``text`` with Sphinx roles as inline code and reST ``::`` markers as ``:``."""
    text = ROLE.sub(_role, text)
    return LONE_MARKER.sub("", LITERAL_MARKER.sub(":", text))


class SphinxRolesAsCode(griffe.Extension):
    def on_instance(self, *, obj, **kwargs) -> None:  # every module, class, function and attribute
        if obj.docstring is not None:
            obj.docstring.value = markdown_from_sphinx(obj.docstring.value)
