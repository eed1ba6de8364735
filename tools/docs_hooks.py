"""MkDocs hooks of the jturbo documentation site (mkdocs.yml ``hooks:``); two jobs, both at build time.

1. **Executed notebooks.** ``notebooks/*.ipynb`` are committed without outputs. The site shows the executed
   copies in ``build/notebooks/`` that the notebook tests save (``tests/notebook_run.py``); a notebook whose
   copy is missing, or was executed from an older version of the notebook (SHA-256 stamp), is executed here
   first, the same way the tests do. So ``make test`` (pytest, then ``mkdocs build --strict``) executes
   each notebook once, and ``make docs`` on a fresh clone executes them once and then reuses the copies.
   A notebook that fails to execute stops the build with the notebook's name and the cell's error.
2. **Reference pages follow the code.** A line ``<!-- jturbo-modules PACKAGE [order: a b] [skip: c d] -->``
   in a page expands to one mkdocstrings ``::: PACKAGE.module`` block per public module (or sub-package)
   of the package, found on disk, except the ``skip`` names: the ``order`` names first (those that exist),
   then the others alphabetically. A module added, renamed or removed changes the page with it, and no
   page names a module that does not exist.
"""

from __future__ import annotations

import logging
import re
import sys
from pathlib import Path

from mkdocs.exceptions import PluginError
from mkdocs.plugins import event_priority
from mkdocs.structure.files import File

REPO = Path(__file__).resolve().parents[1]
NOTEBOOKS = REPO / "notebooks"
CELL_TIMEOUT_S = 900  # per cell, as the slowest notebook test allows

sys.path.append(str(REPO / "tests"))  # for notebook_run only: appended, so it shadows nothing
from notebook_run import EXECUTED_DIR, executed_copy, executed_copy_is_current, run_notebook  # noqa: E402

log = logging.getLogger("mkdocs.hooks.jturbo")
MODULES_MARKER = re.compile(r"^<!--\s*jturbo-modules\s+([\w.]+)(?:\s+order:\s*([\w\s]+?))?"
                            r"(?:\s+skip:\s*([\w\s]+?))?\s*-->\s*$", re.M)


def ensure_executed_notebooks() -> list[Path]:
    """Executed copies of every notebook, executing those without a current copy; returns the copies."""
    copies = []
    for nb in sorted(NOTEBOOKS.glob("*.ipynb")):
        if not executed_copy_is_current(nb):
            log.info("executing %s (no executed copy from this version in %s)", nb.name, EXECUTED_DIR)
            try:
                run_notebook(nb, NOTEBOOKS, timeout=CELL_TIMEOUT_S)
            except Exception as exc:  # one line naming the notebook and the cell's error; mkdocs stops
                raise PluginError(f"docs: notebooks/{nb.name} failed to execute: {type(exc).__name__}: "
                                 f"{str(exc).strip().splitlines()[-1] if str(exc).strip() else ''}") from exc
        copies.append(executed_copy(nb))
    return copies


@event_priority(100)  # before mkdocs-jupyter's on_files, which turns .ipynb files into notebook pages
def on_files(files, config):
    for copy in ensure_executed_notebooks():
        files.append(File(f"notebooks/{copy.name}", str(copy.parent.parent), config["site_dir"],
                          config["use_directory_urls"]))
    return files


def public_modules(package: str) -> list[str]:
    """Names of the package's public modules and sub-packages (no leading underscore), from the files."""
    folder = REPO.joinpath(*package.split("."))
    if not (folder / "__init__.py").is_file():
        raise PluginError(f"docs: jturbo-modules marker names {package}, which is not a package in {REPO}")
    names = {p.stem for p in folder.glob("*.py") if not p.stem.startswith("_")}
    names |= {p.parent.name for p in folder.glob("*/__init__.py") if not p.parent.name.startswith("_")}
    return sorted(names)


def expand_modules_marker(match: re.Match) -> str:
    package, order, skip = match.group(1), (match.group(2) or "").split(), set((match.group(3) or "").split())
    present = [n for n in public_modules(package) if n not in skip]
    names = [n for n in order if n in present] + [n for n in present if n not in order]
    return "\n\n".join(f"::: {package}.{name}" for name in names)


def on_page_markdown(markdown, page, config, files):
    return MODULES_MARKER.sub(expand_modules_marker, markdown)
