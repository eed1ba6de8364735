"""Griffe extension for the docs site (mkdocs.yml, mkdocstrings ``extensions``): Sphinx markup in docstrings
read as Markdown.

The docstrings use Sphinx roles (``:func:`jturbo.fitting.least_squares```, ``:mod:`~jturbo.lab.judge```)
reST literal-block markers (a line ending in ``::``) and reST simple tables (columns under ``===  ===``
borders). Markdown shows none of them: a role becomes inline code of its target (the last component for
``~`` targets, as Sphinx shows them), ``::`` at the end of a line becomes ``:`` (the indented block after
it is code in Markdown already), and a simple table becomes a code block, so its columns stay aligned.
The source docstrings are not changed.
"""

from __future__ import annotations

import re

import griffe

ROLE = re.compile(r":(?:py:)?(?:mod|func|class|meth|data|attr|exc|obj|const):`(~?)([^`<]+?)(?:\s*<[^>]*>)?`")
LITERAL_MARKER = re.compile(r"(?<=\S)::[ \t]*$", re.M)  # "text::" ends a paragraph that introduces code
LONE_MARKER = re.compile(r"^[ \t]*::[ \t]*$", re.M)  # a line holding only "::"
TABLE_BORDER = re.compile(r"^[ \t]*=+([ \t]+=+)+[ \t]*$")  # "=====  =====" of a reST simple table


def _role(match: re.Match) -> str:
    tilde, target = match.group(1), match.group(2).strip()
    return f"`{target.rsplit('.', 1)[-1] if tilde else target}`"


def _tables_as_code(text: str) -> str:
    """Every reST simple table (top border, header, border, rows, bottom border) as an indented code block."""
    lines, out, i = text.split("\n"), [], 0
    while i < len(lines):
        borders = [j for j in range(i, len(lines)) if TABLE_BORDER.match(lines[j])][:3] if TABLE_BORDER.match(
            lines[i]) else []
        if len(borders) == 3 and all(lines[j].strip() for j in range(borders[0], borders[2] + 1)):
            out += ["", *("    " + line for line in lines[borders[0]:borders[2] + 1]), ""]
            i = borders[2] + 1
        else:
            out.append(lines[i])
            i += 1
    return "\n".join(out)


def markdown_from_sphinx(text: str) -> str:
    """The docstring ``text`` with Sphinx roles as inline code, reST ``::`` markers as ``:`` and reST simple
    tables as code blocks."""
    text = _tables_as_code(ROLE.sub(_role, text))
    return LONE_MARKER.sub("", LITERAL_MARKER.sub(":", text))


class SphinxRolesAsCode(griffe.Extension):
    def on_instance(self, *, obj, **kwargs) -> None:  # every module, class, function and attribute
        if obj.docstring is not None:
            obj.docstring.value = markdown_from_sphinx(obj.docstring.value)
